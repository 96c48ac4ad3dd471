//! The `p2g` stage: face velocities as weighted averages of the particles
//! within the kernel's support, gathered by bands of face rows that each sum
//! the particles of the cell rows within reach in sorted order (a face's sum
//! does not depend on the banding or the thread count).

use super::FlipSolver;
use super::correction::BandWeights;
use super::grid::MacGrid;
use super::params::TransferKernel;
use super::transfer::taps;
use glam::Vec2;
use rayon::prelude::*;

impl FlipSolver {
    /// Face velocities from the particles, solid faces, extrapolation, and
    /// the FLIP reference copy.
    pub(super) fn p2g(&mut self) {
        let t = &mut self.transfer;
        let src = Carriers {
            pos: &self.particles.pos,
            vel: &self.particles.vel,
            cx: &t.cx,
            cy: &t.cy,
            start: &self.cells.start,
        };
        // The volume correction's cell weights ride on the same pass over
        // the particles (the correction, next, adds the ghost weights).
        let weights = self.params.density_correction;
        let w = weights.then_some((&mut self.volume.weight[..], &mut t.weight_bands));
        gather(self.params.kernel, &src, &mut self.grid, &mut t.bands, w);
        self.volume.scattered = weights;
        self.grid.enforce_solids();
        self.grid.mark_solid_faces_valid();
        self.grid.extrapolate(self.params.extrapolation_layers());
        let g = &mut self.grid;
        for (to, from) in [(&mut g.u0, &g.u), (&mut g.v0, &g.v)] {
            to.par_iter_mut()
                .zip(from.par_iter())
                .with_min_len(4096)
                .for_each(|(t, f)| *t = *f as f32);
        }
    }
}

/// What the particles carry to the grid, in sorted order.
struct Carriers<'a> {
    pos: &'a [Vec2],
    vel: &'a [Vec2],
    /// APIC's affine rows (empty for PIC/FLIP).
    cx: &'a [Vec2],
    cy: &'a [Vec2],
    /// First particle of each cell.
    start: &'a [u32],
}

/// Face velocities as weighted averages of the particles within the
/// kernel's support (both components in one pass over the particles).
/// With `weights`, also the cell weights (and their band scratch).
fn gather(
    kernel: TransferKernel,
    src: &Carriers,
    grid: &mut MacGrid,
    sums: &mut Vec<f32>,
    weights: Option<(&mut [f32], &mut Vec<f32>)>,
) {
    // Monomorphised per kernel and transfer: the inner loops carry no branches.
    let quad = kernel == TransferKernel::Quadratic;
    match (quad, !src.cx.is_empty(), weights.is_some()) {
        (false, false, false) => gather_k::<false, false, false>(src, grid, sums, weights),
        (false, false, true) => gather_k::<false, false, true>(src, grid, sums, weights),
        (false, true, false) => gather_k::<false, true, false>(src, grid, sums, weights),
        (false, true, true) => gather_k::<false, true, true>(src, grid, sums, weights),
        (true, false, false) => gather_k::<true, false, false>(src, grid, sums, weights),
        (true, false, true) => gather_k::<true, false, true>(src, grid, sums, weights),
        (true, true, false) => gather_k::<true, true, false>(src, grid, sums, weights),
        (true, true, true) => gather_k::<true, true, true>(src, grid, sums, weights),
    }
}

