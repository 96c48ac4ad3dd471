//! Particle state shared by the particle solvers, as a struct of arrays.

use crate::core::par::CHUNK;
use glam::Vec2;
use rayon::prelude::*;

/// Positions, velocities and stable ids. Solvers keep their own per-particle
/// scratch arrays beside this and reorder them together (see [`crate::core::grid`]).
#[derive(Debug, Clone, Default)]
pub struct Particles {
    /// Positions (m).
    pub pos: Vec<Vec2>,
    /// Velocities (m/s).
    pub vel: Vec<Vec2>,
    /// Stable identity: the memory order changes every step (cell sort), ids do not.
    pub id: Vec<u32>,
    next_id: u32,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// `true` when there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends one particle and returns its id.
    pub fn push(&mut self, pos: Vec2, vel: Vec2) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        self.pos.push(pos);
        self.vel.push(vel);
        self.id.push(id);
        id
    }

    /// Removes every particle.
    pub fn clear(&mut self) {
        self.pos.clear();
        self.vel.clear();
        self.id.clear();
        self.next_id = 0;
    }

    /// Bytes held by the buffers (capacity, not length).
    pub fn memory_bytes(&self) -> usize {
        self.pos.capacity() * 8 + self.vel.capacity() * 8 + self.id.capacity() * 4
    }

    /// Becomes a copy of `from` (reusing the buffers), in parallel, and
    /// returns what [`crate::core::guard::finite_speed`] gives for it, from
    /// the same pass: the largest finite speed and how many particles hold
    /// a non-finite position or velocity. Count and max are
    /// order-independent: one result whatever the chunking.
    pub fn copy_scanning(&mut self, from: &Particles) -> (f32, usize) {
        let n = from.len();
        self.pos.resize(n, Vec2::ZERO);
        self.vel.resize(n, Vec2::ZERO);
        self.id.resize(n, 0);
        self.next_id = from.next_id;
        let (bad, speed2) = self
            .pos
            .par_chunks_mut(CHUNK)
            .zip(self.vel.par_chunks_mut(CHUNK))
            .zip(self.id.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, ((pos, vel), id))| {
                let r = c * CHUNK..c * CHUNK + pos.len();
                pos.copy_from_slice(&from.pos[r.clone()]);
                vel.copy_from_slice(&from.vel[r.clone()]);
                id.copy_from_slice(&from.id[r]);
                let (mut bad, mut speed2) = (0, 0.0f32);
                for (x, v) in pos.iter().zip(vel.iter()) {
                    if x.is_finite() && v.is_finite() {
                        speed2 = speed2.max(v.length_squared());
                    } else {
                        bad += 1;
                    }
                }
                (bad, speed2)
            })
            .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1.max(b.1)));
        (speed2.sqrt(), bad)
    }

    /// Number of non-finite position or velocity components.
    pub fn nonfinite(&self) -> usize {
        let bad = |v: &Vec2| (!v.x.is_finite()) as usize + (!v.y.is_finite()) as usize;
        self.pos.iter().map(bad).sum::<usize>() + self.vel.iter().map(bad).sum::<usize>()
    }
}
