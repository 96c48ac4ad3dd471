//! # bevy_fluid
//!
//! Real-time 2D fluid simulation for Bevy: SPH (Clavet double-density
//! relaxation and incompressible IISPH), FLIP/PIC/APIC on a staggered grid
//! with a free surface, and D2Q9 lattice Boltzmann (Navier–Stokes and
//! shallow water), on one foundation. A game adds [`FluidPlugins`], spawns a [`FluidDomain`], walls
//! ([`FluidWall`]: a parry2d shape + `Transform`) and emitters, and gets the
//! simulation, per-stage diagnostics in Bevy's `DiagnosticsStore`, particle
//! rendering and an optional egui profiling overlay.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_fluid::prelude::*;
//!
//! fn main() {
//!     App::new()
//!         .add_plugins((DefaultPlugins, FluidPlugins::default()))
//!         .add_systems(Startup, setup)
//!         .run();
//! }
//!
//! fn setup(mut commands: Commands) {
//!     commands.spawn(Camera2d);
//!     commands.spawn(FluidDomain::sph(Vec2::new(-2.0, -1.0), Vec2::new(2.0, 1.5), SphParams::default()));
//!     commands.spawn((FluidWall::cuboid(Vec2::new(0.6, 0.05)), Transform::from_xyz(0.0, -0.3, 0.0)));
//!     commands.spawn((FluidEmitter::new(Vec2::NEG_Y, 1.0, 300.0), Transform::from_xyz(0.0, 1.0, 0.0)));
//! }
//! ```
//!
//! # Plugins
//!
//! [`FluidPlugins`] (also named [`FluidPlugin`]) is a plugin group:
//!
//! | plugin | job |
//! |---|---|
//! | [`FluidSchedulePlugin`] | the fluid clock (pause, single-step, speed) and the [`FluidSystems`] sets |
//! | [`FluidCollidersPlugin`] | turns [`FluidWall`] components into parry2d colliders and tracks their motion |
//! | [`FluidDiagnosticsPlugin`] | `DiagnosticsStore` and the [`diagnostics::FluidProfile`] (each solver plugin registers its own paths) |
//! | [`SphPlugin`] | the SPH solver: allocates only when a domain asks for SPH |
//! | [`FlipPlugin`] | the FLIP solver (PIC/FLIP/APIC, Jacobi or PCG projection): allocates only when a domain asks for FLIP |
//! | [`LbmPlugin`] | the D2Q9 lattice Boltzmann solver (Navier–Stokes, shallow water): allocates only when a domain asks for LBM |
//! | [`FluidScenePlugin`] | RON scenes from files or through the asset server ([`scene::SceneAssets`]), spawned from a [`scene::SceneLibrary`] |
//! | `FluidRenderPlugin` (feature `render`) | one dynamic mesh for all particles, wall meshes, wall dragging |
//! | `FluidOverlayPlugin` (feature `egui`) | the egui profiling overlay with controls |
//!
//! Remove what a game does not need with
//! `FluidPlugins::default().build().disable::<FluidScenePlugin>()`.
//!
//! # Architecture
//!
//! [`core`] is the engine-free solver core (no Bevy imports); every solver
//! implements [`core::solver::FluidSolver`]. [`plugin::SolverPlugin`] is the one
//! Bevy layer over any of them ([`SphPlugin`], [`FlipPlugin`] and [`LbmPlugin`]
//! are it, for their solver); problems reach the game as [`FluidEvent`]s.
#![warn(missing_docs)]

pub mod colliders;
pub mod components;
pub mod core;
pub mod diagnostics;
pub mod flip;
pub mod headless;
pub mod lbm;
pub mod plugin;
#[cfg(feature = "render")]
pub mod render;
pub mod report;
pub mod scene;
pub mod schedule;
pub mod sph;
#[cfg(feature = "egui")]
pub mod ui;

use bevy::app::{PluginGroup, PluginGroupBuilder};
use bevy::ecs::schedule::{InternedScheduleLabel, ScheduleLabel};
use bevy::prelude::FixedUpdate;

pub use colliders::FluidCollidersPlugin;
pub use components::{
    FluidBlock, FluidDomain, FluidEmitter, FluidSink, FluidWall, SolverKind, WallShape,
};
pub use diagnostics::FluidDiagnosticsPlugin;
pub use flip::FlipPlugin;
pub use lbm::LbmPlugin;
pub use plugin::{Fluid, FluidEvent, FluidProblem, SolverPlugin};
pub use scene::FluidScenePlugin;
pub use schedule::{FluidClock, FluidSchedulePlugin, FluidSystems};
pub use sph::SphPlugin;

/// Everything a game needs, as one plugin group. See the crate docs for the table.
#[derive(Debug, Clone)]
pub struct FluidPlugins {
    schedule: InternedScheduleLabel,
    headless: bool,
}

/// The single name the docs and the README use: `app.add_plugins(FluidPlugin::default())`.
pub type FluidPlugin = FluidPlugins;

impl Default for FluidPlugins {
    fn default() -> Self {
        Self::new(FixedUpdate)
    }
}

impl FluidPlugins {
    /// Runs the solvers in `schedule` (default `FixedUpdate`).
    pub fn new(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
            headless: false,
        }
    }

    /// Leaves out rendering and the overlay (servers, tests, benchmarks).
    pub fn headless(mut self) -> Self {
        self.headless = true;
        self
    }
}

impl PluginGroup for FluidPlugins {
    fn build(self) -> PluginGroupBuilder {
        let b = PluginGroupBuilder::start::<Self>()
            .add(FluidSchedulePlugin::new(self.schedule))
            .add(FluidCollidersPlugin)
            .add(FluidDiagnosticsPlugin)
            .add(SphPlugin::new(self.schedule))
            .add(FlipPlugin::new(self.schedule))
            .add(LbmPlugin::new(self.schedule))
            .add(FluidScenePlugin);
        if self.headless {
            return b;
        }
        #[cfg(feature = "render")]
        let b = b.add(render::FluidRenderPlugin);
        #[cfg(feature = "egui")]
        let b = b.add(ui::FluidOverlayPlugin);
        b
    }
}

/// The user-facing items.
pub mod prelude {
    pub use crate::core::boundary::EdgeKind;
    pub use crate::core::flip::{
        Advection, Container, FlipParams, FlipPressure, Transfer, TransferKernel,
    };
    pub use crate::core::lbm::{
        Collision, LbmEdge, LbmModel, LbmParams, Limiter, Profile, ShallowWater,
    };
    pub use crate::core::sph::{PressureLinearSolver, PressureSolver, SphParams};
    pub use crate::flip::{FlipFluid, FlipPointer};
    pub use crate::lbm::LbmFluid;
    pub use crate::plugin::{FluidEvent, FluidProblem};
    pub use crate::scene::{FluidScene, SceneError};
    pub use crate::sph::SphFluid;
    pub use crate::{
        FluidBlock, FluidClock, FluidDomain, FluidEmitter, FluidPlugin, FluidPlugins, FluidSink,
        FluidSystems, FluidWall, SolverKind, WallShape,
    };
}
