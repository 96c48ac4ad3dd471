//! Emitters that add particles at an exact rate.
//!
//! The count is driven by an accumulator in simulation time, so after time `T`
//! an emitter has produced `⌊rate · T⌋` particles whatever the step size (the
//! coursework's emitter reset its timer each frame and so emitted at most one
//! particle per frame). Particles born within a step are placed where they
//! would be had they been born at their exact time, and spread over lanes
//! across the nozzle, so they never overlap.

use glam::Vec2;

/// What an emitter emits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmitterSpec {
    /// Nozzle centre (m).
    pub position: Vec2,
    /// Emission direction (normalised internally).
    pub direction: Vec2,
    /// Exit speed (m/s).
    pub speed: f32,
    /// Particles per second.
    pub rate: f32,
    /// Nozzle width (m); particles are spread over `round(width / spacing)` lanes.
    pub width: f32,
    /// Pause while the domain holds this many particles or more.
    pub max_particles: Option<u32>,
}

/// The running state of one emitter.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EmitterState {
    accum: f64,
    /// Particles emitted so far.
    pub emitted: u64,
}

impl EmitterState {
    /// Advances by `dt` and calls `spawn(position, velocity)` for each new particle.
    /// `alive` is the domain's current particle count (for the cap).
    pub fn advance(
        &mut self,
        spec: &EmitterSpec,
        dt: f32,
        spacing: f32,
        alive: usize,
        mut spawn: impl FnMut(Vec2, Vec2),
    ) {
        if let Some(cap) = spec.max_particles
            && alive >= cap as usize
        {
            return;
        }
        let rate = spec.rate as f64;
        if rate <= 0.0 || dt <= 0.0 {
            return;
        }
        let a0 = self.accum;
        self.accum += rate * dt as f64;
        let mut n = self.accum.floor() as u64;
        if let Some(cap) = spec.max_particles {
            n = n.min((cap as usize).saturating_sub(alive) as u64);
        }
        let dir = spec.direction.normalize_or(Vec2::X);
        let side = dir.perp();
        let lanes = (spec.width / spacing).round().max(1.0) as u64;
        for k in 1..=n {
            // The k-th threshold was crossed at τ = (k − a0) / rate into the step.
            let tau = ((k as f64 - a0) / rate) as f32;
            let age = (dt - tau).max(0.0);
            let lane = self.emitted % lanes;
            let offset = (lane as f32 - (lanes - 1) as f32 * 0.5) * spacing;
            spawn(
                spec.position + side * offset + dir * (spec.speed * age),
                dir * spec.speed,
            );
            self.emitted += 1;
        }
        self.accum -= n as f64;
        if spec.max_particles.is_some() && self.accum >= 1.0 {
            // Capped this step: do not bank the surplus into a later burst.
            self.accum = self.accum.fract();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_is_rate_times_time_for_any_step() {
        for &hz in &[30.0f32, 60.0, 144.0, 7.0] {
            let spec = EmitterSpec {
                position: Vec2::ZERO,
                direction: Vec2::X,
                speed: 1.0,
                rate: 123.0,
                width: 0.1,
                max_particles: None,
            };
            let mut st = EmitterState::default();
            let mut t = 0.0f64;
            for _ in 0..(hz as usize * 3) {
                st.advance(&spec, 1.0 / hz, 0.01, 0, |_, _| {});
                t += (1.0 / hz) as f64;
                let expect = 123.0 * t;
                assert!(
                    (st.emitted as f64 - expect).abs() <= 1.0,
                    "{hz} Hz: {} vs {expect}",
                    st.emitted
                );
            }
        }
    }
}
