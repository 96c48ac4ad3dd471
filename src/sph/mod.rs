//! The Bevy layer of the SPH solver: [`SphPlugin`] is the generic
//! [`SolverPlugin`] over the core [`SphSolver`]; [`SphFluid`] (a resource)
//! exists only while a [`FluidDomain`](crate::FluidDomain) asks for SPH, so a
//! scene without SPH allocates and runs nothing of it.

pub mod diagnostics;

use crate::components::SolverKind;
use crate::core::sph::{SphParams, SphSolver};
use crate::plugin::{Fluid, SolverIntegration, SolverPaths, SolverPlugin};
use bevy::diagnostic::Diagnostics;

/// The SPH solver of the world's domain.
pub type SphFluid = Fluid<SphSolver>;

/// Adds the SPH systems and diagnostics to the fluid schedule.
pub type SphPlugin = SolverPlugin<SphSolver>;

impl SolverIntegration for SphSolver {
    fn params_of(kind: &SolverKind) -> Option<&SphParams> {
        match kind {
            SolverKind::Sph(p) => Some(p),
            _ => None,
        }
    }

    fn paths() -> &'static SolverPaths {
        &diagnostics::PATHS
    }

    fn write_counters(fluid: &SphFluid, d: &mut Diagnostics) {
        diagnostics::write_counters(fluid, d);
    }
}
