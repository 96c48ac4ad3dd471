//! Components for per-object things: the domain, walls, emitters, sinks and
//! initial fluid blocks.

use crate::core::boundary::{Contact, EdgeKind};
use crate::core::error::{ParamError, check_range};
use crate::core::flip::FlipParams;
use crate::core::lbm::LbmParams;
use crate::core::limits::{
    MAX_EMITTER_RATE, MAX_ITERATIONS, MAX_LENGTH, MAX_SPEED, MIN_LENGTH, check_count, check_length,
};
use crate::core::sph::SphParams;
use bevy::prelude::*;
use bevy::reflect::impl_reflect_opaque;
use parry2d::shape::SharedShape;
use serde::{Deserialize, Serialize};

// The core's parameter types stay free of Bevy; they are reflected here as
// whole values (inspectors and scene tools see them, serialised through serde).
impl_reflect_opaque!((in bevy_fluid::core::sph) SphParams(Clone, Debug, PartialEq, Serialize, Deserialize));
impl_reflect_opaque!((in bevy_fluid::core::flip) FlipParams(Clone, Debug, PartialEq, Serialize, Deserialize));
impl_reflect_opaque!((in bevy_fluid::core::lbm) LbmParams(Clone, Debug, PartialEq, Serialize, Deserialize));
impl_reflect_opaque!((in bevy_fluid::core::boundary) EdgeKind(Clone, Debug, PartialEq, Serialize, Deserialize));

/// Which solver a domain runs, with its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Reflect)]
pub enum SolverKind {
    /// Smoothed particle hydrodynamics.
    Sph(SphParams),
    /// D2Q9 lattice Boltzmann (Navier–Stokes or shallow water); the lattice's
    /// lower-left corner sits at the domain's `min`.
    Lbm(LbmParams),
    /// FLIP/PIC/APIC particles on a staggered grid spanning the domain.
    Flip(FlipParams),
}

impl Default for SolverKind {
    fn default() -> Self {
        Self::Sph(SphParams::default())
    }
}

/// The box the fluid lives in and the solver it runs. One domain per world.
#[derive(Component, Debug, Clone, Reflect)]
#[reflect(Component)]
pub struct FluidDomain {
    /// Lower-left corner (m, world space).
    pub min: Vec2,
    /// Upper-right corner (m).
    pub max: Vec2,
    /// Left, right, bottom, top edge behaviour.
    pub edges: [EdgeKind; 4],
    /// Restitution of the domain's own walls.
    pub restitution: f32,
    /// Friction of the domain's own walls.
    pub friction: f32,
    /// Damped relaxation substeps applied after initial blocks are filled.
    pub initial_relaxation: u32,
    /// Solver and parameters.
    pub solver: SolverKind,
}

impl FluidDomain {
    /// A closed SPH box.
    pub fn sph(min: Vec2, max: Vec2, params: SphParams) -> Self {
        Self {
            min,
            max,
            edges: [EdgeKind::Wall; 4],
            restitution: 0.0,
            friction: 0.0,
            initial_relaxation: 0,
            solver: SolverKind::Sph(params),
        }
    }

    /// An LBM lattice with its lower-left corner at `origin`; the domain's box
    /// is the lattice's extent.
    pub fn lbm(origin: Vec2, params: LbmParams) -> Self {
        let size = Vec2::new(params.width as f32, params.height as f32) * params.spacing;
        Self {
            min: origin,
            max: origin + size,
            edges: [EdgeKind::Wall; 4],
            restitution: 0.0,
            friction: 0.0,
            initial_relaxation: 0,
            solver: SolverKind::Lbm(params),
        }
    }

    /// A closed FLIP box (the grid spans it; `params.container` may put a round
    /// container inside).
    pub fn flip(min: Vec2, max: Vec2, params: FlipParams) -> Self {
        Self {
            solver: SolverKind::Flip(params),
            ..Self::sph(min, max, Default::default())
        }
    }

    /// FLIP parameters, when the domain runs FLIP.
    pub fn flip_params(&self) -> Option<&FlipParams> {
        match &self.solver {
            SolverKind::Flip(p) => Some(p),
            _ => None,
        }
    }

    /// Mutable FLIP parameters.
    pub fn flip_params_mut(&mut self) -> Option<&mut FlipParams> {
        match &mut self.solver {
            SolverKind::Flip(p) => Some(p),
            _ => None,
        }
    }

