//! The multigrid preconditioner of the accurate setting (McAdams, Sifakis &
//! Teran 2010): one geometric V-cycle per CG iteration, so the iterations to
//! a tolerance hardly grow with the resolution.
//!
//! A coarse cell is air (Dirichlet) when any of its 2 × 2 children is air,
//! else fluid when any child is fluid, else solid (Neumann); every level has
//! the fine level's 5-point operator over its own kinds. Restriction is the
//! transpose of the cell-centred bilinear prolongation (weights ¼ ¾ ¾ ¼ a
//! side, summing to 4 in 2D: the unit-stencil coarse operator then needs no
//! scaling). Red-black Gauss–Seidel smooths, red first before the coarse
//! correction and black first after, and the coarsest level takes symmetric
//! sweep pairs: the cycle is a fixed symmetric linear map, as CG needs. Each
//! colour's cells read only the other colour, so the sweeps are
//! bit-identical for any thread count.

use super::*;
use crate::core::crew::{self, Member};

/// Cells of a level below which its passes run on one thread (forking costs
/// more than the work).
const SERIAL_CELLS: usize = 8192;
/// Fewest rows per task of a parallel pass.
const ROWS_PER_TASK: usize = 8;
/// Coarsening stops once both sides are at most this many cells.
const COARSEST_SIDE: usize = 8;
/// Symmetric sweep pairs on the coarsest level.
const COARSEST_PAIRS: u32 = 16;

/// One level, stored with a ring of zero cells (one before, two after each
/// axis: a restriction's taps past an odd edge land there), so every pass
/// is branch-free: off the fluid the diagonal, its inverse, the mask and
/// every vector are 0.
#[derive(Debug, Clone, Default)]
struct Level {
    /// Interior size and the padded row stride `nx + 3`.
    nx: usize,
    ny: usize,
    w: usize,
    /// Unpadded kinds (what the next level coarsens).
    kind: Vec<u8>,
    /// Per interior row, the columns `[lo, hi)` holding fluid.
    span: Vec<(u32, u32)>,
    /// Interior rows `[lo, hi)` with any fluid.
    rows: (usize, usize),
    dg: Vec<f32>,
    inv: Vec<f32>,
    /// 1 on fluid cells with a neighbour that is not solid, else 0.
    m: Vec<f32>,
    b: Vec<f32>,
    x: Vec<f32>,
    r: Vec<f32>,
}

/// The hierarchy of the fine grid (level 0) and its coarsenings.
#[derive(Debug, Clone, Default)]
pub(crate) struct Multigrid {
    levels: Vec<Level>,
    /// The levels' vectors as the crew shares them (refreshed by every
    /// [`Multigrid::apply`]; kept so a V-cycle allocates nothing).
    bufs: Vec<Bufs>,
    /// A coarse level's operator flags while the hierarchy is built (kept
    /// so a build allocates nothing once the levels exist).
    flags: Vec<u8>,
    /// Red-black sweeps before and after each coarse correction.
    pub sweeps: u32,
}

/// Runs `f(j)` for the interior rows `[lo, hi)`: on the crew `m` in bands
/// of rows when the level is large, else as one serial pass (or inline, off
/// the crew).
fn for_rows(m: Option<&Member<'_>>, cells: usize, rows: (usize, usize), f: impl Fn(usize)) {
    for_chunks(m, cells, rows, |a, b| (a..b).for_each(&f));
}

/// Runs `f(a, b)` for consecutive row chunks `[a, b)` covering `[lo, hi)`:
/// on the crew `m` in bands when the level is large (chunks run at once),
/// else as one chunk in one serial pass (or inline, off the crew).
fn for_chunks(
    m: Option<&Member<'_>>,
    cells: usize,
    (lo, hi): (usize, usize),
    f: impl Fn(usize, usize),
) {
    let Some(m) = m else {
        return f(lo, hi);
    };
    let rows = crate::core::par::task_len(hi - lo, ROWS_PER_TASK);
    if cells < SERIAL_CELLS || rows >= hi - lo {
        m.single(|| f(lo, hi));
    } else {
        m.pass((hi - lo).div_ceil(rows), |t| {
            let a = lo + t * rows;
            f(a, (a + rows).min(hi))
        });
    }
}

