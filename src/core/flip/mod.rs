//! The FLIP solver: particles carry the fluid, a staggered (MAC) grid makes
//! it incompressible.
//!
//! Each substep, in order (the [`STAGES`]):
//!
//! | stage | what it does |
//! |---|---|
//! | `sort` | counting sort of the particles by cell (cell ranges are contiguous) |
//! | `classify` | cells become solid (box, container, colliders with their velocity), fluid (hold a particle) or air |
//! | `correction` | volume preservation: a second Poisson solve on the particle density (of the last advection's positions) gives displacements out of over-dense cells, applied with this substep's advection |
//! | `p2g` | face velocities averaged from nearby particles (linear or quadratic B-spline; APIC adds the affine term), extrapolated two faces out, kept as the FLIP reference |
//! | `forces` | gravity and the pointer push; solid faces take the solid's velocity |
//! | `viscosity` | implicit diffusion (Jacobi), skipped when ν = 0 |
//! | `projection` | pressure Poisson solve (Jacobi, red-black SOR or MIC(0)-PCG), free surface `p = 0`, velocity update, divergence measured |
//! | `g2p` | PIC/FLIP blend or APIC (velocity + affine matrix) |
//! | `advection` | RK1/2/3 through the grid velocity plus the correction's displacement, then continuous collision with the walls and the container |
//! | `measure` | once per update: fluid volume, kinetic energy, speeds |
//! | `reseed` | once per update: particles move from crowded cells into empty interior ones (count conserved) |
//!
//! Every parallel loop writes only its own elements: rows of faces or cells,
//! particles, or bands of rows that sum the particles within reach in sorted
//! order (P2G and the cell weights: a row's sum does not depend on the
//! banding); reductions are fixed-chunk sums or maxima; the counting sort
//! runs over chunks of particles (a stable sort has one result for any
//! chunking); the MIC(0) sweeps and the reseeding are serial. Grid passes
//! cover the fluid's rows, Poisson sweeps each row's fluid span (on row tasks
//! balanced by fluid cells). Results are bit-identical for any thread count.

pub mod params;
mod pressure;
mod transfer;

pub use params::{Advection, Container, FlipParams, FlipPressure, Transfer, TransferKernel};

use crate::core::boundary::{Boundaries, EdgeKind};
use crate::core::error::ParamError;
use crate::core::grid::{CellSort, DEAD, permute};
use crate::core::par;
use crate::core::particles::Particles;
use crate::core::timing::StageTimes;
use glam::Vec2;
use pressure::{Coefs, Op, Poisson, PoissonScratch, Real};
use rayon::prelude::*;
use std::time::Instant;
use transfer::{Staggered, cell_index, floor_i, taps};

/// Stage names in run order.
pub const STAGES: [&str; 11] = [
    "sort",
    "classify",
    "correction",
    "p2g",
    "forces",
    "viscosity",
    "projection",
    "g2p",
    "advection",
    "measure",
    "reseed",
];
const SORT: usize = 0;
const CLASSIFY: usize = 1;
const CORRECTION: usize = 2;
const P2G: usize = 3;
const FORCES: usize = 4;
const VISCOSITY: usize = 5;
const PROJECTION: usize = 6;
const G2P: usize = 7;
const ADVECTION: usize = 8;
const MEASURE: usize = 9;
const RESEED: usize = 10;

pub(crate) const SOLID: u8 = 0;
pub(crate) const FLUID: u8 = 1;
pub(crate) const AIR: u8 = 2;

/// Substeps per second that `flipness` is defined for (one per 60 Hz frame,
/// as in the coursework).
pub const FLIP_RATE: f64 = 60.0;

/// Largest grid the solver accepts.
pub const MAX_CELLS: usize = 1 << 24;

/// Rows per rayon task in the row-parallel grid loops (a task per row costs
/// more to hand out than the row's work).
const ROWS_PER_TASK: usize = 8;

/// Fewest cell rows in a band of the particle → grid loops (each band also
/// reads the particles of a few rows around it).
const MIN_BAND: usize = 4;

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
    /// Largest `|v| dt / h` of the last update.
    pub max_cfl: f32,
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
    /// Fluid volume (m² per metre of depth): the area covered by particles
    /// at no more than their rest density.
    pub volume: f64,
    /// `volume / initial volume − 1`.
    pub volume_drift: f64,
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
}

/// The FLIP solver.
pub struct FlipSolver {
    params: FlipParams,
    origin: Vec2,
    nx: usize,
    ny: usize,
    h: f32,
    /// Particle state.
    pub particles: Particles,
    /// The domain box, colliders and sinks.
    pub boundaries: Boundaries,
    // APIC velocity gradients (rows for u and v), empty for PIC/FLIP.
    cx: Vec<Vec2>,
    cy: Vec<Vec2>,
    // Sorting.
    cell_of: Vec<u32>,
    order: Vec<u32>,
    cell_start: Vec<u32>,
    sorter: CellSort,
    sv: Vec<Vec2>,
    su: Vec<u32>,
    alive: usize,
    // `sv` holds the advection's first stage (set by `g2p`).
    k1_ready: bool,
    // The correction's displacement per particle (set by `g2p`).
    sd: Vec<Vec2>,
    // The Poisson operator is built for this substep's cells (by the correction).
    poisson_ready: bool,
    // The bands' local sums (P2G, cell weights), kept between substeps.
    band_f32: Vec<f32>,
    // Cell rows `[lo, hi)` the grid passes cover: the fluid's rows and a
    // margin for the kernels, the extrapolation and one substep's motion.
    // Faces beyond are never read.
    rows: (usize, usize),
    // Grid.
    kind: Vec<u8>,
    static_solid: Vec<bool>,
    solid_vel: Vec<Vec2>,
    // Face velocities in f64: the projection's divergence is then measured
    // to the solver's tolerance, not to f32 rounding.
    u: Vec<f64>,
    v: Vec<f64>,
    u0: Vec<f64>,
    v0: Vec<f64>,
    // The correction's displacement (in cells) on the faces.
    du: Vec<f32>,
    dv: Vec<f32>,
    uvalid: Vec<u8>,
    vvalid: Vec<u8>,
    tmp: Vec<f64>,
    tmp_valid: Vec<u8>,
    phi: Vec<f64>,
    phi_dt: f32,
    rhs: Vec<f64>,
    psi: Vec<f64>,
    weight: Vec<f32>,
    ghost: Vec<f32>,
    flags: Vec<u8>,
    coefs: Coefs,
    scratch: PoissonScratch,
    rest_weight: f32,
    ghost_face: f32,
    ghost_corner: f32,
    pointer: Option<Pointer>,
    initial_volume: Option<f64>,
    /// Per-stage wall time of the last update.
    pub timers: StageTimes,
    /// Measurements of the last update.
    pub stats: FlipStats,
}

