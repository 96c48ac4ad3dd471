//! Position Based Fluids (Macklin & Müller 2013) with warm-started multipliers.
//!
//! Per substep: the prediction `x* = x + (v + (g + w a_p) Δt) Δt` (with `a_p`
//! the last substep's pressure acceleration, `w` = `warm_start`), the walls on
//! the predicted path, the neighbour sort, then `iterations` Jacobi passes over
//! the density constraints `C_i = ρ_i/ρ₀ − 1`:
//!
//! * `density`: `ρ_i = m Σ_j W_ij + ρ₀ V_b`, the multiplier step
//!   `Δλ_i = −C_i / (D_i + ε D₀)` and the accumulated `λ_i ← min(λ_i + Δλ_i, 0)`
//!   (a constraint that only pushes: the free surface needs no suction);
//! * `pressure`: `Δx_i = Σ_j V (Δλ_i + Δλ_j + s_corr) ∇W_ij + 2 Δλ_i ∇V_b`
//!   (walls mirror the particle's own multiplier, so a resting particle at a
//!   wall feels no net push);
//!
//! then `v = (x − x_prev)/Δt`, the walls on the whole path, XSPH viscosity and
//! optional vorticity confinement (`viscosity`).
//!
//! The warm start is what makes the method hold a deep column: without it the
//! iterations must rebuild the hydrostatic pressure every substep, and a few
//! Jacobi passes leave a compression of about `D₀ g Δt² H / iterations` at
//! depth `H` (≈ 30 % at the floor of the 1 m, 50k dam break with four
//! iterations and four substeps). With it, a multiplier carries over as the
//! pressure `p = −λ ρ₀ / Δt²` (so a change of Δt rescales it), and the
//! iterations correct only what changed.
//!
//! Gradients use the kernel's slope floored at its steepest (`r < h/3`,
//! Thomas & Couchman 1992), so pairs closer than the inflection still repel
//! (no pairing instability), and coincident pairs get a deterministic
//! direction. Every pass is a gather: bit-identical across thread counts.

mod lanes;

use super::model::{Fluid, PairKernel, PressureModel, density_stats, probe};
use super::{SphParams, SphStage};
use crate::core::kernel::{CubicSpline, WallVolume, lattice_sum};
use crate::core::lanes::fill_lanes;
use crate::core::neighbour_list::NeighbourList;
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

/// Walls mirror the particle's multiplier: the ghost term `(λ_i + λ_b)` with `λ_b = λ_i`.
const MIRROR: f32 = 2.0;

/// Largest `g Δt²` per substep, in particle spacings. The iterations must
/// move a column back by it every substep, and Jacobi passes that are few
/// leave a compression growing with it; it also keeps the step short enough
/// that shortening it is never needed (a position correction becomes a velocity
/// `Δx/Δt`, so shorter steps turn old errors into faster, not smaller, motion).
const GRAVITY_SHIFT: f32 = 0.01;

/// The position-based solver's own state.
pub(super) struct PositionBased {
    wall_volume: WallVolume,
    /// `Σ_j |V ∇W_ij|²` of a full neighbourhood on the rest lattice (1/m²):
    /// scales the constraint-force mixing and the tensile correction.
    lattice_d: f32,
    /// `W(0.2 h)`, the reference of the tensile correction.
    w_dq: f32,
    /// Accumulated multiplier of the current substep.
    lambda: Vec<f32>,
    /// Its change in the current iteration.
    dlambda: Vec<f32>,
    /// Wall-volume gradient `∇V_b` (1/m).
    bgrad: Vec<Vec2>,
    /// Pressure acceleration of the last substep (m/s²), in particle order;
    /// the warm start of the next prediction.
    accp: Vec<Vec2>,
    /// Velocity scratch (XSPH, vorticity).
    vel: Vec<Vec2>,
    /// Vorticity (1/s), when confinement is on.
    omega: Vec<f32>,
    /// The substep's pairs within `h`, which every iteration reads.
    list: NeighbourList,
    /// Lane copies of the positions and velocities (XSPH).
    lanes: [Vec<f32>; 4],
    /// Whether the last `density` pass found a coincident neighbour.
    coincident: Vec<bool>,
}

