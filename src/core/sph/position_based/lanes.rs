//! The position-based solver's neighbour passes, eight candidates at a
//! time (structs of arrays, one accumulator per lane, summed in a fixed
//! order: bit-identical for any thread count).
//!
//! Two drivers feed a pass chunk by chunk: [`gather_list`] over the
//! substep's [`NeighbourList`] (the `density` and `pressure` iterations:
//! only the pairs within `h`, their positions and values gathered by index),
//! and [`gather`] over the sorted candidate rows of the grid (XSPH, once per
//! substep, from lane copies). A candidate beyond `h`, a masked lane and the
//! particle itself contribute no gradient; coincident pairs (`r² ≤ ε²`) get
//! their deterministic direction from the caller.

use crate::core::grid::NeighbourGrid;
use crate::core::lanes::{L, chunk, lane_offsets, live, select};
use crate::core::neighbour_list::NeighbourList;
use glam::Vec2;

/// Per-pass constants.
#[derive(Clone, Copy)]
pub(super) struct Consts {
    pub(super) inv_h: f32,
    pub(super) h2: f32,
    /// The kernel's normalisation `40 / (7π h²)`.
    pub(super) sigma: f32,
    /// `m / ρ₀`.
    pub(super) vol: f32,
    pub(super) eps2: f32,
    /// Offset given to masked lanes: beyond `h`.
    pub(super) far: f32,
    /// Tensile correction: `k_corr / W(Δq)⁴` folded into `s_corr = −k W⁴`.
    pub(super) k_corr: f32,
    pub(super) inv_wdq: f32,
}

/// The pair geometry of one chunk (see [`geometry`]).
type Geometry = [[f32; L]; 6];

/// A neighbour pass: lane accumulators fed one chunk of candidates at a
/// time, with their geometry, their two value lanes and the live-lane mask.
pub(super) trait Pass {
    /// Whether the pass reads the value lanes (the list driver gathers them
    /// only then).
    const VALUES: bool;
    fn chunk(&mut self, g: &Geometry, v: [&[f32; L]; 2], m: &[u32; L], c: &Consts);
}

/// Runs `body` in an AVX2 build when the CPU has it (the results are the
/// same: no FMA contraction either way).
macro_rules! wide {
    ($body:ident($($arg:expr),*)) => {{
        #[cfg(target_arch = "x86_64")]
        if crate::core::par::avx2() {
            // SAFETY: the CPU supports AVX2 (checked at run time).
            return unsafe { wide($($arg),*) };
        }
        $body($($arg),*)
    }};
}

