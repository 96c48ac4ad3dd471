//! The fluid clock and the public system sets.

use bevy::ecs::schedule::InternedScheduleLabel;
use bevy::prelude::*;

/// Public sets of the fluid schedule, run in this order:
///
/// 1. `Prepare`: create solvers for new domains, apply parameter changes, sync walls.
/// 2. `Step`: emit and advance the solvers (only while the clock runs).
/// 3. `Writeback`: write diagnostics and profiles.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FluidSystems {
    /// Solver creation, parameter and collider sync.
    Prepare,
    /// The simulation step.
    Step,
    /// Diagnostics.
    Writeback,
}

/// The fluid's own clock: pause, single-step and speed, on top of the host schedule's time.
#[derive(Resource, Debug, Clone, Reflect)]
#[reflect(Resource)]
pub struct FluidClock {
    /// No steps while paused, except requested single steps.
    pub paused: bool,
    /// Simulated seconds per host second (1 = real time).
    pub speed: f32,
    /// Single steps still to run while paused.
    pub pending_steps: u32,
    /// Simulated time so far (s).
    pub elapsed: f64,
    /// Updates run so far.
    pub updates: u64,
    /// `dt` of the current update (0 when not stepping).
    pub dt: f32,
}

impl Default for FluidClock {
    fn default() -> Self {
        Self {
            paused: false,
            speed: 1.0,
            pending_steps: 0,
            elapsed: 0.0,
            updates: 0,
            dt: 0.0,
        }
    }
}

impl FluidClock {
    /// Requests one step while paused.
    pub fn step_once(&mut self) {
        self.pending_steps += 1;
    }

    /// `true` when the current update advances the fluid.
    pub fn running(&self) -> bool {
        self.dt > 0.0
    }
}

/// Run condition: the fluid advances this update.
pub fn fluid_running(clock: Res<FluidClock>) -> bool {
    clock.running()
}

/// Adds [`FluidClock`] and configures [`FluidSystems`] in the fluid schedule.
#[derive(Debug, Clone)]
pub struct FluidSchedulePlugin {
    schedule: InternedScheduleLabel,
}

impl FluidSchedulePlugin {
    /// In `schedule`.
    pub fn new(schedule: InternedScheduleLabel) -> Self {
        Self { schedule }
    }
}

impl Plugin for FluidSchedulePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<FluidClock>()
            .register_type::<FluidClock>()
            .configure_sets(
                self.schedule,
                (
                    FluidSystems::Prepare,
                    FluidSystems::Step,
                    FluidSystems::Writeback,
                )
                    .chain(),
            )
            .configure_sets(self.schedule, FluidSystems::Step.run_if(fluid_running))
            .add_systems(self.schedule, tick_clock.before(FluidSystems::Prepare));
    }
}

/// Decides whether this update steps and by how much.
fn tick_clock(time: Res<Time>, mut clock: ResMut<FluidClock>) {
    let base = time.delta_secs();
    let run = if clock.paused {
        if clock.pending_steps > 0 {
            clock.pending_steps -= 1;
            true
        } else {
            false
        }
    } else {
        true
    };
    // A paused single step advances by one host step at speed 1.
    let speed = if clock.paused {
        1.0
    } else {
        clock.speed.max(0.0)
    };
    clock.dt = if run && base > 0.0 { base * speed } else { 0.0 };
    if clock.dt > 0.0 {
        clock.elapsed += clock.dt as f64;
        clock.updates += 1;
    }
}
