//! The pressure-model seam: what every SPH pressure solver provides
//! ([`PressureModel`]), the shared state it works on ([`Fluid`]) and the
//! selected model ([`Model`]). Adding a solver is one module, one variant.

use super::clavet::Clavet;
use super::divergence_free::DivergenceFree;
use super::iisph::Iisph;
use super::position_based::PositionBased;
use super::{PressureSolver, SphParams, SphStage, SphStats};
use crate::core::boundary::Boundaries;
use crate::core::grid::NeighbourGrid;
use crate::core::guard::Probe;
use crate::core::kernel::CubicSpline;
use crate::core::par;
use crate::core::particles::Particles;
use crate::core::timing::StageTimes;
use glam::Vec2;

/// One SPH pressure solver: its own buffers, its substep and its step bound.
pub(super) trait PressureModel {
    /// Rebuilds what depends on the parameters (tables, constants); called
    /// after every parameter change that keeps this model.
    fn configure(&mut self, p: &SphParams, kernel: &CubicSpline);
    /// The model's bound on a substep whose CFL bound is `cfl_dt`.
    fn stable_dt(&self, p: &SphParams, cfl_dt: f32) -> f32;
    /// One substep of `dt`. Returns false, having moved nothing, when
    /// `may_reject` and the model finds `dt` too long; `speed_cap` bounds the
    /// speeds where `max_substeps` binds.
    fn substep(&mut self, f: &mut Fluid<'_>, dt: f32, may_reject: bool, speed_cap: f32) -> bool;
    /// Factor from the density buffer to kg/m³ (`None`: it is in kg/m³).
    fn density_scale(&self, p: &SphParams) -> Option<f32>;
    /// Bytes held by the model's own buffers.
    fn memory_bytes(&self) -> usize;
    /// Drops the warm starts kept from earlier substeps (the blow-up guard's
    /// restore: they may hold the values of the update it undoes).
    fn forget(&mut self) {}
}

/// The selected pressure model.
pub(super) enum Model {
    // Boxed: the models' states differ widely in size.
    Clavet(Box<Clavet>),
    Incompressible(Box<Iisph>),
    PositionBased(Box<PositionBased>),
    DivergenceFree(Box<DivergenceFree>),
}

impl Model {
    pub(super) fn new(p: &SphParams, kernel: &CubicSpline) -> Self {
        match p.solver {
            PressureSolver::Clavet => Self::Clavet(Box::new(Clavet::new(p))),
            PressureSolver::Incompressible => Self::Incompressible(Box::new(Iisph::new(p, kernel))),
            PressureSolver::PositionBased => {
                Self::PositionBased(Box::new(PositionBased::new(p, kernel)))
            }
            PressureSolver::DivergenceFree => {
                Self::DivergenceFree(Box::new(DivergenceFree::new(p, kernel)))
            }
        }
    }

    /// Keeps the model (and its warm state) when the solver is unchanged,
    /// else replaces it, freeing the old one's buffers.
    pub(super) fn configure(&mut self, p: &SphParams, kernel: &CubicSpline) {
        let same = matches!(
            (&*self, p.solver),
            (Self::Clavet(_), PressureSolver::Clavet)
                | (Self::Incompressible(_), PressureSolver::Incompressible)
                | (Self::PositionBased(_), PressureSolver::PositionBased)
                | (Self::DivergenceFree(_), PressureSolver::DivergenceFree)
        );
        if same {
            self.get_mut().configure(p, kernel);
        } else {
            *self = Self::new(p, kernel);
        }
    }

    pub(super) fn get(&self) -> &dyn PressureModel {
        match self {
            Self::Clavet(m) => m.as_ref(),
            Self::Incompressible(m) => m.as_ref(),
            Self::PositionBased(m) => m.as_ref(),
            Self::DivergenceFree(m) => m.as_ref(),
        }
    }

    pub(super) fn get_mut(&mut self) -> &mut dyn PressureModel {
        match self {
            Self::Clavet(m) => m.as_mut(),
            Self::Incompressible(m) => m.as_mut(),
            Self::PositionBased(m) => m.as_mut(),
            Self::DivergenceFree(m) => m.as_mut(),
        }
    }
}

/// The shared solver state a model's substep reads and writes, borrowed
/// field by field from [`super::SphSolver`].
pub(super) struct Fluid<'a> {
    pub params: &'a SphParams,
    pub particles: &'a mut Particles,
    pub boundaries: &'a Boundaries,
    pub grid: &'a mut NeighbourGrid,
    pub kernel: CubicSpline,
    /// Particle mass (kg).
    pub mass: f32,
    /// Positions at the start of the substep.
    pub prev: &'a mut Vec<Vec2>,
    /// Density (model units, see [`PressureModel::density_scale`]).
    pub dens: &'a mut Vec<f32>,
    pub press: &'a mut Vec<f32>,
    /// Neighbour count per particle (self excluded).
    pub nbrs: &'a mut Vec<u16>,
    // Permutation scratch, free for the models between sorts.
    pub sv: &'a mut Vec<Vec2>,
    pub sf: &'a mut Vec<f32>,
    pub su: &'a mut Vec<u32>,
    pub timers: &'a mut StageTimes<SphStage>,
    pub stats: &'a mut SphStats,
    /// The blow-up guard's per-stage check (on only while replaying).
    pub probe: &'a mut Probe,
}

