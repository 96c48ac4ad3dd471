//! Boundaries: the domain box, parry2d colliders (static or moving) and sinks.
//!
//! Walls are resolved by continuous collision detection *in the wall's frame*:
//! a particle's motion over a substep, from its start position relative to the
//! wall's start pose to its end position relative to the wall's end pose, is a
//! segment in the wall's local space. If that segment enters the shape, the
//! particle stops at the first contact. A fast wall therefore sweeps particles
//! ahead of it instead of jumping over them, and thin walls cannot be tunnelled.

use crate::core::kernel::WallVolume;
use glam::Vec2;
use parry2d::math::Pose;
use parry2d::query::Ray;
use parry2d::shape::SharedShape;

/// How an edge of the domain box behaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum EdgeKind {
    /// A solid, static wall.
    #[default]
    Wall,
    /// Particles that cross it leave the simulation.
    Open,
}

/// The axis-aligned box the fluid lives in. The neighbour grid spans it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DomainBox {
    /// Lower-left corner (m).
    pub min: Vec2,
    /// Upper-right corner (m).
    pub max: Vec2,
    /// Left, right, bottom, top.
    pub edges: [EdgeKind; 4],
}

impl DomainBox {
    /// A closed box.
    pub fn closed(min: Vec2, max: Vec2) -> Self {
        Self {
            min,
            max,
            edges: [EdgeKind::Wall; 4],
        }
    }

    /// `true` when `p` has left through an open edge.
    #[inline]
    pub fn escaped(&self, p: Vec2) -> bool {
        let [l, r, b, t] = self.edges;
        (l == EdgeKind::Open && p.x < self.min.x)
            || (r == EdgeKind::Open && p.x > self.max.x)
            || (b == EdgeKind::Open && p.y < self.min.y)
            || (t == EdgeKind::Open && p.y > self.max.y)
    }
}

/// Contact response parameters of a wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Fraction of the normal approach speed reflected, in [0, 1].
    pub restitution: f32,
    /// Fraction of the tangential slip speed removed per contact, in [0, 1].
    pub friction: f32,
}

impl Default for Contact {
    fn default() -> Self {
        Self {
            restitution: 0.0,
            friction: 0.0,
        }
    }
}

/// A solid parry2d shape. `prev` is its pose at the start of the current
/// update and `pose` at its end; substeps interpolate between them.
#[derive(Clone)]
pub struct Collider {
    /// The shape in local coordinates.
    pub shape: SharedShape,
    /// Pose at the start of the update.
    pub prev: Pose,
    /// Pose at the end of the update.
    pub pose: Pose,
    /// Contact response.
    pub contact: Contact,
    // Substep poses and their swept world AABB (min, max).
    p0: Pose,
    p1: Pose,
    aabb: (Vec2, Vec2),
}

impl std::fmt::Debug for Collider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Collider")
            .field("shape", &self.shape.shape_type())
            .field("pose", &self.pose)
            .finish()
    }
}

impl Collider {
    /// A collider at rest at `pose`.
    pub fn new(shape: SharedShape, pose: Pose, contact: Contact) -> Self {
        let mut c = Self {
            shape,
            prev: pose,
            pose,
            contact,
            p0: pose,
            p1: pose,
            aabb: (Vec2::ZERO, Vec2::ZERO),
        };
        c.set_substep(0.0, 1.0);
        c
    }

    /// Moves the collider to `pose` for the next update (start = old end).
    pub fn move_to(&mut self, pose: Pose) {
        self.prev = self.pose;
        self.pose = pose;
    }

    fn set_substep(&mut self, s0: f32, s1: f32) {
        self.p0 = self.prev.lerp(&self.pose, s0);
        self.p1 = self.prev.lerp(&self.pose, s1);
        let a = self.shape.compute_aabb(&self.p0);
        let b = self.shape.compute_aabb(&self.p1);
        self.aabb = (a.mins.min(b.mins), a.maxs.max(b.maxs));
    }

