//! Diagnostics: every solver stage's time, counters, memory and accuracy
//! indicators go into Bevy's `DiagnosticsStore` under `fluid/<solver>/<name>`.
//!
//! The solver plugins write values; this plugin registers the paths and keeps
//! [`FluidProfile`], the per-stage view (with "skipped" flags) the overlay and
//! the headless runner read.

use bevy::diagnostic::{Diagnostic, DiagnosticPath, DiagnosticsStore, RegisterDiagnostic};
use bevy::prelude::*;

/// Paths of the SPH diagnostics.
pub mod sph {
    use super::DiagnosticPath;
    /// Stage timers (ms per update, summed over substeps), in run order: the
    /// Bevy layer's `emit`, then the core solver's stages.
    pub fn stages() -> impl Iterator<Item = &'static str> {
        std::iter::once("emit").chain(crate::core::sph::STAGES)
    }
    /// Whole update (ms).
    pub const STEP: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/step");
    /// Particle count.
    pub const PARTICLES: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/particles");
    /// Mean neighbours per particle.
    pub const MEAN_NEIGHBOURS: DiagnosticPath =
        DiagnosticPath::const_new("fluid/sph/mean_neighbours");
    /// Substeps in the last update.
    pub const SUBSTEPS: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/substeps");
    /// Pressure iterations in the last update.
    pub const PRESSURE_ITERATIONS: DiagnosticPath =
        DiagnosticPath::const_new("fluid/sph/pressure_iterations");
    /// Bytes held by solver buffers.
    pub const MEMORY: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/memory_bytes");
    /// Mean compression (%).
    pub const DENSITY_ERROR_MEAN: DiagnosticPath =
        DiagnosticPath::const_new("fluid/sph/density_error_mean");
    /// Max compression (%).
    pub const DENSITY_ERROR_MAX: DiagnosticPath =
        DiagnosticPath::const_new("fluid/sph/density_error_max");
    /// Max CFL number.
    pub const MAX_CFL: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/max_cfl");
    /// Max speed (m/s).
    pub const MAX_SPEED: DiagnosticPath = DiagnosticPath::const_new("fluid/sph/max_speed");
    /// Substeps redone shorter since the start (GMRES's `step_error` check).
    pub const REJECTED_SUBSTEPS: DiagnosticPath =
        DiagnosticPath::const_new("fluid/sph/rejected_substeps");

    /// Path of a stage timer.
    pub fn stage(name: &str) -> DiagnosticPath {
        DiagnosticPath::new(format!("fluid/sph/{name}"))
    }

    /// Every counter path with its suffix.
    pub fn counters() -> [(DiagnosticPath, &'static str); 10] {
        [
            (PARTICLES, ""),
            (MEAN_NEIGHBOURS, ""),
            (SUBSTEPS, ""),
            (REJECTED_SUBSTEPS, ""),
            (PRESSURE_ITERATIONS, ""),
            (MEMORY, " B"),
            (DENSITY_ERROR_MEAN, "%"),
            (DENSITY_ERROR_MAX, "%"),
            (MAX_CFL, ""),
            (MAX_SPEED, " m/s"),
        ]
    }
}

/// Paths of the LBM diagnostics.
pub mod lbm {
    use super::DiagnosticPath;
    /// Stage timers (ms per update, summed over lattice steps).
    pub fn stages() -> impl Iterator<Item = &'static str> {
        crate::core::lbm::STAGES.into_iter()
    }
    /// Whole update (ms).
    pub const STEP: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/step");
    /// Fluid nodes.
    pub const NODES: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/nodes");
    /// Lattice steps in the last update.
    pub const STEPS: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/steps");
    /// Million lattice updates per second of the solver stages.
    pub const MLUPS: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/mlups");
    /// Mass drift since creation (%).
    pub const MASS_DRIFT: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/mass_drift");
    /// Largest Mach (NS) or Froude (shallow water) number.
    pub const MAX_NUMBER: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/max_number");
    /// Largest speed (m/s).
    pub const MAX_SPEED: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/max_speed");
    /// Bytes held by the lattice.
    pub const MEMORY: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/memory_bytes");
    /// Drag (x force) on the first wall (N; NS per metre of depth).
    pub const FORCE_X: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/force_x");
    /// Lift (y force) on the first wall.
    pub const FORCE_Y: DiagnosticPath = DiagnosticPath::const_new("fluid/lbm/force_y");

    /// Path of a stage timer.
    pub fn stage(name: &str) -> DiagnosticPath {
        DiagnosticPath::new(format!("fluid/lbm/{name}"))
    }

    /// Every counter path with its suffix.
    pub fn counters() -> [(DiagnosticPath, &'static str); 9] {
        [
            (NODES, ""),
            (STEPS, ""),
            (MLUPS, ""),
            (MASS_DRIFT, "%"),
            (MAX_NUMBER, ""),
            (MAX_SPEED, " m/s"),
            (MEMORY, " B"),
            (FORCE_X, " N"),
            (FORCE_Y, " N"),
        ]
    }
}