/// A level's vectors as raw pointers: the crew's members share them, each
/// pass writing disjoint elements of one and reading others.
#[derive(Debug, Clone, Copy)]
struct Bufs {
    b: *mut f32,
    x: *mut f32,
    r: *mut f32,
    len: usize,
}
// SAFETY: every pass writes each element from one chunk only and reads no
// element another chunk of the pass writes (see the passes); the vectors
// outlive the crew.
unsafe impl Sync for Bufs {}
unsafe impl Send for Bufs {}

// Accessors, so closures capture the whole (`Sync`) struct, not a raw field.
impl Bufs {
    fn b(self) -> *mut f32 {
        self.b
    }
    fn x(self) -> *mut f32 {
        self.x
    }
    fn r(self) -> *mut f32 {
        self.r
    }
    fn len(self) -> usize {
        self.len
    }
}

/// The whole of a vector, read in a pass that does not write it.
///
/// # Safety
/// No chunk of the current pass writes `p[..len]`, and the slice does not
/// outlive the chunk.
#[inline(always)]
unsafe fn view<'a>(p: *const f32, len: usize) -> &'a [f32] {
    unsafe { std::slice::from_raw_parts(p, len) }
}

impl Level {
    fn memory_bytes(&self) -> usize {
        self.kind.capacity()
            + self.span.capacity() * 8
            + (self.dg.capacity()
                + self.inv.capacity()
                + self.m.capacity()
                + self.b.capacity()
                + self.x.capacity()
                + self.r.capacity())
                * 4
    }

    /// Padded index of interior cell `(i, j)`.
    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> usize {
        (j + 1) * self.w + i + 1
    }

    /// The level's operator from its kinds (`flags`: its operator flags;
    /// `dg`: the fine level's diagonal, with the surface's excess).
    fn set_operator(&mut self, flags: &[u8], dg: Option<&[f64]>) {
        let (nx, ny) = (self.nx, self.ny);
        self.w = nx + 3;
        let len = self.w * (ny + 3);
        for v in [
            &mut self.dg,
            &mut self.inv,
            &mut self.m,
            &mut self.b,
            &mut self.x,
            &mut self.r,
        ] {
            v.clear();
            v.resize(len, 0.0);
        }
        self.span.clear();
        for j in 0..ny {
            let row = &flags[j * nx..][..nx];
            let (mut lo, mut hi) = (nx, 0);
            for (i, &f) in row.iter().enumerate() {
                let d = dg.map_or(diag(f), |g| g[j * nx + i]) as f32;
                if f & SELF != 0 && d > 0.0 {
                    let c = (j + 1) * self.w + i + 1;
                    self.dg[c] = d;
                    self.inv[c] = 1.0 / d;
                    self.m[c] = 1.0;
                    lo = lo.min(i);
                    hi = i + 1;
                }
            }
            self.span.push(if hi > lo {
                (lo as u32, hi as u32)
            } else {
                (0, 0)
            });
        }
        let first = self.span.iter().position(|s| s.1 > s.0).unwrap_or(0);
        let last = self
            .span
            .iter()
            .rposition(|s| s.1 > s.0)
            .map_or(0, |j| j + 1);
        self.rows = (first, last.max(first));
    }

    fn cells(&self) -> usize {
        self.nx * self.ny
    }

    fn bufs(&mut self) -> Bufs {
        Bufs {
            b: self.b.as_mut_ptr(),
            x: self.x.as_mut_ptr(),
            r: self.r.as_mut_ptr(),
            len: self.b.len(),
        }
    }

