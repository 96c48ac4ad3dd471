//! Headless runs: a scene for a number of fluid updates without a window,
//! with what a test, a benchmark or the `headless` example needs to know
//! about it: timings, counts, and every problem the solver reported.
//!
//! ```no_run
//! use bevy_fluid::headless::HeadlessRun;
//! use bevy_fluid::scene::FluidScene;
//! let scene = FluidScene::load("assets/scenes/sph_bath.ron").unwrap();
//! let run = HeadlessRun::new(&scene).run(60).unwrap();
//! assert_eq!(run.report.exit_code(), 0);
//! ```

use crate::FluidPlugins;
use crate::core::particles::Particles;
use crate::diagnostics::FluidProfile;
use crate::flip::FlipFluid;
use crate::lbm::LbmFluid;
use crate::plugin::{FluidEvent, FluidProblem, stage_names};
use crate::scene::{FluidScene, SceneLibrary};
use crate::schedule::FluidClock;
use crate::sph::SphFluid;
use bevy::diagnostic::DiagnosticsStore;
use bevy::ecs::message::{MessageCursor, Messages};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use std::collections::BTreeMap;

/// Exit code of a run that ended frozen (its last update failed) or with
/// non-finite values.
pub const EXIT_UNSOUND: i32 = 3;

/// A problem the solver reported during the run, with how often.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportedProblem {
    /// `rejected`, `failed` or `bounded`.
    pub kind: &'static str,
    /// The first report's message.
    pub message: String,
    /// Times reported.
    pub count: u64,
    /// Fluid update (1-based) of the first report.
    pub first_update: u64,
    /// What groups reports: the field (rejected) or the kind of bound.
    key: String,
}

/// What a headless run measured.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    /// Scene name.
    pub scene: String,
    /// Fluid updates run.
    pub updates: u64,
    /// Substeps (or lattice steps) summed over the updates.
    pub substeps: u64,
    /// Wall time of all updates (ms).
    pub update_ms: f64,
    /// Length of one update (s of simulated time).
    pub time_step: f64,
    /// Per stage: total ms and whether it ran at all.
    pub stages: BTreeMap<String, (f64, bool)>,
    /// The solver's stage names, in run order.
    pub stage_names: Vec<&'static str>,
    /// Particles or lattice nodes.
    pub elements: usize,
    /// `"particles"` or `"lattice nodes"`.
    pub unit: &'static str,
    /// Bytes held by the solver.
    pub memory: usize,
    /// Non-finite values left or removed.
    pub nonfinite: u64,
    /// Forces on the colliders (LBM).
    pub forces: Vec<[f32; 2]>,
    /// The `fluid/*` diagnostics at the end.
    pub diagnostics: BTreeMap<String, f64>,
    /// Every distinct problem reported, in order of first report.
    pub problems: Vec<ReportedProblem>,
    /// The last update failed: the fluid was frozen when the run ended.
    pub frozen: bool,
    /// Samples every [`HeadlessRun::window`] updates (a soak run), else empty.
    pub windows: Vec<Window>,
}

/// What a soak run samples at the end of each window of updates.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Window {
    /// Updates done at the sample.
    pub updates: u64,
    /// Wall time per update over the window (ms).
    pub ms_per_update: f64,
    /// Bytes held by the solver.
    pub memory: usize,
    /// Particles or lattice nodes.
    pub elements: usize,
    /// Non-finite values held.
    pub nonfinite: u64,
}

impl RunReport {
    /// Wall time per update (ms): what a game running one update per frame feels.
    pub fn ms_per_update(&self) -> f64 {
        self.update_ms / self.updates.max(1) as f64
    }

    /// Substeps (or lattice steps) per update.
    pub fn substeps_per_update(&self) -> f64 {
        self.substeps as f64 / self.updates.max(1) as f64
    }

    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        if self.update_ms > 0.0 {
            self.updates as f64 * self.time_step / (self.update_ms * 1e-3)
        } else {
            0.0
        }
    }

    /// 0 for a sound run, [`EXIT_UNSOUND`] when it ended frozen or non-finite.
    pub fn exit_code(&self) -> i32 {
        if self.frozen || self.nonfinite > 0 {
            EXIT_UNSOUND
        } else {
            0
        }
    }

    /// Times reported of problems of `kind`.
    pub fn count(&self, kind: &str) -> u64 {
        self.problems
            .iter()
            .filter(|p| p.kind == kind)
            .map(|p| p.count)
            .sum()
    }
}

