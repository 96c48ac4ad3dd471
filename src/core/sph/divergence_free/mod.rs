//! Divergence-free SPH (Bender & Koschier 2015, 2017).
//!
//! Per substep, at the sorted positions: `density` (ρ_i with the wall volume,
//! the substep's pair list `m ∇W_ij` and the Jacobi diagonal
//! `D_i = |Σ_j m∇W_ij + ρ₀∇V_b|² + Σ_j |m∇W_ij|²`), `divergence` (velocities
//! made divergence-free: `Dρ_i/Dt → 0`), `viscosity` (gravity, laminar
//! viscosity and the walls' hydrostatic share), `pressure` (the constant-density
//! solve: the predicted density `ρ*_i = ρ_i + Δt Dρ_i/Dt → ρ₀`), `integrate`
//! and `walls`. Both solves are Jacobi iterations on velocities,
//!
//! `v_i ← v_i − Σ_j (k_i + k_j) m∇W_ij − k_i ρ₀∇V_b`, `k_i = e_i / D_i`,
//!
//! with `e_i` the particle's compression rate (clamped to compression: the
//! free surface needs no suction), started from the last substep's multipliers
//! (`warm_start`). The pair term is antisymmetric, so momentum is conserved
//! whatever the iteration count. The density solve stops on its mean **and**
//! its largest predicted compression; the divergence solve on its mean.
//!
//! Positions do not change during the solves, so the kernel gradients are
//! computed once per substep into a pair list, and an iteration is two
//! streaming passes over it. Gradients use [`PairKernel`]'s floored slope
//! (close pairs still repel). Every pass is a gather: bit-identical across
//! thread counts.

mod pairs;

use super::iisph::viscosity_eps;
use super::model::{Fluid, PairKernel, PressureModel, density_stats, probe};
use super::{SphParams, SphStage};
use crate::core::kernel::{CubicSpline, WallVolume, lattice_sum};
use crate::core::krylov::Gmres;
use crate::core::par;
use glam::Vec2;
use pairs::{BLOCK, PairBlock, PairList};
use rayon::prelude::*;

/// Walls mirror the particle (pressure mirroring): the wall's ghosts push with
/// `k_i + k_b = 2 k_i`, and move with the mirrored velocity, so the wall's
/// share of `Dρ/Dt` is weighted alike. The operator is then symmetric; with
/// the wall weighted once in the divergence and twice in the push, an accurate
/// solve streams fluid along the walls (as IISPH's GMRES setting found).
const MIRROR: f32 = 2.0;

/// Largest `g Δt²` per substep, in particle spacings.
const GRAVITY_SHIFT: f32 = 0.02;

/// Share of its most compressed neighbour's starting compression that a
/// particle may reach in the moved-compression check: a particle spawned
/// into the water pushes its neighbours together as it spreads, which no
/// shorter step avoids. At about a third, compressions at the target
/// (impacts) do not creep upward from neighbour to neighbour (a full share
/// let the dam break's max compression reach 1.37× the target).
const NEIGHBOUR_SHARE: f32 = 0.35;

/// GMRES restart length (basis vectors kept).
const RESTART: usize = 30;
/// Active-set passes of the constant-density solve.
const PASSES: usize = 3;

/// The divergence-free solver's own state.
pub(super) struct DivergenceFree {
    wall_volume: WallVolume,
    /// Most pairs kept per particle (a few full neighbourhoods): bounds the
    /// pair list when particles pile up at one point.
    pair_cap: usize,
    /// Fewest neighbours for the divergence solve (a free-surface particle with
    /// a half-empty neighbourhood has no meaningful divergence).
    min_neighbours: u16,
    /// Row sum of the explicit viscosity operator on the rest lattice (1/s).
    visc_rate: f32,
    /// Substep cap learnt from the moved compression of the last substep.
    solve_dt: f32,
    /// The substep's neighbour pairs with their gradients.
    pairs: PairList,
    /// `1 / D_i` (0 where `D_i` vanishes).
    inv_diag: Vec<f32>,
    /// `ρ₀ ∇V_b` (kg/m⁴).
    bgrad: Vec<Vec2>,
    /// `ρ₀ V_b` (kg/m³): the walls' share of the density.
    wall_rho: Vec<f32>,
    /// `ρ₀ Σ_walls ∇V_b · v_wall` (kg/m³/s): what moving walls compress.
    flux: Vec<f32>,
    /// Multiplier step of the current iteration.
    k: Vec<f32>,
    /// The divergence solve's multipliers of the last substep, kept (and
    /// sorted) for the warm start.
    kdiv: Vec<f32>,
    /// The divergence solve's multipliers of this substep, its warm start included.
    kdiv_total: Vec<f32>,
    /// The density solve's pressure (Pa) of the last substep, likewise: the
    /// two solves' sum is the reported pressure.
    pdens: Vec<f32>,
    /// Velocity scratch.
    vel: Vec<Vec2>,
    /// Velocities at the start of the substep.
    saved: Vec<Vec2>,
    krylov: DensityKrylov,
}

