//! The Poisson solve of the projection (and of the density correction).
//!
//! Unknowns live on fluid cells. With `φ = p Δt / (ρ h)` (a velocity), the
//! update of a face between cells `L` and `R` is `u -= φ_R − φ_L`, so the
//! discrete divergence `D` (times `h`) of a cell vanishes when
//! `Σ_{non-solid n} (φ_c − φ_n) = −D_c`: the 5-point Laplacian with `φ = 0`
//! in air (free surface, Dirichlet) and no flux through solids (Neumann).
//! The matrix is never stored; every coefficient follows from the cell kinds.
//!
//! All vectors are f64 and every dot product is a fixed-chunk reduction, so
//! results are bit-identical for any thread count; the MIC(0) preconditioner
//! is a serial sweep (the same order every time).

mod multigrid;
mod pcg;

use multigrid::Multigrid;

use super::{AIR, FLUID, SOLID};
use crate::core::par;
use rayon::prelude::*;

/// Cell kinds and the edge behaviour: what the operator needs.
pub(crate) struct Poisson<'a> {
    pub kind: &'a [u8],
    pub nx: usize,
    pub ny: usize,
    /// Kind of the outside beyond left, right, bottom, top.
    pub outside: [u8; 4],
    /// Rows `[lo, hi)` that can hold fluid (the flags are 0 elsewhere).
    pub rows: (usize, usize),
}

/// What a solve did.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SolveReport {
    pub iterations: u32,
    /// `‖b − Aφ‖₂ / ‖b‖₂` at the end (0 for a zero right-hand side).
    pub residual: f64,
}

/// Scratch vectors, one per cell.
#[derive(Debug, Clone, Default)]
pub(crate) struct PoissonScratch {
    r: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
    q: Vec<f64>,
    precon: Vec<f64>,
    x32: Vec<f32>,
    z32: Vec<f32>,
    b32: Vec<f32>,
    mg: Multigrid,
}

impl PoissonScratch {
    pub fn memory_bytes(&self) -> usize {
        (self.r.capacity()
            + self.z.capacity()
            + self.s.capacity()
            + self.q.capacity()
            + self.precon.capacity())
            * 8
            + (self.x32.capacity() + self.z32.capacity() + self.b32.capacity()) * 4
            + self.mg.memory_bytes()
    }

    /// The multigrid hierarchy for `fine` (whose operator flags are
    /// `flags` and diagonal `dg`), smoothing with `sweeps` red-black sweeps a side.
    pub fn build_multigrid(&mut self, fine: &Poisson<'_>, flags: &[u8], dg: &[f64], sweeps: u32) {
        self.mg.sweeps = sweeps;
        self.mg.build(fine, flags, dg);
    }
}

/// The neighbour weights (1 where the neighbour is fluid, else 0) as
/// arrays, so the sweeps over the interior rows are plain slice arithmetic
/// the compiler vectorises.
#[derive(Debug, Clone, Default)]
struct Weights<T> {
    wl: Vec<T>,
    wr: Vec<T>,
    wd: Vec<T>,
    wu: Vec<T>,
    /// `1/d` for the diagonal `d` (0 off the fluid).
    inv: Vec<T>,
}

/// f64 or f32 grid values (the operator's passes, face fields read by the
/// interpolation).
pub(crate) trait Real:
    Copy + Send + Sync + Default + std::ops::Add<Output = Self> + std::ops::Mul<Output = Self>
{
    fn from_f64(x: f64) -> Self;
    fn to_f32(self) -> f32;
}

impl Real for f64 {
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
}

impl Real for f32 {
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
}

impl<T: Real> Weights<T> {
    fn resize(&mut self, n: usize) {
        for v in [
            &mut self.wl,
            &mut self.wr,
            &mut self.wd,
            &mut self.wu,
            &mut self.inv,
        ] {
            v.resize(n, T::default());
        }
    }

