//! The substep's pair list: each particle's neighbours with `m ∇W_ij`,
//! filled block by block in parallel by the `density` pass (each block of
//! [`BLOCK`] particles owns its run: no counting pass, no shared writes) and
//! streamed by every iteration of both solves.

use glam::Vec2;

/// Particles per block of the parallel pair-list fill.
pub(super) const BLOCK: usize = 512;

/// One block's pairs: neighbour index and `m ∇W_ij` (kg/m⁴).
#[derive(Default)]
pub(super) struct PairBlock {
    pub(super) j: Vec<u32>,
    pub(super) g: Vec<Vec2>,
}

/// The substep's pair list, filled block by block in parallel (each block of
/// [`BLOCK`] particles owns its run): no counting pass, no shared writes.
#[derive(Default)]
pub(super) struct PairList {
    pub(super) blocks: Vec<PairBlock>,
    /// Particle `i`'s pairs: `range[i]` within block `i / BLOCK`.
    pub(super) range: Vec<(u32, u32)>,
}

impl PairList {
    #[inline(always)]
    pub(super) fn of(&self, i: usize) -> (&[u32], &[Vec2]) {
        let (a, e) = self.range[i];
        let b = &self.blocks[i / BLOCK];
        (&b.j[a as usize..e as usize], &b.g[a as usize..e as usize])
    }

    pub(super) fn memory_bytes(&self) -> usize {
        self.range.capacity() * 8
            + self
                .blocks
                .iter()
                .map(|b| b.j.capacity() * 4 + b.g.capacity() * 8)
                .sum::<usize>()
    }
}