impl PositionBased {
    pub(super) fn new(p: &SphParams, kernel: &CubicSpline) -> Self {
        let mut m = Self {
            wall_volume: WallVolume::new(kernel, p.particle_spacing),
            lattice_d: 1.0,
            w_dq: 1.0,
            lambda: Vec::new(),
            dlambda: Vec::new(),
            bgrad: Vec::new(),
            accp: Vec::new(),
            vel: Vec::new(),
            omega: Vec::new(),
            list: NeighbourList::default(),
            lanes: Default::default(),
            coincident: Vec::new(),
        };
        m.configure(p, kernel);
        m
    }
}

/// `dW/dr` floored at its steepest value (reached at `r = h/3`).
#[inline]
fn slope(kernel: &CubicSpline, r: f32, h: f32) -> f32 {
    kernel.dw(r.max(h * (1.0 / 3.0)))
}

impl PressureModel for PositionBased {
    fn configure(&mut self, p: &SphParams, kernel: &CubicSpline) {
        let (s, h) = (p.particle_spacing, p.smoothing_radius);
        self.wall_volume = WallVolume::new(kernel, s);
        let v = s * s;
        self.lattice_d = lattice_sum(s, h, |r| {
            if r > 0.0 {
                let g = v * slope(kernel, r, h);
                (g * g) as f64
            } else {
                0.0
            }
        }) as f32;
        self.w_dq = kernel.w(0.2 * h);
    }

    fn stable_dt(&self, p: &SphParams, cfl_dt: f32) -> f32 {
        // The shared CFL bound, at this solver's own CFL number.
        let mut dt = cfl_dt * (p.position_based.cfl / p.cfl);
        // The compression a substep's gravity leaves for the iterations to
        // undo, `g Δt²`, stays below `GRAVITY_SHIFT` × the spacing.
        let g = p.gravity.length();
        if g > 0.0 {
            dt = dt.min((GRAVITY_SHIFT * p.particle_spacing / g).sqrt());
        }
        dt
    }

    fn density_scale(&self, _p: &SphParams) -> Option<f32> {
        None
    }

    fn memory_bytes(&self) -> usize {
        (self.lambda.capacity() + self.dlambda.capacity() + self.omega.capacity()) * 4
            + self.lanes.iter().map(|l| l.capacity() * 4).sum::<usize>()
            + (self.bgrad.capacity() + self.accp.capacity() + self.vel.capacity()) * 8
            + self.coincident.capacity()
            + self.list.memory_bytes()
    }

    fn forget(&mut self) {
        self.accp.clear();
    }

    fn substep(&mut self, f: &mut Fluid<'_>, dt: f32, _may_reject: bool, speed_cap: f32) -> bool {
        self.predict(f, dt);
        probe!(f, SphStage::Predict);
        f.sort();
        {
            let (list, grid, pos) = (&mut self.list, &*f.grid, &f.particles.pos);
            let h = f.params.smoothing_radius;
            // Constraint corrections move particles by a small fraction of
            // `h` within a substep: the pairs within `h` now are its pairs.
            f.timers
                .time(SphStage::Neighbours, || list.build(grid, pos, h * h));
        }
        let n = f.particles.len();
        f.dens.resize(n, 0.0);
        f.nbrs.resize(n, 0);
        self.lambda.resize(n, 0.0);
        self.dlambda.resize(n, 0.0);
        self.bgrad.resize(n, Vec2::ZERO);
        self.accp.resize(n, Vec2::ZERO);
        // The warm multiplier: the pressure carried over, at this substep's Δt.
        {
            let pb = &f.params.position_based;
            let k = -pb.warm_start * dt * dt / f.params.density;
            let press = &*f.press;
            par::gather(&mut self.lambda, |i| k * press[i]);
        }
        let pb = f.params.position_based;
        let mut done = 0;
        while done < pb.iterations {
            let err = self.density(f);
            probe!(f, SphStage::Density);
            done += 1;
            // Stopping early on the largest compression, never on the mean: a
            // low mean hides a compressed floor.
            let last = done == pb.iterations || err <= pb.max_density_error;
            self.pressure(f, dt, last);
            probe!(f, SphStage::Pressure, moved);
            if last {
                break;
            }
        }
        f.stats.pressure_iterations = done;
        // The multiplier as a pressure (Pa), kept (and sorted) for the warm start.
        {
            let k = -f.params.density / (dt * dt);
            let lambda = &self.lambda;
            par::gather(f.press, |i| k * lambda[i]);
        }
        self.integrate(f, dt, speed_cap);
        probe!(f, SphStage::Integrate);
        f.walls(dt);
        self.viscosity(f, dt);
        probe!(f, SphStage::Viscosity);
        true
    }
}

