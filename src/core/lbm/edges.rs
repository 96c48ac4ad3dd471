//! The lattice's edges: solid, moving-wall, inlet, outlet and periodic edges
//! (the node tags, the periodic ghost copy, the Zou–He and zero-gradient fix-ups).

// Index loops over the nine links and the row's nodes are the kernel's form.
#![allow(clippy::needless_range_loop)]

use super::*;

impl LbmSolver {
    /// Ghost-frame solid flags and velocities from the edge kinds.
    pub(super) fn mark_edges(&mut self) {
        let (wp, hp, w) = (self.lat.wp, self.lat.hp, self.params.width);
        let e = self.params.lattice_speed();
        let edges = self.params.edges;
        let set = |s: &mut Self, p: usize, edge: LbmEdge, y: usize| {
            let (solid, v) = match edge {
                LbmEdge::Wall { velocity } => (true, velocity / e),
                LbmEdge::Velocity { speed, profile, .. } => {
                    let h = s.params.height as f32;
                    let t = ((y as f32 - 0.5) / h).clamp(0.0, 1.0);
                    let k = match profile {
                        Profile::Uniform => 1.0,
                        Profile::Parabolic => 4.0 * t * (1.0 - t),
                    };
                    // Inflow: into the domain from the left (+x) or right (−x).
                    let dir = if p.is_multiple_of(wp) { 1.0 } else { -1.0 };
                    (true, Vec2::new(dir * speed * k / e, 0.0))
                }
                LbmEdge::Pressure { .. } | LbmEdge::ZeroGradient => (true, Vec2::ZERO),
                LbmEdge::Periodic => (false, Vec2::ZERO),
            };
            s.solids.owner[p] = if solid { EDGE } else { FLUID };
            s.solids.solid[p] = solid as u8;
            s.solids.wall_ux[p] = v.x;
            s.solids.wall_uy[p] = v.y;
        };
        for y in 0..hp {
            set(self, y * wp, edges[0], y);
            set(self, y * wp + w + 1, edges[1], y);
        }
        for x in 0..wp {
            // A periodic bottom/top keeps the corners of the side columns
            // (they wrap to those columns' ghosts: a wall corner stays solid;
            // overwritten, it leaked its stale populations into the corner
            // node's diagonal, a mass source per row).
            let corner = x == 0 || x > w;
            if !(corner && edges[2] == LbmEdge::Periodic) {
                set(self, x, edges[2], 0);
                set(self, (hp - 1) * wp + x, edges[3], hp - 1);
            }
        }
        self.refresh_moving();
        self.sync_ghosts();
    }

    /// Copies periodic edges' populations and masks into the ghost frame.
    ///
    /// Ghost columns row by row in parallel (each row writes only its own
    /// two columns), ghost rows as contiguous copies: this ran serially node
    /// by node, ~5 % of a 1024² step and idle time for the other threads.
    pub(super) fn sync_ghosts(&mut self) {
        let (wp, hp) = (self.lat.wp, self.lat.hp);
        let (w, h) = (self.params.width, self.params.height);
        let px = self.params.edges[0] == LbmEdge::Periodic;
        let py = self.params.edges[2] == LbmEdge::Periodic;
        if px {
            // Ghost columns of one lattice row ← the opposite edge's nodes.
            fn wrap<T: Copy>(row: &mut [T], w: usize) {
                row[0] = row[w];
                row[w + 1] = row[1];
            }
            self.lat.f[9 * wp..9 * wp * (h + 1)]
                .par_chunks_mut(wp)
                .with_min_len(64)
                .for_each(|row| wrap(row, w));
            for v in [
                &mut self.solids.wall_ux,
                &mut self.solids.wall_uy,
                &mut self.lat.rho,
            ] {
                v[wp..wp * (h + 1)]
                    .chunks_mut(wp)
                    .for_each(|row| wrap(row, w));
            }
            for row in self.solids.solid[wp..wp * (h + 1)].chunks_mut(wp) {
                wrap(row, w);
            }
        }
        if py {
            // With periodic x the corners come along (set just above).
            let (x0, x1) = if px { (0, w + 2) } else { (1, w + 1) };
            // Row `dst` ← row `src`, nodes x0..x1 of each of `lanes` rows of `wp`.
            fn rows<T: Copy>(
                v: &mut [T],
                wp: usize,
                lanes: usize,
                x: (usize, usize),
                dst: usize,
                src: usize,
            ) {
                for q in 0..lanes {
                    let (d, s) = ((dst * lanes + q) * wp, (src * lanes + q) * wp);
                    v.copy_within(s + x.0..s + x.1, d + x.0);
                }
            }
            for (dst, src) in [(0, h), (hp - 1, 1)] {
                rows(&mut self.lat.f, wp, 9, (x0, x1), dst, src);
                rows(&mut self.solids.solid, wp, 1, (x0, x1), dst, src);
                for v in [
                    &mut self.solids.wall_ux,
                    &mut self.solids.wall_uy,
                    &mut self.lat.rho,
                ] {
                    rows(v, wp, 1, (x0, x1), dst, src);
                }
            }
        }
    }