    /// Poses at the start and end of the current substep.
    pub fn substep_poses(&self) -> (Pose, Pose) {
        (self.p0, self.p1)
    }

    /// World AABB (min, max) swept over the current substep.
    pub fn swept_aabb(&self) -> (Vec2, Vec2) {
        self.aabb
    }

    /// Velocity over the current substep (length `dt`) of the collider's
    /// material point now at `x`.
    #[inline]
    pub fn velocity_at(&self, x: Vec2, dt: f32) -> Vec2 {
        let local = self.p1.inverse_transform_point(x);
        (x - self.p0.transform_point(local)) / dt
    }

    /// `true` when `p` lies strictly inside the shape at its end pose.
    pub fn contains(&self, p: Vec2) -> bool {
        self.shape.contains_point(&self.pose, p)
    }
}

/// A region that removes the particles entering it.
#[derive(Clone)]
pub struct Sink {
    /// Region shape.
    pub shape: SharedShape,
    /// Its pose.
    pub pose: Pose,
}

/// Everything solid or absorbing that the fluid sees.
#[derive(Clone)]
pub struct Boundaries {
    /// The domain box.
    pub domain: DomainBox,
    /// Walls.
    pub colliders: Vec<Collider>,
    /// Sinks.
    pub sinks: Vec<Sink>,
    /// Contact response of the domain's own walls.
    pub domain_contact: Contact,
    /// Gap kept between a resolved particle and a surface (m).
    pub skin: f32,
    /// Length of the current substep (s), for wall velocities.
    sub_dt: f32,
}

impl Boundaries {
    /// Boundaries of a domain with nothing in it.
    pub fn new(domain: DomainBox) -> Self {
        Self {
            domain,
            colliders: Vec::new(),
            sinks: Vec::new(),
            domain_contact: Contact::default(),
            skin: 1e-5,
            sub_dt: 0.0,
        }
    }

    /// Sets the colliders' poses for the substep covering fractions `s0..s1`
    /// of the current update.
    pub fn set_substep(&mut self, s0: f32, s1: f32, dt: f32) {
        self.sub_dt = dt;
        for c in &mut self.colliders {
            c.set_substep(s0, s1);
        }
    }

    /// Fastest point speed of any collider over an update of length `dt`
    /// (translation plus rotation times the shape's bounding radius).
    pub fn max_wall_speed(&self, dt: f32) -> f32 {
        self.colliders
            .iter()
            .map(|c| {
                let lin = (c.pose.translation - c.prev.translation).length();
                let ang = c.prev.rotation.angle_between(&c.pose.rotation).abs();
                let r = c.shape.compute_local_bounding_sphere().radius;
                (lin + ang * r) / dt
            })
            .fold(0.0, f32::max)
    }

    /// `true` when anything solid exists (otherwise the walls stage is skipped).
    pub fn has_walls(&self) -> bool {
        !self.colliders.is_empty() || self.domain.edges.contains(&EdgeKind::Wall)
    }

    /// `true` when the particle should be removed (open edge or sink).
    #[inline]
    pub fn is_dead(&self, p: Vec2) -> bool {
        self.domain.escaped(p)
            || self
                .sinks
                .iter()
                .any(|s| s.shape.contains_point(&s.pose, p))
    }

    /// Number of colliders containing `p` at their end pose.
    pub fn inside_count(&self, p: Vec2) -> usize {
        self.colliders.iter().filter(|c| c.contains(p)).count()
    }

    /// Resolves one particle's substep motion `x0 → x` (velocity `v`, substep
    /// `dt`) against all walls. Returns the corrected position and velocity.
    #[inline]
    pub fn resolve(&self, x0: Vec2, x: Vec2, v: Vec2, dt: f32) -> (Vec2, Vec2) {
        // Without colliders only the box remains (the common fluid-in-a-tank
        // case, inlined into the particle loops).
        if self.colliders.is_empty() {
            return self.clamp_domain(x, v);
        }
        self.resolve_colliders(x0, x, v, dt)
    }