    /// Fills the cells of every row's span from their flags (and diagonal
    /// excess `extra`, empty for none).
    fn fill(&mut self, flags: &[u8], nx: usize, span: &[(u32, u32)], extra: &[f64]) {
        for c in span
            .iter()
            .enumerate()
            .flat_map(|(j, &(lo, hi))| j * nx + lo as usize..j * nx + hi as usize)
        {
            let f = flags[c];
            let bit = |b: u8| T::from_f64(((f >> b) & 1) as f64);
            self.wl[c] = bit(0);
            self.wr[c] = bit(1);
            self.wd[c] = bit(2);
            self.wu[c] = bit(3);
            self.inv[c] = T::from_f64(match extra.get(c) {
                Some(&e) if e != 0.0 => 1.0 / diag_with(f, extra, c),
                _ => INV_DIAG[(f >> 4) as usize & 7],
            });
        }
    }

    fn capacity_bytes(&self) -> usize {
        5 * self.wl.capacity() * std::mem::size_of::<T>()
    }
}

/// The operator's coefficients: neighbour weights in f64 (PCG, SOR,
/// residuals) and, when a Jacobi pass will read them, f32 (the
/// fixed-sweep Jacobi), the diagonal, and each row's fluid span.
#[derive(Debug, Clone, Default)]
pub(crate) struct Coefs {
    w64: Weights<f64>,
    w32: Weights<f32>,
    /// Whether the last build filled `w32`.
    has_w32: bool,
    pub(crate) dg: Vec<f64>,
    /// Per row, the columns `[first, last + 1)` holding fluid (empty: 0, 0):
    /// the sweeps skip the air and solid around the fluid. Coefficients
    /// outside the spans are stale and never read.
    span: Vec<(u32, u32)>,
    /// Consecutive row ranges covering the grid, each holding about the same
    /// number of span cells: the passes' rayon tasks (even shares wherever
    /// the fluid lies; a cell's result does not depend on them).
    tasks: Vec<(usize, usize)>,
}

impl Coefs {
    pub fn memory_bytes(&self) -> usize {
        self.w64.capacity_bytes()
            + self.w32.capacity_bytes()
            + self.dg.capacity() * 8
            + self.span.capacity() * 8
            + self.tasks.capacity() * 16
    }

    /// From the flags of an `nx`-wide grid, plus each cell's diagonal
    /// excess `extra` (the ghost-fluid surface; empty: none).
    pub fn build(&mut self, flags: &[u8], nx: usize, extra: &[f64], jacobi: bool) {
        let n = flags.len();
        self.w64.resize(n);
        if jacobi {
            self.w32.resize(n);
        }
        self.has_w32 = jacobi;
        self.dg.resize(n, 0.0);
        self.span.clear();
        self.span.extend(flags.chunks(nx).map(|row| {
            match (
                row.iter().position(|&f| f & SELF != 0),
                row.iter().rposition(|&f| f & SELF != 0),
            ) {
                (Some(a), Some(b)) => (a as u32, b as u32 + 1),
                _ => (0, 0),
            }
        }));
        // Tasks of at least `CELLS_PER_TASK` span cells (a row costs its
        // span plus a little for the loop).
        let span = &self.span;
        let cost = |j: usize| (span[j].1 - span[j].0) as usize + 8;
        let total: usize = (0..span.len()).map(cost).sum();
        self.tasks =
            super::p2g::balanced_rows(span.len(), par::task_len(total, CELLS_PER_TASK), 1, cost);
        let Coefs {
            w64, w32, dg, span, ..
        } = self;
        rayon::join(
            || w64.fill(flags, nx, span, extra),
            || {
                rayon::join(
                    || {
                        if jacobi {
                            w32.fill(flags, nx, span, extra)
                        }
                    },
                    || {
                        for (j, &(lo, hi)) in span.iter().enumerate() {
                            for c in j * nx + lo as usize..j * nx + hi as usize {
                                dg[c] = diag_with(flags[c], extra, c);
                            }
                        }
                    },
                )
            },
        );
    }
}

/// Cells per rayon task in the grid loops (keeps task overhead below the work).
const ROWS_MIN: usize = 4096;
/// Fewest span cells per task of the operator's passes.
const CELLS_PER_TASK: usize = 2048;

