//! FLIP step time: the sloshing round container at 10k, 50k, 200k and 1M
//! particles (4 per cell), with the coursework's Jacobi setting (15 warm
//! sweeps, forward Euler, 30 correction sweeps), with red-black SOR (40
//! sweeps, ω 1.8) and with PCG (MIC(0), tolerance 1e-4, RK2), on 1 and 2 threads. Per-stage split, steps/s,
//! particles/s and bytes per particle (particle state, sort keys and
//! scratch) plus the grid's bytes.
//!
//! `cargo bench --bench flip` (sizes: `FLIP_BENCH_SIZES=10000,50000`;
//! updates measured: `FLIP_BENCH_UPDATES=60`; `FLIP_BENCH_SOLVERS=jacobi,pcg`;
//! `FLIP_BENCH_THREADS=2`).

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::flip::{Container, FlipParams, FlipSolver, FlipStage};
use bevy_fluid::core::timing::Stage;
use glam::Vec2;
use std::time::Duration;

/// The round container (r = 1 m) two-thirds full with ~`n` particles, pushed at 1.5 m/s.
fn scene(n: usize, params: FlipParams) -> FlipSolver {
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

fn main() {
    let sizes: Vec<usize> = std::env::var("FLIP_BENCH_SIZES")
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![10_000, 50_000, 200_000, 1_000_000]);
    let updates: usize = std::env::var("FLIP_BENCH_UPDATES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    let solvers = std::env::var("FLIP_BENCH_SOLVERS").unwrap_or_else(|_| "jacobi,sor,pcg".into());
    let thread_counts: Vec<usize> = std::env::var("FLIP_BENCH_THREADS")
        .ok()
        .map(|v| v.split(',').filter_map(|s| s.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 2]);
    println!(
        "{:>9} {:>7} {:>3} {:>9} {:>8} {:>10} {:>6} {:>9} {:>7} {:>9} {:>9}  stages (ms/step)",
        "particles",
        "solver",
        "thr",
        "grid",
        "ms/step",
        "steps/s",
        "iter",
        "Mpart/s",
        "B/part",
        "grid MB",
        "vol drift"
    );
    for &n in &sizes {
        for (name, params) in [
            ("jacobi", FlipParams::coursework()),
            (
                "sor",
                FlipParams {
                    pressure: bevy_fluid::core::flip::FlipPressure::Sor,
                    ..FlipParams::default()
                },
            ),
            ("pcg", FlipParams::default()),
        ] {
            if !solvers.split(',').any(|s| s.trim() == name) {
                continue;
            }
            for &threads in &thread_counts {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut s = scene(n, params);
                    // Warm up into the slosh (and fill the caches).
                    let warm = if n >= 500_000 { 5 } else { 20 };
                    for _ in 0..warm {
                        s.step(1.0 / 60.0).unwrap();
                    }
                    let upd = if n >= 500_000 { updates.min(10) } else { updates };
                    let mut stage = vec![Duration::ZERO; FlipStage::ALL.len()];
                    let mut total = Duration::ZERO;
                    let mut steps = 0u64;
                    let mut iters = 0u64;
                    for _ in 0..upd {
                        s.step(1.0 / 60.0).unwrap();
                        for (k, st) in s.timers.stages().iter().enumerate() {
                            stage[k] += st.time;
                        }
                        total += s.timers.total();
                        steps += s.stats.substeps as u64;
                        iters += s.stats.pressure_iterations_total as u64;
                    }
                    let ms = total.as_secs_f64() * 1e3 / steps as f64;
                    let np = s.particles.len();
                    let (gx, gy) = s.grid_size();
                    let split: Vec<String> = FlipStage::ALL
                        .iter()
                        .map(|s| s.name())
                        .zip(&stage)
                        .filter(|(_, d)| !d.is_zero())
                        .map(|(name, d)| {
                            format!("{name} {:.3}", d.as_secs_f64() * 1e3 / steps as f64)
                        })
                        .collect();
                    println!(
                        "{:>9} {:>7} {:>3} {:>9} {:>8.3} {:>10.1} {:>6.1} {:>9.2} {:>7.1} {:>9.2} {:>+8.2}%  {}",
                        np,
                        name,
                        threads,
                        format!("{gx}x{gy}"),
                        ms,
                        1e3 / ms,
                        iters as f64 / steps as f64,
                        np as f64 / ms / 1e3,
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
