//! The one Bevy layer every solver runs through: [`SolverPlugin<S>`] adds the
//! generic systems over a [`FluidSolver`], [`Fluid<S>`] holds the solver.
//!
//! | system | set | job |
//! |---|---|---|
//! | `create_solver` | `Prepare` | builds the solver for a new domain, applies parameter edits, drops it with the domain |
//! | `sync_walls` | `Prepare` | hands the walls (moving from their last pose) and sinks to the solver |
//! | `fill_blocks` | `Prepare` | fills [`FluidBlock`]s once walls exist, then relaxes the packing |
//! | `emit` | `Prepare` | runs the [`FluidEmitter`]s (particle solvers; others reject them) |
//! | `step_solver` | `Step` | one update of the clock's dt, with its substeps |
//! | `write_diagnostics` | `Writeback` | stage timers and counters into `DiagnosticsStore`, the [`FluidProfile`] |
//!
//! Whatever a solver rejects or bounds is logged the first time, kept as
//! [`Fluid::last_error`] and sent as a [`FluidEvent`] message.

use crate::colliders::{ColliderShape, LastPose, pose_of};
use crate::components::{
    EmitterCounter, FluidBlock, FluidDomain, FluidEmitter, FluidSink, FluidWall, SolverKind,
};
use crate::core::boundary::{Collider, Contact, Sink};
use crate::core::emitter::EmitterSpec;
use crate::core::error::ParamError;
use crate::core::limits::{MAX_ITERATIONS, MAX_PARTICLES};
use crate::core::solver::{FluidSolver, SolverError, SolverNotice};
use crate::core::timing::Stage;
use crate::diagnostics::{FluidProfile, HISTORY, StageReport};
use crate::schedule::{FluidClock, FluidSystems, fluid_running};
use bevy::diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic};
use bevy::ecs::schedule::InternedScheduleLabel;
use bevy::prelude::*;
use std::fmt;
use std::marker::PhantomData;
use std::time::{Duration, Instant};

/// What went wrong or had to be bounded.
#[derive(Debug, Clone, PartialEq)]
pub enum FluidProblem {
    /// A domain, parameter change, wall or emitter was invalid and not applied.
    Rejected(ParamError),
    /// The solver refused an update (its state before it is kept).
    Failed(SolverError),
    /// The update ran, but bounded or dropped work.
    Bounded(SolverNotice),
}

impl fmt::Display for FluidProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Rejected(e) => write!(f, "rejected: {e}"),
            Self::Failed(e) => e.fmt(f),
            Self::Bounded(n) => n.fmt(f),
        }
    }
}

/// Sent whenever a solver rejects input, fails an update or bounds its work,
/// so a game can react (pause, lower a setting, tell the player).
#[derive(Message, Debug, Clone, PartialEq)]
pub struct FluidEvent {
    /// The solver's name (`"sph"`, `"flip"`, `"lbm"`).
    pub solver: &'static str,
    /// The entity concerned: the domain, or the wall or emitter that was rejected.
    pub entity: Entity,
    /// What happened.
    pub problem: FluidProblem,
}

/// The solver of the world's domain (one domain per world).
#[derive(Resource)]
pub struct Fluid<S: FluidSolver> {
    /// The core solver.
    pub solver: S,
    /// The domain entity it belongs to.
    pub domain: Entity,
    /// Wall entities, in the order the solver sees its colliders.
    pub walls: Vec<Entity>,
    /// Time spent emitting in the last update.
    pub emit_time: Duration,
    /// Whether any emitter ran in the last update.
    pub emitted: bool,
    /// Wall time of the last whole update (emission and solver update).
    pub update_time: Duration,
    /// The last problem (invalid parameter, instability, bounded work), for UIs.
    pub last_error: Option<FluidProblem>,
    /// Problems reported since the domain was created.
    pub problems: u64,
}

impl<S: FluidSolver> Fluid<S> {
    fn new(solver: S, domain: Entity) -> Self {
        Self {
            solver,
            domain,
            walls: Vec::new(),
            emit_time: Duration::ZERO,
            emitted: false,
            update_time: Duration::ZERO,
            last_error: None,
            problems: 0,
        }
    }

    /// Particles (or fluid nodes).
    pub fn len(&self) -> usize {
        self.solver.elements()
    }

