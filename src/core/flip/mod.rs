//! The FLIP solver: particles carry the fluid, a staggered (MAC) grid makes
//! it incompressible.
//!
//! Each substep, in order (the [`FlipStage`]s; the update's first substep
//! also runs the three marked *first*, on its sort: the state the last
//! update left):
//!
//! | stage | what it does |
//! |---|---|
//! | `sort` | counting sort of the particles by cell (cell ranges are contiguous) |
//! | `classify` | cells become solid (box, container, colliders with their velocity), fluid (hold a particle) or air |
//! | `reseed` | *first*: particles move from cells above twice the seeding count into interior fluid cells below half of it (count conserved; each moved within the sort, which stays valid) |
//! | `separation` | *first*: particles closer than the seeding spacing pushed apart (half the overlap each), the push taken by this substep's advection (further rounds at the update's end) |
//! | `correction` | volume preservation: a second Poisson solve on the particle density gives displacements out of over-dense cells, applied with this substep's advection |
//! | `measure` | *first*: the fluid volume (the correction's cell weights); at the update's end, the energies |
//! | `p2g` | face velocities averaged from nearby particles (linear or quadratic B-spline; APIC adds the affine term), extrapolated into the air (`FlipParams::extrapolation_layers`: two faces, three for the quadratic kernel or RK2/RK3), kept as the FLIP reference |
//! | `forces` | gravity and the pointer push; solid faces take the solid's velocity |
//! | `viscosity` | implicit diffusion (Jacobi), skipped when ν = 0 |
//! | `projection` | pressure Poisson solve (Jacobi, red-black SOR, MIC(0)-PCG or multigrid-PCG), free surface `p = 0`, velocity update, divergence measured |
//! | `g2p` | PIC/FLIP blend or APIC (velocity + affine matrix) |
//! | `advection` | the air band made divergence-free (`band_sweeps`), then RK1/2/3 through the grid velocity plus the correction's displacement and the separation's push, then continuous collision with the walls and the container; forward Euler without a push to take rides on `g2p`'s pass (row `g2p`), each particle split on its own |
//!
//! One sort serves a whole substep: nothing moves a particle across cells
//! between the sort and the advection.
//!
//! Every parallel loop writes only its own elements: rows of faces or cells,
//! particles, or bands of rows that sum the particles within reach in sorted
//! order (P2G and the cell weights: a row's sum does not depend on the
//! banding); reductions are fixed-chunk sums or maxima; the counting sort
//! runs over chunks of particles (a stable sort has one result for any
//! chunking); the MIC(0) sweeps and the reseeding are serial. Grid passes
//! cover the fluid's rows, Poisson sweeps each row's fluid span (on row tasks
//! balanced by fluid cells). Results are bit-identical for any thread count.

mod advection;
mod correction;
mod g2p;
mod grid;
mod guarded;
mod measure;
mod p2g;
pub mod params;
mod pressure;
mod projection;
mod separation;
mod sort;
mod transfer;
mod update;

pub use params::{Advection, Container, FlipParams, FlipPressure, Transfer, TransferKernel};

use crate::core::boundary::Boundaries;
use crate::core::error::ParamError;
use crate::core::guard::{BlowUp, Probe, Snapshot};
use crate::core::particles::Particles;
use crate::core::timing::{StageTimes, Timed};
use correction::VolumeCorrection;
use glam::Vec2;
use grid::{MacGrid, kind_at, rows_mut};
use projection::Projection;
use rayon::prelude::*;
use sort::CellIndex;
use std::time::Instant;
use transfer::TransferState;