impl FlipSolver {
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
        let nx = (size.x / h).round().max(1.0) as usize;
        let ny = (size.y / h).round().max(1.0) as usize;
        if nx < 3 || ny < 3 {
            return Err(ParamError::new(
                "cell_size",
                h,
                format!(
                    "at most a third of the domain's smaller side ({} m)",
                    size.min_element() / 3.0
                ),
            ));
        }
        if nx * ny > MAX_CELLS {
            return Err(ParamError::new(
                "cell_size",
                h,
                format!("a grid of at most {MAX_CELLS} cells (got {nx} × {ny})"),
            ));
        }
        let cells = nx * ny;
        let (rest_weight, ghost_face, ghost_corner) = seed_weights(params.seeds_per_axis());
        let mut s = Self {
            params,
            origin: d.min,
            nx,
            ny,
            h,
            particles: Particles::default(),
            boundaries,
            cx: Vec::new(),
            cy: Vec::new(),
            cell_of: Vec::new(),
            order: Vec::new(),
            cell_start: vec![0; cells + 1],
            sorter: CellSort::default(),
            sv: Vec::new(),
            su: Vec::new(),
            alive: 0,
            k1_ready: false,
            sd: Vec::new(),
            rows: (0, 0),
            poisson_ready: false,
            band_f32: Vec::new(),
            kind: vec![AIR; cells],
            static_solid: vec![false; cells],
            solid_vel: vec![Vec2::ZERO; cells],
            u: vec![0.0; (nx + 1) * ny],
            v: vec![0.0; nx * (ny + 1)],
            u0: vec![0.0; (nx + 1) * ny],
            du: Vec::new(),
            dv: Vec::new(),
            v0: vec![0.0; nx * (ny + 1)],
            uvalid: vec![0; (nx + 1) * ny],
            vvalid: vec![0; nx * (ny + 1)],
            tmp: Vec::new(),
            tmp_valid: Vec::new(),
            phi: vec![0.0; cells],
            phi_dt: 0.0,
            rhs: vec![0.0; cells],
            psi: vec![0.0; cells],
            weight: vec![0.0; cells],
            ghost: vec![0.0; cells],
            flags: vec![0; cells],
            coefs: Coefs::default(),
            scratch: PoissonScratch::default(),
            rest_weight,
            ghost_face,
            ghost_corner,
            pointer: None,
            initial_volume: None,
            timers: StageTimes::new(&STAGES),
            stats: FlipStats::default(),
        };
        s.build_static_solids();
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
        let o = &self.params;
        if params.cell_size != o.cell_size
            || params.particles_per_cell != o.particles_per_cell
            || params.container != o.container
        {
            return Err(ParamError::new(
                "cell_size",
                params.cell_size,
                "unchanged: cell size, particles per cell and container need a new solver",
            ));
        }
        if params.transfer != Transfer::Apic {
            self.cx = Vec::new();
            self.cy = Vec::new();
        } else if self.cx.len() != self.particles.len() {
            self.cx = vec![Vec2::ZERO; self.particles.len()];
            self.cy = vec![Vec2::ZERO; self.particles.len()];
        }
        self.params = params;
        Ok(())
    }

    /// Grid size in cells.
    pub fn grid_size(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Sets (or clears) the pointer that pushes the fluid.
    pub fn set_pointer(&mut self, pointer: Option<Pointer>) {
        self.pointer = pointer;
    }

    /// Fluid mass of one particle per metre of depth (kg/m).
    pub fn particle_mass(&self) -> f32 {
        self.params.density * self.h * self.h / self.params.particles_per_cell as f32
    }

    /// Seeding spacing of particles (m).
    pub fn particle_spacing(&self) -> f32 {
        self.h / self.params.seeds_per_axis() as f32
    }

    /// Bytes held by the solver (particles, sort, grid, solver scratch).
    pub fn memory_bytes(&self) -> usize {
        self.particle_bytes() + self.grid_bytes()
    }

    /// Bytes held per particle (state, APIC, sort keys and permutation scratch).
    pub fn particle_bytes(&self) -> usize {
        self.particles.memory_bytes()
            + (self.cx.capacity() + self.cy.capacity() + self.sv.capacity() + self.sd.capacity())
                * 8
            + (self.cell_of.capacity() + self.order.capacity() + self.su.capacity()) * 4
    }

    /// Bytes held by the grid and the Poisson solver.
    pub fn grid_bytes(&self) -> usize {
        let f64s = self.u.capacity()
            + self.v.capacity()
            + self.u0.capacity()
            + self.v0.capacity()
            + self.tmp.capacity();
        let f32s = self.weight.capacity()
            + self.du.capacity()
            + self.dv.capacity()
            + self.ghost.capacity()
            + self.cell_start.capacity()
            + self.band_f32.capacity();
        let bytes = self.sorter.memory_bytes()
            + self.kind.capacity()
            + self.static_solid.capacity()
            + self.uvalid.capacity()
            + self.vvalid.capacity()
            + self.tmp_valid.capacity()
            + self.flags.capacity();
        f32s * 4
            + f64s * 8
            + bytes
            + self.solid_vel.capacity() * 8
            + (self.phi.capacity() + self.rhs.capacity() + self.psi.capacity()) * 8
            + self.scratch.memory_bytes()
            + self.coefs.memory_bytes()
    }

    /// Cell kinds of the last substep (0 solid, 1 fluid, 2 air), row-major.
    pub fn cell_kinds(&self) -> &[u8] {
        &self.kind
    }

    /// Grid velocity at `p` (m/s), interpolated from the faces.
    pub fn grid_velocity(&self, p: Vec2) -> Vec2 {
        self.velocity_at(p)
    }

    fn outside(&self) -> [u8; 4] {
        self.boundaries
            .domain
            .edges
            .map(|e| if e == EdgeKind::Wall { SOLID } else { AIR })
    }

    fn cell_centre(&self, i: usize, j: usize) -> Vec2 {
        self.origin + Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * self.h
    }

    /// Solid cells of the container and of the box (cells past the domain's
    /// edge when the grid overhangs it).
    fn build_static_solids(&mut self) {
        let d = self.boundaries.domain;
        for j in 0..self.ny {
            for i in 0..self.nx {
                let c = self.cell_centre(i, j);
                let outside_box = c.x > d.max.x || c.y > d.max.y;
                let outside_container = match self.params.container {
                    Container::Box => false,
                    Container::Circle { centre, radius } => c.distance(centre) > radius,
                };
                self.static_solid[j * self.nx + i] = outside_box || outside_container;
            }
        }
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
        1e-3 * self.h
    }

    /// Adds one particle.
    pub fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        self.particles.push(pos, vel);
        if self.params.transfer == Transfer::Apic {
            self.cx.push(Vec2::ZERO);
            self.cy.push(Vec2::ZERO);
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
        let sub = self.h / k as f32;
        let lo = ((min - self.origin) / sub).floor().max(Vec2::ZERO);
        let hi = ((max - self.origin) / sub).ceil();
        let mut added = 0;
        for y in lo.y as usize..(hi.y.max(0.0) as usize).min(self.ny * k) {
            for x in lo.x as usize..(hi.x.max(0.0) as usize).min(self.nx * k) {
                let p = self.origin + Vec2::new(x as f32 + 0.5, y as f32 + 0.5) * sub;
                let cell = (y / k) * self.nx + x / k;
                if p.cmpge(min).all()
                    && p.cmplt(max).all()
                    && !self.static_solid[cell]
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

    /// Advances by `dt` in as many substeps as the CFL bound needs.
    /// Colliders move from their `prev` to their `pose` over the update.
    pub fn step(&mut self, dt: f32) -> Result<(), ParamError> {
        par::run(|| self.step_inner(dt))
    }

    fn step_inner(&mut self, dt: f32) -> Result<(), ParamError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ParamError::new("dt", dt, "a finite time step > 0 s"));
        }
        self.timers.reset();
        let p = self.params;
        let wall = self.boundaries.max_wall_speed(dt);
        let min_dt = dt / p.max_substeps as f32;
        let mut t = 0.0f32;
        let mut n = 0u32;
        let mut max_cfl = 0.0f32;
        let mut iters = 0;
        self.stats.substeps_capped = false;
        self.stats.reseeded = 0;
        let mut vmax = self.max_particle_speed().max(wall);
        while t < dt * (1.0 - 1e-6) {
            let remaining = dt - t;
            // Largest sub with (v + |g| sub) sub ≤ cfl h: gravity accelerates
            // the fluid within the substep (from rest, v alone would allow any dt).
            let g = p.gravity.length();
            let reach = p.cfl * self.h;
            let stable = if g > 0.0 {
                (2.0 * reach) / (vmax + (vmax * vmax + 4.0 * g * reach).sqrt())
            } else if vmax > 0.0 {
                reach / vmax
            } else {
                f32::INFINITY
            };
            let mut sub = if stable >= remaining {
                remaining
            } else if stable * 2.0 >= remaining {
                remaining * 0.5
            } else {
                stable
            };
            if sub < min_dt {
                sub = min_dt.min(remaining);
                self.stats.substeps_capped = true;
            }
            self.boundaries
                .set_substep(t / dt, ((t + sub) / dt).min(1.0), sub);
            self.substep(sub);
            vmax = self.max_particle_speed().max(wall);
            max_cfl = max_cfl.max(vmax * sub / self.h);
            iters += self.stats.pressure_iterations;
            t += sub;
            n += 1;
            self.stats.last_dt = sub;
        }
        for c in &mut self.boundaries.colliders {
            c.prev = c.pose;
        }
        self.boundaries.set_substep(0.0, 1.0, 0.0);
        let t0 = Instant::now();
        self.measure();
        self.timers.add(MEASURE, t0.elapsed());
        // Once per update, on the measurement's fresh sort.
        if p.reseed {
            let t0 = Instant::now();
            self.reseed();
            self.timers.add(RESEED, t0.elapsed());
        }
        self.stats.substeps = n;
        self.stats.total_substeps += n as u64;
        self.stats.max_cfl = max_cfl;
        self.stats.pressure_iterations_total = iters;
        Ok(())
    }

    /// One substep of length `dt`.
    pub fn substep(&mut self, dt: f32) {
        let p = self.params;
        let t = Instant::now();
        self.sort();
        self.timers.add(SORT, t.elapsed());
        let t = Instant::now();
        self.poisson_ready = false;
        self.classify(dt);
        self.timers.add(CLASSIFY, t.elapsed());
        if p.density_correction {
            let t = Instant::now();
            self.correct();
            self.timers.add(CORRECTION, t.elapsed());
        }
        let t = Instant::now();
        self.p2g();
        self.timers.add(P2G, t.elapsed());
        let t = Instant::now();
        self.forces(dt);
        self.timers.add(FORCES, t.elapsed());
        if p.viscosity > 0.0 {
            let t = Instant::now();
            self.viscosity(dt);
            self.timers.add(VISCOSITY, t.elapsed());
        }
        let t = Instant::now();
        self.project(dt);
        self.timers.add(PROJECTION, t.elapsed());
        let t = Instant::now();
        self.g2p(dt);
        self.timers.add(G2P, t.elapsed());
        let t = Instant::now();
        self.advect(dt);
        self.timers.add(ADVECTION, t.elapsed());
    }

    fn max_particle_speed(&self) -> f32 {
        let v = &self.particles.vel;
        par::max(v.len(), |i| v[i].length())
    }

    // ---- sort -----------------------------------------------------------

    /// Counting sort by cell; particles that left (open edge, sink) or hold a
    /// non-finite value are dropped (the latter counted as an instability).
    fn sort(&mut self) {
        let n = self.particles.len();
        let cells = self.nx * self.ny;
        let (origin, inv, nx, ny) = (self.origin, 1.0 / self.h, self.nx, self.ny);
        let pos = &self.particles.pos;
        let vel = &self.particles.vel;
        let b = &self.boundaries;
        self.cell_of.resize(n, 0);
        self.cell_of
            .par_iter_mut()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(i, c)| {
                let p = pos[i];
                *c = if !p.is_finite() || !vel[i].is_finite() || b.is_dead(p) {
                    DEAD
                } else {
                    let g = (p - origin) * inv;
                    let x = cell_index(g.x, nx - 1);
                    let y = cell_index(g.y, ny - 1);
                    (y * nx + x) as u32
                };
            });
        self.stats.nonfinite_removed +=
            par::count(n, |i| !(pos[i].is_finite() && vel[i].is_finite())) as u64;
        self.alive = self
            .sorter
            .count(&self.cell_of, cells, &mut self.cell_start);
        // Already in cell order (nothing moved across a cell since the last
        // sort): the permutation is the identity.
        let cell_of = &self.cell_of;
        if self.alive == n
            && (1..n)
                .into_par_iter()
                .with_min_len(4096)
                .all(|i| cell_of[i - 1] <= cell_of[i])
        {
            return;
        }
        self.sorter.place(&self.cell_of, &mut self.order);
        let (order, alive) = (&self.order, self.alive);
        permute(order, alive, &mut self.particles.pos, &mut self.sv);
        permute(order, alive, &mut self.particles.vel, &mut self.sv);
        permute(order, alive, &mut self.particles.id, &mut self.su);
        if !self.cx.is_empty() {
            permute(order, alive, &mut self.cx, &mut self.sv);
            permute(order, alive, &mut self.cy, &mut self.sv);
        }
    }

    // ---- classify -------------------------------------------------------

    fn classify(&mut self, dt: f32) {
        let (nx, h) = (self.nx, self.h);
        let reach = 0.5 * h;
        let colliders = &self.boundaries.colliders;
        let start = &self.cell_start;
        let stat = &self.static_solid;
        let origin = self.origin;
        self.kind
            .par_chunks_mut(nx)
            .zip(self.solid_vel.par_chunks_mut(nx))
            .with_min_len(ROWS_PER_TASK)
            .enumerate()
            .for_each(|(j, (krow, vrow))| {
                if colliders.is_empty() {
                    // The container and the box only (no per-cell geometry).
                    for (i, k) in krow.iter_mut().enumerate() {
                        let c = j * nx + i;
                        *k = if stat[c] {
                            SOLID
                        } else if start[c + 1] > start[c] {
                            FLUID
                        } else {
                            AIR
                        };
                    }
                    vrow.fill(Vec2::ZERO);
                    return;
                }
                for i in 0..nx {
                    let c = j * nx + i;
                    let x = origin + Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * h;
                    let mut k = if stat[c] { SOLID } else { AIR };
                    let mut vel = Vec2::ZERO;
                    if k != SOLID {
                        for col in colliders {
                            let (lo, hi) = col.swept_aabb();
                            if x.x < lo.x - reach
                                || x.y < lo.y - reach
                                || x.x > hi.x + reach
                                || x.y > hi.y + reach
                            {
                                continue;
                            }
                            let (_, p1) = col.substep_poses();
                            // Cells within half a cell of a wall are solid, so
                            // walls thinner than a cell still block the grid flow.
                            if col.shape.distance_to_point(&p1, x, true) <= reach {
                                k = SOLID;
                                vel = col.velocity_at(x, dt);
                                break;
                            }
                        }
                    }
                    if k != SOLID && start[c + 1] > start[c] {
                        k = FLUID;
                    }
                    krow[i] = k;
                    vrow[i] = vel;
                }
            });
        self.stats.fluid_cells = self.kind.iter().filter(|&&k| k == FLUID).count();
        let ny = self.ny;
        let occupied = |r: usize| start[(r + 1) * nx] > start[r * nx];
        let margin = 4 + self.params.cfl.ceil() as usize;
        self.rows = match (
            (0..ny).find(|&r| occupied(r)),
            (0..ny).rfind(|&r| occupied(r)),
        ) {
            (Some(a), Some(b)) => (a.saturating_sub(margin), (b + 1 + margin).min(ny)),
            _ => (0, 0),
        };
        // What solid neighbours would add to a cell's particle weight if
        // they were full of fluid (solids only change here).
        let (nx, ny, out) = (self.nx, self.ny, self.outside());
        let kind = &self.kind;
        let (gf, gc) = (self.ghost_face, self.ghost_corner);
        rows_mut(&mut self.ghost, nx, self.rows).for_each(|(j, row)| {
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

    // ---- particle → grid ------------------------------------------------

    /// Face rows `[lo, hi)` of `u` and of `v` that the grid passes cover.
    fn face_rows(&self) -> ((usize, usize), (usize, usize)) {
        let (lo, hi) = self.rows;
        ((lo, hi), (lo, if hi > lo { hi + 1 } else { lo }))
    }

    fn u_grid(&self) -> Staggered {
        Staggered {
            nx: self.nx + 1,
            ny: self.ny,
            offset: Vec2::new(0.0, 0.5),
        }
    }

    fn v_grid(&self) -> Staggered {
        Staggered {
            nx: self.nx,
            ny: self.ny + 1,
            offset: Vec2::new(0.5, 0.0),
        }
    }

    fn p2g(&mut self) {
        let ug = self.u_grid();
        let vg = self.v_grid();
        let mut u = std::mem::take(&mut self.u);
        let mut v = std::mem::take(&mut self.v);
        let mut uvalid = std::mem::take(&mut self.uvalid);
        let mut vvalid = std::mem::take(&mut self.vvalid);
        let mut sums = std::mem::take(&mut self.band_f32);
        self.gather(
            ug,
            vg,
            (&mut u, &mut uvalid),
            (&mut v, &mut vvalid),
            &mut sums,
        );
        self.band_f32 = sums;
        self.u = u;
        self.v = v;
        self.uvalid = uvalid;
        self.vvalid = vvalid;
        self.enforce_solids();
        self.mark_solid_faces_valid();
        self.extrapolate();
        self.u0.copy_from_slice(&self.u);
        self.v0.copy_from_slice(&self.v);
    }

    /// Face velocities as weighted averages of the particles within the
    /// kernel's support (both components in one pass over the particles).
    fn gather(&self, ug: Staggered, vg: Staggered, u: FacesMut, v: FacesMut, sums: &mut Vec<f32>) {
        // Monomorphised per kernel and transfer: the inner loops carry no
        // branches.
        let apic = !self.cx.is_empty();
        match (self.params.kernel, apic) {
            (TransferKernel::Linear, false) => self.gather_k::<false, false>(ug, vg, u, v, sums),
            (TransferKernel::Linear, true) => self.gather_k::<false, true>(ug, vg, u, v, sums),
            (TransferKernel::Quadratic, false) => self.gather_k::<true, false>(ug, vg, u, v, sums),
            (TransferKernel::Quadratic, true) => self.gather_k::<true, true>(ug, vg, u, v, sums),
        }
    }

    fn gather_k<const QUAD: bool, const APIC: bool>(
        &self,
        ug: Staggered,
        vg: Staggered,
        (u, uvalid): FacesMut,
        (v, vvalid): FacesMut,
        sums: &mut Vec<f32>,
    ) {
        let s = if QUAD { 1.5 } else { 1.0 };
        let (nx, ny, h) = (self.nx, self.ny, self.h);
        let inv = 1.0 / h;
        let pos = &self.particles.pos;
        let vel = &self.particles.vel;
        let (cx, cy) = (&self.cx, &self.cy);
        let start = &self.cell_start;
        let origin = self.origin;
        // Bands of face rows: each scatters the particles of the cell rows
        // within the support into its own accumulators, in sorted order, so
        // the sums do not depend on the thread count. `v` has one row more
        // (the top faces), which goes to the last band.
        let bounds = band_bounds(start, nx, ny);
        let last = bounds.len() - 1;
        let ub = split_rows(u, ug.nx, &bounds, false);
        let ubv = split_rows(uvalid, ug.nx, &bounds, false);
        let vb = split_rows(v, vg.nx, &bounds, true);
        let vbv = split_rows(vvalid, vg.nx, &bounds, true);
        // Each band's weight and momentum sums of u, then of v.
        let (su, sv) = (BandSums::len(ug.nx), BandSums::len(vg.nx));
        let band_len = |b: usize, (r0, r1): (usize, usize)| {
            (r1 - r0) * su + (r1 - r0 + (b == last) as usize) * sv
        };
        let lens: Vec<usize> = bounds
            .iter()
            .enumerate()
            .map(|(b, &r)| band_len(b, r))
            .collect();
        sums.resize(lens.iter().sum(), 0.0);
        let sb = split_lens(sums, lens);
        bounds
            .par_iter()
            .zip(ub.into_par_iter().zip(ubv))
            .zip(vb.into_par_iter().zip(vbv))
            .zip(sb)
            .enumerate()
            .for_each(|(b, (((&(r0, r1), (uo, uok)), (vo, vok)), sb))| {
                let r1v = if b == last { r1 + 1 } else { r1 };
                let (sbu, sbv) = sb.split_at_mut((r1 - r0) * su);
                let y0 = ((r0 as f32 - s).max(0.0) as usize).min(ny - 1);
                let y1 = (((r1v - 1) as f32 + s + 0.5) as usize).min(ny - 1);
                let mut ua = BandSums::new(r0, r1 - r0, ug.nx, sbu);
                let mut va = BandSums::new(r0, r1v - r0, vg.nx, sbv);
                for k in start[y0 * nx] as usize..start[(y1 + 1) * nx] as usize {
                    let g = (pos[k] - origin) * inv;
                    let vk = vel[k];
                    let (au, av) = if APIC {
                        (cx[k] * h, cy[k] * h)
                    } else {
                        (Vec2::ZERO, Vec2::ZERO)
                    };
                    ua.add::<QUAD, APIC>(g - ug.offset, vk.x, au);
                    va.add::<QUAD, APIC>(g - vg.offset, vk.y, av);
                }
                ua.finish(uo, uok);
                va.finish(vo, vok);
            });
    }

    /// Faces touching a solid cell take the solid's normal velocity
    /// (free slip, no penetration; moving walls push the fluid).
    fn enforce_solids(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside();
        let kind = &self.kind;
        let sv = &self.solid_vel;
        let ks = |i: isize, j: isize| kind_at(kind, nx, ny, out, i, j);
        let vel = |i: isize, j: isize| -> Vec2 {
            if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                Vec2::ZERO
            } else {
                sv[j as usize * nx + i as usize]
            }
        };
        let (ur, vr) = self.face_rows();
        rows_mut(&mut self.u, nx + 1, ur).for_each(|(j, row)| {
            let j = j as isize;
            for (i, u) in row.iter_mut().enumerate() {
                let i = i as isize;
                let (l, r) = (ks(i - 1, j) == SOLID, ks(i, j) == SOLID);
                if l && r {
                    *u = 0.5 * (vel(i - 1, j).x + vel(i, j).x) as f64;
                } else if l {
                    *u = vel(i - 1, j).x as f64;
                } else if r {
                    *u = vel(i, j).x as f64;
                }
            }
        });
        rows_mut(&mut self.v, nx, vr).for_each(|(j, row)| {
            let j = j as isize;
            for (i, v) in row.iter_mut().enumerate() {
                let i = i as isize;
                let (b, t) = (ks(i, j - 1) == SOLID, ks(i, j) == SOLID);
                if b && t {
                    *v = 0.5 * (vel(i, j - 1).y + vel(i, j).y) as f64;
                } else if b {
                    *v = vel(i, j - 1).y as f64;
                } else if t {
                    *v = vel(i, j).y as f64;
                }
            }
        });
    }

    fn mark_solid_faces_valid(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside();
        let kind = &self.kind;
        let ks = |i: isize, j: isize| kind_at(kind, nx, ny, out, i, j);
        let (ur, vr) = self.face_rows();
        rows_mut(&mut self.uvalid, nx + 1, ur).for_each(|(j, row)| {
            let j = j as isize;
            for (i, f) in row.iter_mut().enumerate() {
                let i = i as isize;
                if ks(i - 1, j) == SOLID || ks(i, j) == SOLID {
                    *f = 1;
                }
            }
        });
        rows_mut(&mut self.vvalid, nx, vr).for_each(|(j, row)| {
            let j = j as isize;
            for (i, f) in row.iter_mut().enumerate() {
                let i = i as isize;
                if ks(i, j - 1) == SOLID || ks(i, j) == SOLID {
                    *f = 1;
                }
            }
        });
    }

    /// Fills faces without a value from their valid neighbours, two layers
    /// deep (three for the quadratic kernel), so particles near the surface
    /// interpolate sensible velocities.
    fn extrapolate(&mut self) {
        let layers = match self.params.kernel {
            TransferKernel::Linear => 2,
            TransferKernel::Quadratic => 3,
        };
        let (nx, ny) = (self.nx, self.ny);
        let (ur, vr) = self.face_rows();
        for _ in 0..layers {
            extrapolate_layer(
                &mut self.u,
                &mut self.uvalid,
                (nx + 1, ny),
                ur,
                &mut self.tmp,
                &mut self.tmp_valid,
            );
            extrapolate_layer(
                &mut self.v,
                &mut self.vvalid,
                (nx, ny + 1),
                vr,
                &mut self.tmp,
                &mut self.tmp_valid,
            );
        }
    }

    // ---- forces ---------------------------------------------------------

    fn forces(&mut self, dt: f32) {
        let g = self.params.gravity;
        let (nx, h, origin) = (self.nx, self.h, self.origin);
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
        let (ur, vr) = self.face_rows();
        rows_mut(&mut self.u, nx + 1, ur).for_each(|(j, row)| {
            for (i, u) in row.iter_mut().enumerate() {
                let x = origin + Vec2::new(i as f32, j as f32 + 0.5) * h;
                *u += ((g.x + acc.x * falloff(x)) * dt) as f64;
            }
        });
        rows_mut(&mut self.v, nx, vr).for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                let x = origin + Vec2::new(i as f32 + 0.5, j as f32) * h;
                *v += ((g.y + acc.y * falloff(x)) * dt) as f64;
            }
        });
        self.enforce_solids();
    }

    // ---- viscosity ------------------------------------------------------

    /// Implicit diffusion `(1 − νΔt∇²) u = u*` by Jacobi sweeps on faces
    /// next to fluid; a neighbour that is not such a face mirrors the centre
    /// (zero gradient).
    fn viscosity(&mut self, dt: f32) {
        let a = (self.params.viscosity * dt / (self.h * self.h)) as f64;
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside();
        for axis in 0..2 {
            let (fx, fy) = if axis == 0 {
                (nx + 1, ny)
            } else {
                (nx, ny + 1)
            };
            // Which faces diffuse: not solid, and next to a fluid cell.
            let kind = &self.kind;
            let active: Vec<bool> = (0..fx * fy)
                .into_par_iter()
                .with_min_len(1024)
                .map(|f| {
                    let (i, j) = ((f % fx) as isize, (f / fx) as isize);
                    let (a, b) = face_cells(kind, nx, ny, out, axis, i, j);
                    a != SOLID && b != SOLID && (a == FLUID || b == FLUID)
                })
                .collect();
            let field = if axis == 0 { &mut self.u } else { &mut self.v };
            let old = field.clone();
            let mut cur = field.clone();
            let mut next = field.clone();
            for _ in 0..self.params.viscosity_iterations {
                next.par_chunks_mut(fx).enumerate().for_each(|(j, row)| {
                    for (i, o) in row.iter_mut().enumerate() {
                        let f = j * fx + i;
                        if !active[f] {
                            continue;
                        }
                        let (sum, n) = masked_neighbours(&cur, fx, fy, i, j, |g| active[g]);
                        *o = (old[f] + a * sum) / (1.0 + a * n as f64);
                    }
                });
                std::mem::swap(&mut cur, &mut next);
            }
            *field = cur;
        }
    }

    // ---- projection -----------------------------------------------------

    fn divergence_into(&self, out: &mut [f64]) {
        let nx = self.nx;
        let (u, v, kind) = (&self.u, &self.v, &self.kind);
        zero_outside(out, nx, self.rows);
        rows_mut(out, nx, self.rows).for_each(|(j, row)| {
            for (i, o) in row.iter_mut().enumerate() {
                let c = j * nx + i;
                *o = if kind[c] == FLUID {
                    (u[j * (nx + 1) + i + 1] - u[j * (nx + 1) + i])
                        + (v[(j + 1) * nx + i] - v[j * nx + i])
                } else {
                    0.0
                };
            }
        });
    }

    fn project(&mut self, dt: f32) {
        let mut rhs = std::mem::take(&mut self.rhs);
        self.divergence_into(&mut rhs);
        let before = par::sum(rhs.len(), |i| rhs[i] * rhs[i]).sqrt();
        rhs.par_iter_mut().with_min_len(4096).for_each(|b| *b = -*b);
        // Warm start: φ scales with the substep length for the same pressure.
        let scale = if self.phi_dt > 0.0 {
            (dt / self.phi_dt) as f64
        } else {
            0.0
        };
        let kind = &self.kind;
        self.phi
            .par_iter_mut()
            .zip(kind.par_iter())
            .with_min_len(4096)
            .for_each(|(p, &k)| *p = if k == FLUID { *p * scale } else { 0.0 });
        if !std::mem::take(&mut self.poisson_ready) {
            self.build_poisson();
        }
        let op = Op {
            flags: &self.flags,
            coefs: &self.coefs,
            nx: self.nx,
        };
        // A warm start worse than zero (the flow changed a lot since the last
        // step) would make a few Jacobi sweeps add divergence: start cold then.
        op.cold_if_worse_than_zero(&rhs, &mut self.phi, &mut self.scratch);
        let report = match self.params.pressure {
            FlipPressure::Jacobi => op.jacobi(
                &rhs,
                &mut self.phi,
                self.params.jacobi_iterations,
                &mut self.scratch,
            ),
            FlipPressure::Sor => op.sor(
                &rhs,
                &mut self.phi,
                self.params.sor_iterations,
                self.params.sor_omega as f64,
                &mut self.scratch,
            ),
            FlipPressure::Pcg => op.pcg(
                &rhs,
                &mut self.phi,
                self.params.tolerance as f64,
                self.params.max_iterations,
                &mut self.scratch,
            ),
        };
        self.phi_dt = dt;
        self.stats.pressure_iterations = report.iterations;
        self.stats.residual = report.residual;
        let (mut u, mut v) = (std::mem::take(&mut self.u), std::mem::take(&mut self.v));
        self.gradient_into(&self.phi, &mut u, &mut v, true);
        self.u = u;
        self.v = v;
        self.divergence_into(&mut rhs);
        let after = par::sum(rhs.len(), |i| rhs[i] * rhs[i]).sqrt();
        self.stats.divergence = if before > 0.0 { after / before } else { 0.0 };
        self.rhs = rhs;
        // Valid after the projection: solid faces and faces next to fluid.
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside();
        let kind = &self.kind;
        let (ur, vr) = self.face_rows();
        let mark = |valid: &mut [u8], fx: usize, axis: usize, rows| {
            rows_mut(valid, fx, rows).for_each(|(j, row)| {
                let j = j as isize;
                for (i, f) in row.iter_mut().enumerate() {
                    let i = i as isize;
                    let (a, b) = face_cells(kind, nx, ny, out, axis, i, j);
                    *f = (a == SOLID || b == SOLID || a == FLUID || b == FLUID) as u8;
                }
            });
        };
        mark(&mut self.uvalid, nx + 1, 0, ur);
        mark(&mut self.vvalid, nx, 1, vr);
        self.extrapolate();
    }

    /// Rebuilds the Poisson operator's flags and coefficients from the
    /// current cell kinds.
    fn build_poisson(&mut self) {
        Poisson {
            kind: &self.kind,
            nx: self.nx,
            ny: self.ny,
            outside: self.outside(),
            rows: self.rows,
        }
        .flags(&mut self.flags);
        self.coefs.build(&self.flags, self.nx);
    }

    /// `u -= ∂φ` on faces between two non-solid cells with fluid on one side
    /// (`φ = 0` in air). With `velocity = false` the gradient is written to
    /// the faces instead (the correction's displacement field).
    fn gradient_into<T: Real>(&self, phi: &[f64], u: &mut [T], v: &mut [T], velocity: bool) {
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside();
        let kind = &self.kind;
        let ks = |i: isize, j: isize| kind_at(kind, nx, ny, out, i, j);
        let ph = |i: isize, j: isize| -> f64 {
            if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                0.0
            } else {
                phi[j as usize * nx + i as usize]
            }
        };
        let face = |a: u8, b: u8| a != SOLID && b != SOLID && (a == FLUID || b == FLUID);
        let (ur, vr) = self.face_rows();
        if !velocity {
            zero_outside(u, nx + 1, ur);
            zero_outside(v, nx, vr);
        }
        rows_mut(u, nx + 1, ur).for_each(|(j, row)| {
            let j = j as isize;
            for (i, u) in row.iter_mut().enumerate() {
                let i = i as isize;
                let active = face(ks(i - 1, j), ks(i, j));
                let g = if active { ph(i, j) - ph(i - 1, j) } else { 0.0 };
                if velocity {
                    // x + (−g) is x − g exactly.
                    *u = *u + T::from_f64(-g);
                } else {
                    *u = T::from_f64(g);
                }
            }
        });
        rows_mut(v, nx, vr).for_each(|(j, row)| {
            let j = j as isize;
            for (i, v) in row.iter_mut().enumerate() {
                let i = i as isize;
                let active = face(ks(i, j - 1), ks(i, j));
                let g = if active { ph(i, j) - ph(i, j - 1) } else { 0.0 };
                if velocity {
                    *v = *v + T::from_f64(-g);
                } else {
                    *v = T::from_f64(g);
                }
            }
        });
    }

    // ---- grid → particle ------------------------------------------------

    fn g2p(&mut self, dt: f32) {
        match (self.params.kernel, self.params.density_correction) {
            (TransferKernel::Linear, false) => self.g2p_k::<false, false>(dt),
            (TransferKernel::Linear, true) => self.g2p_k::<false, true>(dt),
            (TransferKernel::Quadratic, false) => self.g2p_k::<true, false>(dt),
            (TransferKernel::Quadratic, true) => self.g2p_k::<true, true>(dt),
        }
    }

    /// `SHIFT`: also interpolates the correction's displacement (always with
    /// the hat kernel, at most half a cell) for the advection.
    fn g2p_k<const QUAD: bool, const SHIFT: bool>(&mut self, dt: f32) {
        let (ug, vg) = (self.u_grid(), self.v_grid());
        let (u, v, u0, v0) = (&self.u, &self.v, &self.u0, &self.v0);
        let (du, dv) = (&self.du, &self.dv);
        let (origin, inv, h) = (self.origin, 1.0 / self.h, self.h);
        let pos = &self.particles.pos;
        let n = pos.len();
        // With the hat kernel the new grid velocity at the particle is the
        // advection's first stage: kept (in the sort's scratch) for `advect`.
        self.sv.resize(n, Vec2::ZERO);
        self.sd.resize(if SHIFT { n } else { 0 }, Vec2::ZERO);
        self.k1_ready = !QUAD;
        let k1 = &mut self.sv;
        let sd = &mut self.sd;
        // The displacement on the hat stencils `su`, `sv` (the velocities'
        // too with the hat kernel).
        let shift =
            |su, sv| (Vec2::new(ug.lerp(du, su), vg.lerp(dv, sv)) * h).clamp_length_max(0.5 * h);
        match self.params.transfer {
            Transfer::PicFlip => {
                // `flipness` is the FLIP share per 1/60 s: the PIC share
                // compounds per substep, so substepping does not add damping.
                let pic = 1.0 - (self.params.flipness as f64).powf(dt as f64 * FLIP_RATE);
                let flip = (1.0 - pic) as f32;
                #[inline(always)]
                fn blend(vel: &mut Vec2, k1: &mut Vec2, new: Vec2, old: Vec2, flip: f32) {
                    let flipped = *vel + new - old;
                    *vel = new + (flipped - new) * flip;
                    *k1 = new;
                }
                let one = |p: usize, vel: &mut Vec2, k1: &mut Vec2| {
                    let g = (pos[p] - origin) * inv;
                    let (a, a0) = ug.value2::<QUAD>(u, u0, g);
                    let (b, b0) = vg.value2::<QUAD>(v, v0, g);
                    blend(vel, k1, Vec2::new(a, b), Vec2::new(a0, b0), flip);
                };
                let one_shift = |p: usize, vel: &mut Vec2, k1: &mut Vec2| {
                    let g = (pos[p] - origin) * inv;
                    let (su, sv) = (ug.bilinear(g), vg.bilinear(g));
                    let ((a, a0), (b, b0)) = if QUAD {
                        (ug.value2::<QUAD>(u, u0, g), vg.value2::<QUAD>(v, v0, g))
                    } else {
                        (
                            (ug.lerp(u, su), ug.lerp(u0, su)),
                            (vg.lerp(v, sv), vg.lerp(v0, sv)),
                        )
                    };
                    blend(vel, k1, Vec2::new(a, b), Vec2::new(a0, b0), flip);
                    shift(su, sv)
                };
                let it = self
                    .particles
                    .vel
                    .par_iter_mut()
                    .zip(k1.par_iter_mut())
                    .with_min_len(512)
                    .enumerate();
                if SHIFT {
                    it.zip(sd.par_iter_mut())
                        .for_each(|((p, (vel, k1)), d)| *d = one_shift(p, vel, k1));
                } else {
                    it.for_each(|(p, (vel, k1))| one(p, vel, k1));
                }
            }
            Transfer::Apic => {
                let (cxs, cys) = (&mut self.cx, &mut self.cy);
                let one =
                    |p: usize, vel: &mut Vec2, cx: &mut Vec2, cy: &mut Vec2, k1: &mut Vec2| {
                        let g = (pos[p] - origin) * inv;
                        let (a, ga) = ug.sample::<QUAD>(u, g);
                        let (b, gb) = vg.sample::<QUAD>(v, g);
                        *vel = Vec2::new(a, b);
                        *k1 = *vel;
                        // C = Σ u ∇wᵀ for both kernels (the D⁻¹ moment form
                        // with the quadratic kernel gained energy when sloshing).
                        *cx = ga * inv;
                        *cy = gb * inv;
                        g
                    };

                let it = self
                    .particles
                    .vel
                    .par_iter_mut()
                    .zip(cxs.par_iter_mut().zip(cys.par_iter_mut()))
                    .zip(k1.par_iter_mut())
                    .with_min_len(512)
                    .enumerate();
                if SHIFT {
                    it.zip(sd.par_iter_mut())
                        .for_each(|((p, ((vel, (cx, cy)), k1)), d)| {
                            let g = one(p, vel, cx, cy, k1);
                            *d = shift(ug.bilinear(g), vg.bilinear(g))
                        });
                } else {
                    it.for_each(|(p, ((vel, (cx, cy)), k1))| {
                        one(p, vel, cx, cy, k1);
                    });
                }
            }
        }
    }

    // ---- advection ------------------------------------------------------

    #[inline]
    fn velocity_at(&self, p: Vec2) -> Vec2 {
        let g = (p - self.origin) / self.h;
        Vec2::new(
            self.u_grid().value::<false, f64>(&self.u, g),
            self.v_grid().value::<false, f64>(&self.v, g),
        )
    }

    /// Keeps `x` inside the round container, removing outward velocity.
    #[inline]
    fn contain(&self, x: Vec2, v: Vec2) -> (Vec2, Vec2) {
        if let Container::Circle { centre, radius } = self.params.container {
            let d = x - centre;
            let r = radius - self.skin();
            if d.length_squared() > r * r {
                let len = d.length();
                let n = d / len;
                let vn = v.dot(n);
                return (centre + n * r, if vn > 0.0 { v - n * vn } else { v });
            }
        }
        (x, v)
    }

    /// Moves every particle from `x0` to `target(self, x0)` over a substep of
    /// `dt`, resolved against the walls (continuous collision) and the container.
    fn move_particles(&mut self, dt: f32, target: impl Fn(&Self, usize, Vec2) -> Vec2 + Sync) {
        let mut parts = std::mem::take(&mut self.particles);
        let this = &*self;
        parts
            .pos
            .par_iter_mut()
            .zip(parts.vel.par_iter_mut())
            .with_min_len(512)
            .enumerate()
            .for_each(|(i, (pos, vel))| {
                let x0 = *pos;
                let (x, v) = this.boundaries.resolve(x0, target(this, i, x0), *vel, dt);
                (*pos, *vel) = this.contain(x, v);
            });
        self.particles = parts;
    }

    /// Moves the particles through the grid velocity, plus the correction's
    /// displacement (at most half a cell) when it is on.
    fn advect(&mut self, dt: f32) {
        if self.params.density_correction {
            self.advect_k::<true>(dt);
        } else {
            self.advect_k::<false>(dt);
        }
    }

    fn advect_k<const SHIFT: bool>(&mut self, dt: f32) {
        let scheme = self.params.advection;
        let ready = std::mem::take(&mut self.k1_ready);
        self.move_particles(dt, |this, i, x0| {
            let k1 = if ready {
                this.sv[i]
            } else {
                this.velocity_at(x0)
            };
            let x = match scheme {
                Advection::Euler => x0 + k1 * dt,
                Advection::Rk2 => {
                    let k2 = this.velocity_at(x0 + k1 * (0.5 * dt));
                    x0 + k2 * dt
                }
                Advection::Rk3 => {
                    let k2 = this.velocity_at(x0 + k1 * (0.5 * dt));
                    let k3 = this.velocity_at(x0 + k2 * (0.75 * dt));
                    x0 + (k1 * (2.0 / 9.0) + k2 * (1.0 / 3.0) + k3 * (4.0 / 9.0)) * dt
                }
            };
            if SHIFT { x + this.sd[i] } else { x }
        });
    }

    // ---- volume preservation --------------------------------------------

    /// Particle weight of every cell (hat kernel to the cell centre) from a
    /// fresh sort, plus in fluid cells the weight solid neighbours would add
    /// if they were full of fluid.
    fn cell_weights(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        let (origin, inv) = (self.origin, 1.0 / self.h);
        {
            let (pos, start) = (&self.particles.pos, &self.cell_start);
            // Bands of rows, each scattering the particles that can reach it
            // (in sorted order, so the sums do not depend on the threads).
            // Band-local sums with two guard rows each side and a guard
            // column: a particle of the rows next to the band lands in them
            // when it reaches no row of the band, so the taps carry no branches.
            let stride = nx + 3;
            let bb = bands(start, nx, &mut self.weight);
            let lens: Vec<usize> = bb
                .iter()
                .map(|(_, w)| (w.len() / nx + 4) * stride)
                .collect();
            let total = lens.iter().sum();
            self.band_f32.resize(total, 0.0);
            let lws = split_lens(&mut self.band_f32[..total], lens);
            bb.into_par_iter().zip(lws).for_each(|((r0, w), lw)| {
                lw.fill(0.0);
                let rows = w.len() / nx;
                // Cell centres at j + 0.5: rows r0 − 1 ..= r0 + rows reach the band.
                let y0 = r0.saturating_sub(1);
                let y1 = (r0 + rows).min(ny - 1);
                let top = rows as isize + 2;
                for &p in &pos[start[y0 * nx] as usize..start[(y1 + 1) * nx] as usize] {
                    let g = (p - origin) * inv;
                    // Cell centres at i + 0.5; no clamping at the edges
                    // (the ghost weights stand for what lies beyond).
                    let x = (g.x - 0.5).clamp(-1.0, nx as f32);
                    let y = g.y - 0.5;
                    let (i0, j0) = (floor_i(x), floor_i(y));
                    let (fx, fy) = (x - i0 as f32, y - j0 as f32);
                    let jr = (j0 - r0 as isize + 2).clamp(0, top) as usize;
                    let at = jr * stride + (i0 + 1) as usize;
                    let (a, b) = lw[at..].split_at_mut(stride);
                    a[0] += (1.0 - fy) * (1.0 - fx);
                    a[1] += (1.0 - fy) * fx;
                    b[0] += fy * (1.0 - fx);
                    b[1] += fy * fx;
                }
                for r in 0..rows {
                    w[r * nx..][..nx].copy_from_slice(&lw[(r + 2) * stride + 1..][..nx]);
                }
            });
        }
        let (kind, ghost) = (&self.kind, &self.ghost);
        self.weight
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
    fn correct(&mut self) {
        let nx = self.nx;
        self.cell_weights();
        let (ny, out) = (self.ny, self.outside());
        let (kind, weight, rest) = (&self.kind, &self.weight, self.rest_weight);
        let mut rhs = std::mem::take(&mut self.rhs);
        zero_outside(&mut rhs, nx, self.rows);
        rows_mut(&mut rhs, nx, self.rows).for_each(|(j, row)| {
            for (i, b) in row.iter_mut().enumerate() {
                let c = j * nx + i;
                if kind[c] != FLUID {
                    *b = 0.0;
                    continue;
                }
                let (ii, jj) = (i as isize, j as isize);
                let surface = (-1..=1).any(|dj| {
                    (-1..=1).any(|di| kind_at(kind, nx, ny, out, ii + di, jj + dj) == AIR)
                });
                let e = (weight[c] / rest).clamp(0.5, 1.5) - 1.0;
                let e = if surface { e.max(0.0) } else { e };
                *b = -(e as f64);
            }
        });
        self.build_poisson();
        self.poisson_ready = true;
        let op = Op {
            flags: &self.flags,
            coefs: &self.coefs,
            nx,
        };
        // Warm start from the last correction: a broad compression persists
        // over many steps, and a few cold sweeps would only ever fix its edges.
        op.cold_if_worse_than_zero(&rhs, &mut self.psi, &mut self.scratch);
        // Jacobi for either pressure solver: the correction only removes the
        // drift the projection leaves, and the warm start carries it over steps.
        op.jacobi_sweeps(
            &rhs,
            &mut self.psi,
            self.params.correction_iterations,
            &mut self.scratch,
        );
        self.rhs = rhs;
        let (mut du, mut dv) = (std::mem::take(&mut self.du), std::mem::take(&mut self.dv));
        du.resize(self.u.len(), 0.0);
        dv.resize(self.v.len(), 0.0);
        self.gradient_into(&self.psi, &mut du, &mut dv, false);
        self.du = du;
        self.dv = dv;
    }

    /// Moves particles from cells holding more than twice the seeding count
    /// into interior fluid cells holding less than half of it (serial, in
    /// cell order: deterministic). The count is conserved.
    fn reseed(&mut self) {
        let ppc = self.params.particles_per_cell as usize;
        let (nx, ny, out) = (self.nx, self.ny, self.outside());
        let kind = &self.kind;
        let start = &self.cell_start;
        let count = |c: usize| (start[c + 1] - start[c]) as usize;
        let mut donors: Vec<usize> = Vec::new(); // sorted particle indices to move
        let mut need: Vec<(usize, usize)> = Vec::new(); // (cell, how many)
        for c in 0..nx * ny {
            let n = count(c);
            if kind[c] == FLUID && n > 2 * ppc {
                donors.extend(start[c] as usize + 2 * ppc..start[c + 1] as usize);
            }
            if kind[c] == FLUID && n < ppc.div_ceil(2) {
                let (i, j) = ((c % nx) as isize, (c / nx) as isize);
                let interior = (-1..=1)
                    .all(|dj| (-1..=1).all(|di| kind_at(kind, nx, ny, out, i + di, j + dj) != AIR));
                if interior {
                    need.push((c, ppc - n));
                }
            }
        }
        let mut di = 0;
        let mut moved = 0u32;
        'outer: for (c, k) in need {
            let (i, j) = (c % nx, c / nx);
            for m in 0..k {
                let Some(&p) = donors.get(di) else {
                    break 'outer;
                };
                di += 1;
                // A deterministic spot in the cell (hashed from cell and slot).
                let r = hash2(c as u32, m as u32);
                let x = self.origin + (Vec2::new(i as f32, j as f32) + 0.1 + r * 0.8) * self.h;
                if !self.free(x) {
                    continue;
                }
                self.particles.pos[p] = x;
                self.particles.vel[p] = self.velocity_at(x);
                if !self.cx.is_empty() {
                    self.cx[p] = Vec2::ZERO;
                    self.cy[p] = Vec2::ZERO;
                }
                moved += 1;
            }
        }
        self.stats.reseeded += moved;
    }

    // ---- measurements ---------------------------------------------------

    fn measure(&mut self) {
        self.sort();
        // Fluid cells from this sort (solids as classified).
        let start = &self.cell_start;
        self.kind
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(c, k)| {
                if *k != SOLID {
                    *k = if start[c + 1] > start[c] { FLUID } else { AIR };
                }
            });
        self.cell_weights();
        let (w, rest) = (&self.weight, self.rest_weight as f64);
        let h2 = (self.h * self.h) as f64;
        let volume = par::sum(w.len(), |c| (w[c] as f64 / rest).min(1.0)) * h2;
        self.stats.volume = volume;
        let v0 = *self.initial_volume.get_or_insert(volume);
        self.stats.volume_drift = if v0 > 0.0 { volume / v0 - 1.0 } else { 0.0 };
        let m = self.particle_mass() as f64;
        let (pos, vel, g) = (
            &self.particles.pos,
            &self.particles.vel,
            self.params.gravity,
        );
        self.stats.kinetic_energy =
            0.5 * m * par::sum(vel.len(), |i| vel[i].length_squared() as f64);
        self.stats.potential_energy = -m * par::sum(pos.len(), |i| g.dot(pos[i]) as f64);
        self.stats.max_speed = self.max_particle_speed();
    }
}

