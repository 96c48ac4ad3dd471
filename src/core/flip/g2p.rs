//! The `g2p` stage: face velocities back onto the particles, as the PIC/FLIP
//! blend or APIC (velocity and affine matrix), with the volume correction's
//! displacement interpolated for the advection.

use super::advection::{EulerMove, EulerMoved};
use super::params::{Transfer, TransferKernel};
use super::{FLIP_RATE, FlipSolver};
use glam::Vec2;
use rayon::prelude::*;

impl FlipSolver {
    /// With `euler`, the particles also take their forward-Euler advection
    /// in this pass (see [`Self::euler_in_g2p`]; PIC/FLIP, hat kernel).
    pub(super) fn g2p(&mut self, dt: f32, euler: bool) {
        if euler {
            return if self.params.density_correction {
                self.g2p_euler::<true>(dt)
            } else {
                self.g2p_euler::<false>(dt)
            };
        }
        match (self.params.kernel, self.params.density_correction) {
            (TransferKernel::Linear, false) => self.g2p_k::<false, false>(dt),
            (TransferKernel::Linear, true) => self.g2p_k::<false, true>(dt),
            (TransferKernel::Quadratic, false) => self.g2p_k::<true, false>(dt),
            (TransferKernel::Quadratic, true) => self.g2p_k::<true, true>(dt),
        }
    }

    /// PIC/FLIP with the hat kernel, each particle then moved by
    /// [`EulerMove`] through the velocity just
    /// read: no per-particle buffers between the two.
    fn g2p_euler<const SHIFT: bool>(&mut self, dt: f32) {
        let (ug, vg) = (self.grid.u_grid(), self.grid.v_grid());
        let (u, v, u0, v0) = (&self.grid.u, &self.grid.v, &self.grid.u0, &self.grid.v0);
        let (du, dv) = (&self.volume.du, &self.volume.dv);
        let (origin, inv, h) = (self.grid.origin, 1.0 / self.grid.h, self.grid.h);
        let flip = flip_share(self.params.flipness, dt);
        let mover = EulerMove::new(&self.grid, &self.boundaries, &self.params, dt);
        let parts = &mut self.particles;
        let moved = parts
            .pos
            .par_iter_mut()
            .zip(parts.vel.par_iter_mut())
            .with_min_len(512)
            .fold(EulerMoved::default, |mut acc, (pos, vel)| {
                let g = (*pos - origin) * inv;
                let (su, sv) = (ug.bilinear(g), vg.bilinear(g));
                let new = Vec2::new(ug.lerp(u, su), vg.lerp(v, sv));
                let old = Vec2::new(ug.lerp(u0, su), vg.lerp(v0, sv));
                *vel = blend(*vel, new, old, flip);
                let shift = if SHIFT {
                    (Vec2::new(ug.lerp(du, su), vg.lerp(dv, sv)) * h).clamp_length_max(0.5 * h)
                } else {
                    Vec2::ZERO
                };
                mover.apply(pos, vel, new, shift, &mut acc);
                acc
            })
            .reduce(EulerMoved::default, EulerMoved::join);
        self.euler_moved(moved);
    }

