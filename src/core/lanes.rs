//! Neighbour candidates eight at a time: structs-of-arrays copies of the
//! particles (padded by a chunk) and the masks and selects that let a pair
//! loop run branch-free over a sorted candidate row (Clavet's and the
//! position-based solver's passes).

use crate::core::par;
use glam::Vec2;

/// Lanes per chunk: candidates are processed eight at a time with one
/// accumulator per lane (summed in a fixed order at the end), so the compiler
/// vectorises the pair arithmetic without reassociating float sums, and results
/// stay bit-identical whatever the thread count.
pub const L: usize = 8;

/// `lanes[..][i] = f(i)` for the `n` particles, and a chunk of padding.
pub fn fill_lanes(lanes: &mut [Vec<f32>; 4], f: impl Fn(usize) -> [f32; 4] + Sync, n: usize) {
    use rayon::prelude::*;
    for l in lanes.iter_mut() {
        l.resize(n + L, 0.0);
    }
    let [a, b, c, d] = lanes;
    a[..n]
        .par_iter_mut()
        .zip(b[..n].par_iter_mut())
        .zip(c[..n].par_iter_mut().zip(d[..n].par_iter_mut()))
        .with_min_len(par::MIN_LEN)
        .enumerate()
        .for_each(|(i, ((a, b), (c, d)))| [*a, *b, *c, *d] = f(i));
}

/// `LIVE[n]`: the first `n` lanes all ones, the rest zero (a bit mask, so
/// the selects below are exact and vectorise).
const LIVE: [[u32; L]; L + 1] = {
    let mut t = [[0u32; L]; L + 1];
    let mut n = 0;
    while n <= L {
        let mut k = 0;
        while k < n {
            t[n][k] = u32::MAX;
            k += 1;
        }
        n += 1;
    }
    t
};

/// `a` in the lanes of `m`, `b` elsewhere.
#[inline(always)]
pub fn select(m: u32, a: f32, b: f32) -> f32 {
    f32::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// The live-lane mask of the chunk from `base` of a row ending at `end`.
#[inline(always)]
pub fn live(base: usize, end: usize) -> &'static [u32; L] {
    &LIVE[(end - base).min(L)]
}

/// The chunk of `L` lanes from `base` (in bounds: the lanes are padded).
#[inline(always)]
pub fn chunk(v: &[f32], base: usize) -> &[f32; L] {
    v[base..base + L].try_into().expect("padded lanes")
}

/// Offsets to the candidates `base..min(base + L, end)`; lanes past `end`
/// get `(far, 0)`, beyond `h`, so they contribute nothing.
#[inline(always)]
pub fn lane_offsets(
    lx: &[f32],
    ly: &[f32],
    base: usize,
    end: usize,
    xi: Vec2,
    far: f32,
) -> ([f32; L], [f32; L]) {
    let (xs, ys, m) = (chunk(lx, base), chunk(ly, base), live(base, end));
    let (mut dx, mut dy) = ([0.0; L], [0.0; L]);
    for k in 0..L {
        dx[k] = select(m[k], xs[k] - xi.x, far);
        dy[k] = select(m[k], ys[k] - xi.y, 0.0);
    }
    (dx, dy)
}

/// Test fixtures of the lane kernels' checks against plain pair loops.
#[cfg(test)]
pub(crate) mod testing {
    use crate::core::grid::NeighbourGrid;
    use glam::Vec2;

    /// A xorshift generator of numbers in [0, 1].
    pub(crate) fn rng(seed: u32) -> impl FnMut() -> f32 {
        let mut s = seed;
        move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        }
    }

    /// `n` random particles in a 1 m × 0.5 m box, sorted by the grid of
    /// cell `h` that is returned with them.
    pub(crate) fn sorted_crowd(
        n: usize,
        h: f32,
        rnd: &mut impl FnMut() -> f32,
    ) -> (NeighbourGrid, Vec<Vec2>) {
        let raw: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd(), rnd() * 0.5)).collect();
        let mut g = NeighbourGrid::default();
        g.build(Vec2::ZERO, Vec2::new(1.0, 0.5), h, &raw, |_| false);
        let mut pos = raw;
        g.permute(&mut pos, &mut Vec::new());
        (g, pos)
    }
}