    /// `true` when the solver holds no fluid.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Keeps `problem` as the last error, logs it if it is new, and sends it.
    fn report(
        &mut self,
        entity: Entity,
        problem: FluidProblem,
        out: &mut MessageWriter<FluidEvent>,
    ) {
        if self.last_error.as_ref() != Some(&problem) {
            match &problem {
                FluidProblem::Failed(_) => error!("{}: {problem}", S::NAME),
                _ => warn!("{}: {problem}", S::NAME),
            }
        }
        out.write(FluidEvent {
            solver: S::NAME,
            entity,
            problem: problem.clone(),
        });
        self.last_error = Some(problem);
        self.problems += 1;
    }
}

/// Declares a solver's diagnostic path constants, `fluid/<solver>/<name>`:
/// `solver_paths! { "sph"; /// doc
/// STEP = "step", .. }`.
#[macro_export]
macro_rules! solver_paths {
    ($solver:literal; $($(#[$m:meta])* $name:ident = $leaf:literal),* $(,)?) => {
        $(
            $(#[$m])*
            pub const $name: bevy::diagnostic::DiagnosticPath =
                bevy::diagnostic::DiagnosticPath::const_new(concat!("fluid/", $solver, "/", $leaf));
        )*
    };
}

/// The stage timer paths of a solver, `fluid/<solver>/<stage>`, as an array
/// in the stage enum's order (a unit test checks the names against it).
#[macro_export]
macro_rules! stage_paths {
    ($solver:literal; $($leaf:literal),* $(,)?) => {
        [$(bevy::diagnostic::DiagnosticPath::const_new(concat!("fluid/", $solver, "/", $leaf))),*]
    };
}

/// The diagnostic paths of one solver: constants, registered by its plugin.
#[derive(Debug)]
pub struct SolverPaths {
    /// `fluid/<solver>/<stage>`, in the order of the solver's [`Stage::ALL`].
    pub stages: &'static [DiagnosticPath],
    /// The emitters' stage (particle solvers).
    pub emit: Option<DiagnosticPath>,
    /// The whole update (ms).
    pub step: DiagnosticPath,
    /// Substeps (or lattice steps) of the last update.
    pub substeps: DiagnosticPath,
    /// Bytes held by the solver.
    pub memory: DiagnosticPath,
    /// Problems reported since the domain was created.
    pub problems: DiagnosticPath,
    /// The solver's own counters, with their suffixes.
    pub counters: &'static [(DiagnosticPath, &'static str)],
}

/// What the Bevy layer needs of a solver beyond [`FluidSolver`]: where its
/// parameters sit in a [`FluidDomain`] and its diagnostics.
pub trait SolverIntegration: FluidSolver {
    /// This solver's parameters, when the domain asks for it.
    fn params_of(kind: &SolverKind) -> Option<&Self::Params>;
    /// Its diagnostic paths.
    fn paths() -> &'static SolverPaths;
    /// Writes its own counters after an update.
    fn write_counters(fluid: &Fluid<Self>, diagnostics: &mut Diagnostics);
}

/// Adds a solver's systems and diagnostics. [`crate::SphPlugin`],
/// [`crate::FlipPlugin`] and [`crate::LbmPlugin`] are this plugin for their solver.
pub struct SolverPlugin<S> {
    schedule: InternedScheduleLabel,
    _solver: PhantomData<fn() -> S>,
}

impl<S> SolverPlugin<S> {
    /// In `schedule`.
    pub fn new(schedule: InternedScheduleLabel) -> Self {
        Self {
            schedule,
            _solver: PhantomData,
        }
    }
}

impl<S: SolverIntegration> Plugin for SolverPlugin<S> {
    fn build(&self, app: &mut App) {
        app.add_message::<FluidEvent>()
            .init_resource::<FluidProfile>()
            .register_type::<FluidDomain>()
            .register_type::<FluidEmitter>()
            .register_type::<FluidBlock>()
            .add_systems(
                self.schedule,
                (
                    (
                        create_solver::<S>,
                        (
                            sync_walls::<S>,
                            fill_blocks::<S>,
                            emit::<S>.run_if(fluid_running),
                        )
                            .chain()
                            .run_if(resource_exists::<Fluid<S>>),
                    )
                        .chain()
                        .in_set(FluidSystems::Prepare),
                    step_solver::<S>
                        .run_if(resource_exists::<Fluid<S>>)
                        .in_set(FluidSystems::Step),
                    write_diagnostics::<S>
                        .run_if(resource_exists::<Fluid<S>>.and_then(fluid_running))
                        .in_set(FluidSystems::Writeback),
                ),
            );
        let paths = S::paths();
        let timers = paths.stages.iter().chain(&paths.emit).chain([&paths.step]);
        for path in timers {
            app.register_diagnostic(
                Diagnostic::new(path.clone())
                    .with_suffix("ms")
                    .with_max_history_length(HISTORY),
            );
        }
        let counters = [
            (&paths.substeps, ""),
            (&paths.memory, " B"),
            (&paths.problems, ""),
        ]
        .into_iter()
        .chain(paths.counters.iter().map(|(p, s)| (p, *s)));
        for (path, suffix) in counters {
            app.register_diagnostic(
                Diagnostic::new(path.clone())
                    .with_suffix(suffix)
                    .with_smoothing_factor(0.0)
                    .with_max_history_length(HISTORY),
            );
        }
    }
}

/// Creates the solver for a new domain that asks for it, applies parameter
/// edits (or rebuilds when the grid must change), drops it with the domain.
fn create_solver<S: SolverIntegration>(
    mut commands: Commands,
    domains: Query<(Entity, Ref<FluidDomain>)>,
    fluid: Option<ResMut<Fluid<S>>>,
    mut clock: ResMut<FluidClock>,
    mut events: MessageWriter<FluidEvent>,
) {
    let Some((entity, domain, params)) = domains
        .iter()
        .find_map(|(e, d)| S::params_of(&d.solver).cloned().map(|p| (e, d, p)))
    else {
        if fluid.is_some() {
            commands.remove_resource::<Fluid<S>>();
        }
        return;
    };
    let boundaries = domain.boundaries();
    let rebuild = fluid
        .as_ref()
        .is_some_and(|f| f.solver.needs_rebuild(&params, &boundaries));
    let fresh = fluid.as_ref().is_none_or(|f| f.domain != entity) || domain.is_added();
    let rejected = |error: ParamError, events: &mut MessageWriter<FluidEvent>| {
        error!("fluid domain {entity}: {error}");
        events.write(FluidEvent {
            solver: S::NAME,
            entity,
            problem: FluidProblem::Rejected(error),
        });
    };
    if fresh || rebuild {
        if let Err(e) = domain.validate() {
            rejected(e.within("domain"), &mut events);
            commands.remove_resource::<Fluid<S>>();
            return;
        }
        match S::create(params, boundaries) {
            Ok(solver) => {
                if fresh {
                    // The fluid's time starts with this update (tick_clock already ran).
                    clock.elapsed = clock.dt as f64;
                    clock.updates = clock.running() as u64;
                }
                commands.insert_resource(Fluid::new(solver, entity));
            }
            Err(e) => rejected(e.within(&format!("domain.{}", S::NAME)), &mut events),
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
                    .map_err(|e| e.within(&format!("domain.{}", S::NAME)))
            });
        match result {
            Ok(()) => {
                f.solver.set_domain(&boundaries);
                f.last_error = None;
            }
            Err(e) => f.report(entity, FluidProblem::Rejected(e), &mut events),
        }
    }
}

