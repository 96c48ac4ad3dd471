//! Smoothed particle hydrodynamics.
//!
//! One neighbour search, one boundary model and one time-stepping loop serve
//! the pressure solvers ([`PressureSolver`]), one module each behind the small
//! [`model::PressureModel`] trait (its own buffers, its substep, its step bound):
//!
//! * **Clavet** double-density relaxation (Clavet, Beaudoin & Poulin 2005), the
//!   coursework's method done properly: SI units, a grid whose cells are ≥ h,
//!   each pair counted once per particle (gather, symmetric), linear and
//!   quadratic viscosity impulses, and CFL substeps.
//! * **Incompressible** SPH as IISPH (Ihmsen et al. 2014): a physical pressure
//!   field (the hydrostatic test checks `p = ρ₀ g H`), stopped on the mean density
//!   error (`tolerance`), with the same neighbour passes as Clavet. Walls enter
//!   through a flat "density map" (tabulated boundary volume) from each wall's
//!   parry2d distance.
//! * **PositionBased**: Position Based Fluids (Macklin & Müller 2013), density
//!   constraints projected on positions by Jacobi iterations, stopped on the
//!   largest compression; no stiffness, so no stiffness bound on the substep.
//! * **DivergenceFree**: DFSPH (Bender & Koschier 2015, 2017), a divergence solve
//!   and a constant-density solve on velocities over a per-substep pair list,
//!   stopped on the mean and the largest compression: the accurate setting.
//!
//! Stages, in the names used by the diagnostics (`fluid/sph/<stage>`):
//! `emit` (done by the Bevy layer), `predict`, `neighbours`, `density`,
//! `viscosity`, `divergence`, `pressure`, `integrate`, `walls`.

mod clavet;
mod divergence_free;
mod iisph;
mod model;
pub mod params;
mod position_based;
mod update;

pub use params::{
    ClavetParams, DivergenceFreeParams, IncompressibleParams, PositionBasedParams,
    PressureLinearSolver, PressureSolver, SphParams,
};

use crate::core::boundary::Boundaries;
use crate::core::error::ParamError;
use crate::core::grid::NeighbourGrid;
use crate::core::guard::{self, BadValue, BlowUp, Guarded, Probe, Snapshot};
use crate::core::kernel::CubicSpline;
use crate::core::limits::MAX_PARTICLES;
use crate::core::par;
use crate::core::particles::Particles;
use crate::core::substep::{CapRule, Substeps};
pub use crate::core::timing::Stage;
use crate::core::timing::StageTimes;
use glam::Vec2;
use model::{Fluid, Model};

crate::stages! {
    /// The SPH stages in run order; each is timed under `fluid/sph/<name>`.
    /// Clavet's viscosity impulses are part of its density pass (one
    /// neighbour loop), so its `viscosity` row shows as skipped.
    pub enum SphStage {
        /// Gravity and the position prediction (Clavet, position-based).
        Predict = "predict",
        /// Neighbour grid (counting sort) and the lane copies.
        Neighbours = "neighbours",
        /// Densities (Clavet: with the viscosity impulses; then pressures;
        /// position-based: with the multiplier step, once per iteration).
        Density = "density",
        /// Non-pressure accelerations (IISPH); XSPH and vorticity confinement
        /// (position-based).
        Viscosity = "viscosity",
        /// Divergence solve of the divergence-free solver.
        Divergence = "divergence",
        /// Pressure solve, relaxation displacement or position correction.
        Pressure = "pressure",
        /// Velocities and positions.
        Integrate = "integrate",
        /// Wall and domain collisions.
        Walls = "walls",
    }
}