crate::stages! {
    /// The FLIP stages in run order; each is one method of [`FlipSolver`],
    /// timed under `fluid/flip/<name>`.
    pub enum FlipStage {
        /// Counting sort of the particles by cell.
        Sort = "sort",
        /// Solid, fluid and air cells.
        Classify = "classify",
        /// Particles moved from crowded into sparse cells, once per update.
        Reseed = "reseed",
        /// Overlapping particles pushed apart, once per update.
        Separation = "separation",
        /// Particle velocities onto the faces (and the cells' particle weights).
        P2g = "p2g",
        /// Volume preservation from the particle density.
        Correction = "correction",
        /// Volume once per update, energies at its end.
        Measure = "measure",
        /// Gravity, the pointer push, solid faces.
        Forces = "forces",
        /// Implicit viscosity.
        Viscosity = "viscosity",
        /// Pressure solve and velocity update.
        Projection = "projection",
        /// Face velocities back onto the particles.
        G2p = "g2p",
        /// Particle motion and wall collisions.
        Advection = "advection",
    }
}

pub(crate) const SOLID: u8 = 0;
pub(crate) const FLUID: u8 = 1;
pub(crate) const AIR: u8 = 2;

/// Substeps per second that `flipness` is defined for (one per 60 Hz frame,
/// as in the coursework).
pub const FLIP_RATE: f64 = 60.0;

/// Largest grid the solver accepts.
pub const MAX_CELLS: usize = 1 << 24;

/// The pointer pushing the fluid: everything within the radius is
/// accelerated along the pointer's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pointer {
    /// Position (m).
    pub position: Vec2,
    /// Velocity (m/s).
    pub velocity: Vec2,
}

/// What the last update measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlipStats {
    /// Substeps of the last update.
    pub substeps: u32,
    /// Substeps since creation.
    pub total_substeps: u64,
    /// Length of the last substep (s).
    pub last_dt: f32,
    /// Largest `|v| dt / h` of an advection step in the last update (a
    /// substep's advection is split where it would exceed `cfl`).
    pub max_cfl: f32,
    /// `|v| dt / h` of the last advection step.
    pub advection_cfl: f32,
    /// Substeps since creation whose advection was split into parts (an
    /// impact sped the fluid up beyond the substep's prediction).
    pub split_advections: u64,
    /// Largest particle speed (m/s).
    pub max_speed: f32,
    /// Pressure iterations of the last substep.
    pub pressure_iterations: u32,
    /// Pressure iterations summed over the last update.
    pub pressure_iterations_total: u32,
    /// Solver residual `‖b − Aφ‖/‖b‖` of the last projection.
    pub residual: f64,
    /// Relative L2 divergence of the fluid cells after the last projection,
    /// measured on the updated face velocities.
    pub divergence: f64,
    /// Fluid cells at the last substep.
    pub fluid_cells: usize,
    /// Fluid volume (m² per metre of depth): the area of the fluid region,
    /// its interior cells full and the cells by the air at their particle
    /// weight's share of the rest weight, measured on the update's first
    /// substep (so the state the last update left).
    pub volume: f64,
    /// `volume / initial volume − 1`, the initial volume measured before
    /// the first update that followed the last spawn.
    pub volume_drift: f64,
    /// Mean `|w / w_rest − 1|` of the interior fluid cells' particle
    /// weights `w` at the volume's measure: how unevenly the particles
    /// sample the fluid (0 on the seeding lattice).
    pub density_noise: f64,
    /// Kinetic energy (J per metre of depth).
    pub kinetic_energy: f64,
    /// Potential energy `Σ m (−g·x)` (J per metre of depth).
    pub potential_energy: f64,
    /// Particles moved by reseeding in the last update.
    pub reseeded: u32,
    /// `true` when `max_substeps` capped the last update (CFL not met).
    pub substeps_capped: bool,
    /// Particles removed because their state became non-finite.
    pub nonfinite_removed: u64,
    /// The blow-up guard's report of the last update, if it tripped.
    pub blow_up: Option<BlowUp>,
    /// Updates that tripped the guard since the start.
    pub blow_ups: u64,
}