    /// `r = b − A x` on the fluid cells (0 elsewhere stays 0).
    fn residual(&self, m: Option<&Member<'_>>, v: Bufs) {
        let w = self.w;
        for_rows(m, self.cells(), self.rows, |j| {
            let (lo, hi) = self.span[j];
            let (a, n) = (self.at(lo as usize, j), (hi - lo) as usize);
            // SAFETY: row `j`'s cells of `r` are written by this chunk only;
            // `b` and `x` are not written in this pass. As slices, the pass
            // vectorises.
            let (out, b, x) = unsafe {
                (
                    std::slice::from_raw_parts_mut(v.r().add(a), n),
                    view(v.b(), v.len()),
                    view(v.x(), v.len()),
                )
            };
            let (xl, xc, xr) = (&x[a - 1..][..n], &x[a..][..n], &x[a + 1..][..n]);
            let (xd, xu) = (&x[a - w..][..n], &x[a + w..][..n]);
            let (bc, m, dg) = (&b[a..][..n], &self.m[a..][..n], &self.dg[a..][..n]);
            for k in 0..n {
                let s = xl[k] + xr[k] + xd[k] + xu[k];
                out[k] = m[k] * (bc[k] - dg[k] * xc[k] + s);
            }
        });
    }

    /// One red-black half-sweep: cells with `(i + j) % 2 == colour` set to
    /// `(b + Σ x_n) / d`, reading only the other colour (0 off the fluid);
    /// `from_zero`: as if the other colour were 0 (the cycle's first sweep,
    /// so `x` needs no clearing: every span cell is written before it is read).
    fn half_sweep(&self, m: Option<&Member<'_>>, v: Bufs, colour: usize, from_zero: bool) {
        let (lo, hi) = self.rows;
        for_chunks(m, self.cells(), self.rows, |a, b| {
            for j in a..b {
                // A chunk's edge row next to another chunk: its neighbour
                // row's cells of this colour may be written meanwhile, so it
                // reads the other colour only.
                if (j == a && a > lo) || (j + 1 == b && b < hi) {
                    self.sweep_row_strided(v, j, colour, from_zero);
                } else {
                    self.sweep_row(v, j, colour, from_zero);
                }
            }
        });
    }

    /// Row `j` of a half-sweep, cell by cell of the colour.
    fn sweep_row_strided(&self, v: Bufs, j: usize, colour: usize, from_zero: bool) {
        let w = self.w;
        let (lo, hi) = (self.span[j].0 as usize, self.span[j].1 as usize);
        let base = self.at(0, j);
        let mut c = base + lo + (lo + j + colour) % 2;
        // SAFETY: `b` is not written in this pass.
        let b = unsafe { view(v.b(), v.len()) };
        while c < base + hi {
            // SAFETY: this half-sweep writes only cells of one colour, each
            // in one chunk's row, and reads only the other colour.
            unsafe {
                let x = v.x();
                let s = if from_zero {
                    0.0
                } else {
                    *x.add(c - 1) + *x.add(c + 1) + *x.add(c - w) + *x.add(c + w)
                };
                *x.add(c) = (b[c] + s) * self.inv[c];
            }
            c += 2;
        }
    }

