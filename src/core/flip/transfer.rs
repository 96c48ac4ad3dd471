//! Particle ↔ grid weights and staggered interpolation.
//!
//! Weights are separable: `w(x) = k(Δx/h) k(Δy/h)` with the hat or the
//! quadratic B-spline `k`. The gather (particle → face) and the interpolation
//! (face → particle) use the same `k`, so they are each other's transpose.

#[cfg(test)]
use super::params::TransferKernel;
use super::pressure::Real;
use glam::Vec2;

/// The transfer's state between substeps.
#[derive(Debug, Default)]
pub(super) struct TransferState {
    /// APIC's velocity gradients (rows for `u` and `v`), empty for PIC/FLIP.
    pub(super) cx: Vec<Vec2>,
    pub(super) cy: Vec<Vec2>,
    /// `g2p` left each particle's grid velocity (the advection's first stage)
    /// in the cell index's scratch.
    pub(super) k1_ready: bool,
    /// The largest squared particle speed `g2p` left (the advection's
    /// split rule reads it instead of a pass of its own).
    pub(super) g2p_speed2: f32,
    /// The bands' local sums (P2G, cell weights), kept between substeps.
    pub(super) bands: Vec<f32>,
    /// The cell weights' band scratch when P2G computes them.
    pub(super) weight_bands: Vec<f32>,
}

/// `⌊x⌋` exactly, without a libm call (no SSE4.1 `roundss` in the
/// baseline target): truncate, then step down for negative fractions.
/// (Adding an offset before truncating rounds values just below an integer
/// up to it, and would put a particle into the next cell.)
#[inline(always)]
pub(crate) fn floor_i(x: f32) -> isize {
    // Through i32: one instruction each way (usize conversions are not).
    let t = x as i32;
    (t - ((t as f32) > x) as i32) as isize
}

/// `min(⌊x⌋, hi)` for `x ≥ 0` (clamped to 0 below), through i32.
#[inline(always)]
pub(crate) fn cell_index(x: f32, hi: usize) -> usize {
    (x.max(0.0) as i32).min(hi as i32) as usize
}

/// First node and weights of the kernel at node coordinate `p` (no
/// clamping): the hat covers nodes `first, first + 1` (third weight 0), the
/// quadratic B-spline `first ..= first + 2`.
#[inline(always)]
pub(crate) fn taps<const QUAD: bool>(p: f32) -> (isize, [f32; 3]) {
    if QUAD {
        // Nearest node: ⌊p + ½⌋.
        let c = floor_i(p + 0.5);
        let s = p - c as f32;
        (
            c - 1,
            [
                0.5 * (0.5 - s) * (0.5 - s),
                0.75 - s * s,
                0.5 * (0.5 + s) * (0.5 + s),
            ],
        )
    } else {
        let i = floor_i(p);
        let f = p - i as f32;
        (i, [1.0 - f, f, 0.0])
    }
}

/// The nodes (indices into an axis of `n` nodes) and weights that
/// interpolate at grid coordinate `g` (in node units), with `dk/dg`.
/// Indices past the ends are clamped (those faces are solid walls).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stencil {
    pub idx: [usize; 3],
    pub w: [f32; 3],
    pub dw: [f32; 3],
}

impl Stencil {
    /// `QUAD` selects the quadratic B-spline (3 taps) over the hat (2 taps).
    #[inline(always)]
    pub fn new<const QUAD: bool>(g: f32, n: usize) -> Self {
        // Coordinates are ≥ −0.5 (particles stay in the box), so truncation
        // after `max(0)` is the floor (no libm call without SSE4.1).
        if QUAD {
            let c = cell_index(g + 0.5, n - 1);
            let s = g - c as f32;
            let lo = c.saturating_sub(1);
            let hi = (c + 1).min(n - 1);
            Self {
                idx: [lo, c, hi],
                w: [
                    0.5 * (0.5 - s) * (0.5 - s),
                    0.75 - s * s,
                    0.5 * (0.5 + s) * (0.5 + s),
                ],
                dw: [-(0.5 - s), -2.0 * s, 0.5 + s],
            }
        } else {
            let i0 = cell_index(g, n.saturating_sub(2));
            let f = (g - i0 as f32).clamp(0.0, 1.0);
            Self {
                idx: [i0, (i0 + 1).min(n - 1), i0],
                w: [1.0 - f, f, 0.0],
                dw: [-1.0, 1.0, 0.0],
            }
        }
    }
}

/// A staggered component: `nx × ny` values with node `(0, 0)` at `offset`
/// (in cells from the grid origin).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Staggered {
    pub nx: usize,
    pub ny: usize,
    pub offset: glam::Vec2,
}

impl Staggered {
    /// Interpolated value and its gradient (per cell).
    #[inline(always)]
    pub fn sample<const QUAD: bool>(&self, field: &[f64], g: glam::Vec2) -> (f32, glam::Vec2) {
        let p = g - self.offset;
        let sx = Stencil::new::<QUAD>(p.x, self.nx);
        let sy = Stencil::new::<QUAD>(p.y, self.ny);
        let mut val = 0.0;
        let mut grad = glam::Vec2::ZERO;
        let taps = if QUAD { 3 } else { 2 };
        for b in 0..taps {
            let row = sy.idx[b] * self.nx;
            for a in 0..taps {
                let f = field[row + sx.idx[a]] as f32;
                let w = sx.w[a] * sy.w[b];
                val += w * f;
                grad += glam::Vec2::new(sx.dw[a] * sy.w[b], sx.w[a] * sy.dw[b]) * f;
            }
        }
        (val, grad)
    }