/// Splits an `nx`-wide cell-row buffer into bands of rows holding about
/// the same number of particles (by the sort's `start`), so the threads get
/// even shares however the fluid lies. Returns each band's first row and its
/// rows. A row's sum does not depend on the banding:
/// whichever band holds it adds the same particles in sorted order.
fn bands<'a, A>(start: &[u32], nx: usize, a: &'a mut [A]) -> Vec<(usize, &'a mut [A])> {
    let bounds = band_bounds(start, nx, a.len() / nx);
    bounds
        .iter()
        .zip(split_rows(a, nx, &bounds, false))
        .map(|(&(r0, _), a)| (r0, a))
        .collect()
}

/// A face component's `(values, valid flags)`.
type FacesMut<'a> = (&'a mut [f64], &'a mut [u8]);

/// A band's weight and momentum sums of one face component, with guard
/// columns (two left, three right) where taps past the ends land and are
/// dropped (the box walls are solid), so the taps carry no branches.
struct BandSums<'a> {
    r0: usize,
    rows: usize,
    fx: usize,
    w: &'a mut [f32],
    m: &'a mut [f32],
}

impl<'a> BandSums<'a> {
    const STRIDE_EXTRA: usize = 5;

    /// Floats per row of faces `fx` wide (weights and momenta).
    fn len(fx: usize) -> usize {
        2 * (fx + Self::STRIDE_EXTRA)
    }