    #[inline(never)]
    fn resolve_colliders(&self, x0: Vec2, mut x: Vec2, mut v: Vec2, dt: f32) -> (Vec2, Vec2) {
        let lo = x0.min(x);
        let hi = x0.max(x);
        for c in &self.colliders {
            let (amin, amax) = c.aabb;
            if hi.x < amin.x || hi.y < amin.y || lo.x > amax.x || lo.y > amax.y {
                continue;
            }
            // A path leaving the box can pass under a wall that stands on the
            // box's edge; the box then puts it back on the far side. The path
            // to where the box puts it is swept too.
            let hit = self.sweep(c, x0, x).or_else(|| {
                let (xc, _) = self.clamp_domain(x, v);
                if xc != x { self.sweep(c, x0, xc) } else { None }
            });
            if let Some((nx, n)) = hit {
                // Wall velocity at the contact point over this substep.
                let local = c.p1.inverse_transform_point(nx);
                let vw = (nx - c.p0.transform_point(local)) / dt;
                v = respond(v, vw, n, c.contact);
                x = nx;
            }
        }
        // A particle squeezed between walls (or a wall and the box) may be pushed
        // back into one: alternate projections, which converge into the wedge.
        for _ in 0..4 {
            let (cx, cv) = self.clamp_domain(x, v);
            x = cx;
            v = cv;
            let mut moved = false;
            for c in &self.colliders {
                let (amin, amax) = c.aabb;
                if x.x < amin.x || x.y < amin.y || x.x > amax.x || x.y > amax.y {
                    continue;
                }
                if c.shape.contains_point(&c.p1, x) {
                    let pr = c.shape.project_point(&c.p1, x, true);
                    let n = (pr.point - x).normalize_or_zero();
                    x = pr.point + n * self.skin;
                    let local = c.p1.inverse_transform_point(x);
                    let vw = (x - c.p0.transform_point(local)) / dt;
                    v = respond(v, vw, n, c.contact);
                    moved = true;
                }
            }
            if !moved {
                return (x, v);
            }
        }
        // Still wedged (a wall overlapping the box edge): fall back to where the
        // particle started, carried along by the wall it is in.
        if let Some(c) = self
            .colliders
            .iter()
            .find(|c| c.shape.contains_point(&c.p1, x))
        {
            let local = c.p0.inverse_transform_point(x0);
            let back = c.p1.transform_point(local);
            if !c.shape.contains_point(&c.p1, back) {
                return (back, (back - x0) / dt);
            }
            return (x0, Vec2::ZERO);
        }
        (x, v)
    }

    /// Continuous collision of `x0 → x` with `c` in its local frame; returns the
    /// resolved world position and outward normal when the path enters the shape.
    #[inline]
    fn sweep(&self, c: &Collider, x0: Vec2, x: Vec2) -> Option<(Vec2, Vec2)> {
        let l0 = c.p0.inverse_transform_point(x0);
        let l1 = c.p1.inverse_transform_point(x);
        let shape = c.shape.as_ref();
        if shape.contains_local_point(l0) {
            // Started inside (a wall spawned on fluid, or squeezed): leave by the nearest face.
            if !shape.contains_local_point(l1) {
                return None;
            }
            let pr = shape.project_local_point(l1, true);
            let n = (pr.point - l1).normalize_or_zero();
            let out = pr.point + n * self.skin;
            return Some((c.p1.transform_point(out), c.p1.rotation.transform_vector(n)));
        }
        let d = l1 - l0;
        let len = d.length();
        if len <= 1e-12 {
            return None;
        }
        let ray = Ray::new(l0, d / len);
        let hit = shape.cast_local_ray_and_get_normal(&ray, len, true)?;
        let n = hit.normal.normalize_or_zero();
        let out = l0 + ray.dir * hit.time_of_impact + n * self.skin;
        Some((c.p1.transform_point(out), c.p1.rotation.transform_vector(n)))
    }

