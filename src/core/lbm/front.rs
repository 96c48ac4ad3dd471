//! Hybrid wet/dry front for shallow water ([`ShallowWater::front_depth`]).
//!
//! The lattice cannot carry a front running onto a dry bed: the first
//! shallow node takes the deep side's kinetic populations at the lattice
//! speed, and its rest population goes negative whatever the relaxation
//! (`tests/lbm_physics.rs`, Ritter; `docs/prototypes/ritter_hybrid_1d.rs`).
//! Nodes shallower than `front_depth` are therefore advanced by first-order
//! HLL finite volumes, which keep the depth non-negative and are exact on a
//! dry bed, and each lattice node next to them is coupled through its links:
//!
//! | pass | when | what |
//! |---|---|---|
//! | [`LbmSolver::front_prepare`] | before the row kernel | flag the finite-volume nodes (shallow, or a lattice node with no lattice neighbour); compute every link flux from the pre-step fields; give a finite-volume node's population towards a lattice neighbour the value that makes the net mass through that link the flux |
//! | [`LbmSolver::front_finish`] | after the row kernel | store the finite-volume nodes' new depth and velocity, and their equilibrium populations (where a node starts when it gets deep enough to rejoin the lattice) |
//!
//! Fluxes run along all eight links with weights `6 w_q`, the D2Q9 quadrature
//! of the divergence (`Σ 6 w_q (F·c_q)` at the link midpoints is `∇·F`), so the
//! mass a finite-volume node exchanges with a lattice node is what the
//! lattice itself would exchange (`f_q − f_q̄ = 6 w_q c_q·j` at equilibrium).
//! Each link's flux is computed once, in the direction of its positive
//! member (E, N, NE, NW), and taken negated by the other node, so the two
//! sides see the same bits and mass is conserved. Walls are reflective
//! ghost states moving with the wall. Edge columns with an inlet or outlet
//! stay on the lattice (their fix-ups rewrite them).

use super::*;

/// `link_node` bit: an interpolated-wall node (the wall fix-up redoes it).
pub(super) const LINKED: u8 = 1;
/// `link_node` bit: a finite-volume front node (this module redoes it).
pub(super) const FINITE_VOLUME: u8 = 2;

/// Links whose flux is computed (the other four are their opposites).
const POSITIVE: [usize; 4] = [1, 2, 5, 6];
/// Below this fraction of `front_depth` a node's velocity is taken as zero
/// (its momentum over a vanishing depth is noise).
const STILL: f32 = 1e-6;

/// A finite-volume node's new state (lattice units).
#[derive(Debug, Clone, Copy)]
struct FvNode {
    p: u32,
    h: f32,
    jx: f32,
    jy: f32,
}

/// One row's finite-volume nodes (new states) and its writes into lattice A.
type RowOut = (Vec<FvNode>, Vec<(u32, f32)>);

/// Front state kept between the two passes of a step.
#[derive(Debug, Clone, Default)]
pub(super) struct Front {
    /// The step has finite-volume nodes.
    pub(super) active: bool,
    /// Per lattice row: the finite-volume nodes' new states and the coupling
    /// writes (buffers kept between steps).
    rows: Vec<RowOut>,
    /// Entries of lattice A that the coupling overwrote, with their old
    /// values (put back when the step is rejected).
    saved: Vec<(u32, f32)>,
}

impl Front {
    /// Bytes held.
    pub(super) fn memory_bytes(&self) -> usize {
        self.rows
            .iter()
            .map(|(n, w)| {
                n.capacity() * std::mem::size_of::<FvNode>()
                    + w.capacity() * std::mem::size_of::<(u32, f32)>()
            })
            .sum::<usize>()
            + self.saved.capacity() * std::mem::size_of::<(u32, f32)>()
    }
}

/// Depth and velocity of one side of a face (lattice units).
#[derive(Debug, Clone, Copy)]
struct Side {
    h: f32,
    u: [f32; 2],
}