    /// LBM parameters, when the domain runs LBM.
    pub fn lbm_params(&self) -> Option<&LbmParams> {
        match &self.solver {
            SolverKind::Lbm(p) => Some(p),
            _ => None,
        }
    }

    /// Mutable LBM parameters.
    pub fn lbm_params_mut(&mut self) -> Option<&mut LbmParams> {
        match &mut self.solver {
            SolverKind::Lbm(p) => Some(p),
            _ => None,
        }
    }

    /// Sets the edge kinds (left, right, bottom, top).
    pub fn with_edges(mut self, edges: [EdgeKind; 4]) -> Self {
        self.edges = edges;
        self
    }

    /// SPH parameters, when the domain runs SPH.
    pub fn sph_params(&self) -> Option<&SphParams> {
        match &self.solver {
            SolverKind::Sph(p) => Some(p),
            _ => None,
        }
    }

    /// Mutable SPH parameters.
    pub fn sph_params_mut(&mut self) -> Option<&mut SphParams> {
        match &mut self.solver {
            SolverKind::Sph(p) => Some(p),
            _ => None,
        }
    }

    /// The solver-side boundaries of this box (no colliders yet).
    pub fn boundaries(&self) -> crate::core::boundary::Boundaries {
        let mut b = crate::core::boundary::Boundaries::new(crate::core::boundary::DomainBox {
            min: self.min,
            max: self.max,
            edges: self.edges,
        });
        b.domain_contact = self.contact();
        b
    }

    /// The domain's own contact parameters.
    pub fn contact(&self) -> Contact {
        Contact {
            restitution: self.restitution,
            friction: self.friction,
        }
    }

    /// Validates sizes and contact parameters (solver parameters are checked by the solver).
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::core::error::check_finite_vec("min", self.min)?;
        // An LBM domain's box follows from its lattice: the lattice is the field at fault.
        if let SolverKind::Lbm(p) = &self.solver {
            return p.validate().map_err(|e| e.within("solver"));
        }
        crate::core::error::check_finite_vec("max", self.max)?;
        let size = self.max - self.min;
        if !(size.x > 0.0 && size.y > 0.0 && size.max_element() <= MAX_LENGTH) {
            return Err(ParamError::new(
                "max",
                self.max,
                format!(
                    "greater than min {} on both axes (a non-empty box), at most {MAX_LENGTH} m across",
                    self.min
                ),
            ));
        }
        check_range("restitution", self.restitution, 0.0, 1.0)?;
        check_range("friction", self.friction, 0.0, 1.0)?;
        check_count(
            "initial_relaxation",
            self.initial_relaxation,
            0,
            MAX_ITERATIONS,
        )?;
        match &self.solver {
            SolverKind::Sph(p) => p.validate().map_err(|e| e.within("solver")),
            SolverKind::Lbm(_) => Ok(()),
            SolverKind::Flip(p) => {
                p.validate().map_err(|e| e.within("solver"))?;
                // The grid the solver would build (checked here, not only in the log).
                crate::core::flip::FlipSolver::grid_for(p, size)
                    .map(|_| ())
                    .map_err(|e| e.within("solver"))
            }
        }
    }

    /// Particle spacing of a particle solver (m).
    pub fn particle_spacing(&self) -> Option<f32> {
        match &self.solver {
            SolverKind::Sph(p) => Some(p.particle_spacing),
            SolverKind::Flip(p) => Some(p.cell_size / (p.seeds_per_axis().max(1) as f32)),
            SolverKind::Lbm(_) => None,
        }
    }
}

/// A wall's shape, in the wall's local frame (m).
#[derive(Debug, Clone, PartialEq, Reflect, Serialize, Deserialize)]
pub enum WallShape {
    /// A box.
    Cuboid {
        /// Half width and half height.
        half_extents: Vec2,
    },
    /// A disc.
    Ball {
        /// Radius.
        radius: f32,
    },
    /// A capsule along the local x axis.
    Capsule {
        /// Half length of the core segment.
        half_length: f32,
        /// Radius.
        radius: f32,
    },
    /// A convex polygon (its convex hull is used).
    Polygon {
        /// Vertices.
        points: Vec<Vec2>,
    },
}