/// Paths of the FLIP diagnostics.
pub mod flip {
    use super::DiagnosticPath;
    /// Stage timers (ms per update, summed over substeps).
    pub fn stages() -> impl Iterator<Item = &'static str> {
        crate::core::flip::STAGES.into_iter()
    }
    /// Whole update (ms).
    pub const STEP: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/step");
    /// Particle count.
    pub const PARTICLES: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/particles");
    /// Fluid cells.
    pub const FLUID_CELLS: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/fluid_cells");
    /// Substeps in the last update.
    pub const SUBSTEPS: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/substeps");
    /// Pressure iterations of the last projection.
    pub const PRESSURE_ITERATIONS: DiagnosticPath =
        DiagnosticPath::const_new("fluid/flip/pressure_iterations");
    /// Solver residual of the last projection (relative L2).
    pub const RESIDUAL: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/residual");
    /// Divergence left after the last projection (relative L2).
    pub const DIVERGENCE: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/divergence");
    /// Fluid volume drift since the start (%).
    pub const VOLUME_DRIFT: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/volume_drift");
    /// Max CFL number.
    pub const MAX_CFL: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/max_cfl");
    /// Max speed (m/s).
    pub const MAX_SPEED: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/max_speed");
    /// Kinetic energy (J per metre of depth).
    pub const KINETIC_ENERGY: DiagnosticPath =
        DiagnosticPath::const_new("fluid/flip/kinetic_energy");
    /// Bytes held by the solver.
    pub const MEMORY: DiagnosticPath = DiagnosticPath::const_new("fluid/flip/memory_bytes");

    /// Path of a stage timer.
    pub fn stage(name: &str) -> DiagnosticPath {
        DiagnosticPath::new(format!("fluid/flip/{name}"))
    }

    /// Every counter path with its suffix.
    pub fn counters() -> [(DiagnosticPath, &'static str); 11] {
        [
            (PARTICLES, ""),
            (FLUID_CELLS, ""),
            (SUBSTEPS, ""),
            (PRESSURE_ITERATIONS, ""),
            (RESIDUAL, ""),
            (DIVERGENCE, ""),
            (VOLUME_DRIFT, "%"),
            (MAX_CFL, ""),
            (MAX_SPEED, " m/s"),
            (KINETIC_ENERGY, " J/m"),
            (MEMORY, " B"),
        ]
    }
}

/// One stage as the profiler shows it.
#[derive(Debug, Clone, Reflect)]
pub struct StageReport {
    /// Diagnostic path.
    pub path: String,
    /// Short name.
    pub name: &'static str,
    /// Time in the last update (ms).
    pub ms: f64,
    /// `false` when the scene's parameters made it a no-op.
    pub ran: bool,
}

/// The stages of the active solver at the last update.
#[derive(Resource, Debug, Clone, Default, Reflect)]
#[reflect(Resource)]
pub struct FluidProfile {
    /// Solver name (`"sph"`, `"lbm (…)"`).
    pub solver: &'static str,
    /// Stages in run order.
    pub stages: Vec<StageReport>,
    /// Whole update (ms).
    pub update_ms: f64,
    /// Substeps in the last update.
    pub substeps: u32,
}

/// Reports of a solver's stage timers, under `fluid/<solver>/<stage>`.
pub fn stage_reports(solver: &str, stages: &[crate::core::timing::StageTime]) -> Vec<StageReport> {
    stages
        .iter()
        .map(|st| StageReport {
            path: format!("fluid/{solver}/{}", st.name),
            name: st.name,
            ms: st.time.as_secs_f64() * 1e3,
            ran: st.ran,
        })
        .collect()
}

/// Writes the stages that ran into `DiagnosticsStore` (registered paths only).
pub fn publish_stages(
    stages: &[StageReport],
    diagnostics: &mut bevy::diagnostic::Diagnostics,
    store: &DiagnosticsStore,
) {
    for st in stages.iter().filter(|st| st.ran) {
        let p = DiagnosticPath::new(st.path.clone());
        if store.get(&p).is_some() {
            diagnostics.add_measurement(&p, || st.ms);
        }
    }
}

/// Registers all fluid diagnostics in `DiagnosticsStore`.
pub struct FluidDiagnosticsPlugin;

/// History kept per diagnostic (the overlay's plot length).
pub const HISTORY: usize = 240;

impl Plugin for FluidDiagnosticsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DiagnosticsStore>()
            .init_resource::<FluidProfile>()
            .register_type::<FluidProfile>();
        for name in sph::stages() {
            app.register_diagnostic(
                Diagnostic::new(sph::stage(name))
                    .with_suffix("ms")
                    .with_max_history_length(HISTORY),
            );
        }
        app.register_diagnostic(
            Diagnostic::new(sph::STEP)
                .with_suffix("ms")
                .with_max_history_length(HISTORY),
        );
        for name in lbm::stages() {
            app.register_diagnostic(
                Diagnostic::new(lbm::stage(name))
                    .with_suffix("ms")
                    .with_max_history_length(HISTORY),
            );
        }
        app.register_diagnostic(
            Diagnostic::new(lbm::STEP)
                .with_suffix("ms")
                .with_max_history_length(HISTORY),
        );
        for name in flip::stages() {
            app.register_diagnostic(
                Diagnostic::new(flip::stage(name))
                    .with_suffix("ms")
                    .with_max_history_length(HISTORY),
            );
        }
        app.register_diagnostic(
            Diagnostic::new(flip::STEP)
                .with_suffix("ms")
                .with_max_history_length(HISTORY),
        );
        for (path, suffix) in sph::counters()
            .into_iter()
            .chain(lbm::counters())
            .chain(flip::counters())
        {
            app.register_diagnostic(
                Diagnostic::new(path)
                    .with_suffix(suffix)
                    .with_smoothing_factor(0.0)
                    .with_max_history_length(HISTORY),
            );
        }
    }
}
