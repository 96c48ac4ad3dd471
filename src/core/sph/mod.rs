//! Smoothed particle hydrodynamics.
//!
//! One neighbour search, one boundary model and one time-stepping loop serve
//! two pressure solvers ([`PressureSolver`]):
//!
//! * **Clavet** double-density relaxation (Clavet, Beaudoin & Poulin 2005), the
//!   coursework's method done properly: SI units, a grid whose cells are ≥ h,
//!   each pair counted once per particle (gather, symmetric), linear and
//!   quadratic viscosity impulses, and CFL substeps.
//! * **Incompressible** SPH as IISPH (Ihmsen et al. 2014). Chosen over DFSPH and
//!   PBF because it yields a physical pressure field (the hydrostatic test checks
//!   `p = ρ₀ g H`), its convergence criterion is the mean density error that the
//!   knob `tolerance` exposes, it needs one solve per step (DFSPH needs two), and
//!   it keeps the same neighbour passes as Clavet. Walls enter through a flat
//!   "density map" (tabulated boundary volume) from each wall's parry2d distance.
//!
//! Stages, in the names used by the diagnostics (`fluid/sph/<stage>`):
//! `emit` (done by the Bevy layer), `neighbours`, `density`, `viscosity`,
//! `pressure`, `integrate`, `walls`.

mod clavet;
mod iisph;
pub mod params;
mod update;

pub use params::{
    ClavetParams, IncompressibleParams, PressureLinearSolver, PressureSolver, SphParams,
};

use crate::core::boundary::Boundaries;
use crate::core::error::ParamError;
use crate::core::grid::NeighbourGrid;
use crate::core::kernel::{CubicSpline, WallTable, WallVolume};
use crate::core::par;
use crate::core::particles::Particles;
use crate::core::substep::{CapRule, Substeps};
pub use crate::core::timing::Stage;
use crate::core::timing::StageTimes;
use glam::Vec2;

