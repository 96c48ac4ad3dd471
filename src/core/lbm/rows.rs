//! The row kernel: one output row of the fused pull-stream + collide step,
//! in chunks of 8 (AVX2) or 16 (AVX-512) nodes with the same arithmetic per
//! lane in every build, and the per-row statistics it accumulates.

// Index loops over the nine links and the row's nodes are the kernel's form.
#![allow(clippy::needless_range_loop)]

use super::*;

/// Nodes per chunk of the row kernel: one AVX-512 register of f32, or two
/// AVX2 registers (the AVX2 build runs 8-node chunks: 16 would spill).
pub(super) const L512: usize = 16;
pub(super) const L: usize = 8;
/// Nodes ahead that the clean chunks prefetch on each source stream.
pub(super) const PREFETCH: usize = 64;

/// The input slices of one output row (all `width` long, already shifted so
/// that index `i` is node `x = i + 1`'s source for each link).
pub(super) struct RowIn<'a> {
    pub(super) src: [&'a [f32]; 9],
    pub(super) own: [&'a [f32]; 9],
    pub(super) mask: [&'a [u8]; 9],
    pub(super) wall: [(&'a [f32], &'a [f32]); 9],
    pub(super) me: &'a [u8],
    /// Nodes re-done by the interpolated-wall fix-up (left out of the stats).
    pub(super) linked: &'a [u8],
    pub(super) ref_rho: f32,
    /// Edge columns (left, right) that a fix-up rewrites: left out of the stats.
    pub(super) fixed: [bool; 2],
    /// Whether clean chunks store ρ and u (see [`LbmSolver::advance`]).
    pub(super) fields: bool,
}

/// The read-only state every output row pulls from.
pub(super) struct Sources<'a> {
    pub(super) f: &'a [f32],
    pub(super) solid: &'a [u8],
    pub(super) link_node: &'a [u8],
    pub(super) wall: (&'a [f32], &'a [f32]),
    pub(super) wp: usize,
    pub(super) w: usize,
    pub(super) ref_rho: f32,
    pub(super) fixed: [bool; 2],
    pub(super) fields: bool,
}

impl<'a> Sources<'a> {
    /// The input slices of output row `y` (1 ..= height).
    pub(super) fn row(&self, y: usize) -> RowIn<'a> {
        let (wp, w, f, solid) = (self.wp, self.w, self.f, self.solid);
        // Source slices: lane q of node x pulls from (x − cx, y − cy).
        let shifted = |q: usize| {
            let (cx, cy) = C[q];
            ((y as i32 - cy) as usize * wp + 1).wrapping_sub(cx as isize as usize)
        };
        RowIn {
            src: std::array::from_fn(|q| {
                let (cx, cy) = C[q];
                let sy = (y as i32 - cy) as usize;
                let o = at(wp, sy, q, 1).wrapping_sub(cx as isize as usize);
                &f[o..o + w]
            }),
            own: std::array::from_fn(|q| {
                let o = at(wp, y, q, 1);
                &f[o..o + w]
            }),
            mask: std::array::from_fn(|q| &solid[shifted(q)..shifted(q) + w]),
            wall: std::array::from_fn(|q| {
                let o = shifted(q);
                (&self.wall.0[o..o + w], &self.wall.1[o..o + w])
            }),
            me: &solid[y * wp + 1..y * wp + 1 + w],
            linked: &self.link_node[y * wp + 1..y * wp + 1 + w],
            ref_rho: self.ref_rho,
            fixed: self.fixed,
            fields: self.fields,
        }
    }
}

impl RowIn<'_> {
    /// No solid source, no solid or linked node in `base..base + n`: the
    /// chunk is a plain pull (masks read eight bytes at a time; `n` is a
    /// multiple of 8).
    #[inline(always)]
    pub(super) fn clean(&self, base: usize, n: usize) -> bool {
        // SAFETY: `row_body` checked that every mask is `w` long and keeps
        // `base + n ≤ w`.
        let word = |s: &[u8], b: usize| u64::from_le_bytes(unsafe { at_unchecked(s, b) });
        let mut any = 0u64;
        for b in (base..base + n).step_by(8) {
            any |= word(self.me, b) | word(self.linked, b);
            for m in &self.mask {
                any |= word(m, b);
            }
        }
        any == 0
    }
}

/// Running statistics of fluid nodes, added in a fixed order.
#[derive(Debug, Clone, Copy)]
pub(super) struct NodeStats {
    pub(super) mass: f64,
    pub(super) min: f32,
    pub(super) max_num2: f32,
    pub(super) max_speed2: f32,
    pub(super) nonfinite: u32,
    pub(super) fluid: u32,
}

impl Default for NodeStats {
    fn default() -> Self {
        Self {
            mass: 0.0,
            min: f32::INFINITY,
            max_num2: 0.0,
            max_speed2: 0.0,
            nonfinite: 0,
            fluid: 0,
        }
    }
}

