//! The blow-up guard of the particle solvers.
//!
//! Every update is checked once per substep, for free from what the substep
//! loop measures anyway: non-finite positions or velocities, and the largest
//! speed against [`speed_limit`] (a bound no sound flow of the scene reaches;
//! velocities set directly on the particles beyond it count as a blow-up).
//! When a check trips, the solver restores the state it saved at the start of
//! the update ([`Snapshot`]) and
//!
//! 1. replays the update with a [`Probe`] after every stage, which names the
//!    stage that first wrote a bad value (the replay is deterministic, so it
//!    reproduces the run unless the trip came from solver state that the
//!    snapshot does not hold; then the stage is reported as unknown);
//! 2. redoes the update with 4× its substeps when `max_substeps` leaves
//!    room, else keeps the update as it first ran (non-finite particles
//!    removed and counted, as always). Speeds are not clamped: a clamp to the
//!    energy bound turned the IISPH blade test (`tests/sph_physics.rs`) from
//!    sound into 120 particles lost to NaN.
//!
//! Whatever happened is reported as one [`BlowUp`]
//! ([`crate::core::solver::SolverNotice::BlowUp`]).

use crate::core::par;
use crate::core::particles::Particles;
use glam::Vec2;
use std::fmt;

/// What tripped the guard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BadValue {
    /// Non-finite positions, velocities, densities, pressures or grid velocities.
    NonFinite {
        /// Particles (or grid values) with a non-finite value.
        count: usize,
    },
    /// A speed beyond the limit (m/s).
    Speed {
        /// Largest speed (m/s).
        speed: f32,
        /// The limit (m/s).
        limit: f32,
    },
}

impl fmt::Display for BadValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { count } => write!(f, "{count} non-finite particles or grid values"),
            Self::Speed { speed, limit } => {
                write!(f, "speed {speed:.3e} m/s over the limit {limit:.3e} m/s")
            }
        }
    }
}

/// [`BlowUp::stage`] when the update started over the limit (an earlier
/// update that could not be redone was kept as it ran).
pub const START: &str = "start";

/// A tripped guard, as reported.
#[derive(Debug, Clone, PartialEq)]
pub struct BlowUp {
    /// What tripped it in the first run.
    pub what: BadValue,
    /// The stage (its profiler row name) that first wrote a bad value in the
    /// replay; `None` when the replay did not reproduce it.
    pub stage: Option<&'static str>,
    /// Substep of the update (from 0) where the replay found it.
    pub substep: u32,
    /// `true` when the update redone with more substeps held.
    pub recovered: bool,
    /// Substeps of the kept update.
    pub substeps: u32,
}

impl fmt::Display for BlowUp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "blow-up ({}) ", self.what)?;
        match self.stage {
            Some(s) => write!(
                f,
                "first written by stage `{s}` in substep {}",
                self.substep
            )?,
            None => write!(f, "not reproduced by the replay")?,
        }
        if self.recovered {
            write!(
                f,
                "; recovered: the update redone in {} substeps",
                self.substeps
            )
        } else {
            write!(
                f,
                "; kept as run in {} substeps (at the substep cap or still tripping); non-finite particles removed",
                self.substeps
            )
        }
    }
}

/// The speed no sound update reaches: four times the free-fall speed over the
/// domain's diagonal `l`, plus the fastest particle ever put in (`inflow`:
/// blocks, emitters) and the walls' speed, and ten kernel or cell widths `h`
/// per update (a floor for scenes without gravity). Energy bounds a sound
/// flow's speeds by the first two; a speed four times over is an instability.
pub fn speed_limit(gravity: Vec2, l: f32, inflow: f32, wall_speed: f32, h: f32, dt: f32) -> f32 {
    4.0 * ((2.0 * gravity.length() * l).sqrt() + inflow + wall_speed) + 10.0 * h / dt
}

/// Largest finite speed, and how many velocities or positions are not finite.
pub fn finite_speed(parts: &Particles) -> (f32, usize) {
    let (bad, speed) = scan(parts, &[]);
    (speed, bad)
}