/// HLL flux `(mass, x momentum, y momentum)` from side `a` to side `b`
/// through a face of unit normal `n` (lattice units, `g = g Δt²/Δx²`), with
/// the dry-bed wave speeds of Toro (2001) when a side is dry.
fn hll(g: f32, n: [f32; 2], a: Side, b: Side) -> [f32; 3] {
    if a.h <= 0.0 && b.h <= 0.0 {
        return [0.0; 3];
    }
    let (ua, ub) = (a.u[0] * n[0] + a.u[1] * n[1], b.u[0] * n[0] + b.u[1] * n[1]);
    let (ca, cb) = ((g * a.h).sqrt(), (g * b.h).sqrt());
    let sl = if a.h <= 0.0 {
        ub - 2.0 * cb
    } else if b.h <= 0.0 {
        ua - ca
    } else {
        (ua - ca).min(ub - cb)
    };
    let sr = if b.h <= 0.0 {
        ua + 2.0 * ca
    } else if a.h <= 0.0 {
        ub + cb
    } else {
        (ua + ca).max(ub + cb)
    };
    let flux = |s: Side, un: f32| {
        let p = 0.5 * g * s.h * s.h;
        [
            s.h * un,
            s.h * un * s.u[0] + p * n[0],
            s.h * un * s.u[1] + p * n[1],
        ]
    };
    let (fa, fb) = (flux(a, ua), flux(b, ub));
    if sl >= 0.0 {
        return fa;
    }
    if sr <= 0.0 {
        return fb;
    }
    let (qa, qb) = (
        [a.h, a.h * a.u[0], a.h * a.u[1]],
        [b.h, b.h * b.u[0], b.h * b.u[1]],
    );
    let d = 1.0 / (sr - sl);
    std::array::from_fn(|i| (sr * fa[i] - sl * fb[i] + sl * sr * (qb[i] - qa[i])) * d)
}

impl LbmSolver {
    /// The wet/dry front depth (m), 0 when the front is off or the model is
    /// Navier–Stokes.
    pub(super) fn front_depth(&self) -> f32 {
        match self.params.model {
            LbmModel::ShallowWater(s) => s.front_depth,
            LbmModel::NavierStokes => 0.0,
        }
    }

    /// Depth below which a front node's velocity is taken as zero.
    fn still_depth(&self) -> f32 {
        STILL * self.front_depth()
    }

    /// Padded index of the interior neighbour of `(y, x)` along `(cx, cy)`:
    /// wrapped across periodic edges, the (solid) ghost node otherwise.
    #[inline]
    fn neighbour(&self, y: usize, x: usize, cx: i32, cy: i32) -> usize {
        let (w, h) = (self.params.width as i32, self.params.height as i32);
        if x > 1 && (x as i32) < w && y > 1 && (y as i32) < h {
            return ((y as i32 + cy) as usize) * self.lat.wp + (x as i32 + cx) as usize;
        }
        let (mut nx, mut ny) = (x as i32 + cx, y as i32 + cy);
        if self.params.edges[0] == LbmEdge::Periodic {
            nx = (nx - 1).rem_euclid(w) + 1;
        }
        if self.params.edges[2] == LbmEdge::Periodic {
            ny = (ny - 1).rem_euclid(h) + 1;
        }
        ny as usize * self.lat.wp + nx as usize
    }