/// What the last update measured.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SphStats {
    /// Substeps taken by the last update.
    pub substeps: u32,
    /// Substeps taken since the solver was created.
    pub total_substeps: u64,
    /// Length of the last substep (s).
    pub last_dt: f32,
    /// Mean neighbours per particle (self excluded).
    pub mean_neighbours: f32,
    /// Mean compression `max(0, ρ/ρ₀ − 1)` over particles, at the last substep.
    pub density_error_mean: f32,
    /// Largest compression.
    pub density_error_max: f32,
    /// Largest `|v| dt / h` of the last update.
    pub max_cfl: f32,
    /// Largest speed (m/s).
    pub max_speed: f32,
    /// Pressure iterations of the last substep (1 for Clavet).
    pub pressure_iterations: u32,
    /// Divergence-solve iterations of the last substep (divergence-free solver).
    pub divergence_iterations: u32,
    /// Pressure iterations summed over the last update.
    pub pressure_iterations_total: u32,
    /// `true` when `max_substeps` capped the last update (CFL not met).
    pub substeps_capped: bool,
    /// Substeps redone at a shorter step since the start (GMRES's `step_error`).
    pub rejected_substeps: u64,
    /// Particles removed because their state became non-finite (instability).
    pub nonfinite_removed: u64,
    /// The blow-up guard's report of the last update, if it tripped.
    pub blow_up: Option<BlowUp>,
    /// Updates that tripped the guard since the start.
    pub blow_ups: u64,
}

/// The SPH solver: particles, neighbour grid, boundaries, the shared per-particle
/// buffers and the selected pressure model with its own.
pub struct SphSolver {
    params: SphParams,
    /// Particle state.
    pub particles: Particles,
    /// Walls, domain and sinks.
    pub boundaries: Boundaries,
    grid: NeighbourGrid,
    kernel: CubicSpline,
    mass: f32,
    wall_speed: f32,
    // Per-particle buffers every model fills, kept in particle order.
    prev: Vec<Vec2>,
    dens: Vec<f32>,
    press: Vec<f32>,
    nbrs: Vec<u16>,
    // Permutation scratch (also the models' work buffers).
    sv: Vec<Vec2>,
    sf: Vec<f32>,
    su: Vec<u32>,
    model: Model,
    /// The state at the update's start and the per-stage probe of a replay (the blow-up guard).
    snapshot: Snapshot,
    /// The end state of a tripped update kept while it is replayed.
    result: Snapshot,
    probe: Probe,
    /// Fastest particle ever spawned (m/s): the guard's speed limit allows for it.
    inflow_speed: f32,
    /// [`Self::measured_compression`]'s wall table and grid, kept between calls.
    measure: Option<(crate::core::kernel::WallVolume, NeighbourGrid)>,
    /// Per-stage wall time of the last update.
    pub timers: StageTimes<SphStage>,
    /// Measurements of the last update.
    pub stats: SphStats,
}

impl SphSolver {
    /// A solver with no particles. Fails on invalid parameters.
    pub fn new(params: SphParams, boundaries: Boundaries) -> Result<Self, ParamError> {
        params.validate()?;
        let d = boundaries.domain;
        if !(d.min.is_finite() && d.max.is_finite() && d.max.x > d.min.x && d.max.y > d.min.y) {
            return Err(ParamError::new(
                "domain",
                (d.min, d.max),
                "finite corners with max > min on both axes (a non-empty box)",
            ));
        }
        let kernel = CubicSpline::new(params.smoothing_radius);
        Ok(Self {
            params,
            particles: Particles::default(),
            boundaries,
            grid: NeighbourGrid::default(),
            kernel,
            mass: params.particle_mass(),
            wall_speed: 0.0,
            prev: Vec::new(),
            dens: Vec::new(),
            press: Vec::new(),
            nbrs: Vec::new(),
            sv: Vec::new(),
            sf: Vec::new(),
            su: Vec::new(),
            model: Model::new(&params, &kernel),
            snapshot: Snapshot::default(),
            result: Snapshot::default(),
            probe: Probe::default(),
            inflow_speed: 0.0,
            measure: None,
            timers: StageTimes::default(),
            stats: SphStats::default(),
        })
    }

    /// Current parameters.
    pub fn params(&self) -> &SphParams {
        &self.params
    }

    /// Changes parameters at runtime (solver switch included). The buffers of
    /// a model no longer in use are freed.
    pub fn set_params(&mut self, params: SphParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        self.kernel = CubicSpline::new(params.smoothing_radius);
        self.mass = params.particle_mass();
        self.model.configure(&params, &self.kernel);
        self.measure = None;
        Ok(())
    }

