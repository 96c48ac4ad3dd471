//! The staggered (MAC) grid: cell kinds (solid, fluid, air) with the solids'
//! velocities, face velocities `u` (x faces) and `v` (y faces) with their
//! FLIP reference and validity, and the grid-only operations on them
//! (solid faces, extrapolation, viscosity, divergence, pressure gradient).

use super::params::Container;
use super::pressure::Real;
use super::transfer::Staggered;
use super::{AIR, FLUID, SOLID};
use crate::core::boundary::{Collider, DomainBox, EdgeKind};
use crate::core::par;
use glam::Vec2;
use rayon::prelude::*;

mod band;
mod cells;
mod surface;
use band::AirBand;
pub(super) use cells::{
    air_near_row, cell_faces, extrapolate_layer, face_cells, kind_at, masked_neighbours, rows_mut,
    zero_outside,
};

/// Rows per rayon task in the row-parallel grid loops (a task per row costs
/// more to hand out than the row's work).
pub(super) const ROWS_PER_TASK: usize = 8;

/// The grid and its fields.
pub(super) struct MacGrid {
    /// World position of the grid's lower-left corner (m).
    pub(super) origin: Vec2,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// Cell size (m).
    pub(super) h: f32,
    /// Kind of the cells beyond the left, right, bottom and top edges.
    pub(super) outside: [u8; 4],
    pub(super) kind: Vec<u8>,
    /// Cells outside the box or the round container.
    pub(super) static_solid: Vec<bool>,
    pub(super) solid_vel: Vec<Vec2>,
    /// Cell rows `[lo, hi)` the grid passes cover: the fluid's rows and a
    /// margin for the kernels, the extrapolation and one substep's motion.
    /// Faces beyond are never read.
    pub(super) rows: (usize, usize),
    // Face velocities in f64: the projection's divergence is then measured
    // to the solver's tolerance, not to f32 rounding.
    pub(super) u: Vec<f64>,
    pub(super) v: Vec<f64>,
    /// The FLIP reference (the velocities after P2G), in f32: G2P reads
    /// every tap as f32 anyway, so the rounding is the same and the bytes half.
    pub(super) u0: Vec<f32>,
    pub(super) v0: Vec<f32>,
    pub(super) uvalid: Vec<u8>,
    pub(super) vvalid: Vec<u8>,
    pub(super) tmp: Vec<f64>,
    pub(super) tmp_valid: Vec<u8>,
    /// The solid cells of the last classification, and how many times they
    /// changed: what depends on the solids only is redone when it changes.
    solids: Vec<bool>,
    pub(super) solid_epoch: u64,
    /// The faces touching a solid cell, listed once per set of solids.
    solid_faces: SolidFaces,
    /// `1/θ` per u and v face (ghost-fluid surface; see `surface.rs`), and
    /// per cell the operator diagonal's excess; empty: `p = 0` at air centres.
    pub(super) surface_u: Vec<f64>,
    pub(super) surface_v: Vec<f64>,
    pub(super) surface_diag: Vec<f64>,
    /// The extrapolated air band's cells, for the advection (see `band.rs`).
    band: AirBand,
}

/// What a cache of solid-only data was made for: the solids' epoch and the
/// cell rows it covers.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct SolidsKey {
    epoch: u64,
    rows: (usize, usize),
}

impl SolidsKey {
    /// `true` (and the key updated) when the cache must be made again for
    /// the grid's solids and rows: they changed, or the rows grew past it.
    pub(super) fn stale(&mut self, grid: &MacGrid) -> bool {
        let (lo, hi) = grid.rows;
        let covered = lo >= hi || (self.rows.0 <= lo && hi <= self.rows.1);
        if self.epoch == grid.solid_epoch && covered {
            return false;
        }
        *self = Self {
            epoch: grid.solid_epoch,
            rows: grid.rows,
        };
        true
    }
}

/// A face's solid neighbour that is not a cell of the grid (velocity 0).
const OUT: u32 = u32::MAX - 1;
/// No solid neighbour on that side.
const NONE: u32 = u32::MAX;