/// [`NodeStats`] per lane: branch-free accumulation in the row kernel,
/// folded into one [`NodeStats`] in lane order at the row's end.
#[derive(Debug, Clone, Copy)]
pub(super) struct LaneStats<const N: usize> {
    pub(super) mass: [f64; N],
    pub(super) min: [f32; N],
    pub(super) max_num2: [f32; N],
    pub(super) max_speed2: [f32; N],
    pub(super) nonfinite: [u32; N],
    pub(super) fluid: [u32; N],
}

impl<const N: usize> LaneStats<N> {
    pub(super) fn new() -> Self {
        Self {
            mass: [0.0; N],
            min: [f32::INFINITY; N],
            max_num2: [0.0; N],
            max_speed2: [0.0; N],
            nonfinite: [0; N],
            fluid: [0; N],
        }
    }

    /// Adds lane `l` when `counted` (as [`NodeStats::add`], without branches).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn add(
        &mut self,
        l: usize,
        counted: bool,
        r: f32,
        u: f32,
        v: f32,
        swe: bool,
        g_eq: f32,
    ) {
        let finite = r.is_finite() & u.is_finite() & v.is_finite();
        let ok = counted & finite;
        self.fluid[l] += counted as u32;
        self.nonfinite[l] += (counted & !finite) as u32;
        self.mass[l] += if ok { r as f64 } else { 0.0 };
        self.min[l] = self.min[l].min(if ok { r } else { f32::INFINITY });
        let s2 = u * u + v * v;
        let n2 = if swe {
            if r > 0.0 {
                s2 / (g_eq * r)
            } else {
                f32::INFINITY
            }
        } else {
            3.0 * s2
        };
        self.max_speed2[l] = self.max_speed2[l].max(if ok { s2 } else { 0.0 });
        self.max_num2[l] = self.max_num2[l].max(if ok { n2 } else { 0.0 });
    }

    pub(super) fn fold(&self, into: &mut NodeStats) {
        for l in 0..N {
            into.mass += self.mass[l];
            into.min = into.min.min(self.min[l]);
            into.max_num2 = into.max_num2.max(self.max_num2[l]);
            into.max_speed2 = into.max_speed2.max(self.max_speed2[l]);
            into.nonfinite += self.nonfinite[l];
            into.fluid += self.fluid[l];
        }
    }
}

impl NodeStats {
    #[inline(always)]
    pub(super) fn add(&mut self, r: f32, u: f32, v: f32, swe: bool, g_eq: f32) {
        self.fluid += 1;
        if !(r.is_finite() && u.is_finite() && v.is_finite()) {
            self.nonfinite += 1;
            return;
        }
        self.mass += r as f64;
        self.min = self.min.min(r);
        let s2 = u * u + v * v;
        self.max_speed2 = self.max_speed2.max(s2);
        // (|u| / c)²: c² = 1/3 (NS) or g'h (shallow water).
        let n2 = if swe {
            if r > 0.0 {
                s2 / (g_eq * r)
            } else {
                f32::INFINITY
            }
        } else {
            3.0 * s2
        };
        self.max_num2 = self.max_num2.max(n2);
    }

    pub(super) fn merge(&mut self, o: &NodeStats) {
        self.mass += o.mass;
        self.min = self.min.min(o.min);
        self.max_num2 = self.max_num2.max(o.max_num2);
        self.max_speed2 = self.max_speed2.max(o.max_speed2);
        self.nonfinite += o.nonfinite;
        self.fluid += o.fluid;
    }
}

/// One output row: pull with bounce-back, collide, store. Nodes go in
/// chunks of `L` through fixed-size local arrays, so the compiler vectorises
/// across nodes; the last chunk is moved back to end at the row's end (it
/// recomputes a few nodes, with identical results).
#[allow(clippy::too_many_arguments)]
pub(super) fn row_kernel<const SWE: bool, const TRT: bool, const SMAG: bool, const MOVING: bool>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
) -> NodeStats {
    #[cfg(target_arch = "x86_64")]
    {
        use crate::core::par::{SimdLevel, simd};
        match simd() {
            // SAFETY: the CPU supports AVX-512F/VL (checked at run time).
            SimdLevel::Avx512 => {
                return unsafe {
                    row_avx512::<SWE, TRT, SMAG, MOVING>(inp, out, wp, rho, ux, uy, k)
                };
            }
            // SAFETY: the CPU supports AVX2 (checked at run time).
            SimdLevel::Avx2 => {
                return unsafe { row_avx2::<SWE, TRT, SMAG, MOVING>(inp, out, wp, rho, ux, uy, k) };
            }
            SimdLevel::None => {}
        }
    }
    row_body::<SWE, TRT, SMAG, MOVING, L>(inp, out, wp, rho, ux, uy, k)
}

