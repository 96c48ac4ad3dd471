//! The LBM diagnostic paths (`fluid/lbm/*`), registered by [`crate::LbmPlugin`].

use crate::core::lbm::LbmSolver;
use crate::plugin::{Fluid, SolverPaths};
use bevy::diagnostic::{DiagnosticPath, Diagnostics};
use bevy::math::Vec2;

/// Stage timers (ms per update, summed over lattice steps), in [`LbmStage`](crate::core::lbm::LbmStage) order.
pub static STAGES: [DiagnosticPath; 5] =
    crate::stage_paths!("lbm"; "front", "boundaries", "collide_stream", "macroscopic", "forces");
crate::solver_paths! {
    "lbm";
    /// Whole update (ms).
    STEP = "step",
    /// Fluid nodes.
    NODES = "nodes",
    /// Lattice steps in the last update.
    STEPS = "steps",
    /// Million lattice updates per second of the solver stages.
    MLUPS = "mlups",
    /// Mass drift since creation (%).
    MASS_DRIFT = "mass_drift",
    /// Mass that entered through open edges since creation (% of the initial mass).
    NET_INFLOW = "net_inflow",
    /// Mass drift the open edges do not explain (%).
    MASS_UNACCOUNTED = "mass_unaccounted",
    /// Largest Mach (NS) or Froude (shallow water) number.
    MAX_NUMBER = "max_number",
    /// Largest speed (m/s).
    MAX_SPEED = "max_speed",
    /// Bytes held by the lattice.
    MEMORY = "memory_bytes",
    /// Problems reported since the domain was created (rejected input,
    /// failed updates, bounded work; see [`crate::FluidEvent`]).
    PROBLEMS = "problems",
    /// Drag (x force) on the first wall (N; NS per metre of depth).
    FORCE_X = "force_x",
    /// Lift (y force) on the first wall.
    FORCE_Y = "force_y",
}

static COUNTERS: [(DiagnosticPath, &str); 9] = [
    (NODES, ""),
    (MLUPS, ""),
    (MASS_DRIFT, "%"),
    (NET_INFLOW, "%"),
    (MASS_UNACCOUNTED, "%"),
    (MAX_NUMBER, ""),
    (MAX_SPEED, " m/s"),
    (FORCE_X, " N"),
    (FORCE_Y, " N"),
];

/// Every LBM path.
pub static PATHS: SolverPaths = SolverPaths {
    stages: &STAGES,
    emit: None,
    step: STEP,
    substeps: STEPS,
    memory: MEMORY,
    problems: PROBLEMS,
    counters: &COUNTERS,
};

/// Path of a stage timer or counter by name (for look-ups).
pub fn stage(name: &str) -> DiagnosticPath {
    crate::plugin::path_of("lbm", name)
}

/// Writes the LBM counters of the last update.
pub fn write_counters(fluid: &Fluid<LbmSolver>, d: &mut Diagnostics) {
    let s = &fluid.solver;
    let stats = s.stats();
    let (w, h) = s.size();
    let nodes = (w * h) as f64;
    let steps = s.steps_last_update();
    let kernel = s.timers().total().as_secs_f64() * 1e3;
    d.add_measurement(&NODES, || stats.fluid_nodes as f64);
    if steps > 0 && kernel > 0.0 {
        d.add_measurement(&MLUPS, || nodes * steps as f64 / (kernel * 1e3));
    }
    d.add_measurement(&MASS_DRIFT, || stats.mass_drift * 100.0);
    let m0 = stats.mass / (1.0 + stats.mass_drift);
    d.add_measurement(&NET_INFLOW, || {
        if m0 > 0.0 {
            stats.net_inflow / m0 * 100.0
        } else {
            0.0
        }
    });
    d.add_measurement(&MASS_UNACCOUNTED, || stats.mass_unaccounted * 100.0);
    d.add_measurement(&MAX_NUMBER, || stats.max_number as f64);
    d.add_measurement(&MAX_SPEED, || stats.max_speed as f64);
    let f = s.collider_forces().first().copied().unwrap_or(Vec2::ZERO);
    d.add_measurement(&FORCE_X, || f.x as f64);
    d.add_measurement(&FORCE_Y, || f.y as f64);
}

#[cfg(test)]
mod tests {
    #[test]
    fn stage_paths_name_the_core_stages() {
        crate::plugin::check_stage_paths::<crate::core::lbm::LbmSolver>();
    }
}
