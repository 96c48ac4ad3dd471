//! The `advection` stage: particles move through the grid velocity (Euler,
//! RK2, RK3) plus the volume correction's displacement and the separation's
//! push (through the air band made divergence-free, `grid/band.rs`), then
//! continuous collision with the walls and the round container.
//! Forward Euler needs only the velocity `g2p` reads, so without a pending
//! push it rides on `g2p`'s pass ([`EulerMove`], row `g2p`).

use super::FlipSolver;
use super::grid::MacGrid;
use super::params::{Advection, Container, FlipParams, Transfer, TransferKernel};
use crate::core::boundary::Boundaries;
use glam::Vec2;
use rayon::prelude::*;

/// Most parts an advection is split into (beyond, the substep was far too long).
const MAX_PARTS: u32 = 8;

impl FlipSolver {
    /// Whether this substep's advection rides on `g2p` (forward Euler
    /// through the hat-kernel PIC/FLIP velocity, no separation push to take).
    pub(super) fn euler_in_g2p(&self, push: bool) -> bool {
        let p = &self.params;
        !push
            && p.advection == Advection::Euler
            && p.kernel == TransferKernel::Linear
            && p.transfer == Transfer::PicFlip
    }

    /// Takes what the particles hold after an advection that rode on `g2p`.
    pub(super) fn euler_moved(&mut self, m: EulerMoved) {
        self.moved = Moved {
            nonfinite: m.nonfinite,
            speed: m.speed2.sqrt(),
        };
        self.stats.advection_cfl = m.cfl2.sqrt();
        if m.split > 0 {
            self.stats.split_advections += 1;
        }
        self.transfer.k1_ready = false;
    }

    /// Moves the particles through the grid velocity, plus the correction's
    /// displacement (at most half a cell) when it is on and the separation's
    /// push on an update's first substep. The air band is made
    /// divergence-free first: after `g2p` has read the velocities, so it
    /// changes the particles' paths and not their velocities.
    pub(super) fn advection(&mut self, dt: f32) {
        self.grid.air_band_divergence_free(self.params.band_sweeps);
        if self.params.density_correction {
            self.advect_k::<true>(dt);
        } else {
            self.advect_k::<false>(dt);
        }
    }

    fn advect_k<const SHIFT: bool>(&mut self, dt: f32) {
        // Where an impact sped the fluid up beyond what the substep was
        // chosen for, the path through the (frozen) grid velocity is taken
        // in parts of at most `cfl` cells each.
        let vmax = self.transfer.g2p_speed2.sqrt();
        let reach = self.params.cfl * self.grid.h;
        let parts = ((vmax * dt / reach).ceil() as u32).clamp(1, MAX_PARTS);
        self.stats.advection_cfl = vmax * dt / parts as f32 / self.grid.h;
        if parts > 1 {
            self.stats.split_advections += 1;
        }
        let h = dt / parts as f32;
        for part in 0..parts {
            self.moved = if part == 0 {
                let moved = self.advect_part::<SHIFT>(h, dt);
                // The separation's push is taken once, with the first part.
                self.volume.sep.clear();
                moved
            } else {
                self.transfer.k1_ready = false;
                self.advect_part::<false>(h, dt)
            };
        }
    }

    /// One part of length `h` of a substep of length `dt`; returns what the
    /// particles hold after it (the substep's guard reads it instead of a
    /// pass of its own).
    fn advect_part<const SHIFT: bool>(&mut self, h: f32, dt: f32) -> Moved {
        let scheme = self.params.advection;
        // `g2p` left the first stage in the index's scratch (hat kernel only).
        let ready = self.transfer.k1_ready;
        self.transfer.k1_ready = false;
        let (grid, k1s, sd) = (&self.grid, &self.cells.sv, &self.volume.sd);
        // The separation's push (an update's first substep; cleared after
        // the first part).
        let sep = &self.volume.sep;
        let push = sep.len() == self.particles.len();
        // A stage that lands where the faces hold no value keeps the
        // stage before (the particle's own velocity for the first).
        let target = |i: usize, x0: Vec2, vel: Vec2| {
            let dt = h;
            let k1 = if ready {
                k1s[i]
            } else {
                grid.velocity_or(x0, vel)
            };
            let x = match scheme {
                Advection::Euler => x0 + k1 * dt,
                Advection::Rk2 => {
                    let k2 = grid.velocity_or(x0 + k1 * (0.5 * dt), k1);
                    x0 + k2 * dt
                }
                Advection::Rk3 => {
                    let k2 = grid.velocity_or(x0 + k1 * (0.5 * dt), k1);
                    let k3 = grid.velocity_or(x0 + k2 * (0.75 * dt), k2);
                    x0 + (k1 * (2.0 / 9.0) + k2 * (1.0 / 3.0) + k3 * (4.0 / 9.0)) * dt
                }
            };
            let x = if SHIFT { x + sd[i] } else { x };
            if push { x + sep[i] } else { x }
        };
        // Continuous collision with the walls, then the container.
        let (walls, container, skin) = (&self.boundaries, self.params.container, self.skin());
        let parts = &mut self.particles;
        let (bad, speed2) = parts
            .pos
            .par_iter_mut()
            .zip(parts.vel.par_iter_mut())
            .with_min_len(512)
            .enumerate()
            .map(|(i, (pos, vel))| {
                let x0 = *pos;
                let (x, v) = walls.resolve(x0, target(i, x0, *vel), *vel, dt);
                (*pos, *vel) = contain(container, skin, x, v);
                let bad = !(pos.is_finite() && vel.is_finite());
                (bad as usize, vel.length_squared())
            })
            .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1.max(b.1)));
        Moved {
            nonfinite: bad,
            speed: speed2.sqrt(),
        }
    }
}

