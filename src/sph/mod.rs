//! The Bevy layer of the SPH solver: [`SphPlugin`].
//!
//! [`SphFluid`] (a resource) owns the core [`SphSolver`]; it exists only while a
//! [`FluidDomain`] asks for SPH, so a scene without SPH allocates and runs nothing.
//!
//! | system | set | job |
//! |---|---|---|
//! | `create_sph` | `Prepare` | builds the solver for a new domain, applies parameter edits |
//! | `fill_blocks` | `Prepare` | fills [`FluidBlock`]s, then relaxes the packing |
//! | `step_sph` | `Step` | syncs walls and sinks, emits, advances with CFL substeps |
//! | `write_sph_diagnostics` | `Writeback` | timers, counters, accuracy into `DiagnosticsStore` |

use crate::colliders::{ColliderShape, WallQuery, gather_colliders, gather_sinks};
use crate::components::{
    EmitterCounter, FluidBlock, FluidDomain, FluidEmitter, FluidSink, SolverKind,
};
use crate::core::emitter::EmitterSpec;
use crate::core::sph::SphSolver;
use crate::diagnostics::{FluidProfile, StageReport, sph as paths};
use crate::schedule::{FluidClock, FluidSystems};
use bevy::diagnostic::{Diagnostics, DiagnosticsStore};
use bevy::ecs::schedule::InternedScheduleLabel;
use bevy::prelude::*;
use std::time::{Duration, Instant};

/// The SPH solver of the world's domain.
#[derive(Resource)]
pub struct SphFluid {
    /// The core solver.
    pub solver: SphSolver,
    /// The domain entity it belongs to.
    pub domain: Entity,
    /// Time spent emitting in the last update.
    pub emit_time: Duration,
    /// Whether any emitter ran in the last update.
    pub emitted: bool,
    /// Wall time of the last whole update.
    pub update_time: Duration,
    /// The last error (invalid parameter, instability), for UIs.
    pub last_error: Option<String>,
}

impl SphFluid {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.solver.particles.len()
    }

    /// `true` when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.solver.particles.is_empty()
    }
}

/// Adds the SPH systems to the fluid schedule.
pub struct SphPlugin {
    schedule: InternedScheduleLabel,
}

impl SphPlugin {
    /// In `schedule`.
    pub fn new(schedule: InternedScheduleLabel) -> Self {
        Self { schedule }
    }
}

impl Plugin for SphPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<FluidDomain>()
            .register_type::<FluidEmitter>()
            .register_type::<FluidBlock>()
            .add_systems(
                self.schedule,
                (
                    (create_sph, fill_blocks.run_if(resource_exists::<SphFluid>))
                        .chain()
                        .in_set(FluidSystems::Prepare),
                    step_sph
                        .run_if(resource_exists::<SphFluid>)
                        .in_set(FluidSystems::Step),
                    write_sph_diagnostics
                        .run_if(resource_exists::<SphFluid>)
                        .in_set(FluidSystems::Writeback),
                ),
            );
    }
}

/// Creates the solver for a new SPH domain, or applies parameter edits; drops it with the domain.
fn create_sph(
    mut commands: Commands,
    domains: Query<(Entity, Ref<FluidDomain>)>,
    fluid: Option<ResMut<SphFluid>>,
    mut clock: ResMut<FluidClock>,
) {
    let Some((entity, domain)) = domains
        .iter()
        .find(|(_, d)| matches!(d.solver, SolverKind::Sph(_)))
    else {
        if fluid.is_some() {
            commands.remove_resource::<SphFluid>();
        }
        return;
    };
    let SolverKind::Sph(params) = domain.solver else {
        return;
    };
    let fresh = fluid.as_ref().is_none_or(|f| f.domain != entity) || domain.is_added();
    if fresh {
        if let Err(e) = domain.validate() {
            error!("fluid domain {entity}: {}", e.within("domain"));
            commands.remove_resource::<SphFluid>();
            return;
        }
        match SphSolver::new(params, domain.boundaries()) {
            Ok(solver) => {
                // The fluid's time starts with this update (tick_clock already ran).
                clock.elapsed = clock.dt as f64;
                clock.updates = clock.running() as u64;
                commands.insert_resource(SphFluid {
                    solver,
                    domain: entity,
                    emit_time: Duration::ZERO,
                    emitted: false,
                    update_time: Duration::ZERO,
                    last_error: None,
                });
            }
            Err(e) => error!("fluid domain {entity}: {}", e.within("domain.sph")),
        }
    } else if domain.is_changed()
        && let Some(mut f) = fluid
    {
        let result = domain
            .validate()
            .map_err(|e| e.within("domain"))
            .and_then(|_| {
                f.solver
                    .set_params(params)
                    .map_err(|e| e.within("domain.sph"))
            });
        match result {
            Ok(()) => {
                let b = domain.boundaries();
                f.solver.boundaries.domain = b.domain;
                f.solver.boundaries.domain_contact = b.domain_contact;
                f.last_error = None;
            }
            Err(e) => {
                warn!("rejected parameter change: {e}");
                f.last_error = Some(e.to_string());
            }
        }
    }
}

