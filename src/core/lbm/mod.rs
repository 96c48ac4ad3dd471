//! D2Q9 lattice Boltzmann: Navier–Stokes and shallow water on one lattice.
//!
//! | stage | what it does |
//! |---|---|
//! | `front` | shallow water with a wet/dry front only: the finite-volume front nodes and their coupling (see [`front`]) |
//! | `boundaries` | re-rasterise moving colliders, refill uncovered nodes, periodic ghosts |
//! | `collide_stream` | the fused pull-stream + collide kernel (half-way bounce-back, moving walls, Guo forcing, BGK/TRT, Smagorinsky) and the Zou–He / zero-gradient edge fix-ups |
//! | `macroscopic` | mass, extreme density/depth, Mach/Froude and finiteness checks |
//! | `forces` | interpolated (Bouzidi) bounce-back on collider links and the momentum exchange on every collider (drag and lift) |
//!
//! Layout: the lattice has a one-node ghost frame; populations are stored per
//! row as nine contiguous lanes (`[row][q][x]`), so one row of the output is
//! one contiguous chunk that a rayon task owns, and the pull reads shifted
//! contiguous slices of three input rows (vectorisable). The row pitch is
//! padded where the nine rows would sit a multiple of 4 KiB apart. Two
//! lattices (A/B) are swapped after each step. Sums are f64 in fixed row order.
//!
//! The row kernel runs 16-node chunks in an AVX-512 build or 8-node chunks in
//! an AVX2 build (picked at run time, portable fallback), with the same
//! arithmetic per lane in every build. Chunks with no solid node among their
//! nine sources (most of a flow) take a plain pull without bounce-back.

// Index loops over the nine links and the row's nodes are the kernel's form.
#![allow(clippy::needless_range_loop)]

mod front;
pub mod kernel;
pub mod params;

pub use params::{Collision, LbmEdge, LbmModel, LbmParams, Limiter, Profile, ShallowWater};

use crate::core::boundary::Collider;
use crate::core::error::ParamError;
use crate::core::timing::StageTimes;
use front::{FINITE_VOLUME, Front, LINKED};
use glam::Vec2;
use kernel::{C, Collide, OPP, W, collide, cxy, equilibrium, equilibrium_shifted, for_links};
use rayon::prelude::*;

/// Stage names, in run order (diagnostics `fluid/lbm/<stage>`).
pub const STAGES: [&str; 5] = [
    "front",
    "boundaries",
    "collide_stream",
    "macroscopic",
    "forces",
];
const FRONT: usize = 0;
const BOUNDARIES: usize = 1;
const COLLIDE_STREAM: usize = 2;
const MACROSCOPIC: usize = 3;
const FORCES: usize = 4;

/// Fastest collider surface speed passed to bounce-back, in lattice units.
pub const MAX_WALL_SPEED: f32 = 0.3;

/// Owner tag of a node: what made it solid.
const FLUID: u16 = 0;
const PAINTED: u16 = 1;
const EDGE: u16 = 2;
/// Collider `k` owns nodes tagged `FIRST_COLLIDER + k`.
const FIRST_COLLIDER: u16 = 3;

/// Measured state after a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LbmStats {
    /// Total mass (Σρ over fluid nodes, lattice units; SWE: Σh in m).
    pub mass: f64,
    /// `(mass − initial mass) / initial mass`.
    pub mass_drift: f64,
    /// Largest Mach (NS) or Froude (SWE) number.
    pub max_number: f32,
    /// Smallest density or depth.
    pub min_value: f32,
    /// Largest speed (m/s).
    pub max_speed: f32,
    /// Fluid nodes.
    pub fluid_nodes: usize,
    /// Non-finite values found (the step was rejected if > 0).
    pub nonfinite: usize,
    /// `max_number` exceeded the configured limit.
    pub over_limit: bool,
    /// Steps taken since creation.
    pub steps: u64,
}

/// A rejected step: the state before it is kept.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "LBM step {step} unstable: {nonfinite} non-finite values, min density/depth {min_value}, max Mach/Froude {max_number}; state kept from the previous step"
)]
pub struct LbmUnstable {
    /// Step index.
    pub step: u64,
    /// Non-finite values.
    pub nonfinite: usize,
    /// Smallest density or depth.
    pub min_value: f32,
    /// Largest Mach/Froude number.
    pub max_number: f32,
}

/// A boundary link between a fluid node and a collider's solid node.
#[derive(Debug, Clone, Copy)]
struct Link {
    node: u32,
    q: u8,
    owner: u16,
    /// Where the wall cuts the link, as a fraction of it from the fluid node
    /// (½ is plain half-way bounce-back).
    qw: f32,
}

/// The lattice solver.
#[derive(Debug, Clone)]
pub struct LbmSolver {
    params: LbmParams,
    /// World position of the lattice's lower-left corner (m).
    origin: Vec2,
    wp: usize,
    hp: usize,
    f: Vec<f32>,
    g: Vec<f32>,
    rho: Vec<f32>,
    ux: Vec<f32>,
    uy: Vec<f32>,
    owner: Vec<u16>,
    solid: Vec<u8>,
    /// Scratch: the solid mask before the last re-rasterisation.
    prev_solid: Vec<u8>,
    painted: Vec<u8>,
    /// Solid-node wall velocity (lattice units).
    wall_ux: Vec<f32>,
    wall_uy: Vec<f32>,
    moving: bool,
    /// Collider nodes whose speed was clamped to `MAX_WALL_SPEED` (cumulative).
    clamped_walls: u64,
    links: Vec<Link>,
    /// Shapes and poses of the last rasterised colliders (for link cuts).
    shapes: Vec<(parry2d::shape::SharedShape, parry2d::math::Pose)>,
    /// The last rasterised colliders were all at rest (zero wall velocity).
    shapes_at_rest: bool,
    /// Nodes the row kernel leaves to a fix-up (and out of its statistics):
    /// bit `LINKED`, an interpolated collider link; bit `FINITE_VOLUME`, a
    /// wet/dry front node.
    link_node: Vec<u8>,
    /// The shallow-water wet/dry front (see [`front`]).
    front: Front,
    forces: Vec<Vec2>,
    initial_mass: f64,
    stats: LbmStats,
    timers: StageTimes,
}

/// Row pitch (nodes) of a lattice `width` wide: the width and its two ghost
/// columns, padded when the nine population rows of a lattice row would sit
/// a multiple of 4 KiB apart (1024 or 2048 wide: every stream of the kernel
/// then maps to the same L1 set, and loads stall on 4K aliasing with the
/// stores).
fn row_pitch(width: usize) -> usize {
    let wp = width + 2;
    let off = (wp * 4) % 4096;
    if wp * 4 < 3584 || (512..=3584).contains(&off) {
        wp
    } else {
        // Shift the stride by ~456 B mod 4 KiB (9 rows spread over a page).
        wp + (456 + 4096 - off) % 4096 / 4
    }
}

/// `[row][q][x]` index.
#[inline(always)]
fn at(wp: usize, y: usize, q: usize, x: usize) -> usize {
    (y * 9 + q) * wp + x
}

impl LbmSolver {
    /// A lattice at rest (or at the initial velocity), lower-left corner at `origin`.
    pub fn new(params: LbmParams, origin: Vec2) -> Result<Self, ParamError> {
        params.validate()?;
        let (wp, hp) = (row_pitch(params.width), params.height + 2);
        let n = wp * hp;
        let mut s = Self {
            params,
            origin,
            wp,
            hp,
            f: vec![0.0; 9 * n],
            g: vec![0.0; 9 * n],
            rho: vec![0.0; n],
            ux: vec![0.0; n],
            uy: vec![0.0; n],
            owner: vec![FLUID; n],
            solid: vec![0; n],
            prev_solid: Vec::with_capacity(n),
            painted: vec![0; n],
            wall_ux: vec![0.0; n],
            wall_uy: vec![0.0; n],
            moving: false,
            clamped_walls: 0,
            links: Vec::new(),
            shapes: Vec::new(),
            shapes_at_rest: false,
            link_node: vec![0; n],
            front: Front::default(),
            forces: Vec::new(),
            initial_mass: 0.0,
            stats: LbmStats::default(),
            timers: StageTimes::new(&STAGES),
        };
        s.mark_edges();
        let (r0, u0) = (params.initial_value, params.initial_velocity);
        s.init_with(|_| (r0, u0));
        Ok(s)
    }

