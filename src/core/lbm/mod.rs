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

mod collide;
mod edges;
mod front;
pub mod kernel;
pub mod params;
mod rows;
mod stats;
mod update;
mod walls;

pub use params::{Collision, LbmEdge, LbmModel, LbmParams, Limiter, Profile, ShallowWater};

use crate::core::boundary::Collider;
use crate::core::error::ParamError;
use crate::core::timing::{Stage, StageTimes, Timed};
use front::{FINITE_VOLUME, Front, LINKED};
use glam::Vec2;
use kernel::{C, Collide, OPP, W, collide, cxy, equilibrium, equilibrium_shifted, for_links};
use rayon::prelude::*;
use rows::NodeStats;

crate::stages! {
    /// The LBM stages in run order; each is timed under `fluid/lbm/<name>`.
    pub enum LbmStage {
        /// The shallow-water wet/dry front (finite-volume nodes and their coupling).
        Front = "front",
        /// Collider rasterisation, refills and periodic ghosts.
        Boundaries = "boundaries",
        /// The fused collide + pull-stream kernel and the edge fix-ups.
        CollideStream = "collide_stream",
        /// Mass, extremes, Mach/Froude and finiteness.
        Macroscopic = "macroscopic",
        /// Interpolated wall links and the momentum exchange on colliders.
        Forces = "forces",
    }
}

/// Most lattice steps one update runs; beyond it the fluid lags the scene's
/// clock and the update reports it.
pub const MAX_STEPS_PER_UPDATE: u32 = 64;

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
    /// Mass that streamed in through the faces next to the open left/right
    /// edges in the last step (same units as `mass`).
    pub inflow: f64,
    /// `inflow` summed since the mass reference was set.
    pub net_inflow: f64,
    /// `(mass − initial mass − net_inflow − change of the open edge columns'
    /// own mass) / initial mass`: the drift the open edges do not explain (on
    /// a closed lattice, the mass drift).
    pub mass_unaccounted: f64,
}

/// A rejected step: the state before it is kept.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "LBM step {step} unstable: {nonfinite} non-finite values, min density/depth {min_value}, max Mach/Froude {max_number}, first written by stage `{stage}`; state kept from the previous step"
)]
pub struct LbmUnstable {
    /// Step index.
    pub step: u64,
    /// The stage (its profiler row) that first wrote a bad value, in run
    /// order: `collide_stream` (the kernel and the edge fix-ups), `front`
    /// (the wet/dry front) or `forces` (the interpolated wall links).
    pub stage: &'static str,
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

/// The lattice: two population buffers (A read, B written, swapped after a
/// step) and the macroscopic fields, all with a one-node ghost frame.
#[derive(Debug, Clone)]
struct Lattice {
    /// Row pitch (interior width + ghosts + padding) and rows (height + ghosts).
    wp: usize,
    hp: usize,
    f: Vec<f32>,
    g: Vec<f32>,
    rho: Vec<f32>,
    ux: Vec<f32>,
    uy: Vec<f32>,
}

/// What is solid and why: the edge and painted masks, the rasterised
/// colliders with their wall velocities, links and forces.
#[derive(Debug, Clone)]
struct Solids {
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
    /// Force on each collider (N per m of depth).
    forces: Vec<Vec2>,
    /// Mass the interpolated links lost in the last step (lattice units):
    /// handed back evenly over the links in the next one.
    link_lost: f64,
}

impl Solids {
    fn new(n: usize) -> Self {
        Self {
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
            forces: Vec::new(),
            link_lost: 0.0,
        }
    }