/// Runs `pass` over all candidates of the particle at `xi`, from the grid's
/// rows and the lane copies (`lanes`: x, y and the two values).
pub(super) fn gather<P: Pass>(
    grid: &NeighbourGrid,
    lanes: &[Vec<f32>; 4],
    xi: Vec2,
    c: &Consts,
    pass: P,
) -> P {
    #[inline(always)]
    fn body<P: Pass>(g: &NeighbourGrid, l: &[Vec<f32>; 4], xi: Vec2, c: &Consts, mut p: P) -> P {
        let [lx, ly, v0, v1] = l;
        for rg in g.near_ranges(xi) {
            for base in rg.clone().step_by(L) {
                let (ox, oy) = lane_offsets(lx, ly, base, rg.end, xi, c.far);
                let geo = geometry(ox, oy, c);
                p.chunk(
                    &geo,
                    [chunk(v0, base), chunk(v1, base)],
                    live(base, rg.end),
                    c,
                );
            }
        }
        p
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn wide<P: Pass>(g: &NeighbourGrid, l: &[Vec<f32>; 4], xi: Vec2, c: &Consts, p: P) -> P {
        body(g, l, xi, c, p)
    }
    wide!(body(grid, lanes, xi, c, pass))
}

/// What the list driver reads: the substep's lists, the positions they were
/// built from and the two value arrays (empty when the pass reads none).
#[derive(Clone, Copy)]
pub(super) struct Listed<'a> {
    pub(super) list: &'a NeighbourList,
    pub(super) pos: &'a [Vec2],
    pub(super) v: [&'a [f32]; 2],
}

/// Runs `pass` over particle `i`'s list, gathering the listed particles'
/// positions and, when the pass reads them, their two values.
pub(super) fn gather_list<P: Pass>(r: Listed<'_>, i: usize, c: &Consts, pass: P) -> P {
    #[inline(always)]
    fn body<P: Pass>(r: Listed<'_>, i: usize, c: &Consts, mut p: P) -> P {
        let Listed {
            list,
            pos,
            v: [v0, v1],
        } = r;
        let (buf, a, b) = list.of(i);
        // Every listed index is below the particle count of the build.
        let n = list.particles();
        assert!(pos.len() >= n && (!P::VALUES || v0.len().min(v1.len()) >= n));
        let xi = pos[i];
        for base in (a..b).step_by(L) {
            let idx: &[u32; L] = buf[base..base + L].try_into().expect("padded list");
            let m = live(base, b);
            let (mut ox, mut oy) = ([0.0; L], [0.0; L]);
            let (mut w0, mut w1) = ([0.0; L], [0.0; L]);
            for k in 0..L {
                let j = idx[k] as usize;
                // SAFETY: `j < n` (asserted above against the slices).
                let x = unsafe { *pos.get_unchecked(j) };
                ox[k] = select(m[k], x.x - xi.x, c.far);
                oy[k] = select(m[k], x.y - xi.y, 0.0);
                if P::VALUES {
                    // SAFETY: as above.
                    unsafe {
                        w0[k] = *v0.get_unchecked(j);
                        w1[k] = *v1.get_unchecked(j);
                    }
                }
            }
            let geo = geometry(ox, oy, c);
            p.chunk(&geo, [&w0, &w1], m, c);
        }
        p
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn wide<P: Pass>(r: Listed<'_>, i: usize, c: &Consts, p: P) -> P {
        body(r, i, c, p)
    }
    wide!(body(r, i, c, pass))
}

/// The pair geometry of one chunk from the offsets `x_j − x_i`: `x_i − x_j`,
/// `W`, and the gradient factor `V W'(r)/r` with the slope floored at its
/// steepest (zero beyond `h`, for masked lanes, the particle itself and
/// coincident pairs); `inside` and `coincident` as 1/0.
#[inline(always)]
fn geometry(ox: [f32; L], oy: [f32; L], c: &Consts) -> Geometry {
    let mut out = [[0.0f32; L]; 6];
    for k in 0..L {
        let (dx, dy) = (-ox[k], -oy[k]);
        let r2 = dx * dx + dy * dy;
        let r = r2.sqrt();
        let inside = r2 < c.h2;
        let coinc = r2 <= c.eps2;
        let q = r * c.inv_h;
        let a = 1.0 - q;
        let w = if q <= 0.5 {
            6.0 * (q * q * q - q * q) + 1.0
        } else {
            2.0 * a * a * a
        };
        let qs = q.max(1.0 / 3.0);
        let s = 1.0 - qs;
        let dw = if qs <= 0.5 {
            6.0 * (3.0 * qs * qs - 2.0 * qs)
        } else {
            -6.0 * s * s
        };
        let inv_r = if coinc { 0.0 } else { 1.0 / r };
        let f = c.vol * c.sigma * c.inv_h * dw * inv_r;
        out[0][k] = dx;
        out[1][k] = dy;
        out[2][k] = if inside { c.sigma * w } else { 0.0 };
        out[3][k] = if inside { f } else { 0.0 };
        out[4][k] = if inside { 1.0 } else { 0.0 };
        out[5][k] = if coinc { 1.0 } else { 0.0 };
    }
    out
}

/// `density`: `Σ W`, `Σ V∇W`, `Σ |V∇W|²`, neighbours and coincident pairs.
#[derive(Default)]
pub(super) struct Density {
    w: [f32; L],
    gx: [f32; L],
    gy: [f32; L],
    s2: [f32; L],
    count: [f32; L],
    coinc: [f32; L],
}

impl Pass for Density {
    const VALUES: bool = false;

    #[inline(always)]
    fn chunk(&mut self, g: &Geometry, _: [&[f32; L]; 2], _: &[u32; L], _: &Consts) {
        let [dx, dy, w, f, inside, coinc] = g;
        for k in 0..L {
            let (gx, gy) = (dx[k] * f[k], dy[k] * f[k]);
            self.w[k] += w[k];
            self.gx[k] += gx;
            self.gy[k] += gy;
            self.s2[k] += gx * gx + gy * gy;
            self.count[k] += inside[k];
            self.coinc[k] += coinc[k];
        }
    }
}

impl Density {
    /// `(Σ W, Σ V∇W, Σ |V∇W|², neighbours, coincident pairs)`, the self
    /// pair included in the kernel sum, the counts and the coincident pairs.
    pub(super) fn sum(&self) -> (f32, Vec2, f32, u32, u32) {
        let s = |a: &[f32; L]| a.iter().fold(0.0f32, |t, &x| t + x);
        (
            s(&self.w),
            Vec2::new(s(&self.gx), s(&self.gy)),
            s(&self.s2),
            s(&self.count) as u32,
            s(&self.coinc) as u32,
        )
    }
}

/// `pressure`: `Σ V∇W (Δλ_i + Δλ_j + s_corr)` and, with `LAST`,
/// `Σ V∇W (λ_i + λ_j)`. Values: Δλ, λ.
pub(super) struct Pressure<const TENSILE: bool, const LAST: bool> {
    dli: f32,
    li: f32,
    dx: [f32; L],
    dy: [f32; L],
    ax: [f32; L],
    ay: [f32; L],
}

impl<const TENSILE: bool, const LAST: bool> Pressure<TENSILE, LAST> {
    pub(super) fn new(dli: f32, li: f32) -> Self {
        Self {
            dli,
            li,
            dx: [0.0; L],
            dy: [0.0; L],
            ax: [0.0; L],
            ay: [0.0; L],
        }
    }

    /// `(Δx, a)`: the position correction and the multipliers' push.
    pub(super) fn sum(&self) -> (Vec2, Vec2) {
        let s = |a: &[f32; L]| a.iter().fold(0.0f32, |t, &x| t + x);
        (
            Vec2::new(s(&self.dx), s(&self.dy)),
            Vec2::new(s(&self.ax), s(&self.ay)),
        )
    }
}

impl<const TENSILE: bool, const LAST: bool> Pass for Pressure<TENSILE, LAST> {
    const VALUES: bool = true;

    #[inline(always)]
    fn chunk(&mut self, g: &Geometry, [dls, ls]: [&[f32; L]; 2], m: &[u32; L], c: &Consts) {
        let [dx, dy, w, f, _, _] = g;
        for k in 0..L {
            let dlj = select(m[k], dls[k], 0.0);
            let corr = if TENSILE {
                let q = w[k] * c.inv_wdq;
                let q2 = q * q;
                -c.k_corr * q2 * q2
            } else {
                0.0
            };
            let s = f[k] * (self.dli + dlj + corr);
            self.dx[k] += dx[k] * s;
            self.dy[k] += dy[k] * s;
            if LAST {
                let lj = select(m[k], ls[k], 0.0);
                let t = f[k] * (self.li + lj);
                self.ax[k] += dx[k] * t;
                self.ay[k] += dy[k] * t;
            }
        }
    }
}

/// XSPH: `Σ V W (v_j − v_i)`. Values: vx, vy.
pub(super) struct Xsph {
    vi: Vec2,
    dx: [f32; L],
    dy: [f32; L],
}

impl Xsph {
    pub(super) fn new(vi: Vec2) -> Self {
        Self {
            vi,
            dx: [0.0; L],
            dy: [0.0; L],
        }
    }

    pub(super) fn sum(&self) -> Vec2 {
        let s = |a: &[f32; L]| a.iter().fold(0.0f32, |t, &x| t + x);
        Vec2::new(s(&self.dx), s(&self.dy))
    }
}

impl Pass for Xsph {
    const VALUES: bool = true;

    #[inline(always)]
    fn chunk(&mut self, g: &Geometry, [vx, vy]: [&[f32; L]; 2], m: &[u32; L], c: &Consts) {
        let w = &g[2];
        for k in 0..L {
            // The particle itself has v_j − v_i = 0.
            let ux = select(m[k], vx[k] - self.vi.x, 0.0);
            let uy = select(m[k], vy[k] - self.vi.y, 0.0);
            self.dx[k] += ux * (c.vol * w[k]);
            self.dy[k] += uy * (c.vol * w[k]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lanes::fill_lanes;
    use crate::core::lanes::testing::{rng, sorted_crowd};
    use crate::core::sph::model::PairKernel;

    /// The lane kernels, by the grid's rows and by the neighbour list,
    /// against the plain pair loop: kernel sums, gradients, counts, the
    /// correction and the push, for a crowd and for fewer particles than lanes.
    #[test]
    fn lane_kernels_match_pair_loop() {
        let mut rnd = rng(4242);
        for n in [5usize, 3000] {
            let h = 0.05;
            let (g, pos) = sorted_crowd(n, h, &mut rnd);
            let dl: Vec<f32> = (0..n).map(|_| -rnd() * 1e-6).collect();
            let lam: Vec<f32> = (0..n).map(|_| -rnd() * 1e-5).collect();
            let vel: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(rnd() - 0.5, rnd() - 0.5))
                .collect();
            let mut lanes: [Vec<f32>; 4] = Default::default();
            fill_lanes(&mut lanes, |i| [pos[i].x, pos[i].y, dl[i], lam[i]], n);
            let mut vlanes: [Vec<f32>; 4] = Default::default();
            fill_lanes(&mut vlanes, |i| [pos[i].x, pos[i].y, vel[i].x, vel[i].y], n);
            let pk = PairKernel::new(h);
            let c = Consts {
                inv_h: 1.0 / h,
                h2: h * h,
                sigma: 40.0 / (7.0 * std::f32::consts::PI * h * h),
                vol: 2.5e-4,
                eps2: 1e-12 * h * h,
                far: 2.0 * h,
                k_corr: 1e-3,
                inv_wdq: 1.0 / pk.w(0.2 * h),
            };
            let mut list = NeighbourList::default();
            list.build(&g, &pos, h * h);
            for (i, by_list) in (0..n).flat_map(|i| [(i, false), (i, true)]) {
                let xi = pos[i];
                let pr = Pressure::<true, true>::new(dl[i], lam[i]);
                let ((w, gi, s2, count, _), p) = if by_list {
                    let (list, pos) = (&list, &pos[..]);
                    let r = Listed {
                        list,
                        pos,
                        v: [&[], &[]],
                    };
                    let d = gather_list(r, i, &c, Density::default());
                    let r = Listed {
                        v: [&dl, &lam],
                        ..r
                    };
                    (d.sum(), gather_list(r, i, &c, pr))
                } else {
                    let d = gather(&g, &lanes, xi, &c, Density::default());
                    (d.sum(), gather(&g, &lanes, xi, &c, pr))
                };
                let (dx, a) = p.sum();
                let (mut e_w, mut e_g, mut e_s2, mut e_c) = (pk.w(0.0), Vec2::ZERO, 0.0f32, 1u32);
                let (mut e_dx, mut e_a, mut e_v) = (Vec2::ZERO, Vec2::ZERO, Vec2::ZERO);
                for j in (0..n).filter(|&j| j != i) {
                    let d = xi - pos[j];
                    let r2 = d.length_squared();
                    if r2 >= h * h {
                        continue;
                    }
                    let r = r2.sqrt();
                    let gw = pk.grad(d, r2, r, (0, 1)) * c.vol;
                    e_w += pk.w(r);
                    e_g += gw;
                    e_s2 += gw.length_squared();
                    e_c += 1;
                    let q = pk.w(r) * c.inv_wdq;
                    let corr = -c.k_corr * q.powi(4);
                    e_dx += gw * (dl[i] + dl[j] + corr);
                    e_a += gw * (lam[i] + lam[j]);
                    e_v += (vel[j] - vel[i]) * (c.vol * pk.w(r));
                }
                let close = |a: f32, b: f32, scale: f32| (a - b).abs() <= 1e-4 * (scale + b.abs());
                assert_eq!(count, e_c, "neighbours of {i}");
                assert!(close(w, e_w, 0.0), "ΣW {i}: {w} vs {e_w}");
                assert!(
                    (gi - e_g).length() <= 1e-4 * (1.0 + e_g.length()),
                    "Σ∇W {i}"
                );
                assert!(close(s2, e_s2, 1e-3), "Σ|∇W|² {i}");
                let sc = 1e-9 + e_dx.length();
                assert!((dx - e_dx).length() <= 1e-4 * sc, "Δx {i}: {dx} vs {e_dx}");
                let sa = 1e-8 + e_a.length();
                assert!((a - e_a).length() <= 1e-4 * sa, "a {i}: {a} vs {e_a}");
                let v = gather(&g, &vlanes, xi, &c, Xsph::new(vel[i])).sum();
                let sv = 1e-6 + e_v.length();
                assert!((v - e_v).length() <= 1e-4 * sv, "XSPH {i}: {v} vs {e_v}");
            }
        }
    }
}
