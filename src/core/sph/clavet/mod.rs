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

mod lanes;

use super::model::{Fluid, PressureModel, coincident_dir, density_stats, probe};
use super::{SphParams, SphStage};
use crate::core::kernel::{CubicSpline, WallTable};
use crate::core::lanes::fill_lanes;
use crate::core::par;
use glam::Vec2;
use lanes::{Consts, Pass1, Pass2};

/// Clavet's own state: the wall table, the lattice constants and the buffers
/// of its two neighbour passes.
pub(super) struct Clavet {
    /// Walls: ghost-row `Σq³` (near density) and `Σq² cos` (near push).
    walls: WallTable,
    /// Rest density in Clavet's units (`Σ q²` of the lattice).
    rest: f32,
    /// The lattice's `Σ q`, which scales the stiffness bound.
    weight: f32,
    near: Vec<f32>,
    near_press: Vec<f32>,
    /// Viscosity impulse of the density pass.
    dv: Vec<Vec2>,
    /// Lane copies (structs of arrays, padded by a chunk of lanes) that the
    /// neighbour kernels read eight at a time: x, y and two values
    /// (velocity in the first pass, pressures in the second).
    lanes: [Vec<f32>; 4],
}

impl Clavet {
    pub(super) fn new(p: &SphParams) -> Self {
        Self {
            walls: wall_table(p),
            rest: p.clavet_rest_density(),
            weight: p.clavet_lattice_weight(),
            near: Vec::new(),
            near_press: Vec::new(),
            dv: Vec::new(),
            lanes: Default::default(),
        }
    }
}

impl PressureModel for Clavet {
    fn configure(&mut self, p: &SphParams, _kernel: &CubicSpline) {
        self.walls = wall_table(p);
        self.rest = p.clavet_rest_density();
        self.weight = p.clavet_lattice_weight();
    }

    fn stable_dt(&self, p: &SphParams, cfl_dt: f32) -> f32 {
        // Stiffness bound: a neighbour shift δ changes ρ by ~2Sδ/h and moves the
        // particle back by dt²·k·S·(2Sδ/h); keep that gain below 1.
        let k = p.clavet.stiffness + p.clavet.near_stiffness;
        if k > 0.0 {
            let s = self.weight.max(1.0);
            cfl_dt.min(p.cfl * (p.smoothing_radius / (2.0 * k)).sqrt() / s)
        } else {
            cfl_dt
        }
    }

    fn density_scale(&self, p: &SphParams) -> Option<f32> {
        Some(p.density / self.rest)
    }

    fn memory_bytes(&self) -> usize {
        (self.near.capacity() + self.near_press.capacity()) * 4
            + self.dv.capacity() * 8
            + self.lanes.iter().map(|l| l.capacity() * 4).sum::<usize>()
    }

