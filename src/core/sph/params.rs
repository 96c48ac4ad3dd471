//! SPH parameters, their defaults and their validation.

use crate::core::error::{ParamError, check_min, check_open, check_range};
use crate::core::kernel::{CubicSpline, lattice_sum};
use crate::core::limits::{MAX_ACCELERATION, check_length, check_magnitude};
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// Largest `smoothing_radius / particle_spacing`.
pub const MAX_KERNEL_RATIO: f32 = 8.0;
/// Largest `smoothing_radius / particle_spacing` of the incompressible
/// (IISPH) solver: at 3× both its solves blow up on a 0.3 m dam break (the
/// blow-up guard trips; `examples/limits.rs`), the divergence-free solver
/// holds to 8×.
pub const MAX_IISPH_KERNEL_RATIO: f32 = 2.5;
/// Largest Clavet stiffness (`stiffness`, `near_stiffness`): beyond it the
/// stiffness bound asks for more substeps than `max_substeps` allows.
pub const MAX_STIFFNESS: f32 = 1e6;

/// Which pressure solver a scene uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum PressureSolver {
    /// Clavet et al. 2005 double-density relaxation: fast, visually lively,
    /// compressible (its stiffness sets the density error).
    #[default]
    Clavet,
    /// Implicit incompressible SPH (Ihmsen et al. 2014): iterates a pressure
    /// Poisson equation until the mean density error falls below `tolerance`.
    Incompressible,
    /// Position Based Fluids (Macklin & Müller 2013): density constraints
    /// projected on positions by a few Jacobi iterations per substep, with
    /// warm-started multipliers. Stable at a few substeps per 1/60 s: the
    /// real-time setting.
    PositionBased,
    /// Divergence-free SPH (Bender & Koschier 2015, 2017): a divergence solve
    /// and a constant-density solve per substep, on velocities, warm-started
    /// and stopped on both the mean and the largest density error: the
    /// accurate incompressible setting.
    DivergenceFree,
}

/// How the incompressible solver solves its pressure equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum PressureLinearSolver {
    /// IISPH's relaxed Jacobi from half the last pressure, stopped on the mean
    /// compression (`tolerance`): cheap iterations, but blind to smooth pressure
    /// errors (a settled column's floor pressure swings ±25 % step to step).
    #[default]
    Jacobi,
    /// Restarted GMRES on the active set (particles under pressure), projected
    /// onto `p ≥ 0`, from the full last pressure, stopped on the relative
    /// residual (`residual`) as well as `tolerance`. Removes smooth errors in tens
    /// of iterations: the accurate setting (hydrostatic columns at rest).
    Gmres,
}

/// Clavet double-density relaxation parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClavetParams {
    /// `k` in `P = k (ρ − ρ₀)`, m/s² (ρ is Clavet's dimensionless number density).
    pub stiffness: f32,
    /// `k_near` in `P_near = k_near ρ_near`, m/s².
    pub near_stiffness: f32,
    /// Rest number density `ρ₀ = Σ q²`; `None` = the value of a square lattice at the particle spacing.
    pub rest_density: Option<f32>,
    /// Linear viscosity σ (1/s).
    pub linear_viscosity: f32,
    /// Quadratic viscosity β (s/m).
    pub quadratic_viscosity: f32,
}

impl Default for ClavetParams {
    fn default() -> Self {
        Self {
            stiffness: 200.0,
            near_stiffness: 20.0,
            rest_density: None,
            linear_viscosity: 2.0,
            quadratic_viscosity: 0.5,
        }
    }
}

/// Implicit incompressible SPH parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IncompressibleParams {
    /// Kinematic viscosity ν (m²/s); 0 skips the viscosity stage.
    pub viscosity: f32,
    /// Target mean compression `mean(max(0, ρ/ρ₀ − 1))`, e.g. 0.001 = 0.1 %.
    pub tolerance: f32,
    /// Iteration cap of the pressure solve.
    pub max_iterations: u32,
    /// Iterations always done (IISPH needs ≥ 2 for a meaningful error).
    pub min_iterations: u32,
    /// Relaxed-Jacobi factor ω in (0, 1] (Jacobi only).
    pub relaxation: f32,
    /// Linear solver of the pressure equation.
    pub linear_solver: PressureLinearSolver,
    /// GMRES only: target `‖b − A p‖₂ / ‖b‖₂` in (0, 1).
    pub residual: f32,
    /// GMRES only: largest compression `max(ρ/ρ₀ − 1)` that a substep may leave
    /// once it has moved the particles, in (0, 1). The solve predicts the density
    /// to first order in Δt; a substep whose moved particles exceed this is redone
    /// at a shorter step (down to the substep cap).
    pub step_error: f32,
}

