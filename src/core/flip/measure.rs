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
    /// into interior fluid cells holding less than half of it and into the
    /// empty cells inside the water (no air among their eight neighbours:
    /// a hole is a pressure sink in the middle of the fluid), donors and
    /// takers paired in cell order (deterministic), each to the end of its
    /// new cell's range so the sort stays valid. The count is conserved; a
    /// filled hole is fluid from this substep on.
    pub(super) fn reseed(&mut self) {
        let ppc = self.params.particles_per_cell as usize;
        let (nx, ny, out) = (self.grid.nx, self.grid.ny, self.grid.outside);
        let kind = &self.grid.kind;
        let start = &self.cells.start;
        let count = |c: usize| (start[c + 1] - start[c]) as usize;
        // Per row, in order: (cell, how many to give) and (cell, how many
        // to take).
        type Lists = (Vec<(usize, usize)>, Vec<(usize, usize)>);
        let rows: Vec<Lists> = (0..ny)
            .into_par_iter()
            .map(|j| {
                let (mut donors, mut need) = (Vec::new(), Vec::new());
                for c in j * nx..(j + 1) * nx {
                    let (i, jj) = ((c % nx) as isize, j as isize);
                    // No air among the eight neighbours.
                    let enclosed = || {
                        (-1..=1).all(|dj| {
                            (-1..=1).all(|di| {
                                (di == 0 && dj == 0)
                                    || kind_at(kind, nx, ny, out, i + di, jj + dj) != AIR
                            })
                        })
                    };
                    if kind[c] == AIR && enclosed() {
                        // A hole inside the water, left empty by the flow:
                        // at few particles per cell, nothing else refills it.
                        need.push((c, ppc));
                        continue;
                    }
                    if kind[c] != FLUID {
                        continue;
                    }
                    let n = count(c);
                    if n > 2 * ppc {
                        donors.push((c, n - 2 * ppc));
                    }
                    if n < ppc.div_ceil(2) && enclosed() {
                        need.push((c, ppc - n));
                    }
                }
                (donors, need)
            })
            .collect();
        let mut donors = rows
            .iter()
            .flat_map(|r| &r.0)
            .flat_map(|&(c, k)| std::iter::repeat_n(c, k));
        // Each move takes its donor's last particle at the time: the
        // donor's `taken`-th from its end in the sorted arrays.
        let mut moves: Vec<(usize, usize, usize)> = Vec::new(); // (particle, from, to)
        let (mut last, mut taken) = (usize::MAX, 0);
        'outer: for &(c, k) in rows.iter().flat_map(|r| &r.1) {
            let (i, j) = (c % nx, c / nx);
            for m in 0..k {
                let Some(from) = donors.next() else {
                    break 'outer;
                };
                if from != last {
                    (last, taken) = (from, 0);
                }
                // A deterministic spot in the cell (hashed from cell and slot).
                let r = hash2(c as u32, m as u32);
                let x = self.grid.origin
                    + (Vec2::new(i as f32, j as f32) + 0.1 + r * 0.8) * self.grid.h;
                if !self.free(x) {
                    continue;
                }
                let p = self.cells.start[from + 1] as usize - 1 - taken;
                taken += 1;
                self.particles.pos[p] = x;
                self.particles.vel[p] = self.grid.velocity_at(x);
                if !self.transfer.cx.is_empty() {
                    self.transfer.cx[p] = Vec2::ZERO;
                    self.transfer.cy[p] = Vec2::ZERO;
                }
                moves.push((p, from, c));
            }
        }
        self.relocate_all(&moves);
        // The holes filled hold fluid from this substep on.
        for &(_, _, c) in &moves {
            self.grid.kind[c] = FLUID;
        }
        self.stats.reseeded += moves.len() as u32;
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

#[cfg(test)]
mod tests {
    use super::super::FlipParams;
    use super::*;
    use crate::core::boundary::{Boundaries, DomainBox};

