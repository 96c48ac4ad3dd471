//! Limit scans for `docs/stability.md`: for each solver, the largest update
//! that one substep holds, the lowest viscosity, the densest kernel, the
//! lowest τ and the highest inlet Mach number (LBM), and the largest size that
//! fits in the 4 GiB a solver may hold. Small scenes, the core API only.
//!
//! "Sound" means, over one simulated second: the blow-up guard never tripped
//! (particles) or no lattice step was rejected (LBM), nothing non-finite, and
//! no particle lost from the closed box.
//!
//! `cargo run --release --example limits` (a few minutes on 2 cores; a run is stopped after 20 s of wall time).

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::flip::{FlipParams, FlipSolver};
use bevy_fluid::core::lbm::{LbmParams, LbmSolver};
use bevy_fluid::core::limits::{MAX_PARTICLES, MAX_SOLVER_BYTES};
use bevy_fluid::core::solver::FluidSolver;
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver};
use glam::Vec2;

const BOX: Vec2 = Vec2::new(1.0, 0.6);
const BLOCK: Vec2 = Vec2::new(0.3, 0.3);
/// Wall time a run may take (s); a slower one is reported with the simulated time it reached.
const BUDGET: f32 = 20.0;

/// What one run showed.
struct Run {
    sound: bool,
    /// Stopped after [`BUDGET`] of wall time, before the simulated second ended.
    slow: Option<f32>,
    blow_ups: u64,
    /// Mean and max compression measured from positions at the end (SPH).
    compression: (f32, f32),
    substeps: u32,
    max_speed: f32,
}

fn sph(p: SphParams) -> SphSolver {
    let mut s = SphSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))).unwrap();
    s.fill_rect(Vec2::ZERO, BLOCK, Vec2::ZERO);
    s
}

/// One simulated second of a dam break in updates of `dt`.
fn run_sph(p: SphParams, dt: f32) -> Run {
    let mut s = sph(p);
    let n = s.particles.len();
    let updates = (1.0 / dt).round() as usize;
    let mut notices = Vec::new();
    let mut substeps = 0;
    let mut ok = true;
    let mut slow = None;
    let start = std::time::Instant::now();
    for u in 0..updates {
        ok &= s.update(dt, &mut notices).is_ok();
        substeps = substeps.max(s.stats.substeps);
        if start.elapsed().as_secs_f32() > BUDGET {
            slow = Some((u + 1) as f32 * dt);
            break;
        }
    }
    let finite = s.particles.nonfinite() == 0;
    let max_speed = s
        .particles
        .vel
        .iter()
        .map(|v| v.length())
        .fold(0.0, f32::max);
    Run {
        sound: ok && finite && s.particles.len() == n && s.stats.blow_ups == 0,
        slow,
        blow_ups: s.stats.blow_ups,
        compression: s.measured_compression(),
        substeps,
        max_speed,
    }
}

fn run_flip(p: FlipParams, dt: f32) -> Run {
    let mut s = FlipSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))).unwrap();
    s.fill_rect(Vec2::ZERO, BLOCK, Vec2::ZERO);
    let n = s.particles.len();
    let updates = (1.0 / dt).round() as usize;
    let mut notices = Vec::new();
    let mut substeps = 0;
    let mut ok = true;
    for _ in 0..updates {
        ok &= s.update(dt, &mut notices).is_ok();
        substeps = substeps.max(s.stats.substeps);
    }
    let max_speed = s
        .particles
        .vel
        .iter()
        .map(|v| v.length())
        .fold(0.0, f32::max);
    Run {
        slow: None,
        sound: ok
            && s.particles.nonfinite() == 0
            && s.particles.len() == n
            && s.stats.blow_ups == 0,
        blow_ups: s.stats.blow_ups,
        compression: (s.stats.volume_drift as f32, 0.0),
        substeps,
        max_speed,
    }
}

fn verdict(r: &Run) -> String {
    let v = if r.sound {
        "sound".to_string()
    } else {
        format!("{} blow-ups", r.blow_ups)
    };
    match r.slow {
        Some(t) => format!("{v}, stopped: {t:.2} simulated s in {BUDGET} s"),
        None => v,
    }
}

