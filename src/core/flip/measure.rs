//! The once-per-update stages but separation: `measure` (the fluid volume
//! on the first substep's sort, energies at the end) and `reseed`
//! (particles move from crowded cells into sparse interior ones on the
//! first substep's sort, which stays valid; the count is conserved).

use super::grid::{air_near_row, kind_at};
use super::{AIR, FLUID, FlipSolver};
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

impl FlipSolver {
    /// On the update's first substep's fresh sort and classification:
    /// moves particles from cells holding more than twice the seeding count
    /// into interior fluid cells holding less than half of it (serial, in
    /// cell order: deterministic), each to the end of its new cell's range
    /// so the sort stays valid. The count is conserved, and so are the
    /// cell kinds (both cells hold fluid before and after).
    pub(super) fn reseed(&mut self) {
        let ppc = self.params.particles_per_cell as usize;
        let (nx, ny, out) = (self.grid.nx, self.grid.ny, self.grid.outside);
        let kind = &self.grid.kind;
        let start = &self.cells.start;
        let count = |c: usize| (start[c + 1] - start[c]) as usize;
        let mut donors: Vec<(usize, usize)> = Vec::new(); // (cell, how many to give)
        let mut need: Vec<(usize, usize)> = Vec::new(); // (cell, how many)
        for c in 0..nx * ny {
            let n = count(c);
            if kind[c] == FLUID && n > 2 * ppc {
                donors.push((c, n - 2 * ppc));
            }
            if kind[c] == FLUID && n < ppc.div_ceil(2) {
                let (i, j) = ((c % nx) as isize, (c / nx) as isize);
                let interior = (-1..=1)
                    .all(|dj| (-1..=1).all(|di| kind_at(kind, nx, ny, out, i + di, j + dj) != AIR));
                if interior {
                    need.push((c, ppc - n));
                }
            }
        }
        let mut donors = donors
            .into_iter()
            .flat_map(|(c, k)| std::iter::repeat_n(c, k));
        let mut moved = 0u32;
        'outer: for (c, k) in need {
            let (i, j) = (c % nx, c / nx);
            for m in 0..k {
                let Some(from) = donors.next() else {
                    break 'outer;
                };
                // A deterministic spot in the cell (hashed from cell and slot).
                let r = hash2(c as u32, m as u32);
                let x = self.grid.origin
                    + (Vec2::new(i as f32, j as f32) + 0.1 + r * 0.8) * self.grid.h;
                if !self.free(x) {
                    continue;
                }
                // The donor cell's last particle.
                let p = self.cells.start[from + 1] as usize - 1;
                self.particles.pos[p] = x;
                self.particles.vel[p] = self.grid.velocity_at(x);
                if !self.transfer.cx.is_empty() {
                    self.transfer.cx[p] = Vec2::ZERO;
                    self.transfer.cy[p] = Vec2::ZERO;
                }
                self.relocate(p, from, c);
                moved += 1;
            }
        }
        self.stats.reseeded += moved;
    }

    /// The fluid volume from the cell weights of this substep's sort (the
    /// update's first substep: the state the last update left): the area
    /// of the fluid region, its interior cells (no air among their eight
    /// neighbours) full and the cells by the air at their weight's share of
    /// the rest weight. Capping every cell's weight instead would count the
    /// over-dense half of the particles' sampling noise as lost volume (one
    /// point for a ±2 % spread, with no cell compressed on average); that
    /// spread is measured apart, as `density_noise`.
    pub(super) fn measure_volume(&mut self) {
        if !self.params.density_correction {
            // Else the correction has just computed them.
            self.cell_weights();
        }
        let (nx, ny, out) = (self.grid.nx, self.grid.ny, self.grid.outside);
        let (w, kind) = (&self.volume.weight, &self.grid.kind);
        let rest = self.volume.rest_weight as f64;
        // Per row, in order (deterministic): volume in cells, summed |excess|
        // and count of the interior cells.
        let rows: Vec<(f64, f64, f64)> = (0..ny)
            .into_par_iter()
            .map(|j| {
                let mut acc = (0.0, 0.0, 0.0);
                air_near_row(kind, nx, ny, out, j, |i, near_air| {
                    let c = j * nx + i;
                    let share = w[c] as f64 / rest;
                    if kind[c] == FLUID && !near_air {
                        acc.0 += 1.0;
                        acc.1 += (share - 1.0).abs();
                        acc.2 += 1.0;
                    } else {
                        acc.0 += share.min(1.0);
                    }
                });
                acc
            })
            .collect();
        let (cells, spread, inner) = rows
            .iter()
            .fold((0.0, 0.0, 0.0), |a, r| (a.0 + r.0, a.1 + r.1, a.2 + r.2));
        let volume = cells * (self.grid.h * self.grid.h) as f64;
        self.stats.volume = volume;
        self.stats.density_noise = if inner > 0.0 { spread / inner } else { 0.0 };
        let v0 = *self.initial_volume.get_or_insert(volume);
        self.stats.volume_drift = if v0 > 0.0 { volume / v0 - 1.0 } else { 0.0 };
    }

    /// Kinetic and potential energy at the update's end.
    pub(super) fn measure_energies(&mut self) {
        let m = self.particle_mass() as f64;
        let (pos, vel, g) = (
            &self.particles.pos,
            &self.particles.vel,
            self.params.gravity,
        );
        self.stats.kinetic_energy =
            0.5 * m * par::sum(vel.len(), |i| vel[i].length_squared() as f64);
        self.stats.potential_energy = -m * par::sum(pos.len(), |i| g.dot(pos[i]) as f64);
    }
}

/// Two numbers in [0, 1) from integers (a small deterministic hash).
pub(super) fn hash2(a: u32, b: u32) -> Vec2 {
    let mut x = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B);
    x ^= x >> 16;
    x = x.wrapping_mul(0x7FEB_352D);
    x ^= x >> 15;
    let y = x.wrapping_mul(0x846C_A68B);
    Vec2::new(
        (x >> 8) as f32 / (1u32 << 24) as f32,
        ((y ^ (y >> 16)) >> 8) as f32 / (1u32 << 24) as f32,
    )
}