impl WallShape {
    /// Builds the parry2d shape, rejecting degenerate sizes.
    pub fn to_shared(&self) -> Result<SharedShape, ParamError> {
        match self {
            WallShape::Cuboid { half_extents: h } => {
                check_length("half_extents.x", h.x)?;
                check_length("half_extents.y", h.y)?;
                Ok(SharedShape::cuboid(h.x, h.y))
            }
            WallShape::Ball { radius } => {
                check_length("radius", *radius)?;
                Ok(SharedShape::ball(*radius))
            }
            WallShape::Capsule {
                half_length,
                radius,
            } => {
                check_range("half_length", *half_length, 0.0, MAX_LENGTH)?;
                check_length("radius", *radius)?;
                Ok(SharedShape::capsule_x(*half_length, *radius))
            }
            WallShape::Polygon { points } => polygon(points),
        }
    }

    /// Points of the outline in local space (for drawing).
    pub fn outline(&self) -> Vec<Vec2> {
        let circle = |c: Vec2, r: f32, a0: f32, a1: f32, out: &mut Vec<Vec2>| {
            for k in 0..=16 {
                let a = a0 + (a1 - a0) * k as f32 / 16.0;
                out.push(c + Vec2::from_angle(a) * r);
            }
        };
        match self {
            WallShape::Cuboid { half_extents: h } => vec![
                Vec2::new(-h.x, -h.y),
                Vec2::new(h.x, -h.y),
                Vec2::new(h.x, h.y),
                Vec2::new(-h.x, h.y),
            ],
            WallShape::Ball { radius } => {
                let mut v = Vec::new();
                circle(Vec2::ZERO, *radius, 0.0, std::f32::consts::TAU, &mut v);
                v.pop();
                v
            }
            WallShape::Capsule {
                half_length,
                radius,
            } => {
                use std::f32::consts::{FRAC_PI_2, PI};
                let mut v = Vec::new();
                circle(
                    Vec2::new(*half_length, 0.0),
                    *radius,
                    -FRAC_PI_2,
                    FRAC_PI_2,
                    &mut v,
                );
                circle(
                    Vec2::new(-*half_length, 0.0),
                    *radius,
                    FRAC_PI_2,
                    PI + FRAC_PI_2,
                    &mut v,
                );
                v
            }
            WallShape::Polygon { points } => match SharedShape::convex_hull(points) {
                Some(s) => s
                    .as_convex_polygon()
                    .map(|p| p.points().to_vec())
                    .unwrap_or_default(),
                None => Vec::new(),
            },
        }
    }
}

/// A solid wall: a shape placed by the entity's `Transform` (translation and
/// rotation about z). Moving the transform moves the wall; the fluid sees its
/// velocity and is pushed, never tunnelled through.
#[derive(Component, Debug, Clone, Reflect)]
#[reflect(Component)]
#[require(Transform)]
pub struct FluidWall {
    /// Shape.
    pub shape: WallShape,
    /// Normal restitution in [0, 1].
    pub restitution: f32,
    /// Tangential friction in [0, 1].
    pub friction: f32,
    /// Whether the pointer may drag it (with the `render` feature).
    pub draggable: bool,
}

impl FluidWall {
    /// A box wall with half extents `half`.
    pub fn cuboid(half: Vec2) -> Self {
        Self::new(WallShape::Cuboid { half_extents: half })
    }

    /// A round wall (an LBM obstacle, a ball) of radius `radius`.
    pub fn ball(radius: f32) -> Self {
        Self::new(WallShape::Ball { radius })
    }

    /// A wall of any shape.
    pub fn new(shape: WallShape) -> Self {
        Self {
            shape,
            restitution: 0.0,
            friction: 0.0,
            draggable: true,
        }
    }

    /// Validates the shape and the contact parameters.
    pub fn validate(&self) -> Result<SharedShape, ParamError> {
        check_range("restitution", self.restitution, 0.0, 1.0)?;
        check_range("friction", self.friction, 0.0, 1.0)?;
        self.shape.to_shared().map_err(|e| e.within("shape"))
    }
}

/// Emits particles at the entity's position, along `direction` rotated by the
/// entity's rotation.
#[derive(Component, Debug, Clone, Reflect)]
#[reflect(Component)]
#[require(Transform, EmitterCounter)]
pub struct FluidEmitter {
    /// Direction in the emitter's local frame.
    pub direction: Vec2,
    /// Exit speed (m/s).
    pub speed: f32,
    /// Particles per second.
    pub rate: f32,
    /// Nozzle width (m); 0 = one particle spacing.
    pub width: f32,
    /// Pause while the domain holds at least this many particles.
    pub max_particles: Option<u32>,
}

