//! Per-stage timers. The core records wall time per named stage; the Bevy layer
//! copies the figures into `DiagnosticsStore`.

use std::time::{Duration, Instant};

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

/// A fixed list of stages, reset at the start of every update.
#[derive(Debug, Clone)]
pub struct StageTimes {
    stages: Vec<StageTime>,
}

impl StageTimes {
    /// Stages in run order.
    pub fn new(names: &[&'static str]) -> Self {
        Self {
            stages: names
                .iter()
                .map(|&name| StageTime {
                    name,
                    time: Duration::ZERO,
                    ran: false,
                })
                .collect(),
        }
    }

    /// Zeroes every stage.
    pub fn reset(&mut self) {
        for s in &mut self.stages {
            s.time = Duration::ZERO;
            s.ran = false;
        }
    }

    /// Runs `f` as stage `index` and adds its wall time.
    #[inline]
    pub fn time<R>(&mut self, index: usize, f: impl FnOnce() -> R) -> R {
        let start = Instant::now();
        let r = f();
        let s = &mut self.stages[index];
        s.time += start.elapsed();
        s.ran = true;
        r
    }

    /// Adds `d` to stage `index` (measured by the caller).
    pub fn add(&mut self, index: usize, d: Duration) {
        let s = &mut self.stages[index];
        s.time += d;
        s.ran = true;
    }

    /// Marks stage `index` as run (its work was fused into another stage's timer).
    pub fn mark_ran(&mut self, index: usize) {
        self.stages[index].ran = true;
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