/// How many particles hold a non-finite position, velocity or value of
/// `fields` (those as long as the particles), and the largest speed of the
/// others, in one pass.
fn scan(parts: &Particles, fields: &[&[f32]]) -> (usize, f32) {
    let n = parts.len();
    let (pos, vel) = (&parts.pos, &parts.vel);
    let (bad, speed2) = par::count_max(n, |i| {
        let bad = !(pos[i].is_finite() && vel[i].is_finite())
            || fields.iter().any(|f| f.len() == n && !f[i].is_finite());
        (bad, if bad { 0.0 } else { vel[i].length_squared() })
    });
    // The root of the largest square (sqrt is monotonic): one per pass.
    (bad, speed2.sqrt())
}

/// The per-stage check of a replay.
#[derive(Debug, Clone, Default)]
pub struct Probe {
    /// Checking after every stage (only while replaying).
    pub on: bool,
    /// Speed limit of the update (m/s).
    pub limit: f32,
    /// Current substep of the update.
    pub substep: u32,
    /// Its length (s).
    pub dt: f32,
    /// The first stage found writing a bad value, with its substep.
    pub first: Option<(&'static str, u32, BadValue)>,
}

impl Probe {
    /// Checks the particles (and any per-particle `fields` of the same length)
    /// after `stage`; keeps the first bad one.
    pub fn check(&mut self, stage: &'static str, parts: &Particles, fields: &[&[f32]]) {
        if !self.on || self.first.is_some() {
            return;
        }
        if let Some(bad) = check(parts, fields, self.limit) {
            self.first = Some((stage, self.substep, bad));
        }
    }

    /// [`Probe::check`] after a stage that moves positions without setting
    /// velocities (a position correction): the displacement from `prev`, the
    /// positions at the substep's start, counts as a speed too.
    pub fn check_moved(&mut self, stage: &'static str, parts: &Particles, prev: &[Vec2]) {
        self.check(stage, parts, &[]);
        if !self.on || self.first.is_some() || prev.len() != parts.len() || self.dt <= 0.0 {
            return;
        }
        let pos = &parts.pos;
        let speed = par::max(pos.len(), |i| (pos[i] - prev[i]).length_squared()).sqrt() / self.dt;
        if speed > self.limit {
            let limit = self.limit;
            self.first = Some((stage, self.substep, BadValue::Speed { speed, limit }));
        }
    }
}

/// What a substep tripped, from the count it newly removed as non-finite and
/// its fastest particle: non-finite first, then a speed over `limit`.
pub fn trip(nonfinite: u64, fastest: f32, limit: f32) -> Option<BadValue> {
    if nonfinite > 0 {
        Some(BadValue::NonFinite {
            count: nonfinite as usize,
        })
    } else if fastest > limit {
        Some(BadValue::Speed {
            speed: fastest,
            limit,
        })
    } else {
        None
    }
}

/// Non-finite values first, then the speed limit.
pub fn check(parts: &Particles, fields: &[&[f32]], limit: f32) -> Option<BadValue> {
    let (count, speed) = scan(parts, fields);
    if count > 0 {
        return Some(BadValue::NonFinite { count });
    }
    (speed > limit).then_some(BadValue::Speed { speed, limit })
}

/// The particle state at the start of an update, kept in buffers that are
/// reused (no allocation per update once warm).
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// A counter the solver restores with the state (its removed
    /// particles), so that a replay does not count them again.
    pub counter: u64,
    parts: Particles,
    /// Per-particle fields the solver carries between updates (SPH:
    /// pressures; FLIP: APIC's affine rows).
    fields: Vec<Vec<f32>>,
    vectors: Vec<Vec<Vec2>>,
}

impl Snapshot {
    /// Saves `parts` and the per-particle `fields` and `vectors`.
    pub fn save(&mut self, parts: &Particles, fields: &[&[f32]], vectors: &[&[Vec2]]) {
        self.parts.clone_from(parts);
        copy_all(&mut self.fields, fields);
        copy_all(&mut self.vectors, vectors);
    }

