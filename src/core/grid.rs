//! Uniform neighbour grid built by counting sort.
//!
//! Cells are `h` tall and `h/2` wide (at least). A particle's neighbours lie
//! in the three rows of cells around it, and in each row within the cells
//! covering `[x − h, x + h]`, so no pair is missed; a row's cells are one
//! contiguous index range. This visits ~6.75 h² of candidates instead of the
//! 9 h² of a 3 × 3 search with square h-wide cells, and keeps the inner loop long.
//! After [`NeighbourGrid::build`] the caller reorders its particle arrays with
//! [`NeighbourGrid::permute`]: particles of one cell are then contiguous, and a
//! row of three cells is one contiguous index range (good for caches, no lists).
//! The counting sort (`CellSort`, shared with the FLIP solver) runs over
//! chunks of particles in parallel; being stable, its order is the same for
//! any chunking, so for any thread count.

use glam::Vec2;
use rayon::prelude::*;

/// Most cells the grid will allocate; a larger domain gets wider cells.
const MAX_CELLS: usize = 1 << 24;

/// The neighbour grid. Index ranges refer to the *sorted* particle order.
#[derive(Debug, Clone, Default)]
pub struct NeighbourGrid {
    origin: Vec2,
    inv_cell: Vec2,
    cell: f32,
    h: f32,
    nx: usize,
    ny: usize,
    /// `cell_start[c]..cell_start[c + 1]` are the particles of cell `c`.
    cell_start: Vec<u32>,
    cell_of: Vec<u32>,
    order: Vec<u32>,
    alive: usize,
    sorter: CellSort,
}