impl Default for IncompressibleParams {
    fn default() -> Self {
        Self {
            viscosity: 1e-3,
            tolerance: 1e-3,
            max_iterations: 100,
            min_iterations: 2,
            relaxation: 0.5,
            linear_solver: PressureLinearSolver::Jacobi,
            residual: 3e-3,
            step_error: 1e-2,
        }
    }
}

/// Position Based Fluids parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PositionBasedParams {
    /// Most Jacobi iterations of the density constraints per substep.
    pub iterations: u32,
    /// The iterations stop once the largest compression `max(ρ/ρ₀ − 1)` is
    /// below this (0.01 = 1 %); 0 runs all `iterations`.
    pub max_density_error: f32,
    /// Constraint-force mixing ε of Macklin & Müller, as a fraction of a full
    /// neighbourhood's `Σ|∇C|²`: softens the constraints of particles with
    /// few neighbours (splashes). In [0, 10].
    pub relaxation: f32,
    /// Fraction of the last substep's pressure applied at the start of the
    /// next, in [0, 1]: the iterations then correct only what changed, and a
    /// resting column's compression (`∝ depth × Δt² / iterations` without it)
    /// falls by `1 − warm_start`. Off by default: in a deep, fast flow (the
    /// 1 m dam break at 50k) 0.5 threw particles at twice the free-fall
    /// speed and 0.8 went unstable.
    pub warm_start: f32,
    /// Tensile-instability correction `s_corr = −k (W(r)/W(0.2 h))⁴`, with `k`
    /// as a compression equivalent (0.01 = the push of a 1 % compression):
    /// keeps surface particles from clustering. In [0, 1].
    pub tensile_correction: f32,
    /// XSPH viscosity `c` in `v_i += c Σ_j V_j (v_j − v_i) W_ij`, per substep, in [0, 1].
    pub xsph: f32,
    /// Vorticity confinement ε (m/s): the force `ε N × ω` (N towards higher |ω|)
    /// gives back the swirl that damping removes; 0 skips it.
    pub vorticity: f32,
    /// CFL number of this solver (a particle moves at most `cfl · h` per
    /// substep), in (0, 4]; replaces the shared `cfl`, since positions, not
    /// a stiffness, hold the density.
    pub cfl: f32,
}

impl Default for PositionBasedParams {
    fn default() -> Self {
        Self {
            iterations: 8,
            max_density_error: 0.01,
            relaxation: 1.0,
            warm_start: 0.0,
            tensile_correction: 0.0,
            xsph: 0.02,
            vorticity: 0.0,
            cfl: 1.0,
        }
    }
}

/// Divergence-free SPH parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DivergenceFreeParams {
    /// Kinematic viscosity ν (m²/s); 0 skips the viscosity stage.
    pub viscosity: f32,
    /// Target mean compression `mean(max(0, ρ*/ρ₀ − 1))` of the constant-density
    /// solve (0.001 = 0.1 %).
    pub density_error: f32,
    /// Target largest compression `max(ρ*/ρ₀ − 1)` of the same solve (0.02 = 2 %):
    /// a low mean must not hide a compressed spot.
    pub density_error_max: f32,
    /// Target mean `max(0, Dρ/Dt) Δt / ρ₀` of the divergence solve (0.001 = 0.1 %).
    pub divergence_error: f32,
    /// Iteration cap of each solve.
    pub max_iterations: u32,
    /// Fraction of the last substep's pressures that starts each solve, in [0, 1].
    pub warm_start: f32,
    /// CFL number of this solver (a particle moves at most `cfl · h` per
    /// substep), in (0, 1]; replaces the shared `cfl`.
    pub cfl: f32,
}

impl Default for DivergenceFreeParams {
    fn default() -> Self {
        Self {
            viscosity: 1e-3,
            density_error: 1e-3,
            density_error_max: 0.02,
            divergence_error: 1e-3,
            max_iterations: 100,
            warm_start: 0.5,
            cfl: 0.4,
        }
    }
}

