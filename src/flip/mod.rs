//! The Bevy layer of the FLIP solver: [`FlipPlugin`] is the generic
//! [`SolverPlugin`] over the core [`FlipSolver`] plus the pointer push;
//! [`FlipFluid`] (a resource) exists only while a
//! [`FluidDomain`](crate::FluidDomain) asks for FLIP. [`FlipPointer`] is the
//! pointer push (the render layer sets it from mouse motion; games may set it
//! from anything).

pub mod diagnostics;

use crate::components::SolverKind;
use crate::core::flip::{FlipParams, FlipSolver, Pointer};
use crate::plugin::{Fluid, SolverIntegration, SolverPaths, SolverPlugin};
use crate::schedule::{FluidSystems, fluid_running};
use bevy::diagnostic::Diagnostics;
use bevy::ecs::schedule::InternedScheduleLabel;
use bevy::prelude::*;

/// The FLIP solver of the world's domain.
pub type FlipFluid = Fluid<FlipSolver>;

/// The pointer that pushes FLIP fluid (position and velocity in world units),
/// or `None`. Cleared after every update that read it.
#[derive(Resource, Debug, Clone, Copy, Default, Reflect)]
#[reflect(Resource)]
pub struct FlipPointer {
    /// Position (m) and velocity (m/s).
    pub push: Option<(Vec2, Vec2)>,
}

/// Adds the FLIP systems, diagnostics and the pointer push to the fluid schedule.
pub struct FlipPlugin {
    schedule: InternedScheduleLabel,
}

impl FlipPlugin {
    /// In `schedule`.
    pub fn new(schedule: InternedScheduleLabel) -> Self {
        Self { schedule }
    }
}

impl Plugin for FlipPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins(SolverPlugin::<FlipSolver>::new(self.schedule))
            .register_type::<FlipPointer>()
            .init_resource::<FlipPointer>()
            .add_systems(
                self.schedule,
                apply_pointer
                    .run_if(resource_exists::<FlipFluid>.and_then(fluid_running))
                    .in_set(FluidSystems::Prepare),
            );
    }
}

/// Hands the pointer to the solver for this update and clears it.
fn apply_pointer(mut fluid: ResMut<FlipFluid>, mut pointer: ResMut<FlipPointer>) {
    let push = pointer.push.take();
    fluid
        .solver
        .set_pointer(push.map(|(position, velocity)| Pointer { position, velocity }));
}

impl SolverIntegration for FlipSolver {
    fn params_of(kind: &SolverKind) -> Option<&FlipParams> {
        match kind {
            SolverKind::Flip(p) => Some(p),
            _ => None,
        }
    }

    fn paths() -> &'static SolverPaths {
        &diagnostics::PATHS
    }

    fn write_counters(fluid: &FlipFluid, d: &mut Diagnostics) {
        diagnostics::write_counters(fluid, d);
    }
}