impl NeighbourGrid {
    /// Sorts `pos` into cells of width ≥ `h` covering `[min, max]` (particles
    /// outside are clamped into the border cells). `dead(i)` marks particles to
    /// drop: they sort last and are cut off by [`Self::permute`].
    pub fn build(
        &mut self,
        min: Vec2,
        max: Vec2,
        h: f32,
        pos: &[Vec2],
        dead: impl Fn(usize) -> bool + Sync,
    ) {
        let ext = (max - min).max(Vec2::splat(h));
        let mut cell = h;
        loop {
            // In f64: a huge domain's cell counts would overflow usize.
            let nx = (ext.x as f64 / (0.5 * cell as f64)).ceil().max(1.0);
            let ny = (ext.y as f64 / cell as f64).ceil().max(1.0);
            if nx * ny <= MAX_CELLS as f64 {
                self.nx = nx as usize;
                self.ny = ny as usize;
                break;
            }
            cell *= 2.0;
        }
        self.origin = min;
        self.cell = cell;
        self.h = cell;
        self.inv_cell = Vec2::new(2.0 / cell, 1.0 / cell);
        let n = pos.len();
        let cells = self.nx * self.ny;
        self.cell_of.resize(n, 0);
        let (origin, inv, nx, ny) = (self.origin, self.inv_cell, self.nx, self.ny);
        self.cell_of
            .par_iter_mut()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(i, c)| {
                *c = if dead(i) || !pos[i].is_finite() {
                    DEAD
                } else {
                    let g = (pos[i] - origin) * inv;
                    let cx = (g.x.max(0.0) as usize).min(nx - 1);
                    let cy = (g.y.max(0.0) as usize).min(ny - 1);
                    (cy * nx + cx) as u32
                };
            });
        self.alive = self
            .sorter
            .count(&self.cell_of, cells, &mut self.cell_start);
        self.sorter.place(&self.cell_of, &mut self.order);
    }

    pub(crate) fn order_len(&self) -> usize {
        self.order.len()
    }

    /// Number of particles kept by the last build.
    pub fn alive(&self) -> usize {
        self.alive
    }

    /// Reorders `data` into cell order and drops the dead particles.
    pub fn permute<T: Copy + Send + Sync + Default>(
        &self,
        data: &mut Vec<T>,
        scratch: &mut Vec<T>,
    ) {
        permute(&self.order, self.alive, data, scratch);
    }

    /// Calls `f(j)` for each particle `j` (sorted index) that may lie within `h`
    /// of `p`. The caller filters by distance.
    #[inline]
    pub fn for_each_near(&self, p: Vec2, mut f: impl FnMut(usize)) {
        let g = (p - self.origin) * self.inv_cell;
        let cy = (g.y.max(0.0) as usize).min(self.ny - 1);
        let reach = self.h * self.inv_cell.x;
        let x0 = ((g.x - reach).max(0.0) as usize).min(self.nx - 1);
        let x1 = ((g.x + reach).max(0.0) as usize).min(self.nx - 1);
        for y in cy.saturating_sub(1)..=(cy + 1).min(self.ny - 1) {
            let row = y * self.nx;
            let a = self.cell_start[row + x0] as usize;
            let b = self.cell_start[row + x1 + 1] as usize;
            for j in a..b {
                f(j);
            }
        }
    }

    /// The (up to three) contiguous sorted-index ranges that may hold particles
    /// within `h` of `p`, one per row (missing rows are empty ranges): the form
    /// for branch-free inner loops over slices, which the compiler vectorises.
    #[inline(always)]
    pub fn near_ranges(&self, p: Vec2) -> [std::ops::Range<usize>; 3] {
        let g = (p - self.origin) * self.inv_cell;
        let cy = (g.y.max(0.0) as usize).min(self.ny - 1);
        let reach = self.h * self.inv_cell.x;
        let x0 = ((g.x - reach).max(0.0) as usize).min(self.nx - 1);
        let x1 = ((g.x + reach).max(0.0) as usize).min(self.nx - 1);
        let row = |y: usize| {
            let r = y * self.nx;
            self.cell_start[r + x0] as usize..self.cell_start[r + x1 + 1] as usize
        };
        [
            if cy > 0 { row(cy - 1) } else { 0..0 },
            row(cy),
            if cy + 1 < self.ny { row(cy + 1) } else { 0..0 },
        ]
    }

    /// Calls `f(j, x_i − x_j, r²)` for every other particle `j` within `h`
    /// (`h2 = h²`) of particle `i` (sorted indices).
    #[inline]
    pub fn for_each_neighbour(
        &self,
        pos: &[Vec2],
        i: usize,
        h2: f32,
        mut f: impl FnMut(usize, Vec2, f32),
    ) {
        let xi = pos[i];
        self.for_each_near(xi, |j| {
            let d = xi - pos[j];
            let r2 = d.length_squared();
            if j != i && r2 < h2 {
                f(j, d, r2);
            }
        });
    }

    /// Bytes held by the grid's buffers.
    pub fn memory_bytes(&self) -> usize {
        (self.cell_start.capacity() + self.cell_of.capacity() + self.order.capacity()) * 4
            + self.sorter.memory_bytes()
    }

    /// Cell width actually used (≥ the requested `h`).
    pub fn cell_size(&self) -> f32 {
        self.cell
    }
}

/// Key of a particle that [`CellSort`] drops (sorted last).
pub(crate) const DEAD: u32 = u32::MAX;

/// Keys per chunk of the parallel counting sort, at least.
const KEYS_PER_CHUNK: usize = 8192;
/// Cells per block of the parallel prefix sum, at least.
const CELLS_PER_BLOCK: usize = 4096;

/// Stable counting sort of keys (cell indices) in two halves, parallel over
/// contiguous chunks of keys: [`Self::count`] gives each cell's range,
/// [`Self::place`] the order. A stable sort has one result, so the chunking
/// (by thread count) does not change it.
#[derive(Debug, Clone, Default)]
pub(crate) struct CellSort {
    /// Key ranges of the chunks.
    chunks: Vec<(usize, usize)>,
    /// Per chunk, one entry per cell (and the dead bucket): the chunk's key
    /// count, then (after `count`) the slot of its first key there.
    cursors: Vec<u32>,
}