    /// Zeroed sums over `buf` (`rows × len(fx)` floats).
    fn new(r0: usize, rows: usize, fx: usize, buf: &'a mut [f32]) -> Self {
        buf.fill(0.0);
        let (w, m) = buf.split_at_mut(rows * (fx + Self::STRIDE_EXTRA));
        Self { r0, rows, fx, w, m }
    }

    /// Adds a particle at node coordinates `p` carrying `value` (and the
    /// affine term `a · (x_face − x_p)` in cells for APIC).
    #[inline(always)]
    fn add<const QUAD: bool, const APIC: bool>(&mut self, mut p: Vec2, value: f32, a: Vec2) {
        let taps_n = if QUAD { 3 } else { 2 };
        let stride = self.fx + Self::STRIDE_EXTRA;
        // The grid may end up to half a cell short of the domain.
        p.x = p.x.clamp(-1.0, self.fx as f32);
        let (ix, wx) = taps::<QUAD>(p.x);
        let (iy, wy) = taps::<QUAD>(p.y);
        for (t, &wt) in wy.iter().enumerate().take(taps_n) {
            let r = iy + t as isize - self.r0 as isize;
            if r < 0 || r >= self.rows as isize {
                continue;
            }
            let base = r as usize * stride + (ix + 2) as usize;
            let (lw, lm) = (&mut self.w[base..][..3], &mut self.m[base..][..3]);
            for q in 0..taps_n {
                let w = wx[q] * wt;
                let mut m = value;
                if APIC {
                    m += a.x * ((ix + q as isize) as f32 - p.x)
                        + a.y * ((iy + t as isize) as f32 - p.y);
                }
                lw[q] += w;
                lm[q] += w * m;
            }
        }
    }

