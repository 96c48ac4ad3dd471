//! Implicit incompressible SPH (Ihmsen, Cornelis, Solenthaler, Horvath &
//! Teschner 2014), in the matrix-free form of Koschier et al. 2019.
//!
//! The pressure Poisson equation `Δt² ∇·(∇p/ρ) = min(ρ₀ − ρ*, 0)` is solved per
//! particle by relaxed Jacobi with `p ≥ 0` (free surface). Walls contribute
//! `ρ₀ V_b(d)` to the density and `−2 (p_i/ρ_i²) ρ₀ ∇V_b` to the pressure
//! acceleration (pressure mirroring), with `V_b` the tabulated boundary volume
//! of a flat wall at the particle's parry2d distance.

use super::{DENSITY, INTEGRATE, PRESSURE, SphSolver, VISCOSITY, WALLS, density_stats};
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

/// Wall pressure mirroring: the wall's ghosts carry the particle's own pressure,
/// so the pair term `p_i/ρ_i² + p_b/ρ_b²` doubles.
const MIRROR: f32 = 2.0;
/// Warm start: the pressure solve starts from this fraction of the last pressure (IISPH's ½).
const WARM: f32 = 0.5;

impl SphSolver {
    pub(super) fn iisph_substep(&mut self, dt: f32) {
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
            self.timers.time(DENSITY, || {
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
                let eps = 0.01 * (0.5 * h) * (0.5 * h);
                self.timers.time(VISCOSITY, || {
                    vadv.par_iter_mut()
                        .with_min_len(par::MIN_LEN)
                        .enumerate()
                        .for_each(|(i, out)| {
                            let vi = vel[i];
                            let mut a = Vec2::ZERO;
                            grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
                                let r = r2.sqrt();
                                let vij = vi - vel[j];
                                a += kernel.grad(d, r) * ((m / dens[j]) * vij.dot(d) / (r2 + eps));
                            });
                            *out = vi + (g + *out + a * (8.0 * nu)) * dt;
                        });
                });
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
            self.timers.time(PRESSURE, || {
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
                        let rho_star = dens[i] + dt * (m * div + vi.dot(bi) - rho0 * *s);
                        // Compression only (as SPlisHSPlasH clamps ρ* ≥ ρ₀):
                        // `p ≥ 0` cannot pull an under-dense (surface,
                        // expanding) particle back. Measured without it: a
                        // blade stacking particles at 50 m/s diverged, and a
                        // settled column's floor pressure was 2 % high.
                        *s = (rho0 - rho_star).min(0.0);
                        let gi = gsum * m;
                        let ri2 = dens[i] * dens[i];
                        *a = -dt2 / ri2 * ((gi + bi * MIRROR).dot(gi + bi) + m * m * g2);
                        // Warm start from half the previous pressure.
                        *pr *= WARM;
                    });
            });
        }
        // Relaxed Jacobi iterations.
        let mut iters = 0;
        {
            let src = &self.src;
            let aii = &self.aii;
            let press = &mut self.press;
            let accp = &mut self.accp;
            let ap = &mut self.ap;
            let sf = &mut self.sf;
            let dt2 = dt * dt;
            let omega = ip.relaxation;
            self.timers.time(PRESSURE, || {
                loop {
                    pressure_acceleration(
                        accp, press, pos, dens, bgrad, grid, &kernel, m, rho0, h2,
                    );
                    let acc = &*accp;
                    par::gather(ap, |i| {
                        let ai = acc[i];
                        let mut s = 0.0f32;
                        grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
                            s += (ai - acc[j]).dot(kernel.grad(d, r2.sqrt()));
                        });
                        dt2 * (m * s + ai.dot(bgrad[i] * rho0))
                    });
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
        let vmax = p.max_speed;
        {
            let accp = &self.accp;
            let prev = &mut self.prev;
            let parts = &mut self.particles;
            self.timers.time(INTEGRATE, || {
                prev.copy_from_slice(&parts.pos);
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    *v = vadv[i] + accp[i] * dt;
                    *x += *v * dt;
                });
            });
            let prev = &self.prev;
            if b.has_walls() || vmax.is_some() {
                self.timers.time(WALLS, || {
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
        // Convergence-driven step control: an unconverged solve leaves compression
        // that the next step would amplify, so the next substeps are shorter.
        if iters >= ip.max_iterations {
            self.solve_dt = dt * 0.5;
        } else if iters * 3 < ip.max_iterations {
            self.solve_dt = (self.solve_dt * 1.25).max(dt * 1.25);
            if self.solve_dt > 1.0 {
                self.solve_dt = f32::INFINITY;
            }
        }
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
    grid: &crate::core::grid::NeighbourGrid,
    kernel: &crate::core::kernel::CubicSpline,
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