    fn memory_bytes(&self) -> usize {
        (self.wall_ux.capacity() + self.wall_uy.capacity()) * 4
            + self.owner.capacity() * 2
            + self.solid.capacity()
            + self.prev_solid.capacity()
            + self.link_node.capacity()
            + self.painted.capacity()
            + self.links.capacity() * std::mem::size_of::<Link>()
    }
}

/// The lattice solver: the lattice, its solids, the wet/dry front, the
/// statistics and the update's clock.
#[derive(Debug, Clone)]
pub struct LbmSolver {
    params: LbmParams,
    /// World position of the lattice's lower-left corner (m).
    origin: Vec2,
    lat: Lattice,
    solids: Solids,
    /// The shallow-water wet/dry front (see [`front`]).
    front: Front,
    initial_mass: f64,
    /// Mass in the open edge columns when the mass reference was set.
    initial_edge_mass: f64,
    stats: LbmStats,
    timers: StageTimes<LbmStage>,
    /// Walls handed over by [`FluidSolver::colliders_mut`], rasterised by the next update.
    walls: Vec<Collider>,
    /// Fluid time not yet stepped (s), and the steps of the last update.
    pending: f64,
    steps_last_update: u32,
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
            lat: Lattice {
                wp,
                hp,
                f: vec![0.0; 9 * n],
                g: vec![0.0; 9 * n],
                rho: vec![0.0; n],
                ux: vec![0.0; n],
                uy: vec![0.0; n],
            },
            solids: Solids::new(n),
            front: Front::default(),
            initial_mass: 0.0,
            initial_edge_mass: 0.0,
            stats: LbmStats::default(),
            timers: StageTimes::default(),
            walls: Vec::new(),
            pending: 0.0,
            steps_last_update: 0,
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
        let (wp, w, h) = (self.lat.wp, self.params.width, self.params.height);
        for y in 1..=h {
            for x in 1..=w {
                let p = y * wp + x;
                let (r, u) = if self.solids.solid[p] != 0 {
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
        self.stats.net_inflow = 0.0;
        self.initial_edge_mass = self.edge_mass(&self.lat.f, self.open_edges());
    }

    fn set_node(&mut self, p: usize, r: f32, ux: f32, uy: f32, g_eq: f32, swe: bool) {
        let dr = r - self.params.initial_value;
        let fe = if swe {
            equilibrium_shifted::<true>(r, dr, ux, uy, g_eq)
        } else {
            equilibrium_shifted::<false>(r, dr, ux, uy, g_eq)
        };
        let (y, x) = (p / self.lat.wp, p % self.lat.wp);
        for (q, v) in fe.iter().enumerate() {
            self.lat.f[at(self.lat.wp, y, q, x)] = *v;
        }
        self.lat.rho[p] = r;
        self.lat.ux[p] = ux;
        self.lat.uy[p] = uy;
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

    /// Left and right edges that let fluid in or out.
    fn open_edges(&self) -> [bool; 2] {
        [0, 1].map(|i| {
            matches!(
                self.params.edges[i],
                LbmEdge::Velocity { .. } | LbmEdge::Pressure { .. } | LbmEdge::ZeroGradient
            )
        })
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

    /// Starts a new update's stage timers ([`FluidSolver::update`] does it itself).
    pub fn begin_update(&mut self) {
        self.timers.reset();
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
        let fixed = self.open_edges();
        let inflow = if fixed[0] || fixed[1] {
            self.edge_inflow(fixed)
        } else {
            0.0
        };
        // The wet/dry front reads every node's fields each step.
        let hybrid = self.front_depth() > 0.0;
        let fields = fields || hybrid;
        let t = std::time::Instant::now();
        if hybrid {
            self.front_prepare(&k, fixed);
            self.timers.add(LbmStage::Front, t.elapsed());
        } else if self.front.active {
            // The front was just turned off: every node is the lattice's again.
            for v in &mut self.solids.link_node {
                *v &= !FINITE_VOLUME;
            }
            self.front.active = false;
        }
        let t = std::time::Instant::now();
        self.sync_ghosts();
        self.timers.add(LbmStage::Boundaries, t.elapsed());
        let swe = self.is_swe();
        let trt = matches!(self.params.collision, Collision::Trt { .. });
        let smag = self.params.smagorinsky > 0.0;
        macro_rules! run {
            ($swe:literal, $trt:literal, $smag:literal) => {{
                let t = std::time::Instant::now();
                let mut rows = if self.solids.moving {
                    self.collide_stream::<$swe, $trt, $smag, true>(&k, fixed, fields)
                } else {
                    self.collide_stream::<$swe, $trt, $smag, false>(&k, fixed, fields)
                };
                self.timers.add(LbmStage::CollideStream, t.elapsed());
                if self.front.active {
                    // Before the edge fix-ups, which may copy these nodes.
                    rows.push(self.timed(LbmStage::Front, |s| s.front_finish(&k)));
                }
                let edge_bad = self.timed(LbmStage::CollideStream, |s| {
                    s.edge_fixups::<$swe, $trt, $smag>(&k)
                });
                // The interpolated wall links (and their forces) count as `forces`.
                let walls = if self.params.interpolated_walls && !self.solids.links.is_empty() {
                    self.timed(LbmStage::Forces, |s| {
                        s.wall_fixups::<$swe, $trt, $smag>(&k, fixed)
                    })
                } else {
                    NodeStats::default()
                };
                (rows, walls, edge_bad)
            }};
        }
        let (mut rows, walls, edge_bad) = match (swe, trt, smag) {
            (false, false, false) => run!(false, false, false),
            (false, false, true) => run!(false, false, true),
            (false, true, false) => run!(false, true, false),
            (false, true, true) => run!(false, true, true),
            (true, false, false) => run!(true, false, false),
            (true, false, true) => run!(true, false, true),
            (true, true, false) => run!(true, true, false),
            (true, true, true) => run!(true, true, true),
        };
        // Which stage wrote the first bad value, for the report of a rejected step.
        let front_on = self.front.active;
        let bad = |r: &NodeStats| {
            r.nonfinite > 0 || (r.fluid > 0 && (r.min < 0.0 || (r.min == 0.0 && !front_on)))
        };
        let kernel_rows = rows.len() - front_on as usize;
        let stage = if rows[..kernel_rows].iter().any(bad) {
            LbmStage::CollideStream
        } else if rows[kernel_rows..].iter().any(bad) {
            LbmStage::Front
        } else if edge_bad > 0 {
            LbmStage::CollideStream
        } else if bad(&walls) {
            LbmStage::Forces
        } else {
            // Only the open edge columns that `measure` adds: the edge fix-ups.
            LbmStage::CollideStream
        };
        rows.push(walls);
        if !self.solids.links.is_empty() && !self.params.interpolated_walls {
            // Reads the pre-step populations (A).
            self.timed(LbmStage::Forces, Self::momentum_exchange);
        }
        let t = std::time::Instant::now();
        let mut st = self.measure(&rows, fixed);
        st.nonfinite += edge_bad;
        self.timers.add(LbmStage::Macroscopic, t.elapsed());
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
                stage: stage.name(),
                nonfinite: st.nonfinite,
                min_value: st.min_value,
                max_number: st.max_number,
            });
        }
        std::mem::swap(&mut self.lat.f, &mut self.lat.g);
        st.inflow = inflow;
        let net_inflow = self.stats.net_inflow + inflow;
        // The open edge columns' own content changes too (the inlet's density rises).
        let edges = self.edge_mass(&self.lat.g, fixed) - self.initial_edge_mass;
        let unaccounted = if self.initial_mass > 0.0 {
            (st.mass - self.initial_mass - net_inflow - edges) / self.initial_mass
        } else {
            0.0
        };
        self.stats = LbmStats {
            steps,
            net_inflow,
            mass_unaccounted: unaccounted,
            ..st
        };
        Ok(())
    }

    /// Statistics of the last step.
    pub fn stats(&self) -> &LbmStats {
        &self.stats
    }

    /// Stage timers of the current update.
    pub fn timers(&self) -> &StageTimes<LbmStage> {
        &self.timers
    }

    /// Interior size `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.params.width, self.params.height)
    }

