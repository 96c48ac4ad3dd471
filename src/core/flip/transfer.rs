//! Particle ↔ grid weights and staggered interpolation.
//!
//! Weights are separable: `w(x) = k(Δx/h) k(Δy/h)` with the hat or the
//! quadratic B-spline `k`. The gather (particle → face) and the interpolation
//! (face → particle) use the same `k`, so they are each other's transpose.

use super::params::TransferKernel;

/// One-axis kernel `k(r)`, `r` in cells.
#[inline(always)]
pub(crate) fn kernel(kind: TransferKernel, r: f32) -> f32 {
    let a = r.abs();
    match kind {
        TransferKernel::Linear => (1.0 - a).max(0.0),
        TransferKernel::Quadratic => {
            if a < 0.5 {
                0.75 - a * a
            } else if a < 1.5 {
                let t = 1.5 - a;
                0.5 * t * t
            } else {
                0.0
            }
        }
    }
}

/// Support radius of `k` (cells).
#[inline]
pub(crate) fn support(kind: TransferKernel) -> f32 {
    match kind {
        TransferKernel::Linear => 1.0,
        TransferKernel::Quadratic => 1.5,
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
            let c = ((g + 0.5).max(0.0) as usize).min(n - 1);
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
            let i0 = (g.max(0.0) as usize).min(n.saturating_sub(2));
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

    /// Interpolated value only.
    #[inline(always)]
    pub fn value<const QUAD: bool>(&self, field: &[f64], g: glam::Vec2) -> f32 {
        let p = g - self.offset;
        let sx = Stencil::new::<QUAD>(p.x, self.nx);
        let sy = Stencil::new::<QUAD>(p.y, self.ny);
        let taps = if QUAD { 3 } else { 2 };
        let mut val = 0.0;
        for b in 0..taps {
            let row = sy.idx[b] * self.nx;
            let mut r = 0.0;
            for a in 0..taps {
                r += sx.w[a] * field[row + sx.idx[a]] as f32;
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
                let w: f32 = (-3..=3)
                    .map(|k| kernel(kind, p.x - (p.x.round() + k as f32)))
                    .sum();
                assert!((w - 1.0).abs() < 1e-6);
            }
        }
    }
}
