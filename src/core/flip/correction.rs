//! The `correction` stage (volume preservation): the particle weight per
//! cell against the rest weight gives a density excess `e`; a warm-started
//! Jacobi solve of `∇²ψ = e` gives displacements `∇ψ` out of over-dense
//! cells, applied with this substep's advection.

use super::grid::{MacGrid, SolidsKey};
use super::grid::{air_near_row, kind_at, rows_mut, zero_outside};
use super::p2g::{bands, split_lens};
use super::params::FlipPressure;
use super::pressure::Op;
use super::transfer::taps;
use super::{FLUID, FlipSolver, SOLID};
use rayon::prelude::*;

/// The correction's buffers and the seeding's weights.
pub(super) struct VolumeCorrection {
    /// `ψ` of the last correction (the next one's warm start).
    pub(super) psi: Vec<f64>,
    /// Particle weight per cell.
    pub(super) weight: Vec<f32>,
    /// What solid neighbours would add to a cell's weight if full of fluid.
    pub(super) ghost: Vec<f32>,
    /// What `ghost` was computed for (solids only change with moving
    /// colliders: a still scene computes it once).
    ghost_key: SolidsKey,
    /// The displacement (in cells) on the faces.
    pub(super) du: Vec<f32>,
    pub(super) dv: Vec<f32>,
    /// The displacement per particle (set by `g2p`, used by the advection).
    pub(super) sd: Vec<glam::Vec2>,
    /// The separation's push per particle (set on an update's first
    /// substep, taken by its advection; empty otherwise).
    pub(super) sep: Vec<glam::Vec2>,
    /// Weight of a cell at rest and what a full face / corner neighbour adds.
    pub(super) rest_weight: f32,
    pub(super) ghost_face: f32,
    pub(super) ghost_corner: f32,
    /// `weight` holds this substep's particle weights from P2G, without
    /// the ghost weights yet.
    pub(super) scattered: bool,
}

impl VolumeCorrection {
    /// Buffers for `cells` cells seeded `k × k` per cell.
    pub(super) fn new(cells: usize, k: u32) -> Self {
        let (rest_weight, ghost_face, ghost_corner) = seed_weights(k);
        Self {
            psi: vec![0.0; cells],
            weight: vec![0.0; cells],
            ghost: vec![0.0; cells],
            ghost_key: SolidsKey::default(),
            du: Vec::new(),
            dv: Vec::new(),
            sd: Vec::new(),
            sep: Vec::new(),
            rest_weight,
            ghost_face,
            ghost_corner,
            scattered: false,
        }
    }
}

impl VolumeCorrection {
    /// What solid neighbours would add to each cell's particle weight if
    /// they were full of fluid.
    pub(super) fn ghost_weights(&mut self, grid: &MacGrid) {
        let (nx, ny, out) = (grid.nx, grid.ny, grid.outside);
        let kind = &grid.kind;
        if !self.ghost_key.stale(grid) {
            return;
        }
        let (gf, gc) = (self.ghost_face, self.ghost_corner);
        rows_mut(&mut self.ghost, nx, grid.rows).for_each(|(j, row)| {
            let jj = j as isize;
            for (i, g) in row.iter_mut().enumerate() {
                let ii = i as isize;
                let mut w = 0.0;
                for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                    if kind_at(kind, nx, ny, out, ii + di, jj + dj) == SOLID {
                        w += gf;
                    }
                }
                for (di, dj) in [(-1, -1), (1, -1), (-1, 1), (1, 1)] {
                    if kind_at(kind, nx, ny, out, ii + di, jj + dj) == SOLID {
                        w += gc;
                    }
                }
                *g = w;
            }
        });
    }

    /// Bytes held by the correction's grid buffers (`sd` and `sep` are per particle).
    pub(super) fn memory_bytes(&self) -> usize {
        self.psi.capacity() * 8
            + (self.weight.capacity()
                + self.ghost.capacity()
                + self.du.capacity()
                + self.dv.capacity())
                * 4
    }
}