    /// Keeps `x` inside the domain's wall edges.
    #[inline(always)]
    fn clamp_domain(&self, mut x: Vec2, mut v: Vec2) -> (Vec2, Vec2) {
        let d = &self.domain;
        let s = self.skin;
        let e = self.domain_contact;
        let walls = [
            (d.edges[0], x.x < d.min.x + s, Vec2::X),
            (d.edges[1], x.x > d.max.x - s, Vec2::NEG_X),
            (d.edges[2], x.y < d.min.y + s, Vec2::Y),
            (d.edges[3], x.y > d.max.y - s, Vec2::NEG_Y),
        ];
        for (kind, out, n) in walls {
            if kind == EdgeKind::Wall && out {
                v = respond(v, Vec2::ZERO, n, e);
            }
        }
        if d.edges[0] == EdgeKind::Wall {
            x.x = x.x.max(d.min.x + s);
        }
        if d.edges[1] == EdgeKind::Wall {
            x.x = x.x.min(d.max.x - s);
        }
        if d.edges[2] == EdgeKind::Wall {
            x.y = x.y.max(d.min.y + s);
        }
        if d.edges[3] == EdgeKind::Wall {
            x.y = x.y.min(d.max.y - s);
        }
        (x, v)
    }

    /// Calls `f(distance, normal)` for every wall surface within `h` of `p`
    /// (domain edges and colliders; `normal` points from the wall to `p`).
    #[inline]
    pub fn for_each_wall(&self, p: Vec2, h: f32, mut f: impl FnMut(f32, Vec2)) {
        self.for_each_moving_wall(p, h, |d, n, _| f(d, n));
    }

    /// Like [`Self::for_each_wall`], with the wall surface's velocity over the substep.
    #[inline]
    pub fn for_each_moving_wall(&self, p: Vec2, h: f32, mut f: impl FnMut(f32, Vec2, Vec2)) {
        let d = &self.domain;
        if d.edges[0] == EdgeKind::Wall && p.x - d.min.x < h {
            f(p.x - d.min.x, Vec2::X, Vec2::ZERO);
        }
        if d.edges[1] == EdgeKind::Wall && d.max.x - p.x < h {
            f(d.max.x - p.x, Vec2::NEG_X, Vec2::ZERO);
        }
        if d.edges[2] == EdgeKind::Wall && p.y - d.min.y < h {
            f(p.y - d.min.y, Vec2::Y, Vec2::ZERO);
        }
        if d.edges[3] == EdgeKind::Wall && d.max.y - p.y < h {
            f(d.max.y - p.y, Vec2::NEG_Y, Vec2::ZERO);
        }
        for c in &self.colliders {
            let (amin, amax) = c.aabb;
            if p.x < amin.x - h || p.y < amin.y - h || p.x > amax.x + h || p.y > amax.y + h {
                continue;
            }
            let pr = c.shape.project_point(&c.p1, p, true);
            let off = p - pr.point;
            let dist = off.length();
            if dist < h && !pr.is_inside && dist > 0.0 {
                let vw = if self.sub_dt > 0.0 {
                    let local = c.p1.inverse_transform_point(pr.point);
                    (pr.point - c.p0.transform_point(local)) / self.sub_dt
                } else {
                    Vec2::ZERO
                };
                f(dist, off / dist, vw);
            }
        }
    }

