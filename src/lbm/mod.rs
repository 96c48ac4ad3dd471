//! The Bevy layer of the lattice Boltzmann solver: [`LbmPlugin`] is the
//! generic [`SolverPlugin`] over the core [`LbmSolver`]; [`LbmFluid`] (a
//! resource) exists only while a [`FluidDomain`](crate::FluidDomain) asks for
//! LBM. Walls become bounce-back obstacles moving with their `Transform`; an
//! update runs as many lattice steps as the clock's dt holds.

pub mod diagnostics;

use crate::components::SolverKind;
use crate::core::lbm::{LbmParams, LbmSolver};
use crate::plugin::{Fluid, SolverIntegration, SolverPaths, SolverPlugin};
use bevy::diagnostic::Diagnostics;
use bevy::prelude::*;

pub use crate::core::lbm::MAX_STEPS_PER_UPDATE;

/// The lattice of the world's domain.
pub type LbmFluid = Fluid<LbmSolver>;

/// Adds the LBM systems and diagnostics to the fluid schedule.
pub type LbmPlugin = SolverPlugin<LbmSolver>;

impl LbmFluid {
    /// Paints (`solid = true`) or erases a disc of solid nodes (world units).
    pub fn paint(&mut self, at: Vec2, radius: f32, solid: bool) {
        self.solver.paint(at, radius, solid);
    }

    /// Force on wall `entity` (N; NS per metre of depth), if it touches the fluid.
    pub fn force_on(&self, entity: Entity) -> Option<Vec2> {
        let i = self.walls.iter().position(|e| *e == entity)?;
        self.solver.collider_forces().get(i).copied()
    }
}

impl SolverIntegration for LbmSolver {
    fn params_of(kind: &SolverKind) -> Option<&LbmParams> {
        match kind {
            SolverKind::Lbm(p) => Some(p),
            _ => None,
        }
    }

    fn paths() -> &'static SolverPaths {
        &diagnostics::PATHS
    }

    fn write_counters(fluid: &LbmFluid, d: &mut Diagnostics) {
        diagnostics::write_counters(fluid, d);
    }
}
