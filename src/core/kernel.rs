//! SPH smoothing kernels in 2D.

use glam::Vec2;
use std::f32::consts::PI;

/// The cubic B-spline kernel (Monaghan 1992) with compact support radius `h`
/// (`W = 0` for `r ≥ h`), normalised so that `∫ W dA = 1` in 2D.
#[derive(Debug, Clone, Copy)]
pub struct CubicSpline {
    h: f32,
    inv_h: f32,
    sigma: f32,
}

impl CubicSpline {
    /// A kernel with support radius `h`.
    pub fn new(h: f32) -> Self {
        Self {
            h,
            inv_h: 1.0 / h,
            sigma: 40.0 / (7.0 * PI * h * h),
        }
    }

    /// Support radius.
    pub fn radius(&self) -> f32 {
        self.h
    }

    /// `W(r)`.
    #[inline]
    pub fn w(&self, r: f32) -> f32 {
        let q = r * self.inv_h;
        if q <= 0.5 {
            self.sigma * (6.0 * (q * q * q - q * q) + 1.0)
        } else if q < 1.0 {
            let a = 1.0 - q;
            self.sigma * 2.0 * a * a * a
        } else {
            0.0
        }
    }

    /// `dW/dr` (≤ 0).
    #[inline]
    pub fn dw(&self, r: f32) -> f32 {
        let q = r * self.inv_h;
        let s = self.sigma * self.inv_h;
        if q <= 0.5 {
            s * 6.0 * (3.0 * q * q - 2.0 * q)
        } else if q < 1.0 {
            let a = 1.0 - q;
            -s * 6.0 * a * a
        } else {
            0.0
        }
    }

    /// `∇_i W(|x_i − x_j|)` for `d = x_i − x_j`, `r = |d| > 0`.
    #[inline]
    pub fn grad(&self, d: Vec2, r: f32) -> Vec2 {
        if r <= 1e-12 {
            Vec2::ZERO
        } else {
            d * (self.dw(r) / r)
        }
    }
}

/// Boundary volume of a flat wall: `V(d) = ∫ W dA` over the half-plane that lies
/// beyond a wall at distance `d` from the particle, tabulated once per kernel.
/// `V(0) = ½`, `V(h) = 0`. Its derivative gives the wall's density gradient
/// (a one-dimensional "density map", Koschier & Bender 2017, for flat walls).
#[derive(Debug, Clone)]
pub struct WallVolume {
    h: f32,
    table: Vec<f32>,
    slope: Vec<f32>,
}

impl WallVolume {
    const SAMPLES: usize = 128;

    /// Integrates the kernel numerically (midpoint rule on a 400 × 200 grid).
    pub fn new(kernel: &CubicSpline) -> Self {
        let h = kernel.radius();
        let n = Self::SAMPLES;
        // Strip integral: S(y) = ∫ W(√(x²+y²)) dx over x, for y in [0, h].
        let ny = 800;
        let nx = 400;
        let dy = h / ny as f32;
        let dx = h / nx as f32;
        let strip: Vec<f64> = (0..ny)
            .map(|k| {
                let y = (k as f32 + 0.5) * dy;
                let mut s = 0.0f64;
                for i in 0..nx {
                    let x = (i as f32 + 0.5) * dx;
                    s += kernel.w((x * x + y * y).sqrt()) as f64;
                }
                2.0 * s * dx as f64
            })
            .collect();
        let mut table = vec![0.0f32; n + 1];
        for (s, t) in table.iter_mut().enumerate() {
            let d = s as f32 / n as f32 * h;
            let mut acc = 0.0f64;
            for (k, v) in strip.iter().enumerate() {
                let y = (k as f32 + 0.5) * dy;
                if y > d {
                    acc += v * dy as f64;
                }
            }
            *t = acc as f32;
        }
        let slope = (0..n)
            .map(|s| (table[s + 1] - table[s]) * n as f32 / h)
            .collect();
        Self { h, table, slope }
    }

    /// `(V(d), dV/dd)` for a wall at distance `d ≥ 0` (`(0, 0)` beyond the support).
    #[inline]
    pub fn at(&self, d: f32) -> (f32, f32) {
        if d >= self.h {
            return (0.0, 0.0);
        }
        let x = d.max(0.0) / self.h * Self::SAMPLES as f32;
        let i = (x as usize).min(Self::SAMPLES - 1);
        let f = x - i as f32;
        (
            self.table[i] + (self.table[i + 1] - self.table[i]) * f,
            self.slope[i],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_spline_is_normalised() {
        let k = CubicSpline::new(0.1);
        let n = 400;
        let d = 0.2 / n as f32;
        let mut s = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let x = -0.1 + (i as f32 + 0.5) * d;
                let y = -0.1 + (j as f32 + 0.5) * d;
                s += k.w((x * x + y * y).sqrt()) as f64 * (d * d) as f64;
            }
        }
        assert!((s - 1.0).abs() < 1e-3, "∫W = {s}");
    }

    #[test]
    fn gradient_matches_finite_difference() {
        let k = CubicSpline::new(1.0);
        for &r in &[0.1f32, 0.3, 0.5, 0.7, 0.95] {
            let e = 1e-3;
            let fd = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
            assert!(
                (fd - k.dw(r)).abs() < 1e-3 * k.w(0.0),
                "r={r}: {fd} vs {}",
                k.dw(r)
            );
        }
    }

    #[test]
    fn wall_volume_is_half_at_contact_and_zero_at_support() {
        let k = CubicSpline::new(0.05);
        let v = WallVolume::new(&k);
        assert!((v.at(0.0).0 - 0.5).abs() < 2e-3, "{}", v.at(0.0).0);
        assert_eq!(v.at(0.05).0, 0.0);
        assert!(v.at(0.01).1 < 0.0);
    }
}