    /// Sets every fluid node to the equilibrium of `field(world position) =
    /// (density or depth, velocity in m/s)`, and resets the mass reference.
    pub fn init_with(&mut self, field: impl Fn(Vec2) -> (f32, Vec2) + Sync) {
        let e = self.params.lattice_speed();
        let g_eq = self.collide_consts().g_eq;
        let swe = self.is_swe();
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                let (r, u) = if self.solid[p] != 0 {
                    (self.params.initial_value, Vec2::ZERO)
                } else {
                    field(self.node_pos(x - 1, y - 1))
                };
                let u = u / e;
                self.set_node(p, r, u.x, u.y, g_eq, swe);
            }
        }
        self.sync_ghosts();
        self.initial_mass = self.mass();
        self.stats.mass = self.initial_mass;
    }

    fn set_node(&mut self, p: usize, r: f32, ux: f32, uy: f32, g_eq: f32, swe: bool) {
        let dr = r - self.params.initial_value;
        let fe = if swe {
            equilibrium_shifted::<true>(r, dr, ux, uy, g_eq)
        } else {
            equilibrium_shifted::<false>(r, dr, ux, uy, g_eq)
        };
        let (y, x) = (p / self.wp, p % self.wp);
        for (q, v) in fe.iter().enumerate() {
            self.f[at(self.wp, y, q, x)] = *v;
        }
        self.rho[p] = r;
        self.ux[p] = ux;
        self.uy[p] = uy;
    }

    /// The parameters.
    pub fn params(&self) -> &LbmParams {
        &self.params
    }

    /// Changes parameters that keep the lattice size and edges (τ, C_s,
    /// collision, forces, limiter, physics constants).
    pub fn set_params(&mut self, params: LbmParams) -> Result<(), ParamError> {
        params.validate()?;
        if params.width != self.params.width || params.height != self.params.height {
            return Err(ParamError::new(
                "width/height",
                (params.width, params.height),
                "the lattice's own size (rebuild the solver to resize)",
            ));
        }
        let edges_changed = params.edges != self.params.edges;
        self.params = params;
        if edges_changed {
            self.mark_edges();
        }
        Ok(())
    }

    fn is_swe(&self) -> bool {
        matches!(self.params.model, LbmModel::ShallowWater(_))
    }

    /// World position of node `(x, y)` (0-based interior indices).
    pub fn node_pos(&self, x: usize, y: usize) -> Vec2 {
        self.origin + (Vec2::new(x as f32, y as f32) + 0.5) * self.params.spacing
    }

    /// World rectangle covered by the lattice.
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let s = self.params.spacing;
        (
            self.origin,
            self.origin + Vec2::new(self.params.width as f32, self.params.height as f32) * s,
        )
    }

    /// Interior node holding world point `p`, if any.
    pub fn node_at(&self, p: Vec2) -> Option<(usize, usize)> {
        let g = (p - self.origin) / self.params.spacing;
        if g.x < 0.0 || g.y < 0.0 {
            return None;
        }
        let (x, y) = (g.x as usize, g.y as usize);
        (x < self.params.width && y < self.params.height).then_some((x, y))
    }

    fn collide_consts(&self) -> Collide {
        let p = &self.params;
        let (dx, dt) = (p.spacing, p.time_step);
        let to_lat = dt * dt / dx;
        let (g_eq, slope, manning) = match p.model {
            LbmModel::ShallowWater(s) => (
                s.gravity * dt * dt / (dx * dx),
                [
                    s.gravity * to_lat * s.bed_slope.x,
                    s.gravity * to_lat * s.bed_slope.y,
                ],
                s.gravity * s.manning * s.manning * dx,
            ),
            LbmModel::NavierStokes => (0.0, [0.0; 2], 0.0),
        };
        let (magic, _) = match p.collision {
            Collision::Trt { magic } => (magic, true),
            Collision::Bgk => (0.0, false),
        };
        Collide {
            tau: p.tau,
            magic,
            smag: 18.0 * std::f32::consts::SQRT_2 * p.smagorinsky * p.smagorinsky,
            accel: [p.body_force.x * to_lat, p.body_force.y * to_lat],
            g_eq,
            slope,
            manning,
            limit: p.limiter.map(|l| l.max_number),
            rho_ref: p.initial_value,
            dry: match p.model {
                LbmModel::ShallowWater(s) => s.dry_depth,
                LbmModel::NavierStokes => 0.0,
            },
        }
    }

    /// Ghost-frame solid flags and velocities from the edge kinds.
    fn mark_edges(&mut self) {
        let (wp, hp, w) = (self.wp, self.hp, self.params.width);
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
            s.owner[p] = if solid { EDGE } else { FLUID };
            s.solid[p] = solid as u8;
            s.wall_ux[p] = v.x;
            s.wall_uy[p] = v.y;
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

    fn refresh_moving(&mut self) {
        self.moving = self
            .wall_ux
            .iter()
            .zip(&self.wall_uy)
            .any(|(a, b)| *a != 0.0 || *b != 0.0);
    }

    /// Copies periodic edges' populations and masks into the ghost frame.
    ///
    /// Ghost columns row by row in parallel (each row writes only its own
    /// two columns), ghost rows as contiguous copies: this ran serially node
    /// by node, ~5 % of a 1024² step and idle time for the other threads.
    fn sync_ghosts(&mut self) {
        let (wp, hp) = (self.wp, self.hp);
        let (w, h) = (self.params.width, self.params.height);
        let px = self.params.edges[0] == LbmEdge::Periodic;
        let py = self.params.edges[2] == LbmEdge::Periodic;
        if px {
            // Ghost columns of one lattice row ← the opposite edge's nodes.
            fn wrap<T: Copy>(row: &mut [T], w: usize) {
                row[0] = row[w];
                row[w + 1] = row[1];
            }
            self.f[9 * wp..9 * wp * (h + 1)]
                .par_chunks_mut(wp)
                .with_min_len(64)
                .for_each(|row| wrap(row, w));
            for v in [&mut self.wall_ux, &mut self.wall_uy, &mut self.rho] {
                v[wp..wp * (h + 1)]
                    .chunks_mut(wp)
                    .for_each(|row| wrap(row, w));
            }
            for row in self.solid[wp..wp * (h + 1)].chunks_mut(wp) {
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
                rows(&mut self.f, wp, 9, (x0, x1), dst, src);
                rows(&mut self.solid, wp, 1, (x0, x1), dst, src);
                for v in [&mut self.wall_ux, &mut self.wall_uy, &mut self.rho] {
                    rows(v, wp, 1, (x0, x1), dst, src);
                }
            }
        }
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
                    let p = (y + 1) * self.wp + x + 1;
                    changed |= self.painted[p] != solid as u8;
                    self.painted[p] = solid as u8;
                }
            }
        }
        if changed {
            self.apply_masks(None);
        }
    }

    /// Number of painted solid nodes.
    pub fn painted_nodes(&self) -> usize {
        self.painted.iter().filter(|&&p| p != 0).count()
    }

    /// Clears every painted node.
    pub fn clear_paint(&mut self) {
        self.painted.fill(0);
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
            && self.shapes_at_rest
            && colliders.len() == self.shapes.len()
            && colliders.iter().zip(&self.shapes).all(|(c, (sh, pose))| {
                std::ptr::addr_eq(
                    std::sync::Arc::as_ptr(&c.shape.0),
                    std::sync::Arc::as_ptr(&sh.0),
                ) && c.pose == *pose
            });
        if !unchanged {
            self.apply_masks(Some((colliders, dt)));
            self.shapes_at_rest = at_rest;
        }
        self.forces.resize(colliders.len(), Vec2::ZERO);
        self.timers.add(BOUNDARIES, t.elapsed());
    }

    /// Starts a new update's stage timers (the Bevy layer calls it once per update).
    pub fn begin_update(&mut self) {
        self.timers.reset();
    }

    /// Recomputes owners from edges, paint and colliders; refills uncovered nodes.
    fn apply_masks(&mut self, colliders: Option<(&[Collider], f32)>) {
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        let e = self.params.lattice_speed();
        // The previous mask, in a buffer kept between updates (no allocation).
        let mut old_solid = std::mem::take(&mut self.prev_solid);
        old_solid.clear();
        old_solid.extend_from_slice(&self.solid);
        let keep_colliders = colliders.is_none();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                let was_collider = self.owner[p] >= FIRST_COLLIDER;
                if keep_colliders && was_collider {
                    continue;
                }
                self.owner[p] = if self.painted[p] != 0 { PAINTED } else { FLUID };
                self.wall_ux[p] = 0.0;
                self.wall_uy[p] = 0.0;
            }
        }
        if let Some((cs, dt)) = colliders {
            self.shapes = cs.iter().map(|c| (c.shape.clone(), c.pose)).collect();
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
                        self.owner[p] = FIRST_COLLIDER + k as u16;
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
                            self.clamped_walls += 1;
                        }
                        self.wall_ux[p] = v.x;
                        self.wall_uy[p] = v.y;
                    }
                }
            }
        }
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                self.solid[p] = (self.owner[p] != FLUID) as u8;
            }
        }
        // Refill nodes a wall uncovered from their fluid neighbours' equilibrium.
        let g_eq = self.collide_consts().g_eq;
        let swe = self.is_swe();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                if old_solid[p] == 0 || self.solid[p] != 0 {
                    continue;
                }
                let (mut r, mut u, mut n) = (0.0f32, Vec2::ZERO, 0.0f32);
                for &(cx, cy) in &C[1..] {
                    let np = (y as i32 + cy) as usize * wp + (x as i32 + cx) as usize;
                    if old_solid[np] == 0 && self.solid[np] == 0 {
                        r += self.rho[np];
                        u += Vec2::new(self.ux[np], self.uy[np]);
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
        self.prev_solid = old_solid;
        self.refresh_moving();
        self.sync_ghosts();
        self.rebuild_links();
    }

    fn rebuild_links(&mut self) {
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        self.links.clear();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                if self.solid[p] != 0 {
                    continue;
                }
                for (q, &(cx, cy)) in C.iter().enumerate().skip(1) {
                    // Pulled from p − c_q: a solid there reflects link q at p.
                    let src = (y as i32 - cy) as usize * wp + (x as i32 - cx) as usize;
                    let o = self.owner[src];
                    if o >= FIRST_COLLIDER {
                        let owner = o - FIRST_COLLIDER;
                        // Cast from the node towards the solid node (along −c_q).
                        let qw = self.shapes.get(owner as usize).map_or(0.5, |(sh, pose)| {
                            let at = self.node_pos(x - 1, y - 1);
                            let dir = Vec2::new(-cx as f32, -cy as f32) * self.params.spacing;
                            let ray = parry2d::query::Ray::new(at, dir);
                            sh.cast_ray(pose, &ray, 1.0, true)
                                .unwrap_or(0.5)
                                .clamp(1e-3, 1.0)
                        });
                        self.links.push(Link {
                            node: p as u32,
                            q: q as u8,
                            owner,
                            qw,
                        });
                    }
                }
            }
        }
        for v in &mut self.link_node {
            *v &= !LINKED;
        }
        if self.params.interpolated_walls {
            for l in &self.links {
                self.link_node[l.node as usize] |= LINKED;
            }
        }
    }

    /// One lattice step. On a non-finite or non-positive density/depth the
    /// step is rejected (the previous state is kept) and reported.
    pub fn step(&mut self) -> Result<(), LbmUnstable> {
        self.advance(1)
    }

    /// `n` lattice steps, as `n` calls of [`step`](Self::step) (bit for bit
    /// the same populations and fields), except that the macroscopic fields
    /// (ρ and u, read by [`node`](Self::node), rendering and the collider
    /// refill) are written only by the last one: a batch of substeps between
    /// two frames runs ~14 % faster on a large lattice. (With a wet/dry
    /// front every step stores them: the front reads them.) Stops at the first
    /// rejected step, keeping the state before it (with its fields).
    pub fn advance(&mut self, n: u32) -> Result<(), LbmUnstable> {
        crate::core::par::run(|| {
            for i in 0..n {
                self.step_inner(i + 1 == n)?;
            }
            Ok(())
        })
    }

    fn step_inner(&mut self, fields: bool) -> Result<(), LbmUnstable> {
        let k = self.collide_consts();
        let fixed = [0, 1].map(|i| {
            matches!(
                self.params.edges[i],
                LbmEdge::Velocity { .. } | LbmEdge::Pressure { .. } | LbmEdge::ZeroGradient
            )
        });
        // The wet/dry front reads every node's fields each step.
        let hybrid = self.front_depth() > 0.0;
        let fields = fields || hybrid;
        let t = std::time::Instant::now();
        if hybrid {
            self.front_prepare(&k, fixed);
            self.timers.add(FRONT, t.elapsed());
        } else if self.front.active {
            // The front was just turned off: every node is the lattice's again.
            for v in &mut self.link_node {
                *v &= !FINITE_VOLUME;
            }
            self.front.active = false;
        }
        let t = std::time::Instant::now();
        self.sync_ghosts();
        self.timers.add(BOUNDARIES, t.elapsed());
        let swe = self.is_swe();
        let trt = matches!(self.params.collision, Collision::Trt { .. });
        let smag = self.params.smagorinsky > 0.0;
        let t = std::time::Instant::now();
        macro_rules! run {
            ($swe:literal, $trt:literal, $smag:literal) => {{
                let mut rows = if self.moving {
                    self.stream_collide::<$swe, $trt, $smag, true>(&k, fixed, fields)
                } else {
                    self.stream_collide::<$swe, $trt, $smag, false>(&k, fixed, fields)
                };
                if self.front.active {
                    // Before the edge fix-ups, which may copy these nodes.
                    let tf = std::time::Instant::now();
                    rows.push(self.front_finish(&k));
                    self.timers.add(FRONT, tf.elapsed());
                }
                self.edge_fixups::<$swe, $trt, $smag>(&k);
                let tw = std::time::Instant::now();
                let walls = if self.params.interpolated_walls && !self.links.is_empty() {
                    self.wall_fixups::<$swe, $trt, $smag>(&k, fixed)
                } else {
                    NodeStats::default()
                };
                (rows, walls, tw.elapsed())
            }};
        }
        let (mut rows, walls, t_walls) = match (swe, trt, smag) {
            (false, false, false) => run!(false, false, false),
            (false, false, true) => run!(false, false, true),
            (false, true, false) => run!(false, true, false),
            (false, true, true) => run!(false, true, true),
            (true, false, false) => run!(true, false, false),
            (true, false, true) => run!(true, false, true),
            (true, true, false) => run!(true, true, false),
            (true, true, true) => run!(true, true, true),
        };
        rows.push(walls);
        // The interpolated wall links (and their forces) count as `forces`.
        self.timers
            .add(COLLIDE_STREAM, t.elapsed().saturating_sub(t_walls));
        if self.params.interpolated_walls && !self.links.is_empty() {
            self.timers.add(FORCES, t_walls);
        }
        if !self.links.is_empty() && !self.params.interpolated_walls {
            // Reads the pre-step populations (A).
            let t = std::time::Instant::now();
            self.momentum_exchange();
            self.timers.add(FORCES, t.elapsed());
        }
        let t = std::time::Instant::now();
        let st = self.measure(&rows, fixed);
        self.timers.add(MACROSCOPIC, t.elapsed());
        let steps = self.stats.steps + 1;
        // A dry node (h = 0) is a valid state of the front, not of the lattice.
        if st.nonfinite > 0 || st.min_value < 0.0 || (st.min_value == 0.0 && !self.front.active) {
            // Keep A (the last good state) and rebuild its macroscopic fields.
            self.front_undo();
            self.restore_macroscopic();
            self.stats.steps = steps;
            self.stats.nonfinite = st.nonfinite;
            return Err(LbmUnstable {
                step: steps,
                nonfinite: st.nonfinite,
                min_value: st.min_value,
                max_number: st.max_number,
            });
        }
        std::mem::swap(&mut self.f, &mut self.g);
        self.stats = LbmStats { steps, ..st };
        Ok(())
    }

    /// The fused pull-stream + collide kernel over all interior rows: each
    /// output row gathers from three input rows, so rows run in parallel.
    fn stream_collide<const SWE: bool, const TRT: bool, const SMAG: bool, const MOVING: bool>(
        &mut self,
        k: &Collide,
        fixed: [bool; 2],
        fields: bool,
    ) -> Vec<NodeStats> {
        let (wp, h) = (self.wp, self.params.height);
        // The outputs (B and the macroscopic fields) leave `self` while the
        // rows read it.
        let mut g = std::mem::take(&mut self.g);
        let mut outs = [&mut self.rho, &mut self.ux, &mut self.uy].map(std::mem::take);
        let src = self.sources(fixed, fields);
        let [rho, ux, uy] = &mut outs;
        let rows = g[9 * wp..9 * wp * (h + 1)]
            .par_chunks_mut(9 * wp)
            .zip(
                rho[wp..wp * (h + 1)]
                    .par_chunks_mut(wp)
                    .zip(ux[wp..wp * (h + 1)].par_chunks_mut(wp))
                    .zip(uy[wp..wp * (h + 1)].par_chunks_mut(wp)),
            )
            .enumerate()
            .map(|(r, (out, ((rho_o, ux_o), uy_o)))| {
                let inp = src.row(r + 1);
                row_kernel::<SWE, TRT, SMAG, MOVING>(&inp, out, wp, rho_o, ux_o, uy_o, k)
            })
            .collect();
        self.g = g;
        [self.rho, self.ux, self.uy] = outs;
        rows
    }

    /// What the row kernel reads (populations A, masks, wall velocities).
    fn sources(&self, fixed: [bool; 2], fields: bool) -> Sources<'_> {
        Sources {
            f: &self.f,
            solid: &self.solid,
            link_node: &self.link_node,
            wall: (&self.wall_ux, &self.wall_uy),
            wp: self.wp,
            w: self.params.width,
            ref_rho: self.params.initial_value,
            fixed,
            fields,
        }
    }

    /// Lattice momentum per step → N (NS: per metre of depth, with
    /// ρ = 1000 kg/m³ at lattice density 1; SWE: water of 1000 kg/m³).
    fn force_scale(&self) -> f32 {
        let p = &self.params;
        1000.0 * p.spacing * p.spacing * p.spacing / (p.time_step * p.time_step)
    }

    /// Density/depth of node `(y, x)` (padded) in the pre-step lattice.
    fn own_density(&self, y: usize, x: usize) -> f32 {
        let mut r = self.params.initial_value;
        for q in 0..9 {
            r += self.f[at(self.wp, y, q, x)];
        }
        r
    }

    /// Momentum a moving solid node `s` adds to link `q` bounced back into a
    /// node of density `r`: `6 w_q ρ c_q·u_w`.
    fn wall_term(&self, q: usize, s: usize, r: f32) -> f32 {
        let (cx, cy) = cxy(q);
        6.0 * W[q] * r * (cx * self.wall_ux[s] + cy * self.wall_uy[s])
    }

    /// Post-streaming (shifted) populations of node `(y, x)`: the scalar form
    /// of the kernel's pull, with half-way bounce-back (and the wall's
    /// momentum) where the source node is solid.
    fn pull(&self, y: usize, x: usize) -> [f32; 9] {
        let wp = self.wp;
        let r = self.own_density(y, x);
        std::array::from_fn(|q| {
            let (cx, cy) = C[q];
            let (sy, sx) = ((y as i32 - cy) as usize, (x as i32 - cx) as usize);
            let s = sy * wp + sx;
            if self.solid[s] != 0 {
                self.f[at(wp, y, OPP[q], x)] + self.wall_term(q, s, r)
            } else {
                self.f[at(wp, sy, q, sx)]
            }
        })
    }

    /// The rest equilibrium that the stored populations are shifted by.
    fn rest(&self) -> [f32; 9] {
        let g_eq = self.collide_consts().g_eq;
        if self.is_swe() {
            equilibrium::<true>(self.params.initial_value, 0.0, 0.0, g_eq)
        } else {
            equilibrium::<false>(self.params.initial_value, 0.0, 0.0, g_eq)
        }
    }

    /// Zou–He velocity/pressure edges and zero-gradient edges, on the left and
    /// right columns, after the main kernel (they overwrite those nodes).
    fn edge_fixups<const SWE: bool, const TRT: bool, const SMAG: bool>(&mut self, k: &Collide) {
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        let rest = self.rest();
        let walls_y = self.params.edges[2] != LbmEdge::Periodic;
        for side in 0..2 {
            let edge = self.params.edges[side];
            let x = if side == 0 { 1 } else { w };
            match edge {
                LbmEdge::ZeroGradient => {
                    let xi = if side == 0 {
                        2.min(w)
                    } else {
                        w.saturating_sub(1).max(1)
                    };
                    for y in 1..=h {
                        let (p, pi) = (y * wp + x, y * wp + xi);
                        if self.solid[p] != 0 || self.solid[pi] != 0 {
                            continue;
                        }
                        for q in 0..9 {
                            self.g[at(wp, y, q, x)] = self.g[at(wp, y, q, xi)];
                        }
                        self.rho[p] = self.rho[pi];
                        self.ux[p] = self.ux[pi];
                        self.uy[p] = self.uy[pi];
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
                        if self.solid[p] != 0 {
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
                                let u = self.wall_ux[y * wp];
                                let r = value
                                    .unwrap_or((side_sum + 2.0 * (f[3] + f[6] + f[7])) / (1.0 - u));
                                f[1] = f[3] + 2.0 / 3.0 * r * u;
                                f[5] = f[7] - tang + r * u / 6.0;
                                f[8] = f[6] + tang + r * u / 6.0;
                            }
                            (1, LbmEdge::Velocity { value, .. }) => {
                                let u = self.wall_ux[y * wp + w + 1];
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
                            let u = self.wall_ux[y * wp + if side == 0 { 0 } else { w + 1 }];
                            let r0 = self.params.initial_value;
                            n.f = equilibrium_shifted::<SWE>(v, v - r0, u, 0.0, k.g_eq);
                            n.rho = v;
                            n.u = [u, 0.0];
                        }
                        for q in 0..9 {
                            self.g[at(wp, y, q, x)] = n.f[q];
                        }
                        self.rho[p] = n.rho;
                        self.ux[p] = n.u[0];
                        self.uy[p] = n.u[1];
                    }
                }
                _ => {}
            }
        }
    }

    /// Interpolated bounce-back on collider links (Bouzidi, Firdaouss and
    /// Lallemand 2001, linear): each node next to a collider is redone with
    /// its wall-facing populations interpolated to where the shape cuts the
    /// link, then collided; the momentum exchange of those links gives the
    /// collider forces. Returns the statistics of the redone nodes.
    fn wall_fixups<const SWE: bool, const TRT: bool, const SMAG: bool>(
        &mut self,
        k: &Collide,
        fixed: [bool; 2],
    ) -> NodeStats {
        let (wp, w) = (self.wp, self.params.width);
        let rest = self.rest();
        let scale = self.force_scale();
        // Taken out while the links are read (no allocation per step).
        let mut forces = std::mem::take(&mut self.forces);
        forces.fill(Vec2::ZERO);
        let mut st = NodeStats::default();
        let mut i = 0;
        while i < self.links.len() {
            let node = self.links[i].node;
            let mut j = i;
            while j < self.links.len() && self.links[j].node == node {
                j += 1;
            }
            let pn = node as usize;
            let (y, x) = (pn / wp, pn % wp);
            if (fixed[0] && x == 1)
                || (fixed[1] && x == w)
                || self.link_node[pn] & FINITE_VOLUME != 0
            {
                // An inlet/outlet node keeps its edge condition; a front node
                // is the finite volumes'.
                i = j;
                continue;
            }
            let at_ = |yy: usize, q: usize, xx: usize| self.f[at(wp, yy, q, xx)];
            let r_own = self.own_density(y, x);
            let mut fin = self.pull(y, x);
            for l in &self.links[i..j] {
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
                    if self.solid[ny * wp + nx] != 0 {
                        a + mv
                    } else {
                        2.0 * qw * a + (1.0 - 2.0 * qw) * at_(ny, o, nx) + mv
                    }
                } else {
                    (a + (2.0 * qw - 1.0) * at_(y, q, x) + mv) / (2.0 * qw)
                };
                fin[q] = value;
                // Momentum handed to the wall over this link (full populations).
                let (cx, cy) = cxy(q);
                let m = (a + rest[o]) + (value + rest[q]);
                forces[l.owner as usize] -= Vec2::new(cx, cy) * (m * scale);
            }
            let n = collide::<SWE, TRT, SMAG>(fin, k);
            for q in 0..9 {
                self.g[at(wp, y, q, x)] = n.f[q];
            }
            self.rho[pn] = n.rho;
            self.ux[pn] = n.u[0];
            self.uy[pn] = n.u[1];
            st.add(n.rho, n.u[0], n.u[1], SWE, k.g_eq);
            i = j;
        }
        self.forces = forces;
        st
    }

    /// Drag and lift on every collider by momentum exchange over its boundary
    /// links, from the pre-step populations: per link the wall receives
    /// `c_q̄ (2 f*_q̄ + 6 w ρ c_q·u_w)` per step (lattice units).
    fn momentum_exchange(&mut self) {
        let wp = self.wp;
        let scale = self.force_scale();
        let rest = self.rest();
        // Taken out while the links are read (no allocation per step).
        let mut forces = std::mem::take(&mut self.forces);
        forces.fill(Vec2::ZERO);
        for l in &self.links {
            let node = l.node as usize;
            let (y, x) = (node / wp, node % wp);
            let q = l.q as usize;
            let o = OPP[q];
            let src = (y as i32 - C[q].1) as usize * wp + (x as i32 - C[q].0) as usize;
            let fo = self.f[at(wp, y, o, x)] + rest[o];
            let m = 2.0 * fo + self.wall_term(q, src, self.own_density(y, x));
            // c_q̄ = −c_q.
            let (cx, cy) = cxy(q);
            forces[l.owner as usize] -= Vec2::new(cx, cy) * (m * scale);
        }
        self.forces = forces;
    }

    /// Collider nodes whose surface speed exceeded `MAX_WALL_SPEED` lattice
    /// units and was clamped, since creation.
    pub fn clamped_wall_nodes(&self) -> u64 {
        self.clamped_walls
    }

    /// Per-collider force (N; NS: per metre of depth, with ρ = 1000 kg/m³ at
    /// lattice density 1), in the order of the last [`Self::set_colliders`].
    pub fn collider_forces(&self) -> &[Vec2] {
        &self.forces
    }

    /// Measures the freshly written lattice (B's macroscopic fields).
    /// Statistics of the new lattice: the kernel's per-row sums (in row
    /// order), then the edge columns the fix-ups rewrote (in row order).
    fn measure(&self, rows: &[NodeStats], fixed: [bool; 2]) -> LbmStats {
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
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
                if self.solid[p] == 0 {
                    acc.add(self.rho[p], self.ux[p], self.uy[p], swe, g_eq);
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
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        let r0 = self.params.initial_value as f64;
        let rows: Vec<f64> = (1..=h)
            .into_par_iter()
            .map(|y| {
                let mut m = 0.0f64;
                for x in 1..=w {
                    if self.solid[y * wp + x] == 0 {
                        m += r0;
                        for q in 0..9 {
                            m += self.f[at(wp, y, q, x)] as f64;
                        }
                    }
                }
                m
            })
            .collect();
        rows.iter().sum()
    }

    /// Rebuilds ρ and u of the kept (pre-step) lattice after a rejected step.
    fn restore_macroscopic(&mut self) {
        let (wp, w, h) = (self.wp, self.params.width, self.params.height);
        let src = &self.f;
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
                self.rho[p] = r;
                self.ux[p] = if r != 0.0 { jx / r } else { 0.0 };
                self.uy[p] = if r != 0.0 { jy / r } else { 0.0 };
            }
        }
    }

    /// Statistics of the last step.
    pub fn stats(&self) -> &LbmStats {
        &self.stats
    }

    /// Stage timers of the current update.
    pub fn timers(&self) -> &StageTimes {
        &self.timers
    }

    /// Interior size `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.params.width, self.params.height)
    }

    /// `(density or depth, velocity in m/s, solid)` of interior node `(x, y)`.
    pub fn node(&self, x: usize, y: usize) -> (f32, Vec2, bool) {
        let p = (y + 1) * self.wp + x + 1;
        let e = self.params.lattice_speed();
        (
            self.rho[p],
            Vec2::new(self.ux[p], self.uy[p]) * e,
            self.solid[p] != 0,
        )
    }

    /// Vorticity `∂v/∂x − ∂u/∂y` (1/s) at interior node `(x, y)` (central
    /// differences; zero next to solids and edges).
    pub fn vorticity(&self, x: usize, y: usize) -> f32 {
        let (w, h) = (self.params.width, self.params.height);
        if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
            return 0.0;
        }
        let p = (y + 1) * self.wp + x + 1;
        let wp = self.wp;
        if [p - 1, p + 1, p - wp, p + wp]
            .iter()
            .any(|&n| self.solid[n] != 0)
        {
            return 0.0;
        }
        let e = self.params.lattice_speed();
        let dvdx = (self.uy[p + 1] - self.uy[p - 1]) * 0.5;
        let dudy = (self.ux[p + wp] - self.ux[p - wp]) * 0.5;
        (dvdx - dudy) * e / self.params.spacing
    }

    /// Bytes held by the lattice buffers.
    pub fn memory_bytes(&self) -> usize {
        (self.f.capacity() + self.g.capacity() + self.rho.capacity() * 3) * 4
            + (self.wall_ux.capacity() + self.wall_uy.capacity()) * 4
            + self.owner.capacity() * 2
            + self.solid.capacity()
            + self.prev_solid.capacity()
            + self.link_node.capacity()
            + self.painted.capacity()
            + self.links.capacity() * std::mem::size_of::<Link>()
            + self.front.memory_bytes()
    }

    /// Counts NaN/inf values in the populations and fields.
    pub fn nonfinite(&self) -> usize {
        self.f.iter().filter(|v| !v.is_finite()).count()
            + self.rho.iter().filter(|v| !v.is_finite()).count()
            + self.ux.iter().filter(|v| !v.is_finite()).count()
            + self.uy.iter().filter(|v| !v.is_finite()).count()
    }
}