/// Per-cell operator flags: bits 0–3 = left/right/down/up neighbour is
/// fluid, bits 4–6 = the diagonal (non-solid neighbours), bit 7 = fluid.
const SELF: u8 = 0x80;

impl Poisson<'_> {
    #[inline]
    fn at(&self, i: isize, j: isize) -> u8 {
        super::kind_at(self.kind, self.nx, self.ny, self.outside, i, j)
    }

    /// The operator's flags for every cell.
    pub fn flags(&self, out: &mut Vec<u8>) {
        let nx = self.nx;
        let (lo, hi) = self.rows;
        out.resize(nx * self.ny, 0);
        out[..lo * nx].fill(0);
        out[hi * nx..].fill(0);
        out[lo * nx..hi * nx]
            .par_chunks_mut(nx)
            .with_min_len(8)
            .enumerate()
            .map(|(k, row)| (lo + k, row))
            .for_each(|(j, row)| {
                let jj = j as isize;
                for (i, o) in row.iter_mut().enumerate() {
                    if self.kind[j * nx + i] != FLUID {
                        *o = 0;
                        continue;
                    }
                    let ii = i as isize;
                    let mut f = SELF;
                    let mut diag = 0u8;
                    for (bit, (a, b)) in [(ii - 1, jj), (ii + 1, jj), (ii, jj - 1), (ii, jj + 1)]
                        .into_iter()
                        .enumerate()
                    {
                        let k = self.at(a, b);
                        if k == FLUID {
                            f |= 1 << bit;
                        }
                        if k != SOLID {
                            diag += 1;
                        }
                    }
                    *o = f | (diag << 4);
                }
            });
    }
}

/// `Σ` of the fluid neighbours of cell `c` (flags `f`), branch-free: a
/// missing neighbour reads a clamped index and is multiplied by 0.
#[inline(always)]
fn neighbours<T: Real>(x: &[T], c: usize, nx: usize, f: u8) -> T {
    let last = x.len() - 1;
    let m = |bit: u8| T::from_f64(((f >> bit) & 1) as f64);
    m(0) * x[c.wrapping_sub(1).min(last)]
        + m(1) * x[(c + 1).min(last)]
        + m(2) * x[c.wrapping_sub(nx).min(last)]
        + m(3) * x[(c + nx).min(last)]
}

/// `1/d` for the diagonal d (0 for d = 0: enclosed or non-fluid cells stay 0).
const INV_DIAG: [f64; 8] = [0.0, 1.0, 0.5, 1.0 / 3.0, 0.25, 0.0, 0.0, 0.0];

#[inline(always)]
fn diag(f: u8) -> f64 {
    ((f >> 4) & 7) as f64
}

/// The diagonal of cell `c` (flags `f`) plus its excess `extra[c]` (only
/// fluid cells with an air face have one; `extra` empty: none).
#[inline(always)]
fn diag_with(f: u8, extra: &[f64], c: usize) -> f64 {
    diag(f) + extra.get(c).copied().unwrap_or(0.0)
}

/// The matrix-free operator over precomputed flags.
pub(crate) struct Op<'a> {
    pub flags: &'a [u8],
    pub coefs: &'a Coefs,
    pub nx: usize,
}

