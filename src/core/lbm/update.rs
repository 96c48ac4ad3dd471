//! The lattice as a [`FluidSolver`]: one update runs as many lattice steps as
//! its dt holds (the remainder carries over), at most [`MAX_STEPS_PER_UPDATE`].

use super::{LbmModel, LbmParams, LbmSolver, LbmStage, MAX_STEPS_PER_UPDATE};
use crate::core::boundary::{Boundaries, Collider};
use crate::core::error::ParamError;
use crate::core::solver::{FluidSolver, SolverError, SolverNotice};
use crate::core::timing::{StageTimes, Timed};

impl Timed for LbmSolver {
    type Stage = LbmStage;
    fn stage_times(&mut self) -> &mut StageTimes<LbmStage> {
        &mut self.timers
    }
}

impl LbmSolver {
    /// Lattice steps run by the last [`FluidSolver::update`].
    pub fn steps_last_update(&self) -> u32 {
        self.steps_last_update
    }
}

impl FluidSolver for LbmSolver {
    type Params = LbmParams;
    type Stage = LbmStage;
    const NAME: &'static str = "lbm";

    /// The lattice's lower-left corner sits at the domain's `min`.
    fn create(params: LbmParams, boundaries: Boundaries) -> Result<Self, ParamError> {
        LbmSolver::new(params, boundaries.domain.min)
    }

    fn params(&self) -> &LbmParams {
        LbmSolver::params(self)
    }

    fn set_params(&mut self, params: LbmParams) -> Result<(), ParamError> {
        LbmSolver::set_params(self, params)
    }

    /// Size, model (densities and depths are different populations) and the
    /// initial value need a new lattice.
    fn needs_rebuild(&self, p: &LbmParams, _boundaries: &Boundaries) -> bool {
        let old = &self.params;
        old.width != p.width
            || old.height != p.height
            || std::mem::discriminant(&old.model) != std::mem::discriminant(&p.model)
            || old.initial_value != p.initial_value
    }

    fn colliders_mut(&mut self) -> &mut Vec<Collider> {
        &mut self.walls
    }

    fn particle_spacing(&self) -> Option<f32> {
        None
    }

    fn elements(&self) -> usize {
        self.stats.fluid_nodes
    }

    fn update(&mut self, dt: f32, notices: &mut Vec<SolverNotice>) -> Result<(), SolverError> {
        crate::core::error::check_dt(dt)?;
        self.timers.reset();
        self.steps_last_update = 0;
        let walls = std::mem::take(&mut self.walls);
        self.set_colliders(&walls, dt.max(1e-9));
        self.walls = walls;
        let step = self.params.time_step as f64;
        self.pending += dt as f64;
        let mut n = (self.pending / step + 1e-9).floor() as u32;
        self.pending -= n as f64 * step;
        if n > MAX_STEPS_PER_UPDATE {
            notices.push(SolverNotice::StepsCapped {
                needed: n,
                ran: MAX_STEPS_PER_UPDATE,
            });
            n = MAX_STEPS_PER_UPDATE;
            self.pending = 0.0;
        }
        // One batch: the fields (drawn once per frame) come from its last step.
        let before = self.stats.steps;
        match self.advance(n) {
            Ok(()) => {
                self.steps_last_update = n;
                Ok(())
            }
            Err(e) => {
                // `e.step` is the rejected one; the steps before it stand.
                self.steps_last_update = (e.step - before).saturating_sub(1) as u32;
                Err(SolverError::Unstable(e.to_string()))
            }
        }
    }

    fn timers(&self) -> &StageTimes<LbmStage> {
        &self.timers
    }

    fn substeps(&self) -> u32 {
        self.steps_last_update
    }

    fn memory_bytes(&self) -> usize {
        LbmSolver::memory_bytes(self)
    }

    fn label(&self) -> &'static str {
        match self.params.model {
            LbmModel::NavierStokes => "lbm (Navier–Stokes)",
            LbmModel::ShallowWater(_) => "lbm (shallow water)",
        }
    }
}
