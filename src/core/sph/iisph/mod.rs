//! Implicit incompressible SPH (Ihmsen, Cornelis, Solenthaler, Horvath &
//! Teschner 2014), in the matrix-free form of Koschier et al. 2019.
//!
//! The pressure Poisson equation `Δt² ∇·(∇p/ρ) = ρ₀ − ρ*` with `p ≥ 0` (free
//! surface) is solved either per particle by relaxed Jacobi (IISPH's solver,
//! with the source clamped to compression) or by GMRES on the particles under
//! pressure, projected onto `p ≥ 0` ([`PressureLinearSolver`]). Walls contribute
//! `ρ₀ V_b(d)` to the density and `−2 (p_i/ρ_i²) ρ₀ ∇V_b` to the pressure
//! acceleration (pressure mirroring), with `V_b` the tabulated boundary volume
//! of a flat wall at the particle's parry2d distance.
//!
//! With GMRES the wall's share of the divergence is weighted like its share of
//! the gradient (mirrored ghosts move with the mirrored velocity). The operator
//! is then `−Δt² R² GᵀG`, and the pressure modes that the 2-vs-1 mismatch leaves
//! invisible to the residual (they accelerate wall-side particles without
//! compressing anything) cannot build up; an accurate solve of the mismatched
//! operator was measured to stream fluid along the walls at 0.3–1 m/s. At rest the
//! factor cancels (the source carries the same wall term), so hydrostatics are unchanged.
//!
//! GMRES's solve is accurate to first order in Δt only, so each substep is
//! checked before it moves anything (`moved_compression`): a
//! substep that would leave more than `step_error` compression is redone at a
//! shorter step, and the next grows by at most 1.25×. Where `max_substeps`
//! stops the step shrinking, speeds are capped at `cfl h / Δt` instead.
//!
//! [`PressureLinearSolver`]: super::PressureLinearSolver

mod gmres;

use super::model::{Fluid, PressureModel, density_stats, probe};
use super::{PressureLinearSolver, SphParams, SphStage};
use crate::core::kernel::{CubicSpline, WallVolume};
use crate::core::neighbour_list::NeighbourList;
use crate::core::par;
use glam::Vec2;
use gmres::PressureKrylov;
use rayon::prelude::*;

/// Wall pressure mirroring: the wall's ghosts carry the particle's own pressure,
/// so the pair term `p_i/ρ_i² + p_b/ρ_b²` doubles.
const MIRROR: f32 = 2.0;
/// Jacobi's warm start: this fraction of the last pressure (IISPH's ½).
const WARM: f32 = 0.5;
/// Jacobi's largest `g Δt²` per substep, in particle spacings (as the
/// position-based and divergence-free solvers bound theirs). A loose
/// tolerance converges in two iterations at any step, so the iteration-count
/// step control alone grew the steps until a still column's floor collapsed
/// (tolerance 1 %: three blow-ups in 3 s).
const JACOBI_GRAVITY_SHIFT: f32 = 0.02;
/// Regularisation `ε` of the viscosity's `1/(r² + ε)` (a hundredth of (h/2)²).
pub(super) fn viscosity_eps(h: f32) -> f32 {
    0.01 * (0.5 * h) * (0.5 * h)
}

/// IISPH's own state: the wall volume table, its step controls and the
/// buffers of its pressure solve.
pub(super) struct Iisph {
    wall_volume: WallVolume,
    /// Substep cap learnt from the pressure solve: halved when it fails to
    /// converge within `max_iterations`, grown again while it converges easily.
    solve_dt: f32,
    /// Largest row sum `Σ_j c_ij` of the explicit viscosity operator at the last
    /// substep (1/s): bounds its stable step (GMRES setting).
    visc_rate: f32,
    /// Velocity after the non-pressure forces.
    vadv: Vec<Vec2>,
    /// Diagonal, source and operator image of the pressure equation.
    aii: Vec<f32>,
    src: Vec<f32>,
    ap: Vec<f32>,
    /// Pressure acceleration.
    accp: Vec<Vec2>,
    /// Wall-volume gradient.
    bgrad: Vec<Vec2>,
    krylov: PressureKrylov,
    /// The substep's pairs within `h`: every pass reads them (positions do
    /// not move until the integration).
    list: NeighbourList,
}