/// `row_body` compiled for one instruction set with chunks of `$lanes` nodes.
macro_rules! simd_row {
    ($(#[$doc:meta])* $name:ident, $features:literal, $lanes:expr) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        #[allow(clippy::too_many_arguments)]
        pub(super) fn $name<const SWE: bool, const TRT: bool, const SMAG: bool, const MOVING: bool>(
            inp: &RowIn,
            out: &mut [f32],
            wp: usize,
            rho: &mut [f32],
            ux: &mut [f32],
            uy: &mut [f32],
            k: &Collide,
        ) -> NodeStats {
            row_body::<SWE, TRT, SMAG, MOVING, { $lanes }>(inp, out, wp, rho, ux, uy, k)
        }
    };
}
simd_row!(
    /// [`row_body`] in the AVX2 build.
    row_avx2, "avx2", L
);
simd_row!(
    /// [`row_body`] in the AVX-512 build: 32 vector registers keep the nine
    /// populations of a 16-node chunk (≈ 25 % faster than AVX2 at 128²).
    row_avx512, "avx2,avx512f,avx512vl", L512
);

/// `s[at..at + N]` as an array, without a bounds check.
///
/// # Safety
/// `at + N ≤ s.len()`.
#[inline(always)]
pub(super) unsafe fn at_unchecked<T: Copy, const N: usize>(s: &[T], at: usize) -> [T; N] {
    debug_assert!(at + N <= s.len());
    // SAFETY: in bounds by the caller's contract; `[T; N]` has `T`'s alignment.
    unsafe { std::ptr::read_unaligned(s.as_ptr().add(at) as *const [T; N]) }
}

/// `s[at..at + N] = v`, without a bounds check.
///
/// # Safety
/// `at + N ≤ s.len()`.
#[inline(always)]
pub(super) unsafe fn put_unchecked<T: Copy, const N: usize>(s: &mut [T], at: usize, v: [T; N]) {
    debug_assert!(at + N <= s.len());
    // SAFETY: in bounds by the caller's contract.
    unsafe { std::ptr::write_unaligned(s.as_mut_ptr().add(at) as *mut [T; N], v) }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn row_body<
    const SWE: bool,
    const TRT: bool,
    const SMAG: bool,
    const MOVING: bool,
    const L: usize,
>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
) -> NodeStats {
    let w = inp.me.len();
    // The clean chunks index without bounds checks on the strength of this.
    assert!(
        inp.src.iter().all(|s| s.len() == w)
            && inp.mask.iter().all(|m| m.len() == w)
            && inp.linked.len() == w
            && out.len() > 8 * wp + w
            && wp >= w + 2
            && [rho.len(), ux.len(), uy.len()].iter().all(|&n| n > w),
        "row kernel inputs of the wrong length"
    );
    let mut st = NodeStats::default();
    if w < L {
        let mut lanes = LaneStats::<1>::new();
        for i in 0..w {
            chunk::<SWE, TRT, SMAG, MOVING, false, 1>(
                inp, out, wp, rho, ux, uy, k, i, i, &mut lanes,
            );
        }
        lanes.fold(&mut st);
        return st;
    }
    let mut lanes = LaneStats::<L>::new();
    let mut i0 = 0;
    while i0 < w {
        let base = i0.min(w - L);
        // Most chunks see no solid node among the nine sources: they skip
        // the bounce-back selects (and their per-lane mask extraction).
        let edge = (inp.fixed[0] & (base == 0)) | (inp.fixed[1] & (base + L == w));
        if base == i0 && !edge && inp.clean(base, L) {
            chunk::<SWE, TRT, SMAG, MOVING, true, L>(
                inp, out, wp, rho, ux, uy, k, base, i0, &mut lanes,
            );
        } else {
            chunk::<SWE, TRT, SMAG, MOVING, false, L>(
                inp, out, wp, rho, ux, uy, k, base, i0, &mut lanes,
            );
        }
        i0 = base + L;
    }
    lanes.fold(&mut st);
    st
}

/// Nodes `base..base + N` of a row, through fixed-size arrays (no bounds
/// checks inside, so the lane loops vectorise).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn chunk<
    const SWE: bool,
    const TRT: bool,
    const SMAG: bool,
    const MOVING: bool,
    const CLEAN: bool,
    const N: usize,
>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
    base: usize,
    from: usize,
    st: &mut LaneStats<N>,
) {
    let arr = |s: &[f32]| -> [f32; N] { s[base..base + N].try_into().unwrap() };
    let mut fin = [[0.0f32; N]; 9];
    if CLEAN {
        // The hot path indexes without bounds checks (a third of its
        // instructions were compares and branches): `row_body` checked the
        // slice lengths once per row, and `base + N ≤ w`.
        for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
            // SAFETY: `inp.src[q]` is `w` long, `base + N ≤ w`.
            fin[q] = unsafe { at_unchecked(inp.src[q], base) };
            #[cfg(target_arch = "x86_64")]
            {
                // A prefetch never faults, so the address may pass the row's
                // end (`wrapping_add`: no out-of-bounds pointer arithmetic).
                let ahead = inp.src[q].as_ptr().wrapping_add(base + PREFETCH);
                // SAFETY: a prefetch is only a hint; nothing is dereferenced.
                unsafe {
                    use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
                    _mm_prefetch::<_MM_HINT_T0>(ahead as *const i8);
                }
            }
        });
        let mut fo = [[0.0f32; N]; 9];
        let (mut ro, mut uxo, mut uyo) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
        kernel::collide_lanes::<SWE, TRT, SMAG, N>(&fin, k, &mut fo, &mut ro, &mut uxo, &mut uyo);
        // SAFETY: `out` holds 9 rows of `wp ≥ w + 2`, the fields `wp`, and
        // `1 + base + N ≤ w + 1` (checked in `row_body`).
        unsafe {
            for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
                put_unchecked(out, q * wp + 1 + base, fo[q]);
            });
            // The fields are a tenth of a node's memory traffic; a batch of
            // steps stores them only in its last step. Chunks that a fix-up reads from
            // (edges, walls) take the other path, which always stores them.
            if inp.fields {
                put_unchecked(rho, 1 + base, ro);
                put_unchecked(ux, 1 + base, uxo);
                put_unchecked(uy, 1 + base, uyo);
            }
        }
        for l in 0..N {
            st.add(l, true, ro[l], uxo[l], uyo[l], SWE, k.g_eq);
        }
        return;
    }
    let own: [[f32; N]; 9] = std::array::from_fn(|q| arr(inp.own[q]));
    let mut r_own = [inp.ref_rho; N];
    if MOVING {
        for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
            for l in 0..N {
                r_own[l] += own[q][l];
            }
        });
    }
    for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
        let o = OPP[q];
        let (cx, cy) = cxy(q);
        let src = arr(inp.src[q]);
        let mask: &[u8; N] = inp.mask[q][base..base + N].try_into().unwrap();
        let (wx, wy) = if MOVING {
            (arr(inp.wall[q].0), arr(inp.wall[q].1))
        } else {
            ([0.0; N], [0.0; N])
        };
        for l in 0..N {
            // Half-way bounce-back: the population that left this node
            // towards the wall comes back reversed (+ the wall's momentum).
            let mut bb = own[o][l];
            if MOVING {
                bb += 6.0 * W[q] * r_own[l] * (cx * wx[l] + cy * wy[l]);
            }
            // Bitwise select (vectorises; the flags are 0 or 1).
            let m = (mask[l] as u32).wrapping_neg();
            fin[q][l] = f32::from_bits((bb.to_bits() & m) | (src[l].to_bits() & !m));
        }
    });
    let mut fo = [[0.0f32; N]; 9];
    let (mut ro, mut uxo, mut uyo) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
    kernel::collide_lanes::<SWE, TRT, SMAG, N>(&fin, k, &mut fo, &mut ro, &mut uxo, &mut uyo);
    let me: &[u8; N] = inp.me[base..base + N].try_into().unwrap();
    // All-ones for fluid lanes, zero for solid ones (bitwise selects below).
    let keep: [u32; N] = std::array::from_fn(|l| (me[l] == 0) as u32).map(u32::wrapping_neg);
    for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
        let dst: &mut [f32; N] = (&mut out[q * wp + 1 + base..q * wp + 1 + base + N])
            .try_into()
            .unwrap();
        for l in 0..N {
            dst[l] = f32::from_bits(fo[q][l].to_bits() & keep[l]);
        }
    });
    let put = |d: &mut [f32], v: &[f32; N], solid: f32| {
        let d: &mut [f32; N] = (&mut d[1 + base..1 + base + N]).try_into().unwrap();
        for l in 0..N {
            d[l] = f32::from_bits((v[l].to_bits() & keep[l]) | (solid.to_bits() & !keep[l]));
        }
    };
    put(rho, &ro, inp.ref_rho);
    put(ux, &uxo, 0.0);
    put(uy, &uyo, 0.0);
    // Statistics of the lanes this chunk owns (a moved-back last chunk
    // recomputes nodes the previous one counted).
    let w = inp.me.len();
    for l in 0..N {
        let i = base + l;
        let edge = (inp.fixed[0] & (i == 0)) | (inp.fixed[1] & (i + 1 == w));
        let counted = (i >= from) & (me[l] == 0) & (inp.linked[i] == 0) & !edge;
        st.add(l, counted, ro[l], uxo[l], uyo[l], SWE, k.g_eq);
    }
}
