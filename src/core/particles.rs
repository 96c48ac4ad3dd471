//! Particle state shared by the particle solvers, as a struct of arrays.

use glam::Vec2;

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

    /// Number of non-finite position or velocity components.
    pub fn nonfinite(&self) -> usize {
        let bad = |v: &Vec2| (!v.x.is_finite()) as usize + (!v.y.is_finite()) as usize;
        self.pos.iter().map(bad).sum::<usize>() + self.vel.iter().map(bad).sum::<usize>()
    }
}
