//! What every solver offers the engine layer: [`FluidSolver`]. The Bevy layer
//! has one set of generic systems over it, so a new solver is one impl.

use crate::core::boundary::{Boundaries, Collider, Sink};
use crate::core::error::ParamError;
use crate::core::guard::BlowUp;
use crate::core::timing::{Stage, StageTimes};
use glam::Vec2;
use std::fmt;

/// Work an update had to bound or drop. Never silent: the Bevy layer logs the
/// first of each kind, keeps it as the fluid's last error and sends it as a message.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverNotice {
    /// The CFL bound asked for more substeps than `max_substeps` allows.
    SubstepsCapped {
        /// The cap that bound.
        max_substeps: u32,
    },
    /// Particles whose state became non-finite were removed (an instability).
    NonFiniteRemoved {
        /// Particles removed in this update.
        count: u64,
    },
    /// The blow-up guard tripped (non-finite values or a speed no sound flow
    /// reaches): which stage wrote the first bad value and whether redoing
    /// the update with more substeps held (see [`crate::core::guard`]).
    BlowUp(BlowUp),
    /// The update held more lattice steps than one update may run: the
    /// fluid's time lags the scene's.
    StepsCapped {
        /// Steps the update's dt held.
        needed: u32,
        /// Steps run.
        ran: u32,
    },
}

impl fmt::Display for SolverNotice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SubstepsCapped { max_substeps } => write!(
                f,
                "CFL not met: the update needed more than max_substeps = {max_substeps} substeps"
            ),
            Self::NonFiniteRemoved { count } => write!(
                f,
                "instability: {count} particles reached a non-finite state and were removed"
            ),
            Self::BlowUp(b) => b.fmt(f),
            Self::StepsCapped { needed, ran } => write!(
                f,
                "the update needed {needed} lattice steps; ran {ran} (the fluid runs slower than real time)"
            ),
        }
    }
}

impl SolverNotice {
    /// The notices of a particle solver's update: whether `max_substeps`
    /// bound, and how many particles went non-finite (`removed` counts before
    /// and after the update).
    pub fn of_particles(
        capped: bool,
        max_substeps: u32,
        removed: (u64, u64),
        blow_up: Option<&BlowUp>,
        notices: &mut Vec<SolverNotice>,
    ) {
        if let Some(b) = blow_up {
            notices.push(Self::BlowUp(b.clone()));
        }
        if capped {
            notices.push(Self::SubstepsCapped { max_substeps });
        }
        let count = removed.1 - removed.0;
        if count > 0 {
            notices.push(Self::NonFiniteRemoved { count });
        }
    }
}

/// An update the solver refused.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverError {
    /// An invalid argument (a non-finite or negative dt).
    Param(ParamError),
    /// The update would have made the state non-physical; the state before
    /// the rejected step is kept.
    Unstable(String),
}

impl fmt::Display for SolverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Param(e) => e.fmt(f),
            Self::Unstable(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for SolverError {}

impl From<ParamError> for SolverError {
    fn from(e: ParamError) -> Self {
        Self::Param(e)
    }
}

/// A fluid solver as the engine layer drives it: created from parameters and
/// a domain, fed walls, sinks and particles, advanced one update at a time.
pub trait FluidSolver: Send + Sync + Sized + 'static {
    /// Its parameters (validated by [`FluidSolver::create`] and [`FluidSolver::set_params`]).
    type Params: Clone + PartialEq + Send + Sync + 'static;
    /// Its stages, in run order.
    type Stage: Stage;
    /// Short name: the diagnostic paths are `fluid/<NAME>/<stage>`.
    const NAME: &'static str;

    /// A solver over `boundaries.domain`, with no fluid yet.
    fn create(params: Self::Params, boundaries: Boundaries) -> Result<Self, ParamError>;
    /// The parameters in use.
    fn params(&self) -> &Self::Params;
    /// Applies new parameters in place (the old ones stay on error).
    fn set_params(&mut self, params: Self::Params) -> Result<(), ParamError>;
    /// `true` when `params` or `boundaries` need a new solver (a new grid or lattice).
    fn needs_rebuild(&self, params: &Self::Params, boundaries: &Boundaries) -> bool;
    /// Takes the domain's box and contact parameters when no rebuild is needed.
    fn set_domain(&mut self, _boundaries: &Boundaries) {}
    /// The walls the next update sees, each moving from its `prev` to its `pose`.
    fn colliders_mut(&mut self) -> &mut Vec<Collider>;
    /// The sinks the next update sees.
    fn set_sinks(&mut self, _sinks: Vec<Sink>) {}
    /// Particle spacing (m), or `None` for a solver without particles (no emitters).
    fn particle_spacing(&self) -> Option<f32>;
    /// Particles (or fluid nodes) in the solver.
    fn elements(&self) -> usize;
    /// Adds one particle (particle solvers only).
    fn spawn(&mut self, _pos: Vec2, _vel: Vec2) {}
    /// Fills a rectangle with fluid at rest spacing; returns how many particles were added.
    fn fill_rect(&mut self, _min: Vec2, _max: Vec2, _vel: Vec2) -> usize {
        0
    }
    /// Relaxes a freshly filled packing (`iterations` damped substeps).
    fn relax(&mut self, _iterations: u32) {}
    /// Advances one update of `dt` seconds (all its substeps), resetting the
    /// stage timers first; what had to be bounded goes into `notices`.
    fn update(&mut self, dt: f32, notices: &mut Vec<SolverNotice>) -> Result<(), SolverError>;
    /// Stage timers of the last update.
    fn timers(&self) -> &StageTimes<Self::Stage>;
    /// Substeps (or lattice steps) of the last update.
    fn substeps(&self) -> u32;
    /// Bytes held by the solver's buffers.
    fn memory_bytes(&self) -> usize;
    /// Name shown by profilers (may name the model, e.g. `lbm (shallow water)`).
    fn label(&self) -> &'static str {
        Self::NAME
    }
}