    /// Row `j` of a half-sweep in blocks: the update computed for every
    /// cell of the block (contiguous, so it vectorises), then stored on the
    /// colour's cells only; the same sums in the same order as
    /// [`Self::sweep_row_strided`]. Only for a row whose neighbour rows no
    /// other chunk writes (it reads their cells of both colours).
    fn sweep_row(&self, v: Bufs, j: usize, colour: usize, from_zero: bool) {
        const BLOCK: usize = 64;
        let w = self.w;
        let (lo, hi) = (self.span[j].0 as usize, self.span[j].1 as usize);
        let base = self.at(0, j);
        // SAFETY: `b` is not written in this pass.
        let b = unsafe { view(v.b(), v.len()) };
        let mut t = [0.0f32; BLOCK];
        let mut k0 = lo;
        while k0 < hi {
            let n = (hi - k0).min(BLOCK);
            let c0 = base + k0;
            let (bc, inv) = (&b[c0..][..n], &self.inv[c0..][..n]);
            if from_zero {
                for k in 0..n {
                    t[k] = (bc[k] + 0.0) * inv[k];
                }
            } else {
                // SAFETY: rows j − 1 ..= j + 1 are this chunk's, written by
                // this task only, and not while these slices live.
                let (xl, xr, xd, xu) = unsafe {
                    let x = v.x() as *const f32;
                    (
                        std::slice::from_raw_parts(x.add(c0 - 1), n),
                        std::slice::from_raw_parts(x.add(c0 + 1), n),
                        std::slice::from_raw_parts(x.add(c0 - w), n),
                        std::slice::from_raw_parts(x.add(c0 + w), n),
                    )
                };
                for k in 0..n {
                    let s = xl[k] + xr[k] + xd[k] + xu[k];
                    t[k] = (bc[k] + s) * inv[k];
                }
            }
            let mut k = (k0 + j + colour) % 2;
            while k < n {
                // SAFETY: as above; the colour's cells of row `j`.
                unsafe { *v.x().add(c0 + k) = t[k] };
                k += 2;
            }
            k0 += n;
        }
    }
}

impl Multigrid {
    pub fn memory_bytes(&self) -> usize {
        self.levels.iter().map(Level::memory_bytes).sum()
    }

    /// The hierarchy for the fine grid's kinds and operator flags.
    pub fn build(&mut self, fine: &Poisson<'_>, fine_flags: &[u8], fine_dg: &[f64]) {
        let mut levels = std::mem::take(&mut self.levels);
        let mut flags = std::mem::take(&mut self.flags);
        let mut n = 0;
        let (mut nx, mut ny) = (fine.nx, fine.ny);
        loop {
            if levels.len() <= n {
                levels.push(Level::default());
            }
            let (done, rest) = levels.split_at_mut(n);
            let l = &mut rest[0];
            (l.nx, l.ny) = (nx, ny);
            if n == 0 {
                l.kind.clear();
                l.kind.extend_from_slice(fine.kind);
                l.set_operator(fine_flags, Some(fine_dg));
            } else {
                let p = &done[n - 1];
                coarsen(&p.kind, p.nx, p.ny, &mut l.kind, nx, ny);
                Poisson {
                    kind: &l.kind,
                    nx,
                    ny,
                    outside: fine.outside,
                    rows: (0, ny),
                }
                .flags(&mut flags);
                l.set_operator(&flags, None);
            }
            n += 1;
            if (nx <= COARSEST_SIDE && ny <= COARSEST_SIDE) || nx < 4 || ny < 4 {
                break;
            }
            (nx, ny) = (nx.div_ceil(2), ny.div_ceil(2));
        }
        levels.truncate(n);
        self.levels = levels;
        self.flags = flags;
    }

    /// `z = M⁻¹ r`: one V-cycle from zero, in f32 (a preconditioner needs
    /// no more; half the bytes per pass). `r` and `z` are the fine grid's
    /// (unpadded, f64); `z` is written on the fluid spans only. The cycle's
    /// passes run on one [`crew`] (a fork-join each would cost about what
    /// a fine pass computes).
    pub fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        let mut bufs = std::mem::take(&mut self.bufs);
        bufs.clear();
        bufs.extend(self.levels.iter_mut().map(Level::bufs));
        let (levels, sweeps) = (&self.levels, self.sweeps.max(1));
        let (l0, v0) = (&levels[0], bufs[0]);
        let (nx, w) = (l0.nx, l0.w);
        let zp = Zs(z.as_mut_ptr());
        crew::run(|m| {
            let m = Some(m);
            for_rows(m, l0.cells(), l0.rows, |j| {
                let (lo, hi) = (l0.span[j].0 as usize, l0.span[j].1 as usize);
                // SAFETY: row `j` of level 0's `b` is written by this chunk only.
                let b = unsafe {
                    std::slice::from_raw_parts_mut(v0.b().add((j + 1) * w + 1 + lo), hi - lo)
                };
                for (o, &v) in b.iter_mut().zip(&r[j * nx + lo..][..hi - lo]) {
                    *o = v as f32;
                }
            });
            cycle(m, levels, &bufs, 0, sweeps);
            for_rows(m, l0.cells(), l0.rows, |j| {
                let (lo, hi) = (l0.span[j].0 as usize, l0.span[j].1 as usize);
                let z = &zp;
                // SAFETY: row `j` of `z` is written by this chunk only; `x`
                // is not written in this pass.
                let (z, x) = unsafe {
                    (
                        std::slice::from_raw_parts_mut(z.0.add(j * nx + lo), hi - lo),
                        view(v0.x(), v0.len()),
                    )
                };
                for (o, &v) in z.iter_mut().zip(&x[(j + 1) * w + 1 + lo..][..hi - lo]) {
                    *o = v as f64;
                }
            });
        });
        self.bufs = bufs;
    }
}