    /// Adds a particle.
    pub fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        self.particles.push(pos, vel);
        self.inflow_speed = self.inflow_speed.max(vel.length());
    }

    /// Fills the rectangle `[min, max]`, clipped to the domain box, with
    /// particles on a square lattice at the spacing, outside the walls;
    /// visits at most [`MAX_PARTICLES`] lattice spots and stops at that many
    /// particles in all. Returns how many were added.
    pub fn fill_rect(&mut self, min: Vec2, max: Vec2, vel: Vec2) -> usize {
        // Only the part inside the domain box, and never past the particle
        // limit: a rectangle far larger than the box would otherwise loop
        // over (and allocate) particles the box drops at once.
        let d = self.boundaries.domain;
        let (min, max) = (min.max(d.min), max.min(d.max));
        if !(min.is_finite() && max.is_finite() && max.x > min.x && max.y > min.y) {
            return 0;
        }
        let s = self.params.particle_spacing;
        let nx = (((max.x - min.x) / s).floor() as f64).min(MAX_PARTICLES as f64) as usize;
        let ny = (((max.y - min.y) / s).floor() as f64).min(MAX_PARTICLES as f64) as usize;
        let room = MAX_PARTICLES.saturating_sub(self.particles.len());
        let (mut added, mut visited) = (0, 0);
        'fill: for j in 0..ny {
            for i in 0..nx {
                if added == room || visited == MAX_PARTICLES {
                    break 'fill;
                }
                visited += 1;
                let p = min + Vec2::new((i as f32 + 0.5) * s, (j as f32 + 0.5) * s);
                if self.boundaries.inside_count(p) == 0 {
                    self.spawn(p, vel);
                    added += 1;
                }
            }
        }
        added
    }

    /// Relaxes the particle arrangement in place: `iterations` damped substeps
    /// without gravity, velocities zeroed at the end. Used after filling blocks so a
    /// scene starts at its elastic rest state rather than bursting at t = 0.
    pub fn relax(&mut self, iterations: u32) {
        let gravity = self.params.gravity;
        self.params.gravity = Vec2::ZERO;
        for _ in 0..iterations {
            let dt = self.stable_dt(self.max_speed()).min(0.01);
            self.substep(dt);
            // Critically damped: keep half the velocity so the packing converges fast.
            self.particles.vel.iter_mut().for_each(|v| *v *= 0.5);
        }
        self.particles.vel.fill(Vec2::ZERO);
        self.params.gravity = gravity;
        self.timers.reset();
    }

    /// Density of each particle at the last substep (kg/m³ for the incompressible
    /// solver, ρ₀·ρ/ρ_rest for Clavet), in particle order.
    pub fn densities(&self) -> Vec<f32> {
        match self.model.get().density_scale(&self.params) {
            None => self.dens.clone(),
            Some(k) => self.dens.iter().map(|d| d * k).collect(),
        }
    }

    /// Compression of the current positions, measured the same way for every
    /// solver: `ρ_i = m Σ_j W_ij + ρ₀ V_b` (cubic spline, walls as a continued
    /// lattice), returns `(mean, max)` of `max(0, ρ_i/ρ₀ − 1)`. One neighbour
    /// sort and pass; for tests and benchmarks, outside their timed regions.
    pub fn measured_compression(&mut self) -> (f32, f32) {
        let p = self.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, self.mass);
        let kernel = self.kernel;
        let (table, grid) = self.measure.get_or_insert_with(|| {
            (
                crate::core::kernel::WallVolume::new(&kernel, p.particle_spacing),
                NeighbourGrid::default(),
            )
        });
        let b = &self.boundaries;
        let pos = &self.particles.pos;
        grid.build(b.domain.min, b.domain.max, h, pos, |_| false);
        let mut sorted = pos.clone();
        grid.permute(&mut sorted, &mut Vec::new());
        let n = sorted.len();
        if n == 0 {
            return (0.0, 0.0);
        }
        let (table, grid) = (&*table, &*grid);
        let err = |i: usize| {
            let mut sum = kernel.w(0.0);
            grid.for_each_neighbour(&sorted, i, h * h, |_, _, r2| sum += kernel.w(r2.sqrt()));
            let (vb, _, _, _) = b.wall_volume(sorted[i], table, h, Vec2::ZERO);
            ((m * sum + rho0 * vb) / rho0 - 1.0).max(0.0)
        };
        let mut errs = vec![0.0f32; n];
        par::gather(&mut errs, err);
        let mean = par::sum(n, |i| errs[i] as f64) / n as f64;
        (mean as f32, par::max(n, |i| errs[i]))
    }

    /// Pressure of each particle at the last substep (Pa for the incompressible solver).
    pub fn pressures(&self) -> &[f32] {
        &self.press
    }

    /// The kernel support radius.
    pub fn smoothing_radius(&self) -> f32 {
        self.params.smoothing_radius
    }

    /// Bytes held by all solver buffers.
    pub fn memory_bytes(&self) -> usize {
        self.particles.memory_bytes()
            + self.grid.memory_bytes()
            + (self.prev.capacity() + self.sv.capacity()) * 8
            + (self.dens.capacity() + self.press.capacity() + self.sf.capacity()) * 4
            + self.nbrs.capacity() * 2
            + self.su.capacity() * 4
            + self.model.get().memory_bytes()
            + self.snapshot.memory_bytes()
            + self.result.memory_bytes()
    }

    /// Largest particle speed.
    fn max_speed(&self) -> f32 {
        par::max_norm(&self.particles.vel)
    }

    /// Largest stable substep for particles no faster than `vmax`: the CFL
    /// bound, then the model's own.
    fn stable_dt(&self, vmax: f32) -> f32 {
        let p = &self.params;
        // Moving walls count: they must not cross more than cfl·h per substep either.
        let vmax = vmax.max(self.wall_speed);
        let dt = p.cfl * p.smoothing_radius / vmax.max(1e-6);
        self.model.get().stable_dt(p, dt)
    }

    /// Advances the simulation by `dt`, in as many substeps as the CFL bound needs.
    /// Colliders move from their `prev` to their `pose` over the update.
    pub fn step(&mut self, dt: f32) -> Result<(), ParamError> {
        par::run(|| self.step_inner(dt))
    }

    fn step_inner(&mut self, dt: f32) -> Result<(), ParamError> {
        crate::core::error::check_dt(dt)?;
        self.timers.reset();
        self.stats.blow_up = None;
        // Non-finite input (set through the API) is dropped and counted, not
        // taken for a blow-up.
        self.remove_nonfinite();
        self.wall_speed = self.boundaries.max_wall_speed(dt);
        let p = self.params;
        let d = self.boundaries.domain;
        let limit = guard::speed_limit(
            p.gravity,
            (d.max - d.min).length(),
            self.inflow_speed,
            self.wall_speed,
            p.smoothing_radius,
            dt,
        );
        self.snapshot.save(&self.particles, &[&self.press], &[]);
        self.snapshot.counter = self.stats.nonfinite_removed;
        if let Some(what) = self.run_substeps(dt, p.min_substeps, limit, false) {
            self.stats.blow_up = Some(guard::recover(self, dt, what, limit));
            self.stats.blow_ups += 1;
        }
        for c in &mut self.boundaries.colliders {
            c.prev = c.pose;
        }
        self.wall_speed = 0.0;
        self.boundaries.set_substep(0.0, 1.0, 0.0);
        self.stats.total_substeps += self.stats.substeps as u64;
        Ok(())
    }
}

