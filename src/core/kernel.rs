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

/// `Σ f(r)` over the offsets `r` of a square lattice of spacing `spacing`
/// around one of its points (the point itself included, `r = 0`), out to `reach`.
pub fn lattice_sum(spacing: f32, reach: f32, f: impl Fn(f32) -> f64) -> f64 {
    let n = (reach / spacing).ceil() as i32 + 1;
    let mut sum = 0.0;
    for a in -n..=n {
        for b in -n..=n {
            sum += f(((a * a + b * b) as f32).sqrt() * spacing);
        }
    }
    sum
}

/// Contributions of a flat wall, tabulated against the distance `d` from the
/// particle to the wall surface.
///
/// The wall is modelled as a continuation of the fluid's own square lattice
/// behind the surface (ghost rows at `s/2 + k s` beyond it), averaged over the
/// lateral offset. Using the same discretisation as the fluid makes a freshly
/// filled block exactly at rest density next to a wall (a continuous integral
/// over the half-plane is a few % off and kicks the fluid at t = 0).
/// Each channel sums `f(r, r̂·n)` over the ghosts (`r̂·n` = how much the ghost
/// lies straight behind the particle).
#[derive(Debug, Clone)]
pub struct WallTable {
    h: f32,
    channels: usize,
    table: Vec<f32>,
}

impl WallTable {
    const SAMPLES: usize = 96;
    const OFFSETS: usize = 16;

    /// Tabulates `channels` functions `f(k, r, cos)` for `k` in `0..channels`.
    pub fn new(spacing: f32, h: f32, channels: usize, f: impl Fn(usize, f32, f32) -> f32) -> Self {
        let n = Self::SAMPLES;
        let s = spacing;
        let reach = (h / s).ceil() as i32 + 1;
        let mut table = vec![0.0f32; (n + 1) * channels];
        for i in 0..=n {
            let d = i as f32 / n as f32 * h;
            for o in 0..Self::OFFSETS {
                let u = (o as f32 + 0.5) / Self::OFFSETS as f32 * s;
                for k in 0..=reach {
                    let y = d + 0.5 * s + k as f32 * s;
                    if y >= h {
                        break;
                    }
                    for c in -reach..=reach {
                        let x = u + c as f32 * s;
                        let r = (x * x + y * y).sqrt();
                        if r < h {
                            for ch in 0..channels {
                                table[i * channels + ch] += f(ch, r, y / r) / Self::OFFSETS as f32;
                            }
                        }
                    }
                }
            }
        }
        Self { h, channels, table }
    }

    /// Sample index and fraction for distance `d`, `None` beyond the support.
    #[inline]
    fn sample(&self, d: f32) -> Option<(usize, f32)> {
        if d >= self.h {
            return None;
        }
        let x = d.max(0.0) / self.h * Self::SAMPLES as f32;
        let i = (x as usize).min(Self::SAMPLES - 1);
        Some((i, x - i as f32))
    }

    /// Channel `ch` at distance `d` (0 beyond the support), linearly interpolated.
    #[inline]
    pub fn at(&self, ch: usize, d: f32) -> f32 {
        let Some((i, f)) = self.sample(d) else {
            return 0.0;
        };
        let a = self.table[i * self.channels + ch];
        let b = self.table[(i + 1) * self.channels + ch];
        a + (b - a) * f
    }

    /// `d/dd` of channel `ch` (piecewise constant).
    #[inline]
    pub fn slope(&self, ch: usize, d: f32) -> f32 {
        let Some((i, _)) = self.sample(d) else {
            return 0.0;
        };
        (self.table[(i + 1) * self.channels + ch] - self.table[i * self.channels + ch])
            * Self::SAMPLES as f32
            / self.h
    }
}

/// Boundary volume of a wall for the incompressible solver: `V(d) = Σ_ghost W / Σ_lattice W`
/// (the fraction of a full neighbourhood the wall supplies; ½ at contact).
#[derive(Debug, Clone)]
pub struct WallVolume(WallTable);

impl WallVolume {
    /// For `kernel` and particle spacing `spacing`.
    pub fn new(kernel: &CubicSpline, spacing: f32) -> Self {
        let h = kernel.radius();
        let full = lattice_sum(spacing, h, |r| kernel.w(r) as f64);
        let inv = (1.0 / full) as f32;
        // Channels: V, and the normal/tangential moments M_nn, M_tt of
        // M = Σ_b V_b ∇W_ib ⊗ (x_b − x_i) (the wall's share of the identity a full
        // neighbourhood gives; it carries the hydrostatic gradient of the ghost pressure).
        Self(WallTable::new(spacing, h, 3, |ch, r, cos| match ch {
            0 => kernel.w(r) * inv,
            1 => -kernel.dw(r) * r * cos * cos * inv,
            _ => -kernel.dw(r) * r * (1.0 - cos * cos) * inv,
        }))
    }

    /// `(V(d), dV/dd)`.
    #[inline]
    pub fn at(&self, d: f32) -> (f32, f32) {
        (self.0.at(0, d), self.0.slope(0, d))
    }

    /// `(M_nn(d), M_tt(d))`.
    #[inline]
    pub fn moments(&self, d: f32) -> (f32, f32) {
        (self.0.at(1, d), self.0.at(2, d))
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
    fn wall_volume_completes_the_lattice() {
        // A lattice particle half a spacing from the wall: fluid rows + ghost rows = full lattice.
        let s = 0.01;
        let k = CubicSpline::new(2.0 * s);
        let v = WallVolume::new(&k, s);
        let mut fluid = 0.0;
        let mut full = 0.0;
        for a in -4i32..=4 {
            for b in -4i32..=4 {
                let w = k.w(((a * a + b * b) as f32).sqrt() * s);
                full += w;
                if b >= 0 {
                    fluid += w;
                }
            }
        }
        let total = fluid / full + v.at(0.5 * s).0;
        assert!((total - 1.0).abs() < 2e-3, "fluid + wall = {total}");
        assert!(v.at(0.0).0 > v.at(0.5 * s).0 && v.at(0.5 * s).1 < 0.0);
        assert_eq!(v.at(2.0 * s).0, 0.0);
    }
}