impl CellSort {
    /// First half: `start[c]..start[c + 1]` will hold the keys of cell `c`
    /// (`start` gets `cells + 1` entries; `start[cells]` is where the dead
    /// keys begin). Returns the number of live keys.
    pub fn count(&mut self, keys: &[u32], cells: usize, start: &mut Vec<u32>) -> usize {
        let k = (keys.len() / KEYS_PER_CHUNK).clamp(1, rayon::current_num_threads().max(1));
        self.count_in(keys, cells, start, k)
    }

    fn count_in(&mut self, keys: &[u32], cells: usize, start: &mut Vec<u32>, k: usize) -> usize {
        let n = keys.len();
        let w = cells + 1;
        self.chunks.clear();
        self.chunks
            .extend((0..k).map(|i| (i * n / k, (i + 1) * n / k)));
        self.cursors.resize(k * w, 0);
        self.cursors
            .par_chunks_mut(w)
            .zip(self.chunks.par_iter())
            .for_each(|(hist, &(a, b))| {
                hist.fill(0);
                for &c in &keys[a..b] {
                    hist[if c == DEAD { cells } else { c as usize }] += 1;
                }
            });
        // Exclusive prefix over (cell, chunk): blocks of cells summed in
        // parallel, the block offsets serially, then each block's slots.
        start.clear();
        start.resize(w, 0);
        let blocks = w.div_ceil(CELLS_PER_BLOCK.max(w.div_ceil(4 * k)));
        let bw = w.div_ceil(blocks);
        let cur = &self.cursors;
        let totals: Vec<u32> = (0..blocks)
            .into_par_iter()
            .map(|b| {
                let (lo, hi) = (b * bw, ((b + 1) * bw).min(w));
                (0..k)
                    .map(|j| cur[j * w..][lo..hi].iter().sum::<u32>())
                    .sum()
            })
            .collect();
        let mut acc = 0;
        let offsets: Vec<u32> = totals
            .iter()
            .map(|t| {
                let o = acc;
                acc += t;
                o
            })
            .collect();
        struct Shared(*mut u32);
        // SAFETY: block `b` writes only the entries of its own cells (in
        // every chunk's row and in `start`); the pointers outlive the loop.
        unsafe impl Sync for Shared {}
        let (cp, sp) = (
            Shared(self.cursors.as_mut_ptr()),
            Shared(start.as_mut_ptr()),
        );
        let (cp, sp) = (&cp, &sp);
        (0..blocks).into_par_iter().for_each(|b| {
            let (lo, hi) = (b * bw, ((b + 1) * bw).min(w));
            let mut acc = offsets[b];
            for c in lo..hi {
                // SAFETY: see `Shared`; `c < w` and `j * w + c < k * w`.
                unsafe {
                    *sp.0.add(c) = acc;
                    for j in 0..k {
                        let e = cp.0.add(j * w + c);
                        let v = *e;
                        *e = acc;
                        acc += v;
                    }
                }
            }
        });
        start[cells] as usize
    }

    /// Second half, after [`Self::count`] on the same keys: the stable order
    /// (`order[slot] = key index`), dead keys last.
    pub fn place(&mut self, keys: &[u32], order: &mut Vec<u32>) {
        order.resize(keys.len(), 0);
        let w = self.cursors.len() / self.chunks.len().max(1);
        let cells = w - 1;
        struct Shared(*mut u32);
        // SAFETY: the cursors hand every key its own slot (the chunks' slots
        // of a cell are disjoint ranges), so no slot is written twice; the
        // pointer outlives the loop.
        unsafe impl Sync for Shared {}
        let out = Shared(order.as_mut_ptr());
        let out = &out;
        self.cursors
            .par_chunks_mut(w)
            .zip(self.chunks.par_iter())
            .for_each(|(cursor, &(a, b))| {
                for (i, &c) in keys.iter().enumerate().take(b).skip(a) {
                    let k = if c == DEAD { cells } else { c as usize };
                    // SAFETY: see `Shared`; slots are < `keys.len()`.
                    unsafe { *out.0.add(cursor[k] as usize) = i as u32 };
                    cursor[k] += 1;
                }
            });
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.cursors.capacity() * 4 + self.chunks.capacity() * 16
    }
}