/// Rest weight of a cell and the weights a full face / corner neighbour adds
/// (hat kernel, `k × k` particles per cell on the seeding lattice).
pub(super) fn seed_weights(k: u32) -> (f32, f32, f32) {
    let offsets: Vec<f32> = (0..k).map(|a| (a as f32 + 0.5) / k as f32 - 0.5).collect();
    let hat = |r: f32| (1.0 - r.abs()).max(0.0);
    let own: f32 = offsets.iter().map(|&o| hat(o)).sum();
    let next: f32 = offsets.iter().map(|&o| hat(1.0 + o)).sum();
    let rest = (own + 2.0 * next) * (own + 2.0 * next);
    (rest, next * own, next * next)
}

/// A band's cell weights (hat kernel to the cell centres), with two guard
/// rows each side and a guard column: a particle of the rows next to the
/// band lands in them when it reaches no row of the band, so the taps
/// carry no branches. Each cell sums its particles in sorted order.
pub(super) struct BandWeights<'a> {
    r0: usize,
    rows: usize,
    nx: usize,
    w: &'a mut [f32],
}

impl<'a> BandWeights<'a> {
    /// Floats of scratch for `rows` rows of `nx` cells.
    pub(super) fn len(rows: usize, nx: usize) -> usize {
        (rows + 4) * (nx + 3)
    }

    /// Zeroed weights of rows `r0 .. r0 + rows` over `buf` (`len` floats).
    pub(super) fn new(r0: usize, rows: usize, nx: usize, buf: &'a mut [f32]) -> Self {
        buf.fill(0.0);
        Self {
            r0,
            rows,
            nx,
            w: buf,
        }
    }

    /// Rows whose particles reach the band: `[y0, y1]` (cell centres at
    /// `j + 0.5`).
    pub(super) fn reach(&self, ny: usize) -> (usize, usize) {
        (self.r0.saturating_sub(1), (self.r0 + self.rows).min(ny - 1))
    }

    /// Adds a particle at grid coordinates `g` (in cells).
    #[inline(always)]
    pub(super) fn add(&mut self, g: glam::Vec2) {
        // Cell centres at i + 0.5; no clamping at the edges (the ghost
        // weights stand for what lies beyond).
        let x = (g.x - 0.5).clamp(-1.0, self.nx as f32);
        let y = g.y - 0.5;
        self.add_at(taps::<false>(x), taps::<false>(y));
    }

    /// [`Self::add`] at the hat taps `(i0, wx)`, `(j0, wy)` of the cell
    /// centres (P2G passes those it computed for the faces).
    #[inline(always)]
    pub(super) fn add_at(&mut self, (i0, wx): (isize, [f32; 3]), (j0, wy): (isize, [f32; 3])) {
        let stride = self.nx + 3;
        let top = self.rows as isize + 2;
        let jr = (j0 - self.r0 as isize + 2).clamp(0, top) as usize;
        let at = jr * stride + (i0 + 1) as usize;
        let (a, b) = self.w[at..].split_at_mut(stride);
        a[0] += wy[0] * wx[0];
        a[1] += wy[0] * wx[1];
        b[0] += wy[1] * wx[0];
        b[1] += wy[1] * wx[1];
    }

    /// Writes the band's rows into `out` (`rows × nx`).
    pub(super) fn finish(&self, out: &mut [f32]) {
        let (nx, stride) = (self.nx, self.nx + 3);
        for r in 0..self.rows {
            out[r * nx..][..nx].copy_from_slice(&self.w[(r + 2) * stride + 1..][..nx]);
        }
    }
}

