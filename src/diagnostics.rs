//! Diagnostics: every solver stage's time, counters, memory and accuracy
//! indicators go into Bevy's `DiagnosticsStore` under `fluid/<solver>/<name>`.
//!
//! Each solver plugin registers and writes its own paths (the constants in
//! [`sph`], [`flip`], [`lbm`]); this plugin keeps [`FluidProfile`], the
//! per-stage view (with "skipped" flags) the overlay and the headless runner read.

use bevy::diagnostic::DiagnosticsStore;
use bevy::prelude::*;

pub use crate::flip::diagnostics as flip;
pub use crate::lbm::diagnostics as lbm;
pub use crate::sph::diagnostics as sph;

/// One stage as the profiler shows it.
#[derive(Debug, Clone, Reflect)]
pub struct StageReport {
    /// Diagnostic path.
    pub path: &'static str,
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

/// Keeps `DiagnosticsStore` and the [`FluidProfile`] (the solver plugins
/// register their own paths).
pub struct FluidDiagnosticsPlugin;

/// History kept per diagnostic (the overlay's plot length).
pub const HISTORY: usize = 240;

impl Plugin for FluidDiagnosticsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DiagnosticsStore>()
            .init_resource::<FluidProfile>()
            .register_type::<FluidProfile>();
    }
}
