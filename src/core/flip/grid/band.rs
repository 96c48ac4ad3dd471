//! The air band made divergence-free. After the projection, the velocities
//! extrapolated into the air are plain averages of their neighbours, so the
//! band compresses or spreads the particles that cross it: a long substep
//! carries the surface particles cells deep into it. Gauss–Seidel sweeps
//! over the band's air cells (those whose four faces
//! hold a value) zero each cell's divergence, moving only the faces it
//! shares with other air cells. The fluid's and the solids' faces keep
//! their values, so the projection's result is untouched.

use super::super::AIR;
use super::{MacGrid, cell_faces, kind_at};

/// Faces of a band cell that lead to another air cell (may move).
const LEFT: u8 = 1;
const RIGHT: u8 = 2;
const BOTTOM: u8 = 4;
const TOP: u8 = 8;

/// The share of a cell's divergence each of its `n` free faces takes.
const SHARE: [f64; 5] = [0.0, 1.0, 0.5, 1.0 / 3.0, 0.25];

/// A band cell: its index and its free faces.
#[derive(Debug, Clone, Copy)]
struct BandCell {
    c: u32,
    free: u8,
}

/// The band's cells, in row order.
#[derive(Debug, Default)]
pub(super) struct AirBand {
    cells: Vec<BandCell>,
}

impl AirBand {
    /// Bytes held.
    pub(super) fn memory_bytes(&self) -> usize {
        self.cells.capacity() * size_of::<BandCell>()
    }
}

impl MacGrid {
    /// `sweeps` Gauss–Seidel sweeps over the extrapolated air band (after
    /// `extrapolate`), in the band's order. Serial: the band is a few cells
    /// deep along the surface, and a parallel pass over it would cost more
    /// in scheduling than it computes.
    pub(in crate::core::flip) fn air_band_divergence_free(&mut self, sweeps: u32) {
        if sweeps == 0 {
            return;
        }
        let mut band = std::mem::take(&mut self.band);
        self.list_air_band(&mut band);
        let nx = self.nx;
        let (u, v) = (&mut self.u, &mut self.v);
        for _ in 0..sweeps {
            for b in &band.cells {
                let c = b.c as usize;
                let [l, r, d, t] = cell_faces(nx, c % nx, c / nx);
                let k = (u[r] - u[l] + v[t] - v[d]) * SHARE[b.free.count_ones() as usize];
                if b.free & LEFT != 0 {
                    u[l] += k;
                }
                if b.free & RIGHT != 0 {
                    u[r] -= k;
                }
                if b.free & BOTTOM != 0 {
                    v[d] += k;
                }
                if b.free & TOP != 0 {
                    v[t] -= k;
                }
            }
        }
        self.band = band;
    }