    /// Writes the averages (0 and invalid where no particle reached).
    fn finish(&self, out: &mut [f64], valid: &mut [u8]) {
        let (fx, stride) = (self.fx, self.fx + Self::STRIDE_EXTRA);
        for r in 0..self.rows {
            let (lw, lm) = (
                &self.w[r * stride + 2..][..fx],
                &self.m[r * stride + 2..][..fx],
            );
            let (o, ok) = (&mut out[r * fx..][..fx], &mut valid[r * fx..][..fx]);
            for i in 0..fx {
                if lw[i] > 0.0 {
                    o[i] = (lm[i] / lw[i]) as f64;
                    ok[i] = 1;
                } else {
                    o[i] = 0.0;
                    ok[i] = 0;
                }
            }
        }
    }
}

/// Row bands `[r0, r1)` covering the `rows` cell rows, holding about the
/// same number of particles each (by the sort's `start`).
fn band_bounds(start: &[u32], nx: usize, rows: usize) -> Vec<(usize, usize)> {
    let count = |r: usize| (start[(r + 1) * nx] - start[r * nx]) as usize;
    let total = start[rows * nx] as usize;
    let per = (total / (4 * rayon::current_num_threads())).max(2048);
    balanced_rows(rows, per, MIN_BAND, count)
}