impl Iisph {
    pub(super) fn new(p: &SphParams, kernel: &CubicSpline) -> Self {
        let mut m = Self {
            wall_volume: WallVolume::new(kernel, p.particle_spacing),
            solve_dt: f32::INFINITY,
            visc_rate: 0.0,
            vadv: Vec::new(),
            aii: Vec::new(),
            src: Vec::new(),
            ap: Vec::new(),
            accp: Vec::new(),
            bgrad: Vec::new(),
            krylov: PressureKrylov::default(),
            list: NeighbourList::default(),
        };
        m.configure(p, kernel);
        m
    }
}

impl PressureModel for Iisph {
    fn configure(&mut self, p: &SphParams, kernel: &CubicSpline) {
        self.wall_volume = WallVolume::new(kernel, p.particle_spacing);
        self.visc_rate = lattice_viscous_rate(p, kernel);
        if p.incompressible.linear_solver == PressureLinearSolver::Jacobi {
            self.krylov.clear();
        }
    }

    fn stable_dt(&self, p: &SphParams, cfl_dt: f32) -> f32 {
        let h = p.smoothing_radius;
        let ip = &p.incompressible;
        let mut dt = cfl_dt;
        if ip.viscosity > 0.0 {
            dt = dt.min(if ip.linear_solver == PressureLinearSolver::Gmres {
                // Explicit viscosity is stable while Δt λ_max ≤ 2; Gershgorin bounds
                // λ_max by twice the largest row sum (`visc_rate`). The lattice rule
                // below lets surface zig-zag modes, which no pressure resists, grow.
                1.0 / self.visc_rate.max(1e-12)
            } else {
                // Jacobi keeps the lattice rule: its mean-compression stop loosens
                // as Δt shrinks, and the shorter steps above destabilise it.
                0.03 * h * h / ip.viscosity
            });
        }
        // Gravity alone must not carry a particle across cfl·h in one step.
        let g = p.gravity.length();
        if g > 0.0 {
            dt = dt.min((p.cfl * h / g).sqrt());
            if ip.linear_solver == PressureLinearSolver::Jacobi {
                dt = dt.min((JACOBI_GRAVITY_SHIFT * p.particle_spacing / g).sqrt());
            }
        }
        dt.min(self.solve_dt)
    }

    fn density_scale(&self, _p: &SphParams) -> Option<f32> {
        None
    }

    fn memory_bytes(&self) -> usize {
        (self.vadv.capacity() + self.accp.capacity() + self.bgrad.capacity()) * 8
            + (self.aii.capacity() + self.src.capacity() + self.ap.capacity()) * 4
            + self.krylov.memory_bytes()
            + self.list.memory_bytes()
    }

