//! The `advection` stage: particles move through the grid velocity (Euler,
//! RK2, RK3) plus the volume correction's displacement and the separation's
//! push, then continuous collision with the walls and the round container.

use super::FlipSolver;
use super::params::{Advection, Container};
use glam::Vec2;
use rayon::prelude::*;

/// Most parts an advection is split into (beyond, the substep was far too long).
const MAX_PARTS: u32 = 8;

impl FlipSolver {
    /// Moves the particles through the grid velocity, plus the correction's
    /// displacement (at most half a cell) when it is on and the separation's
    /// push on an update's first substep.
    pub(super) fn advection(&mut self, dt: f32) {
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
        let target = |i: usize, x0: Vec2| {
            let dt = h;
            let k1 = if ready { k1s[i] } else { grid.velocity_at(x0) };
            let x = match scheme {
                Advection::Euler => x0 + k1 * dt,
                Advection::Rk2 => {
                    let k2 = grid.velocity_at(x0 + k1 * (0.5 * dt));
                    x0 + k2 * dt
                }
                Advection::Rk3 => {
                    let k2 = grid.velocity_at(x0 + k1 * (0.5 * dt));
                    let k3 = grid.velocity_at(x0 + k2 * (0.75 * dt));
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
                let (x, v) = walls.resolve(x0, target(i, x0), *vel, dt);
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