/// Consecutive row ranges `[r0, r1)` covering `rows` rows, each closed once
/// its `cost` reaches `per` and it holds at least `min_rows` rows (the last
/// takes the rest): tasks of even work.
fn balanced_rows(
    rows: usize,
    per: usize,
    min_rows: usize,
    cost: impl Fn(usize) -> usize,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let (mut r0, mut acc) = (0, 0);
    for r in 0..rows {
        acc += cost(r);
        if r + 1 == rows || (acc >= per && r + 1 - r0 >= min_rows) {
            out.push((r0, r + 1));
            (r0, acc) = (r + 1, 0);
        }
    }
    out
}

/// Splits a `width`-wide row buffer at the bands (the last band takes
/// one row more when `extra` is set).
fn split_rows<'a, T>(
    buf: &'a mut [T],
    width: usize,
    bounds: &[(usize, usize)],
    extra: bool,
) -> Vec<&'a mut [T]> {
    let last = bounds.len() - 1;
    let lens = bounds
        .iter()
        .enumerate()
        .map(|(k, &(r0, r1))| (r1 - r0 + (extra && k == last) as usize) * width);
    split_lens(buf, lens)
}

/// Consecutive pieces of `buf` of the given lengths.
fn split_lens<T>(mut buf: &mut [T], lens: impl IntoIterator<Item = usize>) -> Vec<&mut [T]> {
    lens.into_iter()
        .map(|n| {
            let (head, tail) = std::mem::take(&mut buf).split_at_mut(n);
            buf = tail;
            head
        })
        .collect()
}