/// The walls a solver reads each update.
type WallQuery<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static FluidWall,
        &'static ColliderShape,
        &'static Transform,
        Option<&'static mut LastPose>,
    ),
>;

/// Hands the walls (in entity order: deterministic) and sinks to the solver.
/// Each wall moves from its pose at the last fluid update to its current
/// one; while the clock is paused the last pose stays, so a wall dragged
/// during a pause sweeps through the fluid on the next update.
fn sync_walls<S: SolverIntegration>(
    mut commands: Commands,
    mut fluid: ResMut<Fluid<S>>,
    clock: Res<FluidClock>,
    mut walls: WallQuery,
    sinks: Query<(Entity, &ColliderShape, &Transform), With<FluidSink>>,
) {
    let f = &mut *fluid;
    let mut list: Vec<_> = walls.iter_mut().collect();
    list.sort_by_key(|(e, ..)| *e);
    f.walls.clear();
    let out = f.solver.colliders_mut();
    out.clear();
    for (e, w, shape, t, last) in list {
        let pose = pose_of(t);
        let contact = Contact {
            restitution: w.restitution,
            friction: w.friction,
        };
        let mut c = Collider::new(shape.0.clone(), pose, contact);
        match last {
            Some(mut l) => {
                c.prev = l.0;
                if clock.running() {
                    l.0 = pose;
                }
            }
            None => {
                commands.entity(e).insert(LastPose(pose));
            }
        }
        out.push(c);
        f.walls.push(e);
    }
    let mut list: Vec<_> = sinks.iter().collect();
    list.sort_by_key(|(e, ..)| *e);
    f.solver.set_sinks(
        list.into_iter()
            .map(|(_, s, t)| Sink {
                shape: s.0.clone(),
                pose: pose_of(t),
            })
            .collect(),
    );
}