    /// One IISPH substep; in GMRES mode, when `may_reject` and the moved
    /// particles would be compressed beyond `step_error`, returns false having
    /// moved nothing (and `solve_dt` bounds the retry); `speed_cap` bounds the
    /// speeds (GMRES only).
    fn substep(&mut self, f: &mut Fluid<'_>, dt: f32, may_reject: bool, speed_cap: f32) -> bool {
        let p = *f.params;
        let ip = p.incompressible;
        let h = p.smoothing_radius;
        let h2 = h * h;
        let rho0 = p.density;
        let m = f.mass;
        let g = p.gravity;
        f.sort();
        {
            let (list, grid, pos) = (&mut self.list, &*f.grid, &f.particles.pos);
            f.timers
                .time(SphStage::Neighbours, || list.build(grid, pos, h2));
        }
        let n = f.particles.len();
        for v in [&mut self.vadv, &mut self.accp, &mut self.bgrad] {
            v.resize(n, Vec2::ZERO);
        }
        for v in [&mut *f.dens, &mut self.aii, &mut self.src, &mut self.ap] {
            v.resize(n, 0.0);
        }
        f.nbrs.resize(n, 0);
        let kernel = f.kernel;
        let gmres = ip.linear_solver == PressureLinearSolver::Gmres;
        // The wall's weight in the divergence (see the module doc).
        let wd = if gmres { MIRROR } else { 1.0 };

        let w0 = kernel.w(0.0);
        let list = &self.list;
        let b = f.boundaries;
        let table = &self.wall_volume;
        let pos = &f.particles.pos;
        let vel = &f.particles.vel;
        // Density (fluid + walls) and the wall-volume gradient.
        {
            let dens = &mut *f.dens;
            let bgrad = &mut self.bgrad;
            let nbrs = &mut *f.nbrs;
            let flux = &mut self.src;
            let support = &mut self.vadv;
            f.timers.time(SphStage::Density, || {
                dens.par_iter_mut()
                    .zip(bgrad.par_iter_mut())
                    .zip(nbrs.par_iter_mut())
                    .zip(flux.par_iter_mut())
                    .zip(support.par_iter_mut())
                    .with_min_len(par::MIN_LEN)
                    .enumerate()
                    .for_each(|(i, ((((d, bg), nb), fl), sup))| {
                        let xi = pos[i];
                        let mut sum = w0;
                        let mut c = 0u16;
                        list.for_each_neighbour(pos, i, |_, _, r2| {
                            sum += kernel.w(r2.sqrt());
                            c = c.saturating_add(1);
                        });
                        let (vb, gb, wall_flux, mg) = b.wall_volume(xi, table, h, g);
                        *d = m * sum + rho0 * vb;
                        // Kept in `vadv` until the viscosity pass adds it.
                        let r = rho0 / *d;
                        *sup = -mg * (r * r);
                        *bg = gb;
                        *nb = c;
                        // Kept in `src` until the source pass reads it.
                        *fl = wall_flux;
                    });
            });
        }
        density_stats(&mut *f.stats, &*f.nbrs, &*f.dens, rho0);
        probe!(f, SphStage::Density);
        let dens = &*f.dens;
        let bgrad = &self.bgrad;
        // Non-pressure accelerations: gravity and laminar viscosity.
        {
            let vadv = &mut self.vadv;
            let nu = ip.viscosity;
            if nu > 0.0 {
                let eps = viscosity_eps(h);
                let rate = &mut self.ap;
                f.timers.time(SphStage::Viscosity, || {
                    vadv.par_iter_mut()
                        .zip(rate.par_iter_mut())
                        .with_min_len(par::MIN_LEN)
                        .enumerate()
                        .for_each(|(i, (out, rt))| {
                            let vi = vel[i];
                            let mut a = Vec2::ZERO;
                            let mut c = 0.0f32;
                            list.for_each_neighbour(pos, i, |j, d, r2| {
                                let r = r2.sqrt();
                                let vij = vi - vel[j];
                                a += kernel.grad(d, r) * ((m / dens[j]) * vij.dot(d) / (r2 + eps));
                                // Row sum of the operator, for GMRES's step bound only.
                                if gmres {
                                    c -= (m / dens[j]) * kernel.dw(r) * r / (r2 + eps);
                                }
                            });
                            *out = vi + (g + *out + a * (8.0 * nu)) * dt;
                            *rt = 8.0 * nu * c;
                        });
                });
                if gmres {
                    let rate = &self.ap;
                    self.visc_rate = par::max(n, |i| rate[i]);
                }
            } else {
                vadv.par_iter_mut()
                    .with_min_len(par::MIN_LEN)
                    .enumerate()
                    .for_each(|(i, out)| *out = vel[i] + (g + *out) * dt);
            }
        }
        let vadv = &self.vadv;
        // Source term ρ₀ − ρ* and diagonal a_ii.
        {
            let src = &mut self.src;
            let aii = &mut self.aii;
            let press = &mut *f.press;
            let dt2 = dt * dt;
            f.timers.time(SphStage::Pressure, || {
                src.par_iter_mut()
                    .zip(aii.par_iter_mut())
                    .zip(press.par_iter_mut())
                    .with_min_len(par::MIN_LEN)
                    .enumerate()
                    .for_each(|(i, ((s, a), pr))| {
                        let vi = vadv[i];
                        let mut div = 0.0f32;
                        let mut gsum = Vec2::ZERO;
                        let mut g2 = 0.0f32;
                        list.for_each_neighbour(pos, i, |j, d, r2| {
                            let gw = kernel.grad(d, r2.sqrt());
                            div += (vi - vadv[j]).dot(gw);
                            gsum += gw;
                            g2 += gw.length_squared();
                        });
                        let bi = bgrad[i] * rho0;
                        // Walls: only the velocity relative to the (moving) wall compresses.
                        // Two groupings of one sum: Jacobi's is kept bit for bit
                        // (its 50 m/s blade test fails on rounding-level changes).
                        let rho_star = if gmres {
                            dens[i] + dt * (m * div + (vi.dot(bi) - rho0 * *s) * wd)
                        } else {
                            dens[i] + dt * (m * div + vi.dot(bi) - rho0 * *s)
                        };
                        *s = if gmres {
                            // The projection keeps `p ≥ 0`; an under-dense interior
                            // particle lowers its pressure (else a settled column dilates).
                            rho0 - rho_star
                        } else {
                            // Compression only (as SPlisHSPlasH clamps ρ* ≥ ρ₀):
                            // Jacobi's `p ≥ 0` cannot pull an under-dense (surface,
                            // expanding) particle back.
                            (rho0 - rho_star).min(0.0)
                        };
                        let gi = gsum * m;
                        let ri2 = dens[i] * dens[i];
                        *a = -dt2 / ri2 * ((gi + bi * MIRROR).dot(gi + bi * wd) + m * m * g2);
                        // GMRES starts from the full last pressure (it removes smooth
                        // errors, so nothing needs forgetting); Jacobi from half of it.
                        if !gmres {
                            *pr *= WARM;
                        }
                    });
            });
        }
        probe!(f, SphStage::Viscosity);
        let mut iters = 0;
        if gmres {
            iters = self.gmres_solve(f, dt);
            // The solve's density is first order in Δt; measure the moved state.
            let err = self.moved_compression(f, dt);
            // The missed terms grow like Δt²: the retry's step follows from that.
            let fit = if err > 0.0 {
                0.9 * (ip.step_error / err).sqrt()
            } else {
                f32::INFINITY
            };
            if err > ip.step_error && may_reject {
                self.solve_dt = dt * fit.clamp(0.25, 0.5);
                return false;
            }
            self.solve_dt = dt * fit.min(1.25);
            if self.solve_dt > 1.0 {
                self.solve_dt = f32::INFINITY;
            }
        } else {
            // Relaxed Jacobi iterations.
            let src = &self.src;
            let aii = &self.aii;
            let press = &mut *f.press;
            let accp = &mut self.accp;
            let ap = &mut self.ap;
            let sf = &mut *f.sf;
            let dt2 = dt * dt;
            let omega = ip.relaxation;
            let op = Operator {
                pos,
                dens,
                bgrad,
                list,
                kernel: &kernel,
                m,
                rho0,
                dt2,
            };
            f.timers.time(SphStage::Pressure, || {
                loop {
                    pressure_acceleration(accp, press, pos, dens, bgrad, list, &kernel, m, rho0);
                    let acc = &*accp;
                    par::gather(ap, |i| op.divergence(acc, i, 1.0));
                    iters += 1;
                    let apr = &*ap;
                    let err = par::sum(n, |i| ((apr[i] - src[i]) / rho0).max(0.0) as f64)
                        / n.max(1) as f64;
                    let done = (err as f32 <= ip.tolerance && iters >= ip.min_iterations)
                        || iters >= ip.max_iterations;
                    if done {
                        break;
                    }
                    sf.resize(n, 0.0);
                    let pr = &*press;
                    par::gather(sf, |i| {
                        if aii[i].abs() > 1e-20 {
                            (pr[i] + omega * (src[i] - apr[i]) / aii[i]).max(0.0)
                        } else {
                            0.0
                        }
                    });
                    std::mem::swap(press, sf);
                }
                pressure_acceleration(accp, press, pos, dens, bgrad, list, &kernel, m, rho0);
            });
        }
        probe!(f, SphStage::Pressure);
        // Integrate and resolve walls.
        let vadv = &self.vadv;
        {
            let accp = &self.accp;
            let prev = &mut *f.prev;
            let parts = &mut *f.particles;
            // GMRES: at the substep cap an incompressible solve still asks for the
            // speeds the flow needs (a 50 m/s blade threw fluid into a corner at
            // 140 m/s, i.e. h per capped substep, and it diverged); Jacobi's loose
            // solve never does, and keeps its bits.
            let cap = if gmres { speed_cap } else { f32::INFINITY };
            f.timers.time(SphStage::Integrate, || {
                prev.copy_from_slice(&parts.pos);
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    *v = vadv[i] + accp[i] * dt;
                    if cap.is_finite() {
                        *v = v.clamp_length_max(cap);
                    }
                    *x += *v * dt;
                });
            });
        }
        probe!(f, SphStage::Integrate);
        f.walls(dt);
        f.stats.pressure_iterations = iters;
        // Jacobi's convergence-driven step control: an unconverged solve leaves
        // compression that the next step would amplify, so the next substeps are
        // shorter. GMRES's step is set by the moved-compression check above (its
        // iteration count does not fall with Δt, so halving on it only costs).
        if !gmres {
            if iters >= ip.max_iterations {
                self.solve_dt = dt * 0.5;
            } else if iters * 3 < ip.max_iterations {
                self.solve_dt = (self.solve_dt * 1.25).max(dt * 1.25);
                if self.solve_dt > 1.0 {
                    self.solve_dt = f32::INFINITY;
                }
            }
        }
        true
    }
}