    /// The hat kernel's cell `(i0, j0)` (its first node's index) and
    /// fractions: the bilinear stencil, with the clamps of [`Stencil::new`].
    #[inline(always)]
    pub fn bilinear(&self, g: glam::Vec2) -> (usize, f32, f32) {
        let p = g - self.offset;
        let i0 = cell_index(p.x, self.nx - 2);
        let j0 = cell_index(p.y, self.ny - 2);
        let fx = (p.x - i0 as i32 as f32).clamp(0.0, 1.0);
        let fy = (p.y - j0 as i32 as f32).clamp(0.0, 1.0);
        (j0 * self.nx + i0, fx, fy)
    }

    /// Bilinear value of `field` at the stencil `(c, fx, fy)` of
    /// [`Self::bilinear`] (one stencil serves every field on the lattice).
    #[inline(always)]
    pub fn lerp<F: Real>(&self, field: &[F], (c, fx, fy): (usize, f32, f32)) -> f32 {
        let (r0, r1) = (&field[c..c + 2], &field[c + self.nx..c + self.nx + 2]);
        let a = (1.0 - fx) * r0[0].to_f32() + fx * r0[1].to_f32();
        let b = (1.0 - fx) * r1[0].to_f32() + fx * r1[1].to_f32();
        (1.0 - fy) * a + fy * b
    }

    /// [`Self::lerp`] where a tap of the stencil is set in `mask`,
    /// `fallback` where none is.
    #[inline(always)]
    pub fn lerp_or(
        &self,
        field: &[f64],
        mask: &[u8],
        s @ (c, _, _): (usize, f32, f32),
        fallback: f32,
    ) -> f32 {
        let (m0, m1) = (&mask[c..c + 2], &mask[c + self.nx..c + self.nx + 2]);
        if (m0[0] | m0[1] | m1[0] | m1[1]) != 0 {
            self.lerp(field, s)
        } else {
            fallback
        }
    }

    /// Interpolated values of two fields on this lattice (one stencil).
    #[inline(always)]
    pub fn value2<const QUAD: bool, G: Real>(
        &self,
        f: &[f64],
        g_: &[G],
        g: glam::Vec2,
    ) -> (f32, f32) {
        if !QUAD {
            let s = self.bilinear(g);
            return (self.lerp(f, s), self.lerp(g_, s));
        }
        let p = g - self.offset;
        let sx = Stencil::new::<QUAD>(p.x, self.nx);
        let sy = Stencil::new::<QUAD>(p.y, self.ny);
        let taps = if QUAD { 3 } else { 2 };
        let (mut a, mut b) = (0.0, 0.0);
        for t in 0..taps {
            let row = sy.idx[t] * self.nx;
            let (mut ra, mut rb) = (0.0, 0.0);
            for q in 0..taps {
                ra += sx.w[q] * f[row + sx.idx[q]] as f32;
                rb += sx.w[q] * g_[row + sx.idx[q]].to_f32();
            }
            a += sy.w[t] * ra;
            b += sy.w[t] * rb;
        }
        (a, b)
    }

    /// Interpolated value only.
    #[inline(always)]
    pub fn value<const QUAD: bool, F: Real>(&self, field: &[F], g: glam::Vec2) -> f32 {
        if !QUAD {
            return self.lerp(field, self.bilinear(g));
        }
        let p = g - self.offset;
        let sx = Stencil::new::<QUAD>(p.x, self.nx);
        let sy = Stencil::new::<QUAD>(p.y, self.ny);
        let taps = if QUAD { 3 } else { 2 };
        let mut val = 0.0;
        for b in 0..taps {
            let row = sy.idx[b] * self.nx;
            let mut r = 0.0;
            for a in 0..taps {
                r += sx.w[a] * field[row + sx.idx[a]].to_f32();
            }
            val += sy.w[b] * r;
        }
        val
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_is_exact_next_to_integers() {
        for x in [62.999996f32, -0.5, -1e-7, 0.0, 3.0, -2.0, 1e6 - 0.0625] {
            assert_eq!(floor_i(x), x.floor() as isize, "{x}");
        }
    }

    #[test]
    fn stencils_are_partitions_of_unity_and_reproduce_linear_fields() {
        for kind in [TransferKernel::Linear, TransferKernel::Quadratic] {
            let s = Staggered {
                nx: 12,
                ny: 9,
                offset: glam::Vec2::new(0.0, 0.5),
            };
            // f = 2 + 0.5 x − 0.25 y in node units.
            let field: Vec<f64> = (0..s.nx * s.ny)
                .map(|k| {
                    let (i, j) = ((k % s.nx) as f32, (k / s.nx) as f32);
                    (2.0 + 0.5 * i - 0.25 * j) as f64
                })
                .collect();
            for g in [glam::Vec2::new(3.3, 4.1), glam::Vec2::new(5.5, 2.75)] {
                let (v, grad) = match kind {
                    TransferKernel::Linear => s.sample::<false>(&field, g),
                    TransferKernel::Quadratic => s.sample::<true>(&field, g),
                };
                let p = g - s.offset;
                let exact = 2.0 + 0.5 * p.x - 0.25 * p.y;
                assert!((v - exact).abs() < 1e-5, "{kind:?}: {v} vs {exact}");
                assert!(
                    (grad - glam::Vec2::new(0.5, -0.25)).length() < 1e-4,
                    "{grad}"
                );
                let (first, w) = match kind {
                    TransferKernel::Linear => taps::<false>(p.x),
                    TransferKernel::Quadratic => taps::<true>(p.x),
                };
                assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
                // The weights reproduce the position (first moment).
                let m: f32 = (0..3).map(|k| w[k] * (first + k as isize) as f32).sum();
                assert!((m - p.x).abs() < 1e-5, "{kind:?}: {m} vs {}", p.x);
            }
        }
    }
}