    /// `SHIFT`: also interpolates the correction's displacement (always with
    /// the hat kernel, at most half a cell) for the advection.
    pub(super) fn g2p_k<const QUAD: bool, const SHIFT: bool>(&mut self, dt: f32) {
        let (ug, vg) = (self.grid.u_grid(), self.grid.v_grid());
        let (u, v, u0, v0) = (&self.grid.u, &self.grid.v, &self.grid.u0, &self.grid.v0);
        let (du, dv) = (&self.volume.du, &self.volume.dv);
        let (origin, inv, h) = (self.grid.origin, 1.0 / self.grid.h, self.grid.h);
        let pos = &self.particles.pos;
        let n = pos.len();
        // With the hat kernel the new grid velocity at the particle is the
        // advection's first stage: kept (in the sort's scratch) for `advect`.
        self.cells.sv.resize(n, Vec2::ZERO);
        self.volume.sd.resize(if SHIFT { n } else { 0 }, Vec2::ZERO);
        self.transfer.k1_ready = !QUAD;
        let k1 = &mut self.cells.sv;
        let sd = &mut self.volume.sd;
        // The displacement on the hat stencils `su`, `sv` (the velocities'
        // too with the hat kernel).
        let shift =
            |su, sv| (Vec2::new(ug.lerp(du, su), vg.lerp(dv, sv)) * h).clamp_length_max(0.5 * h);
        // The largest squared speed, in the same pass (max is
        // order-independent: one result whatever the chunking).
        let speed2 = match self.params.transfer {
            Transfer::PicFlip => {
                let flip = flip_share(self.params.flipness, dt);
                let blend = |vel: &mut Vec2, k1: &mut Vec2, new: Vec2, old: Vec2, flip: f32| {
                    *vel = blend(*vel, new, old, flip);
                    *k1 = new;
                };
                let one = |p: usize, vel: &mut Vec2, k1: &mut Vec2| {
                    let g = (pos[p] - origin) * inv;
                    let (a, a0) = ug.value2::<QUAD, f32>(u, u0, g);
                    let (b, b0) = vg.value2::<QUAD, f32>(v, v0, g);
                    blend(vel, k1, Vec2::new(a, b), Vec2::new(a0, b0), flip);
                };
                let one_shift = |p: usize, vel: &mut Vec2, k1: &mut Vec2| {
                    let g = (pos[p] - origin) * inv;
                    let (su, sv) = (ug.bilinear(g), vg.bilinear(g));
                    let ((a, a0), (b, b0)) = if QUAD {
                        (
                            ug.value2::<QUAD, f32>(u, u0, g),
                            vg.value2::<QUAD, f32>(v, v0, g),
                        )
                    } else {
                        (
                            (ug.lerp(u, su), ug.lerp(u0, su)),
                            (vg.lerp(v, sv), vg.lerp(v0, sv)),
                        )
                    };
                    blend(vel, k1, Vec2::new(a, b), Vec2::new(a0, b0), flip);
                    shift(su, sv)
                };
                let it = self
                    .particles
                    .vel
                    .par_iter_mut()
                    .zip(k1.par_iter_mut())
                    .with_min_len(512)
                    .enumerate();
                if SHIFT {
                    it.zip(sd.par_iter_mut())
                        .map(|((p, (vel, k1)), d)| {
                            *d = one_shift(p, vel, k1);
                            vel.length_squared()
                        })
                        .reduce(|| 0.0, f32::max)
                } else {
                    it.map(|(p, (vel, k1))| {
                        one(p, vel, k1);
                        vel.length_squared()
                    })
                    .reduce(|| 0.0, f32::max)
                }
            }
            Transfer::Apic => {
                let (cxs, cys) = (&mut self.transfer.cx, &mut self.transfer.cy);
                let one =
                    |p: usize, vel: &mut Vec2, cx: &mut Vec2, cy: &mut Vec2, k1: &mut Vec2| {
                        let g = (pos[p] - origin) * inv;
                        let (a, ga) = ug.sample::<QUAD>(u, g);
                        let (b, gb) = vg.sample::<QUAD>(v, g);
                        *vel = Vec2::new(a, b);
                        *k1 = *vel;
                        // C = Σ u ∇wᵀ for both kernels (the D⁻¹ moment form
                        // with the quadratic kernel gained energy when sloshing).
                        *cx = ga * inv;
                        *cy = gb * inv;
                        g
                    };

                let it = self
                    .particles
                    .vel
                    .par_iter_mut()
                    .zip(cxs.par_iter_mut().zip(cys.par_iter_mut()))
                    .zip(k1.par_iter_mut())
                    .with_min_len(512)
                    .enumerate();
                if SHIFT {
                    it.zip(sd.par_iter_mut())
                        .map(|((p, ((vel, (cx, cy)), k1)), d)| {
                            let g = one(p, vel, cx, cy, k1);
                            *d = shift(ug.bilinear(g), vg.bilinear(g));
                            vel.length_squared()
                        })
                        .reduce(|| 0.0, f32::max)
                } else {
                    it.map(|(p, ((vel, (cx, cy)), k1))| {
                        one(p, vel, cx, cy, k1);
                        vel.length_squared()
                    })
                    .reduce(|| 0.0, f32::max)
                }
            }
        };
        self.transfer.g2p_speed2 = speed2;
    }
}

/// The PIC/FLIP blend of a particle's velocity `vel` with the grid's `new`
/// (and `old`, before the forces and the projection) at FLIP share `flip`.
#[inline(always)]
fn blend(vel: Vec2, new: Vec2, old: Vec2, flip: f32) -> Vec2 {
    let flipped = vel + new - old;
    new + (flipped - new) * flip
}

/// The FLIP share of a substep of `dt`'s blend: `flipness` is the share
/// per 1/60 s, so the PIC share compounds per substep and substepping does
/// not add damping.
fn flip_share(flipness: f32, dt: f32) -> f32 {
    let pic = 1.0 - (flipness as f64).powf(dt as f64 * FLIP_RATE);
    (1.0 - pic) as f32
}
