//! FLIP parameters, their defaults and their validation.

use crate::core::error::{ParamError, check_min, check_open, check_range};
use crate::core::limits::{
    MAX_ACCELERATION, MAX_ITERATIONS, check_count, check_length, check_magnitude,
};
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// How particle velocities are rebuilt from the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Transfer {
    /// The PIC/FLIP blend: `v = lerp(v_grid, v_p + Δv_grid, flipness)`.
    #[default]
    PicFlip,
    /// Affine particle-in-cell (Jiang et al. 2015): each particle carries a
    /// velocity gradient, so rotation survives the transfer without FLIP noise.
    Apic,
}

/// Particle ↔ grid weights (per axis, multiplied).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TransferKernel {
    /// Hat function, support one cell: `max(0, 1 − |r|)` (the coursework's).
    #[default]
    Linear,
    /// Quadratic B-spline, support 1.5 cells: smoother, ~2× the work.
    Quadratic,
}

/// Particle advection through the grid velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Advection {
    /// Forward Euler (the coursework's default).
    Euler,
    /// Midpoint RK2.
    #[default]
    Rk2,
    /// Ralston's third-order Runge–Kutta.
    Rk3,
}

/// The pressure (and density-correction) solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum FlipPressure {
    /// A fixed number of Jacobi sweeps, warm-started from the last step (the
    /// coursework's): cheap, never fully divergence-free.
    Jacobi,
    /// Conjugate gradient with a modified incomplete Cholesky (MIC(0))
    /// preconditioner, to a relative residual `tolerance`: a serial sweep
    /// whose iterations grow with the grid's side.
    Pcg,
    /// Conjugate gradient preconditioned by a multigrid V-cycle (McAdams et
    /// al. 2010), to a relative residual `tolerance`: parallel, and its
    /// iterations hardly grow with the resolution.
    #[default]
    Multigrid,
    /// Red-black successive over-relaxation: a fixed number of sweeps
    /// (warm-started) that converge far faster than Jacobi's at about twice
    /// the cost per sweep; the middle ground between the two.
    Sor,
}

/// The solid that holds the fluid, inside the domain box.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Container {
    /// The domain box itself.
    #[default]
    Box,
    /// A circle (the 2D form of the coursework's sphere); cells whose centre
    /// lies outside it are solid, particles are kept inside it.
    Circle {
        /// Centre (m, world space).
        centre: Vec2,
        /// Radius (m).
        radius: f32,
    },
}