crate::stages! {
    /// The SPH stages in run order; each is timed under `fluid/sph/<name>`.
    /// Clavet's viscosity impulses are part of its density pass (one
    /// neighbour loop), so its `viscosity` row shows as skipped.
    pub enum SphStage {
        /// Gravity and the position prediction (Clavet).
        Predict = "predict",
        /// Neighbour grid (counting sort) and the lane copies.
        Neighbours = "neighbours",
        /// Densities (Clavet: with the viscosity impulses; then pressures).
        Density = "density",
        /// Non-pressure accelerations (IISPH).
        Viscosity = "viscosity",
        /// Pressure solve or relaxation displacement.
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
    /// Pressure iterations summed over the last update.
    pub pressure_iterations_total: u32,
    /// `true` when `max_substeps` capped the last update (CFL not met).
    pub substeps_capped: bool,
    /// Substeps redone at a shorter step since the start (GMRES's `step_error`).
    pub rejected_substeps: u64,
    /// Particles removed because their state became non-finite (instability).
    pub nonfinite_removed: u64,
}

/// The SPH solver: particles, neighbour grid, boundaries and scratch buffers.
pub struct SphSolver {
    params: SphParams,
    /// Particle state.
    pub particles: Particles,
    /// Walls, domain and sinks.
    pub boundaries: Boundaries,
    grid: NeighbourGrid,
    kernel: CubicSpline,
    wall_volume: Option<WallVolume>,
    /// Clavet walls: ghost-row `Σq³` (near density) and `Σq² cos` (near push).
    clavet_walls: WallTable,
    clavet_rest: f32,
    mass: f32,
    clavet_weight: f32,
    wall_speed: f32,
    /// Substep cap learnt from the pressure solve: halved when it fails to
    /// converge within `max_iterations`, grown again while it converges easily.
    solve_dt: f32,
    /// Largest row sum `Σ_j c_ij` of the explicit viscosity operator at the last
    /// substep (1/s): bounds its stable step (GMRES setting).
    visc_rate: f32,
    // Per-particle scratch, kept in particle order.
    prev: Vec<Vec2>,
    dens: Vec<f32>,
    press: Vec<f32>,
    nbrs: Vec<u16>,
    // Clavet only.
    near: Vec<f32>,
    near_press: Vec<f32>,
    dv: Vec<Vec2>,
    /// Lane copies (structs of arrays, padded by a chunk of lanes) that the
    /// neighbour kernels read eight at a time: x, y and two values
    /// (velocity in the first pass, pressures in the second).
    lanes: [Vec<f32>; 4],
    // Incompressible only.
    vadv: Vec<Vec2>,
    aii: Vec<f32>,
    src: Vec<f32>,
    ap: Vec<f32>,
    accp: Vec<Vec2>,
    bgrad: Vec<Vec2>,
    krylov: iisph::PressureKrylov,
    // Permutation scratch.
    sv: Vec<Vec2>,
    sf: Vec<f32>,
    su: Vec<u32>,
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
        let mut s = Self {
            params,
            particles: Particles::default(),
            boundaries,
            grid: NeighbourGrid::default(),
            kernel: CubicSpline::new(params.smoothing_radius),
            wall_volume: None,
            clavet_walls: clavet_wall_table(&params),
            clavet_rest: params.clavet_rest_density(),
            mass: params.particle_mass(),
            clavet_weight: params.clavet_lattice_weight(),
            wall_speed: 0.0,
            solve_dt: f32::INFINITY,
            visc_rate: 0.0,
            prev: Vec::new(),
            dens: Vec::new(),
            press: Vec::new(),
            nbrs: Vec::new(),
            near: Vec::new(),
            near_press: Vec::new(),
            dv: Vec::new(),
            vadv: Vec::new(),
            aii: Vec::new(),
            src: Vec::new(),
            ap: Vec::new(),
            accp: Vec::new(),
            bgrad: Vec::new(),
            krylov: Default::default(),
            sv: Vec::new(),
            sf: Vec::new(),
            su: Vec::new(),
            lanes: Default::default(),
            timers: StageTimes::default(),
            stats: SphStats::default(),
        };
        s.set_params(params)?;
        Ok(s)
    }

    /// Current parameters.
    pub fn params(&self) -> &SphParams {
        &self.params
    }

    /// Changes parameters at runtime (solver switch included). Buffers of the
    /// solver no longer in use are freed.
    pub fn set_params(&mut self, params: SphParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        self.kernel = CubicSpline::new(params.smoothing_radius);
        self.clavet_rest = params.clavet_rest_density();
        self.mass = params.particle_mass();
        self.clavet_walls = clavet_wall_table(&params);
        self.clavet_weight = params.clavet_lattice_weight();
        match params.solver {
            PressureSolver::Clavet => {
                self.wall_volume = None;
                self.krylov.clear();
                for v in [&mut self.vadv, &mut self.accp, &mut self.bgrad] {
                    *v = Vec::new();
                }
                for v in [&mut self.aii, &mut self.src, &mut self.ap] {
                    *v = Vec::new();
                }
            }
            PressureSolver::Incompressible => {
                self.wall_volume = Some(WallVolume::new(&self.kernel, params.particle_spacing));
                self.visc_rate = lattice_viscous_rate(&params, &self.kernel);
                if params.incompressible.linear_solver == PressureLinearSolver::Jacobi {
                    self.krylov.clear();
                }
                self.near = Vec::new();
                self.near_press = Vec::new();
                self.dv = Vec::new();
            }
        }
        Ok(())
    }

    /// Adds a particle.
    pub fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        self.particles.push(pos, vel);
    }

    /// Fills the rectangle `[min, max]` with particles on a square lattice at the spacing.
    pub fn fill_rect(&mut self, min: Vec2, max: Vec2, vel: Vec2) -> usize {
        let s = self.params.particle_spacing;
        let nx = ((max.x - min.x) / s).floor().max(0.0) as usize;
        let ny = ((max.y - min.y) / s).floor().max(0.0) as usize;
        for j in 0..ny {
            for i in 0..nx {
                let p = min + Vec2::new((i as f32 + 0.5) * s, (j as f32 + 0.5) * s);
                if self.boundaries.inside_count(p) == 0 {
                    self.spawn(p, vel);
                }
            }
        }
        nx * ny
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
        match self.params.solver {
            PressureSolver::Incompressible => self.dens.clone(),
            PressureSolver::Clavet => {
                let k = self.params.density / self.clavet_rest;
                self.dens.iter().map(|d| d * k).collect()
            }
        }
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
        let v2 = |v: &Vec<Vec2>| v.capacity() * 8;
        let f = |v: &Vec<f32>| v.capacity() * 4;
        self.particles.memory_bytes()
            + self.grid.memory_bytes()
            + v2(&self.prev)
            + v2(&self.dv)
            + v2(&self.vadv)
            + v2(&self.accp)
            + v2(&self.bgrad)
            + v2(&self.sv)
            + f(&self.dens)
            + f(&self.press)
            + f(&self.near)
            + f(&self.near_press)
            + f(&self.aii)
            + f(&self.src)
            + f(&self.ap)
            + f(&self.sf)
            + self.lanes.iter().map(f).sum::<usize>()
            + self.nbrs.capacity() * 2
            + self.su.capacity() * 4
            + self.krylov.memory_bytes()
    }

    /// Largest particle speed.
    fn max_speed(&self) -> f32 {
        let vel = &self.particles.vel;
        par::max(vel.len(), |i| vel[i].length())
    }

    /// Largest stable substep for particles no faster than `vmax`.
    fn stable_dt(&self, vmax: f32) -> f32 {
        let p = &self.params;
        let h = p.smoothing_radius;
        // Moving walls count: they must not cross more than cfl·h per substep either.
        let vmax = vmax.max(self.wall_speed);
        let mut dt = p.cfl * h / vmax.max(1e-6);
        match p.solver {
            PressureSolver::Clavet => {
                // Stiffness bound: a neighbour shift δ changes ρ by ~2Sδ/h and moves the
                // particle back by dt²·k·S·(2Sδ/h); keep that gain below 1.
                let k = p.clavet.stiffness + p.clavet.near_stiffness;
                if k > 0.0 {
                    let s = self.clavet_weight.max(1.0);
                    dt = dt.min(p.cfl * (h / (2.0 * k)).sqrt() / s);
                }
            }
            PressureSolver::Incompressible => {
                let ip = &p.incompressible;
                if ip.viscosity > 0.0 {
                    dt = dt.min(if ip.linear_solver == PressureLinearSolver::Gmres {
                        // Explicit viscosity is stable while Δt λ_max ≤ 2; Gershgorin bounds
                        // λ_max by twice the largest row sum (`visc_rate`). The lattice rule
                        // below lets surface zig-zag modes, which no pressure resists, grow.
                        1.0 / self.visc_rate.max(1e-12)
                    } else {
                        // Jacobi keeps the lattice rule: its mean-compression stop loosens
                        // as Δt shrinks, and the shorter steps above destabilise it.
                        0.03 * h * h / ip.viscosity
                    });
                }
                // Gravity alone must not carry a particle across cfl·h in one step.
                let g = p.gravity.length();
                if g > 0.0 {
                    dt = dt.min((p.cfl * h / g).sqrt());
                }
                dt = dt.min(self.solve_dt);
            }
        }
        dt
    }

    /// Advances the simulation by `dt`, in as many substeps as the CFL bound needs.
    /// Colliders move from their `prev` to their `pose` over the update.
    pub fn step(&mut self, dt: f32) -> Result<(), ParamError> {
        par::run(|| self.step_inner(dt))
    }

    fn step_inner(&mut self, dt: f32) -> Result<(), ParamError> {
        crate::core::error::check_dt(dt)?;
        self.timers.reset();
        self.wall_speed = self.boundaries.max_wall_speed(dt);
        let p = self.params;
        let mut n = 0u32;
        let mut max_cfl = 0.0f32;
        let mut iters = 0u32;
        let mut steps = Substeps::new(dt, p.min_substeps, p.max_substeps, CapRule::BeforeSplit);
        // The speed measured after each substep bounds the next one.
        let mut vmax = self.max_speed();
        while steps.remaining() {
            let sub = steps.next(self.stable_dt(vmax));
            self.boundaries.set_substep(sub.from, sub.to, sub.dt);
            // Past the cap the CFL bound cannot be met by shorter steps: the
            // displacement per substep is bounded instead.
            let speed_cap = if sub.capped {
                p.cfl * p.smoothing_radius / sub.dt
            } else {
                f32::INFINITY
            };
            if !self.try_substep(sub.dt, sub.dt > steps.min_dt(), speed_cap) {
                // Rejected before it moved anything: `solve_dt` now bounds the retry.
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
        }
        self.stats.substeps_capped = steps.capped();
        for c in &mut self.boundaries.colliders {
            c.prev = c.pose;
        }
        self.wall_speed = 0.0;
        self.boundaries.set_substep(0.0, 1.0, 0.0);
        self.stats.substeps = n;
        self.stats.total_substeps += n as u64;
        self.stats.max_cfl = max_cfl;
        self.stats.pressure_iterations_total = iters;
        Ok(())
    }

    /// One substep of length `dt` with the selected solver.
    pub fn substep(&mut self, dt: f32) {
        self.try_substep(dt, false, f32::INFINITY);
    }

    /// One substep, unless `may_reject` and the solver finds `dt` too long
    /// (then nothing has moved and it returns false). `speed_cap` bounds the
    /// speeds where `max_substeps` binds (`cfl h / Δt`; GMRES setting only).
    fn try_substep(&mut self, dt: f32, may_reject: bool, speed_cap: f32) -> bool {
        match self.params.solver {
            PressureSolver::Clavet => self.clavet_substep(dt),
            PressureSolver::Incompressible => {
                if !self.iisph_substep(dt, may_reject, speed_cap) {
                    return false;
                }
            }
        }
        self.remove_nonfinite();
        true
    }

    /// Builds the grid, drops dead particles and reorders every live buffer.
    fn sort(&mut self) {
        let timers = &mut self.timers;
        let grid = &mut self.grid;
        let parts = &mut self.particles;
        let b = &self.boundaries;
        let d = b.domain;
        let h = self.params.smoothing_radius;
        let (sv, sf, su) = (&mut self.sv, &mut self.sf, &mut self.su);
        let prev = &mut self.prev;
        let press = &mut self.press;
        timers.time(SphStage::Neighbours, || {
            let pos = &parts.pos;
            grid.build(d.min, d.max, h, pos, |i| b.is_dead(pos[i]));
            grid.permute(&mut parts.pos, sv);
            grid.permute(&mut parts.vel, sv);
            grid.permute(&mut parts.id, su);
            if prev.len() == grid.order_len() {
                grid.permute(prev, sv);
            }
            if press.len() == grid.order_len() {
                grid.permute(press, sf);
            } else {
                press.clear();
                press.resize(parts.pos.len(), 0.0);
            }
        });
        let n = self.particles.len();
        self.prev.resize(n, Vec2::ZERO);
        self.press.resize(n, 0.0);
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

/// Mean neighbour count and density error from the density pass's buffers.
/// IISPH's viscous row sum `8ν Σ_j (m/ρ_j) (−W'(r)) r / (r² + ε)` on the
/// square lattice at rest (the estimate before a substep has measured it).
fn lattice_viscous_rate(p: &SphParams, kernel: &CubicSpline) -> f32 {
    let (s, h) = (p.particle_spacing, p.smoothing_radius);
    let eps = iisph::viscosity_eps(h);
    let sum =
        crate::core::kernel::lattice_sum(s, h, |r| (-kernel.dw(r) * r / (r * r + eps)) as f64);
    8.0 * p.incompressible.viscosity * s * s * sum as f32
}

fn density_stats(stats: &mut SphStats, nb: &[u16], dens: &[f32], rest: f32) {
    let n = dens.len();
    if n == 0 {
        stats.mean_neighbours = 0.0;
        stats.density_error_mean = 0.0;
        stats.density_error_max = 0.0;
        return;
    }
    stats.mean_neighbours = (par::sum(n, |i| nb[i] as f64) / n as f64) as f32;
    let err = |i: usize| (dens[i] / rest - 1.0).max(0.0);
    stats.density_error_mean = (par::sum(n, |i| err(i) as f64) / n as f64) as f32;
    stats.density_error_max = par::max(n, err);
}

fn clavet_wall_table(p: &SphParams) -> WallTable {
    let h = p.smoothing_radius;
    WallTable::new(p.particle_spacing, h, 2, |ch, r, cos| {
        let q = 1.0 - r / h;
        if ch == 0 { q * q * q } else { q * q * cos }
    })
}

/// A deterministic unit direction for two coincident particles, opposite for
/// the two members of the pair so they separate.
#[inline]
fn coincident_dir(id_i: u32, id_j: u32) -> Vec2 {
    let (a, b) = if id_i < id_j {
        (id_i, id_j)
    } else {
        (id_j, id_i)
    };
    let hsh = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B);
    let ang = (hsh >> 8) as f32 * (std::f32::consts::TAU / (1u32 << 24) as f32);
    let d = Vec2::from_angle(ang);
    if id_i < id_j { d } else { -d }
}