    /// The band: air cells whose four faces hold a value and that have a
    /// free face, row by row in order (serial: most cells fail the first
    /// test, a byte compare).
    fn list_air_band(&self, band: &mut AirBand) {
        let (nx, ny, out) = (self.nx, self.ny, self.outside);
        let (lo, hi) = self.rows;
        let (kind, uvalid, vvalid) = (&self.kind, &self.uvalid, &self.vvalid);
        band.cells.clear();
        for j in lo..hi {
            let jj = j as isize;
            for i in 0..nx {
                let c = j * nx + i;
                if kind[c] != AIR {
                    continue;
                }
                let [l, r, d, t] = cell_faces(nx, i, j);
                if uvalid[l] == 0 || uvalid[r] == 0 || vvalid[d] == 0 || vvalid[t] == 0 {
                    continue;
                }
                let ii = i as isize;
                let air = |di, dj| kind_at(kind, nx, ny, out, ii + di, jj + dj) == AIR;
                let free = (air(-1, 0) as u8 * LEFT)
                    | (air(1, 0) as u8 * RIGHT)
                    | (air(0, -1) as u8 * BOTTOM)
                    | (air(0, 1) as u8 * TOP);
                if free != 0 {
                    band.cells.push(BandCell { c: c as u32, free });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::params::Container;
    use super::super::super::{AIR, FLUID};
    use super::super::{MacGrid, cell_faces, face_cells};
    use crate::core::boundary::DomainBox;
    use glam::Vec2;

    fn divergence(g: &MacGrid, c: usize) -> f64 {
        let [l, r, d, t] = cell_faces(g.nx, c % g.nx, c / g.nx);
        g.u[r] - g.u[l] + g.v[t] - g.v[d]
    }

    #[test]
    fn the_air_band_becomes_divergence_free_and_the_fluid_faces_keep_their_values() {
        // A disc of fluid with a swirling, non-uniform flow in a box of air.
        let n = 32;
        let domain = DomainBox::closed(Vec2::ZERO, Vec2::ONE);
        let mut g = MacGrid::new(Vec2::ZERO, (n, n), 1.0 / n as f32, &domain, Container::Box);
        g.rows = (0, n);
        for j in 0..n {
            for i in 0..n {
                let p = g.cell_centre(i, j) - Vec2::splat(0.5);
                g.kind[j * n + i] = if p.length() < 0.3 { FLUID } else { AIR };
            }
        }
        let flow = |x: f64, y: f64| ((3.0 * y).sin() + x * x, (2.0 * x).cos() - 0.5 * y);
        for (k, u) in g.u.iter_mut().enumerate() {
            let (i, j) = ((k % (n + 1)) as f64, (k / (n + 1)) as f64 + 0.5);
            *u = flow(i / n as f64, j / n as f64).0;
        }
        for (k, v) in g.v.iter_mut().enumerate() {
            let (i, j) = ((k % n) as f64 + 0.5, (k / n) as f64);
            *v = flow(i / n as f64, j / n as f64).1;
        }
        g.mark_valid_after_projection();
        g.extrapolate(3);
        let (u0, v0) = (g.u.clone(), g.v.clone());
        let mut band = super::AirBand::default();
        g.list_air_band(&mut band);
        let worst = |g: &MacGrid| {
            band.cells
                .iter()
                .map(|b| divergence(g, b.c as usize).abs())
                .fold(0.0, f64::max)
        };
        let before = worst(&g);
        g.air_band_divergence_free(200);
        let after = worst(&g);
        println!(
            "{} band cells: worst |divergence| {before:.2e} → {after:.2e}",
            band.cells.len()
        );
        assert!(band.cells.len() > 100, "band of {} cells", band.cells.len());
        assert!(
            before > 1e-3,
            "the extrapolated band was divergence-free already"
        );
        assert!(
            after < 1e-9 * before.max(1.0),
            "worst |divergence| {after:e}"
        );
        // Five sweeps (the default) take the worst cell to about a quarter.
        let mut five = MacGrid::new(Vec2::ZERO, (n, n), 1.0 / n as f32, &domain, Container::Box);
        (five.rows, five.kind, five.u, five.v) = (g.rows, g.kind.clone(), u0.clone(), v0.clone());
        (five.uvalid, five.vvalid) = (g.uvalid.clone(), g.vvalid.clone());
        five.air_band_divergence_free(5);
        println!("after 5 sweeps {:.2e}", worst(&five));
        assert!(
            worst(&five) < 0.35 * before,
            "after 5 sweeps {:e}",
            worst(&five)
        );
        // Faces next to fluid (the projection's result) are untouched.
        let (out, ny) = (g.outside, g.ny);
        for (axis, (new, old), fx) in [(0, (&g.u, &u0), n + 1), (1, (&g.v, &v0), n)] {
            for (f, (a, b)) in new.iter().zip(old.iter()).enumerate() {
                let (i, j) = ((f % fx) as isize, (f / fx) as isize);
                let (l, r) = face_cells(&g.kind, n, ny, out, axis, i, j);
                if l != AIR || r != AIR {
                    assert_eq!(a, b, "axis {axis} face {f} moved");
                }
            }
        }
    }
}