    /// Flags the front's finite-volume nodes, computes their new states from
    /// the pre-step fields, and writes their populations towards lattice
    /// neighbours into lattice A (before the ghost sync, so periodic ghosts
    /// carry them). Sets `front.active`.
    pub(super) fn front_prepare(&mut self, k: &Collide, fixed: [bool; 2]) {
        let hw = self.front_depth();
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let on_edge = |x: usize| (fixed[0] && x == 1) || (fixed[1] && x == w);
        // Shallow nodes.
        {
            let (rho, solid) = (&self.lat.rho, &self.solids.solid);
            self.solids.link_node[wp..wp * (h + 1)]
                .par_chunks_mut(wp)
                .enumerate()
                .for_each(|(r, row)| {
                    let y = r + 1;
                    for x in 1..=w {
                        let p = y * wp + x;
                        let fv = solid[p] == 0 && !on_edge(x) && (rho[p].is_nan() || rho[p] < hw);
                        row[x] = (row[x] & LINKED) | if fv { FINITE_VOLUME } else { 0 };
                    }
                });
        }
        // Lattice nodes with no lattice neighbour (nothing to stream with but
        // coupled links) join the finite volumes.
        let lattice = |s: &Self, p: usize| {
            s.solids.solid[p] == 0 && s.solids.link_node[p] & FINITE_VOLUME == 0
        };
        let isolated: Vec<Vec<u32>> = (1..=h)
            .into_par_iter()
            .map(|y| {
                (1..=w)
                    .filter(|&x| {
                        let p = y * wp + x;
                        lattice(self, p)
                            && !on_edge(x)
                            && C[1..]
                                .iter()
                                .all(|&(cx, cy)| !lattice(self, self.neighbour(y, x, cx, cy)))
                    })
                    .map(|x| (y * wp + x) as u32)
                    .collect()
            })
            .collect();
        for p in isolated.into_iter().flatten() {
            self.solids.link_node[p as usize] |= FINITE_VOLUME;
        }
        // New states and coupling populations, row by row (gathered: each
        // finite-volume node computes only its own).
        let g = k.g_eq;
        let eps = self.still_depth();
        // Unit direction and quadrature weight `6 w_q |c_q|` of each link.
        let links: [([f32; 2], f32); 9] = std::array::from_fn(|q| {
            let (cx, cy) = C[q];
            let len = ((cx * cx + cy * cy) as f32).sqrt().max(1.0);
            ([cx as f32 / len, cy as f32 / len], 6.0 * W[q] * len)
        });
        let side = |s: &Self, p: usize| {
            let hh = s.lat.rho[p];
            let u = if hh > eps {
                [s.lat.ux[p], s.lat.uy[p]]
            } else {
                [0.0; 2]
            };
            Side { h: hh.max(0.0), u }
        };
        let mut front = std::mem::take(&mut self.front);
        front.rows.resize_with(h, Default::default);
        let me_ = &*self;
        front
            .rows
            .par_iter_mut()
            .enumerate()
            .for_each(|(r, (nodes, writes))| {
                let y = r + 1;
                let s = me_;
                nodes.clear();
                writes.clear();
                for x in 1..=w {
                    let p = y * wp + x;
                    if s.solids.link_node[p] & FINITE_VOLUME == 0 {
                        continue;
                    }
                    let me = side(s, p);
                    if me.h == 0.0
                        && C[1..].iter().all(|&(cx, cy)| {
                            let m = s.neighbour(y, x, cx, cy);
                            s.solids.solid[m] != 0 || s.lat.rho[m].is_nan() || s.lat.rho[m] <= 0.0
                        })
                    {
                        // Dry among dry nodes and walls: no flux (most of a
                        // dry bed).
                        nodes.push(FvNode {
                            p: p as u32,
                            h: 0.0,
                            jx: 0.0,
                            jy: 0.0,
                        });
                        continue;
                    }
                    let (mut dh, mut djx, mut djy) = (0.0f32, 0.0f32, 0.0f32);
                    for q in 1..9 {
                        let (cx, cy) = C[q];
                        let m = s.neighbour(y, x, cx, cy);
                        let (n, wq) = links[q];
                        let flux = if s.solids.solid[m] != 0 {
                            // Reflective ghost moving with the wall.
                            let (wx, wy) = (s.solids.wall_ux[m], s.solids.wall_uy[m]);
                            let un = (me.u[0] - wx) * n[0] + (me.u[1] - wy) * n[1];
                            let ghost = Side {
                                h: me.h,
                                u: [me.u[0] - 2.0 * un * n[0], me.u[1] - 2.0 * un * n[1]],
                            };
                            hll(g, n, me, ghost)
                        } else if POSITIVE.contains(&q) {
                            hll(g, n, me, side(s, m))
                        } else {
                            // The positive member's flux (along c_q̄ = −c_q), negated.
                            hll(g, [-n[0], -n[1]], side(s, m), me).map(|v| -v)
                        };
                        let out = flux.map(|v| wq * v);
                        dh += out[0];
                        djx += out[1];
                        djy += out[2];
                        if s.solids.solid[m] == 0 && s.solids.link_node[m] & FINITE_VOLUME == 0 {
                            // The lattice node m pulls lane q from here: the
                            // net mass over the link, A_q(p) − A_q̄(m), is
                            // the flux.
                            let (my, mx) = (m / wp, m % wp);
                            let v = s.lat.f[at(wp, my, OPP[q], mx)] + out[0];
                            writes.push((at(wp, y, q, x) as u32, v));
                        }
                    }
                    let hn = me.h - dh;
                    let mut jx = me.h * me.u[0] - djx;
                    let mut jy = me.h * me.u[1] - djy;
                    // Body force and bed slope (explicit), Manning friction
                    // (implicit: it stops a thin film instead of reversing it).
                    jx += hn * (k.accel[0] - k.slope[0]);
                    jy += hn * (k.accel[1] - k.slope[1]);
                    if k.manning > 0.0 && hn > eps {
                        let sp = (jx * jx + jy * jy).sqrt() / hn;
                        let d = 1.0 + k.manning * sp / (hn * hn.cbrt());
                        jx /= d;
                        jy /= d;
                    }
                    nodes.push(FvNode {
                        p: p as u32,
                        h: hn,
                        jx,
                        jy,
                    });
                }
            });
        front.saved.clear();
        front.active = false;
        for (nodes, writes) in &front.rows {
            front.active |= !nodes.is_empty();
            for &(i, v) in writes {
                front.saved.push((i, self.lat.f[i as usize]));
                self.lat.f[i as usize] = v;
            }
        }
        self.front = front;
    }

