//! The Bevy layer of the FLIP solver: [`FlipPlugin`].
//!
//! [`FlipFluid`] (a resource) owns the core [`FlipSolver`]; it exists only
//! while a [`FluidDomain`] asks for FLIP, so other scenes allocate and run
//! nothing of it. [`FlipPointer`] is the pointer push (the render layer sets
//! it from mouse motion; games may set it from anything).
//!
//! | system | set | job |
//! |---|---|---|
//! | `create_flip` | `Prepare` | builds the solver for a new domain, applies parameter edits |
//! | `fill_flip_blocks` | `Prepare` | seeds [`FluidBlock`]s (after walls exist) |
//! | `step_flip` | `Step` | syncs walls, sinks and the pointer, advances with CFL substeps |
//! | `write_flip_diagnostics` | `Writeback` | stage timers, projection iterations and residual, volume drift |

use crate::colliders::{ColliderShape, WallQuery, gather_colliders, gather_sinks};
use crate::components::{FluidBlock, FluidDomain, FluidSink, SolverKind};
use crate::core::flip::{FlipParams, FlipSolver, Pointer};
use crate::diagnostics::{FluidProfile, flip as paths};
use crate::schedule::{FluidClock, FluidSystems};
use bevy::diagnostic::{Diagnostics, DiagnosticsStore};
use bevy::ecs::schedule::InternedScheduleLabel;
use bevy::prelude::*;
use std::time::{Duration, Instant};

/// The FLIP solver of the world's domain.
#[derive(Resource)]
pub struct FlipFluid {
    /// The core solver.
    pub solver: FlipSolver,
    /// The domain entity it belongs to.
    pub domain: Entity,
    /// Wall time of the last whole update.
    pub update_time: Duration,
    /// The last error (invalid parameter, instability), for UIs.
    pub last_error: Option<String>,
}

impl FlipFluid {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.solver.particles.len()
    }

    /// `true` when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.solver.particles.is_empty()
    }
}

/// The pointer that pushes FLIP fluid (position and velocity in world units),
/// or `None`. Cleared after every update that read it.
#[derive(Resource, Debug, Clone, Copy, Default, Reflect)]
#[reflect(Resource)]
pub struct FlipPointer {
    /// Position (m) and velocity (m/s).
    pub push: Option<(Vec2, Vec2)>,
}

/// Adds the FLIP systems to the fluid schedule.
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
        app.register_type::<FluidDomain>()
            .register_type::<FlipPointer>()
            .init_resource::<FlipPointer>()
            .add_systems(
                self.schedule,
                (
                    (
                        create_flip,
                        fill_flip_blocks.run_if(resource_exists::<FlipFluid>),
                    )
                        .chain()
                        .in_set(FluidSystems::Prepare),
                    step_flip
                        .run_if(resource_exists::<FlipFluid>)
                        .in_set(FluidSystems::Step),
                    write_flip_diagnostics
                        .run_if(resource_exists::<FlipFluid>)
                        .in_set(FluidSystems::Writeback),
                ),
            );
    }
}

fn flip_params(d: &FluidDomain) -> Option<FlipParams> {
    match d.solver {
        SolverKind::Flip(p) => Some(p),
        _ => None,
    }
}

/// Creates the solver for a new FLIP domain or applies parameter edits; drops it with the domain.
fn create_flip(
    mut commands: Commands,
    domains: Query<(Entity, Ref<FluidDomain>)>,
    fluid: Option<ResMut<FlipFluid>>,
    mut clock: ResMut<FluidClock>,
) {
    let Some((entity, domain, params)) = domains
        .iter()
        .find_map(|(e, d)| flip_params(&d).map(|p| (e, d, p)))
    else {
        if fluid.is_some() {
            commands.remove_resource::<FlipFluid>();
        }
        return;
    };
    // A new domain, or a change the grid cannot take in place, builds anew.
    let rebuild = fluid.as_ref().is_some_and(|f| {
        let o = f.solver.params();
        o.cell_size != params.cell_size
            || o.particles_per_cell != params.particles_per_cell
            || o.container != params.container
    });
    let fresh = fluid.as_ref().is_none_or(|f| f.domain != entity) || domain.is_added();
    if fresh || rebuild {
        if let Err(e) = domain.validate() {
            error!("fluid domain {entity}: {}", e.within("domain"));
            commands.remove_resource::<FlipFluid>();
            return;
        }
        match FlipSolver::new(params, domain.boundaries()) {
            Ok(solver) => {
                if fresh {
                    clock.elapsed = clock.dt as f64;
                    clock.updates = clock.running() as u64;
                }
                commands.insert_resource(FlipFluid {
                    solver,
                    domain: entity,
                    update_time: Duration::ZERO,
                    last_error: None,
                });
            }
            Err(e) => error!("fluid domain {entity}: {}", e.within("domain.flip")),
        }
    } else if domain.is_changed()
        && let Some(mut f) = fluid
    {
        match f.solver.set_params(params) {
            Ok(()) => f.last_error = None,
            Err(e) => {
                let e = e.within("domain.flip");
                warn!("rejected parameter change: {e}");
                f.last_error = Some(e.to_string());
            }
        }
    }
}