impl Iisph {
    /// Largest compression `max_i (ρ'_i/ρ₀ − 1)` after moving every particle by
    /// `(v* + a_p Δt) Δt`: the fluid sum over the current neighbour pairs at the
    /// moved positions, the wall volume to first order (before the wall resolve,
    /// a particle bound for a wall may sit inside it). Uses `prev` as scratch.
    fn moved_compression(&mut self, f: &mut Fluid<'_>, dt: f32) -> f32 {
        let p = f.params;
        let (rho0, m) = (p.density, f.mass);
        let kernel = f.kernel;
        let (pos, vadv, accp) = (&f.particles.pos, &self.vadv, &self.accp);
        let moved = &mut *f.prev;
        par::gather(moved, |i| pos[i] + (vadv[i] + accp[i] * dt) * dt);
        let moved = &*moved;
        let (list, dens, bgrad) = (&self.list, &*f.dens, &self.bgrad);
        par::max(pos.len(), |i| {
            let xi = moved[i];
            let mut change = 0.0f32;
            list.for_each_neighbour(pos, i, |j, _, r2| {
                change += kernel.w(xi.distance(moved[j])) - kernel.w(r2.sqrt());
            });
            let wall = rho0 * dt * bgrad[i].dot(vadv[i] + accp[i] * dt);
            (dens[i] + m * change + wall) / rho0 - 1.0
        })
    }
}