impl PositionBased {
    /// `predict`: gravity, the warm pressure acceleration, the walls' share of
    /// a hydrostatic pressure, the predicted positions, and the walls on the
    /// predicted path.
    fn predict(&mut self, f: &mut Fluid<'_>, dt: f32) {
        let p = f.params;
        let (g, h) = (p.gravity, p.smoothing_radius);
        let w = p.position_based.warm_start;
        let parts = &mut *f.particles;
        let prev = &mut *f.prev;
        prev.resize(parts.len(), Vec2::ZERO);
        // The kept pressures and the warm start are in the order of the last
        // substep: valid while no particle was removed since (removal clears them).
        let press: &[f32] = f.press;
        let warm = if press.len() == self.accp.len() {
            &self.accp[..]
        } else {
            &[]
        };
        let (b, table) = (f.boundaries, &self.wall_volume);
        let walls = b.has_walls();
        f.timers.time(SphStage::Predict, || {
            prev.copy_from_slice(&parts.pos);
            par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                let mut a = g + warm.get(i).map_or(Vec2::ZERO, |a| *a * w);
                // A particle under pressure at a wall: the wall's ghosts carry
                // the hydrostatic pressure continued past the surface (as
                // IISPH's `M g`), the support the fluid side alone lacks
                // (without it, fluid slides down the side walls at ~0.7 m/s).
                if walls && press.get(i).is_some_and(|&q| q > 0.0) {
                    let (_, _, _, mg) = b.wall_volume(*x, table, h, g);
                    a -= mg;
                }
                *v += a * dt;
                *x += *v * dt;
            });
        });
        if walls {
            let prev = &*prev;
            f.timers.time(SphStage::Walls, || {
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    (*x, *v) = b.resolve(prev[i], *x, *v, dt);
                });
            });
        }
    }

    /// `density`: densities, wall volumes and the multiplier step; returns the
    /// largest compression. The statistics keep the last pass's: the
    /// compression before the substep's last correction.
    fn density(&mut self, f: &mut Fluid<'_>) -> f32 {
        let p = f.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, f.mass);
        let c = self.consts(f);
        let pk = PairKernel::new(h);
        let cfm = p.position_based.relaxation * self.lattice_d;
        let (b, table) = (f.boundaries, &self.wall_volume);
        let pos = &f.particles.pos;
        let ids = &f.particles.id;
        let g = p.gravity;
        let n = pos.len();
        let (dens, nbrs) = (&mut *f.dens, &mut *f.nbrs);
        let (lambda, dlambda, bgrad) = (&mut self.lambda, &mut self.dlambda, &mut self.bgrad);
        let list = &self.list;
        let coincident = &mut self.coincident;
        coincident.resize(n, false);
        f.timers.time(SphStage::Density, || {
            dens.par_iter_mut()
                .zip(nbrs.par_iter_mut())
                .zip(lambda.par_iter_mut())
                .zip(dlambda.par_iter_mut())
                .zip(bgrad.par_iter_mut().zip(coincident.par_iter_mut()))
                .with_min_len(par::MIN_LEN)
                .enumerate()
                .for_each(|(i, ((((d, nb), lam), dlam), (bg, co)))| {
                    let xi = pos[i];
                    let r = lanes::Listed {
                        list,
                        pos,
                        v: [&[], &[]],
                    };
                    let l = lanes::gather_list(r, i, &c, lanes::Density::default());
                    let (sum, mut gi, mut s2, count, coinc) = l.sum();
                    // The self pair counts as coincident: more means a coincident neighbour.
                    *co = coinc > 1;
                    if *co {
                        // Rare: coincident pairs get a deterministic direction.
                        list.for_each_neighbour(pos, i, |j, d, r2| {
                            if r2 <= c.eps2 {
                                let gw = pk.grad(d, r2, r2.sqrt(), (ids[i], ids[j])) * c.vol;
                                gi += gw;
                                s2 += gw.length_squared();
                            }
                        });
                    }
                    let (vb, gb, _, _) = b.wall_volume(xi, table, h, g);
                    let rho = m * sum + rho0 * vb;
                    // The change of C_i a unit Δλ_i makes: its own move (with
                    // the mirrored wall) and its neighbours'.
                    let own = ((gi + gb).dot(gi + gb * MIRROR)).max(0.0);
                    let step = -(rho / rho0 - 1.0) / (own + s2 + cfm).max(1e-12);
                    let new = (*lam + step).min(0.0);
                    *dlam = new - *lam;
                    *lam = new;
                    *d = rho;
                    *nb = count.saturating_sub(1).min(u16::MAX as u32) as u16;
                    *bg = gb;
                });
        });
        density_stats(&mut *f.stats, &*f.nbrs, &*f.dens, rho0);
        f.stats.density_error_max
    }

    /// The lane kernels' constants.
    fn consts(&self, f: &Fluid<'_>) -> lanes::Consts {
        let p = f.params;
        let h = p.smoothing_radius;
        lanes::Consts {
            inv_h: 1.0 / h,
            h2: h * h,
            sigma: 40.0 / (7.0 * std::f32::consts::PI * h * h),
            vol: f.mass / p.density,
            eps2: (1e-6 * h) * (1e-6 * h),
            far: 2.0 * h,
            k_corr: p.position_based.tensile_correction / self.lattice_d.max(1e-12),
            inv_wdq: 1.0 / self.w_dq,
        }
    }

    /// `pressure`: the position correction of the multiplier steps, with the
    /// tensile correction; on the `last` iteration also the pressure
    /// acceleration of the accumulated multipliers (the next warm start).
    fn pressure(&mut self, f: &mut Fluid<'_>, dt: f32, last: bool) {
        let p = f.params;
        let c = self.consts(f);
        let pk = PairKernel::new(p.smoothing_radius);
        let tensile = c.k_corr > 0.0;
        let inv_dt2 = 1.0 / (dt * dt);
        let pos = &f.particles.pos;
        let ids = &f.particles.id;
        let n = pos.len();
        let (lambda, dlambda, bgrad) = (&self.lambda, &self.dlambda, &self.bgrad);
        let out = &mut *f.sv;
        out.resize(n, Vec2::ZERO);
        let accp = &mut self.accp;
        let list = &self.list;
        let coincident = &self.coincident;
        // The pressure acceleration only feeds the next warm start.
        let last = last && p.position_based.warm_start > 0.0;
        /// One pressure pass over particle `i`'s list, for one pair of flags.
        fn push<const TENSILE: bool, const LAST: bool>(
            r: lanes::Listed<'_>,
            i: usize,
            c: &lanes::Consts,
        ) -> (Vec2, Vec2) {
            let pass = lanes::Pressure::<TENSILE, LAST>::new(r.v[0][i], r.v[1][i]);
            lanes::gather_list(r, i, c, pass).sum()
        }
        f.timers.time(SphStage::Pressure, || {
            let r = lanes::Listed {
                list,
                pos,
                v: [dlambda, lambda],
            };
            let sums = |i: usize| -> (Vec2, Vec2) {
                let (li, dli) = (lambda[i], dlambda[i]);
                let (mut dx, mut a) = match (tensile, last) {
                    (false, false) => push::<false, false>(r, i, &c),
                    (false, true) => push::<false, true>(r, i, &c),
                    (true, false) => push::<true, false>(r, i, &c),
                    (true, true) => push::<true, true>(r, i, &c),
                };
                if coincident[i] {
                    list.for_each_neighbour(pos, i, |j, d, r2| {
                        if r2 <= c.eps2 {
                            let gw = pk.grad(d, r2, r2.sqrt(), (ids[i], ids[j])) * c.vol;
                            let corr = if tensile {
                                let q = pk.w(r2.sqrt()) * c.inv_wdq;
                                let q2 = q * q;
                                -c.k_corr * q2 * q2
                            } else {
                                0.0
                            };
                            dx += gw * (dli + dlambda[j] + corr);
                            if last {
                                a += gw * (li + lambda[j]);
                            }
                        }
                    });
                }
                (dx, a)
            };
            out.par_iter_mut()
                .zip(accp.par_iter_mut())
                .with_min_len(par::MIN_LEN)
                .enumerate()
                .for_each(|(i, (o, ap))| {
                    let (dx, a) = sums(i);
                    *o = pos[i] + dx + bgrad[i] * (MIRROR * dlambda[i]);
                    if last {
                        *ap = (a + bgrad[i] * (MIRROR * lambda[i])) * inv_dt2;
                    }
                });
        });
        std::mem::swap(&mut f.particles.pos, f.sv);
    }

    /// `integrate`: velocities from the substep's displacement (capped where
    /// `max_substeps` binds).
    fn integrate(&mut self, f: &mut Fluid<'_>, dt: f32, speed_cap: f32) {
        let parts = &mut *f.particles;
        let prev = &*f.prev;
        f.timers.time(SphStage::Integrate, || {
            par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                *v = (*x - prev[i]) / dt;
                if speed_cap.is_finite() && v.length_squared() > speed_cap * speed_cap {
                    *v = v.clamp_length_max(speed_cap);
                    *x = prev[i] + *v * dt;
                }
            });
        });
    }

    /// `viscosity`: XSPH velocity smoothing and, when on, vorticity confinement.
    fn viscosity(&mut self, f: &mut Fluid<'_>, dt: f32) {
        let pb = f.params.position_based;
        if pb.xsph <= 0.0 && pb.vorticity <= 0.0 {
            return;
        }
        let p = f.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, f.mass);
        let h2 = h * h;
        let vol = m / rho0;
        let pk = PairKernel::new(h);
        let grid = &*f.grid;
        let pos = &f.particles.pos;
        let ids = &f.particles.id;
        let n = pos.len();
        let c = self.consts(f);
        let out = &mut self.vel;
        out.resize(n, Vec2::ZERO);
        let omega = &mut self.omega;
        let lanes = &mut self.lanes;
        let vel = &mut f.particles.vel;
        f.timers.time(SphStage::Viscosity, || {
            if pb.vorticity > 0.0 {
                omega.resize(n, 0.0);
                let v = &*vel;
                par::gather(omega, |i| {
                    let mut w = 0.0f32;
                    grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
                        let gw = pk.grad(d, r2, r2.sqrt(), (ids[i], ids[j]));
                        // ω = ∂v_y/∂x − ∂v_x/∂y = Σ V ∇W_ij × (v_j − v_i).
                        w += vol * gw.perp_dot(v[j] - v[i]);
                    });
                    w
                });
            }
            let (v, om) = (&*vel, &*omega);
            if pb.vorticity <= 0.0 {
                // XSPH alone: the lane kernel.
                fill_lanes(lanes, |i| [pos[i].x, pos[i].y, v[i].x, v[i].y], n);
                let lanes = &*lanes;
                par::gather(out, |i| {
                    let dv = lanes::gather(grid, lanes, pos[i], &c, lanes::Xsph::new(v[i])).sum();
                    v[i] + dv * pb.xsph
                });
                return;
            }
            par::gather(out, |i| {
                let vi = v[i];
                let mut dv = Vec2::ZERO;
                let mut eta = Vec2::ZERO;
                grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
                    let r = r2.sqrt();
                    dv += (v[j] - vi) * (vol * pk.w(r));
                    if pb.vorticity > 0.0 {
                        // η = ∇|ω|.
                        eta += pk.grad(d, r2, r, (ids[i], ids[j]))
                            * (vol * (om[j].abs() - om[i].abs()));
                    }
                });
                let mut nv = vi + dv * pb.xsph;
                if pb.vorticity > 0.0 {
                    // N × ω with N = η/|η|, in 2D: ω (N_y, −N_x).
                    let nrm = eta.normalize_or_zero();
                    let w = om[i];
                    nv += Vec2::new(nrm.y * w, -nrm.x * w) * (pb.vorticity * dt);
                }
                nv
            });
        });
        std::mem::swap(vel, out);
    }
}
