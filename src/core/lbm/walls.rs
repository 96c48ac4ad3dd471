//! Walls in the lattice: painted discs and parry2d colliders rasterised into
//! solid nodes (with their velocity), the refill of uncovered nodes, the
//! interpolated (Bouzidi) links, and the momentum-exchange force per collider.

// Index loops over the nine links and the row's nodes are the kernel's form.
#![allow(clippy::needless_range_loop)]

use super::*;

impl LbmSolver {
    pub(super) fn refresh_moving(&mut self) {
        self.solids.moving = self
            .solids
            .wall_ux
            .iter()
            .zip(&self.solids.wall_uy)
            .any(|(a, b)| *a != 0.0 || *b != 0.0);
    }

    /// Paints (or, with `solid = false`, erases) a disc of radius `r` (m) of
    /// solid nodes around world point `c`. Erased nodes are refilled from
    /// their fluid neighbours' equilibrium.
    pub fn paint(&mut self, c: Vec2, r: f32, solid: bool) {
        let s = self.params.spacing;
        let (w, h) = (self.params.width, self.params.height);
        let g = (c - self.origin) / s - 0.5;
        let rr = (r / s).max(0.5);
        let x0 = (g.x - rr).floor().max(0.0) as usize;
        let y0 = (g.y - rr).floor().max(0.0) as usize;
        let x1 = ((g.x + rr).ceil().max(0.0) as usize).min(w.saturating_sub(1));
        let y1 = ((g.y + rr).ceil().max(0.0) as usize).min(h.saturating_sub(1));
        if g.x + rr < 0.0 || g.y + rr < 0.0 || x0 >= w || y0 >= h {
            return;
        }
        let mut changed = false;
        for y in y0..=y1 {
            for x in x0..=x1 {
                if Vec2::new(x as f32 - g.x, y as f32 - g.y).length() <= rr {
                    let p = (y + 1) * self.lat.wp + x + 1;
                    changed |= self.solids.painted[p] != solid as u8;
                    self.solids.painted[p] = solid as u8;
                }
            }
        }
        if changed {
            self.apply_masks(None);
        }
    }

    /// Number of painted solid nodes.
    pub fn painted_nodes(&self) -> usize {
        self.solids.painted.iter().filter(|&&p| p != 0).count()
    }

    /// Clears every painted node.
    pub fn clear_paint(&mut self) {
        self.solids.painted.fill(0);
        self.apply_masks(None);
    }

    /// Rasterises `colliders` (moved from `prev` to `pose` over `dt` seconds):
    /// nodes whose centre lies inside become solid with the wall's velocity.
    pub fn set_colliders(&mut self, colliders: &[Collider], dt: f32) {
        let t = std::time::Instant::now();
        // Resting colliders that were already rasterised at rest, at the same
        // poses, need no new pass over the lattice.
        let at_rest = colliders.iter().all(|c| c.prev == c.pose);
        let unchanged = at_rest
            && self.solids.shapes_at_rest
            && colliders.len() == self.solids.shapes.len()
            && colliders
                .iter()
                .zip(&self.solids.shapes)
                .all(|(c, (sh, pose))| {
                    std::ptr::addr_eq(
                        std::sync::Arc::as_ptr(&c.shape.0),
                        std::sync::Arc::as_ptr(&sh.0),
                    ) && c.pose == *pose
                });
        if !unchanged {
            self.apply_masks(Some((colliders, dt)));
            self.solids.shapes_at_rest = at_rest;
        }
        self.solids.forces.resize(colliders.len(), Vec2::ZERO);
        self.timers.add(LbmStage::Boundaries, t.elapsed());
    }