/// A headless app running one scene.
pub struct HeadlessRun {
    /// The app (inspect its resources after [`Self::run`]).
    pub app: App,
    /// What the run measured.
    pub report: RunReport,
    cursor: MessageCursor<FluidEvent>,
    last_failed: u64,
    window: u64,
    on_window: Option<WindowHook>,
}

/// What [`HeadlessRun::on_window`] calls with each sampled window.
type WindowHook = Box<dyn FnMut(&Window)>;

impl HeadlessRun {
    /// An app with the scene loaded and one fixed update per `app.update()`.
    pub fn new(scene: &FluidScene) -> Self {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, FluidPlugins::default().headless()))
            .insert_resource(Time::<Fixed>::from_seconds(scene.time_step as f64))
            .insert_resource(TimeUpdateStrategy::FixedTimesteps(1))
            .insert_resource(SceneLibrary::new(vec![scene.clone()]));
        app.finish();
        app.cleanup();
        let cursor = app.world().resource::<Messages<FluidEvent>>().get_cursor();
        Self {
            app,
            report: RunReport {
                scene: scene.name.clone(),
                time_step: scene.time_step as f64,
                ..Default::default()
            },
            cursor,
            last_failed: 0,
            window: 0,
            on_window: None,
        }
    }

    /// Calls `f` with each window as it is sampled (a soak run's live
    /// output: a run of days shows its progress, not only its end).
    pub fn on_window(mut self, f: impl FnMut(&Window) + 'static) -> Self {
        self.on_window = Some(Box::new(f));
        self
    }

    /// Samples time per update, memory and non-finite values every `updates`
    /// updates into [`RunReport::windows`] (a soak run; 0 = never).
    pub fn window(mut self, updates: u64) -> Self {
        self.window = updates;
        self
    }

    /// `(memory, elements, non-finite values held)` of the active solver.
    fn holdings(&self) -> Option<(usize, usize, u64)> {
        let world = self.app.world();
        if let Some(f) = world.get_resource::<SphFluid>() {
            let s = &f.solver;
            Some((
                s.memory_bytes(),
                s.particles.len(),
                s.particles.nonfinite() as u64,
            ))
        } else if let Some(f) = world.get_resource::<FlipFluid>() {
            let s = &f.solver;
            Some((
                s.memory_bytes(),
                s.particles.len(),
                s.particles.nonfinite() as u64,
            ))
        } else {
            world.get_resource::<LbmFluid>().map(|f| {
                let s = &f.solver;
                let (w, h) = s.size();
                (s.memory_bytes(), w * h, s.nonfinite() as u64)
            })
        }
    }

    /// Runs `updates` fluid updates. Fails, with the reason the solver gave,
    /// when the scene produced no solver.
    pub fn run(mut self, updates: u64) -> Result<Self, String> {
        let mut frames = 0;
        let mut window_ms = 0.0;
        // The first frame runs no fixed update; a paused clock none at all.
        while self.updates() < updates && frames < updates + 10 {
            let before = self.updates();
            self.app.update();
            frames += 1;
            self.collect_problems();
            if self.updates() > before {
                let p = self.app.world().resource::<FluidProfile>();
                let r = &mut self.report;
                r.update_ms += p.update_ms;
                r.substeps += p.substeps as u64;
                for s in &p.stages {
                    let e = r.stages.entry(s.name.to_string()).or_insert((0.0, false));
                    e.0 += s.ms;
                    e.1 |= s.ran;
                }
                window_ms += p.update_ms;
                let done = self.updates();
                if self.window > 0
                    && done.is_multiple_of(self.window)
                    && let Some((memory, elements, nonfinite)) = self.holdings()
                {
                    let w = Window {
                        updates: done,
                        ms_per_update: window_ms / self.window as f64,
                        memory,
                        elements,
                        nonfinite,
                    };
                    if let Some(f) = self.on_window.as_mut() {
                        f(&w);
                    }
                    self.report.windows.push(w);
                    window_ms = 0.0;
                }
            }
        }
        if updates == 0 {
            // Build the solver (or learn why not) without stepping it.
            self.app.update();
            self.collect_problems();
        }
        self.report.updates = self.updates();
        self.summarise()?;
        self.report.frozen = self.last_failed > 0 && self.last_failed == self.report.updates;
        Ok(self)
    }

    fn updates(&self) -> u64 {
        self.app.world().resource::<FluidClock>().updates
    }

    fn collect_problems(&mut self) {
        let update = self.updates();
        let world = self.app.world();
        let messages = world.resource::<Messages<FluidEvent>>();
        for ev in self.cursor.read(messages) {
            // Grouped by what went wrong, not by the numbers in the message.
            let (kind, key, message) = match &ev.problem {
                FluidProblem::Rejected(e) => ("rejected", e.field.clone(), e.to_string()),
                FluidProblem::Failed(e) => ("failed", String::new(), e.to_string()),
                FluidProblem::Bounded(n) => {
                    let key = format!("{:?}", std::mem::discriminant(n));
                    ("bounded", key, n.to_string())
                }
            };
            if kind == "failed" {
                self.last_failed = update;
            }
            let problems = &mut self.report.problems;
            match problems.iter_mut().find(|p| p.kind == kind && p.key == key) {
                Some(p) => p.count += 1,
                None => problems.push(ReportedProblem {
                    kind,
                    message,
                    count: 1,
                    first_update: update,
                    key,
                }),
            }
        }
    }

    /// What the active solver holds, whichever it is.
    fn summarise(&mut self) -> Result<(), String> {
        let world = self.app.world();
        let r = &mut self.report;
        let particles = |r: &mut RunReport, p: &Particles, memory: usize, removed: u64| {
            r.elements = p.len();
            r.unit = "particles";
            r.memory = memory;
            r.nonfinite = p.nonfinite() as u64 + removed;
        };
        if let Some(f) = world.get_resource::<SphFluid>() {
            let s = &f.solver;
            particles(r, &s.particles, s.memory_bytes(), s.stats.nonfinite_removed);
            r.stage_names = stage_names::<crate::core::sph::SphSolver>().collect();
        } else if let Some(f) = world.get_resource::<FlipFluid>() {
            let s = &f.solver;
            particles(r, &s.particles, s.memory_bytes(), s.stats.nonfinite_removed);
            r.stage_names = stage_names::<crate::core::flip::FlipSolver>().collect();
        } else if let Some(f) = world.get_resource::<LbmFluid>() {
            let s = &f.solver;
            let (w, h) = s.size();
            r.elements = w * h;
            r.unit = "lattice nodes";
            r.memory = s.memory_bytes();
            r.nonfinite = s.nonfinite() as u64;
            r.forces = s.collider_forces().iter().map(|v| [v.x, v.y]).collect();
            r.stage_names = stage_names::<crate::core::lbm::LbmSolver>().collect();
        } else {
            let why: Vec<String> = r
                .problems
                .iter()
                .filter(|p| p.kind == "rejected")
                .map(|p| p.message.clone())
                .collect();
            return Err(if why.is_empty() {
                "the scene produced no solver".to_string()
            } else {
                format!("the scene produced no solver: {}", why.join("; "))
            });
        }
        let store = world.resource::<DiagnosticsStore>();
        for d in store.iter() {
            let path = d.path().as_str();
            if path.starts_with("fluid/")
                && let Some(v) = d.value()
            {
                r.diagnostics.insert(path.to_string(), v);
            }
        }
        Ok(())
    }

    /// The particles of a particle solver.
    pub fn particles(&self) -> Option<&Particles> {
        let world = self.app.world();
        world
            .get_resource::<SphFluid>()
            .map(|f| &f.solver.particles)
            .or(world
                .get_resource::<FlipFluid>()
                .map(|f| &f.solver.particles))
    }
}