/// Forward Euler for one particle through the frozen grid velocity, given
/// the velocity `k1` that `g2p` has just read there: in parts of at most
/// `cfl` cells for this particle alone (an impact's fast particles split,
/// the rest do not), each through the walls and the container.
pub(super) struct EulerMove<'a> {
    grid: &'a MacGrid,
    walls: &'a Boundaries,
    container: Container,
    skin: f32,
    reach: f32,
    dt: f32,
}

impl<'a> EulerMove<'a> {
    /// The mover `g2p` applies to each particle when the advection rides on it.
    pub(super) fn new(grid: &'a MacGrid, walls: &'a Boundaries, p: &FlipParams, dt: f32) -> Self {
        Self {
            grid,
            walls,
            container: p.container,
            skin: FlipSolver::skin_of(grid),
            reach: p.cfl * grid.h,
            dt,
        }
    }

    /// Moves `pos`, `vel` (the particle's new velocity) by `k1 dt` plus
    /// `shift` (the correction's displacement) and adds the result to `acc`.
    #[inline(always)]
    pub(super) fn apply(
        &self,
        pos: &mut Vec2,
        vel: &mut Vec2,
        k1: Vec2,
        shift: Vec2,
        acc: &mut EulerMoved,
    ) {
        let (dt, reach) = (self.dt, self.reach);
        let l2 = k1.length_squared() * dt * dt;
        let parts = if l2 <= reach * reach {
            1
        } else {
            ((l2.sqrt() / reach).ceil() as u32).clamp(1, MAX_PARTS)
        };
        let step = dt / parts as f32;
        let (mut x0, mut v, mut k) = (*pos, *vel, k1);
        for part in 0..parts {
            if part > 0 {
                // Beyond the extrapolated band the move goes on as it was.
                k = self.grid.velocity_or(x0, k);
            }
            let x = x0 + k * step;
            let x = if part == 0 { x + shift } else { x };
            let (x, w) = self.walls.resolve(x0, x, v, dt);
            (x0, v) = contain(self.container, self.skin, x, w);
        }
        (*pos, *vel) = (x0, v);
        let cells = l2 / (parts * parts) as f32 / (self.grid.h * self.grid.h);
        acc.nonfinite += !(x0.is_finite() && v.is_finite()) as usize;
        acc.speed2 = acc.speed2.max(v.length_squared());
        acc.cfl2 = acc.cfl2.max(cells);
        acc.split += (parts > 1) as usize;
    }
}

/// What an advection riding on `g2p` leaves (counts and maxima:
/// order-independent, one result whatever the chunking).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct EulerMoved {
    pub nonfinite: usize,
    pub speed2: f32,
    /// Largest squared cells per part.
    pub cfl2: f32,
    /// Particles whose move was split.
    pub split: usize,
}

impl EulerMoved {
    pub(super) fn join(a: Self, b: Self) -> Self {
        Self {
            nonfinite: a.nonfinite + b.nonfinite,
            speed2: a.speed2.max(b.speed2),
            cfl2: a.cfl2.max(b.cfl2),
            split: a.split + b.split,
        }
    }
}

/// The particles after an advection: how many hold a non-finite position
/// or velocity, and the largest speed (as `par::max_norm` gives it). Count
/// and max are order-independent: one result whatever the chunking.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Moved {
    pub nonfinite: usize,
    pub speed: f32,
}

/// Keeps `x` inside the round container (minus `skin`), removing outward velocity.
#[inline]
pub(super) fn contain(container: Container, skin: f32, x: Vec2, v: Vec2) -> (Vec2, Vec2) {
    if let Container::Circle { centre, radius } = container {
        let d = x - centre;
        let r = radius - skin;
        if d.length_squared() > r * r {
            let len = d.length();
            let n = d / len;
            let vn = v.dot(n);
            return (centre + n * r, if vn > 0.0 { v - n * vn } else { v });
        }
    }
    (x, v)
}