    /// Recomputes owners from edges, paint and colliders; refills uncovered nodes.
    pub(super) fn apply_masks(&mut self, colliders: Option<(&[Collider], f32)>) {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        let e = self.params.lattice_speed();
        // The previous mask, in a buffer kept between updates (no allocation).
        let mut old_solid = std::mem::take(&mut self.solids.prev_solid);
        old_solid.clear();
        old_solid.extend_from_slice(&self.solids.solid);
        let keep_colliders = colliders.is_none();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                let was_collider = self.solids.owner[p] >= FIRST_COLLIDER;
                if keep_colliders && was_collider {
                    continue;
                }
                self.solids.owner[p] = if self.solids.painted[p] != 0 {
                    PAINTED
                } else {
                    FLUID
                };
                self.solids.wall_ux[p] = 0.0;
                self.solids.wall_uy[p] = 0.0;
            }
        }
        if let Some((cs, dt)) = colliders {
            self.solids.shapes = cs.iter().map(|c| (c.shape.clone(), c.pose)).collect();
            let s = self.params.spacing;
            for (k, c) in cs.iter().enumerate() {
                let bb = c.shape.compute_aabb(&c.pose);
                let lo = ((bb.mins - self.origin) / s - 0.5).floor().max(Vec2::ZERO);
                let hi = ((bb.maxs - self.origin) / s - 0.5).ceil();
                if hi.x < 0.0 || hi.y < 0.0 {
                    continue;
                }
                let (x0, y0) = (lo.x as usize, lo.y as usize);
                let x1 = (hi.x as usize).min(w - 1);
                let y1 = (hi.y as usize).min(h - 1);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let pt = self.node_pos(x, y);
                        if !c.shape.contains_point(&c.pose, pt) {
                            continue;
                        }
                        let p = (y + 1) * wp + x + 1;
                        self.solids.owner[p] = FIRST_COLLIDER + k as u16;
                        let local = c.pose.inverse_transform_point(pt);
                        let v = if dt > 0.0 {
                            (pt - c.prev.transform_point(local)) / dt
                        } else {
                            Vec2::ZERO
                        };
                        // Bounce-back stays positive only for walls well below the
                        // lattice speed: faster walls (a teleport, a fling) are
                        // clamped to MAX_WALL_SPEED and counted.
                        let mut v = v / e;
                        if v.length() > MAX_WALL_SPEED {
                            v = v.clamp_length_max(MAX_WALL_SPEED);
                            self.solids.clamped_walls += 1;
                        }
                        self.solids.wall_ux[p] = v.x;
                        self.solids.wall_uy[p] = v.y;
                    }
                }
            }
        }
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                self.solids.solid[p] = (self.solids.owner[p] != FLUID) as u8;
            }
        }
        // Refill nodes a wall uncovered from their fluid neighbours' equilibrium.
        let g_eq = self.collide_consts().g_eq;
        let swe = self.is_swe();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                if old_solid[p] == 0 || self.solids.solid[p] != 0 {
                    continue;
                }
                let (mut r, mut u, mut n) = (0.0f32, Vec2::ZERO, 0.0f32);
                for &(cx, cy) in &C[1..] {
                    let np = (y as i32 + cy) as usize * wp + (x as i32 + cx) as usize;
                    if old_solid[np] == 0 && self.solids.solid[np] == 0 {
                        r += self.lat.rho[np];
                        u += Vec2::new(self.lat.ux[np], self.lat.uy[np]);
                        n += 1.0;
                    }
                }
                let (r, u) = if n > 0.0 {
                    (r / n, u / n)
                } else {
                    (self.params.initial_value, Vec2::ZERO)
                };
                self.set_node(p, r, u.x, u.y, g_eq, swe);
            }
        }
        self.solids.prev_solid = old_solid;
        self.refresh_moving();
        self.sync_ghosts();
        self.rebuild_links();
    }

    pub(super) fn rebuild_links(&mut self) {
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        self.solids.links.clear();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                if self.solids.solid[p] != 0 {
                    continue;
                }
                for (q, &(cx, cy)) in C.iter().enumerate().skip(1) {
                    // Pulled from p − c_q: a solid there reflects link q at p.
                    let src = (y as i32 - cy) as usize * wp + (x as i32 - cx) as usize;
                    let o = self.solids.owner[src];
                    if o >= FIRST_COLLIDER {
                        let owner = o - FIRST_COLLIDER;
                        // Cast from the node towards the solid node (along −c_q).
                        let qw =
                            self.solids
                                .shapes
                                .get(owner as usize)
                                .map_or(0.5, |(sh, pose)| {
                                    let at = self.node_pos(x - 1, y - 1);
                                    let dir =
                                        Vec2::new(-cx as f32, -cy as f32) * self.params.spacing;
                                    let ray = parry2d::query::Ray::new(at, dir);
                                    sh.cast_ray(pose, &ray, 1.0, true)
                                        .unwrap_or(0.5)
                                        .clamp(1e-3, 1.0)
                                });
                        self.solids.links.push(Link {
                            node: p as u32,
                            q: q as u8,
                            owner,
                            qw,
                        });
                    }
                }
            }
        }
        for v in &mut self.solids.link_node {
            *v &= !LINKED;
        }
        if self.params.interpolated_walls {
            for l in &self.solids.links {
                self.solids.link_node[l.node as usize] |= LINKED;
            }
        }
    }

    /// Interpolated bounce-back on collider links (Bouzidi, Firdaouss and
    /// Lallemand 2001, linear): each node next to a collider is redone with
    /// its wall-facing populations interpolated to where the shape cuts the
    /// link, then collided; the momentum exchange of those links gives the
    /// collider forces. Returns the statistics of the redone nodes.
    pub(super) fn wall_fixups<const SWE: bool, const TRT: bool, const SMAG: bool>(
        &mut self,
        k: &Collide,
        fixed: [bool; 2],
    ) -> NodeStats {
        let (wp, w) = (self.lat.wp, self.params.width);
        let rest = self.rest();
        let scale = self.force_scale();
        // Taken out while the links are read (no allocation per step).
        let mut forces = std::mem::take(&mut self.solids.forces);
        forces.fill(Vec2::ZERO);
        let mut st = NodeStats::default();
        // Interpolated bounce-back does not conserve mass: each link's
        // incoming population differs from what went into the wall (plain
        // bounce-back's `a + mv`). The step's loss is handed back evenly over
        // the links in the next step, so the drift telescopes to one step's loss.
        let skipped = |pn: usize| {
            let x = pn % wp;
            (fixed[0] && x == 1)
                || (fixed[1] && x == w)
                || self.solids.link_node[pn] & FINITE_VOLUME != 0
        };
        let count = self
            .solids
            .links
            .iter()
            .filter(|l| !skipped(l.node as usize))
            .count();
        let carry = if count > 0 {
            (self.solids.link_lost / count as f64) as f32
        } else {
            0.0
        };
        let mut lost = 0.0f64;
        let mut i = 0;
        while i < self.solids.links.len() {
            let node = self.solids.links[i].node;
            let mut j = i;
            while j < self.solids.links.len() && self.solids.links[j].node == node {
                j += 1;
            }
            let pn = node as usize;
            let (y, x) = (pn / wp, pn % wp);
            if skipped(pn) {
                // An inlet/outlet node keeps its edge condition; a front node
                // is the finite volumes'.
                i = j;
                continue;
            }
            let at_ = |yy: usize, q: usize, xx: usize| self.lat.f[at(wp, yy, q, xx)];
            let r_own = self.own_density(y, x);
            let mut fin = self.pull(y, x);
            for l in &self.solids.links[i..j] {
                let q = l.q as usize;
                let o = OPP[q];
                let (cx, cy) = C[q];
                let s_node = (y as i32 - cy) as usize * wp + (x as i32 - cx) as usize;
                let mv = self.wall_term(q, s_node, r_own);
                let a = at_(y, o, x);
                let qw = l.qw;
                let value = if qw < 0.5 {
                    // Second point: the fluid neighbour away from the wall.
                    let (ny, nx) = ((y as i32 + C[q].1) as usize, (x as i32 + C[q].0) as usize);
                    if self.solids.solid[ny * wp + nx] != 0 {
                        a + mv
                    } else {
                        2.0 * qw * a + (1.0 - 2.0 * qw) * at_(ny, o, nx) + mv
                    }
                } else {
                    (a + (2.0 * qw - 1.0) * at_(y, q, x) + mv) / (2.0 * qw)
                };
                lost += (a + mv - value) as f64;
                let value = value + carry;
                fin[q] = value;
                // Momentum handed to the wall over this link (full populations).
                let (cx, cy) = cxy(q);
                let m = (a + rest[o]) + (value + rest[q]);
                forces[l.owner as usize] -= Vec2::new(cx, cy) * (m * scale);
            }
            let n = collide::<SWE, TRT, SMAG>(fin, k);
            for q in 0..9 {
                self.lat.g[at(wp, y, q, x)] = n.f[q];
            }
            self.lat.rho[pn] = n.rho;
            self.lat.ux[pn] = n.u[0];
            self.lat.uy[pn] = n.u[1];
            st.add(n.rho, n.u[0], n.u[1], SWE, k.g_eq);
            i = j;
        }
        self.solids.link_lost = lost;
        self.solids.forces = forces;
        st
    }

    /// Drag and lift on every collider by momentum exchange over its boundary
    /// links, from the pre-step populations: per link the wall receives
    /// `c_q̄ (2 f*_q̄ + 6 w ρ c_q·u_w)` per step (lattice units).
    pub(super) fn momentum_exchange(&mut self) {
        let wp = self.lat.wp;
        let scale = self.force_scale();
        let rest = self.rest();
        // Taken out while the links are read (no allocation per step).
        let mut forces = std::mem::take(&mut self.solids.forces);
        forces.fill(Vec2::ZERO);
        for l in &self.solids.links {
            let node = l.node as usize;
            let (y, x) = (node / wp, node % wp);
            let q = l.q as usize;
            let o = OPP[q];
            let src = (y as i32 - C[q].1) as usize * wp + (x as i32 - C[q].0) as usize;
            let fo = self.lat.f[at(wp, y, o, x)] + rest[o];
            let m = 2.0 * fo + self.wall_term(q, src, self.own_density(y, x));
            // c_q̄ = −c_q.
            let (cx, cy) = cxy(q);
            forces[l.owner as usize] -= Vec2::new(cx, cy) * (m * scale);
        }
        self.solids.forces = forces;
    }

    /// Collider nodes whose surface speed exceeded `MAX_WALL_SPEED` lattice
    /// units and was clamped, since creation.
    pub fn clamped_wall_nodes(&self) -> u64 {
        self.solids.clamped_walls
    }

    /// Per-collider force (N; NS: per metre of depth, with ρ = 1000 kg/m³ at
    /// lattice density 1), in the order of the last [`Self::set_colliders`].
    pub fn collider_forces(&self) -> &[Vec2] {
        &self.solids.forces
    }
}
