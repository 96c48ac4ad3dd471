//! The `sort` stage: the particles' cell index, a counting sort by cell every
//! substep, so each cell's particles are contiguous (`start[c]..start[c + 1]`).

use super::FlipSolver;
use super::transfer::cell_index;
use crate::core::grid::{CellSort, DEAD, permute};
use glam::Vec2;
use rayon::prelude::*;

/// The cell index and the permutation scratch.
pub(super) struct CellIndex {
    /// Cell of each particle (or `DEAD`).
    pub(super) of: Vec<u32>,
    /// The sort's permutation.
    pub(super) order: Vec<u32>,
    /// First particle of each cell, and the count at the end.
    pub(super) start: Vec<u32>,
    pub(super) sorter: CellSort,
    /// Permutation scratch; between `g2p` and the advection it holds each
    /// particle's grid velocity (the advection's first stage).
    pub(super) sv: Vec<Vec2>,
    pub(super) su: Vec<u32>,
    /// The sorted positions' x and y (the separation's packed loads).
    pub(super) xs: Vec<f32>,
    pub(super) ys: Vec<f32>,
    /// The separation's copy of `start` (it runs beside stages that read this one).
    pub(super) sep_start: Vec<u32>,
    /// Particles kept by the last sort.
    pub(super) alive: usize,
}

impl CellIndex {
    /// An index over `cells` cells.
    pub(super) fn new(cells: usize) -> Self {
        Self {
            of: Vec::new(),
            order: Vec::new(),
            start: vec![0; cells + 1],
            sorter: CellSort::default(),
            sv: Vec::new(),
            su: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            sep_start: Vec::new(),
            alive: 0,
        }
    }
}

impl FlipSolver {
    /// Counting sort by cell; particles that left (open edge, sink) or hold a
    /// non-finite value are dropped (the latter counted as an instability).
    pub(super) fn sort(&mut self) {
        let n = self.particles.len();
        let cells = self.grid.nx * self.grid.ny;
        let (origin, inv, nx, ny) = (
            self.grid.origin,
            1.0 / self.grid.h,
            self.grid.nx,
            self.grid.ny,
        );
        let pos = &self.particles.pos;
        let vel = &self.particles.vel;
        let b = &self.boundaries;
        self.cells.of.resize(n, 0);
        // The cell of each particle, counting the non-finite ones on the way.
        let nonfinite: usize = self
            .cells
            .of
            .par_iter_mut()
            .with_min_len(1024)
            .enumerate()
            .map(|(i, c)| {
                let p = pos[i];
                let bad = !p.is_finite() || !vel[i].is_finite();
                *c = if bad || b.is_dead(p) {
                    DEAD
                } else {
                    let g = (p - origin) * inv;
                    let x = cell_index(g.x, nx - 1);
                    let y = cell_index(g.y, ny - 1);
                    (y * nx + x) as u32
                };
                bad as usize
            })
            .sum();
        self.stats.nonfinite_removed += nonfinite as u64;
        self.cells.alive = self
            .cells
            .sorter
            .count(&self.cells.of, cells, &mut self.cells.start);
        // Already in cell order (nothing moved across a cell since the last
        // sort): the permutation is the identity.
        let cell_of = &self.cells.of;
        if self.cells.alive == n
            && (1..n)
                .into_par_iter()
                .with_min_len(4096)
                .all(|i| cell_of[i - 1] <= cell_of[i])
        {
            return;
        }
        self.cells
            .sorter
            .place(&self.cells.of, &mut self.cells.order);
        let (order, alive) = (&self.cells.order, self.cells.alive);
        permute(order, alive, &mut self.particles.pos, &mut self.cells.sv);
        permute(order, alive, &mut self.particles.vel, &mut self.cells.sv);
        permute(order, alive, &mut self.particles.id, &mut self.cells.su);
        if !self.transfer.cx.is_empty() {
            permute(order, alive, &mut self.transfer.cx, &mut self.cells.sv);
            permute(order, alive, &mut self.transfer.cy, &mut self.cells.sv);
        }
    }

    /// Moves sorted particle `p` of cell `from` to the end of cell `to`'s
    /// range: a rotation by one of the particle arrays between the two, and
    /// the starts in between shifted, so the sort stays valid (a handful of
    /// moves cost far less than a new sort).
    pub(super) fn relocate(&mut self, p: usize, from: usize, to: usize) {
        let start = &mut self.cells.start;
        let (lo, hi, left) = if from < to {
            start[from + 1..=to].iter_mut().for_each(|s| *s -= 1);
            (p, start[to + 1] as usize - 1, true)
        } else if from > to {
            start[to + 1..=from].iter_mut().for_each(|s| *s += 1);
            (start[to + 1] as usize - 1, p, false)
        } else {
            return;
        };
        fn turn<T>(v: &mut [T], lo: usize, hi: usize, left: bool) {
            if v.is_empty() {
                return;
            }
            if left {
                v[lo..=hi].rotate_left(1);
            } else {
                v[lo..=hi].rotate_right(1);
            }
        }
        let parts = &mut self.particles;
        turn(&mut parts.pos, lo, hi, left);
        turn(&mut parts.vel, lo, hi, left);
        turn(&mut parts.id, lo, hi, left);
        turn(&mut self.transfer.cx, lo, hi, left);
        turn(&mut self.transfer.cy, lo, hi, left);
    }
}