    #[test]
    fn reseeding_keeps_the_sort_valid() {
        // A full tank with one crowded cell and two interior cells left
        // with one particle each: the reseeding must fill them from the
        // crowd, conserve the particles and their ids, and leave every
        // particle inside the range its cell's start gives (the substep's
        // transfers read it).
        let b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(1.0, 1.0)));
        let p = FlipParams {
            cell_size: 0.1,
            ..Default::default()
        };
        let mut s = FlipSolver::new(p, b).unwrap();
        s.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.8), Vec2::ZERO);
        let (nx, h) = (s.grid.nx, s.grid.h);
        let ppc = s.params.particles_per_cell as usize;
        let cell_of = |x: Vec2| ((x.y / h) as usize) * nx + (x.x / h) as usize;
        let (crowd, sparse) = (3 * nx + 6, [2 * nx + 2, 4 * nx + 4]);
        // Spots spread over the crowded cell.
        let spot = |k: usize| Vec2::new(6.1 + 0.2 * (k % 4) as f32, 3.1 + 0.05 * k as f32) * h;
        let mut moved = 0;
        let mut kept = [false; 2];
        for k in 0..s.particles.len() {
            let c = cell_of(s.particles.pos[k]);
            if let Some(e) = sparse.iter().position(|&e| e == c)
                && std::mem::replace(&mut kept[e], true)
            {
                s.particles.pos[k] = spot(moved);
                moved += 1;
            }
        }
        for k in 0..6 {
            s.spawn(spot(moved + k), Vec2::ZERO);
        }
        let n = s.particles.len();
        s.sort();
        s.classify(0.01);
        let count = |s: &FlipSolver, c: usize| (s.cells.start[c + 1] - s.cells.start[c]) as usize;
        assert_eq!(count(&s, crowd), ppc + moved + 6);
        assert!(sparse.iter().all(|&c| count(&s, c) == 1));
        s.reseed();
        assert_eq!(s.stats.reseeded as usize, 2 * (ppc - 1));
        assert!(sparse.iter().all(|&c| count(&s, c) == ppc));
        assert_eq!(count(&s, crowd), ppc + 6);
        assert_eq!(s.particles.len(), n);
        let mut ids = s.particles.id.clone();
        ids.sort_unstable();
        assert!(ids.iter().enumerate().all(|(k, &id)| k as u32 == id), "ids");
        for c in 0..nx * s.grid.ny {
            for k in s.cells.start[c] as usize..s.cells.start[c + 1] as usize {
                assert_eq!(
                    cell_of(s.particles.pos[k]),
                    c,
                    "particle {k} off its cell's range"
                );
            }
        }
    }

    #[test]
    fn the_volume_is_the_region_area_blind_to_sampling_noise_not_to_compression() {
        // Water 0.5 m deep in a 1 m box (h = 2 cm), on the seeding lattice,
        // jittered by up to ±30 % of the spacing, and squeezed 3 % toward
        // the floor. The region's area is 0.5 m² for the first two, 0.485 m²
        // for the third.
        let b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(1.0, 1.0)));
        let p = FlipParams {
            cell_size: 0.02,
            density_correction: false,
            ..Default::default()
        };
        let fresh = || {
            let mut s = FlipSolver::new(p, b.clone()).unwrap();
            s.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.5), Vec2::ZERO);
            s
        };
        // (region area, the weight-capped area, the interior's noise)
        let measure = |s: &mut FlipSolver| {
            s.sort();
            s.classify(0.01);
            s.measure_volume();
            let rest = s.volume.rest_weight as f64;
            let h2 = (s.grid.h * s.grid.h) as f64;
            let capped: f64 = s
                .volume
                .weight
                .iter()
                .map(|&w| (w as f64 / rest).min(1.0))
                .sum();
            (s.stats.volume, capped * h2, s.stats.density_noise)
        };
        let (v0, c0, n0) = measure(&mut fresh());
        assert!((v0 - 0.5).abs() < 1e-4, "lattice: {v0} m²");
        assert!(
            (c0 - v0).abs() < 1e-6 && n0 < 1e-6,
            "lattice: capped {c0}, noise {n0}"
        );

        let mut s = fresh();
        let spacing = s.particle_spacing();
        for (k, x) in s.particles.pos.iter_mut().enumerate() {
            let r = hash2(k as u32, 7) * 2.0 - 1.0;
            *x = (*x + r * 0.3 * spacing).clamp(Vec2::splat(1e-4), Vec2::splat(1.0 - 1e-4));
        }
        let (v, capped, noise) = measure(&mut s);
        println!(
            "jittered: region {:+.3} %, capped weights {:+.3} %, noise {:.2} %",
            100.0 * (v / v0 - 1.0),
            100.0 * (capped / v0 - 1.0),
            100.0 * noise
        );
        assert!(noise > 0.01, "the jitter spreads the weights: {noise}");
        assert!((v / v0 - 1.0).abs() < 0.002, "region {v} against {v0}");
        assert!(
            capped / v0 - 1.0 < -0.005,
            "capping counts the noise as loss: {capped}"
        );

        let mut s = fresh();
        for x in &mut s.particles.pos {
            x.y *= 0.97;
        }
        let (v, ..) = measure(&mut s);
        let drift = v / v0 - 1.0;
        println!("squeezed 3 %: region {:+.3} %", 100.0 * drift);
        assert!((drift + 0.03).abs() < 0.003, "region drift {drift}");
    }
}