impl FluidEmitter {
    /// An emitter of `rate` particles per second at `speed` along `direction`.
    pub fn new(direction: Vec2, speed: f32, rate: f32) -> Self {
        Self {
            direction,
            speed,
            rate,
            width: 0.0,
            max_particles: None,
        }
    }

    /// Validates the fields.
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::core::error::check_finite_vec("direction", self.direction)?;
        if self.direction.length_squared() < 1e-12 {
            return Err(ParamError::new(
                "direction",
                self.direction,
                "a non-zero vector",
            ));
        }
        check_range("speed", self.speed, 0.0, MAX_SPEED)?;
        check_range("rate", self.rate, 0.0, MAX_EMITTER_RATE)?;
        check_range("width", self.width, 0.0, MAX_LENGTH)
    }
}

/// How many particles an emitter has produced (kept by the solver plugin).
#[derive(Component, Debug, Clone, Default, Reflect)]
#[reflect(Component)]
pub struct EmitterCounter {
    /// Particles emitted so far.
    pub emitted: u64,
    #[reflect(ignore)]
    pub(crate) state: crate::core::emitter::EmitterState,
}

/// A region that removes the particles that enter it.
#[derive(Component, Debug, Clone, Reflect)]
#[reflect(Component)]
#[require(Transform)]
pub struct FluidSink {
    /// Region shape.
    pub shape: WallShape,
}

/// A rectangle filled with fluid when the domain starts (consumed then).
#[derive(Component, Debug, Clone, Reflect)]
#[reflect(Component)]
pub struct FluidBlock {
    /// Lower-left corner (m).
    pub min: Vec2,
    /// Upper-right corner (m).
    pub max: Vec2,
    /// Initial velocity (m/s).
    pub velocity: Vec2,
}

impl FluidBlock {
    /// Finite corners and a finite speed of at most [`MAX_SPEED`].
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::core::error::check_finite_vec("min", self.min)?;
        crate::core::error::check_finite_vec("max", self.max)?;
        crate::core::limits::check_magnitude("velocity", self.velocity, MAX_SPEED, "m/s")
    }

    /// The block clipped to the domain box `[min, max]` (blocks fill only
    /// inside it) and the particles it holds at `spacing`.
    pub fn clipped(&self, min: Vec2, max: Vec2, spacing: f32) -> (Vec2, Vec2, f64) {
        let (lo, hi) = (self.min.max(min), self.max.min(max));
        let size = (hi - lo).max(Vec2::ZERO);
        let s = spacing as f64;
        (
            lo,
            hi,
            (size.x as f64 / s).floor() * (size.y as f64 / s).floor(),
        )
    }
}

/// Most vertices of a polygon shape.
pub const MAX_POLYGON_POINTS: usize = 1024;

/// The convex hull of `points`, after the checks that keep parry2d's hull
/// builder from panicking: 3 to [`MAX_POLYGON_POINTS`] finite points spanning
/// at least [`MIN_LENGTH`] and not all on one line.
fn polygon(points: &[Vec2]) -> Result<SharedShape, ParamError> {
    let bad = || {
        Err(ParamError::new(
            "points",
            format!("{} points", points.len()),
            format!(
                "3 to {MAX_POLYGON_POINTS} finite points spanning at least {MIN_LENGTH} m, not all on one line"
            ),
        ))
    };
    if points.len() < 3 || points.len() > MAX_POLYGON_POINTS {
        return bad();
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p.is_finite() || p.abs().max_element() > MAX_LENGTH)
    {
        return Err(ParamError::new(
            format!("points[{i}]"),
            points[i],
            format!("finite components within ±{MAX_LENGTH} m"),
        ));
    }
    // Farthest point from the first, then the largest distance off that line.
    let p0 = points[0];
    let p1 = points
        .iter()
        .copied()
        .max_by(|a, b| a.distance_squared(p0).total_cmp(&b.distance_squared(p0)))
        .unwrap_or(p0);
    let span = p0.distance(p1);
    if span < MIN_LENGTH {
        return bad();
    }
    let axis = (p1 - p0) / span;
    let off = points
        .iter()
        .map(|p| axis.perp_dot(*p - p0).abs())
        .fold(0.0f32, f32::max);
    if off < MIN_LENGTH.max(1e-6 * span) {
        return bad();
    }
    // The checks above are what parry2d needs; the guard keeps a panic out
    // of the caller should a point set still trip it.
    let hull = std::panic::catch_unwind(|| SharedShape::convex_hull(points))
        .ok()
        .flatten();
    hull.map_or_else(bad, Ok)
}