/// IISPH's viscous row sum `8ν Σ_j (m/ρ_j) (−W'(r)) r / (r² + ε)` on the
/// square lattice at rest (the estimate before a substep has measured it).
fn lattice_viscous_rate(p: &SphParams, kernel: &CubicSpline) -> f32 {
    let (s, h) = (p.particle_spacing, p.smoothing_radius);
    let eps = viscosity_eps(h);
    let sum =
        crate::core::kernel::lattice_sum(s, h, |r| (-kernel.dw(r) * r / (r * r + eps)) as f64);
    8.0 * p.incompressible.viscosity * s * s * sum as f32
}

/// `a_i = −Σ_j m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij − 2 (p_i/ρ_i²) ρ₀ ∇V_b,i`.
#[allow(clippy::too_many_arguments)]
fn pressure_acceleration(
    out: &mut [Vec2],
    press: &[f32],
    pos: &[Vec2],
    dens: &[f32],
    bgrad: &[Vec2],
    list: &NeighbourList,
    kernel: &CubicSpline,
    m: f32,
    rho0: f32,
) {
    par::gather(out, |i| {
        let pi = press[i] / (dens[i] * dens[i]);
        let mut a = Vec2::ZERO;
        list.for_each_neighbour(pos, i, |j, d, r2| {
            a -= kernel.grad(d, r2.sqrt()) * (m * (pi + press[j] / (dens[j] * dens[j])));
        });
        a - bgrad[i] * (MIRROR * pi * rho0)
    });
}

/// What the pressure operator reads.
pub(super) struct Operator<'a> {
    pos: &'a [Vec2],
    dens: &'a [f32],
    bgrad: &'a [Vec2],
    list: &'a NeighbourList,
    kernel: &'a CubicSpline,
    m: f32,
    rho0: f32,
    dt2: f32,
}

impl Operator<'_> {
    /// Density change of particle `i` that the accelerations `acc` cause over
    /// the step, `Δt² (m Σ_j (a_i − a_j)·∇W_ij + wd ρ₀ a_i·∇V_b)`; `wd` weights
    /// the wall (1 for Jacobi, [`MIRROR`] for GMRES; see the module doc).
    #[inline]
    pub(super) fn divergence(&self, acc: &[Vec2], i: usize, wd: f32) -> f32 {
        let ai = acc[i];
        let mut s = 0.0f32;
        self.list.for_each_neighbour(self.pos, i, |j, d, r2| {
            s += (ai - acc[j]).dot(self.kernel.grad(d, r2.sqrt()));
        });
        self.dt2 * (self.m * s + ai.dot(self.bgrad[i] * self.rho0) * wd)
    }
}