/// Rows `[lo, hi)` of a `width`-wide buffer with their row index.
fn rows_mut<T: Send>(
    buf: &mut [T],
    width: usize,
    (lo, hi): (usize, usize),
) -> impl IndexedParallelIterator<Item = (usize, &mut [T])> {
    buf[lo * width..hi * width]
        .par_chunks_mut(width)
        .with_min_len(ROWS_PER_TASK)
        .enumerate()
        .map(move |(k, row)| (lo + k, row))
}

/// Zeroes the rows of a `width`-wide buffer outside `[lo, hi)`.
fn zero_outside<T: Copy + Default>(buf: &mut [T], width: usize, (lo, hi): (usize, usize)) {
    buf[..lo * width].fill(T::default());
    buf[hi * width..].fill(T::default());
}

/// Kind of cell `(i, j)`; outside the grid, the edge's kind.
#[inline]
fn kind_at(kind: &[u8], nx: usize, ny: usize, outside: [u8; 4], i: isize, j: isize) -> u8 {
    if i < 0 {
        outside[0]
    } else if i >= nx as isize {
        outside[1]
    } else if j < 0 {
        outside[2]
    } else if j >= ny as isize {
        outside[3]
    } else {
        kind[j as usize * nx + i as usize]
    }
}

/// Kinds of the two cells a face of component `axis` separates (left/right
/// for `u`, below/above for `v`).
#[inline]
fn face_cells(
    kind: &[u8],
    nx: usize,
    ny: usize,
    outside: [u8; 4],
    axis: usize,
    i: isize,
    j: isize,
) -> (u8, u8) {
    let (di, dj) = if axis == 0 { (1, 0) } else { (0, 1) };
    (
        kind_at(kind, nx, ny, outside, i - di, j - dj),
        kind_at(kind, nx, ny, outside, i, j),
    )
}