/// Nodes per chunk of the row kernel: one AVX-512 register of f32, or two
/// AVX2 registers (the AVX2 build runs 8-node chunks: 16 would spill).
const L512: usize = 16;
const L: usize = 8;
/// Nodes ahead that the clean chunks prefetch on each source stream.
const PREFETCH: usize = 64;

/// The input slices of one output row (all `width` long, already shifted so
/// that index `i` is node `x = i + 1`'s source for each link).
struct RowIn<'a> {
    src: [&'a [f32]; 9],
    own: [&'a [f32]; 9],
    mask: [&'a [u8]; 9],
    wall: [(&'a [f32], &'a [f32]); 9],
    me: &'a [u8],
    /// Nodes re-done by the interpolated-wall fix-up (left out of the stats).
    linked: &'a [u8],
    ref_rho: f32,
    /// Edge columns (left, right) that a fix-up rewrites: left out of the stats.
    fixed: [bool; 2],
    /// Whether clean chunks store ρ and u (see [`LbmSolver::advance`]).
    fields: bool,
}

/// The read-only state every output row pulls from.
struct Sources<'a> {
    f: &'a [f32],
    solid: &'a [u8],
    link_node: &'a [u8],
    wall: (&'a [f32], &'a [f32]),
    wp: usize,
    w: usize,
    ref_rho: f32,
    fixed: [bool; 2],
    fields: bool,
}

impl<'a> Sources<'a> {
    /// The input slices of output row `y` (1 ..= height).
    fn row(&self, y: usize) -> RowIn<'a> {
        let (wp, w, f, solid) = (self.wp, self.w, self.f, self.solid);
        // Source slices: lane q of node x pulls from (x − cx, y − cy).
        let shifted = |q: usize| {
            let (cx, cy) = C[q];
            ((y as i32 - cy) as usize * wp + 1).wrapping_sub(cx as isize as usize)
        };
        RowIn {
            src: std::array::from_fn(|q| {
                let (cx, cy) = C[q];
                let sy = (y as i32 - cy) as usize;
                let o = at(wp, sy, q, 1).wrapping_sub(cx as isize as usize);
                &f[o..o + w]
            }),
            own: std::array::from_fn(|q| {
                let o = at(wp, y, q, 1);
                &f[o..o + w]
            }),
            mask: std::array::from_fn(|q| &solid[shifted(q)..shifted(q) + w]),
            wall: std::array::from_fn(|q| {
                let o = shifted(q);
                (&self.wall.0[o..o + w], &self.wall.1[o..o + w])
            }),
            me: &solid[y * wp + 1..y * wp + 1 + w],
            linked: &self.link_node[y * wp + 1..y * wp + 1 + w],
            ref_rho: self.ref_rho,
            fixed: self.fixed,
            fields: self.fields,
        }
    }
}