/// Everything the FLIP solver needs. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlipParams {
    /// Grid cell size `h` (m).
    pub cell_size: f32,
    /// Particles seeded per cell: 4, 9 or 16 (a square, on a lattice
    /// aligned with the cells). One per cell is rejected: it loses about
    /// half of a sloshing tank's water in 10 s (see docs/flip.md).
    pub particles_per_cell: u32,
    /// Fluid density ρ (kg/m³), for pressures in Pa.
    pub density: f32,
    /// Gravity (m/s²).
    pub gravity: Vec2,
    /// PIC/FLIP or APIC.
    pub transfer: Transfer,
    /// 0 = pure PIC (smooth, dissipative), 1 = pure FLIP (lively, noisy); the
    /// FLIP share per 1/60 s, whatever the substep (see `FLIP_RATE`).
    pub flipness: f32,
    /// Transfer weights.
    pub kernel: TransferKernel,
    /// Advection scheme.
    pub advection: Advection,
    /// Pressure solver.
    pub pressure: FlipPressure,
    /// Jacobi sweeps per projection.
    pub jacobi_iterations: u32,
    /// Red-black SOR sweeps per projection.
    pub sor_iterations: u32,
    /// SOR over-relaxation factor ω in (0, 2).
    pub sor_omega: f32,
    /// PCG / multigrid relative residual target (L2 of the divergence).
    pub tolerance: f32,
    /// PCG / multigrid iteration cap.
    pub max_iterations: u32,
    /// Red-black Gauss–Seidel sweeps before and after each coarse
    /// correction of the multigrid V-cycle.
    pub multigrid_sweeps: u32,
    /// Free surface between the cell centres (ghost fluid): `p = 0` where
    /// the particles' smoothed density falls to ½ on each fluid–air face,
    /// instead of at the air cell's centre. Second order in the surface
    /// position (a standing wave's period error at h = 1/64 m: 2.85 → 0.61 %);
    /// off by default: a violent collapse at one substep per update loses
    /// more volume with it (see docs/flip.md).
    pub ghost_fluid: bool,
    /// Kinematic viscosity ν (m²/s); 0 skips the stage.
    pub viscosity: f32,
    /// Jacobi sweeps of the implicit viscosity solve.
    pub viscosity_iterations: u32,
    /// Volume preservation: particles are pushed out of over-dense cells
    /// (and into under-dense ones) each step.
    pub density_correction: bool,
    /// Jacobi sweeps of the correction solve (warm-started; with the
    /// multigrid pressure solver the correction takes one V-cycle instead).
    pub correction_iterations: u32,
    /// With `density_correction`: the share of a cell's compression that the
    /// projection's divergence target pushes out per substep (0 = off, up
    /// to 1 = all of it).
    pub drift_compensation: f32,
    /// Moves particles from crowded cells into sparse interior cells (the
    /// particle count is conserved).
    pub reseed: bool,
    /// Once per update, particles closer than this fraction of the seeding
    /// spacing are pushed apart (0 = off, the default: the push moves mass
    /// without doing work, so energy budgets no longer close; 1 holds the
    /// volume of long sloshing runs).
    pub separation: f32,
    /// Rounds of the separation push per update.
    pub separation_iterations: u32,
    /// Gauss–Seidel sweeps that make the velocities extrapolated into the
    /// air divergence-free before each advection (after `g2p` has read them;
    /// 0 = plain extrapolation, whose band bunches the surface particles
    /// that a long substep carries into it). Forward Euler riding on `g2p`
    /// takes none.
    pub band_sweeps: u32,
    /// CFL number: a particle moves at most `cfl · h` per substep (up to
    /// 20; the default 10 takes the flowing 50k scenes in about one substep
    /// per 1/60 s update, see `docs/flip.md`).
    pub cfl: f32,
    /// Most substeps per update; reaching it is reported.
    pub max_substeps: u32,
    /// The container.
    pub container: Container,
    /// Pointer push: acceleration per unit pointer velocity (1/s).
    pub pointer_strength: f32,
    /// Pointer push radius (m).
    pub pointer_radius: f32,
}

impl Default for FlipParams {
    fn default() -> Self {
        Self {
            cell_size: 0.02,
            particles_per_cell: 4,
            density: 1000.0,
            gravity: Vec2::new(0.0, -9.81),
            transfer: Transfer::PicFlip,
            flipness: 0.95,
            kernel: TransferKernel::Linear,
            advection: Advection::Rk2,
            pressure: FlipPressure::Multigrid,
            jacobi_iterations: 15,
            sor_iterations: 40,
            sor_omega: 1.8,
            tolerance: 1e-4,
            max_iterations: 500,
            multigrid_sweeps: 2,
            ghost_fluid: false,
            viscosity: 0.0,
            viscosity_iterations: 15,
            density_correction: true,
            correction_iterations: 30,
            drift_compensation: 0.0,
            reseed: true,
            separation: 0.0,
            separation_iterations: 1,
            band_sweeps: 5,
            cfl: 10.0,
            max_substeps: 16,
            container: Container::Box,
            pointer_strength: 8.0,
            pointer_radius: 0.15,
        }
    }
}

impl FlipParams {
    /// The coursework's settings (Jacobi 15 sweeps, flipness 0.96, forward
    /// Euler, density projection 30 sweeps) on this solver.
    pub fn coursework() -> Self {
        Self {
            pressure: FlipPressure::Jacobi,
            jacobi_iterations: 15,
            flipness: 0.96,
            advection: Advection::Euler,
            correction_iterations: 30,
            // Its fixed sweeps hold the volume only with small substeps.
            cfl: 1.0,
            ..Self::default()
        }
    }

    /// The cheapest setting that holds the volume (within 2 % over 10 s of
    /// sloshing): two multigrid-PCG iterations per projection whatever the
    /// residual, one V-cycle of volume correction, forward Euler through
    /// the projected velocity (the one `g2p` already read), no separation.
    /// The particles sample the fluid less evenly than at the default.
    pub fn fast() -> Self {
        Self {
            pressure: FlipPressure::Multigrid,
            max_iterations: 2,
            advection: Advection::Euler,
            separation: 0.0,
            ..Self::default()
        }
    }