    /// Boundary volume and its gradient at `p` for the incompressible solver.
    /// Two walls meeting at a box corner overlap in the quarter-plane behind
    /// both; that part is counted once (`V₁ + V₂ − V₁V₂`, exact for a separable kernel).
    #[inline]
    /// The third value, `Σ ∇V_w · v_w`, is the rate at which moving walls
    /// sweep volume over the particle (their velocity enters the density change).
    ///
    /// The fourth value is `M·g`, with `M = Σ_b V_b ∇W_ib ⊗ (x_b − x_i)`: ghost
    /// pressures extrapolated hydrostatically (`p_b = p_i + ρ₀ g·(x_b − x_i)`, Band et
    /// al. 2018) add `−(ρ₀/ρ_i)² M g` to the particle's acceleration, the support a
    /// wall-side particle would otherwise lack (without it, fluid slides down walls).
    pub fn wall_volume(
        &self,
        p: Vec2,
        table: &WallVolume,
        h: f32,
        g: Vec2,
    ) -> (f32, Vec2, f32, Vec2) {
        let mut vol = 0.0;
        let mut grad = Vec2::ZERO;
        let mut flux = 0.0;
        let mut mg = Vec2::ZERO;
        self.for_each_moving_wall(p, h, |dist, n, vw| {
            let (v, dv) = table.at(dist);
            let (mnn, mtt) = table.moments(dist);
            let gn = g.dot(n);
            mg += n * (mnn * gn) + (g - n * gn) * mtt;
            // Union with what is already there: V ← V + v − V v.
            grad = grad * (1.0 - v) + n * dv * (1.0 - vol);
            flux += (n * dv).dot(vw);
            vol += v - vol * v;
        });
        (vol, grad, flux, mg)
    }
}

/// Reflects the normal part of the velocity relative to the wall and applies friction.
#[inline]
fn respond(v: Vec2, vw: Vec2, n: Vec2, c: Contact) -> Vec2 {
    let rel = v - vw;
    let vn = rel.dot(n);
    if vn >= 0.0 {
        return v;
    }
    let vt = rel - n * vn;
    vw + vt * (1.0 - c.friction) - n * (vn * c.restitution)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_at(x: f32, thickness: f32) -> Collider {
        Collider::new(
            SharedShape::cuboid(thickness * 0.5, 1.0),
            Pose::from_translation(Vec2::new(x, 0.0)),
            Contact::default(),
        )
    }

    #[test]
    fn fast_particle_does_not_tunnel_thin_wall() {
        let mut b = Boundaries::new(DomainBox::closed(Vec2::splat(-10.0), Vec2::splat(10.0)));
        b.colliders.push(wall_at(0.0, 0.001));
        b.set_substep(0.0, 1.0, 0.1);
        let (x, v) = b.resolve(
            Vec2::new(-1.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(200.0, 0.0),
            0.01,
        );
        assert!(x.x < 0.0, "tunnelled to {x}");
        assert!(v.x <= 0.0);
    }

    #[test]
    fn path_under_a_wall_standing_on_the_floor_is_stopped() {
        // The wall stands on the box's floor; the path dips below the floor,
        // under the wall, and the floor would put the particle back beyond it.
        let mut b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::splat(1.0)));
        b.colliders.push(Collider::new(
            SharedShape::cuboid(1e-4, 0.3),
            Pose::from_translation(Vec2::new(0.5, 0.3)),
            Contact::default(),
        ));
        b.set_substep(0.0, 1.0, 0.01);
        let (x, _) = b.resolve(
            Vec2::new(0.49, 1e-5),
            Vec2::new(0.51, -1e-3),
            Vec2::new(2.0, -0.1),
            0.01,
        );
        assert!(x.x < 0.5, "tunnelled to {x}");
        assert!(x.y >= 0.0);
    }

    #[test]
    fn moving_wall_sweeps_resting_particle() {
        let mut b = Boundaries::new(DomainBox::closed(Vec2::splat(-10.0), Vec2::splat(10.0)));
        let mut c = wall_at(-1.0, 0.01);
        c.move_to(Pose::from_translation(Vec2::new(1.0, 0.0)));
        b.colliders.push(c);
        b.set_substep(0.0, 1.0, 0.1);
        let p = Vec2::new(0.0, 0.0);
        let (x, v) = b.resolve(p, p, Vec2::ZERO, 0.1);
        assert!(x.x > 1.0, "particle left behind at {x}");
        assert!((v.x - 20.0).abs() < 1e-3, "takes the wall's speed: {v}");
        assert_eq!(b.inside_count(x), 0);
    }
}