impl FlipSolver {
    /// Particle weight of every cell (hat kernel to the cell centre) from a
    /// fresh sort, plus in fluid cells the weight solid neighbours would add
    /// if they were full of fluid.
    pub(super) fn cell_weights(&mut self) {
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let (origin, inv) = (self.grid.origin, 1.0 / self.grid.h);
        let (pos, start) = (&self.particles.pos, &self.cells.start);
        // Bands of rows, each scattering the particles that can reach it
        // (in sorted order, so the sums do not depend on the threads).
        let bb = bands(start, nx, &mut self.volume.weight);
        let lens: Vec<usize> = bb
            .iter()
            .map(|(_, w)| BandWeights::len(w.len() / nx, nx))
            .collect();
        let total = lens.iter().sum();
        self.transfer.bands.resize(total, 0.0);
        let lws = split_lens(&mut self.transfer.bands[..total], lens);
        bb.into_par_iter().zip(lws).for_each(|((r0, w), lw)| {
            let mut acc = BandWeights::new(r0, w.len() / nx, nx, lw);
            let (y0, y1) = acc.reach(ny);
            for &p in &pos[start[y0 * nx] as usize..start[(y1 + 1) * nx] as usize] {
                acc.add((p - origin) * inv);
            }
            acc.finish(w);
        });
        self.add_ghost_weights();
    }

    /// The cell weights' last pass: solid cells weigh nothing, fluid cells
    /// gain what their solid neighbours would add if full.
    pub(super) fn add_ghost_weights(&mut self) {
        let (kind, ghost) = (&self.grid.kind, &self.volume.ghost);
        self.volume
            .weight
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(c, w)| {
                // Ghost weight only where there is fluid (an air cell by a
                // wall holds no volume).
                *w = match kind[c] {
                    SOLID => 0.0,
                    FLUID => *w + ghost[c],
                    _ => *w,
                };
            });
    }

    /// Volume preservation, on the fresh sort and classification: solves
    /// `∇²ψ = e` with the density excess `e` (interior cells both ways,
    /// surface cells only when compressed). `ψ` gives the displacement that
    /// this substep's advection adds (interpolated by `g2p`). The Poisson
    /// operator built here serves the projection too (same cells).
    pub(super) fn correction(&mut self) {
        let nx = self.grid.nx;
        if std::mem::take(&mut self.volume.scattered) {
            self.add_ghost_weights();
        } else {
            self.cell_weights();
        }
        let (ny, out) = (self.grid.ny, self.grid.outside);
        let (kind, weight, rest) = (
            &self.grid.kind,
            &self.volume.weight,
            self.volume.rest_weight,
        );
        let rhs = &mut self.pressure.rhs;
        zero_outside(rhs, nx, self.grid.rows);
        rows_mut(rhs, nx, self.grid.rows).for_each(|(j, row)| {
            air_near_row(kind, nx, ny, out, j, |i, surface| {
                let c = j * nx + i;
                row[i] = if kind[c] != FLUID {
                    0.0
                } else {
                    let e = (weight[c] / rest).clamp(0.5, 1.5) - 1.0;
                    let e = if surface { e.max(0.0) } else { e };
                    -(e as f64)
                };
            });
        });
        // The operator of this substep's cells, reused by the projection.
        self.surface();
        let pr = &mut self.pressure;
        pr.build(&self.grid, &self.params);
        pr.ready = true;
        let op = Op {
            flags: &pr.flags,
            coefs: &pr.coefs,
            nx,
        };
        // Warm start from the last correction (unless worse than zero): a
        // broad compression persists over many steps, and a few cold sweeps
        // would only ever fix its edges. A cheap solve: the correction only
        // removes the drift the projection leaves, and the warm start carries
        // it over steps. One V-cycle when the hierarchy is built (it reaches
        // the broad compressions that a few Jacobi sweeps spread too slowly),
        // else Jacobi sweeps.
        if self.params.pressure == FlipPressure::Multigrid {
            op.vcycle(&pr.rhs, &mut self.volume.psi, &mut pr.scratch);
        } else {
            op.jacobi_sweeps(
                &pr.rhs,
                &mut self.volume.psi,
                self.params.correction_iterations,
                &mut pr.scratch,
            );
        }
        self.volume.du.resize(self.grid.u.len(), 0.0);
        self.volume.dv.resize(self.grid.v.len(), 0.0);
        self.grid.gradient_into(
            &self.volume.psi,
            &mut self.volume.du,
            &mut self.volume.dv,
            false,
        );
    }
}