    /// Prediction, sort, the fused density + viscosity pass, pressures, the
    /// relaxation displacement, velocities from positions, walls.
    fn substep(&mut self, f: &mut Fluid<'_>, dt: f32, _may_reject: bool, _cap: f32) -> bool {
        let p = *f.params;
        let h = p.smoothing_radius;
        let inv_h = 1.0 / h;
        // Pairs closer than this are "coincident": no direction from their offset.
        let eps2 = (1e-6 * h) * (1e-6 * h);
        let g = p.gravity;
        // Prediction.
        {
            let parts = &mut *f.particles;
            let prev = &mut *f.prev;
            prev.resize(parts.len(), Vec2::ZERO);
            f.timers.time(SphStage::Predict, || {
                prev.copy_from_slice(&parts.pos);
                par::for_each2(&mut parts.pos, &mut parts.vel, |_, x, v| {
                    *v += g * dt;
                    *x += *v * dt;
                });
            });
        }
        probe!(f, SphStage::Predict);
        f.sort();
        let n = f.particles.len();
        f.dens.resize(n, 0.0);
        self.near.resize(n, 0.0);
        self.near_press.resize(n, 0.0);
        f.nbrs.resize(n, 0);
        self.dv.resize(n, Vec2::ZERO);
        {
            let (parts, lanes) = (&*f.particles, &mut self.lanes);
            f.timers.time(SphStage::Neighbours, || {
                fill_lanes(
                    lanes,
                    |i| {
                        let (x, v) = (parts.pos[i], parts.vel[i]);
                        [x.x, x.y, v.x, v.y]
                    },
                    n,
                )
            });
        }
        let grid = &*f.grid;
        let b = f.boundaries;
        let walls = &self.walls;
        let pos = &f.particles.pos;
        let vel = &f.particles.vel;
        let ids = &f.particles.id;
        let lanes = &mut self.lanes;
        // One fused neighbour pass: viscosity impulses (σ, β) and both densities.
        let (sigma, beta) = (p.clavet.linear_viscosity, p.clavet.quadratic_viscosity);
        let viscous = sigma > 0.0 || beta > 0.0;
        let rest = self.rest;
        let (k, kn) = (p.clavet.stiffness, p.clavet.near_stiffness);
        let c1 = Consts {
            inv_h,
            far: 2.0 * h,
            eps2,
            dt,
            sigma,
            beta,
        };
        {
            use rayon::prelude::*;
            let (dv, dens, near, nbrs) = (&mut self.dv, &mut *f.dens, &mut self.near, &mut *f.nbrs);
            let lanes = &*lanes;
            f.timers.time(SphStage::Density, || {
                dv.par_iter_mut()
                    .zip(dens.par_iter_mut())
                    .zip(near.par_iter_mut())
                    .zip(nbrs.par_iter_mut())
                    .with_min_len(par::MIN_LEN)
                    .enumerate()
                    .for_each(|(i, (((dvi, d), nr), nb))| {
                        let xi = pos[i];
                        let vi = vel[i];
                        let l = Pass1::gather(grid, lanes, xi, vi, viscous, &c1);
                        let (mut acc, mut rho, mut rho_n, c, coinc) = l.sum();
                        rho -= 1.0;
                        rho_n -= 1.0;
                        if viscous && coinc > 1 {
                            // Rare: coincident pairs get a deterministic direction.
                            grid.for_each_near(xi, |j| {
                                if j != i && (pos[j] - xi).length_squared() <= eps2 {
                                    let rhat = coincident_dir(ids[i], ids[j]);
                                    let u = (vi - vel[j]).dot(rhat).max(0.0);
                                    let imp = (dt * (sigma * u + beta * u * u)).min(u);
                                    acc -= rhat * (0.5 * imp);
                                }
                            });
                        }
                        let c = c.saturating_sub(1).min(u16::MAX as u32) as u16;
                        // Walls add near density from ghost rows behind their surface:
                        // a short-range, purely repulsive cushion (no adhesion).
                        b.for_each_wall(xi, h, |dist, _| rho_n += walls.at(0, dist));
                        *dvi = acc;
                        *d = rho;
                        *nr = rho_n;
                        *nb = c;
                    });
            });
        }
        {
            let dens = &*f.dens;
            let near = &self.near;
            let press = &mut *f.press;
            let near_press = &mut self.near_press;
            f.timers.time(SphStage::Density, || {
                par::gather(press, |i| k * (dens[i] - rest));
                par::gather(near_press, |i| kn * near[i]);
                // The pressures into the value lanes (positions stay).
                let [_, _, a, b] = lanes;
                par::gather(&mut a[..n], |i| press[i]);
                par::gather(&mut b[..n], |i| near_press[i]);
            });
        }
        density_stats(f.stats, f.nbrs, f.dens, rest);
        probe!(f, SphStage::Density);
        // Relaxation displacement (into sv as the new positions).
        {
            let press = &*f.press;
            let near_press = &self.near_press;
            let dv = &self.dv;
            let lanes = &self.lanes;
            let out = &mut *f.sv;
            out.resize(n, Vec2::ZERO);
            let dt2 = dt * dt;
            let c2 = Consts { dt: dt2, ..c1 };
            f.timers.time(SphStage::Pressure, || {
                par::gather(out, |i| {
                    let xi = pos[i];
                    let (pi, pni) = (press[i], near_press[i]);
                    let l = Pass2::gather(grid, lanes, xi, pi, pni, &c2);
                    let (mut dx, coinc) = l.sum();
                    if coinc > 1 {
                        grid.for_each_near(xi, |j| {
                            if j != i && (pos[j] - xi).length_squared() <= eps2 {
                                let mag = 0.5 * (pi + press[j]) + 0.5 * (pni + near_press[j]);
                                dx -= coincident_dir(ids[i], ids[j]) * (dt2 * mag);
                            }
                        });
                    }
                    b.for_each_wall(xi, h, |dist, nrm| {
                        dx += nrm * (dt2 * pni * walls.at(1, dist))
                    });
                    xi + dx + dv[i] * dt
                });
            });
        }
        std::mem::swap(&mut f.particles.pos, f.sv);
        probe!(f, SphStage::Pressure, moved);
        // Velocities from the displacement, then walls.
        {
            let parts = &mut *f.particles;
            let prev = &*f.prev;
            f.timers.time(SphStage::Integrate, || {
                par::for_each2(&mut parts.pos, &mut parts.vel, |i, x, v| {
                    *v = (*x - prev[i]) / dt;
                });
            });
        }
        probe!(f, SphStage::Integrate);
        f.walls(dt);
        f.stats.pressure_iterations = 1;
        true
    }
}

fn wall_table(p: &SphParams) -> WallTable {
    let h = p.smoothing_radius;
    WallTable::new(p.particle_spacing, h, 2, |ch, r, cos| {
        let q = 1.0 - r / h;
        if ch == 0 { q * q * q } else { q * q * cos }
    })
}