impl RowIn<'_> {
    /// No solid source, no solid or linked node in `base..base + n`: the
    /// chunk is a plain pull (masks read eight bytes at a time; `n` is a
    /// multiple of 8).
    #[inline(always)]
    fn clean(&self, base: usize, n: usize) -> bool {
        // SAFETY: `row_body` checked that every mask is `w` long and keeps
        // `base + n ≤ w`.
        let word = |s: &[u8], b: usize| u64::from_le_bytes(unsafe { at_unchecked(s, b) });
        let mut any = 0u64;
        for b in (base..base + n).step_by(8) {
            any |= word(self.me, b) | word(self.linked, b);
            for m in &self.mask {
                any |= word(m, b);
            }
        }
        any == 0
    }
}

/// Running statistics of fluid nodes, added in a fixed order.
#[derive(Debug, Clone, Copy)]
struct NodeStats {
    mass: f64,
    min: f32,
    max_num2: f32,
    max_speed2: f32,
    nonfinite: u32,
    fluid: u32,
}

impl Default for NodeStats {
    fn default() -> Self {
        Self {
            mass: 0.0,
            min: f32::INFINITY,
            max_num2: 0.0,
            max_speed2: 0.0,
            nonfinite: 0,
            fluid: 0,
        }
    }
}

/// [`NodeStats`] per lane: branch-free accumulation in the row kernel,
/// folded into one [`NodeStats`] in lane order at the row's end.
#[derive(Debug, Clone, Copy)]
struct LaneStats<const N: usize> {
    mass: [f64; N],
    min: [f32; N],
    max_num2: [f32; N],
    max_speed2: [f32; N],
    nonfinite: [u32; N],
    fluid: [u32; N],
}