/// Buffers of the constant-density solve (f64: the Krylov vectors' precision).
#[derive(Default)]
struct DensityKrylov {
    gmres: Gmres,
    x: Vec<f64>,
    b: Vec<f64>,
    /// The solve's right-hand side `ρ* − ρ₀` in every row (`b` holds its active rows).
    rhs: Vec<f64>,
    y: Vec<f64>,
    minv: Vec<f64>,
    k: Vec<f32>,
    active: Vec<bool>,
    next: Vec<bool>,
}

impl DensityKrylov {
    fn memory_bytes(&self) -> usize {
        self.gmres.memory_bytes()
            + (self.x.capacity()
                + self.b.capacity()
                + self.rhs.capacity()
                + self.y.capacity()
                + self.minv.capacity())
                * 8
            + self.k.capacity() * 4
            + self.active.capacity()
            + self.next.capacity()
    }
}

impl DivergenceFree {
    pub(super) fn new(p: &SphParams, kernel: &CubicSpline) -> Self {
        let mut m = Self {
            wall_volume: WallVolume::new(kernel, p.particle_spacing),
            pair_cap: 64,
            min_neighbours: 0,
            visc_rate: 0.0,
            solve_dt: f32::INFINITY,
            pairs: PairList::default(),
            inv_diag: Vec::new(),
            bgrad: Vec::new(),
            flux: Vec::new(),
            wall_rho: Vec::new(),
            k: Vec::new(),
            kdiv: Vec::new(),
            pdens: Vec::new(),
            kdiv_total: Vec::new(),
            vel: Vec::new(),
            saved: Vec::new(),
            krylov: DensityKrylov::default(),
        };
        m.configure(p, kernel);
        m
    }
}

impl PressureModel for DivergenceFree {
    fn configure(&mut self, p: &SphParams, kernel: &CubicSpline) {
        let (s, h) = (p.particle_spacing, p.smoothing_radius);
        self.wall_volume = WallVolume::new(kernel, s);
        let full = lattice_sum(s, h, |r| if r > 0.0 && r < h { 1.0 } else { 0.0 }) as f32;
        self.pair_cap = ((4.0 * full) as usize).max(64);
        self.min_neighbours = (0.6 * full) as u16;
        let eps = viscosity_eps(h);
        let pk = PairKernel::new(h);
        // The pair gradient's slope, as `grad` takes it (floored at h/3).
        let slope = |r: f32| pk.grad(Vec2::new(r, 0.0), r * r, r, (0, 1)).x;
        let rows = lattice_sum(s, h, |r| {
            if r > 0.0 && r < h {
                (-slope(r) * r / (r * r + eps)) as f64
            } else {
                0.0
            }
        }) as f32;
        self.visc_rate = 8.0 * p.divergence_free.viscosity * s * s * rows;
    }

    fn stable_dt(&self, p: &SphParams, cfl_dt: f32) -> f32 {
        let df = &p.divergence_free;
        let mut dt = cfl_dt * (df.cfl / p.cfl);
        // Explicit viscosity is stable while Δt λ_max ≤ 2; Gershgorin bounds
        // λ_max by twice the row sum of the operator on the rest lattice.
        if df.viscosity > 0.0 {
            dt = dt.min(1.0 / self.visc_rate.max(1e-12));
        }
        // The solve predicts densities to first order in Δt: gravity's share
        // of a substep's displacement, `g Δt²`, stays below `GRAVITY_SHIFT` × s.
        let g = p.gravity.length();
        if g > 0.0 {
            dt = dt.min((GRAVITY_SHIFT * p.particle_spacing / g).sqrt());
        }
        dt.min(self.solve_dt)
    }