    /// Layers of faces the velocities are extrapolated into the air: the
    /// kernel's reach, and for RK2/RK3 with the hat kernel one more, where
    /// the midpoints of particles moving up to ~6 cells per substep land
    /// (forward Euler reads the grid at the particle only).
    pub fn extrapolation_layers(&self) -> u32 {
        match (self.kernel, self.advection) {
            (TransferKernel::Quadratic, _) => 3,
            (TransferKernel::Linear, Advection::Euler) => 2,
            (TransferKernel::Linear, _) => 3,
        }
    }

    /// Particles per cell along one axis.
    pub fn seeds_per_axis(&self) -> u32 {
        (self.particles_per_cell as f32).sqrt().round() as u32
    }

    /// Rejects NaN, non-positive sizes and out-of-range factors, naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_length("cell_size", self.cell_size)?;
        let k = self.seeds_per_axis();
        if !(2..=4).contains(&k) || k * k != self.particles_per_cell {
            return Err(ParamError::new(
                "particles_per_cell",
                self.particles_per_cell,
                "4, 9 or 16 (one per cell does not hold the volume)",
            ));
        }
        check_range("density", self.density, 1e-3, 1e5)?;
        check_magnitude("gravity", self.gravity, MAX_ACCELERATION, "m/s²")?;
        check_range("flipness", self.flipness, 0.0, 1.0)?;
        if self.jacobi_iterations == 0 || self.jacobi_iterations > 10_000 {
            return Err(ParamError::new(
                "jacobi_iterations",
                self.jacobi_iterations,
                "1 ..= 10000",
            ));
        }
        if self.sor_iterations == 0 || self.sor_iterations > 10_000 {
            return Err(ParamError::new(
                "sor_iterations",
                self.sor_iterations,
                "1 ..= 10000",
            ));
        }
        check_open("sor_omega", self.sor_omega, 0.0, 2.0)?;
        check_range("tolerance", self.tolerance, 1e-12, 0.5)?;
        if self.max_iterations == 0 || self.max_iterations > 100_000 {
            return Err(ParamError::new(
                "max_iterations",
                self.max_iterations,
                "1 ..= 100000",
            ));
        }
        check_count("multigrid_sweeps", self.multigrid_sweeps, 1, 64)?;
        check_range("viscosity", self.viscosity, 0.0, 1e6)?;
        if self.viscosity > 0.0 && self.viscosity_iterations == 0 {
            return Err(ParamError::new(
                "viscosity_iterations",
                0,
                "≥ 1 when viscosity > 0",
            ));
        }
        check_count(
            "viscosity_iterations",
            self.viscosity_iterations,
            0,
            MAX_ITERATIONS,
        )?;
        if self.density_correction && self.correction_iterations == 0 {
            return Err(ParamError::new(
                "correction_iterations",
                0,
                "≥ 1 when density_correction is on",
            ));
        }
        check_range("drift_compensation", self.drift_compensation, 0.0, 1.0)?;
        check_count(
            "correction_iterations",
            self.correction_iterations,
            0,
            MAX_ITERATIONS,
        )?;
        check_range("separation", self.separation, 0.0, 1.5)?;
        check_count("separation_iterations", self.separation_iterations, 1, 64)?;
        check_count("band_sweeps", self.band_sweeps, 0, MAX_ITERATIONS)?;
        check_range("cfl", self.cfl, 1e-3, 20.0)?;
        if self.max_substeps == 0 || self.max_substeps > 10_000 {
            return Err(ParamError::new(
                "max_substeps",
                self.max_substeps,
                "1 ..= 10000",
            ));
        }
        if let Container::Circle { centre, radius } = self.container {
            crate::core::error::check_finite_vec("container.centre", centre)?;
            if !(radius.is_finite() && radius > 2.0 * self.cell_size) {
                return Err(ParamError::new(
                    "container.radius",
                    radius,
                    format!("a finite radius > 2 cells ({} m)", 2.0 * self.cell_size),
                ));
            }
        }
        check_min("pointer_strength", self.pointer_strength, 0.0, true)?;
        check_min("pointer_radius", self.pointer_radius, 0.0, false)?;
        Ok(())
    }
}
