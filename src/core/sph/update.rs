//! SPH as a [`FluidSolver`]: an update is [`SphSolver::step`] with its CFL substeps.

use super::{SphParams, SphSolver, SphStage};
use crate::core::boundary::{Boundaries, Collider, Sink};
use crate::core::error::ParamError;
use crate::core::solver::{FluidSolver, SolverError, SolverNotice};
use crate::core::timing::{StageTimes, Timed};
use glam::Vec2;

impl Timed for SphSolver {
    type Stage = SphStage;
    fn stage_times(&mut self) -> &mut StageTimes<SphStage> {
        &mut self.timers
    }
}

impl FluidSolver for SphSolver {
    type Params = SphParams;
    type Stage = SphStage;
    const NAME: &'static str = "sph";

    fn create(params: SphParams, boundaries: Boundaries) -> Result<Self, ParamError> {
        SphSolver::new(params, boundaries)
    }

    fn params(&self) -> &SphParams {
        SphSolver::params(self)
    }

    fn set_params(&mut self, params: SphParams) -> Result<(), ParamError> {
        SphSolver::set_params(self, params)
    }

    /// Particles need no grid of their own: every change applies in place.
    fn needs_rebuild(&self, _params: &SphParams, _boundaries: &Boundaries) -> bool {
        false
    }

    fn set_domain(&mut self, b: &Boundaries) {
        self.boundaries.domain = b.domain;
        self.boundaries.domain_contact = b.domain_contact;
    }

    fn colliders_mut(&mut self) -> &mut Vec<Collider> {
        &mut self.boundaries.colliders
    }

    fn set_sinks(&mut self, sinks: Vec<Sink>) {
        self.boundaries.sinks = sinks;
    }

    fn particle_spacing(&self) -> Option<f32> {
        Some(self.params.particle_spacing)
    }

    fn elements(&self) -> usize {
        self.particles.len()
    }

    fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        SphSolver::spawn(self, pos, vel);
    }

    fn fill_rect(&mut self, min: Vec2, max: Vec2, vel: Vec2) -> usize {
        SphSolver::fill_rect(self, min, max, vel)
    }

    fn relax(&mut self, iterations: u32) {
        SphSolver::relax(self, iterations);
    }

    fn update(&mut self, dt: f32, notices: &mut Vec<SolverNotice>) -> Result<(), SolverError> {
        let removed = self.stats.nonfinite_removed;
        self.step(dt)?;
        SolverNotice::of_particles(
            self.stats.substeps_capped,
            self.params.max_substeps,
            (removed, self.stats.nonfinite_removed),
            self.stats.blow_up.as_ref(),
            notices,
        );
        Ok(())
    }

    fn timers(&self) -> &StageTimes<SphStage> {
        &self.timers
    }

    fn substeps(&self) -> u32 {
        self.stats.substeps
    }

    fn memory_bytes(&self) -> usize {
        SphSolver::memory_bytes(self)
    }
}