/// `(Σ field, count)` over the 4-neighbours of face `f = (i, j)` in an
/// `fx × fy` face grid that `take` accepts.
#[inline]
fn masked_neighbours(
    field: &[f64],
    fx: usize,
    fy: usize,
    i: usize,
    j: usize,
    take: impl Fn(usize) -> bool,
) -> (f64, u32) {
    let f = j * fx + i;
    let mut sum = 0.0;
    let mut n = 0;
    let mut add = |g: usize| {
        if take(g) {
            sum += field[g];
            n += 1;
        }
    };
    if i > 0 {
        add(f - 1);
    }
    if i + 1 < fx {
        add(f + 1);
    }
    if j > 0 {
        add(f - fx);
    }
    if j + 1 < fy {
        add(f + fx);
    }
    (sum, n)
}

/// One layer of extrapolation: every invalid face with valid 4-neighbours
/// takes their mean and becomes valid.
fn extrapolate_layer(
    field: &mut Vec<f64>,
    valid: &mut Vec<u8>,
    (fx, fy): (usize, usize),
    (lo, hi): (usize, usize),
    tmp: &mut Vec<f64>,
    tmp_valid: &mut Vec<u8>,
) {
    tmp.resize(field.len(), 0.0);
    tmp_valid.resize(field.len(), 0);
    // Rows outside `[lo, hi)` keep their values (in both buffers).
    tmp[..lo * fx].copy_from_slice(&field[..lo * fx]);
    tmp[hi * fx..].copy_from_slice(&field[hi * fx..]);
    tmp_valid[..lo * fx].copy_from_slice(&valid[..lo * fx]);
    tmp_valid[hi * fx..].copy_from_slice(&valid[hi * fx..]);
    let (src, ok) = (&*field, &*valid);
    tmp[lo * fx..hi * fx]
        .par_chunks_mut(fx)
        .zip(tmp_valid[lo * fx..hi * fx].par_chunks_mut(fx))
        .with_min_len(ROWS_PER_TASK)
        .enumerate()
        .map(|(k, r)| (lo + k, r))
        .for_each(|(j, (row, vrow))| {
            for i in 0..fx {
                let f = j * fx + i;
                if ok[f] != 0 {
                    row[i] = src[f];
                    vrow[i] = 1;
                    continue;
                }
                let (sum, n) = masked_neighbours(src, fx, fy, i, j, |g| ok[g] != 0);
                if n > 0 {
                    row[i] = sum / n as f64;
                    vrow[i] = 1;
                } else {
                    row[i] = src[f];
                    vrow[i] = 0;
                }
            }
        });
    std::mem::swap(field, tmp);
    std::mem::swap(valid, tmp_valid);
}

/// Rest weight of a cell and the weights a full face / corner neighbour adds
/// (hat kernel, `k × k` particles per cell on the seeding lattice).
fn seed_weights(k: u32) -> (f32, f32, f32) {
    let offsets: Vec<f32> = (0..k).map(|a| (a as f32 + 0.5) / k as f32 - 0.5).collect();
    let hat = |r: f32| (1.0 - r.abs()).max(0.0);
    let own: f32 = offsets.iter().map(|&o| hat(o)).sum();
    let next: f32 = offsets.iter().map(|&o| hat(1.0 + o)).sum();
    let rest = (own + 2.0 * next) * (own + 2.0 * next);
    (rest, next * own, next * next)
}

/// Two numbers in [0, 1) from integers (a small deterministic hash).
fn hash2(a: u32, b: u32) -> Vec2 {
    let mut x = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B);
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    let y = x.wrapping_mul(0x846C_A68B);
    Vec2::new(
        (x >> 8) as f32 / (1u32 << 24) as f32,
        ((y ^ (y >> 16)) >> 8) as f32 / (1u32 << 24) as f32,
    )
}

#[cfg(test)]
mod tests {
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
        s.project(0.01);
        assert!(s.stats.residual <= 1e-8, "{}", s.stats.residual);
        assert!(s.stats.divergence < 1e-5, "{}", s.stats.divergence);
    }
}