/// The FLIP solver.
pub struct FlipSolver {
    params: FlipParams,
    /// The staggered grid and its fields.
    grid: MacGrid,
    /// Particle state.
    pub particles: Particles,
    /// The domain box, colliders and sinks.
    pub boundaries: Boundaries,
    /// The particles' cell index (the counting sort).
    cells: CellIndex,
    /// APIC's affine terms and the transfer scratch.
    transfer: TransferState,
    /// The volume correction's state.
    volume: VolumeCorrection,
    /// The pressure projection's state.
    pressure: Projection,
    pointer: Option<Pointer>,
    initial_volume: Option<f64>,
    /// The state at the update's start and the per-stage probe of a replay (the blow-up guard).
    snapshot: Snapshot,
    /// The end state of a tripped update kept while it is replayed.
    result: Snapshot,
    probe: Probe,
    /// Fastest particle ever spawned (m/s): the guard's speed limit allows for it.
    inflow_speed: f32,
    /// Non-finite particles at the update's start (API input, not a blow-up).
    input_bad: usize,
    /// The fastest finite particle at the update's start (m/s).
    start_speed: f32,
    /// What the last advection left (the substep guard's scan).
    moved: advection::Moved,
    /// Per-stage wall time of the last update.
    pub timers: StageTimes<FlipStage>,
    /// Measurements of the last update.
    pub stats: FlipStats,
}

impl FlipSolver {
    /// The grid `(nx, ny)` of a domain of `size` (m), or why it cannot be
    /// built: fewer than 3 cells a side, or more than [`MAX_CELLS`].
    pub fn grid_for(params: &FlipParams, size: Vec2) -> Result<(usize, usize), ParamError> {
        let h = params.cell_size as f64;
        // In f64: a tiny cell or a huge domain would overflow usize.
        let nx = (size.x as f64 / h).round().max(1.0);
        let ny = (size.y as f64 / h).round().max(1.0);
        if nx < 3.0 || ny < 3.0 {
            return Err(ParamError::new(
                "cell_size",
                params.cell_size,
                format!(
                    "at most a third of the domain's smaller side ({} m)",
                    size.min_element() / 3.0
                ),
            ));
        }
        if nx * ny > MAX_CELLS as f64 {
            return Err(ParamError::new(
                "cell_size",
                params.cell_size,
                format!("a grid of at most {MAX_CELLS} cells (got {nx:.3e} × {ny:.3e})"),
            ));
        }
        Ok((nx as usize, ny as usize))
    }

    /// A solver over `boundaries.domain` with no particles.
    pub fn new(params: FlipParams, boundaries: Boundaries) -> Result<Self, ParamError> {
        params.validate()?;
        let d = boundaries.domain;
        let h = params.cell_size;
        let size = d.max - d.min;
        if !(size.x > 0.0 && size.y > 0.0 && size.is_finite()) {
            return Err(ParamError::new(
                "domain.max",
                d.max,
                format!("greater than min {} on both axes", d.min),
            ));
        }
        let (nx, ny) = Self::grid_for(&params, size)?;
        let cells = nx * ny;
        let s = Self {
            params,
            grid: MacGrid::new(d.min, (nx, ny), h, &boundaries.domain, params.container),
            particles: Particles::default(),
            boundaries,
            cells: CellIndex::new(cells),
            transfer: TransferState::default(),
            volume: VolumeCorrection::new(cells, params.seeds_per_axis()),
            pressure: Projection::new(cells),
            pointer: None,
            initial_volume: None,
            snapshot: Snapshot::default(),
            result: Snapshot::default(),
            probe: Probe::default(),
            inflow_speed: 0.0,
            input_bad: 0,
            start_speed: 0.0,
            moved: advection::Moved::default(),
            timers: StageTimes::default(),
            stats: FlipStats::default(),
        };
        Ok(s)
    }

    /// The parameters.
    pub fn params(&self) -> &FlipParams {
        &self.params
    }

    /// Applies new parameters; the grid (cell size, seeding, container) only
    /// changes with a new solver.
    pub fn set_params(&mut self, params: FlipParams) -> Result<(), ParamError> {
        params.validate()?;
        if !self.keeps_grid(&params) {
            return Err(ParamError::new(
                "cell_size",
                params.cell_size,
                "unchanged: cell size, particles per cell and container need a new solver",
            ));
        }
        if params.transfer != Transfer::Apic {
            self.transfer.cx = Vec::new();
            self.transfer.cy = Vec::new();
        } else if self.transfer.cx.len() != self.particles.len() {
            self.transfer.cx = vec![Vec2::ZERO; self.particles.len()];
            self.transfer.cy = vec![Vec2::ZERO; self.particles.len()];
        }
        self.params = params;
        Ok(())
    }