/// Seeds new blocks once walls exist, so no particle starts inside one.
fn fill_flip_blocks(
    mut commands: Commands,
    mut fluid: ResMut<FlipFluid>,
    blocks: Query<(Entity, &FluidBlock)>,
    mut walls: WallQuery,
) {
    if blocks.is_empty() {
        return;
    }
    let f = &mut *fluid;
    gather_colliders(
        &mut walls,
        &mut commands,
        &mut f.solver.boundaries.colliders,
    );
    let mut list: Vec<_> = blocks.iter().collect();
    list.sort_by_key(|(e, _)| *e);
    for (e, b) in list {
        f.solver.fill_rect(b.min, b.max, b.velocity);
        commands.entity(e).despawn();
    }
}

/// Syncs walls, sinks and the pointer, then advances by the clock's dt.
fn step_flip(
    mut commands: Commands,
    mut fluid: ResMut<FlipFluid>,
    clock: Res<FluidClock>,
    mut walls: WallQuery,
    sinks: Query<(Entity, &ColliderShape, &Transform), With<FluidSink>>,
    mut pointer: ResMut<FlipPointer>,
) {
    let start = Instant::now();
    let f = &mut *fluid;
    gather_colliders(
        &mut walls,
        &mut commands,
        &mut f.solver.boundaries.colliders,
    );
    f.solver.boundaries.sinks = gather_sinks(&sinks);
    f.solver.set_pointer(
        pointer
            .push
            .take()
            .map(|(position, velocity)| Pointer { position, velocity }),
    );
    if let Err(e) = f.solver.step(clock.dt) {
        error!("{e}");
        f.last_error = Some(e.to_string());
    }
    let st = &f.solver.stats;
    let msg = if st.substeps_capped {
        Some(format!(
            "CFL not met: the update needed more than max_substeps = {} substeps",
            f.solver.params().max_substeps
        ))
    } else if st.nonfinite_removed > 0 {
        Some(format!(
            "instability: {} particles reached a non-finite state and were removed",
            st.nonfinite_removed
        ))
    } else {
        None
    };
    if let Some(msg) = msg
        && f.last_error.as_deref() != Some(msg.as_str())
    {
        warn!("{msg}");
        f.last_error = Some(msg);
    }
    f.update_time = start.elapsed();
}

fn write_flip_diagnostics(
    fluid: Res<FlipFluid>,
    clock: Res<FluidClock>,
    mut diagnostics: Diagnostics,
    mut profile: ResMut<FluidProfile>,
    store: Res<DiagnosticsStore>,
) {
    if !clock.running() {
        return;
    }
    let s = &fluid.solver;
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let stages = crate::diagnostics::stage_reports("flip", s.timers.stages());
    crate::diagnostics::publish_stages(&stages, &mut diagnostics, &store);
    let st = &s.stats;
    diagnostics.add_measurement(&paths::STEP, || ms(fluid.update_time));
    diagnostics.add_measurement(&paths::PARTICLES, || s.particles.len() as f64);
    diagnostics.add_measurement(&paths::FLUID_CELLS, || st.fluid_cells as f64);
    diagnostics.add_measurement(&paths::SUBSTEPS, || st.substeps as f64);
    diagnostics.add_measurement(&paths::PRESSURE_ITERATIONS, || {
        st.pressure_iterations as f64
    });
    diagnostics.add_measurement(&paths::RESIDUAL, || st.residual);
    diagnostics.add_measurement(&paths::DIVERGENCE, || st.divergence);
    diagnostics.add_measurement(&paths::VOLUME_DRIFT, || st.volume_drift * 100.0);
    diagnostics.add_measurement(&paths::MAX_CFL, || st.max_cfl as f64);
    diagnostics.add_measurement(&paths::MAX_SPEED, || st.max_speed as f64);
    diagnostics.add_measurement(&paths::KINETIC_ENERGY, || st.kinetic_energy);
    diagnostics.add_measurement(&paths::MEMORY, || s.memory_bytes() as f64);
    *profile = FluidProfile {
        solver: "flip",
        stages,
        update_ms: ms(fluid.update_time),
        substeps: st.substeps,
    };
}
