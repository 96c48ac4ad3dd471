//! FLIP as a [`FluidSolver`]: an update is [`FlipSolver::step`] with its CFL substeps.

use super::{FlipParams, FlipSolver, FlipStage};
use crate::core::boundary::{Boundaries, Collider, Sink};
use crate::core::error::ParamError;
use crate::core::solver::{FluidSolver, SolverError, SolverNotice};
use crate::core::timing::{StageTimes, Timed};
use glam::Vec2;

impl Timed for FlipSolver {
    type Stage = FlipStage;
    fn stage_times(&mut self) -> &mut StageTimes<FlipStage> {
        &mut self.timers
    }
    fn after_stage(&mut self, stage: FlipStage) {
        self.probe_stage(stage);
    }
}

impl FluidSolver for FlipSolver {
    type Params = FlipParams;
    type Stage = FlipStage;
    const NAME: &'static str = "flip";

    fn create(params: FlipParams, boundaries: Boundaries) -> Result<Self, ParamError> {
        FlipSolver::new(params, boundaries)
    }

    fn params(&self) -> &FlipParams {
        FlipSolver::params(self)
    }

    fn set_params(&mut self, params: FlipParams) -> Result<(), ParamError> {
        FlipSolver::set_params(self, params)
    }

    /// The grid is built for one cell size, seeding, container and box.
    fn needs_rebuild(&self, p: &FlipParams, b: &Boundaries) -> bool {
        !self.keeps_grid(p) || self.boundaries.domain != b.domain
    }

    fn set_domain(&mut self, b: &Boundaries) {
        self.boundaries.domain_contact = b.domain_contact;
    }

    fn colliders_mut(&mut self) -> &mut Vec<Collider> {
        &mut self.boundaries.colliders
    }

    fn set_sinks(&mut self, sinks: Vec<Sink>) {
        self.boundaries.sinks = sinks;
    }

    fn particle_spacing(&self) -> Option<f32> {
        Some(FlipSolver::particle_spacing(self))
    }

    fn elements(&self) -> usize {
        self.particles.len()
    }

    fn spawn(&mut self, pos: Vec2, vel: Vec2) {
        FlipSolver::spawn(self, pos, vel);
    }

    fn fill_rect(&mut self, min: Vec2, max: Vec2, vel: Vec2) -> usize {
        FlipSolver::fill_rect(self, min, max, vel)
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

    fn timers(&self) -> &StageTimes<FlipStage> {
        &self.timers
    }

    fn substeps(&self) -> u32 {
        self.stats.substeps
    }

    fn memory_bytes(&self) -> usize {
        FlipSolver::memory_bytes(self)
    }
}
