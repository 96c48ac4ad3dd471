//! FLIP wall time per update (one 1/60 s fixed update, all its substeps),
//! timed from release over the first `FLIP_BENCH_UPDATES` updates of a
//! flowing scene:
//!
//! - `slosh`: the round container (r = 1 m) two-thirds full, pushed at
//!   1.5 m/s, at 10k, 50k, 200k and 1M particles (4 per cell);
//! - `dam`: Ten Minute Physics' dam break (5.377 m × 3 m tank, 248 × 139
//!   grid, block 0.6 × 0.8 of the tank, flipness 0.9; ~66k particles).
//!
//! Solvers: `multigrid` (the default: multigrid-PCG to 1e-4), `fast` (two
//! multigrid-PCG iterations), `mic` (MIC(0)-PCG to 1e-4), `sor` (40 sweeps,
//! ω 1.8) and `jacobi` (the coursework's 15 sweeps, forward Euler, CFL 1).
//! Columns: ms per update, updates/s, substeps per update, ms per substep,
//! real-time factor, pressure iterations per substep, bytes per particle,
//! grid MB, volume drift at the end, and the stages in ms per update.
//!
//! `cargo bench --bench flip` (`FLIP_BENCH_SCENES=slosh,dam`,
//! `FLIP_BENCH_SIZES=10000,50000`, `FLIP_BENCH_UPDATES=60`,
//! `FLIP_BENCH_SOLVERS=multigrid,fast`, `FLIP_BENCH_THREADS=2`).

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::flip::{Container, FlipParams, FlipPressure, FlipSolver, FlipStage};
use bevy_fluid::core::timing::Stage;
use glam::Vec2;
use std::time::Duration;

const DT: f32 = 1.0 / 60.0;

/// The round container (r = 1 m) two-thirds full with ~`n` particles, pushed at 1.5 m/s.
fn slosh(n: usize, params: FlipParams) -> FlipSolver {
    let area = 2.0 / 3.0 * std::f32::consts::PI;
    let h = (area * 4.0 / n as f32).sqrt();
    let p = FlipParams {
        cell_size: h,
        container: Container::Circle {
            centre: Vec2::ZERO,
            radius: 1.0,
        },
        ..params
    };
    let b = Boundaries::new(DomainBox::closed(Vec2::splat(-1.0), Vec2::splat(1.0)));
    let mut s = FlipSolver::new(p, b).expect("valid");
    s.fill_rect(
        Vec2::splat(-1.0),
        Vec2::new(1.0, 0.2649),
        Vec2::new(1.5, 0.0),
    );
    s
}

/// Ten Minute Physics' tank (`assets/scenes/flip_dam_break_tmp.ron`).
fn dam(params: FlipParams) -> FlipSolver {
    let (w, hgt) = (5.377, 3.0);
    let p = FlipParams {
        cell_size: 0.02165,
        flipness: 0.9,
        ..params
    };
    let b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(w, hgt)));
    let mut s = FlipSolver::new(p, b).expect("valid");
    s.fill_rect(Vec2::ZERO, Vec2::new(0.6 * w, 0.8 * hgt), Vec2::ZERO);
    s
}

fn list<T: std::str::FromStr + Clone>(var: &str, default: &[T]) -> Vec<T> {
    std::env::var(var)
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect())
        .unwrap_or_else(|| default.to_vec())
}

fn main() {
    let sizes: Vec<usize> = list("FLIP_BENCH_SIZES", &[10_000, 50_000, 200_000, 1_000_000]);
    let updates: usize = std::env::var("FLIP_BENCH_UPDATES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    let solvers = std::env::var("FLIP_BENCH_SOLVERS")
        .unwrap_or_else(|_| "multigrid,fast,mic,sor,jacobi".into());
    let scenes = std::env::var("FLIP_BENCH_SCENES").unwrap_or_else(|_| "slosh,dam".into());
    let thread_counts: Vec<usize> = list("FLIP_BENCH_THREADS", &[1, 2]);
    println!("timed from release over {updates} updates of 1/60 s (fewer at ≥ 500k particles)");
    println!(
        "{:>6} {:>9} {:>9} {:>3} {:>9} {:>9} {:>8} {:>7} {:>8} {:>6} {:>6} {:>7} {:>8} {:>9}  stages (ms/update)",
        "scene",
        "particles",
        "solver",
        "thr",
        "grid",
        "ms/upd",
        "upd/s",
        "sub/upd",
        "ms/sub",
        "RTF",
        "iter",
        "B/part",
        "grid MB",
        "vol drift"
    );
    let settings = [
        ("multigrid", FlipParams::default()),
        ("fast", FlipParams::fast()),
        (
            "mic",
            FlipParams {
                pressure: FlipPressure::Pcg,
                ..FlipParams::default()
            },
        ),
        (
            "sor",
            FlipParams {
                pressure: FlipPressure::Sor,
                cfl: 1.0,
                ..FlipParams::default()
            },
        ),
        ("jacobi", FlipParams::coursework()),
    ];
    let mut cases: Vec<(&str, usize)> = Vec::new();
    for scene in scenes.split(',').map(str::trim) {
        match scene {
            "slosh" => cases.extend(sizes.iter().map(|&n| ("slosh", n))),
            "dam" => cases.push(("dam", 0)),
            other => eprintln!("unknown scene {other:?} (slosh, dam)"),
        }
    }
    for (scene, n) in cases {
        for (name, params) in settings {
            if !solvers.split(',').any(|s| s.trim() == name) {
                continue;
            }
            for &threads in &thread_counts {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut s = if scene == "dam" {
                        dam(params)
                    } else {
                        slosh(n, params)
                    };
                    let upd = if s.particles.len() >= 500_000 {
                        updates.min(10)
                    } else {
                        updates
                    };
                    let mut stage = vec![Duration::ZERO; FlipStage::ALL.len()];
                    let mut total = Duration::ZERO;
                    let mut steps = 0u64;
                    let mut iters = 0u64;
                    for _ in 0..upd {
                        s.step(DT).unwrap();
                        for (k, st) in s.timers.stages().iter().enumerate() {
                            stage[k] += st.time;
                        }
                        total += s.timers.total();
                        steps += s.stats.substeps as u64;
                        iters += s.stats.pressure_iterations_total as u64;
                    }
                    let ms_update = total.as_secs_f64() * 1e3 / upd as f64;
                    let np = s.particles.len();
                    let (gx, gy) = s.grid_size();
                    let split: Vec<String> = FlipStage::ALL
                        .iter()
                        .map(|s| s.name())
                        .zip(&stage)
                        .filter(|(_, d)| !d.is_zero())
                        .map(|(name, d)| format!("{name} {:.2}", d.as_secs_f64() * 1e3 / upd as f64))
                        .collect();
                    println!(
                        "{:>6} {:>9} {:>9} {:>3} {:>9} {:>9.2} {:>8.1} {:>7.2} {:>8.3} {:>6.2} {:>6.1} {:>7.1} {:>8.2} {:>+8.2}%  {}",
                        scene,
                        np,
                        name,
                        threads,
                        format!("{gx}x{gy}"),
                        ms_update,
                        1e3 / ms_update,
                        steps as f64 / upd as f64,
                        total.as_secs_f64() * 1e3 / steps as f64,
                        DT as f64 * 1e3 / ms_update,
                        iters as f64 / steps as f64,
                        s.particle_bytes() as f64 / np as f64,
                        s.grid_bytes() as f64 / 1e6,
                        s.stats.volume_drift * 100.0,
                        split.join(", ")
                    );
                });
            }
        }
    }
}