impl<const N: usize> LaneStats<N> {
    fn new() -> Self {
        Self {
            mass: [0.0; N],
            min: [f32::INFINITY; N],
            max_num2: [0.0; N],
            max_speed2: [0.0; N],
            nonfinite: [0; N],
            fluid: [0; N],
        }
    }

    /// Adds lane `l` when `counted` (as [`NodeStats::add`], without branches).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn add(&mut self, l: usize, counted: bool, r: f32, u: f32, v: f32, swe: bool, g_eq: f32) {
        let finite = r.is_finite() & u.is_finite() & v.is_finite();
        let ok = counted & finite;
        self.fluid[l] += counted as u32;
        self.nonfinite[l] += (counted & !finite) as u32;
        self.mass[l] += if ok { r as f64 } else { 0.0 };
        self.min[l] = self.min[l].min(if ok { r } else { f32::INFINITY });
        let s2 = u * u + v * v;
        let n2 = if swe {
            if r > 0.0 {
                s2 / (g_eq * r)
            } else {
                f32::INFINITY
            }
        } else {
            3.0 * s2
        };
        self.max_speed2[l] = self.max_speed2[l].max(if ok { s2 } else { 0.0 });
        self.max_num2[l] = self.max_num2[l].max(if ok { n2 } else { 0.0 });
    }

    fn fold(&self, into: &mut NodeStats) {
        for l in 0..N {
            into.mass += self.mass[l];
            into.min = into.min.min(self.min[l]);
            into.max_num2 = into.max_num2.max(self.max_num2[l]);
            into.max_speed2 = into.max_speed2.max(self.max_speed2[l]);
            into.nonfinite += self.nonfinite[l];
            into.fluid += self.fluid[l];
        }
    }
}