    /// Zou–He velocity/pressure edges and zero-gradient edges, on the left and
    /// right columns, after the main kernel (they overwrite those nodes).
    /// Returns the nodes it left non-finite: the kernel's checks saw those
    /// nodes before they were overwritten.
    pub(super) fn edge_fixups<const SWE: bool, const TRT: bool, const SMAG: bool>(
        &mut self,
        k: &Collide,
    ) -> usize {
        let mut bad = 0;
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let rest = self.rest();
        let walls_y = self.params.edges[2] != LbmEdge::Periodic;
        for side in 0..2 {
            let mut edge = self.params.edges[side];
            let x = if side == 0 { 1 } else { w };
            // An open Navier–Stokes edge with `outlet_hold` is a held
            // zero-gradient outlet, holding this density on average.
            let held = match edge {
                _ if SWE || self.params.outlet_hold <= 0.0 => None,
                LbmEdge::Pressure { value } => Some(value),
                LbmEdge::ZeroGradient => Some(self.params.initial_value),
                _ => None,
            };
            if held.is_some() {
                edge = LbmEdge::ZeroGradient;
            }
            match edge {
                LbmEdge::ZeroGradient => {
                    let xi = if side == 0 {
                        2.min(w)
                    } else {
                        w.saturating_sub(1).max(1)
                    };
                    for y in 1..=h {
                        let (p, pi) = (y * wp + x, y * wp + xi);
                        if self.solids.solid[p] != 0 || self.solids.solid[pi] != 0 {
                            continue;
                        }
                        for q in 0..9 {
                            self.lat.g[at(wp, y, q, x)] = self.lat.g[at(wp, y, q, xi)];
                        }
                        self.lat.rho[p] = self.lat.rho[pi];
                        self.lat.ux[p] = self.lat.ux[pi];
                        self.lat.uy[p] = self.lat.uy[pi];
                        if let Some(r_ref) = held {
                            self.hold_outlet_density(y, x, r_ref, k);
                            let finite = (0..9).all(|q| self.lat.g[at(wp, y, q, x)].is_finite());
                            bad += usize::from(!finite);
                        }
                    }
                }
                LbmEdge::Velocity { .. } | LbmEdge::Pressure { .. } => {
                    let (y0, y1) = if walls_y {
                        (2, h.saturating_sub(1))
                    } else {
                        (1, h)
                    };
                    for y in y0..=y1 {
                        let p = y * wp + x;
                        if self.solids.solid[p] != 0 {
                            continue;
                        }
                        // Known populations pulled from the interior.
                        let mut fin = self.pull(y, x);
                        for q in 0..9 {
                            fin[q] += rest[q];
                        }
                        let f = &mut fin;
                        let (side_sum, tang) = (f[0] + f[2] + f[4], 0.5 * (f[2] - f[4]));
                        match (side, edge) {
                            (0, LbmEdge::Velocity { value, .. }) => {
                                let u = self.solids.wall_ux[y * wp];
                                let r = value
                                    .unwrap_or((side_sum + 2.0 * (f[3] + f[6] + f[7])) / (1.0 - u));
                                f[1] = f[3] + 2.0 / 3.0 * r * u;
                                f[5] = f[7] - tang + r * u / 6.0;
                                f[8] = f[6] + tang + r * u / 6.0;
                            }
                            (1, LbmEdge::Velocity { value, .. }) => {
                                let u = self.solids.wall_ux[y * wp + w + 1];
                                let r = value
                                    .unwrap_or((side_sum + 2.0 * (f[1] + f[5] + f[8])) / (1.0 + u));
                                f[3] = f[1] - 2.0 / 3.0 * r * u;
                                f[7] = f[5] + tang - r * u / 6.0;
                                f[6] = f[8] - tang - r * u / 6.0;
                            }
                            (0, LbmEdge::Pressure { value }) => {
                                let r = value;
                                let u = 1.0 - (side_sum + 2.0 * (f[3] + f[6] + f[7])) / r;
                                f[1] = f[3] + 2.0 / 3.0 * r * u;
                                f[5] = f[7] - tang + r * u / 6.0;
                                f[8] = f[6] + tang + r * u / 6.0;
                            }
                            (_, LbmEdge::Pressure { value }) => {
                                let r = value;
                                let u = -1.0 + (side_sum + 2.0 * (f[1] + f[5] + f[8])) / r;
                                f[3] = f[1] - 2.0 / 3.0 * r * u;
                                f[7] = f[5] + tang - r * u / 6.0;
                                f[6] = f[8] - tang - r * u / 6.0;
                            }
                            _ => {}
                        }
                        for q in 0..9 {
                            fin[q] -= rest[q];
                        }
                        let mut n = collide::<SWE, TRT, SMAG>(fin, k);
                        if let LbmEdge::Velocity { value: Some(v), .. } = edge {
                            // Over-specified inlet: leave at the equilibrium of the
                            // prescribed depth/density and velocity.
                            let u = self.solids.wall_ux[y * wp + if side == 0 { 0 } else { w + 1 }];
                            let r0 = self.params.initial_value;
                            n.f = equilibrium_shifted::<SWE>(v, v - r0, u, 0.0, k.g_eq);
                            n.rho = v;
                            n.u = [u, 0.0];
                        }
                        for q in 0..9 {
                            self.lat.g[at(wp, y, q, x)] = n.f[q];
                        }
                        self.lat.rho[p] = n.rho;
                        self.lat.ux[p] = n.u[0];
                        self.lat.uy[p] = n.u[1];
                        let finite = n.f.iter().all(|v| v.is_finite())
                            && n.rho.is_finite()
                            && n.u.iter().all(|v| v.is_finite());
                        bad += usize::from(!finite);
                    }
                }
                _ => {}
            }
        }
        bad
    }

    /// An open outlet node `(y, x)`, just copied from its interior neighbour
    /// (zero gradient, which lets sound out), moved by `outlet_hold` of the
    /// way to the held density `r_ref`: the equilibrium of the difference at
    /// the node's velocity is added, so the velocity is kept.
    pub(super) fn hold_outlet_density(&mut self, y: usize, x: usize, r_ref: f32, k: &Collide) {
        let wp = self.lat.wp;
        let p = y * wp + x;
        let (mut r, mut jx, mut jy) = (self.params.initial_value, 0.0f32, 0.0f32);
        for q in 0..9 {
            let v = self.lat.g[at(wp, y, q, x)];
            let (cx, cy) = cxy(q);
            r += v;
            jx += cx * v;
            jy += cy * v;
        }
        let d = self.params.outlet_hold * (r_ref - r);
        if !(r > 0.0 && d.is_finite()) {
            return;
        }
        let eq = equilibrium::<false>(d, jx / r, jy / r, k.g_eq);
        for (q, e) in eq.iter().enumerate() {
            self.lat.g[at(wp, y, q, x)] += e;
        }
        self.lat.rho[p] = r + d;
    }
}