    /// `true` when `p` keeps the grid this solver was built for (cell size,
    /// seeding and container).
    pub fn keeps_grid(&self, p: &FlipParams) -> bool {
        let o = &self.params;
        p.cell_size == o.cell_size
            && p.particles_per_cell == o.particles_per_cell
            && p.container == o.container
    }

    /// Grid size in cells.
    pub fn grid_size(&self) -> (usize, usize) {
        (self.grid.nx, self.grid.ny)
    }

    /// Sets (or clears) the pointer that pushes the fluid.
    pub fn set_pointer(&mut self, pointer: Option<Pointer>) {
        self.pointer = pointer;
    }

    /// Fluid mass of one particle per metre of depth (kg/m).
    pub fn particle_mass(&self) -> f32 {
        self.params.density * self.grid.h * self.grid.h / self.params.particles_per_cell as f32
    }

    /// Seeding spacing of particles (m).
    pub fn particle_spacing(&self) -> f32 {
        self.grid.h / self.params.seeds_per_axis() as f32
    }

    /// Bytes held by the solver (particles, sort, grid, solver scratch).
    pub fn memory_bytes(&self) -> usize {
        self.particle_bytes() + self.grid_bytes()
    }

    /// Bytes held per particle (state, APIC, sort keys and permutation scratch).
    pub fn particle_bytes(&self) -> usize {
        self.particles.memory_bytes()
            + (self.transfer.cx.capacity()
                + self.transfer.cy.capacity()
                + self.cells.sv.capacity()
                + self.volume.sd.capacity()
                + self.volume.sep.capacity())
                * 8
            + self.snapshot.memory_bytes()
            + self.result.memory_bytes()
            + (self.cells.of.capacity()
                + self.cells.order.capacity()
                + self.cells.su.capacity()
                + self.cells.xs.capacity()
                + self.cells.ys.capacity()
                + self.cells.sep_start.capacity())
                * 4
    }

    /// Bytes held by the grid and the Poisson solver.
    pub fn grid_bytes(&self) -> usize {
        self.grid.memory_bytes()
            + self.volume.memory_bytes()
            + self.pressure.memory_bytes()
            + self.cells.sorter.memory_bytes()
            + (self.cells.start.capacity()
                + self.transfer.bands.capacity()
                + self.transfer.weight_bands.capacity())
                * 4
    }

    /// Cell kinds of the last substep (0 solid, 1 fluid, 2 air), row-major.
    pub fn cell_kinds(&self) -> &[u8] {
        &self.grid.kind
    }

    /// Grid velocity at `p` (m/s), interpolated from the faces.
    pub fn grid_velocity(&self, p: Vec2) -> Vec2 {
        self.grid.velocity_at(p)
    }

    /// `true` when `p` may hold fluid (inside the container, outside colliders).
    fn free(&self, p: Vec2) -> bool {
        let d = &self.boundaries.domain;
        let inside_box = p.x > d.min.x && p.y > d.min.y && p.x < d.max.x && p.y < d.max.y;
        let inside_container = match self.params.container {
            Container::Box => true,
            Container::Circle { centre, radius } => p.distance(centre) < radius - self.skin(),
        };
        inside_box && inside_container && self.boundaries.inside_count(p) == 0
    }

    fn skin(&self) -> f32 {
        Self::skin_of(&self.grid)
    }

    /// How far inside the container the particles are kept.
    fn skin_of(grid: &MacGrid) -> f32 {
        1e-3 * grid.h
    }