impl NodeStats {
    #[inline(always)]
    fn add(&mut self, r: f32, u: f32, v: f32, swe: bool, g_eq: f32) {
        self.fluid += 1;
        if !(r.is_finite() && u.is_finite() && v.is_finite()) {
            self.nonfinite += 1;
            return;
        }
        self.mass += r as f64;
        self.min = self.min.min(r);
        let s2 = u * u + v * v;
        self.max_speed2 = self.max_speed2.max(s2);
        // (|u| / c)²: c² = 1/3 (NS) or g'h (shallow water).
        let n2 = if swe {
            if r > 0.0 {
                s2 / (g_eq * r)
            } else {
                f32::INFINITY
            }
        } else {
            3.0 * s2
        };
        self.max_num2 = self.max_num2.max(n2);
    }

    fn merge(&mut self, o: &NodeStats) {
        self.mass += o.mass;
        self.min = self.min.min(o.min);
        self.max_num2 = self.max_num2.max(o.max_num2);
        self.max_speed2 = self.max_speed2.max(o.max_speed2);
        self.nonfinite += o.nonfinite;
        self.fluid += o.fluid;
    }
}

/// One output row: pull with bounce-back, collide, store. Nodes go in
/// chunks of `L` through fixed-size local arrays, so the compiler vectorises
/// across nodes; the last chunk is moved back to end at the row's end (it
/// recomputes a few nodes, with identical results).
#[allow(clippy::too_many_arguments)]
fn row_kernel<const SWE: bool, const TRT: bool, const SMAG: bool, const MOVING: bool>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
) -> NodeStats {
    #[cfg(target_arch = "x86_64")]
    {
        use crate::core::par::{SimdLevel, simd};
        match simd() {
            // SAFETY: the CPU supports AVX-512F/VL (checked at run time).
            SimdLevel::Avx512 => {
                return unsafe {
                    row_avx512::<SWE, TRT, SMAG, MOVING>(inp, out, wp, rho, ux, uy, k)
                };
            }
            // SAFETY: the CPU supports AVX2 (checked at run time).
            SimdLevel::Avx2 => {
                return unsafe { row_avx2::<SWE, TRT, SMAG, MOVING>(inp, out, wp, rho, ux, uy, k) };
            }
            SimdLevel::None => {}
        }
    }
    row_body::<SWE, TRT, SMAG, MOVING, L>(inp, out, wp, rho, ux, uy, k)
}

