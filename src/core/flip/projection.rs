//! The `projection` stage: the pressure Poisson solve with a free surface
//! (`p = 0` in air; solid faces keep the solid's velocity) by Jacobi,
//! red-black SOR, MIC(0)-PCG or multigrid-PCG, the velocity update and the
//! divergence left.

use super::grid::MacGrid;
use super::params::{FlipParams, FlipPressure};
use super::pressure::{Coefs, Op, Poisson, PoissonScratch};
use super::{FLUID, FlipSolver};
use crate::core::par;
use rayon::prelude::*;

/// The projection's buffers.
pub(super) struct Projection {
    /// Pressure × Δt / ρ of the last solve (the next one's warm start).
    pub(super) phi: Vec<f64>,
    /// The substep length `phi` was solved for.
    pub(super) phi_dt: f32,
    pub(super) rhs: Vec<f64>,
    pub(super) flags: Vec<u8>,
    pub(super) coefs: Coefs,
    pub(super) scratch: PoissonScratch,
    /// The operator is built for this substep's cells.
    pub(super) ready: bool,
}

impl Projection {
    /// Buffers for `cells` cells.
    pub(super) fn new(cells: usize) -> Self {
        Self {
            phi: vec![0.0; cells],
            phi_dt: 0.0,
            rhs: vec![0.0; cells],
            flags: vec![0; cells],
            coefs: Coefs::default(),
            scratch: PoissonScratch::default(),
            ready: false,
        }
    }
}

impl FlipSolver {
    /// The ghost-fluid surface factors from this substep's cell weights
    /// (computed here when the correction is off), or none.
    pub(super) fn surface(&mut self) {
        if !self.params.ghost_fluid {
            self.grid.set_surface(&[], 0.0);
            return;
        }
        if !self.params.density_correction {
            self.cell_weights();
        }
        self.grid
            .set_surface(&self.volume.weight, self.volume.rest_weight);
    }

    pub(super) fn projection(&mut self, dt: f32) {
        if !self.pressure.ready {
            self.surface();
        }
        let grid = &mut self.grid;
        let pr = &mut self.pressure;
        grid.divergence_into(&mut pr.rhs);
        // Drift compensation: compressed cells get an outflow target
        // `k e h / dt` for their excess `e` (the correction's weights of this
        // substep), so the solve itself pushes the lost volume back.
        let p = &self.params;
        let k = if p.density_correction {
            (p.drift_compensation * grid.h / dt) as f64
        } else {
            0.0
        };
        let (weight, rest) = (&self.volume.weight, self.volume.rest_weight);
        let target = |kind: &[u8], c: usize| -> f64 {
            if k > 0.0 && kind[c] == FLUID {
                k * ((weight[c] / rest - 1.0).clamp(0.0, 0.5) as f64)
            } else {
                0.0
            }
        };
        let rhs = &mut pr.rhs;
        let kind = &grid.kind;
        let before = par::sum(rhs.len(), |i| (rhs[i] - target(kind, i)).powi(2)).sqrt();
        rhs.par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(c, b)| *b = target(kind, c) - *b);
        // Warm start: φ scales with the substep length for the same pressure.
        let scale = if pr.phi_dt > 0.0 {
            (dt / pr.phi_dt) as f64
        } else {
            0.0
        };
        pr.phi
            .par_iter_mut()
            .zip(grid.kind.par_iter())
            .with_min_len(4096)
            .for_each(|(p, &k)| *p = if k == FLUID { *p * scale } else { 0.0 });
        if !pr.ready {
            pr.build(grid, &self.params);
        }
        pr.ready = false;
        let op = Op {
            flags: &pr.flags,
            coefs: &pr.coefs,
            nx: grid.nx,
        };
        // Every solver starts cold from a warm start worse than zero (the
        // flow changed a lot since the last step).
        let report = match p.pressure {
            FlipPressure::Jacobi => {
                op.jacobi(&pr.rhs, &mut pr.phi, p.jacobi_iterations, &mut pr.scratch)
            }
            FlipPressure::Sor => op.sor(
                &pr.rhs,
                &mut pr.phi,
                p.sor_iterations,
                p.sor_omega as f64,
                &mut pr.scratch,
            ),
            FlipPressure::Pcg | FlipPressure::Multigrid => op.pcg(
                &pr.rhs,
                &mut pr.phi,
                p.tolerance as f64,
                p.max_iterations,
                p.pressure == FlipPressure::Multigrid,
                &mut pr.scratch,
            ),
        };
        pr.phi_dt = dt;
        self.stats.pressure_iterations = report.iterations;
        self.stats.residual = report.residual;
        grid.subtract_gradient(&pr.phi);
        grid.divergence_into(&mut pr.rhs);
        let rhs = &pr.rhs;
        let kind = &grid.kind;
        let after = par::sum(rhs.len(), |i| (rhs[i] - target(kind, i)).powi(2)).sqrt();
        self.stats.divergence = if before > 0.0 { after / before } else { 0.0 };
        grid.mark_valid_after_projection();
        grid.extrapolate(p.extrapolation_layers());
    }
}

impl Projection {
    /// Bytes held by the projection's buffers.
    pub(super) fn memory_bytes(&self) -> usize {
        (self.phi.capacity() + self.rhs.capacity()) * 8
            + self.flags.capacity()
            + self.scratch.memory_bytes()
            + self.coefs.memory_bytes()
    }

    /// Rebuilds the Poisson operator's flags and coefficients (and the
    /// multigrid hierarchy when it is the solver) from the grid's current
    /// cell kinds.
    pub(super) fn build(&mut self, grid: &MacGrid, params: &FlipParams) {
        let fine = Poisson {
            kind: &grid.kind,
            nx: grid.nx,
            ny: grid.ny,
            outside: grid.outside,
            rows: grid.rows,
        };
        fine.flags(&mut self.flags);
        // f32 weights for the fixed-sweep Jacobi: its pressure solve, and
        // the correction's sweeps when no hierarchy is built.
        let multigrid = params.pressure == FlipPressure::Multigrid;
        let jacobi =
            params.pressure == FlipPressure::Jacobi || (params.density_correction && !multigrid);
        self.coefs
            .build(&self.flags, grid.nx, &grid.surface_diag, jacobi);
        if multigrid {
            self.scratch.build_multigrid(
                &fine,
                &self.flags,
                &self.coefs.dg,
                params.multigrid_sweeps,
            );
        }
    }
}