    /// Adds one particle.
    pub fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        self.particles.push(pos, vel);
        self.inflow_speed = self.inflow_speed.max(vel.length());
        if self.params.transfer == Transfer::Apic {
            self.transfer.cx.push(Vec2::ZERO);
            self.transfer.cy.push(Vec2::ZERO);
        }
        self.initial_volume = None;
    }

    /// Seeds `particles_per_cell` particles on a regular sub-lattice in every
    /// free spot of the rectangle; returns how many were added.
    pub fn fill_rect(&mut self, min: Vec2, max: Vec2, vel: Vec2) -> usize {
        self.fill_where(min, max, vel, |_| true)
    }

    /// Like [`Self::fill_rect`], keeping only the spots where `keep` holds.
    pub fn fill_where(
        &mut self,
        min: Vec2,
        max: Vec2,
        vel: Vec2,
        keep: impl Fn(Vec2) -> bool,
    ) -> usize {
        let k = self.params.seeds_per_axis() as usize;
        let sub = self.grid.h / k as f32;
        let lo = ((min - self.grid.origin) / sub).floor().max(Vec2::ZERO);
        let hi = ((max - self.grid.origin) / sub).ceil();
        let mut added = 0;
        for y in lo.y as usize..(hi.y.max(0.0) as usize).min(self.grid.ny * k) {
            for x in lo.x as usize..(hi.x.max(0.0) as usize).min(self.grid.nx * k) {
                let p = self.grid.origin + Vec2::new(x as f32 + 0.5, y as f32 + 0.5) * sub;
                let cell = (y / k) * self.grid.nx + x / k;
                if p.cmpge(min).all()
                    && p.cmplt(max).all()
                    && !self.grid.static_solid[cell]
                    && self.free(p)
                    && keep(p)
                {
                    self.spawn(p, vel);
                    added += 1;
                }
            }
        }
        added
    }

    /// One substep of length `dt`: the stages in order, each timed once.
    /// The `first` of an update also measures the volume, separates and
    /// reseeds, on its sort (the state the last update left).
    pub fn substep(&mut self, dt: f32, first: bool) {
        let p = self.params;
        // Without a separation push to take, forward Euler moves the
        // particles in g2p's pass.
        let euler = self.euler_in_g2p(first && p.separation > 0.0);
        self.timed(FlipStage::Sort, Self::sort);
        // The cells change: the Poisson operator is built anew this substep.
        self.pressure.ready = false;
        self.timed(FlipStage::Classify, |s| s.classify(dt));
        if first && p.reseed {
            self.timed(FlipStage::Reseed, Self::reseed);
        }
        if first && p.separation > 0.0 {
            // The separation runs beside the grid stages (it reads only the
            // sorted positions; only the advection takes its push), filling
            // the threads the solves leave idle. Its row is what it adds to
            // the substep: its buffers' fill and the wait after the grid stages.
            let t = Instant::now();
            let mut sep = self.separation_take();
            let took = t.elapsed() + sep.pushes_beside(|| self.grid_stages(dt, first, euler));
            self.separation_give(sep);
            self.timers.add(FlipStage::Separation, took);
            self.after_stage(FlipStage::Separation);
        } else {
            self.grid_stages(dt, first, euler);
        }
        if !euler {
            self.timed(FlipStage::Advection, |s| s.advection(dt));
        }
    }

    /// The substep's stages from the volume correction to `g2p`.
    /// With `euler`, `g2p` also moves the particles.
    fn grid_stages(&mut self, dt: f32, first: bool, euler: bool) {
        let p = self.params;
        // P2G first: its pass over the particles also weighs the cells for
        // the correction and the measure.
        self.timed(FlipStage::P2g, Self::p2g);
        if p.density_correction {
            self.timed(FlipStage::Correction, Self::correction);
        }
        if first {
            self.timed(FlipStage::Measure, Self::measure_volume);
        }
        self.timed(FlipStage::Forces, |s| s.forces(dt));
        if p.viscosity > 0.0 {
            self.timed(FlipStage::Viscosity, |s| s.viscosity(dt));
        }
        self.timed(FlipStage::Projection, |s| s.projection(dt));
        self.timed(FlipStage::G2p, |s| s.g2p(dt, euler));
    }

    /// Largest substep with `(v + a dt) dt ≤ cfl h`, `a` the larger of twice
    /// gravity (gravity and the pressure it builds where a column
    /// collapses) and the acceleration `accel` last measured: the fluid
    /// speeds up within the substep (from rest, `v` alone would allow any dt).
    fn stable_dt(&self, vmax: f32, accel: f32) -> f32 {
        let g = (2.0 * self.params.gravity.length()).max(accel);
        let reach = self.params.cfl * self.grid.h;
        if g > 0.0 {
            (2.0 * reach) / (vmax + (vmax * vmax + 4.0 * g * reach).sqrt())
        } else if vmax > 0.0 {
            reach / vmax
        } else {
            f32::INFINITY
        }
    }

    fn classify(&mut self, dt: f32) {
        let margin = 4 + self.params.cfl.ceil() as usize;
        self.stats.fluid_cells =
            self.grid
                .classify(dt, &self.boundaries.colliders, &self.cells.start, margin);
        // Solids only change here.
        self.volume.ghost_weights(&self.grid);
    }

    fn forces(&mut self, dt: f32) {
        let g = self.params.gravity;
        let (nx, h, origin) = (self.grid.nx, self.grid.h, self.grid.origin);
        let push = self.pointer.map(|p| {
            (
                p.position,
                p.velocity * self.params.pointer_strength,
                self.params.pointer_radius,
            )
        });
        // Smoothstep from 1 inside 0.9 r to 0 at r (the coursework's edge).
        let falloff = |x: Vec2| -> f32 {
            let Some((c, _, r)) = push else { return 0.0 };
            let t = ((x.distance(c) / r - 0.9) / 0.1).clamp(0.0, 1.0);
            1.0 - t * t * (3.0 - 2.0 * t)
        };
        let acc = push.map(|p| p.1).unwrap_or(Vec2::ZERO);
        let (ur, vr) = self.grid.face_rows();
        rows_mut(&mut self.grid.u, nx + 1, ur).for_each(|(j, row)| {
            for (i, u) in row.iter_mut().enumerate() {
                let x = origin + Vec2::new(i as f32, j as f32 + 0.5) * h;
                *u += ((g.x + acc.x * falloff(x)) * dt) as f64;
            }
        });
        rows_mut(&mut self.grid.v, nx, vr).for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                let x = origin + Vec2::new(i as f32 + 0.5, j as f32) * h;
                *v += ((g.y + acc.y * falloff(x)) * dt) as f64;
            }
        });
        self.grid.enforce_solids();
    }

    /// Implicit viscosity on the faces next to fluid (the grid's Jacobi sweeps).
    fn viscosity(&mut self, dt: f32) {
        let p = &self.params;
        self.grid.viscosity(dt, p.viscosity, p.viscosity_iterations);
    }
}

#[cfg(test)]
mod tests {
    use super::correction::seed_weights;
    use super::*;
    use crate::core::boundary::DomainBox;

    #[test]
    fn seed_weights_match_the_lattice() {
        let (rest, face, corner) = seed_weights(2);
        assert!((rest - 4.0).abs() < 1e-6);
        assert!((face - 6.0 / 16.0).abs() < 1e-6);
        assert!((corner - 1.0 / 16.0).abs() < 1e-6);
        let (rest, ..) = seed_weights(3);
        assert!((rest - 9.0).abs() < 1e-5, "{rest}");
    }

    #[test]
    fn pcg_reaches_tolerance_on_a_column() {
        let b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(1.0, 1.0)));
        let mut s = FlipSolver::new(FlipParams::default(), b).unwrap();
        s.fill_rect(Vec2::ZERO, Vec2::new(0.5, 0.7), Vec2::ZERO);
        s.sort();
        s.classify(0.01);
        s.p2g();
        s.forces(0.01);
        s.params.tolerance = 1e-8;
        s.projection(0.01);
        assert!(s.stats.residual <= 1e-8, "{}", s.stats.residual);
        assert!(s.stats.divergence < 1e-5, "{}", s.stats.divergence);
    }
}