/// Everything the SPH solver needs. All quantities in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SphParams {
    /// Pressure solver.
    pub solver: PressureSolver,
    /// Initial particle spacing `s` (m); a particle carries mass `ρ₀ s²` per metre of depth.
    pub particle_spacing: f32,
    /// Kernel support radius `h` (m), typically 2–2.5 `s`.
    pub smoothing_radius: f32,
    /// Physical rest density ρ₀ (kg/m³).
    pub density: f32,
    /// Gravity (m/s²).
    pub gravity: Vec2,
    /// Clavet parameters.
    pub clavet: ClavetParams,
    /// Incompressible solver parameters.
    pub incompressible: IncompressibleParams,
    /// Position-based solver parameters.
    pub position_based: PositionBasedParams,
    /// Divergence-free solver parameters.
    pub divergence_free: DivergenceFreeParams,
    /// CFL number: a particle moves at most `cfl · h` per substep.
    pub cfl: f32,
    /// Fewest substeps per update.
    pub min_substeps: u32,
    /// Most substeps per update; reaching it is reported as a stability warning.
    pub max_substeps: u32,
    /// Optional speed limiter (m/s), off by default (the coursework clamped at 0.25 units/frame).
    pub max_speed: Option<f32>,
}

impl Default for SphParams {
    fn default() -> Self {
        Self {
            solver: PressureSolver::Clavet,
            particle_spacing: 0.02,
            smoothing_radius: 0.05,
            density: 1000.0,
            gravity: Vec2::new(0.0, -9.81),
            clavet: ClavetParams::default(),
            incompressible: IncompressibleParams::default(),
            position_based: PositionBasedParams::default(),
            divergence_free: DivergenceFreeParams::default(),
            cfl: 0.4,
            min_substeps: 1,
            max_substeps: 64,
            max_speed: None,
        }
    }
}

