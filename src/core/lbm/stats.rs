//! What a step measures: mass, extreme density or depth, Mach/Froude,
//! finiteness (the check that rejects a step), and the restore of the last
//! good state's fields.

use super::rows::NodeStats;
use super::*;

impl LbmSolver {
    /// Measures the freshly written lattice (B's macroscopic fields).
    /// Statistics of the new lattice: the kernel's per-row sums (in row
    /// order), then the edge columns the fix-ups rewrote (in row order).
    pub(super) fn measure(&self, rows: &[NodeStats], fixed: [bool; 2]) -> LbmStats {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let swe = self.is_swe();
        let g_eq = self.collide_consts().g_eq;
        let mut acc = NodeStats::default();
        for r in rows {
            acc.merge(r);
        }
        for (side, &on) in fixed.iter().enumerate() {
            if !on {
                continue;
            }
            let x = if side == 0 { 1 } else { w };
            if side == 1 && w == 1 && fixed[0] {
                break;
            }
            for y in 1..=h {
                let p = y * wp + x;
                if self.solids.solid[p] == 0 {
                    acc.add(self.lat.rho[p], self.lat.ux[p], self.lat.uy[p], swe, g_eq);
                }
            }
        }
        let e = self.params.lattice_speed();
        let mut st = LbmStats {
            mass: acc.mass,
            min_value: if acc.fluid > 0 {
                acc.min
            } else {
                self.params.initial_value
            },
            max_number: acc.max_num2.sqrt(),
            max_speed: acc.max_speed2.sqrt() * e,
            fluid_nodes: acc.fluid as usize,
            nonfinite: acc.nonfinite as usize,
            ..Default::default()
        };
        st.mass_drift = if self.initial_mass > 0.0 {
            (st.mass - self.initial_mass) / self.initial_mass
        } else {
            0.0
        };
        st.over_limit = st.max_number > self.params.max_number;
        st
    }

    /// Total mass of the current state (f64, fixed row order).
    pub fn mass(&self) -> f64 {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let r0 = self.params.initial_value as f64;
        let rows: Vec<f64> = (1..=h)
            .into_par_iter()
            .map(|y| {
                let mut m = 0.0f64;
                for x in 1..=w {
                    if self.solids.solid[y * wp + x] == 0 {
                        m += r0;
                        for q in 0..9 {
                            m += self.lat.f[at(wp, y, q, x)] as f64;
                        }
                    }
                }
                m
            })
            .collect();
        rows.iter().sum()
    }

    /// Rebuilds ρ and u of the kept (pre-step) lattice after a rejected step.
    pub(super) fn restore_macroscopic(&mut self) {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let src = &self.lat.f;
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                let (mut r, mut jx, mut jy) = (self.params.initial_value, 0.0f32, 0.0f32);
                for q in 0..9 {
                    let v = src[at(wp, y, q, x)];
                    let (cx, cy) = cxy(q);
                    r += v;
                    jx += cx * v;
                    jy += cy * v;
                }
                self.lat.rho[p] = r;
                self.lat.ux[p] = if r != 0.0 { jx / r } else { 0.0 };
                self.lat.uy[p] = if r != 0.0 { jy / r } else { 0.0 };
            }
        }
    }

    /// Counts NaN/inf values in the populations and fields.
    pub fn nonfinite(&self) -> usize {
        self.lat.f.iter().filter(|v| !v.is_finite()).count()
            + self.lat.rho.iter().filter(|v| !v.is_finite()).count()
            + self.lat.ux.iter().filter(|v| !v.is_finite()).count()
            + self.lat.uy.iter().filter(|v| !v.is_finite()).count()
    }
}