fn gather_k<const QUAD: bool, const APIC: bool, const WEIGHTS: bool>(
    src: &Carriers,
    grid: &mut MacGrid,
    sums: &mut Vec<f32>,
    weights: Option<(&mut [f32], &mut Vec<f32>)>,
) {
    let (ug, vg) = (grid.u_grid(), grid.v_grid());
    let (u, uvalid) = (&mut grid.u, &mut grid.uvalid);
    let (v, vvalid) = (&mut grid.v, &mut grid.vvalid);
    let s = if QUAD { 1.5 } else { 1.0 };
    let (nx, ny, h) = (grid.nx, grid.ny, grid.h);
    let inv = 1.0 / h;
    let (pos, vel) = (src.pos, src.vel);
    let (cx, cy) = (src.cx, src.cy);
    let start = src.start;
    let origin = grid.origin;
    // Bands of face rows: each scatters the particles of the cell rows
    // within the support into its own accumulators, in sorted order, so
    // the sums do not depend on the thread count. `v` has one row more
    // (the top faces), which goes to the last band.
    let bounds = band_bounds(start, nx, ny);
    let last = bounds.len() - 1;
    let ub = split_rows(u, ug.nx, &bounds, false);
    let ubv = split_rows(uvalid, ug.nx, &bounds, false);
    let vb = split_rows(v, vg.nx, &bounds, true);
    let vbv = split_rows(vvalid, vg.nx, &bounds, true);
    // Each band's weight and momentum sums of u, then of v.
    let (su, sv) = (BandSums::len(ug.nx), BandSums::len(vg.nx));
    let band_len =
        |b: usize, (r0, r1): (usize, usize)| (r1 - r0) * su + (r1 - r0 + (b == last) as usize) * sv;
    let lens: Vec<usize> = bounds
        .iter()
        .enumerate()
        .map(|(b, &r)| band_len(b, r))
        .collect();
    sums.resize(lens.iter().sum(), 0.0);
    let sb = split_lens(sums, lens);
    // The cell weights' rows and band scratch (empty pieces without).
    let (wb, wsb) = match weights {
        Some((w, scratch)) => {
            let wl: Vec<usize> = bounds
                .iter()
                .map(|&(r0, r1)| BandWeights::len(r1 - r0, nx))
                .collect();
            scratch.resize(wl.iter().sum(), 0.0);
            (split_rows(w, nx, &bounds, false), split_lens(scratch, wl))
        }
        None => {
            let none = || {
                bounds
                    .iter()
                    .map(|_| &mut [][..])
                    .collect::<Vec<&mut [f32]>>()
            };
            (none(), none())
        }
    };
    bounds
        .par_iter()
        .zip(ub.into_par_iter().zip(ubv))
        .zip(vb.into_par_iter().zip(vbv))
        .zip(sb)
        .zip(wb.into_par_iter().zip(wsb))
        .enumerate()
        .for_each(
            |(b, ((((&(r0, r1), (uo, uok)), (vo, vok)), sb), (wo, ws)))| {
                let r1v = if b == last { r1 + 1 } else { r1 };
                let (sbu, sbv) = sb.split_at_mut((r1 - r0) * su);
                let y0 = ((r0 as f32 - s).max(0.0) as usize).min(ny - 1);
                let y1 = (((r1v - 1) as f32 + s + 0.5) as usize).min(ny - 1);
                let mut ua = BandSums::new(r0, r1 - r0, ug.nx, sbu);
                let mut va = BandSums::new(r0, r1v - r0, vg.nx, sbv);
                // Its rows' particles include the weights' (the faces reach
                // further): those of the rows beyond land in the guard rows.
                let mut wa = WEIGHTS.then(|| BandWeights::new(r0, r1 - r0, nx, ws));
                for k in start[y0 * nx] as usize..start[(y1 + 1) * nx] as usize {
                    let g = (pos[k] - origin) * inv;
                    let vk = vel[k];
                    let (au, av) = if APIC {
                        (cx[k] * h, cy[k] * h)
                    } else {
                        (Vec2::ZERO, Vec2::ZERO)
                    };
                    let (pu, pv) = (ua.clamped(g - ug.offset), va.clamped(g - vg.offset));
                    let (tux, tuy) = (taps::<QUAD>(pu.x), taps::<QUAD>(pu.y));
                    let (tvx, tvy) = (taps::<QUAD>(pv.x), taps::<QUAD>(pv.y));
                    if WEIGHTS && let Some(wa) = wa.as_mut() {
                        // With the hat kernel the cell centres' taps are
                        // v's along x and u's along y.
                        if QUAD { wa.add(g) } else { wa.add_at(tvx, tuy) }
                    }
                    ua.add_at::<QUAD, APIC>(pu, tux, tuy, vk.x, au);
                    va.add_at::<QUAD, APIC>(pv, tvx, tvy, vk.y, av);
                }
                ua.finish(uo, uok);
                va.finish(vo, vok);
                if let Some(wa) = wa {
                    wa.finish(wo);
                }
            },
        );
}

/// Splits an `nx`-wide cell-row buffer into bands of rows holding about
/// the same number of particles (by the sort's `start`), so the threads get
/// even shares however the fluid lies. Returns each band's first row and its
/// rows. A row's sum does not depend on the banding:
/// whichever band holds it adds the same particles in sorted order.
pub(super) fn bands<'a, A>(start: &[u32], nx: usize, a: &'a mut [A]) -> Vec<(usize, &'a mut [A])> {
    let bounds = band_bounds(start, nx, a.len() / nx);
    bounds
        .iter()
        .zip(split_rows(a, nx, &bounds, false))
        .map(|(&(r0, _), a)| (r0, a))
        .collect()
}

/// A band's weight and momentum sums of one face component, with guard
/// columns (two left, three right) where taps past the ends land and are
/// dropped (the box walls are solid), so the taps carry no branches.
pub(super) struct BandSums<'a> {
    r0: usize,
    rows: usize,
    fx: usize,
    w: &'a mut [f32],
    m: &'a mut [f32],
}

/// Row bands `[r0, r1)` covering the `rows` cell rows, holding about the
/// same number of particles each (by the sort's `start`).
pub(super) fn band_bounds(start: &[u32], nx: usize, rows: usize) -> Vec<(usize, usize)> {
    let count = |r: usize| (start[(r + 1) * nx] - start[r * nx]) as usize;
    let total = start[rows * nx] as usize;
    // Each band also reads the rows its support reaches beyond it: few
    // bands (two per thread) read fewer rows twice.
    let per = crate::core::par::task_len(total, 2048);
    balanced_rows(rows, per, MIN_BAND, count)
}