/// `row_body` compiled for one instruction set with chunks of `$lanes` nodes.
macro_rules! simd_row {
    ($(#[$doc:meta])* $name:ident, $features:literal, $lanes:expr) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        #[allow(clippy::too_many_arguments)]
        fn $name<const SWE: bool, const TRT: bool, const SMAG: bool, const MOVING: bool>(
            inp: &RowIn,
            out: &mut [f32],
            wp: usize,
            rho: &mut [f32],
            ux: &mut [f32],
            uy: &mut [f32],
            k: &Collide,
        ) -> NodeStats {
            row_body::<SWE, TRT, SMAG, MOVING, { $lanes }>(inp, out, wp, rho, ux, uy, k)
        }
    };
}
simd_row!(
    /// [`row_body`] in the AVX2 build.
    row_avx2, "avx2", L
);
simd_row!(
    /// [`row_body`] in the AVX-512 build: 32 vector registers keep the nine
    /// populations of a 16-node chunk (≈ 25 % faster than AVX2 at 128²).
    row_avx512, "avx2,avx512f,avx512vl", L512
);

/// `s[at..at + N]` as an array, without a bounds check.
///
/// # Safety
/// `at + N ≤ s.len()`.
#[inline(always)]
unsafe fn at_unchecked<T: Copy, const N: usize>(s: &[T], at: usize) -> [T; N] {
    debug_assert!(at + N <= s.len());
    // SAFETY: in bounds by the caller's contract; `[T; N]` has `T`'s alignment.
    unsafe { std::ptr::read_unaligned(s.as_ptr().add(at) as *const [T; N]) }
}

/// `s[at..at + N] = v`, without a bounds check.
///
/// # Safety
/// `at + N ≤ s.len()`.
#[inline(always)]
unsafe fn put_unchecked<T: Copy, const N: usize>(s: &mut [T], at: usize, v: [T; N]) {
    debug_assert!(at + N <= s.len());
    // SAFETY: in bounds by the caller's contract.
    unsafe { std::ptr::write_unaligned(s.as_mut_ptr().add(at) as *mut [T; N], v) }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn row_body<
    const SWE: bool,
    const TRT: bool,
    const SMAG: bool,
    const MOVING: bool,
    const L: usize,
>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
) -> NodeStats {
    let w = inp.me.len();
    // The clean chunks index without bounds checks on the strength of this.
    assert!(
        inp.src.iter().all(|s| s.len() == w)
            && inp.mask.iter().all(|m| m.len() == w)
            && inp.linked.len() == w
            && out.len() > 8 * wp + w
            && wp >= w + 2
            && [rho.len(), ux.len(), uy.len()].iter().all(|&n| n > w),
        "row kernel inputs of the wrong length"
    );
    let mut st = NodeStats::default();
    if w < L {
        let mut lanes = LaneStats::<1>::new();
        for i in 0..w {
            chunk::<SWE, TRT, SMAG, MOVING, false, 1>(
                inp, out, wp, rho, ux, uy, k, i, i, &mut lanes,
            );
        }
        lanes.fold(&mut st);
        return st;
    }
    let mut lanes = LaneStats::<L>::new();
    let mut i0 = 0;
    while i0 < w {
        let base = i0.min(w - L);
        // Most chunks see no solid node among the nine sources: they skip
        // the bounce-back selects (and their per-lane mask extraction).
        let edge = (inp.fixed[0] & (base == 0)) | (inp.fixed[1] & (base + L == w));
        if base == i0 && !edge && inp.clean(base, L) {
            chunk::<SWE, TRT, SMAG, MOVING, true, L>(
                inp, out, wp, rho, ux, uy, k, base, i0, &mut lanes,
            );
        } else {
            chunk::<SWE, TRT, SMAG, MOVING, false, L>(
                inp, out, wp, rho, ux, uy, k, base, i0, &mut lanes,
            );
        }
        i0 = base + L;
    }
    lanes.fold(&mut st);
    st
}

/// Nodes `base..base + N` of a row, through fixed-size arrays (no bounds
/// checks inside, so the lane loops vectorise).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn chunk<
    const SWE: bool,
    const TRT: bool,
    const SMAG: bool,
    const MOVING: bool,
    const CLEAN: bool,
    const N: usize,
>(
    inp: &RowIn,
    out: &mut [f32],
    wp: usize,
    rho: &mut [f32],
    ux: &mut [f32],
    uy: &mut [f32],
    k: &Collide,
    base: usize,
    from: usize,
    st: &mut LaneStats<N>,
) {
    let arr = |s: &[f32]| -> [f32; N] { s[base..base + N].try_into().unwrap() };
    let mut fin = [[0.0f32; N]; 9];
    if CLEAN {
        // The hot path indexes without bounds checks (a third of its
        // instructions were compares and branches): `row_body` checked the
        // slice lengths once per row, and `base + N ≤ w`.
        for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
            // SAFETY: `inp.src[q]` is `w` long, `base + N ≤ w`.
            fin[q] = unsafe { at_unchecked(inp.src[q], base) };
            #[cfg(target_arch = "x86_64")]
            {
                // A prefetch never faults, so the address may pass the row's
                // end (`wrapping_add`: no out-of-bounds pointer arithmetic).
                let ahead = inp.src[q].as_ptr().wrapping_add(base + PREFETCH);
                // SAFETY: a prefetch is only a hint; nothing is dereferenced.
                unsafe {
                    use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
                    _mm_prefetch::<_MM_HINT_T0>(ahead as *const i8);
                }
            }
        });
        let mut fo = [[0.0f32; N]; 9];
        let (mut ro, mut uxo, mut uyo) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
        kernel::collide_lanes::<SWE, TRT, SMAG, N>(&fin, k, &mut fo, &mut ro, &mut uxo, &mut uyo);
        // SAFETY: `out` holds 9 rows of `wp ≥ w + 2`, the fields `wp`, and
        // `1 + base + N ≤ w + 1` (checked in `row_body`).
        unsafe {
            for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
                put_unchecked(out, q * wp + 1 + base, fo[q]);
            });
            // The fields are 12 of a node's ~120 bytes of traffic (measured
            // +14 % MLUPS at 1024² without them); a batch of steps stores
            // them only in its last step. Chunks that a fix-up reads from
            // (edges, walls) take the other path, which always stores them.
            if inp.fields {
                put_unchecked(rho, 1 + base, ro);
                put_unchecked(ux, 1 + base, uxo);
                put_unchecked(uy, 1 + base, uyo);
            }
        }
        for l in 0..N {
            st.add(l, true, ro[l], uxo[l], uyo[l], SWE, k.g_eq);
        }
        return;
    }
    let own: [[f32; N]; 9] = std::array::from_fn(|q| arr(inp.own[q]));
    let mut r_own = [inp.ref_rho; N];
    if MOVING {
        for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
            for l in 0..N {
                r_own[l] += own[q][l];
            }
        });
    }
    for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
        let o = OPP[q];
        let (cx, cy) = cxy(q);
        let src = arr(inp.src[q]);
        let mask: &[u8; N] = inp.mask[q][base..base + N].try_into().unwrap();
        let (wx, wy) = if MOVING {
            (arr(inp.wall[q].0), arr(inp.wall[q].1))
        } else {
            ([0.0; N], [0.0; N])
        };
        for l in 0..N {
            // Half-way bounce-back: the population that left this node
            // towards the wall comes back reversed (+ the wall's momentum).
            let mut bb = own[o][l];
            if MOVING {
                bb += 6.0 * W[q] * r_own[l] * (cx * wx[l] + cy * wy[l]);
            }
            // Bitwise select (vectorises; the flags are 0 or 1).
            let m = (mask[l] as u32).wrapping_neg();
            fin[q][l] = f32::from_bits((bb.to_bits() & m) | (src[l].to_bits() & !m));
        }
    });
    let mut fo = [[0.0f32; N]; 9];
    let (mut ro, mut uxo, mut uyo) = ([0.0f32; N], [0.0f32; N], [0.0f32; N]);
    kernel::collide_lanes::<SWE, TRT, SMAG, N>(&fin, k, &mut fo, &mut ro, &mut uxo, &mut uyo);
    let me: &[u8; N] = inp.me[base..base + N].try_into().unwrap();
    // All-ones for fluid lanes, zero for solid ones (bitwise selects below).
    let keep: [u32; N] = std::array::from_fn(|l| (me[l] == 0) as u32).map(u32::wrapping_neg);
    for_links!(q in [0, 1, 2, 3, 4, 5, 6, 7, 8] => {
        let dst: &mut [f32; N] = (&mut out[q * wp + 1 + base..q * wp + 1 + base + N])
            .try_into()
            .unwrap();
        for l in 0..N {
            dst[l] = f32::from_bits(fo[q][l].to_bits() & keep[l]);
        }
    });
    let put = |d: &mut [f32], v: &[f32; N], solid: f32| {
        let d: &mut [f32; N] = (&mut d[1 + base..1 + base + N]).try_into().unwrap();
        for l in 0..N {
            d[l] = f32::from_bits((v[l].to_bits() & keep[l]) | (solid.to_bits() & !keep[l]));
        }
    };
    put(rho, &ro, inp.ref_rho);
    put(ux, &uxo, 0.0);
    put(uy, &uyo, 0.0);
    // Statistics of the lanes this chunk owns (a moved-back last chunk
    // recomputes nodes the previous one counted).
    let w = inp.me.len();
    for l in 0..N {
        let i = base + l;
        let edge = (inp.fixed[0] & (i == 0)) | (inp.fixed[1] & (i + 1 == w));
        let counted = (i >= from) & (me[l] == 0) & (inp.linked[i] == 0) & !edge;
        st.add(l, counted, ro[l], uxo[l], uyo[l], SWE, k.g_eq);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::par::{SimdLevel, simd};

    type Run =
        fn(&RowIn, &mut [f32], usize, &mut [f32], &mut [f32], &mut [f32], &Collide) -> NodeStats;

    /// Every row of `s` through each SIMD level this CPU has.
    fn levels_agree<const SWE: bool, const TRT: bool, const SMAG: bool>(s: &LbmSolver) {
        let k = s.collide_consts();
        let wp = s.wp;
        let portable: Run =
            |i, o, wp, r, u, v, k| row_body::<SWE, TRT, SMAG, true, L>(i, o, wp, r, u, v, k);
        let mut runs: Vec<(&str, Run)> = vec![("portable", portable)];
        #[cfg(target_arch = "x86_64")]
        {
            if simd() != SimdLevel::None {
                // SAFETY: AVX2 is present (checked just above).
                runs.push(("avx2", |i, o, wp, r, u, v, k| unsafe {
                    row_avx2::<SWE, TRT, SMAG, true>(i, o, wp, r, u, v, k)
                }));
            }
            if simd() == SimdLevel::Avx512 {
                // SAFETY: AVX-512F/VL are present (checked just above).
                runs.push(("avx512", |i, o, wp, r, u, v, k| unsafe {
                    row_avx512::<SWE, TRT, SMAG, true>(i, o, wp, r, u, v, k)
                }));
            }
        }
        assert!(runs.len() > 1 || simd() == SimdLevel::None);
        // Without the fields (`advance`'s inner steps) the populations and
        // statistics stay the same bits.
        let (with, without) = (s.sources([false; 2], true), s.sources([false; 2], false));
        for y in 1..=s.params.height {
            let mut first: Option<(Vec<u32>, [u64; 3])> = None;
            for ((name, run), store) in runs.iter().flat_map(|r| [(r, true), (r, false)]) {
                let inp = if store { with.row(y) } else { without.row(y) };
                let (mut o, mut r, mut u, mut v) = (
                    vec![0.0; 9 * wp],
                    vec![0.0; wp],
                    vec![0.0; wp],
                    vec![0.0; wp],
                );
                let st = run(&inp, &mut o, wp, &mut r, &mut u, &mut v, &k);
                let bits: Vec<u32> = o
                    .iter()
                    .chain(&r)
                    .chain(&u)
                    .chain(&v)
                    .map(|x| x.to_bits())
                    .collect();
                let sums = [
                    st.mass.to_bits(),
                    st.max_num2.to_bits() as u64,
                    st.fluid as u64,
                ];
                let n = if store { bits.len() } else { 9 * wp };
                match &first {
                    None => first = Some((bits, sums)),
                    Some((b0, s0)) => {
                        assert!(
                            b0[..n] == bits[..n],
                            "{name} (fields {store}) differs from portable in row {y}"
                        );
                        assert_eq!(s0, &sums, "{name} statistics differ in row {y}");
                    }
                }
            }
        }
    }

    /// A batch of steps (fields stored by the last one only) ends in exactly
    /// the state of as many single steps: populations, fields, statistics.
    #[test]
    fn advance_matches_single_steps_bit_for_bit() {
        let p = LbmParams {
            width: 70,
            height: 24,
            tau: 0.6,
            collision: Collision::TRT,
            smagorinsky: 0.1,
            initial_velocity: Vec2::new(0.1, 0.0),
            edges: [
                LbmEdge::Velocity {
                    speed: 0.1,
                    profile: Profile::Parabolic,
                    value: None,
                },
                LbmEdge::ZeroGradient,
                LbmEdge::WALL,
                LbmEdge::Wall {
                    velocity: Vec2::new(0.2, 0.0),
                },
            ],
            ..Default::default()
        };
        let mut a = LbmSolver::new(p, Vec2::ZERO).unwrap();
        a.paint(a.node_pos(30, 12), 0.1, true);
        let mut b = a.clone();
        for _ in 0..37 {
            a.step().unwrap();
        }
        b.advance(37).unwrap();
        let bits = |s: &LbmSolver| -> Vec<u32> {
            s.f.iter()
                .chain(&s.rho)
                .chain(&s.ux)
                .chain(&s.uy)
                .map(|v| v.to_bits())
                .collect()
        };
        assert!(bits(&a) == bits(&b), "advance(37) differs from 37 steps");
        assert_eq!(a.stats().mass.to_bits(), b.stats().mass.to_bits());
        assert_eq!(a.stats().steps, b.stats().steps);
        // An inner step really leaves (most) fields alone: same populations,
        // older fields.
        a.step().unwrap();
        b.step_inner(false).unwrap();
        assert!(a.f == b.f);
        assert!(a.ux != b.ux, "an inner step stored the fields");
    }

    /// The kernel at each SIMD level agrees bit for bit (a painted disc and
    /// a moving lid put near-wall chunks beside clean ones; 45 nodes per row
    /// leave a moved-back last chunk at every width).
    #[test]
    fn simd_levels_agree_bit_for_bit() {
        for (swe, trt, smag) in [
            (false, false, false),
            (false, true, true),
            (true, false, true),
        ] {
            let mut p = LbmParams {
                width: 45,
                height: 13,
                tau: 0.55,
                smagorinsky: if smag { 0.18 } else { 0.0 },
                initial_velocity: Vec2::new(0.2, 0.05),
                edges: [
                    LbmEdge::Periodic,
                    LbmEdge::Periodic,
                    LbmEdge::WALL,
                    LbmEdge::Wall {
                        velocity: Vec2::new(0.3, 0.0),
                    },
                ],
                ..Default::default()
            };
            if trt {
                p.collision = Collision::TRT;
            }
            if swe {
                p.model = LbmModel::ShallowWater(Default::default());
                p.initial_value = 0.1;
            }
            let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
            s.paint(s.node_pos(20, 6), 0.12, true);
            for _ in 0..20 {
                s.step().unwrap();
            }
            s.sync_ghosts();
            match (swe, trt, smag) {
                (false, false, false) => levels_agree::<false, false, false>(&s),
                (false, true, true) => levels_agree::<false, true, true>(&s),
                _ => levels_agree::<true, false, true>(&s),
            }
        }
    }
}