/// `z`'s rows, written by the crew's chunks.
struct Zs(*mut f64);
// SAFETY: each row of `z` is written by one chunk only; `z` outlives the crew.
unsafe impl Sync for Zs {}

/// A coarse cell is air if any child is, else fluid if any child is, else solid.
fn coarsen(fine: &[u8], fx: usize, fy: usize, out: &mut Vec<u8>, nx: usize, ny: usize) {
    out.clear();
    out.resize(nx * ny, SOLID);
    for (jj, row) in out.chunks_mut(nx).enumerate() {
        for (ii, o) in row.iter_mut().enumerate() {
            let (mut air, mut fluid) = (false, false);
            for j in 2 * jj..(2 * jj + 2).min(fy) {
                for i in 2 * ii..(2 * ii + 2).min(fx) {
                    match fine[j * fx + i] {
                        AIR => air = true,
                        FLUID => fluid = true,
                        _ => {}
                    }
                }
            }
            *o = if air {
                AIR
            } else if fluid {
                FLUID
            } else {
                SOLID
            };
        }
    }
}

/// Level `k`'s `x` solved approximately for its `b` by a V-cycle from zero.
/// Once the levels are small, the rest of the cycle is one serial pass.
fn cycle(m: Option<&Member<'_>>, levels: &[Level], bufs: &[Bufs], k: usize, sweeps: u32) {
    let (this, v) = (&levels[k], bufs[k]);
    if let Some(crew) = m
        && this.cells() < SERIAL_CELLS
    {
        return crew.single(|| cycle(None, levels, bufs, k, sweeps));
    }
    // From x = 0: the first red half-sweep reads no neighbour.
    if k + 1 == levels.len() {
        for n in 0..COARSEST_PAIRS {
            for (s, colour) in [0, 1, 1, 0].into_iter().enumerate() {
                this.half_sweep(m, v, colour, n == 0 && s == 0);
            }
        }
        return;
    }
    for s in 0..sweeps {
        this.half_sweep(m, v, 0, s == 0);
        this.half_sweep(m, v, 1, false);
    }
    this.residual(m, v);
    let (next, cv) = (&levels[k + 1], bufs[k + 1]);
    restrict(m, this, v, next, cv);
    cycle(m, levels, bufs, k + 1, sweeps);
    prolong_add(m, next, cv, this, v);
    for _ in 0..sweeps {
        this.half_sweep(m, v, 1, false);
        this.half_sweep(m, v, 0, false);
    }
}

