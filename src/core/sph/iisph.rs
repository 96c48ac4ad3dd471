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

use super::{PressureLinearSolver, SphSolver, SphStage, density_stats};
use crate::core::grid::NeighbourGrid;
use crate::core::kernel::CubicSpline;
use crate::core::krylov::Gmres;
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

/// Wall pressure mirroring: the wall's ghosts carry the particle's own pressure,
/// so the pair term `p_i/ρ_i² + p_b/ρ_b²` doubles.
const MIRROR: f32 = 2.0;
/// Jacobi's warm start: this fraction of the last pressure (IISPH's ½).
const WARM: f32 = 0.5;
/// Regularisation `ε` of the viscosity's `1/(r² + ε)` (a hundredth of (h/2)²).
pub(super) fn viscosity_eps(h: f32) -> f32 {
    0.01 * (0.5 * h) * (0.5 * h)
}

/// GMRES restart length (basis vectors kept).
const RESTART: usize = 30;
/// GMRES active-set passes per substep (solve, project, re-solve on the new set).
const PASSES: usize = 3;

impl SphSolver {
    /// One IISPH substep; in GMRES mode, when `may_reject` and the moved
    /// particles would be compressed beyond `step_error`, returns false having
    /// moved nothing (and `solve_dt` bounds the retry); `speed_cap` bounds the
    /// speeds (GMRES only).
    pub(super) fn iisph_substep(&mut self, dt: f32, may_reject: bool, speed_cap: f32) -> bool {
        let p = self.params;
        let ip = p.incompressible;
        let h = p.smoothing_radius;
        let h2 = h * h;
        let rho0 = p.density;
        let m = self.mass;
        let g = p.gravity;
        self.sort();
        let n = self.particles.len();
        for v in [&mut self.vadv, &mut self.accp, &mut self.bgrad] {
            v.resize(n, Vec2::ZERO);
        }
        for v in [&mut self.dens, &mut self.aii, &mut self.src, &mut self.ap] {
            v.resize(n, 0.0);
        }
        self.nbrs.resize(n, 0);
        let kernel = self.kernel;
        let gmres = ip.linear_solver == PressureLinearSolver::Gmres;
        // The wall's weight in the divergence (see the module doc).
        let wd = if gmres { MIRROR } else { 1.0 };

        let w0 = kernel.w(0.0);
        let grid = &self.grid;
        let b = &self.boundaries;
        let table = self
            .wall_volume
            .as_ref()
            .expect("wall volume exists for IISPH");
        let pos = &self.particles.pos;
        let vel = &self.particles.vel;
        // Density (fluid + walls) and the wall-volume gradient.
        {
            let dens = &mut self.dens;
            let bgrad = &mut self.bgrad;
            let nbrs = &mut self.nbrs;
            let flux = &mut self.src;
            let support = &mut self.vadv;
            self.timers.time(SphStage::Density, || {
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
                        grid.for_each_neighbour(pos, i, h2, |_, _, r2| {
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
        density_stats(&mut self.stats, &self.nbrs, &self.dens, rho0);
        let dens = &self.dens;
        let bgrad = &self.bgrad;
        // Non-pressure accelerations: gravity and laminar viscosity.
        {
            let vadv = &mut self.vadv;
            let nu = ip.viscosity;
            if nu > 0.0 {
                let eps = viscosity_eps(h);
                let rate = &mut self.ap;
                self.timers.time(SphStage::Viscosity, || {
                    vadv.par_iter_mut()
                        .zip(rate.par_iter_mut())
                        .with_min_len(par::MIN_LEN)
                        .enumerate()
                        .for_each(|(i, (out, rt))| {
                            let vi = vel[i];
                            let mut a = Vec2::ZERO;
                            let mut c = 0.0f32;
                            grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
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
            let press = &mut self.press;
            let dt2 = dt * dt;
            self.timers.time(SphStage::Pressure, || {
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
                        grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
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
        let mut iters = 0;
        if gmres {
            iters = self.gmres_solve(dt);
            // The solve's density is first order in Δt; measure the moved state.
            let err = self.moved_compression(dt);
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
            let press = &mut self.press;
            let accp = &mut self.accp;
            let ap = &mut self.ap;
            let sf = &mut self.sf;
            let dt2 = dt * dt;
            let omega = ip.relaxation;
            let op = Operator {
                pos,
                dens,
                bgrad,
                grid,
                kernel: &kernel,
                m,
                rho0,
                h2,
                dt2,
            };
            self.timers.time(SphStage::Pressure, || {
                loop {
                    pressure_acceleration(
                        accp, press, pos, dens, bgrad, grid, &kernel, m, rho0, h2,
                    );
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
                pressure_acceleration(accp, press, pos, dens, bgrad, grid, &kernel, m, rho0, h2);
            });
        }
        // Integrate and resolve walls.
        let b = &self.boundaries;
        let vadv = &self.vadv;
        let vmax = p.max_speed;
        {
            let accp = &self.accp;
            let prev = &mut self.prev;
            let parts = &mut self.particles;
            // GMRES: at the substep cap an incompressible solve still asks for the
            // speeds the flow needs (a 50 m/s blade threw fluid into a corner at
            // 140 m/s, i.e. h per capped substep, and it diverged); Jacobi's loose
            // solve never does, and keeps its bits.
            let cap = if gmres { speed_cap } else { f32::INFINITY };
            self.timers.time(SphStage::Integrate, || {
                prev.copy_from_slice(&parts.pos);
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    *v = vadv[i] + accp[i] * dt;
                    if cap.is_finite() {
                        *v = v.clamp_length_max(cap);
                    }
                    *x += *v * dt;
                });
            });
            let prev = &self.prev;
            if b.has_walls() || vmax.is_some() {
                self.timers.time(SphStage::Walls, || {
                    par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                        let (nx, mut nv) = b.resolve(prev[i], *x, *v, dt);
                        if let Some(mv) = vmax {
                            nv = nv.clamp_length_max(mv);
                        }
                        *x = nx;
                        *v = nv;
                    });
                });
            }
        }
        self.stats.pressure_iterations = iters;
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

    /// Largest compression `max_i (ρ'_i/ρ₀ − 1)` after moving every particle by
    /// `(v* + a_p Δt) Δt`: the fluid sum over the current neighbour pairs at the
    /// moved positions, the wall volume to first order (before the wall resolve,
    /// a particle bound for a wall may sit inside it). Uses `prev` as scratch.
    fn moved_compression(&mut self, dt: f32) -> f32 {
        let p = &self.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, self.mass);
        let h2 = h * h;
        let kernel = self.kernel;
        let (pos, vadv, accp) = (&self.particles.pos, &self.vadv, &self.accp);
        let moved = &mut self.prev;
        par::gather(moved, |i| pos[i] + (vadv[i] + accp[i] * dt) * dt);
        let moved = &*moved;
        let (grid, dens, bgrad) = (&self.grid, &self.dens, &self.bgrad);
        par::max(pos.len(), |i| {
            let xi = moved[i];
            let mut change = 0.0f32;
            grid.for_each_neighbour(pos, i, h2, |j, _, r2| {
                change += kernel.w(xi.distance(moved[j])) - kernel.w(r2.sqrt());
            });
            let wall = rho0 * dt * bgrad[i].dot(vadv[i] + accp[i] * dt);
            (dens[i] + m * change + wall) / rho0 - 1.0
        })
    }
}

/// `a_i = −Σ_j m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij − 2 (p_i/ρ_i²) ρ₀ ∇V_b,i`.
#[allow(clippy::too_many_arguments)]
fn pressure_acceleration(
    out: &mut [Vec2],
    press: &[f32],
    pos: &[Vec2],
    dens: &[f32],
    bgrad: &[Vec2],
    grid: &NeighbourGrid,
    kernel: &CubicSpline,
    m: f32,
    rho0: f32,
    h2: f32,
) {
    par::gather(out, |i| {
        let pi = press[i] / (dens[i] * dens[i]);
        let mut a = Vec2::ZERO;
        grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
            a -= kernel.grad(d, r2.sqrt()) * (m * (pi + press[j] / (dens[j] * dens[j])));
        });
        a - bgrad[i] * (MIRROR * pi * rho0)
    });
}

/// Buffers of the GMRES pressure solve.
#[derive(Debug, Clone, Default)]
pub(super) struct PressureKrylov {
    gmres: Gmres,
    /// Pressure, right-hand side (also the compression check after a pass) and
    /// inverse diagonal, in f64 (the Krylov vectors' precision).
    x: Vec<f64>,
    b: Vec<f64>,
    minv: Vec<f64>,
    /// Particles whose pressure is solved for; the rest hold `p = 0`.
    active: Vec<bool>,
    next: Vec<bool>,
}

impl PressureKrylov {
    pub(super) fn memory_bytes(&self) -> usize {
        self.gmres.memory_bytes()
            + (self.x.capacity() + self.b.capacity() + self.minv.capacity()) * 8
            + self.active.capacity()
            + self.next.capacity()
    }

    /// Frees the buffers (a Clavet scene holds none).
    pub(super) fn clear(&mut self) {
        *self = Self::default();
    }
}

/// The pressure operator `y = Δt² (m Σ_j (a_i − a_j)·∇W_ij + 2 ρ₀ a_i·∇V_b)`
/// with `a` the pressure acceleration of `x`, in the rows where `rows` holds
/// (0 elsewhere). `scratch` and `acc` are work buffers.
fn apply_pressure(
    x: &[f64],
    y: &mut [f64],
    rows: Option<&[bool]>,
    scratch: &mut [f32],
    acc: &mut [Vec2],
    op: &Operator,
) {
    par::gather(scratch, |i| x[i] as f32);
    pressure_acceleration(
        acc, scratch, op.pos, op.dens, op.bgrad, op.grid, op.kernel, op.m, op.rho0, op.h2,
    );
    let acc = &*acc;
    par::gather(y, |i| {
        if rows.is_some_and(|r| !r[i]) {
            return 0.0;
        }
        op.divergence(acc, i, MIRROR) as f64
    });
}

/// What the pressure operator reads.
struct Operator<'a> {
    pos: &'a [Vec2],
    dens: &'a [f32],
    bgrad: &'a [Vec2],
    grid: &'a NeighbourGrid,
    kernel: &'a CubicSpline,
    m: f32,
    rho0: f32,
    h2: f32,
    dt2: f32,
}

impl Operator<'_> {
    /// Density change of particle `i` that the accelerations `acc` cause over
    /// the step, `Δt² (m Σ_j (a_i − a_j)·∇W_ij + wd ρ₀ a_i·∇V_b)`; `wd` weights
    /// the wall (1 for Jacobi, [`MIRROR`] for GMRES; see the module doc).
    #[inline]
    fn divergence(&self, acc: &[Vec2], i: usize, wd: f32) -> f32 {
        let ai = acc[i];
        let mut s = 0.0f32;
        self.grid
            .for_each_neighbour(self.pos, i, self.h2, |j, d, r2| {
                s += (ai - acc[j]).dot(self.kernel.grad(d, r2.sqrt()));
            });
        self.dt2 * (self.m * s + ai.dot(self.bgrad[i] * self.rho0) * wd)
    }
}

impl SphSolver {
    /// GMRES on the active set (particles compressed or under pressure), then a
    /// projection: particles solved to a negative pressure leave the set and
    /// hold `p = 0`, free particles left compressed join it, and the set is
    /// solved again (at most [`PASSES`] times). Leaves the pressure acceleration
    /// in `accp`; returns the operator applications.
    fn gmres_solve(&mut self, dt: f32) -> u32 {
        let p = self.params;
        let ip = p.incompressible;
        let rho0 = p.density;
        let n = self.particles.len();
        let op = Operator {
            pos: &self.particles.pos,
            dens: &self.dens,
            bgrad: &self.bgrad,
            grid: &self.grid,
            kernel: &self.kernel,
            m: self.mass,
            rho0,
            h2: p.smoothing_radius * p.smoothing_radius,
            dt2: dt * dt,
        };
        let src = &self.src;
        let aii = &self.aii;
        let press = &mut self.press;
        let accp = &mut self.accp;
        let sf = &mut self.sf;
        sf.resize(n, 0.0);
        let k = &mut self.krylov;
        for v in [&mut k.x, &mut k.b, &mut k.minv] {
            v.resize(n, 0.0);
        }
        k.active.resize(n, false);
        k.next.resize(n, false);
        let mut apps = 0u32;
        self.timers.time(SphStage::Pressure, || {
            par::gather(&mut k.active, |i| src[i] < 0.0 || press[i] > 0.0);
            for _ in 0..PASSES {
                let active = &k.active;
                par::gather(&mut k.minv, |i| {
                    if active[i] && aii[i].abs() > 1e-20 {
                        1.0 / aii[i] as f64
                    } else {
                        0.0
                    }
                });
                par::gather(&mut k.b, |i| if active[i] { src[i] as f64 } else { 0.0 });
                let pr = &*press;
                par::gather(&mut k.x, |i| if active[i] { pr[i] as f64 } else { 0.0 });
                let b = &k.b;
                let bn = par::sum(n, |i| b[i] * b[i]).sqrt();
                let na = par::count(n, |i| active[i]).max(1) as f64;
                // Relative residual, and the mean-compression tolerance in 2-norm form
                // (mean |r| ≤ ‖r‖₂/√n).
                let stop =
                    (ip.residual as f64 * bn).min(ip.tolerance as f64 * rho0 as f64 * na.sqrt());
                let budget = ip.max_iterations.saturating_sub(apps).max(1);
                let rep = k
                    .gmres
                    .solve(&mut k.x, &k.b, &k.minv, RESTART, stop, budget, |x, y| {
                        apply_pressure(x, y, Some(active), sf, accp, &op)
                    });
                apps += rep.applications;
                k.x.par_iter_mut()
                    .with_min_len(par::MIN_LEN)
                    .for_each(|v| *v = v.max(0.0));
                let x = &k.x;
                par::gather(press, |i| x[i] as f32);
                if apps >= ip.max_iterations {
                    break;
                }
                // Compression left with the projected pressure, in every row.
                apply_pressure(&k.x, &mut k.b, None, sf, accp, &op);
                apps += 1;
                let (x, c) = (&k.x, &k.b);
                let tol = 1e-6 * rho0 as f64;
                par::gather(&mut k.next, |i| {
                    if active[i] {
                        x[i] > 0.0
                    } else {
                        c[i] - src[i] as f64 > tol
                    }
                });
                let next = &k.next;
                let changed = par::count(n, |i| next[i] != active[i]);
                std::mem::swap(&mut k.active, &mut k.next);
                if changed == 0 {
                    break;
                }
            }
            pressure_acceleration(
                accp, press, op.pos, op.dens, op.bgrad, op.grid, op.kernel, op.m, rho0, op.h2,
            );
        });
        apps
    }
}
