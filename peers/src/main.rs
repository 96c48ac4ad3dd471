//! bevy_fluid's divergence-free SPH against salva2d 0.11's DFSPH, side by side
//! in one run, on salva's dam break: a 0.5 m × 1 m block in a closed 2 m × 2 m
//! box, released at rest, 20 updates of 1/60 s (0.33 s).
//!
//! Both start from the same square lattice at the same spacing `s` and kernel
//! support `h = 2.5 s`. Salva's particles carry 0.8 of a square cell's volume
//! (so its rest lattice is `√0.8` of its diameter), so its particle radius is
//! chosen for that rest lattice to be `s`: the block starts at rest for both.
//! Salva's substeps follow its CFL rule driven from outside (0.4 of the particle
//! diameter per substep at the fastest particle; its own manager takes one
//! substep per step), bounded like ours by `g Δt² ≤ 0.02 s`, and its solves get
//! our iteration cap (100); its boundary is three layers of particles outside
//! the box.
//!
//! The compression of both is measured the same way, from positions, outside the
//! timed region, after every update: `ρ_i = m Σ_j W_ij + ρ₀ V_b` with the same
//! cubic spline and the walls as a continued lattice (`SphSolver::measured_compression`).
//! Wall time per simulated second, mean and worst compression per setting.
//!
//! `cargo run --release` in `peers/` (`PEER_SIZES=10000,50000`,
//! `PEER_THREADS=2`, `PEER_UPDATES=20`, `PEER_ERRORS=0.001`: salva's
//! `max_density_error` values, a fraction).

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver};
use glam::Vec2;
use salva2d::LiquidWorld;
use salva2d::kernel::CubicSplineKernel;
use salva2d::math::Vector;
use salva2d::object::{Boundary, Fluid, interaction_groups::InteractionGroups};
use salva2d::solver::{ArtificialViscosity, DFSPHSolver, DfsphParameters};
use std::time::{Duration, Instant};

const DT: f32 = 1.0 / 60.0;
const BOX: Vec2 = Vec2::new(2.0, 2.0);
const BLOCK: Vec2 = Vec2::new(0.5, 1.0);

fn list<T: std::str::FromStr + Clone>(var: &str, default: &[T]) -> Vec<T> {
    std::env::var(var)
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

/// The lattice both start from.
fn lattice(s: f32) -> Vec<Vec2> {
    let (nx, ny) = ((BLOCK.x / s) as usize, (BLOCK.y / s) as usize);
    (0..ny)
        .flat_map(|j| (0..nx).map(move |i| Vec2::new((i as f32 + 0.5) * s, (j as f32 + 0.5) * s)))
        .collect()
}

/// The measuring device: a solver holding the positions to measure.
fn meter(s: f32) -> SphSolver {
    let p = SphParams {
        particle_spacing: s,
        smoothing_radius: 2.5 * s,
        ..Default::default()
    };
    SphSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))).unwrap()
}

struct Run {
    name: String,
    particles: usize,
    wall: Duration,
    substeps: u64,
    mean: f32,
    worst_mean: f32,
    worst_max: f32,
}

impl Run {
    fn print(&self, updates: usize) {
        let sim = updates as f64 * DT as f64;
        println!(
            "{:>9} {:<34} {:>10.1} {:>9.2} {:>8.1} {:>8.3}% {:>8.3}% {:>8.2}%",
            self.particles,
            self.name,
            self.wall.as_secs_f64() * 1e3 / sim,
            self.wall.as_secs_f64() * 1e3 / updates as f64,
            self.substeps as f64 / updates as f64,
            self.mean * 100.0,
            self.worst_mean * 100.0,
            self.worst_max * 100.0,
        );
    }
}

fn ours(s: f32, updates: usize, error: f32) -> Run {
    let mut p = SphParams {
        solver: PressureSolver::DivergenceFree,
        particle_spacing: s,
        smoothing_radius: 2.5 * s,
        ..Default::default()
    };
    p.divergence_free.density_error = error;
    let mut sph = SphSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))).unwrap();
    for x in lattice(s) {
        sph.spawn(x, Vec2::ZERO);
    }
    let mut run = Run {
        name: format!("bevy_fluid DivergenceFree {:.2}%", error * 100.0),
        particles: sph.particles.len(),
        wall: Duration::ZERO,
        substeps: 0,
        mean: 0.0,
        worst_mean: 0.0,
        worst_max: 0.0,
    };
    for _ in 0..updates {
        let t = Instant::now();
        sph.step(DT).unwrap();
        run.wall += t.elapsed();
        run.substeps += sph.stats.substeps as u64;
        let (mean, max) = sph.measured_compression();
        run.mean += mean / updates as f32;
        run.worst_mean = run.worst_mean.max(mean);
        run.worst_max = run.worst_max.max(max);
    }
    run
}