/// Fills new blocks (after the walls, so no particle starts inside one), then
/// relaxes the packing by the domain's `initial_relaxation`.
fn fill_blocks<S: SolverIntegration>(
    mut commands: Commands,
    mut fluid: ResMut<Fluid<S>>,
    blocks: Query<(Entity, &FluidBlock)>,
    domains: Query<&FluidDomain>,
    mut events: MessageWriter<FluidEvent>,
) {
    if blocks.is_empty() || fluid.solver.particle_spacing().is_none() {
        return;
    }
    let mut list: Vec<_> = blocks.iter().collect();
    list.sort_by_key(|(e, _)| *e);
    let domain = domains.get(fluid.domain).ok();
    let (dmin, dmax) = domain.map_or((Vec2::MIN, Vec2::MAX), |d| (d.min, d.max));
    let spacing = fluid.solver.particle_spacing().unwrap_or(1.0);
    for (e, b) in list {
        commands.entity(e).despawn();
        // Filled inside the domain only, and never past the particle limit.
        let (min, max, count) = b.clipped(dmin, dmax, spacing);
        let room = MAX_PARTICLES.saturating_sub(fluid.solver.elements()) as f64;
        let problem = if let Err(err) = b.validate() {
            Some(err.within("block"))
        } else if count.is_nan() || count > room {
            Some(ParamError::new(
                "block",
                format!("{count:.3e} particles"),
                format!("at most {MAX_PARTICLES} particles in the domain ({room} more)"),
            ))
        } else {
            None
        };
        match problem {
            Some(error) => fluid.report(e, FluidProblem::Rejected(error), &mut events),
            None if max.x > min.x && max.y > min.y => {
                fluid.solver.fill_rect(min, max, b.velocity);
            }
            None => {}
        }
    }
    let relax = domain
        .map(|d| d.initial_relaxation.min(MAX_ITERATIONS))
        .unwrap_or(0);
    fluid.solver.relax(relax);
}

/// Runs the emitters in entity order (deterministic) for the clock's dt.
fn emit<S: SolverIntegration>(
    mut fluid: ResMut<Fluid<S>>,
    clock: Res<FluidClock>,
    mut emitters: Query<(Entity, &FluidEmitter, &Transform, &mut EmitterCounter)>,
    mut events: MessageWriter<FluidEvent>,
) {
    let start = Instant::now();
    let f = &mut *fluid;
    f.emitted = false;
    let spacing = f.solver.particle_spacing();
    let mut list: Vec<_> = emitters.iter_mut().collect();
    list.sort_by_key(|(e, ..)| *e);
    for (e, em, t, mut counter) in list {
        let Some(spacing) = spacing else {
            let error = ParamError::new(
                "emitter",
                e,
                format!("no emitter: the {} solver has no particles", S::NAME),
            );
            f.report(e, FluidProblem::Rejected(error), &mut events);
            continue;
        };
        if let Err(err) = em.validate() {
            f.report(
                e,
                FluidProblem::Rejected(err.within("emitter")),
                &mut events,
            );
            continue;
        }
        let spec = EmitterSpec {
            position: t.translation.truncate(),
            direction: t.rotation.mul_vec3(em.direction.extend(0.0)).truncate(),
            speed: em.speed,
            rate: em.rate,
            width: em.width.max(spacing),
            // Every emitter stops at the crate's particle limit.
            max_particles: Some(
                em.max_particles
                    .unwrap_or(u32::MAX)
                    .min(MAX_PARTICLES as u32),
            ),
        };
        let alive = f.solver.elements();
        let solver = &mut f.solver;
        counter
            .state
            .advance(&spec, clock.dt, spacing, alive, |p, v| solver.spawn(p, v));
        counter.emitted = counter.state.emitted;
        f.emitted = true;
    }
    f.emit_time = start.elapsed();
}

