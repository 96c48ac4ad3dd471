//! Restarted GMRES (Saad & Schultz 1986) for matrix-free, non-symmetric systems.
//!
//! Used by IISPH's pressure solve: its operator (divergence of the pressure
//! acceleration) is not symmetric once walls mirror pressure, so conjugate
//! gradients do not apply, and relaxed Jacobi needs thousands of iterations to
//! remove a smooth pressure error from a deep column (its smooth modes decay by
//! ~1 − ω(π/N)² per iteration for N rows). GMRES minimises the true residual's
//! 2-norm over the Krylov space, so it cannot diverge and it converges smooth
//! modes in tens of iterations.
//!
//! Right preconditioning by an inverse diagonal `minv`: a zero entry fixes that
//! unknown (it keeps its start value), which is how the pressure solve holds
//! free-surface particles at `p = 0`. The caller's `apply` must then return 0
//! in the fixed rows, and `b` must be 0 there. Vectors are f64; dot products are
//! [`par::sum`]s, so the result is bit-identical whatever the thread count.

use crate::core::par;
use rayon::prelude::*;

/// Outcome of one [`Gmres::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GmresReport {
    /// Operator applications, the start residual's included.
    pub applications: u32,
    /// Arnoldi iterations (one operator application each).
    pub iterations: u32,
    /// `‖b − A x‖₂` before the solve.
    pub initial_residual: f64,
    /// `‖b − A x‖₂` after it (the recurrence's value, checked at each restart).
    pub residual: f64,
}

/// Restarted GMRES with reusable buffers.
#[derive(Debug, Clone, Default)]
pub struct Gmres {
    /// Krylov basis `v_0 … v_m`.
    basis: Vec<Vec<f64>>,
    /// Scratch: preconditioned vector and operator output.
    z: Vec<f64>,
    w: Vec<f64>,
    /// Hessenberg matrix (row-major, `m + 1` rows of `m`), Givens rotations,
    /// rotated residual vector and the small solve's result.
    hess: Vec<f64>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    y: Vec<f64>,
}

impl Gmres {
    /// Bytes held by the buffers.
    pub fn memory_bytes(&self) -> usize {
        [
            &self.z, &self.w, &self.hess, &self.cs, &self.sn, &self.g, &self.y,
        ]
        .into_iter()
        .chain(&self.basis)
        .map(Vec::capacity)
        .sum::<usize>()
            * std::mem::size_of::<f64>()
    }

    /// Solves `A x = b` from the start value in `x` until `‖b − A x‖₂ ≤ stop`
    /// or `max_iterations` Arnoldi steps, restarting every `restart` steps.
    /// `apply(x, y)` writes `y = A x`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        x: &mut [f64],
        b: &[f64],
        minv: &[f64],
        restart: usize,
        stop: f64,
        max_iterations: u32,
        mut apply: impl FnMut(&[f64], &mut [f64]),
    ) -> GmresReport {
        let n = x.len();
        let m = restart.max(1);
        if self.basis.len() < m + 1 {
            self.basis.resize_with(m + 1, Vec::new);
        }
        for v in self.basis.iter_mut().chain([&mut self.z, &mut self.w]) {
            v.resize(n, 0.0);
        }
        self.hess.resize((m + 1) * m, 0.0);
        for v in [&mut self.cs, &mut self.sn, &mut self.y] {
            v.resize(m, 0.0);
        }
        self.g.resize(m + 1, 0.0);
        let (hess, cs, sn, g) = (&mut self.hess, &mut self.cs, &mut self.sn, &mut self.g);
        let mut report = GmresReport {
            applications: 0,
            iterations: 0,
            initial_residual: 0.0,
            residual: 0.0,
        };
        loop {
            // r = b − A x into v_0.
            apply(x, &mut self.w);
            report.applications += 1;
            let w = &self.w;
            gather(&mut self.basis[0], |i| b[i] - w[i]);
            let beta = norm(&self.basis[0]);
            if report.applications == 1 {
                report.initial_residual = beta;
            }
            report.residual = beta;
            if beta <= stop || report.iterations >= max_iterations || beta == 0.0 {
                return report;
            }
            scale(&mut self.basis[0], 1.0 / beta);
            g.fill(0.0);
            g[0] = beta;
            let mut k = 0;
            for j in 0..m {
                let vj = &self.basis[j];
                gather(&mut self.z, |i| minv[i] * vj[i]);
                apply(&self.z, &mut self.w);
                report.applications += 1;
                report.iterations += 1;
                // Modified Gram–Schmidt against v_0 … v_j.
                for i in 0..=j {
                    let vi = &self.basis[i];
                    let w = &self.w;
                    let hij = par::sum(n, |k| w[k] * vi[k]);
                    hess[i * m + j] = hij;
                    axpy(&mut self.w, -hij, vi);
                }
                let hn = norm(&self.w);
                // Earlier rotations, then the one that zeroes h_{j+1,j}.
                for i in 0..j {
                    let (a, b) = (hess[i * m + j], hess[(i + 1) * m + j]);
                    hess[i * m + j] = cs[i] * a + sn[i] * b;
                    hess[(i + 1) * m + j] = -sn[i] * a + cs[i] * b;
                }
                let a = hess[j * m + j];
                let r = a.hypot(hn);
                (cs[j], sn[j]) = if r > 0.0 { (a / r, hn / r) } else { (1.0, 0.0) };
                hess[j * m + j] = r;
                g[j + 1] = -sn[j] * g[j];
                g[j] *= cs[j];
                k = j + 1;
                report.residual = g[j + 1].abs();
                if report.residual <= stop || report.iterations >= max_iterations || hn == 0.0 {
                    break;
                }
                if j + 1 < m {
                    let inv = 1.0 / hn;
                    let w = &self.w;
                    gather(&mut self.basis[j + 1], |i| w[i] * inv);
                }
            }
            // y = H⁻¹ g (upper triangular), x += M⁻¹ V y.
            let y = &mut self.y[..k];
            for i in (0..k).rev() {
                let mut s = g[i];
                for (l, yl) in y.iter().enumerate().skip(i + 1) {
                    s -= hess[i * m + l] * yl;
                }
                y[i] = if hess[i * m + i] != 0.0 {
                    s / hess[i * m + i]
                } else {
                    0.0
                };
            }
            let basis = &self.basis;
            x.par_iter_mut()
                .with_min_len(par::CHUNK)
                .enumerate()
                .for_each(|(i, xi)| {
                    let mut s = 0.0;
                    for (l, yl) in y.iter().enumerate() {
                        s += yl * basis[l][i];
                    }
                    *xi += minv[i] * s;
                });
            if report.residual <= stop || report.iterations >= max_iterations {
                return report;
            }
        }
    }
}