/// The faces touching a solid cell, each with the solid cells on its two
/// sides (`NONE`, `OUT` or the cell), for the face rows of its key: the
/// solid-face passes then visit a few hundred faces instead of the whole
/// grid, and a still scene lists them once.
#[derive(Debug, Default)]
struct SolidFaces {
    key: SolidsKey,
    u: Vec<[u32; 3]>,
    v: Vec<[u32; 3]>,
}

impl MacGrid {
    /// An `nx × ny` grid of cells `h` wide from `origin`, with the box's and
    /// the container's solid cells.
    pub(super) fn new(
        origin: Vec2,
        (nx, ny): (usize, usize),
        h: f32,
        domain: &DomainBox,
        container: Container,
    ) -> Self {
        let cells = nx * ny;
        let mut g = Self {
            origin,
            nx,
            ny,
            h,
            outside: domain
                .edges
                .map(|e| if e == EdgeKind::Wall { SOLID } else { AIR }),
            kind: vec![AIR; cells],
            static_solid: vec![false; cells],
            solid_vel: vec![Vec2::ZERO; cells],
            rows: (0, 0),
            u: vec![0.0; (nx + 1) * ny],
            v: vec![0.0; nx * (ny + 1)],
            u0: vec![0.0; (nx + 1) * ny],
            v0: vec![0.0; nx * (ny + 1)],
            uvalid: vec![0; (nx + 1) * ny],
            vvalid: vec![0; nx * (ny + 1)],
            tmp: Vec::new(),
            tmp_valid: Vec::new(),
            solids: Vec::new(),
            solid_epoch: 0,
            solid_faces: SolidFaces::default(),
            surface_u: Vec::new(),
            surface_v: Vec::new(),
            surface_diag: Vec::new(),
            band: AirBand::default(),
        };
        // Solid cells of the container and of the box (cells past the
        // domain's edge when the grid overhangs it).
        for j in 0..ny {
            for i in 0..nx {
                let c = g.cell_centre(i, j);
                let outside_box = c.x > domain.max.x || c.y > domain.max.y;
                let outside_container = match container {
                    Container::Box => false,
                    Container::Circle { centre, radius } => c.distance(centre) > radius,
                };
                g.static_solid[j * nx + i] = outside_box || outside_container;
            }
        }
        g
    }

    /// Bytes held by the grid's fields.
    pub(super) fn memory_bytes(&self) -> usize {
        (self.u.capacity()
            + self.v.capacity()
            + self.tmp.capacity()
            + self.surface_u.capacity()
            + self.surface_v.capacity()
            + self.surface_diag.capacity())
            * 8
            + (self.u0.capacity() + self.v0.capacity()) * 4
            + self.kind.capacity()
            + self.static_solid.capacity()
            + self.uvalid.capacity()
            + self.vvalid.capacity()
            + self.tmp_valid.capacity()
            + self.solid_vel.capacity() * 8
            + self.solids.capacity()
            + (self.solid_faces.u.capacity() + self.solid_faces.v.capacity()) * 12
            + self.band.memory_bytes()
    }

