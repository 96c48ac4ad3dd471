//! SPH wall time per update (one 1/60 s fixed update, all its substeps),
//! timed from release over the first `SPH_BENCH_UPDATES` updates of a dam
//! break (a 2 m × 1 m block in a closed 4 m × 2 m box, h = 2.5 s; the
//! incompressible solver h = 2 s), for each solver:
//!
//! - `clavet`: Clavet double-density relaxation (defaults);
//! - `iisph`: incompressible SPH, relaxed Jacobi to 0.1 % mean compression;
//! - `pbf`: position-based, defaults (8 iterations, stop at 1 % max);
//! - `pbf12`: position-based at ≥ 12 substeps per update (the shipped
//!   `sph_dam_break_50k_position_based.ron`);
//! - `dfsph`: divergence-free, defaults (0.1 % mean, 2 % max compression).
//!
//! `SPH_BENCH_SCENE=salva` times salva's DFSPH benchmark instead: a 0.5 m ×
//! 1 m block in a closed 2 m × 2 m box (run it for 20 updates, 0.33 s).
//!
//! Columns: ms per update, updates/s, substeps per update, ms per substep,
//! real-time factor, pressure iterations per substep, bytes per particle,
//! the compression measured from positions (mean and max, the worst of the
//! updates sampled every 10, outside the timed region), the time of one plain
//! density pass with its neighbour sort over the same particles
//! (`SphSolver::measured_compression`, for the per-substep cost ratio), and the
//! stages in ms per update.
//!
//! `cargo bench --bench sph` (`SPH_BENCH_SIZES=10000,50000`,
//! `SPH_BENCH_UPDATES=30`, `SPH_BENCH_SOLVERS=clavet,pbf`, `SPH_BENCH_THREADS=2`).

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver, SphStage};
use bevy_fluid::core::timing::Stage;
use glam::Vec2;
use std::time::{Duration, Instant};

const DT: f32 = 1.0 / 60.0;

fn dam_break(n: usize, solver: PressureSolver, min_substeps: u32) -> SphSolver {
    let salva = std::env::var("SPH_BENCH_SCENE").is_ok_and(|v| v == "salva");
    let (block, domain) = if salva {
        (Vec2::new(0.5, 1.0), Vec2::new(2.0, 2.0))
    } else {
        (Vec2::new(2.0, 1.0), Vec2::new(4.0, 2.0))
    };
    let s = (block.x * block.y / n as f32).sqrt();
    let p = SphParams {
        solver,
        particle_spacing: s,
        smoothing_radius: if solver == PressureSolver::Incompressible {
            2.0 * s
        } else {
            2.5 * s
        },
        min_substeps,
        ..Default::default()
    };
    let mut sph =
        SphSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, domain))).unwrap();
    sph.fill_rect(Vec2::ZERO, block, Vec2::ZERO);
    sph
}

fn list<T: std::str::FromStr + Clone>(var: &str, default: &[T]) -> Vec<T> {
    std::env::var(var)
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

fn main() {
    let sizes: Vec<usize> = list("SPH_BENCH_SIZES", &[10_000, 50_000]);
    let updates: usize = std::env::var("SPH_BENCH_UPDATES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30);
    let solvers = std::env::var("SPH_BENCH_SOLVERS")
        .unwrap_or_else(|_| "clavet,iisph,pbf,pbf12,dfsph".into());
    let thread_counts: Vec<usize> = list("SPH_BENCH_THREADS", &[2]);
    let settings = [
        ("clavet", PressureSolver::Clavet, 1),
        ("iisph", PressureSolver::Incompressible, 1),
        ("pbf", PressureSolver::PositionBased, 1),
        ("pbf12", PressureSolver::PositionBased, 12),
        ("dfsph", PressureSolver::DivergenceFree, 1),
    ];
    println!("dam break from release, timed over {updates} updates of 1/60 s");
    println!(
        "{:>9} {:>7} {:>3} {:>9} {:>8} {:>7} {:>8} {:>6} {:>6} {:>7} {:>15} {:>8}  stages (ms/update)",
        "particles",
        "solver",
        "thr",
        "ms/upd",
        "upd/s",
        "sub/upd",
        "ms/sub",
        "RTF",
        "iter",
        "B/part",
        "compr mean/max",
        "pass ms"
    );
    for &n in &sizes {
        for (name, solver, min_substeps) in settings {
            if !solvers.split(',').any(|s| s.trim() == name) {
                continue;
            }
            for &threads in &thread_counts {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut s = dam_break(n, solver, min_substeps);
                    let mut stage = vec![Duration::ZERO; SphStage::ALL.len()];
                    let (mut total, mut steps, mut iters) = (Duration::ZERO, 0u64, 0u64);
                    let mut worst = (0.0f32, 0.0f32);
                    let mut pass = Duration::MAX;
                    for k in 0..updates {
                        let t = Instant::now();
                        s.step(DT).unwrap();
                        total += t.elapsed();
                        for (i, st) in s.timers.stages().iter().enumerate() {
                            stage[i] += st.time;
                        }
                        steps += s.stats.substeps as u64;
                        iters += s.stats.pressure_iterations_total as u64;
                        if k % 10 == 9 || k + 1 == updates {
                            let t = Instant::now();
                            let (mean, max) = s.measured_compression();
                            pass = pass.min(t.elapsed());
                            worst = (worst.0.max(mean), worst.1.max(max));
                        }
                    }
                    let ms = total.as_secs_f64() * 1e3 / updates as f64;
                    let np = s.particles.len();
                    let split: Vec<String> = SphStage::ALL
                        .iter()
                        .map(|s| s.name())
                        .zip(&stage)
                        .filter(|(_, d)| !d.is_zero())
                        .map(|(name, d)| {
                            format!("{name} {:.2}", d.as_secs_f64() * 1e3 / updates as f64)
                        })
                        .collect();
                    println!(
                        "{:>9} {:>7} {:>3} {:>9.2} {:>8.1} {:>7.2} {:>8.3} {:>6.2} {:>6.1} {:>7.1} {:>6.2}%/{:>6.2}% {:>8.3}  {}",
                        np,
                        name,
                        threads,
                        ms,
                        1e3 / ms,
                        steps as f64 / updates as f64,
                        total.as_secs_f64() * 1e3 / steps as f64,
                        DT as f64 * 1e3 / ms,
                        iters as f64 / steps as f64,
                        s.memory_bytes() as f64 / np as f64,
                        worst.0 * 100.0,
                        worst.1 * 100.0,
                        pass.as_secs_f64() * 1e3,
                        split.join(", ")
                    );
                });
            }
        }
    }
}
