//! The SPH diagnostic paths (`fluid/sph/*`), registered by [`crate::SphPlugin`].

use crate::core::sph::SphSolver;
use crate::plugin::{Fluid, SolverPaths};
use bevy::diagnostic::{DiagnosticPath, Diagnostics};

/// Stage timers (ms per update, summed over substeps), in [`SphStage`](crate::core::sph::SphStage) order.
pub static STAGES: [DiagnosticPath; 8] = crate::stage_paths!("sph"; "predict", "neighbours", "density", "viscosity", "divergence", "pressure", "integrate", "walls");
crate::solver_paths! {
    "sph";
    /// The emitters (ms per update).
    EMIT = "emit",
    /// Whole update (ms).
    STEP = "step",
    /// Particle count.
    PARTICLES = "particles",
    /// Mean neighbours per particle.
    MEAN_NEIGHBOURS = "mean_neighbours",
    /// Substeps in the last update.
    SUBSTEPS = "substeps",
    /// Pressure iterations in the last update.
    PRESSURE_ITERATIONS = "pressure_iterations",
    /// Bytes held by solver buffers.
    MEMORY = "memory_bytes",
    /// Problems reported since the domain was created (rejected input,
    /// failed updates, bounded work; see [`crate::FluidEvent`]).
    PROBLEMS = "problems",
    /// Mean compression (%).
    DENSITY_ERROR_MEAN = "density_error_mean",
    /// Max compression (%).
    DENSITY_ERROR_MAX = "density_error_max",
    /// Max CFL number.
    MAX_CFL = "max_cfl",
    /// Max speed (m/s).
    MAX_SPEED = "max_speed",
    /// Substeps redone shorter since the start (the moved-compression check of
    /// the incompressible GMRES and divergence-free solvers).
    REJECTED_SUBSTEPS = "rejected_substeps",
}

static COUNTERS: [(DiagnosticPath, &str); 8] = [
    (PARTICLES, ""),
    (MEAN_NEIGHBOURS, ""),
    (REJECTED_SUBSTEPS, ""),
    (PRESSURE_ITERATIONS, ""),
    (DENSITY_ERROR_MEAN, "%"),
    (DENSITY_ERROR_MAX, "%"),
    (MAX_CFL, ""),
    (MAX_SPEED, " m/s"),
];

/// Every SPH path.
pub static PATHS: SolverPaths = SolverPaths {
    stages: &STAGES,
    emit: Some(EMIT),
    step: STEP,
    substeps: SUBSTEPS,
    memory: MEMORY,
    problems: PROBLEMS,
    counters: &COUNTERS,
};

/// Path of a stage timer or counter by name (for look-ups).
pub fn stage(name: &str) -> DiagnosticPath {
    crate::plugin::path_of("sph", name)
}

/// Writes the SPH counters of the last update.
pub fn write_counters(fluid: &Fluid<SphSolver>, d: &mut Diagnostics) {
    let s = &fluid.solver;
    let st = &s.stats;
    d.add_measurement(&PARTICLES, || s.particles.len() as f64);
    d.add_measurement(&MEAN_NEIGHBOURS, || st.mean_neighbours as f64);
    d.add_measurement(&REJECTED_SUBSTEPS, || st.rejected_substeps as f64);
    d.add_measurement(&PRESSURE_ITERATIONS, || st.pressure_iterations_total as f64);
    d.add_measurement(&DENSITY_ERROR_MEAN, || st.density_error_mean as f64 * 100.0);
    d.add_measurement(&DENSITY_ERROR_MAX, || st.density_error_max as f64 * 100.0);
    d.add_measurement(&MAX_CFL, || st.max_cfl as f64);
    d.add_measurement(&MAX_SPEED, || st.max_speed as f64);
}

#[cfg(test)]
mod tests {
    #[test]
    fn stage_paths_name_the_core_stages() {
        crate::plugin::check_stage_paths::<crate::core::sph::SphSolver>();
    }
}