    /// Classifies the cells from the sorted particles (`start`: each cell's
    /// first particle) and the colliders; returns the fluid cell count.
    pub(super) fn classify(
        &mut self,
        dt: f32,
        colliders: &[Collider],
        start: &[u32],
        margin: usize,
    ) -> usize {
        let (nx, h) = (self.nx, self.h);
        let reach = 0.5 * h;
        let stat = &self.static_solid;
        let origin = self.origin;
        self.kind
            .par_chunks_mut(nx)
            .zip(self.solid_vel.par_chunks_mut(nx))
            .with_min_len(par::task_len(self.ny, ROWS_PER_TASK))
            .enumerate()
            .for_each(|(j, (krow, vrow))| {
                if colliders.is_empty() {
                    // The container and the box only (no per-cell geometry).
                    for (i, k) in krow.iter_mut().enumerate() {
                        let c = j * nx + i;
                        *k = if stat[c] {
                            SOLID
                        } else if start[c + 1] > start[c] {
                            FLUID
                        } else {
                            AIR
                        };
                    }
                    vrow.fill(Vec2::ZERO);
                    return;
                }
                for i in 0..nx {
                    let c = j * nx + i;
                    let x = origin + Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * h;
                    let mut k = if stat[c] { SOLID } else { AIR };
                    let mut vel = Vec2::ZERO;
                    if k != SOLID {
                        for col in colliders {
                            let (lo, hi) = col.swept_aabb();
                            if x.x < lo.x - reach
                                || x.y < lo.y - reach
                                || x.x > hi.x + reach
                                || x.y > hi.y + reach
                            {
                                continue;
                            }
                            let (_, p1) = col.substep_poses();
                            // Cells within half a cell of a wall are solid, so
                            // walls thinner than a cell still block the grid flow.
                            if col.shape.distance_to_point(&p1, x, true) <= reach {
                                k = SOLID;
                                vel = col.velocity_at(x, dt);
                                break;
                            }
                        }
                    }
                    if k != SOLID && start[c + 1] > start[c] {
                        k = FLUID;
                    }
                    krow[i] = k;
                    vrow[i] = vel;
                }
            });
        let fluid = self.kind.iter().filter(|&&k| k == FLUID).count();
        let ny = self.ny;
        let occupied = |r: usize| start[(r + 1) * nx] > start[r * nx];
        self.rows = match (
            (0..ny).find(|&r| occupied(r)),
            (0..ny).rfind(|&r| occupied(r)),
        ) {
            (Some(a), Some(b)) => (a.saturating_sub(margin), (b + 1 + margin).min(ny)),
            _ => (0, 0),
        };
        self.note_solids();
        fluid
    }

    /// Counts a change of the solid cells (classification is where they
    /// change; a caller that sets kinds directly calls this after).
    pub(super) fn note_solids(&mut self) {
        let same = self.solids.len() == self.kind.len()
            && self
                .solids
                .par_iter()
                .zip(self.kind.par_iter())
                .with_min_len(4096)
                .all(|(&s, &k)| s == (k == SOLID));
        if !same {
            self.solids.clear();
            self.solids.extend(self.kind.iter().map(|&k| k == SOLID));
            self.solid_epoch += 1;
        }
    }

    /// `u −= ∂φ` on the faces between two non-solid cells with fluid on one side.
    pub(super) fn subtract_gradient(&mut self, phi: &[f64]) {
        let (mut u, mut v) = (std::mem::take(&mut self.u), std::mem::take(&mut self.v));
        self.gradient_into(phi, &mut u, &mut v, true);
        self.u = u;
        self.v = v;
    }

    /// After a projection, valid faces are solid faces and faces next to fluid.
    pub(super) fn mark_valid_after_projection(&mut self) {
        let (nx, ny, out) = (self.nx, self.ny, self.outside);
        let kind = &self.kind;
        let (ur, vr) = self.face_rows();
        let mark = |valid: &mut [u8], fx: usize, axis: usize, rows| {
            rows_mut(valid, fx, rows).for_each(|(j, row)| {
                let j = j as isize;
                for (i, f) in row.iter_mut().enumerate() {
                    let i = i as isize;
                    let (a, b) = face_cells(kind, nx, ny, out, axis, i, j);
                    *f = (a == SOLID || b == SOLID || a == FLUID || b == FLUID) as u8;
                }
            });
        };
        mark(&mut self.uvalid, nx + 1, 0, ur);
        mark(&mut self.vvalid, nx, 1, vr);
    }

    pub(super) fn cell_centre(&self, i: usize, j: usize) -> Vec2 {
        self.origin + Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * self.h
    }

    /// Face rows `[lo, hi)` of `u` and of `v` that the grid passes cover.
    pub(super) fn face_rows(&self) -> ((usize, usize), (usize, usize)) {
        let (lo, hi) = self.rows;
        ((lo, hi), (lo, if hi > lo { hi + 1 } else { lo }))
    }

    pub(super) fn u_grid(&self) -> Staggered {
        Staggered {
            nx: self.nx + 1,
            ny: self.ny,
            offset: Vec2::new(0.0, 0.5),
        }
    }

    pub(super) fn v_grid(&self) -> Staggered {
        Staggered {
            nx: self.nx,
            ny: self.ny + 1,
            offset: Vec2::new(0.5, 0.0),
        }
    }

