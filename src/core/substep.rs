//! The CFL substep partition shared by the particle solvers.

/// Splits one update of `dt` into substeps as long as the solver's stability
/// bound allows, never shorter than `dt / max_substeps` (then the update is
/// marked capped) nor longer than `dt / min_substeps`. The last two substeps
/// share what is left: a sliver substep would turn a density error into a
/// kick ∝ 1/Δt.
#[derive(Debug, Clone, Copy)]
pub struct Substeps {
    dt: f32,
    t: f32,
    min_dt: f32,
    max_dt: f32,
    capped: bool,
    rule: CapRule,
}

/// Where `max_substeps` applies when the stability bound wants shorter steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapRule {
    /// The bound is raised to `dt / max_substeps` before the last two
    /// substeps share what is left: no substep is a sliver (SPH: a density
    /// error corrected in a sliver becomes a kick ∝ 1/Δt).
    BeforeSplit,
    /// A substep shorter than `dt / max_substeps` is lengthened to it (or to
    /// what is left): capped substeps all have the same length (FLIP).
    AfterSplit,
}

/// One substep of a [`Substeps`] partition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Substep {
    /// Its length (s).
    pub dt: f32,
    /// `true` when `max_substeps` bound it (the stability bound wanted it shorter).
    pub capped: bool,
    /// Where it starts and ends, as fractions of the update (walls move over them).
    pub from: f32,
    /// End fraction.
    pub to: f32,
}

impl Substeps {
    /// The partition of an update of `dt` into `min_substeps..=max_substeps` substeps.
    pub fn new(dt: f32, min_substeps: u32, max_substeps: u32, rule: CapRule) -> Self {
        Self {
            dt,
            t: 0.0,
            min_dt: dt / max_substeps as f32,
            max_dt: dt / min_substeps as f32,
            capped: false,
            rule,
        }
    }

    /// `true` while part of the update is left.
    pub fn remaining(&self) -> bool {
        self.t < self.dt * (1.0 - 1e-6)
    }

    /// The next substep for the solver's stable step `stable` (not yet taken).
    pub fn next(&mut self, stable: f32) -> Substep {
        let remaining = self.dt - self.t;
        let mut stable = stable.min(self.max_dt);
        let split = |stable: f32| {
            if stable >= remaining {
                remaining
            } else if stable * 2.0 >= remaining {
                remaining * 0.5
            } else {
                stable
            }
        };
        let (sub, capped) = match self.rule {
            CapRule::BeforeSplit => {
                let capped = stable < self.min_dt;
                if capped {
                    stable = self.min_dt;
                }
                (split(stable), capped)
            }
            CapRule::AfterSplit => {
                let sub = split(stable);
                if sub < self.min_dt {
                    (self.min_dt.min(remaining), true)
                } else {
                    (sub, false)
                }
            }
        };
        self.capped |= capped;
        Substep {
            dt: sub,
            capped,
            from: self.t / self.dt,
            to: ((self.t + sub) / self.dt).min(1.0),
        }
    }

    /// Takes `sub` (a substep that ran; a rejected one is simply not taken).
    pub fn take(&mut self, sub: &Substep) {
        self.t += sub.dt;
    }

    /// Whether any substep was capped.
    pub fn capped(&self) -> bool {
        self.capped
    }

    /// The shortest substep allowed.
    pub fn min_dt(&self) -> f32 {
        self.min_dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Substep lengths of an update of 1 s for a constant stable step.
    fn partition(stable: f32, min: u32, max: u32) -> (Vec<f32>, bool) {
        let mut s = Substeps::new(1.0, min, max, CapRule::BeforeSplit);
        let mut out = Vec::new();
        while s.remaining() {
            let sub = s.next(stable);
            s.take(&sub);
            out.push(sub.dt);
        }
        (out, s.capped())
    }

    #[test]
    fn substeps_cover_the_update_without_slivers() {
        // 0.3 s steps: 0.3, 0.3, then the last 0.4 s in two halves.
        let close = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
        };
        let (subs, capped) = partition(0.3, 1, 64);
        assert!(close(&subs, &[0.3, 0.3, 0.2, 0.2]), "{subs:?}");
        assert!(!capped);
        let (subs, capped) = partition(1e-6, 1, 4);
        assert!(close(&subs, &[0.25; 4]), "{subs:?}");
        assert!(capped, "the stability bound wanted more than 4 substeps");
        let (subs, capped) = partition(10.0, 4, 64);
        assert!(close(&subs, &[0.25; 4]), "min_substeps: {subs:?}");
        assert!(!capped);
        // After the split: capped substeps are dt / max_substeps, the rest what is left.
        let mut s = Substeps::new(1.0, 1, 4, CapRule::AfterSplit);
        let mut subs = Vec::new();
        while s.remaining() {
            let sub = s.next(0.3);
            s.take(&sub);
            subs.push(sub.dt);
        }
        assert!(close(&subs, &[0.3, 0.3, 0.25, 0.15]), "{subs:?}");
        assert!(s.capped());
    }
}
