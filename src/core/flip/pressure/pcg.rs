//! Preconditioned conjugate gradient, by MIC(0) (a serial sweep in a fixed
//! order) or by a multigrid V-cycle: bit-identical for any thread count.

use super::*;

impl Op<'_> {
    /// Modified incomplete Cholesky, level 0 (Bridson, *Fluid Simulation for
    /// Computer Graphics*, §5.2), τ = 0.97, safety σ = 0.25. `A_{c,c+x} = −1`
    /// exactly when both cells are fluid (flag bit 1 of `c`).
    fn build_mic0(&self, precon: &mut Vec<f64>) {
        const TAU: f64 = 0.97;
        const SIGMA: f64 = 0.25;
        let (nx, flags) = (self.nx, self.flags);
        precon.clear();
        precon.resize(flags.len(), 0.0);
        for c in self.fluid_cells() {
            let f = flags[c];
            let a = self.coefs.dg[c];
            if f & SELF == 0 || a == 0.0 {
                continue;
            }
            let mut e = a;
            if f & 1 != 0 {
                // Left neighbour: A_{l,c} = −1; A_{l,l+y} = −1 when its up neighbour is fluid.
                let p = precon[c - 1];
                let up = if flags[c - 1] & 8 != 0 { 1.0 } else { 0.0 };
                e -= p * p + TAU * up * p * p;
            }
            if f & 4 != 0 {
                let p = precon[c - nx];
                let right = if flags[c - nx] & 2 != 0 { 1.0 } else { 0.0 };
                e -= p * p + TAU * right * p * p;
            }
            if e < SIGMA * a {
                e = a;
            }
            precon[c] = 1.0 / e.sqrt();
        }
    }

    /// `z = M⁻¹ r` with the MIC(0) factor (two triangular sweeps).
    fn apply_mic0(&self, precon: &[f64], r: &[f64], q: &mut [f64], z: &mut [f64]) {
        let (nx, flags) = (self.nx, self.flags);
        // Over the fluid spans only: outside them `z` stays 0 (zeroed by
        // `pcg`) and nothing reads `q`.
        for c in self.fluid_cells() {
            let f = flags[c];
            if f & SELF == 0 || precon[c] == 0.0 {
                q[c] = 0.0;
                continue;
            }
            let mut t = r[c];
            if f & 1 != 0 {
                t += precon[c - 1] * q[c - 1];
            }
            if f & 4 != 0 {
                t += precon[c - nx] * q[c - nx];
            }
            q[c] = t * precon[c];
        }
        for c in self.fluid_cells().rev() {
            let f = flags[c];
            if f & SELF == 0 || precon[c] == 0.0 {
                z[c] = 0.0;
                continue;
            }
            let mut t = q[c];
            if f & 2 != 0 {
                t += precon[c] * z[c + 1];
            }
            if f & 8 != 0 {
                t += precon[c] * z[c + nx];
            }
            z[c] = t * precon[c];
        }
    }

    /// One multigrid V-cycle on `Aφ = b` from the given `φ` (built by
    /// [`PoissonScratch::build_multigrid`]): `φ += M⁻¹(b − Aφ)`, from zero
    /// when `φ`'s residual is not below zero's.
    pub fn vcycle(&self, b: &[f64], phi: &mut [f64], scratch: &mut PoissonScratch) {
        let n = self.flags.len();
        let PoissonScratch { r, z, mg, .. } = scratch;
        r.resize(n, 0.0);
        z.resize(n, 0.0);
        self.apply(phi, r);
        r.par_iter_mut()
            .zip(b.par_iter())
            .with_min_len(ROWS_MIN)
            .for_each(|(r, b)| *r = b - *r);
        // A warm start worse than zero restarts cold (this residual is the
        // test's, so the test costs no pass of its own).
        let bb = self.dot(b, b);
        if bb > 0.0 && self.dot(r, r) >= bb {
            phi.fill(0.0);
            r.copy_from_slice(b);
        }
        z.fill(0.0);
        mg.apply(r, z);
        phi.par_iter_mut()
            .zip(z.par_iter())
            .with_min_len(ROWS_MIN)
            .for_each(|(p, z)| *p += z);
    }

    /// Preconditioned conjugate gradient on `Aφ = b` from the given `φ` (or
    /// from zero when `φ`'s residual is not below zero's) until
    /// `‖r‖/‖b‖ ≤ tol` or `max_iter` iterations; `multigrid` selects the
    /// V-cycle (built by [`PoissonScratch::build_multigrid`]) over MIC(0).
    pub fn pcg(
        &self,
        b: &[f64],
        phi: &mut [f64],
        tol: f64,
        max_iter: u32,
        multigrid: bool,
        scratch: &mut PoissonScratch,
    ) -> SolveReport {
        let n = self.flags.len();
        let flags = self.flags;
        let bb = self.dot(b, b);
        if bb == 0.0 {
            phi.iter_mut().for_each(|p| *p = 0.0);
            return SolveReport::default();
        }
        let bnorm = bb.sqrt();
        let PoissonScratch {
            r,
            z,
            s,
            q,
            precon,
            mg,
            ..
        } = scratch;
        for v in [&mut *r, &mut *z, &mut *s, &mut *q] {
            v.resize(n, 0.0);
        }
        // The preconditioner writes `z` on the fluid spans only.
        z.fill(0.0);
        // Unknowns off the fluid are 0 (warm starts may carry stale values).
        phi.par_iter_mut()
            .zip(flags.par_iter())
            .with_min_len(ROWS_MIN)
            .for_each(|(p, &f)| {
                if f & SELF == 0 {
                    *p = 0.0;
                }
            });
        self.apply(phi, s);
        r.par_iter_mut()
            .zip(b.par_iter().zip(s.par_iter()))
            .with_min_len(ROWS_MIN)
            .for_each(|(r, (b, a))| *r = b - a);
        let mut rel = self.dot(r, r).sqrt() / bnorm;
        // A warm start worse than zero (the flow changed a lot since the
        // last step) restarts cold: φ = 0, r = b.
        if rel >= 1.0 {
            phi.fill(0.0);
            r.copy_from_slice(b);
            rel = 1.0;
        }
        if rel <= tol {
            return SolveReport {
                iterations: 0,
                residual: rel,
            };
        }
        if !multigrid {
            self.build_mic0(precon);
        }
        // `q` is free whenever the preconditioner runs (MIC's forward sweep).
        let mut precondition = |r: &[f64], q: &mut [f64], z: &mut [f64]| {
            if multigrid {
                mg.apply(r, z);
            } else {
                self.apply_mic0(precon, r, q, z);
            }
        };
        precondition(r, q, z);
        s.copy_from_slice(z);
        let mut sigma = self.dot(z, r);
        let mut it = 0;
        while it < max_iter {
            it += 1;
            self.apply(s, q);
            let sq = self.dot(s, q);
            if sq <= 0.0 || !sq.is_finite() {
                break;
            }
            let alpha = sigma / sq;
            rel = step_dot(phi, r, s, q, alpha).sqrt() / bnorm;
            // The last iteration needs no search direction after it.
            if rel <= tol || it == max_iter {
                break;
            }
            precondition(r, q, z);
            let sigma_new = self.dot(z, r);
            let beta = sigma_new / sigma;
            sigma = sigma_new;
            s.par_iter_mut()
                .zip(z.par_iter())
                .with_min_len(ROWS_MIN)
                .for_each(|(s, z)| *s = z + beta * *s);
        }
        SolveReport {
            iterations: it,
            residual: rel,
        }
    }
}

/// `φ += α s`, `r −= α q`, then `r · r` as [`par::dot`] sums it (the same
/// chunks and lanes: bit-identical to the three passes), in one pass.
fn step_dot(phi: &mut [f64], r: &mut [f64], s: &[f64], q: &[f64], alpha: f64) -> f64 {
    let m = r.len().div_ceil(par::CHUNK);
    let chunks: Vec<f64> = phi
        .par_chunks_mut(par::CHUNK)
        .zip(r.par_chunks_mut(par::CHUNK))
        .zip(s.par_chunks(par::CHUNK).zip(q.par_chunks(par::CHUNK)))
        .with_min_len(par::task_len(m, 1))
        .map(|((p, r), (s, q))| {
            for i in 0..r.len() {
                p[i] += alpha * s[i];
                r[i] -= alpha * q[i];
            }
            par::dot_chunk(r, r)
        })
        .collect();
    chunks.iter().sum()
}
