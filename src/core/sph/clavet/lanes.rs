//! Clavet's two neighbour passes, eight candidates at a time (structs of
//! arrays, one accumulator per lane, summed in a fixed order).

use crate::core::grid::NeighbourGrid;
use crate::core::lanes::{L, chunk, lane_offsets, live, select};
use glam::Vec2;
use std::ops::Range;

/// Per-pass constants of the lane kernels.
#[derive(Clone, Copy)]
pub(super) struct Consts {
    pub(super) inv_h: f32,
    /// Offset given to padding lanes: beyond `h`, so they contribute zero.
    pub(super) far: f32,
    pub(super) eps2: f32,
    /// `dt` in pass 1, `dt²` in pass 2.
    pub(super) dt: f32,
    pub(super) sigma: f32,
    pub(super) beta: f32,
}

/// Lane accumulators of the fused density + viscosity pass.
#[derive(Default)]
pub(super) struct Pass1 {
    rho: [f32; L],
    rho_n: [f32; L],
    count: [f32; L],
    coinc: [f32; L],
    ax: [f32; L],
    ay: [f32; L],
}

impl Pass1 {
    /// All candidates of particle `xi`.
    pub(super) fn gather(
        grid: &NeighbourGrid,
        lanes: &[Vec<f32>; 4],
        xi: Vec2,
        vi: Vec2,
        viscous: bool,
        c: &Consts,
    ) -> Self {
        #[inline(always)]
        fn body(
            g: &NeighbourGrid,
            lanes: &[Vec<f32>; 4],
            xi: Vec2,
            vi: Vec2,
            visc: bool,
            c: &Consts,
        ) -> Pass1 {
            let mut l = Pass1::default();
            for rg in g.near_ranges(xi) {
                if visc {
                    l.row::<true>(lanes, rg, xi, vi, c);
                } else {
                    l.row::<false>(lanes, rg, xi, vi, c);
                }
            }
            l
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn wide(
            g: &NeighbourGrid,
            lanes: &[Vec<f32>; 4],
            xi: Vec2,
            vi: Vec2,
            visc: bool,
            c: &Consts,
        ) -> Pass1 {
            body(g, lanes, xi, vi, visc, c)
        }
        #[cfg(target_arch = "x86_64")]
        if crate::core::par::avx2() {
            // SAFETY: the CPU supports AVX2 (checked at run time).
            return unsafe { wide(grid, lanes, xi, vi, viscous, c) };
        }
        body(grid, lanes, xi, vi, viscous, c)
    }

    /// One candidate row. `q = max(1 − r/h, 0)` zeroes pairs beyond `h`; the
    /// self pair (q = 1, no relative velocity) is removed by the caller.
    #[inline(always)]
    fn row<const VISC: bool>(
        &mut self,
        [lx, ly, lvx, lvy]: &[Vec<f32>; 4],
        rg: Range<usize>,
        xi: Vec2,
        vi: Vec2,
        c: &Consts,
    ) {
        for base in rg.clone().step_by(L) {
            let (dx, dy) = lane_offsets(lx, ly, base, rg.end, xi, c.far);
            let (mut ux, mut uy) = ([0.0; L], [0.0; L]);
            if VISC {
                let (vx, vy, m) = (chunk(lvx, base), chunk(lvy, base), live(base, rg.end));
                for k in 0..L {
                    ux[k] = select(m[k], vi.x - vx[k], 0.0);
                    uy[k] = select(m[k], vi.y - vy[k], 0.0);
                }
            }
            for k in 0..L {
                let r2 = dx[k] * dx[k] + dy[k] * dy[k];
                let r = r2.sqrt();
                let q = (1.0 - r * c.inv_h).max(0.0);
                let q2 = q * q;
                self.rho[k] += q2;
                self.rho_n[k] += q2 * q;
                self.count[k] += if q > 0.0 { 1.0 } else { 0.0 };
                self.coinc[k] += if r2 <= c.eps2 { 1.0 } else { 0.0 };
                if VISC {
                    let inv_r = if r2 > c.eps2 { 1.0 / r } else { 0.0 };
                    let (nx, ny) = (dx[k] * inv_r, dy[k] * inv_r);
                    // Approaching pairs only (u > 0): receding pairs give u = 0 and
                    // no impulse. Never more than stops the approach (Jacobi
                    // overshoot guard).
                    let u = (ux[k] * nx + uy[k] * ny).max(0.0);
                    let imp = 0.5 * (c.dt * q * (c.sigma * u + c.beta * u * u)).min(u);
                    self.ax[k] -= nx * imp;
                    self.ay[k] -= ny * imp;
                }
            }
        }
    }

    /// `(Δv, ρ, ρ_near, neighbours, coincident pairs)`, the self pair included.
    pub(super) fn sum(&self) -> (Vec2, f32, f32, u32, u32) {
        let s = |a: &[f32; L]| a.iter().fold(0.0f32, |t, &x| t + x);
        (
            Vec2::new(s(&self.ax), s(&self.ay)),
            s(&self.rho),
            s(&self.rho_n),
            s(&self.count) as u32,
            s(&self.coinc) as u32,
        )
    }
}

/// Lane accumulators of the relaxation pass.
#[derive(Default)]
pub(super) struct Pass2 {
    dx: [f32; L],
    dy: [f32; L],
    coinc: [f32; L],
}

impl Pass2 {
    /// All candidates of particle `xi`.
    pub(super) fn gather(
        grid: &NeighbourGrid,
        lanes: &[Vec<f32>; 4],
        xi: Vec2,
        pi: f32,
        pni: f32,
        c: &Consts,
    ) -> Self {
        #[inline(always)]
        fn body(
            g: &NeighbourGrid,
            lanes: &[Vec<f32>; 4],
            xi: Vec2,
            pi: f32,
            pni: f32,
            c: &Consts,
        ) -> Pass2 {
            let mut l = Pass2::default();
            for rg in g.near_ranges(xi) {
                l.row(lanes, rg, xi, pi, pni, c);
            }
            l
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn wide(
            g: &NeighbourGrid,
            lanes: &[Vec<f32>; 4],
            xi: Vec2,
            pi: f32,
            pni: f32,
            c: &Consts,
        ) -> Pass2 {
            body(g, lanes, xi, pi, pni, c)
        }
        #[cfg(target_arch = "x86_64")]
        if crate::core::par::avx2() {
            // SAFETY: the CPU supports AVX2 (checked at run time).
            return unsafe { wide(grid, lanes, xi, pi, pni, c) };
        }
        body(grid, lanes, xi, pi, pni, c)
    }

    /// One candidate row of `Δx_i −= dt² [½(P_i+P_j) q + ½(Pn_i+Pn_j) q²] r̂_ij`.
    #[inline(always)]
    fn row(
        &mut self,
        [lx, ly, lp, lpn]: &[Vec<f32>; 4],
        rg: Range<usize>,
        xi: Vec2,
        pi: f32,
        pni: f32,
        c: &Consts,
    ) {
        for base in rg.clone().step_by(L) {
            let (dx, dy) = lane_offsets(lx, ly, base, rg.end, xi, c.far);
            let (ps, pns, m) = (chunk(lp, base), chunk(lpn, base), live(base, rg.end));
            let (mut p, mut pn) = ([0.0; L], [0.0; L]);
            for k in 0..L {
                p[k] = select(m[k], ps[k], 0.0);
                pn[k] = select(m[k], pns[k], 0.0);
            }
            for k in 0..L {
                let r2 = dx[k] * dx[k] + dy[k] * dy[k];
                let r = r2.sqrt();
                let q = (1.0 - r * c.inv_h).max(0.0);
                self.coinc[k] += if r2 <= c.eps2 { 1.0 } else { 0.0 };
                let inv_r = if r2 > c.eps2 { 1.0 / r } else { 0.0 };
                let mag = 0.5 * (pi + p[k]) * q + 0.5 * (pni + pn[k]) * q * q;
                let w = inv_r * c.dt * mag;
                self.dx[k] -= dx[k] * w;
                self.dy[k] -= dy[k] * w;
            }
        }
    }

    /// `(Δx, coincident pairs)`, the self pair included.
    pub(super) fn sum(&self) -> (Vec2, u32) {
        let s = |a: &[f32; L]| a.iter().fold(0.0f32, |t, &x| t + x);
        (Vec2::new(s(&self.dx), s(&self.dy)), s(&self.coinc) as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lanes::fill_lanes;
    use crate::core::lanes::testing::{rng, sorted_crowd};

    /// The lane kernels against a plain pair loop: densities, neighbour counts,
    /// viscosity impulse and relaxation displacement, for a crowd and for fewer
    /// particles than lanes.
    #[test]
    fn lane_kernels_match_pair_loop() {
        let mut rnd = rng(777);
        for n in [5usize, 3000] {
            let h = 0.05;
            let (g, pos) = sorted_crowd(n, h, &mut rnd);
            let vel: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(rnd() - 0.5, rnd() - 0.5))
                .collect();
            let press: Vec<f32> = (0..n).map(|_| rnd() * 10.0 - 3.0).collect();
            let near: Vec<f32> = (0..n).map(|_| rnd() * 5.0).collect();
            let mut lanes1: [Vec<f32>; 4] = Default::default();
            fill_lanes(&mut lanes1, |i| [pos[i].x, pos[i].y, vel[i].x, vel[i].y], n);
            let mut lanes2: [Vec<f32>; 4] = Default::default();
            fill_lanes(&mut lanes2, |i| [pos[i].x, pos[i].y, press[i], near[i]], n);
            let c = Consts {
                inv_h: 1.0 / h,
                far: 2.0 * h,
                eps2: 1e-12 * h * h,
                dt: 1e-3,
                sigma: 2.0,
                beta: 0.5,
            };
            for i in 0..n {
                let (xi, vi) = (pos[i], vel[i]);
                let (acc, rho, rho_n, cnt, _) = Pass1::gather(&g, &lanes1, xi, vi, true, &c).sum();
                let (dx, _) = Pass2::gather(&g, &lanes2, xi, press[i], near[i], &c).sum();
                let (mut e_acc, mut e_rho, mut e_rn, mut e_c, mut e_dx) =
                    (Vec2::ZERO, 0.0f32, 0.0f32, 0u32, Vec2::ZERO);
                for j in (0..n).filter(|&j| j != i) {
                    let d = pos[j] - xi;
                    let r = d.length();
                    if r >= h {
                        continue;
                    }
                    let q = 1.0 - r / h;
                    let rh = d / r;
                    e_rho += q * q;
                    e_rn += q * q * q;
                    e_c += 1;
                    let u = (vi - vel[j]).dot(rh).max(0.0);
                    e_acc -= rh * (0.5 * (c.dt * q * (c.sigma * u + c.beta * u * u)).min(u));
                    let mag = 0.5 * (press[i] + press[j]) * q + 0.5 * (near[i] + near[j]) * q * q;
                    e_dx -= rh * (c.dt * mag);
                }
                assert_eq!(cnt - 1, e_c, "neighbours of {i}");
                assert!((rho - 1.0 - e_rho).abs() < 1e-4 * (1.0 + e_rho), "ρ {i}");
                assert!(
                    (rho_n - 1.0 - e_rn).abs() < 1e-4 * (1.0 + e_rn),
                    "ρ_near {i}"
                );
                assert!(
                    (acc - e_acc).length() < 1e-5 * (1.0 + e_acc.length()),
                    "Δv {i}"
                );
                assert!(
                    (dx - e_dx).length() < 1e-4 * (1e-3 + e_dx.length()),
                    "Δx {i}"
                );
            }
        }
    }
}
