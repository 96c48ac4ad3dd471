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

use super::{FLUID, SOLID};
use crate::core::par;
use rayon::prelude::*;

/// Cell kinds and the edge behaviour: what the operator needs.
pub(crate) struct Poisson<'a> {
    pub kind: &'a [u8],
    pub nx: usize,
    pub ny: usize,
    /// Kind of the outside beyond left, right, bottom, top.
    pub outside: [u8; 4],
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
}

impl PoissonScratch {
    pub fn memory_bytes(&self) -> usize {
        (self.r.capacity()
            + self.z.capacity()
            + self.s.capacity()
            + self.q.capacity()
            + self.precon.capacity())
            * 8
    }
}

impl Poisson<'_> {
    #[inline]
    fn at(&self, i: isize, j: isize) -> u8 {
        if i < 0 {
            self.outside[0]
        } else if i >= self.nx as isize {
            self.outside[1]
        } else if j < 0 {
            self.outside[2]
        } else if j >= self.ny as isize {
            self.outside[3]
        } else {
            self.kind[j as usize * self.nx + i as usize]
        }
    }

    /// Diagonal: non-solid neighbours of a fluid cell (0 elsewhere).
    #[inline]
    fn diag(&self, i: usize, j: usize) -> f64 {
        let (i, j) = (i as isize, j as isize);
        [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)]
            .iter()
            .filter(|&&(a, b)| self.at(a, b) != SOLID)
            .count() as f64
    }

    /// `(Aφ)_c` for fluid cells, 0 elsewhere.
    #[inline]
    fn apply_at(&self, x: &[f64], i: usize, j: usize) -> f64 {
        let c = j * self.nx + i;
        if self.kind[c] != FLUID {
            return 0.0;
        }
        let nx = self.nx;
        let mut sum = 0.0;
        let (ii, jj) = (i as isize, j as isize);
        for (a, b, k) in [
            (ii - 1, jj, c.wrapping_sub(1)),
            (ii + 1, jj, c + 1),
            (ii, jj - 1, c.wrapping_sub(nx)),
            (ii, jj + 1, c + nx),
        ] {
            if self.at(a, b) == FLUID {
                sum += x[k];
            }
        }
        self.diag(i, j) * x[c] - sum
    }

    fn apply(&self, x: &[f64], out: &mut [f64]) {
        out.par_chunks_mut(self.nx)
            .enumerate()
            .for_each(|(j, row)| {
                for (i, o) in row.iter_mut().enumerate() {
                    *o = self.apply_at(x, i, j);
                }
            });
    }

    fn dot(&self, a: &[f64], b: &[f64]) -> f64 {
        par::sum(a.len(), |i| a[i] * b[i])
    }

    /// Fixed sweeps of Jacobi on `Aφ = b` from the given `φ`.
    pub fn jacobi(
        &self,
        b: &[f64],
        phi: &mut Vec<f64>,
        sweeps: u32,
        scratch: &mut PoissonScratch,
    ) -> SolveReport {
        let n = self.nx * self.ny;
        scratch.z.resize(n, 0.0);
        for _ in 0..sweeps {
            let src = &*phi;
            scratch
                .z
                .par_chunks_mut(self.nx)
                .enumerate()
                .for_each(|(j, row)| {
                    for (i, o) in row.iter_mut().enumerate() {
                        let c = j * self.nx + i;
                        *o = if self.kind[c] == FLUID {
                            let d = self.diag(i, j);
                            if d > 0.0 {
                                // φ_c = (b_c + Σ_fluid φ_n) / d.
                                (b[c] - (self.apply_at(src, i, j) - d * src[c])) / d
                            } else {
                                0.0
                            }
                        } else {
                            0.0
                        };
                    }
                });
            std::mem::swap(phi, &mut scratch.z);
        }
        SolveReport {
            iterations: sweeps,
            residual: self.residual(b, phi, scratch),
        }
    }

    /// `‖b − Aφ‖ / ‖b‖`.
    pub fn residual(&self, b: &[f64], phi: &[f64], scratch: &mut PoissonScratch) -> f64 {
        let n = self.nx * self.ny;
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

    /// Modified incomplete Cholesky, level 0 (Bridson, *Fluid Simulation for
    /// Computer Graphics*, §5.2), τ = 0.97, safety σ = 0.25.
    fn build_mic0(&self, precon: &mut Vec<f64>) {
        const TAU: f64 = 0.97;
        const SIGMA: f64 = 0.25;
        let (nx, ny) = (self.nx, self.ny);
        precon.clear();
        precon.resize(nx * ny, 0.0);
        // A_{c, c+x} = −1 when both are fluid.
        let plus_i = |i: usize, j: usize| -> f64 {
            if i + 1 < nx && self.kind[j * nx + i] == FLUID && self.kind[j * nx + i + 1] == FLUID {
                -1.0
            } else {
                0.0
            }
        };
        let plus_j = |i: usize, j: usize| -> f64 {
            if j + 1 < ny && self.kind[j * nx + i] == FLUID && self.kind[(j + 1) * nx + i] == FLUID
            {
                -1.0
            } else {
                0.0
            }
        };
        for j in 0..ny {
            for i in 0..nx {
                let c = j * nx + i;
                if self.kind[c] != FLUID {
                    continue;
                }
                let a = self.diag(i, j);
                if a == 0.0 {
                    continue;
                }
                let mut e = a;
                if i > 0 {
                    let p = precon[c - 1];
                    let ai = plus_i(i - 1, j);
                    let aj = plus_j(i - 1, j);
                    e -= (ai * p).powi(2) + TAU * ai * aj * p * p;
                }
                if j > 0 {
                    let p = precon[c - nx];
                    let aj = plus_j(i, j - 1);
                    let ai = plus_i(i, j - 1);
                    e -= (aj * p).powi(2) + TAU * aj * ai * p * p;
                }
                if e < SIGMA * a {
                    e = a;
                }
                precon[c] = 1.0 / e.sqrt();
            }
        }
    }

    /// `z = M⁻¹ r` with the MIC(0) factor (two triangular sweeps).
    fn apply_mic0(&self, precon: &[f64], r: &[f64], q: &mut [f64], z: &mut [f64]) {
        let (nx, ny) = (self.nx, self.ny);
        let fluid = |c: usize| self.kind[c] == FLUID;
        for j in 0..ny {
            for i in 0..nx {
                let c = j * nx + i;
                if !fluid(c) || precon[c] == 0.0 {
                    q[c] = 0.0;
                    continue;
                }
                let mut t = r[c];
                if i > 0 && fluid(c - 1) {
                    t += precon[c - 1] * q[c - 1];
                }
                if j > 0 && fluid(c - nx) {
                    t += precon[c - nx] * q[c - nx];
                }
                q[c] = t * precon[c];
            }
        }
        for j in (0..ny).rev() {
            for i in (0..nx).rev() {
                let c = j * nx + i;
                if !fluid(c) || precon[c] == 0.0 {
                    z[c] = 0.0;
                    continue;
                }
                let mut t = q[c];
                if i + 1 < nx && fluid(c + 1) {
                    t += precon[c] * z[c + 1];
                }
                if j + 1 < ny && fluid(c + nx) {
                    t += precon[c] * z[c + nx];
                }
                z[c] = t * precon[c];
            }
        }
    }

    /// Preconditioned conjugate gradient on `Aφ = b` from the given `φ`
    /// until `‖r‖/‖b‖ ≤ tol` or `max_iter` iterations.
    pub fn pcg(
        &self,
        b: &[f64],
        phi: &mut [f64],
        tol: f64,
        max_iter: u32,
        scratch: &mut PoissonScratch,
    ) -> SolveReport {
        let n = self.nx * self.ny;
        let bb = self.dot(b, b);
        if bb == 0.0 {
            phi.iter_mut().for_each(|p| *p = 0.0);
            return SolveReport::default();
        }
        let bnorm = bb.sqrt();
        let PoissonScratch { r, z, s, q, precon } = scratch;
        for v in [&mut *r, &mut *z, &mut *s, &mut *q] {
            v.resize(n, 0.0);
        }
        // Unknowns off the fluid are 0 (warm starts may carry stale values).
        phi.par_iter_mut()
            .zip(self.kind.par_iter())
            .for_each(|(p, &k)| {
                if k != FLUID {
                    *p = 0.0;
                }
            });
        self.apply(phi, s);
        r.par_iter_mut()
            .zip(b.par_iter().zip(s.par_iter()))
            .for_each(|(r, (b, a))| *r = b - a);
        let mut rel = self.dot(r, r).sqrt() / bnorm;
        if rel <= tol {
            return SolveReport {
                iterations: 0,
                residual: rel,
            };
        }
        self.build_mic0(precon);
        self.apply_mic0(precon, r, q, z);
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
            phi.par_iter_mut()
                .zip(s.par_iter())
                .for_each(|(p, s)| *p += alpha * s);
            r.par_iter_mut()
                .zip(q.par_iter())
                .for_each(|(r, q)| *r -= alpha * q);
            rel = self.dot(r, r).sqrt() / bnorm;
            if rel <= tol {
                break;
            }
            // q is free again: it holds the forward sweep.
            self.apply_mic0(precon, r, q, z);
            let sigma_new = self.dot(z, r);
            let beta = sigma_new / sigma;
            sigma = sigma_new;
            s.par_iter_mut()
                .zip(z.par_iter())
                .for_each(|(s, z)| *s = z + beta * *s);
        }
        SolveReport {
            iterations: it,
            residual: rel,
        }
    }
}
