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

    /// Mass the coming step streams into the lattice's inner columns through
    /// the faces next to the open left/right edges: the populations of the
    /// pre-step lattice that cross the face between columns 1 and 2 (and
    /// between `w − 1` and `w`), in minus out; a population bound for a solid
    /// node is bounced back, not counted.
    pub(super) fn edge_inflow(&self, fixed: [bool; 2]) -> f64 {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        if w < 3 {
            return 0.0;
        }
        let f = &self.lat.f;
        let mut net = 0.0f64;
        for (side, &on) in fixed.iter().enumerate() {
            if !on {
                continue;
            }
            // The face between `outer` (edge column) and `inner`; inward is ±x.
            let (outer, inner, inward) = if side == 0 { (1, 2, 1) } else { (w, w - 1, -1) };
            for y in 1..=h {
                if self.solids.solid[y * wp + outer] != 0 || self.solids.solid[y * wp + inner] != 0
                {
                    continue;
                }
                for q in 1..9 {
                    let (cx, cy) = C[q];
                    // A population bound for a solid node bounces back: it does not cross.
                    let ty = (y as i32 + cy) as usize;
                    if cx == inward && self.solids.solid[ty * wp + inner] == 0 {
                        net += f[at(wp, y, q, outer)] as f64;
                    } else if cx == -inward && self.solids.solid[ty * wp + outer] == 0 {
                        net -= f[at(wp, y, q, inner)] as f64;
                    }
                }
            }
        }
        net
    }

    /// Mass held in the open edge columns of lattice `buf` (A or B): the
    /// edges' own content, outside the face fluxes of [`Self::edge_inflow`].
    pub(super) fn edge_mass(&self, buf: &[f32], fixed: [bool; 2]) -> f64 {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let r0 = self.params.initial_value as f64;
        let mut m = 0.0f64;
        for (side, &on) in fixed.iter().enumerate() {
            let x = if side == 0 { 1 } else { w };
            if !on || (side == 1 && w == 1 && fixed[0]) {
                continue;
            }
            for y in 1..=h {
                if self.solids.solid[y * wp + x] == 0 {
                    m += r0 + (0..9).map(|q| buf[at(wp, y, q, x)] as f64).sum::<f64>();
                }
            }
        }
        m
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