/// Consecutive row ranges `[r0, r1)` covering `rows` rows, each closed once
/// its `cost` reaches `per` and it holds at least `min_rows` rows (the last
/// takes the rest): tasks of even work.
pub(super) fn balanced_rows(
    rows: usize,
    per: usize,
    min_rows: usize,
    cost: impl Fn(usize) -> usize,
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let (mut r0, mut acc) = (0, 0);
    for r in 0..rows {
        acc += cost(r);
        if r + 1 == rows || (acc >= per && r + 1 - r0 >= min_rows) {
            out.push((r0, r + 1));
            (r0, acc) = (r + 1, 0);
        }
    }
    out
}

/// Splits a `width`-wide row buffer at the bands (the last band takes
/// one row more when `extra` is set).
pub(super) fn split_rows<'a, T>(
    buf: &'a mut [T],
    width: usize,
    bounds: &[(usize, usize)],
    extra: bool,
) -> Vec<&'a mut [T]> {
    let last = bounds.len() - 1;
    let lens = bounds
        .iter()
        .enumerate()
        .map(|(k, &(r0, r1))| (r1 - r0 + (extra && k == last) as usize) * width);
    split_lens(buf, lens)
}

/// Consecutive pieces of `buf` of the given lengths.
pub(super) fn split_lens<T>(
    mut buf: &mut [T],
    lens: impl IntoIterator<Item = usize>,
) -> Vec<&mut [T]> {
    lens.into_iter()
        .map(|n| {
            let (head, tail) = std::mem::take(&mut buf).split_at_mut(n);
            buf = tail;
            head
        })
        .collect()
}

/// Fewest cell rows in a band of the particle → grid loops (each band also
/// reads the particles of a few rows around it).
pub(super) const MIN_BAND: usize = 4;

impl<'a> BandSums<'a> {
    const STRIDE_EXTRA: usize = 5;

    /// Floats per row of faces `fx` wide (weights and momenta).
    fn len(fx: usize) -> usize {
        2 * (fx + Self::STRIDE_EXTRA)
    }

    /// Zeroed sums over `buf` (`rows × len(fx)` floats).
    fn new(r0: usize, rows: usize, fx: usize, buf: &'a mut [f32]) -> Self {
        buf.fill(0.0);
        let (w, m) = buf.split_at_mut(rows * (fx + Self::STRIDE_EXTRA));
        Self { r0, rows, fx, w, m }
    }

    /// `p` with x clamped to the band's faces (the grid may end up to half
    /// a cell short of the domain).
    #[inline(always)]
    fn clamped(&self, p: Vec2) -> Vec2 {
        Vec2::new(p.x.clamp(-1.0, self.fx as f32), p.y)
    }

    /// Adds a particle at node coordinates `p` (clamped, [`Self::clamped`])
    /// carrying `value` (and the affine term `a · (x_face − x_p)` in cells
    /// for APIC), at its taps `(ix, wx)`, `(iy, wy)`.
    #[inline(always)]
    fn add_at<const QUAD: bool, const APIC: bool>(
        &mut self,
        p: Vec2,
        (ix, wx): (isize, [f32; 3]),
        (iy, wy): (isize, [f32; 3]),
        value: f32,
        a: Vec2,
    ) {
        let taps_n = if QUAD { 3 } else { 2 };
        let stride = self.fx + Self::STRIDE_EXTRA;
        for (t, &wt) in wy.iter().enumerate().take(taps_n) {
            let r = iy + t as isize - self.r0 as isize;
            if r < 0 || r >= self.rows as isize {
                continue;
            }
            let base = r as usize * stride + (ix + 2) as usize;
            let (lw, lm) = (&mut self.w[base..][..3], &mut self.m[base..][..3]);
            for q in 0..taps_n {
                let w = wx[q] * wt;
                let mut m = value;
                if APIC {
                    m += a.x * ((ix + q as isize) as f32 - p.x)
                        + a.y * ((iy + t as isize) as f32 - p.y);
                }
                lw[q] += w;
                lm[q] += w * m;
            }
        }
    }

    /// Writes the averages (0 and invalid where no particle reached).
    fn finish(&self, out: &mut [f64], valid: &mut [u8]) {
        let (fx, stride) = (self.fx, self.fx + Self::STRIDE_EXTRA);
        for r in 0..self.rows {
            let (lw, lm) = (
                &self.w[r * stride + 2..][..fx],
                &self.m[r * stride + 2..][..fx],
            );
            let (o, ok) = (&mut out[r * fx..][..fx], &mut valid[r * fx..][..fx]);
            for i in 0..fx {
                if lw[i] > 0.0 {
                    o[i] = (lm[i] / lw[i]) as f64;
                    ok[i] = 1;
                } else {
                    o[i] = 0.0;
                    ok[i] = 0;
                }
            }
        }
    }
}