    /// Stores the finite-volume nodes' new states into lattice B and the
    /// fields (after the row kernel, before the edge fix-ups, which may copy
    /// them); returns their statistics (the kernel left them out). A dry node
    /// (h = 0) is a valid state here.
    pub(super) fn front_finish(&mut self, k: &Collide) -> NodeStats {
        let (wp, h, r0) = (self.lat.wp, self.params.height, self.params.initial_value);
        let eps = self.still_depth();
        let g_eq = k.g_eq;
        let rows = &self.front.rows;
        let per_row: Vec<NodeStats> = self.lat.g[9 * wp..9 * wp * (h + 1)]
            .par_chunks_mut(9 * wp)
            .zip(
                self.lat.rho[wp..wp * (h + 1)]
                    .par_chunks_mut(wp)
                    .zip(self.lat.ux[wp..wp * (h + 1)].par_chunks_mut(wp))
                    .zip(self.lat.uy[wp..wp * (h + 1)].par_chunks_mut(wp)),
            )
            .zip(rows.par_iter())
            .map(|((out, ((rho, ux), uy)), (nodes, _))| {
                let mut st = NodeStats::default();
                for n in nodes {
                    let x = n.p as usize % wp;
                    let (u, v) = if n.h > eps {
                        (n.jx / n.h, n.jy / n.h)
                    } else {
                        (0.0, 0.0)
                    };
                    let fe = equilibrium_shifted::<true>(n.h, n.h - r0, u, v, g_eq);
                    for (q, f) in fe.iter().enumerate() {
                        out[q * wp + x] = *f;
                    }
                    rho[x] = n.h;
                    ux[x] = u;
                    uy[x] = v;
                    // The Froude number is left out: it grows without bound
                    // at a dry front's tip, where the depth goes to zero.
                    st.fluid += 1;
                    if !(n.h.is_finite() && u.is_finite() && v.is_finite()) {
                        st.nonfinite += 1;
                        continue;
                    }
                    st.mass += n.h as f64;
                    st.min = st.min.min(n.h);
                    st.max_speed2 = st.max_speed2.max(u * u + v * v);
                }
                st
            })
            .collect();
        let mut st = NodeStats::default();
        for r in &per_row {
            st.merge(r);
        }
        st
    }

    /// Puts back the lattice-A entries the coupling overwrote (a rejected step).
    pub(super) fn front_undo(&mut self) {
        for &(i, v) in self.front.saved.iter().rev() {
            self.lat.f[i as usize] = v;
        }
        self.front.saved.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hll_is_consistent_antisymmetric_and_dry_safe() {
        let g = 0.4;
        let n = [0.6f32, 0.8];
        let a = Side {
            h: 0.7,
            u: [0.05, -0.02],
        };
        // Equal states: the physical flux F(U)·n.
        let f = hll(g, n, a, a);
        let un = a.u[0] * n[0] + a.u[1] * n[1];
        let p = 0.5 * g * a.h * a.h;
        let exact = [
            a.h * un,
            a.h * un * a.u[0] + p * n[0],
            a.h * un * a.u[1] + p * n[1],
        ];
        for i in 0..3 {
            assert!((f[i] - exact[i]).abs() <= 1e-6, "{f:?} vs {exact:?}");
        }
        // The reverse face sees the negated flux, bit for bit (both nodes of
        // a link then agree and mass is conserved).
        let b = Side {
            h: 0.3,
            u: [-0.1, 0.04],
        };
        let fwd = hll(g, n, a, b);
        let rev = hll(g, [-n[0], -n[1]], b, a);
        for i in 0..3 {
            assert_eq!(fwd[i].to_bits(), (-rev[i]).to_bits(), "component {i}");
        }
        // Dry beds: no flux between two dry sides; water at rest runs onto a
        // dry side (mass out of the wet one), a dry side pulls nothing back.
        let dry = Side {
            h: 0.0,
            u: [0.0; 2],
        };
        assert_eq!(hll(g, n, dry, dry), [0.0; 3]);
        let still = Side {
            h: 0.7,
            u: [0.0; 2],
        };
        let onto = hll(g, [1.0, 0.0], still, dry);
        let c = (g * still.h).sqrt();
        // HLL's dry-bed estimate, −s_L s_R h/(s_R − s_L) with s_L = −c, s_R = 2c.
        assert!(
            (onto[0] - 2.0 / 3.0 * c * still.h).abs() <= 1e-6,
            "{onto:?}"
        );
        assert!(onto[0] > 0.0 && onto[1] > 0.0);
    }
}
