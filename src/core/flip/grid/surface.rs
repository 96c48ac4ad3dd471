//! The free surface between cell centres (ghost fluid; Gibou et al. 2002,
//! Enright et al. 2003): on a face between a fluid and an air cell, the
//! surface lies where the particles' smoothed density `w / w₀` falls to ½,
//! a fraction `θ` of the way from the fluid centre, and `p = 0` there
//! instead of at the air centre. The face's pressure difference is then
//! `φ_f / θ`, so the operator's diagonal gains `1/θ − 1` per such face: a
//! second-order surface position instead of a first-order one.

use super::super::{AIR, FLUID};
use super::{MacGrid, rows_mut};
use rayon::prelude::*;

/// Smallest `θ` (a surface just past the fluid centre; also sparse surface
/// cells, whose density is below ½): bounds the diagonal at `1/θ` per face.
const THETA_MIN: f64 = 0.1;

/// `1/θ` for the face from a fluid cell of weight `wf` to an air cell of
/// weight `wa` (`rest`: a full cell's weight).
#[inline]
fn inv_theta(wf: f32, wa: f32, rest: f32) -> f64 {
    let (f, a) = ((wf / rest) as f64, (wa / rest) as f64);
    let theta = if f > a { (f - 0.5) / (f - a) } else { 1.0 };
    1.0 / theta.clamp(THETA_MIN, 1.0)
}

impl MacGrid {
    /// Sets the surface factors (`1/θ` on every fluid–air face, 1 elsewhere)
    /// and each fluid cell's diagonal excess from the cell weights; with
    /// `weight` empty, clears them (`p = 0` at the air centres).
    pub(in crate::core::flip) fn set_surface(&mut self, weight: &[f32], rest: f32) {
        let (nx, ny) = (self.nx, self.ny);
        if weight.is_empty() {
            self.surface_u.clear();
            self.surface_v.clear();
            self.surface_diag.clear();
            return;
        }
        let kind = &self.kind;
        let factor = |a: usize, b: usize| -> f64 {
            match (kind[a], kind[b]) {
                (FLUID, AIR) => inv_theta(weight[a], weight[b], rest),
                (AIR, FLUID) => inv_theta(weight[b], weight[a], rest),
                _ => 1.0,
            }
        };
        self.surface_u.resize((nx + 1) * ny, 1.0);
        self.surface_v.resize(nx * (ny + 1), 1.0);
        self.surface_diag.resize(nx * ny, 0.0);
        // Over the rows the grid passes cover (`gradient_into` and the
        // operator read no other): what lies beyond is never read.
        let (ur, vr) = self.face_rows();
        rows_mut(&mut self.surface_u, nx + 1, ur).for_each(|(j, row)| {
            row[0] = 1.0;
            row[nx] = 1.0;
            for (i, f) in row.iter_mut().enumerate().take(nx).skip(1) {
                *f = factor(j * nx + i - 1, j * nx + i);
            }
        });
        rows_mut(&mut self.surface_v, nx, vr).for_each(|(j, row)| {
            if j == 0 || j == ny {
                row.fill(1.0);
                return;
            }
            for (i, f) in row.iter_mut().enumerate() {
                *f = factor((j - 1) * nx + i, j * nx + i);
            }
        });
        let (su, sv) = (&self.surface_u, &self.surface_v);
        rows_mut(&mut self.surface_diag, nx, self.rows).for_each(|(j, row)| {
            for (i, d) in row.iter_mut().enumerate() {
                *d = if kind[j * nx + i] == FLUID {
                    let (u, v) = (j * (nx + 1) + i, j * nx + i);
                    (su[u] - 1.0) + (su[u + 1] - 1.0) + (sv[v] - 1.0) + (sv[v + nx] - 1.0)
                } else {
                    0.0
                };
            }
        });
    }

    /// The surface factor of the u face `f` (1 without surface factors).
    #[inline(always)]
    pub(in crate::core::flip) fn surface_at_u(&self, f: usize) -> f64 {
        self.surface_u.get(f).copied().unwrap_or(1.0)
    }

    /// The surface factor of the v face `f`.
    #[inline(always)]
    pub(in crate::core::flip) fn surface_at_v(&self, f: usize) -> f64 {
        self.surface_v.get(f).copied().unwrap_or(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_surface_is_placed_within_0_075_cell() {
        // A flat surface a fraction θ past the fluid centre: the hat-smoothed
        // density of a uniform fluid at signed distance d (cells) from the
        // surface is ½ + d − d|d|/2, so the fluid centre reads it at θ, the
        // air centre at θ − 1. The linear estimate between them is exact at
        // 0, ½ and 1 and off by at most 0.073 cell between (at θ ≈ 0.19 and 0.81).
        let f = |d: f32| 0.5 + d - d * d.abs() / 2.0;
        for k in 1..=20 {
            let theta = k as f32 / 20.0;
            let (wf, wa) = (f(theta) * 8.0, f(theta - 1.0) * 8.0);
            let est = 1.0 / inv_theta(wf, wa, 8.0);
            let want = (theta as f64).max(THETA_MIN);
            assert!((est - want).abs() <= 0.075, "θ {theta}: estimated {est}");
        }
        // Denser air than fluid (no surface between them): the centre rule.
        assert_eq!(inv_theta(2.0, 3.0, 8.0), 1.0);
    }
}