    /// Lists the faces touching a solid cell again when the solids changed
    /// or the face rows grew past the lists.
    fn refresh_solid_faces(&mut self) {
        let mut key = self.solid_faces.key;
        if !key.stale(self) {
            return;
        }
        self.solid_faces.key = key;
        let (ur, vr) = self.face_rows();
        let (nx, ny, out, kind) = (self.nx, self.ny, self.outside, &self.kind);
        // The solid cell at (i, j), if it is one.
        let solid = |i: isize, j: isize| -> u32 {
            if kind_at(kind, nx, ny, out, i, j) != SOLID {
                NONE
            } else if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                OUT
            } else {
                (j as usize * nx + i as usize) as u32
            }
        };
        let list = |(lo, hi): (usize, usize), fx: usize, step: (isize, isize)| -> Vec<[u32; 3]> {
            (lo..hi)
                .into_par_iter()
                .flat_map_iter(|j| {
                    (0..fx).filter_map(move |i| {
                        let (i, jj) = (i as isize, j as isize);
                        let (a, b) = (solid(i - step.0, jj - step.1), solid(i, jj));
                        (a != NONE || b != NONE).then(|| [(j * fx + i as usize) as u32, a, b])
                    })
                })
                .collect()
        };
        self.solid_faces.u = list(ur, nx + 1, (1, 0));
        self.solid_faces.v = list(vr, nx, (0, 1));
    }

    /// Faces touching a solid cell take the solid's normal velocity
    /// (free slip, no penetration; moving walls push the fluid).
    pub(super) fn enforce_solids(&mut self) {
        self.refresh_solid_faces();
        let sv = &self.solid_vel;
        let vel = |c: u32| if c == OUT { Vec2::ZERO } else { sv[c as usize] };
        let (ur, vr) = self.face_rows();
        let set = |field: &mut [f64], list: &[[u32; 3]], fx: usize, (lo, hi), axis: usize| {
            for &[f, a, b] in list {
                let j = f as usize / fx;
                if j < lo || j >= hi {
                    continue;
                }
                field[f as usize] = match (a != NONE, b != NONE) {
                    (true, true) => 0.5 * (vel(a)[axis] + vel(b)[axis]) as f64,
                    (true, false) => vel(a)[axis] as f64,
                    _ => vel(b)[axis] as f64,
                };
            }
        };
        let nx = self.nx;
        set(&mut self.u, &self.solid_faces.u, nx + 1, ur, 0);
        set(&mut self.v, &self.solid_faces.v, nx, vr, 1);
    }

    pub(super) fn mark_solid_faces_valid(&mut self) {
        self.refresh_solid_faces();
        let (ur, vr) = self.face_rows();
        let mark = |valid: &mut [u8], list: &[[u32; 3]], fx: usize, (lo, hi)| {
            for &[f, _, _] in list {
                let j = f as usize / fx;
                if j >= lo && j < hi {
                    valid[f as usize] = 1;
                }
            }
        };
        let nx = self.nx;
        mark(&mut self.uvalid, &self.solid_faces.u, nx + 1, ur);
        mark(&mut self.vvalid, &self.solid_faces.v, nx, vr);
    }

    /// Fills faces without a value from their valid neighbours, `layers`
    /// deep ([`super::FlipParams::extrapolation_layers`]), so particles near the
    /// surface interpolate sensible velocities.
    pub(super) fn extrapolate(&mut self, layers: u32) {
        let (nx, ny) = (self.nx, self.ny);
        let (ur, vr) = self.face_rows();
        for _ in 0..layers {
            extrapolate_layer(
                &mut self.u,
                &mut self.uvalid,
                (nx + 1, ny),
                ur,
                &mut self.tmp,
                &mut self.tmp_valid,
            );
            extrapolate_layer(
                &mut self.v,
                &mut self.vvalid,
                (nx, ny + 1),
                vr,
                &mut self.tmp,
                &mut self.tmp_valid,
            );
        }
    }

    /// Implicit diffusion `(1 − νΔt∇²) u = u*` by Jacobi sweeps on faces
    /// next to fluid; a neighbour that is not such a face mirrors the centre
    /// (zero gradient).
    pub(super) fn viscosity(&mut self, dt: f32, nu: f32, iterations: u32) {
        let a = (nu * dt / (self.h * self.h)) as f64;
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside;
        for axis in 0..2 {
            let (fx, fy) = if axis == 0 {
                (nx + 1, ny)
            } else {
                (nx, ny + 1)
            };
            // Which faces diffuse: not solid, and next to a fluid cell.
            let kind = &self.kind;
            let active: Vec<bool> = (0..fx * fy)
                .into_par_iter()
                .with_min_len(1024)
                .map(|f| {
                    let (i, j) = ((f % fx) as isize, (f / fx) as isize);
                    let (a, b) = face_cells(kind, nx, ny, out, axis, i, j);
                    a != SOLID && b != SOLID && (a == FLUID || b == FLUID)
                })
                .collect();
            let field = if axis == 0 { &mut self.u } else { &mut self.v };
            let old = field.clone();
            let mut cur = field.clone();
            let mut next = field.clone();
            for _ in 0..iterations {
                next.par_chunks_mut(fx).enumerate().for_each(|(j, row)| {
                    for (i, o) in row.iter_mut().enumerate() {
                        let f = j * fx + i;
                        if !active[f] {
                            continue;
                        }
                        let (sum, n) = masked_neighbours(&cur, fx, fy, i, j, |g| active[g]);
                        *o = (old[f] + a * sum) / (1.0 + a * n as f64);
                    }
                });
                std::mem::swap(&mut cur, &mut next);
            }
            *field = cur;
        }
    }

    pub(super) fn divergence_into(&self, out: &mut [f64]) {
        let nx = self.nx;
        let (u, v, kind) = (&self.u, &self.v, &self.kind);
        zero_outside(out, nx, self.rows);
        rows_mut(out, nx, self.rows).for_each(|(j, row)| {
            for (i, o) in row.iter_mut().enumerate() {
                let c = j * nx + i;
                *o = if kind[c] == FLUID {
                    let [l, r, d, t] = cell_faces(nx, i, j);
                    (u[r] - u[l]) + (v[t] - v[d])
                } else {
                    0.0
                };
            }
        });
    }

    /// `u -= ∂φ` on faces between two non-solid cells with fluid on one side
    /// (`φ = 0` in air). With `velocity = false` the gradient is written to
    /// the faces instead (the correction's displacement field).
    pub(super) fn gradient_into<T: Real>(
        &self,
        phi: &[f64],
        u: &mut [T],
        v: &mut [T],
        velocity: bool,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        let out = self.outside;
        let kind = &self.kind;
        let ks = |i: isize, j: isize| kind_at(kind, nx, ny, out, i, j);
        let ph = |i: isize, j: isize| -> f64 {
            if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                0.0
            } else {
                phi[j as usize * nx + i as usize]
            }
        };
        let face = |a: u8, b: u8| a != SOLID && b != SOLID && (a == FLUID || b == FLUID);
        let (ur, vr) = self.face_rows();
        if !velocity {
            zero_outside(u, nx + 1, ur);
            zero_outside(v, nx, vr);
        }
        rows_mut(u, nx + 1, ur).for_each(|(j, row)| {
            let j = j as isize;
            for (i, u) in row.iter_mut().enumerate() {
                let i = i as isize;
                let active = face(ks(i - 1, j), ks(i, j));
                let g = if active {
                    (ph(i, j) - ph(i - 1, j))
                        * self.surface_at_u(j as usize * (nx + 1) + i as usize)
                } else {
                    0.0
                };
                if velocity {
                    // x + (−g) is x − g exactly.
                    *u = *u + T::from_f64(-g);
                } else {
                    *u = T::from_f64(g);
                }
            }
        });
        rows_mut(v, nx, vr).for_each(|(j, row)| {
            let j = j as isize;
            for (i, v) in row.iter_mut().enumerate() {
                let i = i as isize;
                let active = face(ks(i, j - 1), ks(i, j));
                let g = if active {
                    (ph(i, j) - ph(i, j - 1)) * self.surface_at_v(j as usize * nx + i as usize)
                } else {
                    0.0
                };
                if velocity {
                    *v = *v + T::from_f64(-g);
                } else {
                    *v = T::from_f64(g);
                }
            }
        });
    }

    #[inline]
    pub(super) fn velocity_at(&self, p: Vec2) -> Vec2 {
        let g = (p - self.origin) / self.h;
        Vec2::new(
            self.u_grid().value::<false, f64>(&self.u, g),
            self.v_grid().value::<false, f64>(&self.v, g),
        )
    }

    /// The grid velocity at `p`, each component taken from `fallback` where
    /// none of its taps holds a value: beyond the extrapolated band (where a
    /// fast particle's RK midpoint or later part lands) the faces hold no
    /// flow, and reading them would stall a splash in the air.
    #[inline]
    pub(super) fn velocity_or(&self, p: Vec2, fallback: Vec2) -> Vec2 {
        let g = (p - self.origin) / self.h;
        let (ug, vg) = (self.u_grid(), self.v_grid());
        Vec2::new(
            ug.lerp_or(&self.u, &self.uvalid, ug.bilinear(g), fallback.x),
            vg.lerp_or(&self.v, &self.vvalid, vg.bilinear(g), fallback.y),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The full scan the solid-face lists replace.
    fn enforce_by_scan(g: &mut MacGrid) {
        let (nx, ny, out) = (g.nx, g.ny, g.outside);
        let (kind, sv) = (&g.kind, &g.solid_vel);
        let solid = |i: isize, j: isize| kind_at(kind, nx, ny, out, i, j) == SOLID;
        let vel = |i: isize, j: isize| {
            if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                Vec2::ZERO
            } else {
                sv[j as usize * nx + i as usize]
            }
        };
        let (ur, vr) = g.face_rows();
        for (field, fx, (lo, hi), (di, dj), axis) in [
            (&mut g.u, nx + 1, ur, (1, 0), 0),
            (&mut g.v, nx, vr, (0, 1), 1),
        ] {
            for j in lo..hi {
                for i in 0..fx {
                    let (ii, jj) = (i as isize, j as isize);
                    let (a, b) = (solid(ii - di, jj - dj), solid(ii, jj));
                    let (va, vb) = (vel(ii - di, jj - dj)[axis], vel(ii, jj)[axis]);
                    let f = &mut field[j * fx + i];
                    if a && b {
                        *f = 0.5 * (va + vb) as f64;
                    } else if a {
                        *f = va as f64;
                    } else if b {
                        *f = vb as f64;
                    }
                }
            }
        }
    }

    #[test]
    fn solid_face_lists_match_a_full_scan_as_solids_and_rows_change() {
        let domain = DomainBox::closed(Vec2::ZERO, Vec2::new(1.0, 0.8));
        let mut g = MacGrid::new(Vec2::ZERO, (20, 16), 0.05, &domain, Container::Box);
        let mut reference = MacGrid::new(Vec2::ZERO, (20, 16), 0.05, &domain, Container::Box);
        // A moving square wall, the rows growing and shrinking.
        for step in 0..12usize {
            let (x0, y0) = (2 + step, 3 + step % 5);
            for j in 0..g.ny {
                for i in 0..g.nx {
                    let c = j * g.nx + i;
                    let wall = (x0..x0 + 4).contains(&i) && (y0..y0 + 3).contains(&j);
                    g.kind[c] = if wall {
                        SOLID
                    } else {
                        [AIR, FLUID][(i + j + step) % 2]
                    };
                    g.solid_vel[c] = Vec2::new(0.1 * step as f32 + i as f32, -(j as f32));
                }
            }
            // Same solids, rows shrinking, growing past the lists, emptying.
            for rows in [(2, 9), (3, 7), (0, 16), (5, 16), (0, 0)] {
                g.rows = rows;
                for (k, u) in g.u.iter_mut().enumerate() {
                    *u = k as f64 * 0.25;
                }
                for (k, v) in g.v.iter_mut().enumerate() {
                    *v = -(k as f64);
                }
                reference.kind.clone_from(&g.kind);
                reference.solid_vel.clone_from(&g.solid_vel);
                reference.rows = g.rows;
                reference.u.clone_from(&g.u);
                reference.v.clone_from(&g.v);
                g.note_solids();
                g.enforce_solids();
                enforce_by_scan(&mut reference);
                assert_eq!(g.u, reference.u, "u at step {step}, rows {rows:?}");
                assert_eq!(g.v, reference.v, "v at step {step}, rows {rows:?}");
            }
        }
    }
}