// Vector operations: a few flops per element, so tasks get a whole reduction
// chunk (spawning rayon tasks for less costs more than the work).

fn norm(v: &[f64]) -> f64 {
    par::sum(v.len(), |i| v[i] * v[i]).sqrt()
}

fn scale(v: &mut [f64], s: f64) {
    v.par_iter_mut()
        .with_min_len(par::CHUNK)
        .for_each(|x| *x *= s);
}

fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    y.par_iter_mut()
        .zip(x.par_iter())
        .with_min_len(par::CHUNK)
        .for_each(|(y, x)| *y += a * x);
}

fn gather(out: &mut [f64], f: impl Fn(usize) -> f64 + Sync + Send) {
    out.par_iter_mut()
        .with_min_len(par::CHUNK)
        .enumerate()
        .for_each(|(i, o)| *o = f(i));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D convection–diffusion `−u'' + c u' = 1` on n nodes, u = 0 at both ends
    /// (upwind convection: non-symmetric).
    fn apply(c: f64, x: &[f64], y: &mut [f64]) {
        let n = x.len();
        let hx = 1.0 / (n + 1) as f64;
        for i in 0..n {
            let l = if i > 0 { x[i - 1] } else { 0.0 };
            let r = if i + 1 < n { x[i + 1] } else { 0.0 };
            y[i] = (2.0 * x[i] - l - r) / (hx * hx) + c * (x[i] - l) / hx;
        }
    }

    #[test]
    fn solves_a_non_symmetric_system_and_fixes_zero_preconditioned_rows() {
        let n = 200;
        let hx = 1.0 / (n + 1) as f64;
        let b = vec![1.0; n];
        let minv = vec![hx * hx / 2.0; n];
        let mut x = vec![0.0; n];
        let stop = 1e-8 * (n as f64).sqrt();
        let rep =
            Gmres::default().solve(&mut x, &b, &minv, 30, stop, 2000, |x, y| apply(20.0, x, y));
        let mut y = vec![0.0; n];
        apply(20.0, &x, &mut y);
        let res = y
            .iter()
            .zip(&b)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(rep.residual <= stop, "{rep:?}");
        // The recurrence's residual is the true one.
        assert!(
            (res - rep.residual).abs() <= 1e-6 * rep.initial_residual,
            "{res} vs {rep:?}"
        );
        // Jacobi needs ~(2n²/π²) ln(10⁸) ≈ 150,000 sweeps for this; GMRES(30) ~600.
        assert!(rep.iterations < 2000, "{rep:?}");

        // A fixed row (zero preconditioner, zero rhs, operator output masked) keeps its start value.
        let mut minv2 = minv.clone();
        minv2[50] = 0.0;
        let mut b2 = b.clone();
        b2[50] = 0.0;
        let mut x2 = vec![0.0; n];
        Gmres::default().solve(&mut x2, &b2, &minv2, 30, stop, 2000, |x, y| {
            apply(20.0, x, y);
            y[50] = 0.0;
        });
        assert_eq!(x2[50], 0.0);
        apply(20.0, &x2, &mut y);
        for i in (0..n).filter(|&i| i != 50) {
            assert!((y[i] - 1.0).abs() < 1e-5, "row {i}: {}", y[i]);
        }
    }
}