/// `b = Pᵀ r` on the coarse fluid cells (the fine level's `r` into the
/// coarse one's `b`): fine cells `2I − 1 ..= 2I + 2` a side with weights
/// ¼ ¾ ¾ ¼.
fn restrict(m: Option<&Member<'_>>, fine: &Level, fv: Bufs, coarse: &Level, cv: Bufs) {
    let fw = fine.w;
    for_rows(m, coarse.cells(), coarse.rows, |jj| {
        let (lo, hi) = coarse.span[jj];
        // SAFETY: the fine `r` is not written in this pass.
        let r = unsafe { view(fv.r(), fv.len()) };
        for ii in lo as usize..hi as usize {
            let c = coarse.at(ii, jj);
            // Fine (2ii − 1, 2jj − 1) is padded (2ii, 2jj): in range.
            let f0 = 2 * jj * fw + 2 * ii;
            let tap = |k: usize| {
                let row = &r[f0 + k * fw..][..4];
                0.25 * (row[0] + row[3]) + 0.75 * (row[1] + row[2])
            };
            let s = 0.25 * (tap(0) + tap(3)) + 0.75 * (tap(1) + tap(2));
            // SAFETY: row `jj`'s cells are written by this chunk only.
            unsafe { *cv.b().add(c) = coarse.m[c] * s };
        }
    });
}