impl Guarded for SphSolver {
    /// The particles and pressures of the update's start; the models' other
    /// warm starts are dropped (they may hold the blow-up's values).
    fn restore_snapshot(&mut self) {
        self.snapshot
            .restore(&mut self.particles, &mut [&mut self.press], &mut []);
        self.stats.nonfinite_removed = self.snapshot.counter;
        self.prev.clear();
        self.model.get_mut().forget();
    }

    fn keep_result(&mut self) {
        self.result.save(&self.particles, &[&self.press], &[]);
        self.result.counter = self.stats.substeps as u64;
    }

    fn restore_result(&mut self) {
        self.result
            .restore(&mut self.particles, &mut [&mut self.press], &mut []);
        self.stats.substeps = self.result.counter as u32;
        self.prev.clear();
        self.model.get_mut().forget();
    }

    fn probe_mut(&mut self) -> &mut Probe {
        &mut self.probe
    }

    fn particles(&self) -> &Particles {
        &self.particles
    }

    fn substeps_taken(&self) -> u32 {
        self.stats.substeps
    }

    fn substep_bounds(&self) -> (u32, u32) {
        (self.params.min_substeps, self.params.max_substeps)
    }

    /// Non-finite values (the particles removed after a substep) or a speed
    /// over `limit` trip it.
    fn run_substeps(
        &mut self,
        dt: f32,
        min_substeps: u32,
        limit: f32,
        stop: bool,
    ) -> Option<BadValue> {
        let p = self.params;
        let mut n = 0u32;
        let mut max_cfl = 0.0f32;
        let mut iters = 0u32;
        let mut tripped = None;
        let mut steps = Substeps::new(dt, min_substeps, p.max_substeps, CapRule::BeforeSplit);
        // The speed measured after each substep bounds the next one.
        let mut vmax = self.max_speed();
        while steps.remaining() {
            let sub = steps.next(self.stable_dt(vmax));
            self.boundaries.set_substep(sub.from, sub.to, sub.dt);
            self.probe.substep = n;
            self.probe.dt = sub.dt;
            // Past the cap the CFL bound cannot be met by shorter steps: the
            // displacement per substep is bounded instead.
            let speed_cap = if sub.capped {
                p.cfl * p.smoothing_radius / sub.dt
            } else {
                f32::INFINITY
            };
            let removed = self.stats.nonfinite_removed;
            if !self.try_substep(sub.dt, sub.dt > steps.min_dt(), speed_cap) {
                // Rejected before it moved anything: the model bounds the retry.
                self.stats.rejected_substeps += 1;
                continue;
            }
            steps.take(&sub);
            vmax = self.max_speed();
            max_cfl = max_cfl.max(vmax * sub.dt / p.smoothing_radius);
            iters += self.stats.pressure_iterations;
            n += 1;
            self.stats.last_dt = sub.dt;
            self.stats.max_speed = vmax;
            if tripped.is_none() {
                tripped = guard::trip(self.stats.nonfinite_removed - removed, vmax, limit);
            }
            if stop && (tripped.is_some() || self.probe.first.is_some()) {
                break;
            }
        }
        self.stats.substeps_capped = steps.capped();
        self.stats.substeps = n;
        self.stats.max_cfl = max_cfl;
        self.stats.pressure_iterations_total = iters;
        tripped
    }
}

