//! Per-stage timers. Each solver names its stages in an enum (made by
//! [`stages!`](crate::stages)); the solver times each stage once, where it
//! calls the stage's method, and the Bevy layer copies the figures into
//! `DiagnosticsStore` under `fluid/<solver>/<stage>`.

use std::marker::PhantomData;
use std::time::{Duration, Instant};

/// A solver's stage: one method of the solver, one profiler row, one
/// diagnostic path, all with the same name.
pub trait Stage: Copy + Eq + std::fmt::Debug + Send + Sync + 'static {
    /// Every stage, in run order.
    const ALL: &'static [Self];
    /// The name shared by the solver's method, the profiler row and the diagnostic path.
    fn name(self) -> &'static str;
    /// Position in [`Stage::ALL`].
    fn index(self) -> usize;
}

/// Declares a stage enum: `stages! { pub enum FlipStage { Sort = "sort", .. } }`.
#[macro_export]
macro_rules! stages {
    ($(#[$m:meta])* $vis:vis enum $name:ident { $($(#[$vm:meta])* $var:ident = $s:literal),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name { $($(#[$vm])* $var),* }
        impl $crate::core::timing::Stage for $name {
            const ALL: &'static [Self] = &[$(Self::$var),*];
            fn name(self) -> &'static str {
                match self { $(Self::$var => $s),* }
            }
            fn index(self) -> usize {
                self as usize
            }
        }
    };
}

/// Time spent in one stage during the last update (summed over substeps).
#[derive(Debug, Clone, Copy)]
pub struct StageTime {
    /// Stage name, e.g. `"neighbours"`.
    pub name: &'static str,
    /// Accumulated time.
    pub time: Duration,
    /// `false` when the scene's parameters made the stage a no-op and it was skipped.
    pub ran: bool,
}

/// The stages of one solver, reset at the start of every update.
#[derive(Debug, Clone)]
pub struct StageTimes<S: Stage> {
    stages: Vec<StageTime>,
    _stage: PhantomData<S>,
}

impl<S: Stage> Default for StageTimes<S> {
    fn default() -> Self {
        Self {
            stages: S::ALL
                .iter()
                .map(|s| StageTime {
                    name: s.name(),
                    time: Duration::ZERO,
                    ran: false,
                })
                .collect(),
            _stage: PhantomData,
        }
    }
}

impl<S: Stage> StageTimes<S> {
    /// Zeroes every stage.
    pub fn reset(&mut self) {
        for s in &mut self.stages {
            s.time = Duration::ZERO;
            s.ran = false;
        }
    }

    /// Runs `f` as `stage` and adds its wall time.
    #[inline]
    pub fn time<R>(&mut self, stage: S, f: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let r = f();
        self.add(stage, start.elapsed());
        r
    }

    /// Adds `d` to `stage` (measured by the caller).
    pub fn add(&mut self, stage: S, d: Duration) {
        let s = &mut self.stages[stage.index()];
        s.time += d;
        s.ran = true;
    }

    /// Time of `stage` in this update.
    pub fn get(&self, stage: S) -> Duration {
        self.stages[stage.index()].time
    }

    /// The stages in run order.
    pub fn stages(&self) -> &[StageTime] {
        &self.stages
    }

    /// Total time of all stages.
    pub fn total(&self) -> Duration {
        self.stages.iter().map(|s| s.time).sum()
    }
}

/// A solver that times its stages: `self.timed(FlipStage::Sort, Self::sort)`
/// runs the stage's method and adds its wall time to the stage's row.
pub trait Timed: Sized {
    /// The solver's stage enum.
    type Stage: Stage;
    /// The solver's timers.
    fn stage_times(&mut self) -> &mut StageTimes<Self::Stage>;
    /// Runs `f` as `stage`, timing it.
    #[inline]
    fn timed<R>(&mut self, stage: Self::Stage, f: impl FnOnce(&mut Self) -> R) -> R {
        let start = Instant::now();
        let r = f(self);
        self.stage_times().add(stage, start.elapsed());
        self.after_stage(stage);
        r
    }
    /// Called after every timed stage: the blow-up guard's probe of a replay
    /// (see [`crate::core::guard`]); nothing by default.
    #[inline]
    fn after_stage(&mut self, _stage: Self::Stage) {}
}
