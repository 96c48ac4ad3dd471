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

    /// Moves each `(particle, from, to)` (a donor cell's last particles,
    /// donors and takers each in ascending cell order, no cell both) to
    /// the end of its new cell's range, in the order listed, as one
    /// stable gather over the span of cells between the first and last
    /// touched (one pass, where moving them one at a time rotates the
    /// arrays between each pair); the starts in between follow.
    pub(super) fn relocate_all(&mut self, moves: &[(usize, usize, usize)]) {
        if moves.is_empty() {
            return;
        }
        let lo = moves.iter().map(|m| m.1.min(m.2)).min().unwrap_or(0);
        let hi = moves.iter().map(|m| m.1.max(m.2)).max().unwrap_or(0) + 1;
        let start = &mut self.cells.start;
        let (p0, p1) = (start[lo] as usize, start[hi] as usize);
        // The new order of the span: each cell's particles but those it
        // gives, then those it takes, in the moves' order.
        let order = &mut self.cells.order;
        order.clear();
        // Both orders are the list's own: donors and takers ascend.
        debug_assert!(
            moves
                .windows(2)
                .all(|w| w[0].1 <= w[1].1 && w[0].2 <= w[1].2)
        );
        let (mut gives, mut takes) = (moves.iter().peekable(), moves.iter().peekable());
        let mut next = start[lo];
        for c in lo..hi {
            let (a, b) = (start[c], start[c + 1]);
            let mut out = 0;
            while gives.next_if(|m| m.1 == c).is_some() {
                out += 1;
            }
            order.extend(a..b - out);
            while let Some(m) = takes.next_if(|m| m.2 == c) {
                order.push(m.0 as u32);
            }
            start[c] = next;
            next = p0 as u32 + order.len() as u32;
        }
        debug_assert_eq!(order.len(), p1 - p0);
        let order = &self.cells.order;
        fn gather<T: Copy + Send + Sync + Default>(
            v: &mut [T],
            order: &[u32],
            p0: usize,
            scratch: &mut Vec<T>,
        ) {
            if v.is_empty() {
                return;
            }
            scratch.resize(order.len(), T::default());
            scratch
                .par_iter_mut()
                .with_min_len(4096)
                .zip(order.par_iter())
                .for_each(|(s, &o)| *s = v[o as usize]);
            v[p0..p0 + order.len()].copy_from_slice(scratch);
        }
        let parts = &mut self.particles;
        gather(&mut parts.pos, order, p0, &mut self.cells.sv);
        gather(&mut parts.vel, order, p0, &mut self.cells.sv);
        gather(&mut parts.id, order, p0, &mut self.cells.su);
        gather(&mut self.transfer.cx, order, p0, &mut self.cells.sv);
        gather(&mut self.transfer.cy, order, p0, &mut self.cells.sv);
    }
}
