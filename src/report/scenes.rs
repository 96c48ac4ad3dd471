//! The flowing scenes the report times, built at any element count: the same
//! physical set-up at every size, only the resolution changes.
//!
//! | method | scene | elements |
//! |---|---|---|
//! | SPH | dam break: a 2 m × 1 m block released in a closed 4 m × 2 m box | particles |
//! | SPH | a still column (the hydrostatic pressure reference) | particles |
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

/// `params` at spacing `s` with h = 2.5 s (2 s for IISPH, whose solver
/// rejects wider kernels' packing).
fn at_spacing(params: SphParams, s: f32) -> SphParams {
    let ratio = if params.solver == PressureSolver::Incompressible {
        2.0
    } else {
        2.5
    };
    SphParams {
        particle_spacing: s,
        smoothing_radius: ratio * s,
        ..params
    }
}

/// SPH dam break of ~`n` particles (h = 2.5 spacings, 2 for IISPH, whose
/// solver rejects wider kernels' packing); `params` gives the solver's knobs.
pub fn sph_dam_break(n: usize, params: SphParams) -> SphSolver {
    let (block, domain) = (Vec2::new(2.0, 1.0), Vec2::new(4.0, 2.0));
    let s = (block.x * block.y / n.max(1) as f32).sqrt();
    let mut sph = SphSolver::new(
        at_spacing(params, s),
        Boundaries::new(DomainBox::closed(Vec2::ZERO, domain)),
    )
    .expect("the report's SPH scene is valid");
    sph.fill_rect(Vec2::ZERO, block, Vec2::ZERO);
    sph
}

/// A still SPH column `depth` deep in a closed tank `width` wide (1 m
/// tall), spacing `s`, h = 2.5 s (2 s for IISPH, as the dam break).
pub fn sph_column(width: f32, depth: f32, s: f32, params: SphParams) -> SphSolver {
    let p = at_spacing(params, s);
    let domain = DomainBox::closed(Vec2::ZERO, Vec2::new(width, depth.max(0.5) * 2.0));
    let mut sph = SphSolver::new(p, Boundaries::new(domain)).expect("a valid SPH column");
    sph.fill_rect(Vec2::ZERO, Vec2::new(width, depth), Vec2::ZERO);
    sph
}

/// Least-squares line `p(y)` through the interior of a column `width` wide
/// and `depth` deep (a kernel radius from the walls and the floor, two from
/// the free surface): (its value at the floor, its slope), Pa and Pa/m.
pub fn pressure_fit(sph: &SphSolver, width: f32, depth: f32) -> (f64, f64) {
    let pr = sph.pressures();
    let h = sph.smoothing_radius();
    let (mut sx, mut sy, mut sxx, mut sxy, mut c) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (i, x) in sph.particles.pos.iter().enumerate() {
        if x.y > h && x.y < depth - 2.0 * h && x.x > h && x.x < width - h {
            let (a, b) = (x.y as f64, pr[i] as f64);
            sx += a;
            sy += b;
            sxx += a * a;
            sxy += a * b;
            c += 1.0;
        }
    }
    let slope = (c * sxy - sx * sy) / (c * sxx - sx * sx);
    ((sy - slope * sx) / c, slope)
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

/// Inlet speed of the LBM channel (m/s), lattice speed 0.1.
pub const LBM_CHANNEL_INLET: f32 = 0.15;

/// Navier–Stokes channel of ~`n` nodes (aspect 2.5 : 1) at lattice speed
/// 0.1 (Δt ∝ Δx, acoustic scaling) and τ = 0.6, flowing from the start.
pub fn lbm_channel(n: usize, collision: Collision) -> LbmSolver {
    let width = ((2.5 * n as f32).sqrt().round() as usize).max(10);
    let height = ((width as f32 / 2.5).round() as usize).max(4);
    let dx = 2.0 / width as f32;
    let speed = LBM_CHANNEL_INLET;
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