/// Fills new blocks (after walls exist, so no particle starts inside one).
fn fill_blocks(
    mut commands: Commands,
    mut fluid: ResMut<SphFluid>,
    blocks: Query<(Entity, &FluidBlock)>,
    domains: Query<&FluidDomain>,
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
    let relax = domains
        .get(f.domain)
        .map(|d| d.initial_relaxation)
        .unwrap_or(0);
    f.solver.relax(relax);
}

/// Syncs walls, sinks and emitters, then advances the solver by the clock's dt.
#[allow(clippy::too_many_arguments)]
fn step_sph(
    mut commands: Commands,
    mut fluid: ResMut<SphFluid>,
    clock: Res<FluidClock>,
    mut walls: WallQuery,
    sinks: Query<(Entity, &ColliderShape, &Transform), With<FluidSink>>,
    mut emitters: Query<(Entity, &FluidEmitter, &Transform, &mut EmitterCounter)>,
) {
    let start = Instant::now();
    let f = &mut *fluid;
    let dt = clock.dt;
    gather_colliders(
        &mut walls,
        &mut commands,
        &mut f.solver.boundaries.colliders,
    );
    f.solver.boundaries.sinks = gather_sinks(&sinks);
    // Emit (entity order: deterministic).
    let t_emit = Instant::now();
    let spacing = f.solver.params().particle_spacing;
    let mut list: Vec<_> = emitters.iter_mut().collect();
    list.sort_by_key(|(e, ..)| *e);
    f.emitted = false;
    for (e, em, t, mut counter) in list {
        if let Err(err) = em.validate() {
            error!("emitter {e}: {}", err.within("emitter"));
            continue;
        }
        let spec = EmitterSpec {
            position: t.translation.truncate(),
            direction: t.rotation.mul_vec3(em.direction.extend(0.0)).truncate(),
            speed: em.speed,
            rate: em.rate,
            width: em.width.max(spacing),
            max_particles: em.max_particles,
        };
        let alive = f.solver.particles.len();
        let solver = &mut f.solver;
        counter
            .state
            .advance(&spec, dt, spacing, alive, |p, v| solver.spawn(p, v));
        counter.emitted = counter.state.emitted;
        f.emitted = true;
    }
    f.emit_time = t_emit.elapsed();
    if let Err(e) = f.solver.step(dt) {
        error!("{e}");
        f.last_error = Some(e.to_string());
    }
    if f.solver.stats.substeps_capped {
        // The CFL bound wanted more substeps than `max_substeps`: say so (once per episode).
        let msg = format!(
            "CFL not met: the update needed more than max_substeps = {} substeps",
            f.solver.params().max_substeps
        );
        if f.last_error.as_deref() != Some(msg.as_str()) {
            warn!("{msg}");
            f.last_error = Some(msg);
        }
    }
    if f.solver.stats.nonfinite_removed > 0 && f.last_error.is_none() {
        let msg = format!(
            "instability: {} particles reached non-finite state and were removed",
            f.solver.stats.nonfinite_removed
        );
        warn!("{msg}");
        f.last_error = Some(msg);
    }
    f.update_time = start.elapsed();
}

fn write_sph_diagnostics(
    fluid: Res<SphFluid>,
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
    let mut stages = Vec::with_capacity(8);
    stages.push(StageReport {
        path: "fluid/sph/emit".into(),
        name: "emit",
        ms: ms(fluid.emit_time),
        ran: fluid.emitted,
    });
    stages.extend(crate::diagnostics::stage_reports("sph", s.timers.stages()));
    crate::diagnostics::publish_stages(&stages, &mut diagnostics, &store);
    let stats = &s.stats;
    diagnostics.add_measurement(&paths::STEP, || ms(fluid.update_time));
    diagnostics.add_measurement(&paths::PARTICLES, || s.particles.len() as f64);
    diagnostics.add_measurement(&paths::MEAN_NEIGHBOURS, || stats.mean_neighbours as f64);
    diagnostics.add_measurement(&paths::SUBSTEPS, || stats.substeps as f64);
    diagnostics.add_measurement(&paths::REJECTED_SUBSTEPS, || stats.rejected_substeps as f64);
    diagnostics.add_measurement(&paths::PRESSURE_ITERATIONS, || {
        stats.pressure_iterations_total as f64
    });
    diagnostics.add_measurement(&paths::MEMORY, || s.memory_bytes() as f64);
    diagnostics.add_measurement(&paths::DENSITY_ERROR_MEAN, || {
        stats.density_error_mean as f64 * 100.0
    });
    diagnostics.add_measurement(&paths::DENSITY_ERROR_MAX, || {
        stats.density_error_max as f64 * 100.0
    });
    diagnostics.add_measurement(&paths::MAX_CFL, || stats.max_cfl as f64);
    diagnostics.add_measurement(&paths::MAX_SPEED, || stats.max_speed as f64);
    *profile = FluidProfile {
        solver: "sph",
        stages,
        update_ms: ms(fluid.update_time),
        substeps: stats.substeps,
    };
}
