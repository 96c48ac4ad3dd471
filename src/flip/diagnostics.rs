//! The FLIP diagnostic paths (`fluid/flip/*`), registered by [`crate::FlipPlugin`].

use crate::core::flip::FlipSolver;
use crate::plugin::{Fluid, SolverPaths};
use bevy::diagnostic::{DiagnosticPath, Diagnostics};

/// Stage timers (ms per update, summed over substeps), in [`FlipStage`](crate::core::flip::FlipStage) order.
pub static STAGES: [DiagnosticPath; 12] = crate::stage_paths!("flip"; "sort", "classify", "reseed", "separation", "p2g", "correction", "measure", "forces", "viscosity", "projection", "g2p", "advection");
crate::solver_paths! {
    "flip";
    /// The emitters (ms per update).
    EMIT = "emit",
    /// Whole update (ms).
    STEP = "step",
    /// Particle count.
    PARTICLES = "particles",
    /// Fluid cells.
    FLUID_CELLS = "fluid_cells",
    /// Substeps in the last update.
    SUBSTEPS = "substeps",
    /// Pressure iterations of the last projection.
    PRESSURE_ITERATIONS = "pressure_iterations",
    /// Solver residual of the last projection (relative L2).
    RESIDUAL = "residual",
    /// Divergence left after the last projection (relative L2).
    DIVERGENCE = "divergence",
    /// Fluid volume drift since the last particle was added (%).
    VOLUME_DRIFT = "volume_drift",
    /// Mean deviation of the interior cells' particle weight from the
    /// rest weight (%): how evenly the particles sample the fluid.
    DENSITY_NOISE = "density_noise",
    /// Max CFL number.
    MAX_CFL = "max_cfl",
    /// Max speed (m/s).
    MAX_SPEED = "max_speed",
    /// Kinetic energy (J per metre of depth).
    KINETIC_ENERGY = "kinetic_energy",
    /// Bytes held by the solver.
    MEMORY = "memory_bytes",
    /// Problems reported since the domain was created (rejected input,
    /// failed updates, bounded work; see [`crate::FluidEvent`]).
    PROBLEMS = "problems",
}

static COUNTERS: [(DiagnosticPath, &str); 10] = [
    (PARTICLES, ""),
    (FLUID_CELLS, ""),
    (PRESSURE_ITERATIONS, ""),
    (RESIDUAL, ""),
    (DIVERGENCE, ""),
    (VOLUME_DRIFT, "%"),
    (DENSITY_NOISE, "%"),
    (MAX_CFL, ""),
    (MAX_SPEED, " m/s"),
    (KINETIC_ENERGY, " J/m"),
];

/// Every FLIP path.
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
    crate::plugin::path_of("flip", name)
}

/// Writes the FLIP counters of the last update.
pub fn write_counters(fluid: &Fluid<FlipSolver>, d: &mut Diagnostics) {
    let s = &fluid.solver;
    let st = &s.stats;
    d.add_measurement(&PARTICLES, || s.particles.len() as f64);
    d.add_measurement(&FLUID_CELLS, || st.fluid_cells as f64);
    d.add_measurement(&PRESSURE_ITERATIONS, || st.pressure_iterations as f64);
    d.add_measurement(&RESIDUAL, || st.residual);
    d.add_measurement(&DIVERGENCE, || st.divergence);
    d.add_measurement(&VOLUME_DRIFT, || st.volume_drift * 100.0);
    d.add_measurement(&DENSITY_NOISE, || st.density_noise * 100.0);
    d.add_measurement(&MAX_CFL, || st.max_cfl as f64);
    d.add_measurement(&MAX_SPEED, || st.max_speed as f64);
    d.add_measurement(&KINETIC_ENERGY, || st.kinetic_energy);
}

#[cfg(test)]
mod tests {
    #[test]
    fn stage_paths_name_the_core_stages() {
        crate::plugin::check_stage_paths::<crate::core::flip::FlipSolver>();
    }
}
