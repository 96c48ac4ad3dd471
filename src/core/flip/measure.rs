//! The once-per-update stages: `measure` (fluid volume, energies, speeds on a
//! fresh sort) and `reseed` (particles move from crowded cells into empty
//! interior ones; the count is conserved).

use super::grid::kind_at;
use super::{AIR, FLUID, FlipSolver, SOLID};
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

impl FlipSolver {
    /// Moves particles from cells holding more than twice the seeding count
    /// into interior fluid cells holding less than half of it (serial, in
    /// cell order: deterministic). The count is conserved.
    pub(super) fn reseed(&mut self) {
        let ppc = self.params.particles_per_cell as usize;
        let (nx, ny, out) = (self.grid.nx, self.grid.ny, self.grid.outside);
        let kind = &self.grid.kind;
        let start = &self.cells.start;
        let count = |c: usize| (start[c + 1] - start[c]) as usize;
        let mut donors: Vec<usize> = Vec::new(); // sorted particle indices to move
        let mut need: Vec<(usize, usize)> = Vec::new(); // (cell, how many)
        for c in 0..nx * ny {
            let n = count(c);
            if kind[c] == FLUID && n > 2 * ppc {
                donors.extend(start[c] as usize + 2 * ppc..start[c + 1] as usize);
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
        let mut di = 0;
        let mut moved = 0u32;
        'outer: for (c, k) in need {
            let (i, j) = (c % nx, c / nx);
            for m in 0..k {
                let Some(&p) = donors.get(di) else {
                    break 'outer;
                };
                di += 1;
                // A deterministic spot in the cell (hashed from cell and slot).
                let r = hash2(c as u32, m as u32);
                let x = self.grid.origin
                    + (Vec2::new(i as f32, j as f32) + 0.1 + r * 0.8) * self.grid.h;
                if !self.free(x) {
                    continue;
                }
                self.particles.pos[p] = x;
                self.particles.vel[p] = self.grid.velocity_at(x);
                if !self.transfer.cx.is_empty() {
                    self.transfer.cx[p] = Vec2::ZERO;
                    self.transfer.cy[p] = Vec2::ZERO;
                }
                moved += 1;
            }
        }
        self.stats.reseeded += moved;
    }

    pub(super) fn measure(&mut self) {
        self.sort();
        // Fluid cells from this sort (solids as classified).
        let start = &self.cells.start;
        self.grid
            .kind
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(c, k)| {
                if *k != SOLID {
                    *k = if start[c + 1] > start[c] { FLUID } else { AIR };
                }
            });
        self.cell_weights();
        let (w, rest) = (&self.volume.weight, self.volume.rest_weight as f64);
        let h2 = (self.grid.h * self.grid.h) as f64;
        let volume = par::sum(w.len(), |c| (w[c] as f64 / rest).min(1.0)) * h2;
        self.stats.volume = volume;
        let v0 = *self.initial_volume.get_or_insert(volume);
        self.stats.volume_drift = if v0 > 0.0 { volume / v0 - 1.0 } else { 0.0 };
        let m = self.particle_mass() as f64;
        let (pos, vel, g) = (
            &self.particles.pos,
            &self.particles.vel,
            self.params.gravity,
        );
        self.stats.kinetic_energy =
            0.5 * m * par::sum(vel.len(), |i| vel[i].length_squared() as f64);
        self.stats.potential_energy = -m * par::sum(pos.len(), |i| g.dot(pos[i]) as f64);
        self.stats.max_speed = self.max_particle_speed();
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