fn solvers() -> [(&'static str, PressureSolver, f32); 4] {
    [
        ("Clavet", PressureSolver::Clavet, 2.5),
        ("IISPH (Jacobi)", PressureSolver::Incompressible, 2.0),
        ("position-based", PressureSolver::PositionBased, 2.5),
        ("divergence-free", PressureSolver::DivergenceFree, 2.5),
    ]
}

fn base(solver: PressureSolver, ratio: f32) -> SphParams {
    let s = 0.01;
    SphParams {
        solver,
        particle_spacing: s,
        smoothing_radius: ratio * s,
        ..Default::default()
    }
}

/// A 0.3 m × 0.12 m channel past a cylinder, inlet `u` lattice units.
fn channel(tau: f32, smagorinsky: f32, u: f32) -> LbmSolver {
    let (spacing, time_step) = (0.005, 1.0 / 600.0);
    let p = LbmParams {
        tau,
        smagorinsky,
        ..LbmParams::channel(60, 24, spacing, time_step, u * spacing / time_step)
    };
    let mut l = LbmSolver::new(p, Vec2::ZERO).unwrap();
    l.paint(Vec2::new(0.08, 0.06), 0.015, true);
    l
}

/// Rejected of 60 updates (one simulated second).
fn run_lbm(mut l: LbmSolver) -> usize {
    let mut notices = Vec::new();
    (0..60)
        .filter(|_| l.update(1.0 / 60.0, &mut notices).is_err())
        .count()
}

fn main() {
    let dts = [1.0 / 960.0, 1.0 / 240.0, 1.0 / 60.0, 1.0 / 15.0, 0.25];
    println!("## Largest update one substep holds (max_substeps = 1; 0.3 m block, s = 1 cm)\n");
    println!("| solver | update (s) | result | mean / max compression | fastest (m/s) |");
    println!("|---|---:|---|---:|---:|");
    for (name, solver, ratio) in solvers() {
        for &dt in &dts {
            let r = run_sph(
                SphParams {
                    max_substeps: 1,
                    ..base(solver, ratio)
                },
                dt,
            );
            println!(
                "| {name} | {dt:.4} | {} | {:.2} % / {:.1} % | {:.2} |",
                verdict(&r),
                r.compression.0 * 100.0,
                r.compression.1 * 100.0,
                r.max_speed
            );
            if !r.sound {
                break;
            }
        }
    }
    for &dt in &dts {
        let r = run_flip(
            FlipParams {
                max_substeps: 1,
                ..Default::default()
            },
            dt,
        );
        println!(
            "| FLIP | {dt:.4} | {} | volume {:+.2} % | {:.2} |",
            verdict(&r),
            r.compression.0 * 100.0,
            r.max_speed
        );
        if !r.sound {
            break;
        }
    }

    println!("\n## Without viscosity (1/60 s updates, CFL substeps)\n");
    println!(
        "| solver | result | substeps/update (max) | mean / max compression | fastest (m/s) |"
    );
    println!("|---|---|---:|---:|---:|");
    for (name, solver, ratio) in solvers() {
        let mut p = base(solver, ratio);
        p.clavet.linear_viscosity = 0.0;
        p.clavet.quadratic_viscosity = 0.0;
        p.incompressible.viscosity = 0.0;
        p.divergence_free.viscosity = 0.0;
        p.position_based.xsph = 0.0;
        let r = run_sph(p, 1.0 / 60.0);
        println!(
            "| {name} | {} | {} | {:.2} % / {:.1} % | {:.2} |",
            verdict(&r),
            r.substeps,
            r.compression.0 * 100.0,
            r.compression.1 * 100.0,
            r.max_speed
        );
    }
    let r = run_flip(
        FlipParams {
            flipness: 1.0,
            ..Default::default()
        },
        1.0 / 60.0,
    );
    println!(
        "| FLIP (pure FLIP, flipness 1) | {} | {} | volume {:+.2} % | {:.2} |",
        verdict(&r),
        r.substeps,
        r.compression.0 * 100.0,
        r.max_speed
    );

    println!("\n## Kernel radius h / spacing (densest packing; 1/60 s updates)\n");
    println!("| solver | h/s | result | substeps/update (max) | mean / max compression |");
    println!("|---|---:|---|---:|---:|");
    for (name, solver, _) in solvers() {
        for ratio in [1.5, 2.0, 3.0, 4.0] {
            if let Err(e) = base(solver, ratio).validate() {
                println!("| {name} | {ratio} | rejected: {e} | | |");
                continue;
            }
            let r = run_sph(base(solver, ratio), 1.0 / 60.0);
            println!(
                "| {name} | {ratio} | {} | {} | {:.2} % / {:.1} % |",
                verdict(&r),
                r.substeps,
                r.compression.0 * 100.0,
                r.compression.1 * 100.0
            );
        }
    }

    println!("\n## LBM: lowest τ and highest inlet speed (channel past a cylinder, 60 updates)\n");
    println!("| τ | Smagorinsky C_s | inlet (lattice units, Mach) | rejected updates |");
    println!("|---:|---:|---:|---:|");
    for (tau, smag, u) in [
        (0.6, 0.0, 0.05),
        (0.52, 0.0, 0.05),
        (0.505, 0.0, 0.05),
        (0.501, 0.0, 0.05),
        (0.5001, 0.0, 0.05),
        (0.5001, 0.1, 0.05),
        (0.5001, 0.2, 0.05),
        (0.6, 0.0, 0.1),
        (0.6, 0.0, 0.2),
        (0.6, 0.0, 0.3),
        (0.6, 0.0, 0.39),
        (0.6, 0.2, 0.39),
    ] {
        let bad = run_lbm(channel(tau, smag, u));
        println!(
            "| {tau} | {smag} | {u} (Ma {:.2}) | {bad} of 60 |",
            u * 3f32.sqrt()
        );
    }

    println!("\n## Largest size in {} GiB\n", MAX_SOLVER_BYTES >> 30);
    println!("| solver | bytes per element (10k) | elements in the limit |");
    println!("|---|---:|---:|");
    for (name, solver, ratio) in solvers() {
        let mut s = SphSolver::new(
            base(solver, ratio),
            Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX)),
        )
        .unwrap();
        s.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.1), Vec2::ZERO);
        let mut notices = Vec::new();
        for _ in 0..3 {
            s.update(1.0 / 60.0, &mut notices).unwrap();
        }
        let per = s.memory_bytes() as f64 / s.particles.len() as f64;
        let fit = (((MAX_SOLVER_BYTES as f64) / per) as usize).min(MAX_PARTICLES);
        println!("| {name} | {per:.0} | {fit} particles |");
    }
    let mut f = FlipSolver::new(
        FlipParams::default(),
        Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX)),
    )
    .unwrap();
    f.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.3), Vec2::ZERO);
    let mut notices = Vec::new();
    for _ in 0..3 {
        f.update(1.0 / 60.0, &mut notices).unwrap();
    }
    let per = f.particle_bytes() as f64 / f.particles.len() as f64;
    let h = f.params().cell_size;
    let cells = (BOX.x / h).round() * (BOX.y / h).round();
    let per_cell = f.grid_bytes() as f64 / cells as f64;
    let ppc = f.params().particles_per_cell as f64;
    println!(
        "| FLIP | {per:.0} per particle + {per_cell:.0} per cell | {} particles ({ppc} per cell) |",
        (((MAX_SOLVER_BYTES as f64) / (per + per_cell / ppc)) as usize).min(MAX_PARTICLES)
    );
    let l = channel(0.6, 0.0, 0.05);
    let per = FluidSolver::memory_bytes(&l) as f64 / (60.0 * 24.0);
    println!(
        "| LBM | {per:.0} per node | {:.0}² nodes |",
        ((MAX_SOLVER_BYTES as f64) / per).sqrt()
    );
}
