//! The update under the guard: `step` saves the particles, runs the
//! substeps (CFL-bounded, at least one; the first also measures the
//! volume, separates and reseeds), measures the energies, and on a
//! blow-up hands the update to [`guard::recover`] (restore, replay with
//! probes between the stages, redo at more substeps or bound).

use super::{FlipSolver, FlipStage};
use crate::core::error::ParamError;
use crate::core::guard::{self, BadValue, Guarded, Probe};
use crate::core::par;
use crate::core::particles::Particles;
use crate::core::substep::{CapRule, Substeps};
use crate::core::timing::{Stage, Timed};

impl FlipSolver {
    /// Advances by `dt` in as many substeps as the CFL bound needs.
    /// Colliders move from their `prev` to their `pose` over the update.
    pub fn step(&mut self, dt: f32) -> Result<(), ParamError> {
        par::run(|| self.step_inner(dt))
    }

    fn step_inner(&mut self, dt: f32) -> Result<(), ParamError> {
        crate::core::error::check_dt(dt)?;
        self.timers.reset();
        self.stats.blow_up = None;
        let p = self.params;
        let wall = self.boundaries.max_wall_speed(dt);
        self.stats.reseeded = 0;
        let d = self.boundaries.domain;
        let limit = guard::speed_limit(
            p.gravity,
            (d.max - d.min).length(),
            self.inflow_speed,
            wall,
            p.cell_size,
            dt,
        );
        // Non-finite input (set through the API) is dropped by the first sort
        // and counted, not taken for a blow-up.
        let (start_speed, input_bad) = self.snapshot.save_scanning(
            &self.particles,
            &[],
            &[&self.transfer.cx, &self.transfer.cy],
        );
        self.snapshot.counter = self.stats.nonfinite_removed;
        self.input_bad = input_bad;
        self.start_speed = start_speed;
        if let Some(what) = self.run_substeps(dt, 1, limit, false) {
            self.stats.blow_up = Some(guard::recover(self, dt, what, limit));
            self.stats.blow_ups += 1;
        }
        for c in &mut self.boundaries.colliders {
            c.prev = c.pose;
        }
        self.boundaries.set_substep(0.0, 1.0, 0.0);
        self.stats.total_substeps += self.stats.substeps as u64;
        Ok(())
    }

    /// The guard's check after `stage` while replaying: the face velocities,
    /// then the particles.
    pub(super) fn probe_stage(&mut self, stage: FlipStage) {
        if !self.probe.on || self.probe.first.is_some() {
            return;
        }
        let (u, v) = (&self.grid.u, &self.grid.v);
        let bad =
            par::count(u.len(), |i| !u[i].is_finite()) + par::count(v.len(), |i| !v[i].is_finite());
        if bad > 0 {
            let sub = self.probe.substep;
            self.probe.first = Some((stage.name(), sub, BadValue::NonFinite { count: bad }));
        } else {
            self.probe.check(stage.name(), &self.particles, &[]);
        }
    }
}

impl Guarded for FlipSolver {
    /// The particles and APIC rows of the update's start; the projection's
    /// and the volume correction's warm starts are dropped (they may hold
    /// the blow-up's values).
    fn restore_snapshot(&mut self) {
        self.snapshot.restore(
            &mut self.particles,
            &mut [],
            &mut [&mut self.transfer.cx, &mut self.transfer.cy],
        );
        self.stats.nonfinite_removed = self.snapshot.counter;
        self.pressure.phi.fill(0.0);
        self.volume.psi.fill(0.0);
        self.volume.sep.clear();
        self.transfer.k1_ready = false;
    }

    /// The update's substeps, at least `min_substeps`; with `stop`, returns
    /// at the first substep that trips the guard (non-finite particles, which
    /// the next sort removes and counts, or a speed over `limit`).
    fn run_substeps(
        &mut self,
        dt: f32,
        min_substeps: u32,
        limit: f32,
        stop: bool,
    ) -> Option<BadValue> {
        let input_bad = self.input_bad;
        let p = self.params;
        let wall = self.boundaries.max_wall_speed(dt);
        let mut n = 0u32;
        let mut max_cfl = 0.0f32;
        let mut iters = 0;
        let mut tripped = None;
        let removed = self.stats.nonfinite_removed;
        let mut steps = Substeps::new(dt, min_substeps, p.max_substeps, CapRule::AfterSplit);
        // The state the update started from (a replay restores it).
        let mut vmax = self.start_speed.max(wall);
        // The fastest particle's acceleration over the last substep: where a
        // collapse or an impact builds pressure, more than gravity's.
        let mut accel = 0.0f32;
        let mut fastest = 0.0f32;
        while steps.remaining() {
            let sub = steps.next(self.stable_dt(vmax, accel));
            self.boundaries.set_substep(sub.from, sub.to, sub.dt);
            self.probe.substep = n;
            self.probe.dt = sub.dt;
            self.substep(sub.dt, n == 0);
            steps.take(&sub);
            let before = vmax;
            fastest = self.moved.speed;
            vmax = fastest.max(wall);
            accel = ((vmax - before) / sub.dt).max(0.0);
            max_cfl = max_cfl.max(self.stats.advection_cfl);
            iters += self.stats.pressure_iterations;
            n += 1;
            self.stats.last_dt = sub.dt;
            if tripped.is_none() {
                let bad = (self.stats.nonfinite_removed - removed).saturating_sub(input_bad as u64);
                tripped = guard::trip(bad, fastest, limit);
            }
            if stop && (tripped.is_some() || self.probe.first.is_some()) {
                break;
            }
        }
        // What the last substep left non-finite (the next sort drops it).
        if tripped.is_none() && self.moved.nonfinite > 0 {
            let count = self.moved.nonfinite;
            tripped = Some(guard::BadValue::NonFinite { count });
        }
        self.stats.max_speed = fastest;
        if !(stop && tripped.is_some()) {
            self.boundaries.set_substep(0.0, 1.0, 0.0);
            self.timed(FlipStage::Measure, Self::measure_energies);
            if p.separation > 0.0 && p.separation_iterations > 1 {
                self.timed(FlipStage::Separation, Self::separation_rounds);
                if tripped.is_none() {
                    tripped = guard::check(&self.particles, &[], limit);
                }
            }
        }
        self.stats.substeps_capped = steps.capped();
        self.stats.substeps = n;
        self.stats.max_cfl = max_cfl;
        self.stats.pressure_iterations_total = iters;
        tripped
    }

    fn keep_result(&mut self) {
        self.result.save(
            &self.particles,
            &[],
            &[&self.transfer.cx, &self.transfer.cy],
        );
        self.result.counter = self.stats.substeps as u64;
    }

    fn restore_result(&mut self) {
        self.result.restore(
            &mut self.particles,
            &mut [],
            &mut [&mut self.transfer.cx, &mut self.transfer.cy],
        );
        self.stats.substeps = self.result.counter as u32;
        self.pressure.phi.fill(0.0);
        self.volume.psi.fill(0.0);
        self.volume.sep.clear();
        self.transfer.k1_ready = false;
    }

    fn probe_mut(&mut self) -> &mut Probe {
        &mut self.probe
    }

    fn particles(&self) -> &Particles {
        &self.particles
    }

    fn substeps_taken(&self) -> u32 {
        self.stats.substeps
    }

    fn substep_bounds(&self) -> (u32, u32) {
        (1, self.params.max_substeps)
    }
}