    /// `(density or depth, velocity in m/s, solid)` of interior node `(x, y)`.
    pub fn node(&self, x: usize, y: usize) -> (f32, Vec2, bool) {
        let p = (y + 1) * self.lat.wp + x + 1;
        let e = self.params.lattice_speed();
        (
            self.lat.rho[p],
            Vec2::new(self.lat.ux[p], self.lat.uy[p]) * e,
            self.solids.solid[p] != 0,
        )
    }

    /// Vorticity `∂v/∂x − ∂u/∂y` (1/s) at interior node `(x, y)` (central
    /// differences; zero next to solids and edges).
    pub fn vorticity(&self, x: usize, y: usize) -> f32 {
        let (w, h) = (self.params.width, self.params.height);
        if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
            return 0.0;
        }
        let p = (y + 1) * self.lat.wp + x + 1;
        let wp = self.lat.wp;
        if [p - 1, p + 1, p - wp, p + wp]
            .iter()
            .any(|&n| self.solids.solid[n] != 0)
        {
            return 0.0;
        }
        let e = self.params.lattice_speed();
        let dvdx = (self.lat.uy[p + 1] - self.lat.uy[p - 1]) * 0.5;
        let dudy = (self.lat.ux[p + wp] - self.lat.ux[p - wp]) * 0.5;
        (dvdx - dudy) * e / self.params.spacing
    }

    /// Bytes held by the lattice buffers.
    pub fn memory_bytes(&self) -> usize {
        (self.lat.f.capacity() + self.lat.g.capacity() + self.lat.rho.capacity() * 3) * 4
            + self.solids.memory_bytes()
            + self.front.memory_bytes()
    }
}

#[cfg(test)]
mod tests;