/// Reorders `data` by `order` (a gather: `data'[i] = data[order[i]]`),
/// keeping the first `alive`; `scratch` becomes the old buffer.
pub(crate) fn permute<T: Copy + Send + Sync + Default>(
    order: &[u32],
    alive: usize,
    data: &mut Vec<T>,
    scratch: &mut Vec<T>,
) {
    if data.is_empty() {
        return;
    }
    scratch.resize(alive, T::default());
    let src = &*data;
    scratch
        .par_iter_mut()
        .with_min_len(1024)
        .enumerate()
        .for_each(|(i, s)| *s = src[order[i] as usize]);
    std::mem::swap(data, scratch);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_finds_every_pair_within_h() {
        // Pseudo-random points, brute force vs grid.
        let mut s = 12345u32;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        let mut pos: Vec<Vec2> = (0..2000).map(|_| Vec2::new(rnd() * 2.0, rnd())).collect();
        // A few outside the box: they are clamped into border cells, still found.
        pos.push(Vec2::new(-0.05, 0.5));
        pos.push(Vec2::new(2.03, 1.02));
        let h = 0.07;
        let mut g = NeighbourGrid::default();
        g.build(Vec2::ZERO, Vec2::new(2.0, 1.0), h, &pos, |_| false);
        let mut sorted = pos.clone();
        g.permute(&mut sorted, &mut Vec::new());
        for i in 0..sorted.len() {
            let mut found = 0;
            g.for_each_near(sorted[i], |j| {
                if j != i && sorted[i].distance(sorted[j]) < h {
                    found += 1;
                }
            });
            let brute = (0..sorted.len())
                .filter(|&j| j != i && sorted[i].distance(sorted[j]) < h)
                .count();
            assert_eq!(found, brute, "particle {i}");
        }
    }

    #[test]
    fn counting_sort_is_stable_and_the_same_for_any_chunking() {
        // Nearly sorted keys (as after a substep) with dead ones mixed in.
        let cells = 97;
        let mut s = 7u32;
        let keys: Vec<u32> = (0..20_000u32)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                if s.is_multiple_of(53) {
                    DEAD
                } else {
                    ((i * cells as u32) / 20_000 + s % 3).min(cells as u32 - 1)
                }
            })
            .collect();
        // Reference: a stable sort of the indices by key.
        let mut reference: Vec<u32> = (0..keys.len() as u32).collect();
        reference.sort_by_key(|&i| keys[i as usize]);
        let live = keys.iter().filter(|&&k| k != DEAD).count();
        for k in 1..=5 {
            let (mut sorter, mut start, mut order) = (CellSort::default(), Vec::new(), Vec::new());
            assert_eq!(sorter.count_in(&keys, cells, &mut start, k), live);
            sorter.place(&keys, &mut order);
            assert_eq!(order, reference, "{k} chunks");
            for c in 0..cells {
                let n = keys.iter().filter(|&&x| x == c as u32).count() as u32;
                assert_eq!(start[c + 1] - start[c], n, "cell {c}, {k} chunks");
            }
        }
    }

    #[test]
    fn dead_particles_are_dropped() {
        let pos: Vec<Vec2> = (0..10).map(|i| Vec2::new(i as f32 * 0.1, 0.0)).collect();
        let mut g = NeighbourGrid::default();
        g.build(Vec2::ZERO, Vec2::ONE, 0.1, &pos, |i| i % 3 == 0);
        let mut ids: Vec<u32> = (0..10).collect();
        g.permute(&mut ids, &mut Vec::new());
        assert_eq!(ids.len(), 6);
        assert!(ids.iter().all(|i| i % 3 != 0));
    }
}
