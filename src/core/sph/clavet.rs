//! Clavet et al. 2005 double-density relaxation, in gather form.
//!
//! Per substep: gravity and prediction `x += v dt`, neighbour sort, viscosity
//! impulses (linear σ and quadratic β), densities `ρ = Σ q²`, `ρ_near = Σ q³`
//! with `q = 1 − r/h`, pressures `P = k(ρ − ρ₀)`, `P_near = k_near ρ_near`, the
//! relaxation displacement, `v = (x − x_prev)/dt`, then walls.
//!
//! Clavet's paper applies each pair's impulse and displacement to both particles
//! in turn (a scatter, order-dependent). Here each particle gathers the symmetric
//! half of every pair term, `Δx_i = −Σ_j dt² [½(P_i+P_j) q + ½(Pn_i+Pn_j) q²] r̂_ij`,
//! which conserves momentum exactly and is independent of thread scheduling.

use super::{
    DENSITY, INTEGRATE, PRESSURE, SphSolver, VISCOSITY, WALLS, coincident_dir, density_stats,
};
use crate::core::par;
use glam::Vec2;

impl SphSolver {
    pub(super) fn clavet_substep(&mut self, dt: f32) {
        let p = self.params;
        let h = p.smoothing_radius;
        let h2 = h * h;
        let inv_h = 1.0 / h;
        let g = p.gravity;
        // Prediction.
        {
            let parts = &mut self.particles;
            let prev = &mut self.prev;
            prev.resize(parts.len(), Vec2::ZERO);
            self.timers.time(INTEGRATE, || {
                prev.copy_from_slice(&parts.pos);
                par::for_each2(&mut parts.pos, &mut parts.vel, |_, x, v| {
                    *v += g * dt;
                    *x += *v * dt;
                });
            });
        }
        self.sort();
        let n = self.particles.len();
        self.dens.resize(n, 0.0);
        self.near.resize(n, 0.0);
        self.near_press.resize(n, 0.0);
        self.nbrs.resize(n, 0);
        self.dv.resize(n, Vec2::ZERO);
        let grid = &self.grid;
        let b = &self.boundaries;
        let walls = &self.clavet_walls;
        let pos = &self.particles.pos;
        let vel = &self.particles.vel;
        let ids = &self.particles.id;
        // One fused neighbour pass: viscosity impulses (σ, β) and both densities.
        let (sigma, beta) = (p.clavet.linear_viscosity, p.clavet.quadratic_viscosity);
        let viscous = sigma > 0.0 || beta > 0.0;
        let rest = self.clavet_rest;
        let (k, kn) = (p.clavet.stiffness, p.clavet.near_stiffness);
        {
            use rayon::prelude::*;
            let stage = if viscous { VISCOSITY } else { DENSITY };
            let (dv, dens, near, nbrs) =
                (&mut self.dv, &mut self.dens, &mut self.near, &mut self.nbrs);
            self.timers.time(stage, || {
                dv.par_iter_mut()
                    .zip(dens.par_iter_mut())
                    .zip(near.par_iter_mut())
                    .zip(nbrs.par_iter_mut())
                    .with_min_len(par::MIN_LEN)
                    .enumerate()
                    .for_each(|(i, (((dvi, d), nr), nb))| {
                        let xi = pos[i];
                        let vi = vel[i];
                        let mut acc = Vec2::ZERO;
                        let (mut rho, mut rho_n, mut c) = (0.0f32, 0.0f32, 0u16);
                        grid.for_each_near(xi, |j| {
                            let dx = pos[j] - xi;
                            let r2 = dx.length_squared();
                            if j == i || r2 >= h2 {
                                return;
                            }
                            let r = r2.sqrt();
                            let q = 1.0 - r * inv_h;
                            let q2 = q * q;
                            rho += q2;
                            rho_n += q2 * q;
                            c = c.saturating_add(1);
                            if viscous {
                                let rhat = if r > 1e-6 * h {
                                    dx / r
                                } else {
                                    coincident_dir(ids[i], ids[j])
                                };
                                // Approaching pairs only (u > 0), branch-free: receding pairs
                                // give u = 0 and no impulse. Never more than stops the
                                // approach (Jacobi overshoot guard).
                                let u = (vi - vel[j]).dot(rhat).max(0.0);
                                let imp = (dt * q * (sigma * u + beta * u * u)).min(u);
                                acc -= rhat * (0.5 * imp);
                            }
                        });
                        // Walls add near density from ghost rows behind their surface:
                        // a short-range, purely repulsive cushion (no adhesion).
                        b.for_each_wall(xi, h, |dist, _| rho_n += walls.at(0, dist));
                        *dvi = acc;
                        *d = rho;
                        *nr = rho_n;
                        *nb = c;
                    });
            });
            if viscous {
                // The fused pass also computed the densities.
                self.timers.mark_ran(DENSITY);
            }
        }
        {
            let dens = &self.dens;
            let near = &self.near;
            let press = &mut self.press;
            let near_press = &mut self.near_press;
            self.timers.time(DENSITY, || {
                par::gather(press, |i| k * (dens[i] - rest));
                par::gather(near_press, |i| kn * near[i]);
            });
        }
        density_stats(&mut self.stats, &self.nbrs, &self.dens, rest);
        // Relaxation displacement (into sv as the new positions).
        {
            let press = &self.press;
            let near_press = &self.near_press;
            let dv = &self.dv;
            let out = &mut self.sv;
            out.resize(n, Vec2::ZERO);
            let dt2 = dt * dt;
            self.timers.time(PRESSURE, || {
                par::gather(out, |i| {
                    let xi = pos[i];
                    let (pi, pni) = (press[i], near_press[i]);
                    let mut dx = Vec2::ZERO;
                    grid.for_each_near(xi, |j| {
                        let d = pos[j] - xi;
                        let r2 = d.length_squared();
                        if j == i || r2 >= h2 {
                            return;
                        }
                        let r = r2.sqrt();
                        let rhat = if r > 1e-6 * h {
                            d / r
                        } else {
                            coincident_dir(ids[i], ids[j])
                        };
                        let q = 1.0 - r * inv_h;
                        let mag = 0.5 * (pi + press[j]) * q + 0.5 * (pni + near_press[j]) * q * q;
                        dx -= rhat * (dt2 * mag);
                    });
                    b.for_each_wall(xi, h, |dist, nrm| {
                        dx += nrm * (dt2 * pni * walls.at(1, dist))
                    });
                    xi + dx + dv[i] * dt
                });
            });
        }
        std::mem::swap(&mut self.particles.pos, &mut self.sv);
        // Velocities from the displacement, then walls.
        let vmax = p.max_speed;
        {
            let parts = &mut self.particles;
            let prev = &self.prev;
            self.timers.time(INTEGRATE, || {
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    *v = (*x - prev[i]) / dt;
                });
            });
            if b.has_walls() || vmax.is_some() {
                self.timers.time(WALLS, || {
                    par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                        let (nx, mut nv) = b.resolve(prev[i], *x, *v, dt);
                        if let Some(m) = vmax {
                            nv = nv.clamp_length_max(m);
                        }
                        *x = nx;
                        *v = nv;
                    });
                });
            }
        }
        self.stats.pressure_iterations = 1;
    }
}