    /// [`Snapshot::save`], returning [`finite_speed`] of `parts` from the
    /// copy's pass.
    pub fn save_scanning(
        &mut self,
        parts: &Particles,
        fields: &[&[f32]],
        vectors: &[&[Vec2]],
    ) -> (f32, usize) {
        let scanned = self.parts.copy_scanning(parts);
        copy_all(&mut self.fields, fields);
        copy_all(&mut self.vectors, vectors);
        scanned
    }

    /// Restores what [`Snapshot::save`] kept, in the same order.
    pub fn restore(
        &self,
        parts: &mut Particles,
        fields: &mut [&mut Vec<f32>],
        vectors: &mut [&mut Vec<Vec2>],
    ) {
        parts.clone_from(&self.parts);
        for (to, from) in fields.iter_mut().zip(&self.fields) {
            to.clone_from(from);
        }
        for (to, from) in vectors.iter_mut().zip(&self.vectors) {
            to.clone_from(from);
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.parts.memory_bytes()
            + self.fields.iter().map(|f| f.capacity() * 4).sum::<usize>()
            + self.vectors.iter().map(|f| f.capacity() * 8).sum::<usize>()
    }
}

/// `to[k] = from[k]` for every `k`, reusing `to`'s buffers.
fn copy_all<T: Copy>(to: &mut Vec<Vec<T>>, from: &[&[T]]) {
    to.resize_with(from.len(), Vec::new);
    for (t, f) in to.iter_mut().zip(from) {
        t.clear();
        t.extend_from_slice(f);
    }
}

/// A particle solver the guard can replay and redo.
pub trait Guarded {
    /// Restores the state saved at the update's start, dropping warm starts.
    fn restore_snapshot(&mut self);
    /// Keeps the state a tripped update ended with (when it cannot be redone
    /// with more substeps), for [`Guarded::restore_result`] after the replay.
    fn keep_result(&mut self);
    /// Restores what [`Guarded::keep_result`] kept, with its substep count.
    fn restore_result(&mut self);
    /// The update's substeps, at least `min_substeps`; with `stop`, returns
    /// at the first substep that trips the guard.
    fn run_substeps(
        &mut self,
        dt: f32,
        min_substeps: u32,
        limit: f32,
        stop: bool,
    ) -> Option<BadValue>;
    /// The per-stage probe.
    fn probe_mut(&mut self) -> &mut Probe;
    /// The particles.
    fn particles(&self) -> &Particles;
    /// Substeps the last run took.
    fn substeps_taken(&self) -> u32;
    /// `(min_substeps, max_substeps)`.
    fn substep_bounds(&self) -> (u32, u32);
}

/// After an update that tripped the guard (run to its end): the replay that
/// names the stage; then, when the substep cap leaves room, the update redone
/// with 4× its substeps, else the tripped update kept as it ran (see the
/// module doc).
pub fn recover<S: Guarded>(s: &mut S, dt: f32, what: BadValue, limit: f32) -> BlowUp {
    let (min, max) = s.substep_bounds();
    let taken = s.substeps_taken().max(1);
    let retry = taken.saturating_mul(4).clamp(min, max);
    let redo = retry > taken;
    if !redo {
        s.keep_result();
    }
    s.restore_snapshot();
    // A start already over the limit (an earlier update kept as it ran) needs no replay.
    let first = match check(s.particles(), &[], limit) {
        Some(bad) => Some((START, 0, bad)),
        None => {
            *s.probe_mut() = Probe {
                on: true,
                limit,
                ..Probe::default()
            };
            s.run_substeps(dt, min, limit, true);
            let probe = s.probe_mut();
            probe.on = false;
            probe.first.take()
        }
    };
    let recovered = if redo {
        s.restore_snapshot();
        s.run_substeps(dt, retry, limit, false).is_none()
    } else {
        s.restore_result();
        false
    };
    BlowUp {
        what,
        stage: first.map(|f| f.0),
        substep: first.map_or(0, |f| f.1),
        recovered,
        substeps: s.substeps_taken(),
    }
}
