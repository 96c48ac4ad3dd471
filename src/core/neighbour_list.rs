//! Per-substep neighbour lists: for each particle, the sorted indices of the
//! particles within a reach of it (itself included), gathered once from the
//! [`NeighbourGrid`]'s candidate rows and read by every iteration of a pass
//! that repeats within the substep.
//!
//! A grid row of candidates is rounded out to whole cells and then to whole
//! lane chunks: about 70 lanes per particle for some 20 neighbours at
//! `h = 2.5` spacings. A list holds only the pairs within the reach, so an
//! iteration reads about a third as many lanes (at the price of a gather).
//!
//! Lists are kept per fixed chunk of particles (not per thread), each
//! chunk's indices in one buffer padded by a lane chunk: the build is a
//! gather and its result does not depend on the thread count.

use crate::core::grid::NeighbourGrid;
use crate::core::lanes::L;
use glam::Vec2;
use rayon::prelude::*;

/// Particles per list chunk (the unit of parallel work of the build).
const PARTICLES_PER_CHUNK: usize = 512;

/// The lists of the last [`NeighbourList::build`].
#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    /// Per chunk of particles, their lists back to back, then `L` zeros (so
    /// a chunk of lanes read past a list's end stays in bounds).
    chunks: Vec<Vec<u32>>,
    /// Per particle, the range of its list in its chunk's buffer.
    span: Vec<(u32, u32)>,
}

// Every index in `chunks` (padding included) is below `span.len()`: the
// lists' readers rely on it to gather without bounds checks.

impl NeighbourList {
    /// Lists every particle `j` (sorted indices) with `|x_i − x_j|² < reach2`,
    /// `reach2` at most the grid's `h²`, in the grid's candidate order.
    pub fn build(&mut self, grid: &NeighbourGrid, pos: &[Vec2], reach2: f32) {
        let n = pos.len();
        let chunks = n.div_ceil(PARTICLES_PER_CHUNK);
        self.span.resize(n, (0, 0));
        self.chunks.resize_with(chunks, Vec::new);
        self.chunks.truncate(chunks);
        self.span
            .par_chunks_mut(PARTICLES_PER_CHUNK)
            .zip(self.chunks.par_iter_mut())
            .enumerate()
            .for_each(|(c, (span, list))| {
                list.clear();
                let mut cur = 0usize;
                for (k, s) in span.iter_mut().enumerate() {
                    let xi = pos[c * PARTICLES_PER_CHUNK + k];
                    let begin = cur;
                    let rows = grid.near_ranges(xi);
                    let total: usize = rows.iter().map(|r| r.len()).sum();
                    if list.len() < cur + total {
                        list.resize(cur + total, 0);
                    }
                    for rg in rows {
                        // Branch-free compaction: every candidate is written,
                        // the cursor moves past those within reach.
                        let row = &pos[rg.clone()];
                        for (j, x) in rg.zip(row) {
                            let inside = (*x - xi).length_squared() < reach2;
                            list[cur] = j as u32;
                            cur += inside as usize;
                        }
                    }
                    *s = (begin as u32, cur as u32);
                }
                list.truncate(cur);
                list.resize(cur + L, 0);
            });
    }

    /// Particle `i`'s list buffer and its range there (read lanes past the
    /// range end only under a mask: the buffer is padded by `L`).
    #[inline(always)]
    pub fn of(&self, i: usize) -> (&[u32], usize, usize) {
        let (a, b) = self.span[i];
        (
            &self.chunks[i / PARTICLES_PER_CHUNK],
            a as usize,
            b as usize,
        )
    }

    /// Calls `f(j, x_i − x_j, r²)` for every other listed particle `j` of
    /// particle `i`, in the grid's candidate order: with `pos` the positions of
    /// the build, the calls of [`NeighbourGrid::for_each_neighbour`] at the
    /// build's reach, bit for bit.
    #[inline]
    pub fn for_each_neighbour(&self, pos: &[Vec2], i: usize, mut f: impl FnMut(usize, Vec2, f32)) {
        let xi = pos[i];
        let (buf, a, b) = self.of(i);
        for &j in &buf[a..b] {
            let j = j as usize;
            if j != i {
                let d = xi - pos[j];
                f(j, d, d.length_squared());
            }
        }
    }

    /// Particles of the last build: every listed index is below it.
    pub fn particles(&self) -> usize {
        self.span.len()
    }

    /// Pairs listed (each particle's own included).
    pub fn pairs(&self) -> usize {
        self.span.iter().map(|&(a, b)| (b - a) as usize).sum()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.span.capacity() * 8 + self.chunks.iter().map(|c| c.capacity() * 4).sum::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lanes::testing::{rng, sorted_crowd};

    #[test]
    fn lists_hold_exactly_the_pairs_within_reach_in_candidate_order() {
        let mut rnd = rng(99);
        let h = 0.05;
        let (g, pos) = sorted_crowd(2000, h, &mut rnd);
        let mut list = NeighbourList::default();
        let reach2 = (0.9 * h) * (0.9 * h);
        list.build(&g, &pos, reach2);
        for (i, &xi) in pos.iter().enumerate() {
            let mut expect = Vec::new();
            g.for_each_near(xi, |j| {
                if (pos[j] - xi).length_squared() < reach2 {
                    expect.push(j as u32);
                }
            });
            let (buf, a, b) = list.of(i);
            assert_eq!(&buf[a..b], &expect[..], "particle {i}");
            assert!(buf.len() >= b + L, "padding of particle {i}");
        }
        assert_eq!(list.pairs(), {
            let mut t = 0;
            for &xi in &pos {
                g.for_each_near(xi, |j| {
                    t += ((pos[j] - xi).length_squared() < reach2) as usize
                });
            }
            t
        });
    }
}
