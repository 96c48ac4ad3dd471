//! The D2Q9 lattice and the per-node collision shared by the fused kernel and
//! the boundary fix-ups. Everything here is in lattice units (Δx = Δt = 1).
//!
//! One equilibrium form covers both models:
//! `f_q^eq = w_q [P_q + ρ (3 c·u + 4.5 (c·u)² − 1.5 u²)]` with `P_q = ρ` for
//! Navier–Stokes and, for Zhou's shallow-water equilibrium, `P_q = 1.5 g' h²`
//! on the moving links and `P_0 = (9h − 7.5 g' h²)/4` on the rest link
//! (`g' = gΔt²/Δx²`); both satisfy `Σ w_q P_q = ρ`.
//!
//! Populations are stored *shifted*: `f̃_q = f_q − f_q^rest`, the deviation
//! from the rest equilibrium at the reference density/depth ρ_ref. The
//! deviations are small, so f32 keeps ~10× more significant digits of the
//! flow than storing `f` itself (mass and velocity sums lose no precision to
//! the large rest part).

/// `for_links!(q in [0, 1, …] => { … })`: the loop over links written out,
/// so `q` is a constant in each copy (the lattice constants fold, zero
/// components vanish, and the lane loops inside vectorise).
macro_rules! for_links {
    ($q:ident in [$($v:literal),*] => $body:block) => {
        $( { #[allow(non_upper_case_globals)] const $q: usize = $v; $body } )*
    };
}
pub(crate) use for_links;

/// Lattice velocities: rest, E, N, W, S, NE, NW, SW, SE.
pub const C: [(i32, i32); 9] = [
    (0, 0),
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];
/// Weights.
pub const W: [f32; 9] = [
    4.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 9.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
];
/// Opposite direction of each link.
pub const OPP: [usize; 9] = [0, 3, 4, 1, 2, 7, 8, 5, 6];
const CX: [f32; 9] = [0.0, 1.0, 0.0, -1.0, 0.0, 1.0, -1.0, -1.0, 1.0];
const CY: [f32; 9] = [0.0, 0.0, 1.0, 0.0, -1.0, 1.0, 1.0, -1.0, -1.0];

/// Constants of one collision, in lattice units.
#[derive(Debug, Clone, Copy)]
pub struct Collide {
    /// Base relaxation time τ.
    pub tau: f32,
    /// TRT magic parameter Λ (ignored by BGK).
    pub magic: f32,
    /// `18 √2 C_s²` of the Smagorinsky model.
    pub smag: f32,
    /// Uniform body acceleration (lattice units).
    pub accel: [f32; 2],
    /// Shallow water: `g' = g Δt²/Δx²` in the equilibrium (1/m).
    pub g_eq: f32,
    /// Shallow water: `g Δt²/Δx · ∇z_b`, the bed-slope force per unit depth.
    pub slope: [f32; 2],
    /// Shallow water: `g n² Δx` of Manning friction (the `h^⅓` comes per node).
    pub manning: f32,
    /// Optional limit on `|u|` relative to `c_s` (NS) or `√(g'h)` (SWE).
    pub limit: Option<f32>,
    /// Reference density/depth of the shift.
    pub rho_ref: f32,
    /// Shallow water: nodes shallower than this are "dry" and relax to rest
    /// (u = 0, no force); 0 turns it off.
    pub dry: f32,
}

/// Equilibrium populations.
#[inline(always)]
pub fn equilibrium<const SWE: bool>(rho: f32, ux: f32, uy: f32, g_eq: f32) -> [f32; 9] {
    // Shifted by the rest state of zero density: the full equilibrium.
    equilibrium_shifted::<SWE>(rho, rho, ux, uy, g_eq)
}

/// Equilibrium minus the rest equilibrium at `rho − drho`, computed from the
/// deviation `drho` without cancellation.
#[inline(always)]
pub fn equilibrium_shifted<const SWE: bool>(
    rho: f32,
    drho: f32,
    ux: f32,
    uy: f32,
    g_eq: f32,
) -> [f32; 9] {
    let usq = 1.5 * (ux * ux + uy * uy);
    // Deviation of P_q and P_0 from their rest values.
    let (dp, dp0) = if SWE {
        let r0 = rho - drho;
        let dp = 1.5 * g_eq * drho * (rho + r0);
        (dp, 0.25 * (9.0 * drho - 5.0 * dp))
    } else {
        (drho, drho)
    };
    let mut f = [0.0; 9];
    f[0] = W[0] * (dp0 - rho * usq);
    for q in 1..9 {
        let cu = CX[q] * ux + CY[q] * uy;
        f[q] = W[q] * (dp + rho * (3.0 * cu + 4.5 * cu * cu - usq));
    }
    f
}

/// Output of one node's collision.
#[derive(Debug, Clone, Copy)]
pub struct NodeOut {
    /// Post-collision populations.
    pub f: [f32; 9],
    /// Density or depth.
    pub rho: f32,
    /// Velocity (lattice units, half-force corrected).
    pub u: [f32; 2],
}

/// Moments, forcing and TRT/BGK collision (with optional Smagorinsky) of one
/// node's post-streaming shifted populations (returns shifted ones). Guo forcing: the velocity includes half
/// the force, and the source term is split into its symmetric part (relaxed
/// with τ⁺) and antisymmetric part (τ⁻).
#[inline(always)]
pub fn collide<const SWE: bool, const TRT: bool, const SMAG: bool>(
    f: [f32; 9],
    k: &Collide,
) -> NodeOut {
    // One node is one lane of the lane kernel: a single implementation.
    let fl: [[f32; 1]; 9] = f.map(|v| [v]);
    let (mut out, mut rho, mut ux, mut uy) = ([[0.0; 1]; 9], [0.0; 1], [0.0; 1], [0.0; 1]);
    collide_lanes::<SWE, TRT, SMAG, 1>(&fl, k, &mut out, &mut rho, &mut ux, &mut uy);
    NodeOut {
        f: out.map(|v| v[0]),
        rho: rho[0],
        u: [ux[0], uy[0]],
    }
}

/// Moments, forcing and TRT/BGK collision over `N` nodes at once, every
/// statement a loop over lanes (so it vectorises); [`collide`] is its
/// one-lane case, so lanes and single nodes agree bit for bit.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn collide_lanes<const SWE: bool, const TRT: bool, const SMAG: bool, const N: usize>(
    f: &[[f32; N]; 9],
    k: &Collide,
    out: &mut [[f32; N]; 9],
    rho: &mut [f32; N],
    ux: &mut [f32; N],
    uy: &mut [f32; N],
) {
    // Navier–Stokes without a body force drops every forcing term (most
    // channel and cavity flows): the terms are zero, but IEEE arithmetic
    // does not let the compiler remove them.
    if !SWE && k.accel == [0.0; 2] {
        lanes::<SWE, TRT, SMAG, false, N>(f, k, out, rho, ux, uy)
    } else {
        lanes::<SWE, TRT, SMAG, true, N>(f, k, out, rho, ux, uy)
    }
}

/// `c · x` for a lattice constant `c ∈ {−1, 0, 1}` folded at compile time
/// (`0.0 * x` is not 0 in IEEE arithmetic, so the compiler cannot drop it).
#[inline(always)]
fn cmul(c: f32, x: f32) -> f32 {
    if c == 0.0 {
        0.0
    } else if c == 1.0 {
        x
    } else if c == -1.0 {
        -x
    } else {
        c * x
    }
}

/// `a + c · x` for a lattice constant `c`: no operation when `c = 0`.
#[inline(always)]
fn cmadd(a: f32, c: f32, x: f32) -> f32 {
    if c == 0.0 { a } else { a + cmul(c, x) }
}

/// `c_x u_x + c_y u_y` for lattice constants (no multiplications).
#[inline(always)]
fn cdot(cx: f32, cy: f32, x: f32, y: f32) -> f32 {
    if cx == 0.0 {
        cmul(cy, y)
    } else {
        cmadd(cmul(cx, x), cy, y)
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn lanes<const SWE: bool, const TRT: bool, const SMAG: bool, const FORCE: bool, const N: usize>(
    f: &[[f32; N]; 9],
    k: &Collide,
    out: &mut [[f32; N]; 9],
    rho: &mut [f32; N],
    ux: &mut [f32; N],
    uy: &mut [f32; N],
) {
    let (mut drho, mut jx, mut jy) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
    for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
        for l in 0..N {
            drho[l] += f[q][l];
            jx[l] = cmadd(jx[l], CX[q], f[q][l]);
            jy[l] = cmadd(jy[l], CY[q], f[q][l]);
        }
    });
    let (mut inv, mut fx, mut fy) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
    for l in 0..N {
        rho[l] = k.rho_ref + drho[l];
        inv[l] = 1.0 / rho[l];
        if FORCE {
            fx[l] = rho[l] * k.accel[0];
            fy[l] = rho[l] * k.accel[1];
        }
    }
    if SWE {
        for l in 0..N {
            fx[l] -= rho[l] * k.slope[0];
            fy[l] -= rho[l] * k.slope[1];
        }
        if k.manning > 0.0 {
            for l in 0..N {
                let (ux0, uy0) = (jx[l] * inv[l], jy[l] * inv[l]);
                let cf = k.manning * inv_cbrt(rho[l].max(1e-6));
                let s = (ux0 * ux0 + uy0 * uy0).sqrt();
                fx[l] -= cf * ux0 * s;
                fy[l] -= cf * uy0 * s;
            }
        }
    }
    for l in 0..N {
        if FORCE {
            ux[l] = (jx[l] + 0.5 * fx[l]) * inv[l];
            uy[l] = (jy[l] + 0.5 * fy[l]) * inv[l];
        } else {
            ux[l] = jx[l] * inv[l];
            uy[l] = jy[l] * inv[l];
        }
    }
    if SWE && k.dry > 0.0 {
        for l in 0..N {
            let wet = rho[l] >= k.dry;
            ux[l] = if wet { ux[l] } else { 0.0 };
            uy[l] = if wet { uy[l] } else { 0.0 };
            fx[l] = if wet { fx[l] } else { 0.0 };
            fy[l] = if wet { fy[l] } else { 0.0 };
        }
    }
    if let Some(lim) = k.limit {
        for l in 0..N {
            let c = if SWE {
                (k.g_eq * rho[l]).max(0.0).sqrt()
            } else {
                1.0 / 3f32.sqrt()
            };
            let s2 = ux[l] * ux[l] + uy[l] * uy[l];
            let m = lim * c;
            let sc = if s2 > m * m { m / s2.sqrt() } else { 1.0 };
            ux[l] *= sc;
            uy[l] *= sc;
        }
    }
    if !SWE && !SMAG && !FORCE {
        // Navier–Stokes without force or eddy viscosity: the equilibrium of a
        // link pair splits into the part even in c (A) and the odd part (B),
        // which are exactly TRT's symmetric and antisymmetric equilibria; the
        // relaxation acts on them directly (measured +10 % BGK, +15 % TRT).
        let wp = 1.0 / k.tau;
        let wm = if TRT && k.tau != 1.0 {
            1.0 / (0.5 + k.magic / (k.tau - 0.5))
        } else {
            wp
        };
        for l in 0..N {
            let usq = 1.5 * (ux[l] * ux[l] + uy[l] * uy[l]);
            let e0 = W[0] * (drho[l] - rho[l] * usq);
            out[0][l] = f[0][l] - wp * (f[0][l] - e0);
            for_links!(q in [1, 2, 5, 6] => {
                let o = OPP[q];
                let cu = cdot(CX[q], CY[q], ux[l], uy[l]);
                let a = W[q] * (drho[l] + rho[l] * (4.5 * cu * cu - usq));
                let b = W[q] * 3.0 * rho[l] * cu;
                if TRT {
                    let (sp, sm) = (0.5 * (f[q][l] + f[o][l]), 0.5 * (f[q][l] - f[o][l]));
                    let (rp, rm) = (wp * (sp - a), wm * (sm - b));
                    out[q][l] = f[q][l] - rp - rm;
                    out[o][l] = f[o][l] - rp + rm;
                } else {
                    out[q][l] = f[q][l] - wp * (f[q][l] - (a + b));
                    out[o][l] = f[o][l] - wp * (f[o][l] - (a - b));
                }
            });
        }
        return;
    }
    // `equilibrium_shifted`, written lane-wise: per-lane calls returning
    // [f32; 9] would transpose through the stack (measured ~5 % slower).
    let mut feq = [[0.0f32; N]; 9];
    for l in 0..N {
        let usq = 1.5 * (ux[l] * ux[l] + uy[l] * uy[l]);
        let (dp, dp0) = if SWE {
            let r0 = rho[l] - drho[l];
            let dp = 1.5 * k.g_eq * drho[l] * (rho[l] + r0);
            (dp, 0.25 * (9.0 * drho[l] - 5.0 * dp))
        } else {
            (drho[l], drho[l])
        };
        feq[0][l] = W[0] * (dp0 - rho[l] * usq);
        for_links!(q in [1, 2, 3, 4, 5, 6, 7, 8] => {
            let cu = cdot(CX[q], CY[q], ux[l], uy[l]);
            feq[q][l] = W[q] * (dp + rho[l] * (3.0 * cu + 4.5 * cu * cu - usq));
        });
    }
    let mut tau = [k.tau; N];
    if SMAG {
        for l in 0..N {
            let (mut pxx, mut pyy, mut pxy) = (0.0f32, 0.0f32, 0.0f32);
            for_links!(q in [1, 2, 3, 4, 5, 6, 7, 8] => {
                let d = f[q][l] - feq[q][l];
                pxx = cmadd(pxx, CX[q] * CX[q], d);
                pyy = cmadd(pyy, CY[q] * CY[q], d);
                pxy = cmadd(pxy, CX[q] * CY[q], d);
            });
            let pi = (pxx * pxx + pyy * pyy + 2.0 * pxy * pxy).sqrt();
            tau[l] = 0.5 * (tau[l] + (tau[l] * tau[l] + k.smag * pi * inv[l]).sqrt());
        }
    }
    if SWE && k.dry > 0.0 {
        for l in 0..N {
            tau[l] = if rho[l] < k.dry { 1.0 } else { tau[l] };
        }
    }
    for l in 0..N {
        let wp = 1.0 / tau[l];
        let wm = if TRT && tau[l] != 1.0 {
            1.0 / (0.5 + k.magic / (tau[l] - 0.5))
        } else {
            wp
        };
        let uf = ux[l] * fx[l] + uy[l] * fy[l];
        out[0][l] = f[0][l] - wp * (f[0][l] - feq[0][l]);
        if FORCE {
            out[0][l] += (1.0 - 0.5 * wp) * W[0] * (-3.0 * uf);
        }
        for_links!(q in [1, 2, 5, 6] => {
            let o = OPP[q];
            let (sp, sm) = (0.5 * (f[q][l] + f[o][l]), 0.5 * (f[q][l] - f[o][l]));
            let (ep, em) = (0.5 * (feq[q][l] + feq[o][l]), 0.5 * (feq[q][l] - feq[o][l]));
            let (relax_p, relax_m) = if FORCE {
                let cu = cdot(CX[q], CY[q], ux[l], uy[l]);
                let cf = cdot(CX[q], CY[q], fx[l], fy[l]);
                let s_plus = W[q] * (9.0 * cu * cf - 3.0 * uf);
                let s_minus = W[q] * 3.0 * cf;
                (
                    -wp * (sp - ep) + (1.0 - 0.5 * wp) * s_plus,
                    -wm * (sm - em) + (1.0 - 0.5 * wm) * s_minus,
                )
            } else {
                (-wp * (sp - ep), -wm * (sm - em))
            };
            out[q][l] = f[q][l] + relax_p + relax_m;
            out[o][l] = f[o][l] + relax_p - relax_m;
        });
    }
}

/// Lattice direction components as floats.
#[inline(always)]
pub fn cxy(q: usize) -> (f32, f32) {
    (CX[q], CY[q])
}

/// `x^(−1/3)` for `x > 0` by a bit-level guess and three Newton steps
/// (relative error ~1e-7; unlike `cbrt` it vectorises).
#[inline(always)]
pub fn inv_cbrt(x: f32) -> f32 {
    let mut y = f32::from_bits(0x54a2_fa8c_u32.wrapping_sub(x.to_bits() / 3));
    for _ in 0..3 {
        y = y * (4.0 - x * y * y * y) * (1.0 / 3.0);
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_collision_is_bit_identical_to_the_scalar_one() {
        let k = Collide {
            tau: 0.52,
            magic: 3.0 / 16.0,
            smag: 18.0 * 2f32.sqrt() * 0.18 * 0.18,
            accel: [1e-5, -2e-6],
            g_eq: 0.03,
            slope: [-1e-4, 0.0],
            manning: 0.002,
            limit: Some(0.9),
            rho_ref: 0.1,
            dry: 0.0999,
        };
        let mut f = [[0.0f32; 8]; 9];
        let mut s = 1u32;
        for q in 0..9 {
            for l in 0..8 {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                f[q][l] = ((s >> 8) as f32 / (1 << 24) as f32 - 0.5) * 0.01;
            }
        }
        let (mut out, mut r, mut ux, mut uy) = ([[0.0; 8]; 9], [0.0; 8], [0.0; 8], [0.0; 8]);
        collide_lanes::<true, true, true, 8>(&f, &k, &mut out, &mut r, &mut ux, &mut uy);
        for l in 0..8 {
            let n = collide::<true, true, true>(std::array::from_fn(|q| f[q][l]), &k);
            assert_eq!(n.rho.to_bits(), r[l].to_bits());
            assert_eq!(n.u[0].to_bits(), ux[l].to_bits());
            for q in 0..9 {
                assert_eq!(n.f[q].to_bits(), out[q][l].to_bits(), "lane {l} link {q}");
            }
        }
    }

    #[test]
    fn inv_cbrt_is_accurate() {
        for x in [1e-6f32, 1e-3, 0.0123, 0.1, 1.0, 7.5, 1e3] {
            let e = (x as f64).powf(-1.0 / 3.0);
            let r = (inv_cbrt(x) as f64 - e).abs() / e;
            assert!(r < 1e-6, "x = {x}: {r}");
        }
    }

    #[test]
    fn equilibria_have_the_right_moments() {
        let g = 0.05;
        for swe in [false, true] {
            let (r, ux, uy) = (0.8f32, 0.05f32, -0.03f32);
            let f = if swe {
                equilibrium::<true>(r, ux, uy, g)
            } else {
                equilibrium::<false>(r, ux, uy, g)
            };
            let m: f32 = f.iter().sum();
            let jx: f32 = (0..9).map(|q| cxy(q).0 * f[q]).sum();
            let pxx: f32 = (0..9).map(|q| cxy(q).0 * cxy(q).0 * f[q]).sum();
            let p = if swe { 0.5 * g * r * r } else { r / 3.0 };
            assert!((m - r).abs() < 1e-6 && (jx - r * ux).abs() < 1e-6);
            assert!((pxx - (p + r * ux * ux)).abs() < 1e-6, "Π_xx {pxx}");
        }
    }
}