impl SphParams {
    /// Rejects NaN, negative sizes and out-of-range factors, naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_length("particle_spacing", self.particle_spacing)?;
        check_length("smoothing_radius", self.smoothing_radius)?;
        // Beyond the ratio the neighbour lists (and the lattice sums behind the
        // particle mass) grow as (h/s)² without adding accuracy.
        let ratio = self.smoothing_radius / self.particle_spacing;
        if !(1.0..=MAX_KERNEL_RATIO).contains(&ratio) {
            return Err(ParamError::new(
                "smoothing_radius",
                self.smoothing_radius,
                format!(
                    "1 to {MAX_KERNEL_RATIO} × particle_spacing ({} m), ideally 2–2.5 ×",
                    self.particle_spacing
                ),
            ));
        }
        // Relative slack: 2.5 × a spacing in f32 may land a bit above 2.5.
        if self.solver == PressureSolver::Incompressible
            && ratio > MAX_IISPH_KERNEL_RATIO * (1.0 + 1e-4)
        {
            return Err(ParamError::new(
                "smoothing_radius",
                self.smoothing_radius,
                format!(
                    "at most {MAX_IISPH_KERNEL_RATIO} × particle_spacing ({} m) with the \
                     incompressible solver (beyond, it blows up; the divergence-free solver \
                     takes up to {MAX_KERNEL_RATIO} ×)",
                    MAX_IISPH_KERNEL_RATIO * self.particle_spacing
                ),
            ));
        }
        check_range("density", self.density, 1e-3, 1e5)?;
        check_magnitude("gravity", self.gravity, MAX_ACCELERATION, "m/s²")?;
        let c = &self.clavet;
        check_range("clavet.stiffness", c.stiffness, 0.0, MAX_STIFFNESS)?;
        check_range(
            "clavet.near_stiffness",
            c.near_stiffness,
            0.0,
            MAX_STIFFNESS,
        )?;
        if let Some(r) = c.rest_density {
            check_range("clavet.rest_density", r, 1e-3, 1e3)?;
        }
        check_range("clavet.linear_viscosity", c.linear_viscosity, 0.0, 1e6)?;
        check_range(
            "clavet.quadratic_viscosity",
            c.quadratic_viscosity,
            0.0,
            1e6,
        )?;
        let i = &self.incompressible;
        check_range("incompressible.viscosity", i.viscosity, 0.0, 1e3)?;
        check_range("incompressible.tolerance", i.tolerance, 1e-7, 0.5)?;
        if i.max_iterations == 0 || i.max_iterations < i.min_iterations {
            return Err(ParamError::new(
                "incompressible.max_iterations",
                i.max_iterations,
                format!("≥ 1 and ≥ min_iterations ({})", i.min_iterations),
            ));
        }
        if !(i.relaxation > 0.0 && i.relaxation <= 1.0) {
            return Err(ParamError::new(
                "incompressible.relaxation",
                i.relaxation,
                "a number in (0, 1]",
            ));
        }
        check_open("incompressible.residual", i.residual, 0.0, 1.0)?;
        check_open("incompressible.step_error", i.step_error, 0.0, 1.0)?;
        let pb = &self.position_based;
        if !(1..=1000).contains(&pb.iterations) {
            return Err(ParamError::new(
                "position_based.iterations",
                pb.iterations,
                "1 to 1000",
            ));
        }
        check_range(
            "position_based.max_density_error",
            pb.max_density_error,
            0.0,
            0.5,
        )?;
        check_range("position_based.relaxation", pb.relaxation, 0.0, 10.0)?;
        check_range("position_based.warm_start", pb.warm_start, 0.0, 1.0)?;
        check_range(
            "position_based.tensile_correction",
            pb.tensile_correction,
            0.0,
            1.0,
        )?;
        check_range("position_based.xsph", pb.xsph, 0.0, 1.0)?;
        check_range("position_based.vorticity", pb.vorticity, 0.0, 100.0)?;
        if !(pb.cfl > 0.0 && pb.cfl <= 4.0) {
            return Err(ParamError::new(
                "position_based.cfl",
                pb.cfl,
                "a number in (0, 4]",
            ));
        }
        let df = &self.divergence_free;
        check_range("divergence_free.viscosity", df.viscosity, 0.0, 1e3)?;
        check_range("divergence_free.density_error", df.density_error, 1e-7, 0.5)?;
        check_range(
            "divergence_free.density_error_max",
            df.density_error_max,
            1e-7,
            1.0,
        )?;
        check_range(
            "divergence_free.divergence_error",
            df.divergence_error,
            1e-7,
            0.5,
        )?;
        if !(1..=10_000).contains(&df.max_iterations) {
            return Err(ParamError::new(
                "divergence_free.max_iterations",
                df.max_iterations,
                "1 to 10000",
            ));
        }
        check_range("divergence_free.warm_start", df.warm_start, 0.0, 1.0)?;
        if !(df.cfl > 0.0 && df.cfl <= 1.0) {
            return Err(ParamError::new(
                "divergence_free.cfl",
                df.cfl,
                "a number in (0, 1]",
            ));
        }
        check_range("cfl", self.cfl, 1e-3, 1.0)?;
        if self.min_substeps == 0
            || self.max_substeps < self.min_substeps
            || self.max_substeps > 10_000
        {
            return Err(ParamError::new(
                "max_substeps",
                (self.min_substeps, self.max_substeps),
                "1 ≤ min_substeps ≤ max_substeps ≤ 10000",
            ));
        }
        if let Some(v) = self.max_speed {
            check_min("max_speed", v, 0.0, false)?;
        }
        if i.max_iterations > 100_000 {
            return Err(ParamError::new(
                "incompressible.max_iterations",
                i.max_iterations,
                "at most 100000",
            ));
        }
        Ok(())
    }

    /// Clavet rest number density: the given one, or the value at which a square
    /// lattice at the particle spacing is at zero total pressure,
    /// `ρ₀ = ρ_lat + (k_near/k) ρ_near,lat` (so a block at rest does not burst).
    pub fn clavet_rest_density(&self) -> f32 {
        self.clavet.rest_density.unwrap_or_else(|| {
            let rho = self.clavet_lattice(2) as f32;
            let c = &self.clavet;
            if c.stiffness > 0.0 {
                rho + c.near_stiffness / c.stiffness * self.clavet_lattice(3) as f32
            } else {
                rho
            }
        })
    }

    /// `Σ_{j≠i} (1 − r/h)` of a square lattice at the spacing: how many
    /// neighbours' worth of kernel weight a particle feels (sets the stiffness bound).
    pub fn clavet_lattice_weight(&self) -> f32 {
        self.clavet_lattice(1) as f32
    }

    /// `Σ_{j≠i, r<h} (1 − r/h)^power` over the square lattice.
    fn clavet_lattice(&self, power: i32) -> f64 {
        let h = self.smoothing_radius;
        lattice_sum(self.particle_spacing, h, |r| {
            if r > 0.0 && r < h {
                ((1.0 - r / h) as f64).powi(power)
            } else {
                0.0
            }
        })
    }

    /// Mass of one particle per metre of depth (kg/m): `ρ₀ / Σ_j W(r_j)` over a
    /// square lattice at the spacing, so a freshly filled block is exactly at
    /// rest density (≈ `ρ₀ s²`; the kernel sum differs from 1/s² by a few %).
    pub fn particle_mass(&self) -> f32 {
        let k = CubicSpline::new(self.smoothing_radius);
        let sum = lattice_sum(self.particle_spacing, self.smoothing_radius, |r| {
            k.w(r) as f64
        });
        (self.density as f64 / sum) as f32
    }
}