fn salva(s: f32, updates: usize, error: f32) -> Run {
    // Rest lattice √0.8 · 2r = s.
    let r = s / (2.0 * 0.8f32.sqrt());
    let smoothing = std::env::var("PEER_SALVA_SMOOTHING")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2.5 * s / (2.0 * r));
    // The same iteration cap as ours.
    let params = DfsphParameters {
        max_density_error: error,
        max_pressure_iter: 100,
        max_divergence_iter: 100,
        ..Default::default()
    };
    let mut world = LiquidWorld::new(
        DFSPHSolver::<CubicSplineKernel, CubicSplineKernel>::with_parameters(params),
        r,
        smoothing,
        1.0,
    );
    let pos: Vec<Vector<f32>> = lattice(s).iter().map(|x| Vector::new(x.x, x.y)).collect();
    let mut fluid = Fluid::new(pos, r, 1000.0, InteractionGroups::default());
    fluid
        .nonpressure_forces
        .push(Box::new(ArtificialViscosity::new(0.01, 0.0)));
    world.add_fluid(fluid);
    // Three layers of boundary particles at the spacing, outside the box.
    let mut wall = Vec::new();
    let n = (BOX.x / s) as i32;
    for layer in 0..3 {
        let d = (layer as f32 + 0.5) * s;
        for i in -3..n + 3 {
            let t = (i as f32 + 0.5) * s;
            wall.push(Vector::new(t, -d));
            wall.push(Vector::new(t, BOX.y + d));
            if (0..n).contains(&i) {
                wall.push(Vector::new(-d, t));
                wall.push(Vector::new(BOX.x + d, t));
            }
        }
    }
    world.add_boundary(Boundary::new(wall, InteractionGroups::default()));
    let mut m = meter(s);
    let np = lattice(s).len();
    let mut run = Run {
        name: format!("salva2d 0.11 DFSPH {:.2}%", error * 100.0),
        particles: np,
        wall: Duration::ZERO,
        substeps: 0,
        mean: 0.0,
        worst_mean: 0.0,
        worst_max: 0.0,
    };
    let g = Vector::new(0.0, -9.81);
    for _ in 0..updates {
        let t = Instant::now();
        let mut left = DT;
        while left > 1e-7 {
            let f = &world.fluids().as_slice()[0];
            let vmax = f.velocities.iter().map(|v| v.norm()).fold(0.0f32, f32::max);
            // As salva's own rule: the speed a particle may reach over the
            // rest of the update under gravity.
            // Also bounded as ours (`g Δt² ≤ 0.02 s`): from a resting block
            // the velocity rule alone takes one 1/60 s substep, and at 10k
            // particles its second one left 49 % compression and blew up.
            let cfl =
                (0.4 * 2.0 * r / (vmax + 9.81 * left).max(1e-6)).min((0.02 * s / 9.81).sqrt());
            let sub = if cfl >= left {
                left
            } else {
                cfl.max(left / 64.0)
            };
            world.step(sub, &g);
            left -= sub;
            run.substeps += 1;
        }
        run.wall += t.elapsed();
        let f = &world.fluids().as_slice()[0];
        m.particles.pos.clear();
        m.particles.vel.clear();
        m.particles.id.clear();
        for x in &f.positions {
            m.spawn(Vec2::new(x.x, x.y), Vec2::ZERO);
        }
        let (mean, max) = m.measured_compression();
        if std::env::var("PEER_DEBUG").is_ok() {
            let vmax = f.velocities.iter().map(|v| v.norm()).fold(0.0f32, f32::max);
            println!(
                "  salva: substeps {} vmax {vmax:.2} compression {mean:.4}/{max:.4}",
                run.substeps
            );
        }
        run.mean += mean / updates as f32;
        run.worst_mean = run.worst_mean.max(mean);
        run.worst_max = run.worst_max.max(max);
    }
    run
}

fn main() {
    let sizes: Vec<usize> = list("PEER_SIZES", &[10_000, 50_000]);
    let threads: usize = list("PEER_THREADS", &[2usize])[0];
    let updates: usize = list("PEER_UPDATES", &[20usize])[0];
    let errors: Vec<f32> = list("PEER_ERRORS", &[0.001]);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    println!(
        "salva's dam break, {updates} updates of 1/60 s from release, {threads} threads; compression measured from positions after every update"
    );
    println!(
        "{:>9} {:<34} {:>10} {:>9} {:>8} {:>9} {:>9} {:>9}",
        "particles", "solver", "ms/sim s", "ms/upd", "sub/upd", "mean", "worst mn", "worst max"
    );
    pool.install(|| {
        for &n in &sizes {
            let s = (BLOCK.x * BLOCK.y / n as f32).sqrt();
            for &e in &errors {
                ours(s, updates, e).print(updates);
                salva(s, updates, e).print(updates);
            }
        }
    });
}