/// The blow-up guard's check after a stage, when replaying (else one branch):
/// `probe!(f, SphStage::Pressure)`. A macro, so that it borrows only the fields
/// it reads and fits between a model's stages while their borrows live.
macro_rules! probe {
    ($f:expr, $stage:expr) => {
        if $f.probe.on {
            let fields: [&[f32]; 2] = [&$f.dens[..], &$f.press[..]];
            $f.probe.check(
                $crate::core::timing::Stage::name($stage),
                &*$f.particles,
                &fields,
            );
        }
    };
    // A position correction: the displacement since the substep's start is a speed too.
    ($f:expr, $stage:expr, moved) => {
        if $f.probe.on {
            $f.probe.check_moved(
                $crate::core::timing::Stage::name($stage),
                &*$f.particles,
                &$f.prev[..],
            );
        }
    };
}
pub(super) use probe;

impl Fluid<'_> {
    /// Builds the grid, drops dead particles and reorders every live buffer.
    pub fn sort(&mut self) {
        let grid = &mut *self.grid;
        let parts = &mut *self.particles;
        let b = self.boundaries;
        let d = b.domain;
        let h = self.params.smoothing_radius;
        let (sv, sf, su) = (&mut *self.sv, &mut *self.sf, &mut *self.su);
        let prev = &mut *self.prev;
        let press = &mut *self.press;
        self.timers.time(SphStage::Neighbours, || {
            let pos = &parts.pos;
            grid.build(d.min, d.max, h, pos, |i| b.is_dead(pos[i]));
            grid.permute(&mut parts.pos, sv);
            grid.permute(&mut parts.vel, sv);
            grid.permute(&mut parts.id, su);
            if prev.len() == grid.order_len() {
                grid.permute(prev, sv);
            }
            if press.len() == grid.order_len() {
                grid.permute(press, sf);
            } else {
                press.clear();
                press.resize(parts.pos.len(), 0.0);
            }
        });
        let n = self.particles.len();
        self.prev.resize(n, Vec2::ZERO);
        self.press.resize(n, 0.0);
        probe!(self, SphStage::Neighbours);
    }
}

impl Fluid<'_> {
    /// `walls`: the box and the colliders on each particle's path over the
    /// substep (from `prev`), then the optional speed limit.
    pub fn walls(&mut self, dt: f32) {
        let b = self.boundaries;
        let vmax = self.params.max_speed;
        if !(b.has_walls() || vmax.is_some()) {
            return;
        }
        let parts = &mut *self.particles;
        let prev = &*self.prev;
        self.timers.time(SphStage::Walls, || {
            par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                let (nx, mut nv) = b.resolve(prev[i], *x, *v, dt);
                if let Some(m) = vmax {
                    nv = nv.clamp_length_max(m);
                }
                *x = nx;
                *v = nv;
            });
        });
        probe!(self, SphStage::Walls);
    }
}

/// Mean neighbour count and density error from the density pass's buffers
/// (`rest`: the rest density in the buffer's units).
pub(super) fn density_stats(stats: &mut SphStats, nb: &[u16], dens: &[f32], rest: f32) {
    let n = dens.len();
    if n == 0 {
        stats.mean_neighbours = 0.0;
        stats.density_error_mean = 0.0;
        stats.density_error_max = 0.0;
        return;
    }
    stats.mean_neighbours = (par::sum(n, |i| nb[i] as f64) / n as f64) as f32;
    let err = |i: usize| (dens[i] / rest - 1.0).max(0.0);
    stats.density_error_mean = (par::sum(n, |i| err(i) as f64) / n as f64) as f32;
    stats.density_error_max = par::max(n, err);
}

/// A deterministic unit direction for two coincident particles, opposite for
/// the two members of the pair so they separate.
#[inline]
pub(super) fn coincident_dir(id_i: u32, id_j: u32) -> Vec2 {
    let (a, b) = if id_i < id_j {
        (id_i, id_j)
    } else {
        (id_j, id_i)
    };
    let hsh = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B);
    let ang = (hsh >> 8) as f32 * (std::f32::consts::TAU / (1u32 << 24) as f32);
    let d = Vec2::from_angle(ang);
    if id_i < id_j { d } else { -d }
}

/// The cubic spline and its floored slope for the pair loops, both branches
/// computed and selected (neighbour distances are unpredictable: a branch per
/// piece costs more than the arithmetic).
#[derive(Clone, Copy)]
pub(super) struct PairKernel {
    inv_h: f32,
    sigma: f32,
    /// `r²` below which a pair counts as coincident.
    eps2: f32,
}

impl PairKernel {
    pub(super) fn new(h: f32) -> Self {
        Self {
            inv_h: 1.0 / h,
            sigma: 40.0 / (7.0 * std::f32::consts::PI * h * h),
            eps2: (1e-6 * h) * (1e-6 * h),
        }
    }

    /// `W(r)` for `r < h`.
    #[inline(always)]
    pub(super) fn w(&self, r: f32) -> f32 {
        let q = r * self.inv_h;
        let a = 1.0 - q;
        let inner = 6.0 * (q * q * q - q * q) + 1.0;
        let outer = 2.0 * a * a * a;
        self.sigma * if q <= 0.5 { inner } else { outer }
    }

    /// `∇_i W_ij` with the floored slope for `d = x_i − x_j`, `r² < h²`;
    /// coincident pairs get a deterministic, antisymmetric direction.
    #[inline(always)]
    pub(super) fn grad(&self, d: Vec2, r2: f32, r: f32, ids: (u32, u32)) -> Vec2 {
        let q = (r * self.inv_h).max(1.0 / 3.0);
        let a = 1.0 - q;
        let inner = 6.0 * (3.0 * q * q - 2.0 * q);
        let outer = -6.0 * a * a;
        let dw = self.sigma * self.inv_h * if q <= 0.5 { inner } else { outer };
        if r2 <= self.eps2 {
            coincident_dir(ids.0, ids.1) * dw
        } else {
            d * (dw / r.max(1e-30))
        }
    }
}