    fn density_scale(&self, _p: &SphParams) -> Option<f32> {
        None
    }

    fn memory_bytes(&self) -> usize {
        self.pairs.memory_bytes()
            + self.krylov.memory_bytes()
            + (self.bgrad.capacity() + self.vel.capacity() + self.saved.capacity()) * 8
            + (self.inv_diag.capacity()
                + self.flux.capacity()
                + self.k.capacity()
                + self.kdiv.capacity()
                + self.pdens.capacity()
                + self.kdiv_total.capacity()
                + self.wall_rho.capacity())
                * 4
    }

    fn forget(&mut self) {
        self.kdiv.clear();
        self.pdens.clear();
    }

    fn substep(&mut self, f: &mut Fluid<'_>, dt: f32, may_reject: bool, speed_cap: f32) -> bool {
        f.sort();
        // The divergence multipliers follow their particles through the sort.
        let n = f.particles.len();
        for v in [&mut self.kdiv, &mut self.pdens] {
            if v.len() == f.grid.order_len() {
                f.grid.permute(v, f.sf);
            } else {
                v.clear();
            }
            v.resize(n, 0.0);
        }
        for v in [
            &mut self.inv_diag,
            &mut self.flux,
            &mut self.wall_rho,
            &mut self.k,
        ] {
            v.resize(n, 0.0);
        }
        self.kdiv_total.resize(n, 0.0);
        self.bgrad.resize(n, Vec2::ZERO);
        self.vel.resize(n, Vec2::ZERO);
        f.dens.resize(n, 0.0);
        f.nbrs.resize(n, 0);

        self.density(f);
        probe!(f, SphStage::Density);
        // The velocities before the solves, for a rejected substep.
        self.saved.clear();
        self.saved.extend_from_slice(&f.particles.vel);
        f.stats.divergence_iterations = self.divergence(f, dt);
        probe!(f, SphStage::Divergence);
        self.viscosity(f, dt);
        probe!(f, SphStage::Viscosity);
        let iters = self.pressure(f, dt);
        probe!(f, SphStage::Pressure);
        f.stats.pressure_iterations = iters;
        // The solve's densities are first order in Δt: the moved particles
        // are measured before anything moves, and a substep that would leave
        // more than `density_error_max` is redone at a shorter step (the
        // missed terms grow like Δt²).
        let err = self.moved_compression(f, dt);
        let fit = if err > 0.0 {
            0.9 / err.sqrt()
        } else {
            f32::INFINITY
        };
        if may_reject && err > 1.0 {
            self.solve_dt = dt * fit.clamp(0.25, 0.5);
            f.particles.vel.copy_from_slice(&self.saved);
            return false;
        }
        self.solve_dt = dt * fit.min(1.25);
        if self.solve_dt > 1.0 {
            self.solve_dt = f32::INFINITY;
        }
        self.integrate(f, dt, speed_cap);
        probe!(f, SphStage::Integrate);
        f.walls(dt);
        true
    }
}