/// One update of the clock's dt.
fn step_solver<S: SolverIntegration>(
    mut fluid: ResMut<Fluid<S>>,
    clock: Res<FluidClock>,
    mut events: MessageWriter<FluidEvent>,
) {
    let start = Instant::now();
    let f = &mut *fluid;
    let mut notices = Vec::new();
    let result = f.solver.update(clock.dt, &mut notices);
    let domain = f.domain;
    if let Err(e) = result {
        f.report(domain, FluidProblem::Failed(e), &mut events);
    }
    for n in notices {
        f.report(domain, FluidProblem::Bounded(n), &mut events);
    }
    f.update_time = start.elapsed() + f.emit_time;
}

/// Stage timers and counters into `DiagnosticsStore`; the profile for UIs.
fn write_diagnostics<S: SolverIntegration>(
    fluid: Res<Fluid<S>>,
    mut diagnostics: Diagnostics,
    mut profile: ResMut<FluidProfile>,
) {
    let paths = S::paths();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let mut stages = Vec::with_capacity(paths.stages.len() + 1);
    if let Some(p) = &paths.emit {
        stages.push(StageReport {
            path: p.as_str(),
            name: "emit",
            ms: ms(fluid.emit_time),
            ran: fluid.emitted,
        });
    }
    let timers = fluid.solver.timers().stages();
    debug_assert_eq!(timers.len(), S::Stage::ALL.len());
    stages.extend(timers.iter().zip(paths.stages).map(|(st, p)| StageReport {
        path: p.as_str(),
        name: st.name,
        ms: ms(st.time),
        ran: st.ran,
    }));
    for (st, path) in stages.iter().zip(paths.emit.iter().chain(paths.stages)) {
        if st.ran {
            diagnostics.add_measurement(path, || st.ms);
        }
    }
    let s = &fluid.solver;
    diagnostics.add_measurement(&paths.step, || ms(fluid.update_time));
    diagnostics.add_measurement(&paths.substeps, || s.substeps() as f64);
    diagnostics.add_measurement(&paths.memory, || s.memory_bytes() as f64);
    diagnostics.add_measurement(&paths.problems, || fluid.problems as f64);
    S::write_counters(&fluid, &mut diagnostics);
    *profile = FluidProfile {
        solver: s.label(),
        stages,
        update_ms: ms(fluid.update_time),
        substeps: s.substeps(),
    };
}

/// The profiler rows of a solver in run order: `emit` (particle solvers),
/// then its stages.
pub fn stage_names<S: SolverIntegration>() -> impl Iterator<Item = &'static str> {
    S::paths()
        .emit
        .as_ref()
        .map(|_| "emit")
        .into_iter()
        .chain(S::Stage::ALL.iter().map(|s| s.name()))
}

/// `fluid/<solver>/<name>` for a stage or counter name (look-ups in tests and UIs;
/// the systems write through the constant paths).
pub fn path_of(solver: &str, name: &str) -> DiagnosticPath {
    DiagnosticPath::new(format!("fluid/{solver}/{name}"))
}

/// Checks that a solver's constant paths name its core stages (unit tests).
#[cfg(test)]
pub(crate) fn check_stage_paths<S: SolverIntegration>() {
    let p = S::paths();
    assert_eq!(p.stages.len(), S::Stage::ALL.len());
    for (path, st) in p.stages.iter().zip(S::Stage::ALL) {
        assert_eq!(path.as_str(), format!("fluid/{}/{}", S::NAME, st.name()));
    }
    if let Some(e) = &p.emit {
        assert_eq!(e.as_str(), format!("fluid/{}/emit", S::NAME));
    }
    let prefix = format!("fluid/{}/", S::NAME);
    for path in [&p.step, &p.substeps, &p.memory]
        .into_iter()
        .chain(p.counters.iter().map(|(p, _)| p))
    {
        assert!(path.as_str().starts_with(&prefix), "{}", path.as_str());
    }
}