impl SphSolver {
    /// One substep of length `dt` with the selected solver.
    pub fn substep(&mut self, dt: f32) {
        self.try_substep(dt, false, f32::INFINITY);
    }

    /// One substep, unless `may_reject` and the model finds `dt` too long
    /// (then nothing has moved and it returns false). `speed_cap` bounds the
    /// speeds where `max_substeps` binds (`cfl h / Δt`).
    fn try_substep(&mut self, dt: f32, may_reject: bool, speed_cap: f32) -> bool {
        let (model, mut fluid) = self.split();
        if !model
            .get_mut()
            .substep(&mut fluid, dt, may_reject, speed_cap)
        {
            return false;
        }
        self.remove_nonfinite();
        true
    }

    /// The model and the shared state it works on, borrowed apart.
    fn split(&mut self) -> (&mut Model, Fluid<'_>) {
        (
            &mut self.model,
            Fluid {
                params: &self.params,
                particles: &mut self.particles,
                boundaries: &self.boundaries,
                grid: &mut self.grid,
                kernel: self.kernel,
                mass: self.mass,
                prev: &mut self.prev,
                dens: &mut self.dens,
                press: &mut self.press,
                nbrs: &mut self.nbrs,
                sv: &mut self.sv,
                sf: &mut self.sf,
                su: &mut self.su,
                timers: &mut self.timers,
                stats: &mut self.stats,
                probe: &mut self.probe,
            },
        )
    }

    /// Drops particles whose state went non-finite and counts them (never silent).
    fn remove_nonfinite(&mut self) {
        let parts = &self.particles;
        let bad = par::count(parts.len(), |i| {
            !(parts.pos[i].is_finite() && parts.vel[i].is_finite())
        });
        if bad == 0 {
            return;
        }
        self.stats.nonfinite_removed += bad as u64;
        let keep: Vec<usize> = (0..parts.len())
            .filter(|&i| parts.pos[i].is_finite() && parts.vel[i].is_finite())
            .collect();
        let p = &mut self.particles;
        p.pos = keep.iter().map(|&i| p.pos[i]).collect();
        p.vel = keep.iter().map(|&i| p.vel[i]).collect();
        p.id = keep.iter().map(|&i| p.id[i]).collect();
        self.prev.clear();
        self.press.clear();
    }
}
