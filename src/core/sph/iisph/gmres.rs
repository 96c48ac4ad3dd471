//! IISPH's GMRES setting: the pressure equation on the active set (particles
//! compressed or under pressure), projected onto `p ≥ 0`.

use super::{Iisph, MIRROR, Operator, pressure_acceleration};
use crate::core::krylov::Gmres;
use crate::core::par;
use crate::core::sph::SphStage;
use crate::core::sph::model::Fluid;
use glam::Vec2;
use rayon::prelude::*;

/// GMRES restart length (basis vectors kept).
const RESTART: usize = 30;
/// GMRES active-set passes per substep (solve, project, re-solve on the new set).
const PASSES: usize = 3;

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
        acc, scratch, op.pos, op.dens, op.bgrad, op.list, op.kernel, op.m, op.rho0,
    );
    let acc = &*acc;
    par::gather(y, |i| {
        if rows.is_some_and(|r| !r[i]) {
            return 0.0;
        }
        op.divergence(acc, i, MIRROR) as f64
    });
}

impl Iisph {
    /// GMRES on the active set (particles compressed or under pressure), then a
    /// projection: particles solved to a negative pressure leave the set and
    /// hold `p = 0`, free particles left compressed join it, and the set is
    /// solved again (at most [`PASSES`] times). Leaves the pressure acceleration
    /// in `accp`; returns the operator applications.
    pub(super) fn gmres_solve(&mut self, f: &mut Fluid<'_>, dt: f32) -> u32 {
        let p = *f.params;
        let ip = p.incompressible;
        let rho0 = p.density;
        let n = f.particles.len();
        let op = Operator {
            pos: &f.particles.pos,
            dens: &*f.dens,
            bgrad: &self.bgrad,
            list: &self.list,
            kernel: &f.kernel,
            m: f.mass,
            rho0,
            dt2: dt * dt,
        };
        let src = &self.src;
        let aii = &self.aii;
        let press = &mut *f.press;
        let accp = &mut self.accp;
        let sf = &mut *f.sf;
        sf.resize(n, 0.0);
        let k = &mut self.krylov;
        for v in [&mut k.x, &mut k.b, &mut k.minv] {
            v.resize(n, 0.0);
        }
        k.active.resize(n, false);
        k.next.resize(n, false);
        let mut apps = 0u32;
        f.timers.time(SphStage::Pressure, || {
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
                accp, press, op.pos, op.dens, op.bgrad, op.list, op.kernel, op.m, rho0,
            );
        });
        apps
    }
}