/// `x += P cx` on the fine fluid cells (the coarse level's `x` added to
/// the fine one's): each takes ¾ of its parent and ¼ of the parent's
/// neighbour on its side, per axis (`cx` is 0 off the coarse fluid and in
/// the padding).
fn prolong_add(m: Option<&Member<'_>>, coarse: &Level, cv: Bufs, fine: &Level, fv: Bufs) {
    const PAIRS: usize = 32;
    let cw = coarse.w;
    for_rows(m, fine.cells(), fine.rows, |j| {
        let (lo, hi) = (fine.span[j].0 as usize, fine.span[j].1 as usize);
        // SAFETY: the coarse `x` is not written in this pass.
        let cx = unsafe { view(cv.x(), cv.len()) };
        // Padded coarse rows of the parent and of its neighbour on j's side.
        let (pj, oj) = (j / 2 + 1, if j % 2 == 0 { j / 2 } else { j / 2 + 2 });
        let (a, b) = (&cx[pj * cw..], &cx[oj * cw..]);
        // Fine columns by pairs (2k, 2k + 1): the parent column is k + 1
        // for both, the neighbour k (even) or k + 2 (odd), so each half is
        // a contiguous loop (it vectorises), with the sums of the per-cell
        // form in the same order.
        let (mut even, mut odd) = ([0.0f32; PAIRS], [0.0f32; PAIRS]);
        let mut k0 = lo / 2;
        while 2 * k0 < hi {
            let n = (hi.div_ceil(2) - k0).min(PAIRS);
            let (ap, bp) = (&a[k0 + 1..][..n], &b[k0 + 1..][..n]);
            let (al, bl) = (&a[k0..][..n], &b[k0..][..n]);
            let (ar, br) = (&a[k0 + 2..][..n], &b[k0 + 2..][..n]);
            for t in 0..n {
                even[t] =
                    0.75 * (0.75 * ap[t] + 0.25 * al[t]) + 0.25 * (0.75 * bp[t] + 0.25 * bl[t]);
                odd[t] =
                    0.75 * (0.75 * ap[t] + 0.25 * ar[t]) + 0.25 * (0.75 * bp[t] + 0.25 * br[t]);
            }
            for t in 0..n {
                for (i, s) in [(2 * (k0 + t), even[t]), (2 * (k0 + t) + 1, odd[t])] {
                    if (lo..hi).contains(&i) {
                        let c = fine.at(i, j);
                        // SAFETY: row `j`'s cells are written by this chunk only.
                        unsafe { *fv.x().add(c) += fine.m[c] * s };
                    }
                }
            }
            k0 += n;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Poisson problem of a tank's kinds: solid walls, open top.
    fn tank_poisson(kind: &[u8], nx: usize, ny: usize) -> Poisson<'_> {
        Poisson {
            kind,
            nx,
            ny,
            outside: [SOLID, SOLID, SOLID, AIR],
            rows: (0, ny),
        }
    }

    /// A `nx × ny` box, fluid below row `depth`, air above, solid walls.
    fn tank(nx: usize, ny: usize, depth: usize) -> (Vec<u8>, Vec<u8>) {
        let kind: Vec<u8> = (0..nx * ny)
            .map(|c| if c / nx < depth { FLUID } else { AIR })
            .collect();
        let mut flags = Vec::new();
        tank_poisson(&kind, nx, ny).flags(&mut flags);
        (kind, flags)
    }

    #[test]
    fn v_cycle_is_symmetric() {
        // CG needs a symmetric preconditioner: ⟨M⁻¹a, b⟩ = ⟨a, M⁻¹b⟩.
        let (nx, ny) = (37, 29);
        let (kind, flags) = tank(nx, ny, 21);
        let mut mg = Multigrid {
            sweeps: 2,
            ..Default::default()
        };
        let dg: Vec<f64> = flags.iter().map(|&f| diag(f)).collect();
        mg.build(&tank_poisson(&kind, nx, ny), &flags, &dg);
        let field = |seed: f64| -> Vec<f64> {
            (0..nx * ny)
                .map(|c| {
                    if flags[c] & SELF != 0 {
                        ((c as f64 * 0.37 + seed).sin() * 1e3).fract()
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let (a, b) = (field(1.0), field(2.0));
        let (mut ma, mut mb) = (vec![0.0; nx * ny], vec![0.0; nx * ny]);
        mg.apply(&a, &mut ma);
        mg.apply(&b, &mut mb);
        let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
        let (l, r) = (dot(&ma, &b), dot(&a, &mb));
        // Exact arithmetic would give equality; the cycle runs in f32.
        assert!((l - r).abs() <= 1e-5 * l.abs().max(r.abs()), "{l} vs {r}");
        assert!(dot(&ma, &a) > 0.0, "positive");
    }

    #[test]
    fn a_warm_start_worse_than_zero_restarts_cold() {
        // The PCG and the single V-cycle test the warm start on their own
        // first residual: a start far worse than zero must give exactly the
        // cold result, a good one must be kept (fewer iterations).
        let (nx, ny) = (37, 29);
        let (kind, flags) = tank(nx, ny, 21);
        let fine = tank_poisson(&kind, nx, ny);
        let mut coefs = Coefs::default();
        coefs.build(&flags, nx, &[], false);
        let mut scratch = PoissonScratch::default();
        scratch.build_multigrid(&fine, &flags, &coefs.dg, 2);
        let op = Op {
            flags: &flags,
            coefs: &coefs,
            nx,
        };
        let b: Vec<f64> = (0..nx * ny)
            .map(|c| {
                if flags[c] & SELF != 0 {
                    (c as f64 * 0.61).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let bad: Vec<f64> = (0..nx * ny)
            .map(|c| 1e6 * (c as f64 * 0.23).cos())
            .collect();
        let solve = |start: &[f64], scratch: &mut PoissonScratch| {
            let mut phi = start.to_vec();
            let report = op.pcg(&b, &mut phi, 1e-8, 200, true, scratch);
            (phi, report.iterations)
        };
        let (cold, cold_iters) = solve(&vec![0.0; nx * ny], &mut scratch);
        let (from_bad, bad_iters) = solve(&bad, &mut scratch);
        assert_eq!(bad_iters, cold_iters);
        assert!(
            cold.iter()
                .zip(&from_bad)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        // Near the solution the warm start is kept: it converges sooner.
        let near: Vec<f64> = cold.iter().map(|p| p * (1.0 + 1e-5)).collect();
        let (_, near_iters) = solve(&near, &mut scratch);
        assert!(near_iters < cold_iters, "{near_iters} vs {cold_iters}");

        let cycle = |start: &[f64], scratch: &mut PoissonScratch| {
            let mut phi = start.to_vec();
            op.vcycle(&b, &mut phi, scratch);
            phi
        };
        let (cold, from_bad) = (
            cycle(&vec![0.0; nx * ny], &mut scratch),
            cycle(&bad, &mut scratch),
        );
        assert!(
            cold.iter()
                .zip(&from_bad)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        let near = cycle(&cold, &mut scratch);
        assert!(
            near.iter().zip(&cold).any(|(a, b)| a != b),
            "a good start is kept"
        );
    }
}
