//! The `separation` stage (once per update): particles closer than the
//! seeding spacing are pushed apart by half their overlap each (Müller's
//! Ten Minute Physics FLIP), so clusters do not hide volume and the
//! particle density stays even. A gather over the sorted cells: each
//! particle sums its own push from the old positions (bit-identical for
//! any thread count). The first round runs on the update's first
//! substep's sort and moves the particles with that substep's advection
//! (walls and the container take it as they take the advection), so the
//! sort serves the whole substep; further rounds run at the update's end,
//! each on a fresh sort.

use super::FlipSolver;
use super::advection::contain;
use super::transfer::cell_index;
use crate::core::crew;
use glam::Vec2;
use rayon::prelude::*;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use wide::{CmpLt, f32x4};

/// Candidates listed before their pushes are summed.
const HITS: usize = 32;
/// Candidates tested at once (one SSE register of each coordinate).
const LANES: usize = 4;

/// For each 4-bit hit mask, the lanes of its set bits in order (padded)
/// and their count: the compaction of a chunk's hits is one store of these
/// plus the chunk's first index, whatever the mask (and the count needs no
/// popcount, which the baseline x86-64 lacks).
const COMPACT: [([u32; LANES], u8); 16] = {
    let mut t = [([0u32; LANES], 0u8); 16];
    let mut m = 0;
    while m < 16 {
        let mut l = 0;
        while l < LANES {
            if m & (1 << l) != 0 {
                t[m].0[t[m].1 as usize] = l as u32;
                t[m].1 += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// Adds to `s` the push on the particle `i` at `p` from the listed
/// neighbours (half the overlap each, along the line between them).
#[inline(always)]
fn push_of(s: &mut Vec2, p: Vec2, i: usize, hits: &[u32], at: &impl Fn(usize) -> Vec2, d0: f32) {
    for &k in hits {
        let k = k as usize;
        let d = p - at(k);
        let r = d.length_squared().sqrt();
        // Coincident particles part along x, the lower index left.
        let dir = if r > 1e-6 * d0 {
            d / r
        } else if i < k {
            Vec2::NEG_X
        } else {
            Vec2::X
        };
        *s += dir * (0.5 * (d0 - r));
    }
}

/// The separation's inputs and output, moved out of the solver so that
/// the first round runs beside the substep's grid stages (it reads only
/// the sorted positions, and only the advection takes its push).
pub(super) struct Separation {
    /// The sorted positions' x and y, padded by a chunk (its lanes are
    /// masked off): the candidate test loads four of each at once.
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// The sort's cell starts (a copy: the grid stages read the solver's).
    start: Vec<u32>,
    /// Each sorted particle's push.
    push: Vec<Vec2>,
    nx: usize,
    ny: usize,
    origin: Vec2,
    inv: f32,
    d0: f32,
}

impl FlipSolver {
    /// The separation's buffers, filled from this substep's sort.
    pub(super) fn separation_take(&mut self) -> Separation {
        let n = self.cells.alive;
        let mut xs = std::mem::take(&mut self.cells.xs);
        let mut ys = std::mem::take(&mut self.cells.ys);
        let mut start = std::mem::take(&mut self.cells.sep_start);
        start.clone_from(&self.cells.start);
        let pos = &self.particles.pos;
        xs.resize(n + LANES, 0.0);
        ys.resize(n + LANES, 0.0);
        xs[..n]
            .par_iter_mut()
            .zip(ys[..n].par_iter_mut())
            .zip(pos[..n].par_iter())
            .with_min_len(4096)
            .for_each(|((x, y), p)| (*x, *y) = (p.x, p.y));
        Separation {
            xs,
            ys,
            start,
            push: std::mem::take(&mut self.volume.sep),
            nx: self.grid.nx,
            ny: self.grid.ny,
            origin: self.grid.origin,
            inv: 1.0 / self.grid.h,
            d0: self.params.separation * self.particle_spacing(),
        }
    }

    /// Gives the buffers back; the push is kept for the advection.
    pub(super) fn separation_give(&mut self, s: Separation) {
        self.cells.xs = s.xs;
        self.cells.ys = s.ys;
        self.cells.sep_start = s.start;
        self.volume.sep = s.push;
    }

    /// The further `separation_iterations − 1` rounds at the update's end,
    /// each on a fresh sort and moving the particles at once.
    pub(super) fn separation_rounds(&mut self) {
        for _ in 1..self.params.separation_iterations {
            self.sort();
            let mut s = self.separation_take();
            s.pushes();
            self.push_through_walls(&s.push);
            self.separation_give(s);
        }
        self.volume.sep.clear();
    }
}

impl Separation {
    /// Each sorted particle's push (half the overlap with each neighbour
    /// closer than `d0`), from the current positions.
    pub(super) fn pushes(&mut self) {
        let n = self.xs.len() - LANES;
        let mut push = std::mem::take(&mut self.push);
        push.resize(n, Vec2::ZERO);
        push.par_iter_mut()
            .with_min_len(512)
            .enumerate()
            .for_each(|(i, out)| *out = self.push_on(i));
        self.push = push;
    }

    /// The first round's pushes, run beside `other` (the substep's grid
    /// stages): chunks of particles claimed by whichever thread is free,
    /// the one beside `other` giving way to its parallel work after each
    /// chunk (`rayon::yield_now`), and the solves' crews running chunks while
    /// they wait for a pass, so the separation fills the time the solves
    /// leave a thread idle rather than slowing them. Returns the
    /// time the substep waits for it after `other`.
    pub(super) fn pushes_beside(&mut self, other: impl FnOnce() + Send) -> Duration {
        const CHUNK: usize = 256;
        let n = self.xs.len() - LANES;
        let mut push = std::mem::take(&mut self.push);
        push.resize(n, Vec2::ZERO);
        let chunks: Vec<Mutex<(usize, &mut [Vec2])>> = push
            .chunks_mut(CHUNK)
            .enumerate()
            .map(|(k, c)| Mutex::new((k * CHUNK, c)))
            .collect();
        let next = AtomicUsize::new(0);
        let me = &*self;
        // Claims and runs one chunk (`false` when none is left); each chunk
        // is one lock, taken once.
        let one = || {
            let k = next.fetch_add(1, Ordering::Relaxed);
            let Some(chunk) = chunks.get(k) else {
                return false;
            };
            let mut guard = chunk.lock().unwrap();
            let (first, out) = &mut *guard;
            for (j, o) in out.iter_mut().enumerate() {
                *o = me.push_on(*first + j);
            }
            true
        };
        // The grid stages' crews run chunks while they wait for a pass.
        let (after, ()) = rayon::join(
            || {
                crew::with_side_work(&one, other);
                let t = Instant::now();
                while one() {}
                t
            },
            || {
                while one() {
                    rayon::yield_now();
                }
            },
        );
        drop(chunks);
        self.push = push;
        after.elapsed()
    }

    /// The push on the sorted particle `i`.
    #[inline]
    fn push_on(&self, i: usize) -> Vec2 {
        let (nx, ny, origin, inv, d0) = (self.nx, self.ny, self.origin, self.inv, self.d0);
        let (start, xs, ys) = (&self.start, &self.xs, &self.ys);
        let d2 = d0 * d0;
        let at = |k: usize| Vec2::new(xs[k], ys[k]);
        let p = at(i);
        // The cells the disc of radius d0 touches (2 × 2 at the
        // seeding spacing of 4 per cell).
        let lo = (p - origin - d0) * inv;
        let hi = (p - origin + d0) * inv;
        let (a, b) = (cell_index(lo.x, nx - 1), cell_index(hi.x, nx - 1));
        let (c, e) = (cell_index(lo.y, ny - 1), cell_index(hi.y, ny - 1));
        // Candidates within d0 are listed without a branch, LANES
        // at a time (a packed distance test, then its hit lanes
        // stored through `COMPACT`), then pushed in the same order:
        // the 1-in-7 hit test would mispredict, and the square root
        // is only taken for hits.
        let mut hits = [0u32; HITS + LANES];
        let mut n_hits = 0;
        let mut s = Vec2::ZERO;
        let (px, py, r2) = (f32x4::splat(p.x), f32x4::splat(p.y), f32x4::splat(d2));
        for j in c..=e {
            let (first, end) = (start[j * nx + a] as usize, start[j * nx + b + 1] as usize);
            for k0 in (first..end).step_by(LANES) {
                // Lanes past the row's end read the next particles
                // (or the padding) and are masked off.
                let len = (end - k0).min(LANES);
                let load =
                    |v: &[f32]| f32x4::from(<[f32; LANES]>::try_from(&v[k0..k0 + LANES]).unwrap());
                let (dx, dy) = (px - load(xs), py - load(ys));
                // As `(p - q).length_squared() < d2`: x² + y², in that order.
                let near = (dx * dx + dy * dy).cmp_lt(r2).move_mask() as usize;
                let me = i.wrapping_sub(k0);
                let own = ((me < LANES) as usize) << (me & (LANES - 1));
                let m = near & ((1 << len) - 1) & !own;
                let (lanes, count) = &COMPACT[m];
                for (h, &l) in hits[n_hits..n_hits + LANES].iter_mut().zip(lanes) {
                    *h = k0 as u32 + l;
                }
                n_hits += *count as usize;
                if n_hits >= HITS {
                    push_of(&mut s, p, i, &hits[..n_hits], &at, d0);
                    n_hits = 0;
                }
            }
        }
        push_of(&mut s, p, i, &hits[..n_hits], &at, d0);
        s
    }
}

impl FlipSolver {
    /// Moves the particles by `push`; walls and the container take the
    /// move as they take an advection.
    fn push_through_walls(&mut self, push: &[Vec2]) {
        let n = push.len();
        let (walls, container, skin) = (&self.boundaries, self.params.container, self.skin());
        let dt = self.stats.last_dt.max(f32::MIN_POSITIVE);
        let parts = &mut self.particles;
        parts.pos[..n]
            .par_iter_mut()
            .zip(parts.vel[..n].par_iter_mut())
            .with_min_len(512)
            .enumerate()
            .for_each(|(i, (x, v))| {
                if push[i] == Vec2::ZERO {
                    return;
                }
                let (y, w) = walls.resolve(*x, *x + push[i], *v, dt);
                (*x, *v) = contain(container, skin, y, w);
            });
    }
}