impl DivergenceFree {
    /// `density`: densities, the pair list with its gradients, the Jacobi
    /// diagonal and the wall terms, in one neighbour pass.
    fn density(&mut self, f: &mut Fluid<'_>) {
        let p = f.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, f.mass);
        let h2 = h * h;
        let pk = PairKernel::new(h);
        let w0 = pk.w(0.0);
        let cap = self.pair_cap;
        let (grid, b, table) = (&*f.grid, f.boundaries, &self.wall_volume);
        let pos = &f.particles.pos;
        let ids = &f.particles.id;
        let n = pos.len();
        let (nbrs, dens) = (&mut *f.nbrs, &mut *f.dens);
        let (inv_diag, bgrad, flux) = (&mut self.inv_diag, &mut self.bgrad, &mut self.flux);
        let wall_rho = &mut self.wall_rho;
        let pairs = &mut self.pairs;
        pairs.range.resize(n, (0, 0));
        pairs
            .blocks
            .resize_with(n.div_ceil(BLOCK), PairBlock::default);
        f.timers.time(SphStage::Density, || {
            dens.par_chunks_mut(BLOCK)
                .zip(inv_diag.par_chunks_mut(BLOCK))
                .zip(bgrad.par_chunks_mut(BLOCK))
                .zip(flux.par_chunks_mut(BLOCK))
                .zip(nbrs.par_chunks_mut(BLOCK))
                .zip(wall_rho.par_chunks_mut(BLOCK))
                .zip(pairs.range.par_chunks_mut(BLOCK))
                .zip(pairs.blocks.par_iter_mut())
                .enumerate()
                .for_each(|(blk, (((((((od, oi), ob), of), on), ow), orng), pb))| {
                    pb.j.clear();
                    pb.g.clear();
                    for (l, i) in (blk * BLOCK..((blk + 1) * BLOCK).min(n)).enumerate() {
                        let lo = pb.j.len();
                        let hi = lo + cap;
                        let mut sum = w0;
                        let mut gi = Vec2::ZERO;
                        let mut s2 = 0.0f32;
                        grid.for_each_neighbour(pos, i, h2, |j, d, r2| {
                            let r = r2.sqrt();
                            sum += pk.w(r);
                            if pb.j.len() < hi {
                                let g = pk.grad(d, r2, r, (ids[i], ids[j])) * m;
                                pb.j.push(j as u32);
                                pb.g.push(g);
                                gi += g;
                                s2 += g.length_squared();
                            }
                        });
                        let (vb, gb, wall_flux, _) = b.wall_volume(pos[i], table, h, Vec2::ZERO);
                        let bg = gb * rho0;
                        // The change of `Dρ_i/Dt` a unit `k_i` makes: its own move
                        // (with the mirrored wall) and its neighbours'.
                        let diag = (gi + bg * MIRROR).length_squared() + s2;
                        od[l] = m * sum + rho0 * vb;
                        ow[l] = rho0 * vb;
                        oi[l] = if diag > 1e-20 { 1.0 / diag } else { 0.0 };
                        ob[l] = bg;
                        of[l] = rho0 * wall_flux;
                        on[l] = (pb.j.len() - lo) as u16;
                        orng[l] = (lo as u32, pb.j.len() as u32);
                    }
                });
        });
        density_stats(&mut *f.stats, &*f.nbrs, &*f.dens, rho0);
    }

    /// `divergence`: Jacobi iterations that remove the compressing part of
    /// `Dρ/Dt` from the velocities; returns the iterations done.
    fn divergence(&mut self, f: &mut Fluid<'_>, dt: f32) -> u32 {
        let p = f.params;
        let df = p.divergence_free;
        let rho0 = p.density;
        let min_nb = self.min_neighbours;
        let nbrs = &*f.nbrs;
        let solve = Solve {
            pairs: &self.pairs,
            bgrad: &self.bgrad,
            flux: &self.flux,
        };
        let (kdiv, k, inv_diag) = (&mut self.kdiv, &mut self.k, &self.inv_diag);
        let total = &mut self.kdiv_total;
        let (vel, scratch) = (&mut f.particles.vel, &mut self.vel);
        let n = vel.len();
        let mut iters = 0;
        f.timers.time(SphStage::Divergence, || {
            // The warm start: the last substep's correction, applied once and
            // then forgotten (kept, it would add up substep after substep: the
            // iterations only push, so a multiplier could never shrink).
            if df.warm_start > 0.0 {
                kdiv.iter_mut().for_each(|x| *x *= df.warm_start);
                solve.apply(vel, scratch, kdiv);
                total.copy_from_slice(kdiv);
            } else {
                total.fill(0.0);
            }
            kdiv.fill(0.0);
            // The error is a density change per substep, as the density solve's.
            let scale = dt / rho0;
            loop {
                let v = &*vel;
                par::gather(k, |i| {
                    if nbrs[i] < min_nb {
                        return f32::NEG_INFINITY;
                    }
                    solve.rate(v, i)
                });
                let kk = &*k;
                let err = par::sum(n, |i| kk[i].max(0.0) as f64) as f32 * scale / n.max(1) as f32;
                if (err <= df.divergence_error && iters >= 1) || iters >= df.max_iterations {
                    break;
                }
                iters += 1;
                // Compression only (a free particle is not pulled back).
                par::for_each2(k, kdiv, |i, ki, acc| {
                    *ki = (*ki * inv_diag[i]).max(0.0);
                    *acc += *ki;
                });
                solve.apply(vel, scratch, k);
            }
            let kd = &*kdiv;
            total
                .par_iter_mut()
                .enumerate()
                .with_min_len(par::MIN_LEN)
                .for_each(|(i, t)| *t += kd[i]);
        });
        iters
    }

    /// `viscosity`: gravity, laminar viscosity (Morris et al. 1997, as IISPH)
    /// and, at walls under pressure, their hydrostatic share `−M g (ρ₀/ρ)²`.
    fn viscosity(&mut self, f: &mut Fluid<'_>, dt: f32) {
        let p = f.params;
        let (h, rho0, g) = (p.smoothing_radius, p.density, p.gravity);
        let nu = p.divergence_free.viscosity;
        let eps = viscosity_eps(h);
        let (b, table) = (f.boundaries, &self.wall_volume);
        let walls = b.has_walls();
        let pairs = &self.pairs;
        let (pos, dens, press) = (&f.particles.pos, &*f.dens, &*f.press);
        let vel = &mut f.particles.vel;
        let out = &mut self.vel;
        f.timers.time(SphStage::Viscosity, || {
            let v = &*vel;
            par::gather(out, |i| {
                let vi = v[i];
                let mut a = g;
                if nu > 0.0 {
                    let xi = pos[i];
                    let mut s = Vec2::ZERO;
                    let (pj, pg) = pairs.of(i);
                    for (&j, &gw) in pj.iter().zip(pg) {
                        let j = j as usize;
                        let d = xi - pos[j];
                        s += gw * ((vi - v[j]).dot(d) / ((d.length_squared() + eps) * dens[j]));
                    }
                    a += s * (8.0 * nu);
                }
                if walls && press[i] > 0.0 {
                    let (_, _, _, mg) = b.wall_volume(pos[i], table, h, g);
                    let r = rho0 / dens[i];
                    a -= mg * (r * r);
                }
                vi + a * dt
            });
        });
        std::mem::swap(vel, out);
    }

    /// `pressure`: the constant-density solve, `A K = ρ* − ρ₀` on the active
    /// set (particles compressed or under pressure) by GMRES preconditioned
    /// with the DFSPH factors `1/(Δt D_i)`, from the last substep's pressure,
    /// then projected onto `K ≥ 0`; particles the projection frees leave the
    /// set, particles left compressed join it, and the set is solved again
    /// until the predicted compression meets both the mean and the max target
    /// or `max_iterations` operator applications are spent. Returns them.
    fn pressure(&mut self, f: &mut Fluid<'_>, dt: f32) -> u32 {
        let p = f.params;
        let df = p.divergence_free;
        let rho0 = p.density;
        let solve = Solve {
            pairs: &self.pairs,
            bgrad: &self.bgrad,
            flux: &self.flux,
        };
        let (inv_diag, kdiv, pdens) = (&self.inv_diag, &self.kdiv_total, &mut self.pdens);
        let kr = &mut self.krylov;
        let (vel, dv) = (&mut f.particles.vel, &mut self.vel);
        let (dens, press) = (&*f.dens, &mut *f.press);
        let n = vel.len();
        for v in [&mut kr.x, &mut kr.b, &mut kr.minv, &mut kr.y] {
            v.resize(n, 0.0);
        }
        kr.k.resize(n, 0.0);
        kr.active.resize(n, false);
        kr.next.resize(n, false);
        let mut apps = 0u32;
        f.timers.time(SphStage::Pressure, || {
            // Compression of the unprojected velocities: ρ*_i − ρ₀.
            {
                let v = &*vel;
                par::gather(&mut kr.b, |i| {
                    (dens[i] + dt * solve.rate(v, i) - rho0) as f64
                });
            }
            let b0 = &kr.b;
            let pd = &*pdens;
            par::gather(&mut kr.active, |i| b0[i] > 0.0 || pd[i] > 0.0);
            // The warm start: the kept pressure as this substep's multiplier, `p Δt / ρ²`.
            let w = (df.warm_start * dt) as f64;
            par::gather(&mut kr.x, |i| w * (pd[i] / (dens[i] * dens[i])) as f64);
            // Kept buffers, no allocation: `rhs` takes the compression, `b` the old `rhs`.
            std::mem::swap(&mut kr.b, &mut kr.rhs);
            kr.b.resize(n, 0.0);
            let rhs = &kr.rhs;
            let mut budget = df.max_iterations;
            for _ in 0..PASSES {
                let active = &kr.active;
                par::gather(&mut kr.minv, |i| {
                    if active[i] {
                        (inv_diag[i] / dt) as f64
                    } else {
                        0.0
                    }
                });
                par::gather(&mut kr.b, |i| if active[i] { rhs[i] } else { 0.0 });
                let x = &mut kr.x;
                x.par_iter_mut()
                    .zip(active.par_iter())
                    .with_min_len(par::MIN_LEN)
                    .for_each(|(x, &a)| {
                        if !a {
                            *x = 0.0;
                        }
                    });
                let na = par::count(n, |i| active[i]).max(1) as f64;
                // The mean target in 2-norm form (mean |r| ≤ ‖r‖₂/√n).
                let stop = 0.5 * df.density_error as f64 * rho0 as f64 * na.sqrt();
                let k = &mut kr.k;
                let rep = kr
                    .gmres
                    .solve(x, &kr.b, &kr.minv, RESTART, stop, budget, |x, out| {
                        solve.operator(x, out, Some(active), k, dv, dt)
                    });
                apps += rep.applications;
                budget = budget.saturating_sub(rep.applications).max(1);
                kr.x.par_iter_mut()
                    .with_min_len(par::MIN_LEN)
                    .for_each(|v| *v = v.max(0.0));
                // What the projected multipliers leave, in every row.
                solve.operator(&kr.x, &mut kr.y, None, &mut kr.k, dv, dt);
                apps += 1;
                let (x, y, act) = (&kr.x, &kr.y, &kr.active);
                let left = |i: usize| ((rhs[i] - y[i]) / rho0 as f64).max(0.0) as f32;
                let mean = (par::sum(n, |i| left(i) as f64) / n.max(1) as f64) as f32;
                let max = par::max(n, left);
                let tol = 1e-6 * rho0 as f64;
                par::gather(&mut kr.next, |i| {
                    if act[i] {
                        x[i] > 0.0
                    } else {
                        rhs[i] - y[i] > tol
                    }
                });
                let (next, act) = (&kr.next, &kr.active);
                let changed = par::count(n, |i| next[i] != act[i]);
                std::mem::swap(&mut kr.active, &mut kr.next);
                let met = mean <= df.density_error && max <= df.density_error_max;
                if (met && changed == 0) || apps >= df.max_iterations {
                    break;
                }
            }
            // The velocity change of the projected multipliers (the operator
            // left it in `dv`), and the multipliers as pressures (Pa).
            let x = &kr.x;
            par::gather(&mut kr.k, |i| x[i] as f32);
            solve.apply(vel, dv, &kr.k);
            // The pressure of the substep: both solves' multipliers.
            let c = 1.0 / dt;
            let k = &kr.k;
            par::gather(pdens, |i| k[i] * dens[i] * dens[i] * c);
            par::gather(press, |i| (k[i] + kdiv[i]) * dens[i] * dens[i] * c);
        });
        apps
    }

    /// Largest compression `ρ'_i/ρ₀ − 1` after moving every particle by
    /// `v Δt` (the fluid sum over the substep's pairs at the moved positions,
    /// the walls to first order), as a fraction of what particle `i` may
    /// reach: `density_error_max`, its compression at the substep's start,
    /// or [`NEIGHBOUR_SHARE`] of its most compressed neighbour's, whichever
    /// is highest. A particle emitted into the water starts compressed and
    /// pushes its neighbours together as it spreads; no shorter step removes
    /// either, and measuring them against the target drove emitter scenes
    /// and particles spawned into a column to the substep cap.
    fn moved_compression(&mut self, f: &mut Fluid<'_>, dt: f32) -> f32 {
        let p = f.params;
        let (h, rho0, m) = (p.smoothing_radius, p.density, f.mass);
        let target = p.divergence_free.density_error_max;
        let dens = &*f.dens;
        let pk = PairKernel::new(h);
        let w0 = pk.w(0.0);
        let (pos, vel) = (&f.particles.pos, &f.particles.vel);
        let moved = &mut *f.prev;
        par::gather(moved, |i| pos[i] + vel[i] * dt);
        let moved = &*moved;
        let (pairs, bgrad, flux, wall_rho) = (&self.pairs, &self.bgrad, &self.flux, &self.wall_rho);
        let h2 = h * h;
        f.timers.time(SphStage::Pressure, || {
            par::max(pos.len(), |i| {
                let xi = moved[i];
                let (pj, _) = pairs.of(i);
                let mut sum = w0;
                let mut near = 0.0f32;
                for &j in pj {
                    let r2 = xi.distance_squared(moved[j as usize]);
                    if r2 < h2 {
                        sum += pk.w(r2.sqrt());
                    }
                    near = near.max(dens[j as usize]);
                }
                let wall = wall_rho[i] + dt * (bgrad[i].dot(vel[i]) - flux[i]);
                let own = dens[i] / rho0 - 1.0;
                let spread = NEIGHBOUR_SHARE * (near / rho0 - 1.0);
                let allowed = target.max(own).max(spread);
                ((m * sum + wall) / rho0 - 1.0) / allowed
            })
        })
    }

    /// `integrate`: positions from the solved velocities (capped where
    /// `max_substeps` binds).
    fn integrate(&mut self, f: &mut Fluid<'_>, dt: f32, speed_cap: f32) {
        let parts = &mut *f.particles;
        let prev = &mut *f.prev;
        f.timers.time(SphStage::Integrate, || {
            prev.copy_from_slice(&parts.pos);
            par::for_each2(&mut parts.pos, &mut parts.vel, |_, x, v| {
                if speed_cap.is_finite() {
                    *v = v.clamp_length_max(speed_cap);
                }
                *x += *v * dt;
            });
        });
    }
}

