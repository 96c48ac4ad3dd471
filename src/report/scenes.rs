//! The flowing scenes the report times, built at any element count: the same
//! physical set-up at every size, only the resolution changes.
//!
//! | method | scene | elements |
//! |---|---|---|
//! | SPH | dam break: a 2 m × 1 m block released in a closed 4 m × 2 m box | particles |
//! | FLIP | the round container (r = 1 m) two-thirds full, pushed at 1.5 m/s | particles (4 per cell) |
//! | LBM Navier–Stokes | a 2 m × 0.8 m channel, inlet 0.15 m/s, a D = 0.1 m cylinder | nodes |
//! | LBM shallow water | the coursework's 3.25 m × 9.65 m lattice, inflow 0.22 m/s, a pier | nodes |

use crate::core::boundary::{Boundaries, Collider, Contact, DomainBox};
use crate::core::flip::{Container, FlipParams, FlipSolver};
use crate::core::lbm::{Collision, LbmEdge, LbmModel, LbmParams, LbmSolver, Profile, ShallowWater};
use crate::core::solver::FluidSolver;
use crate::core::sph::{PressureSolver, SphParams, SphSolver};
use glam::Vec2;
use parry2d::math::Pose;
use parry2d::shape::SharedShape;

/// SPH dam break of ~`n` particles (h = 2.5 spacings, 2 for IISPH, whose
/// solver rejects wider kernels' packing); `params` gives the solver's knobs.
pub fn sph_dam_break(n: usize, params: SphParams) -> SphSolver {
    let (block, domain) = (Vec2::new(2.0, 1.0), Vec2::new(4.0, 2.0));
    let s = (block.x * block.y / n.max(1) as f32).sqrt();
    let ratio = if params.solver == PressureSolver::Incompressible {
        2.0
    } else {
        2.5
    };
    let p = SphParams {
        particle_spacing: s,
        smoothing_radius: ratio * s,
        ..params
    };
    let mut sph = SphSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, domain)))
        .expect("the report's SPH scene is valid");
    sph.fill_rect(Vec2::ZERO, block, Vec2::ZERO);
    sph
}

/// FLIP slosh of ~`n` particles at 4 per cell.
pub fn flip_slosh(n: usize, params: FlipParams) -> FlipSolver {
    let area = 2.0 / 3.0 * std::f32::consts::PI;
    let h = (area * 4.0 / n.max(1) as f32).sqrt();
    let p = FlipParams {
        cell_size: h,
        particles_per_cell: 4,
        container: Container::Circle {
            centre: Vec2::ZERO,
            radius: 1.0,
        },
        ..params
    };
    let b = Boundaries::new(DomainBox::closed(Vec2::splat(-1.0), Vec2::splat(1.0)));
    let mut s = FlipSolver::new(p, b).expect("the report's FLIP scene is valid");
    s.fill_rect(
        Vec2::splat(-1.0),
        Vec2::new(1.0, 0.2649),
        Vec2::new(1.5, 0.0),
    );
    s
}

/// Navier–Stokes channel of ~`n` nodes (aspect 2.5 : 1) at lattice speed
/// 0.1 (Δt ∝ Δx, acoustic scaling) and τ = 0.6, flowing from the start.
pub fn lbm_channel(n: usize, collision: Collision) -> LbmSolver {
    let width = ((2.5 * n as f32).sqrt().round() as usize).max(10);
    let height = ((width as f32 / 2.5).round() as usize).max(4);
    let dx = 2.0 / width as f32;
    let speed = 0.15;
    let dt = 0.1 * dx / speed;
    let mut p = LbmParams::channel(width, height, dx, dt, speed);
    p.collision = collision;
    p.tau = 0.6;
    p.initial_velocity = Vec2::new(speed, 0.0);
    let mut s = LbmSolver::new(p, Vec2::ZERO).expect("the report's channel is valid");
    s.colliders_mut().push(Collider::new(
        SharedShape::ball(0.05),
        Pose::new(Vec2::new(0.4, 0.41), 0.0),
        Contact::default(),
    ));
    s
}

/// The coursework's shallow-water lattice (`lbm_swe_default.ron`) at ~`n`
/// nodes: the same 3.25 m × 9.65 m bed, lattice speed 3.125 m/s.
pub fn swe_channel(n: usize) -> LbmSolver {
    let width = ((n as f32 * 65.0 / 193.0).sqrt().round() as usize).max(4);
    let height = ((width as f32 * 193.0 / 65.0).round() as usize).max(8);
    let dx = 3.25 / width as f32;
    let (depth, speed) = (0.1, 0.2219);
    let p = LbmParams {
        model: LbmModel::ShallowWater(ShallowWater {
            bed_slope: Vec2::new(-0.005, 0.0),
            manning: 0.025,
            ..Default::default()
        }),
        collision: Collision::Bgk,
        width,
        height,
        spacing: dx,
        time_step: dx / 3.125,
        tau: 0.51,
        smagorinsky: 0.18,
        initial_value: depth,
        initial_velocity: Vec2::new(speed, 0.0),
        edges: [
            LbmEdge::Velocity {
                speed,
                profile: Profile::Uniform,
                value: Some(depth),
            },
            LbmEdge::Pressure { value: depth },
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).expect("the report's shallow water is valid");
    s.colliders_mut().push(Collider::new(
        SharedShape::ball(0.25),
        Pose::new(Vec2::new(1.6, 4.8), 0.0),
        Contact::default(),
    ));
    s
}