impl Op<'_> {
    /// `out[c] = combine(c, Σ_fluid x_n)` on every row's fluid span, and 0
    /// elsewhere (what `combine` gives off the fluid) when `full` (else
    /// `out` must already be 0 there): the interior rows through the
    /// coefficient slices (vectorised), the first and last rows through the
    /// flags. Tasks are the coefficients' balanced row ranges.
    #[inline(always)]
    fn pass<T: Real>(
        &self,
        w: &Weights<T>,
        x: &[T],
        out: &mut [T],
        full: bool,
        combine: impl Fn(usize, T) -> T + Sync,
    ) {
        let (nx, flags, co) = (self.nx, self.flags, self.coefs);
        let rows = x.len() / nx;
        let chunks = super::p2g::split_lens(out, co.tasks.iter().map(|&(a, b)| (b - a) * nx));
        co.tasks
            .par_iter()
            .zip(chunks)
            .for_each(|(&(first, _), chunk)| {
                for (r, line) in chunk.chunks_mut(nx).enumerate() {
                    let j = first + r;
                    let (lo, hi) = co.span[j];
                    let (lo, hi) = (lo as usize, hi as usize);
                    if full {
                        line[..lo].iter_mut().for_each(|o| *o = T::default());
                        line[hi..].iter_mut().for_each(|o| *o = T::default());
                    }
                    let base = j * nx;
                    if j == 0 || j + 1 == rows {
                        for (i, o) in line.iter_mut().enumerate().take(hi).skip(lo) {
                            let c = base + i;
                            *o = combine(c, neighbours(x, c, nx, flags[c]));
                        }
                        continue;
                    }
                    if hi <= lo {
                        continue;
                    }
                    let (lo, len) = (base + lo, hi - lo);
                    let (xl, xr) = (&x[lo - 1..][..len], &x[lo + 1..][..len]);
                    let (xd, xu) = (&x[lo - nx..][..len], &x[lo + nx..][..len]);
                    let (wl, wr) = (&w.wl[lo..][..len], &w.wr[lo..][..len]);
                    let (wd, wu) = (&w.wd[lo..][..len], &w.wu[lo..][..len]);
                    let o = &mut line[lo - base..][..len];
                    for i in 0..len {
                        let s = wl[i] * xl[i] + wr[i] * xr[i] + wd[i] * xd[i] + wu[i] * xu[i];
                        o[i] = combine(lo + i, s);
                    }
                }
            });
    }

    fn apply(&self, x: &[f64], out: &mut [f64]) {
        let dg = &self.coefs.dg;
        // Non-fluid cells have no neighbours and a zero diagonal: 0.
        self.pass(&self.coefs.w64, x, out, true, |c, s| dg[c] * x[c] - s);
    }

    fn dot(&self, a: &[f64], b: &[f64]) -> f64 {
        par::dot(a, b)
    }

    /// The cells of every row's fluid span, in grid order.
    fn fluid_cells(&self) -> impl DoubleEndedIterator<Item = usize> + '_ {
        let nx = self.nx;
        self.coefs
            .span
            .iter()
            .enumerate()
            .flat_map(move |(j, &(lo, hi))| j * nx + lo as usize..j * nx + hi as usize)
    }

    /// Fixed sweeps of Jacobi on `Aφ = b` from the given `φ` (or from zero
    /// when `φ`'s residual is not below zero's), in f32: a
    /// fixed sweep count leaves errors far above f32 rounding, and half the
    /// bytes per sweep is what bounds the sweeps' speed.
    pub fn jacobi(
        &self,
        b: &[f64],
        phi: &mut [f64],
        sweeps: u32,
        scratch: &mut PoissonScratch,
    ) -> SolveReport {
        self.jacobi_sweeps(b, phi, sweeps, scratch);
        SolveReport {
            iterations: sweeps,
            residual: self.residual(b, phi, scratch),
        }
    }

    /// [`Self::jacobi`] without the final residual.
    pub fn jacobi_sweeps(
        &self,
        b: &[f64],
        phi: &mut [f64],
        sweeps: u32,
        scratch: &mut PoissonScratch,
    ) {
        assert!(
            self.coefs.has_w32,
            "the operator was built without Jacobi's weights"
        );
        self.cold_if_worse_than_zero(b, phi, scratch);
        let n = self.flags.len();
        let w = &self.coefs.w32;
        let PoissonScratch { x32, z32, b32, .. } = scratch;
        for v in [&mut *x32, &mut *z32, &mut *b32] {
            v.resize(n, 0.0);
        }
        // 0 off the fluid in both buffers: the sweeps write the spans only.
        let flags = self.flags;
        x32.par_iter_mut()
            .zip(phi.par_iter().zip(flags.par_iter()))
            .with_min_len(ROWS_MIN)
            .for_each(|(x, (p, &f))| *x = if f & SELF != 0 { *p as f32 } else { 0.0 });
        z32.fill(0.0);
        b32.par_iter_mut()
            .zip(b.par_iter())
            .with_min_len(ROWS_MIN)
            .for_each(|(x, p)| *x = *p as f32);
        let (inv, b32) = (&w.inv, &*b32);
        for _ in 0..sweeps {
            // φ_c = (b_c + Σ_fluid φ_n) / d; 0 off the fluid (b and 1/d are 0 there).
            self.pass(w, x32, z32, false, |c, s| (b32[c] + s) * inv[c]);
            std::mem::swap(x32, z32);
        }
        phi.par_iter_mut()
            .zip(x32.par_iter())
            .with_min_len(ROWS_MIN)
            .for_each(|(p, x)| *p = *x as f64);
    }

    /// Red-black SOR sweeps on `Aφ = b` from the given `φ` (or from zero
    /// when `φ`'s residual is not below zero's): cells with `i + j` even,
    /// then odd, each updated from the other colour only.
    pub fn sor(
        &self,
        b: &[f64],
        phi: &mut [f64],
        sweeps: u32,
        omega: f64,
        scratch: &mut PoissonScratch,
    ) -> SolveReport {
        self.cold_if_worse_than_zero(b, phi, scratch);
        let (nx, flags, inv) = (self.nx, self.flags, &self.coefs.w64.inv);
        let n = flags.len();
        let rows = n / nx;
        struct Shared(*mut f64);
        // SAFETY: in a half-sweep every task writes only cells of one colour in
        // its own rows and reads only cells of the other colour, so no element
        // is read and written concurrently; the pointer outlives the scope.
        unsafe impl Sync for Shared {}
        unsafe impl Send for Shared {}
        let ptr = Shared(phi.as_mut_ptr());
        let ptr = &ptr;
        let rows_per_task = (ROWS_MIN / nx).max(1);
        for _ in 0..sweeps {
            for colour in 0..2 {
                (0..rows.div_ceil(rows_per_task))
                    .into_par_iter()
                    .for_each(|t| {
                        let x = ptr.0;
                        for j in t * rows_per_task..((t + 1) * rows_per_task).min(rows) {
                            let first = (j + colour) % 2;
                            for i in (first..nx).step_by(2) {
                                let c = j * nx + i;
                                let f = flags[c];
                                if f & SELF == 0 {
                                    continue;
                                }
                                // SAFETY: see `Shared`; indices are in bounds
                                // because the flags only mark in-grid neighbours.
                                unsafe {
                                    let m = |bit: u8| ((f >> bit) & 1) != 0;
                                    let mut s = 0.0;
                                    if m(0) {
                                        s += *x.add(c - 1);
                                    }
                                    if m(1) {
                                        s += *x.add(c + 1);
                                    }
                                    if m(2) {
                                        s += *x.add(c - nx);
                                    }
                                    if m(3) {
                                        s += *x.add(c + nx);
                                    }
                                    let old = *x.add(c);
                                    *x.add(c) = old + omega * ((b[c] + s) * inv[c] - old);
                                }
                            }
                        }
                    });
            }
        }
        SolveReport {
            iterations: sweeps,
            residual: self.residual(b, phi, scratch),
        }
    }

    /// Zeroes a warm start `φ` whose residual is not below that of zero: a
    /// few sweeps from it would add divergence. (The PCGs and the V-cycle
    /// test their own first residual instead.)
    fn cold_if_worse_than_zero(&self, b: &[f64], phi: &mut [f64], scratch: &mut PoissonScratch) {
        if self.residual(b, phi, scratch) >= 1.0 {
            phi.fill(0.0);
        }
    }

    /// `‖b − Aφ‖ / ‖b‖`.
    pub fn residual(&self, b: &[f64], phi: &[f64], scratch: &mut PoissonScratch) -> f64 {
        let n = self.flags.len();
        scratch.r.resize(n, 0.0);
        self.apply(phi, &mut scratch.r);
        let r = &scratch.r;
        let rr = par::sum(n, |i| {
            let d = b[i] - r[i];
            d * d
        });
        let bb = self.dot(b, b);
        if bb > 0.0 { (rr / bb).sqrt() } else { 0.0 }
    }
}