/// What both solves read: the pair list and the wall terms.
struct Solve<'a> {
    pairs: &'a PairList,
    bgrad: &'a [Vec2],
    flux: &'a [f32],
}

impl Solve<'_> {
    /// `Dρ_i/Dt = Σ_j (v_i − v_j)·m∇W_ij + ρ₀ ∇V_b·v_i − flux_i` (kg/m³/s).
    #[inline]
    fn rate(&self, v: &[Vec2], i: usize) -> f32 {
        let vi = v[i];
        let (pj, pg) = self.pairs.of(i);
        let mut s = 0.0f32;
        for (&j, &g) in pj.iter().zip(pg) {
            s += (vi - v[j as usize]).dot(g);
        }
        s + (self.bgrad[i].dot(vi) - self.flux[i]) * MIRROR
    }

    /// `y = A x`: the density decrease `−Δt Dρ/Dt` that the velocity change
    /// of the multipliers `x` makes, in the rows where `rows` holds (0
    /// elsewhere). `k` and `dv` are work buffers (`dv` keeps the velocity change).
    fn operator(
        &self,
        x: &[f64],
        y: &mut [f64],
        rows: Option<&[bool]>,
        k: &mut [f32],
        dv: &mut [Vec2],
        dt: f32,
    ) {
        par::gather(k, |i| x[i] as f32);
        let k = &*k;
        par::gather(dv, |i| self.push(k, i));
        let dv = &*dv;
        par::gather(y, |i| {
            if rows.is_some_and(|r| !r[i]) {
                return 0.0;
            }
            -(dt * (self.rate(dv, i) + self.flux[i] * MIRROR)) as f64
        });
    }

    /// `−Σ_j (k_i + k_j) m∇W_ij − 2 k_i ρ₀∇V_b`: the velocity change of the multipliers.
    #[inline]
    fn push(&self, k: &[f32], i: usize) -> Vec2 {
        let ki = k[i];
        let (pj, pg) = self.pairs.of(i);
        let mut dv = Vec2::ZERO;
        for (&j, &g) in pj.iter().zip(pg) {
            dv += g * (ki + k[j as usize]);
        }
        -dv - self.bgrad[i] * (MIRROR * ki)
    }

    /// `v_i ← v_i − Σ_j (k_i + k_j) m∇W_ij − 2 k_i ρ₀∇V_b`, through `scratch`.
    fn apply(&self, vel: &mut Vec<Vec2>, scratch: &mut Vec<Vec2>, k: &[f32]) {
        let v = &*vel;
        par::gather(scratch, |i| v[i] + self.push(k, i));
        std::mem::swap(vel, scratch);
    }
}
