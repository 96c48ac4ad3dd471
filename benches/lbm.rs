//! LBM throughput: MLUPS (million lattice-node updates per second) of one
//! full step (ghost sync, fused stream–collide, measurements) for NS-BGK,
//! NS-TRT and shallow water at 64² … 2048², 1 and 2 threads, beside the
//! machine's memory bandwidth measured in the same run by a plain copy over
//! buffers as large as the lattice's populations, and the roofline
//! `bandwidth / 72 B` per node update (9 f32 read + 9 written).
//!
//! Steps run as the plugin runs them: in batches ([`LbmSolver::advance`],
//! here of 10 steps) whose last step writes the macroscopic fields (ρ, u)
//! for drawing; a second column times single `step()` calls, each writing
//! them (12 more bytes per node).
//!
//! Last, the shallow-water wet/dry front's cost on a dry-bed collapse.
//!
//! `cargo bench --bench lbm` (sizes: `LBM_BENCH_SIZES=64,256,1024,2048`;
//! `LBM_BENCH_MODELS=ns_bgk,ns_trt,swe`, `LBM_BENCH_THREADS=1,2`).

use bevy_fluid::core::lbm::{
    Collision, LbmEdge, LbmModel, LbmParams, LbmSolver, LbmStage, ShallowWater,
};
use glam::Vec2;
use std::time::Instant;

/// Steps per `advance` batch (the fields are written by the last).
const BATCH: usize = 10;

fn params(n: usize, kind: &str) -> LbmParams {
    let mut p = LbmParams {
        width: n,
        height: n,
        spacing: 0.05,
        time_step: 0.016,
        tau: 0.6,
        edges: [LbmEdge::Periodic; 4],
        initial_velocity: Vec2::new(0.3, 0.1),
        ..Default::default()
    };
    match kind {
        "ns_bgk" => {}
        "ns_trt" => p.collision = Collision::TRT,
        _ => {
            p.model = LbmModel::ShallowWater(ShallowWater {
                manning: 0.025,
                bed_slope: Vec2::new(-0.005, 0.0),
                ..Default::default()
            });
            p.initial_value = 0.1;
            p.smagorinsky = 0.18;
        }
    }
    p
}

/// Copy bandwidth (GB/s, read + write bytes) over two buffers of `bytes`.
fn copy_bandwidth(bytes: usize, threads: usize) -> f64 {
    use rayon::prelude::*;
    let n = bytes / 4;
    let a = vec![1.0f32; n];
    let mut b = vec![0.0f32; n];
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let reps = (2_000_000_000 / bytes.max(1)).clamp(3, 2000);
    let mut best = f64::INFINITY;
    // Chunks of 64–256 KiB split the copy between the threads; all repetitions
    // run inside one `install` (entering the pool per copy dominated the
    // time of the small buffers).
    let chunk = (n / threads).clamp(1 << 14, 1 << 16);
    for _ in 0..3 {
        let t = pool.install(|| {
            let t = Instant::now();
            for _ in 0..reps {
                b.par_chunks_mut(chunk)
                    .zip(a.par_chunks(chunk))
                    .for_each(|(d, s)| d.copy_from_slice(s));
                std::hint::black_box(&mut b);
            }
            t.elapsed()
        });
        best = best.min(t.as_secs_f64() / reps as f64);
    }
    2.0 * bytes as f64 / best / 1e9
}

fn main() {
    if std::env::args().any(|a| a == "--test" || a == "--list") {
        return;
    }
    let list = |var: &str, all: &str| -> Vec<String> {
        std::env::var(var)
            .unwrap_or(all.into())
            .split(',')
            .map(str::to_string)
            .collect()
    };
    let numbers = |var: &str, all: &str| -> Vec<usize> {
        list(var, all)
            .iter()
            .filter_map(|t| t.parse().ok())
            .collect()
    };
    let sizes = numbers("LBM_BENCH_SIZES", "64,256,1024,2048");
    let models = list("LBM_BENCH_MODELS", "ns_bgk,ns_trt,swe");
    let thread_counts = numbers("LBM_BENCH_THREADS", "1,2");
    println!(
        "| model | lattice | threads | ms/step | MLUPS | MLUPS, ρ/u every step | copy GB/s | roofline MLUPS | % of roofline | bytes/node |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &sizes {
        let pop_bytes = n * n * 9 * 4;
        for &threads in &thread_counts {
            let bw = copy_bandwidth(pop_bytes, threads);
            let roof = bw * 1e9 / 72.0 / 1e6;
            for kind in models.iter().map(String::as_str) {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut s = pool.install(|| LbmSolver::new(params(n, kind), Vec2::ZERO).unwrap());
                // Enough steps for ~1 s of work per measurement.
                let steps = (20_000_000 / (n * n)).clamp(5, 20_000);
                pool.install(|| {
                    for _ in 0..steps.min(50) {
                        s.step().unwrap();
                    }
                });
                let steps = steps.div_ceil(BATCH) * BATCH;
                let (mut best, mut single) = (f64::INFINITY, f64::INFINITY);
                for _ in 0..3 {
                    let t = Instant::now();
                    pool.install(|| {
                        for _ in 0..steps / BATCH {
                            s.advance(BATCH as u32).unwrap();
                        }
                    });
                    best = best.min(t.elapsed().as_secs_f64() / steps as f64);
                    let t = Instant::now();
                    pool.install(|| {
                        for _ in 0..steps {
                            s.step().unwrap();
                        }
                    });
                    single = single.min(t.elapsed().as_secs_f64() / steps as f64);
                }
                let mlups = (n * n) as f64 / best / 1e6;
                println!(
                    "| {kind} | {n}² | {threads} | {:.3} | {mlups:.1} | {:.1} | {bw:.1} | {roof:.0} | {:.0} % | {:.0} |",
                    best * 1e3,
                    (n * n) as f64 / single / 1e6,
                    100.0 * mlups / roof,
                    s.memory_bytes() as f64 / (n * n) as f64
                );
            }
        }
    }
    // The coursework's lattice.
    let p = LbmParams {
        width: 65,
        height: 193,
        spacing: 0.05,
        time_step: 0.016,
        tau: 0.51,
        smagorinsky: 0.18,
        model: LbmModel::ShallowWater(ShallowWater {
            manning: 0.025,
            bed_slope: Vec2::new(-0.005, 0.0),
            ..Default::default()
        }),
        initial_value: 0.1,
        edges: [
            LbmEdge::Periodic,
            LbmEdge::Periodic,
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    };
    for &threads in &thread_counts {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
        let t = Instant::now();
        let steps = 5000;
        pool.install(|| {
            for _ in 0..steps {
                s.step().unwrap();
            }
        });
        let dt = t.elapsed().as_secs_f64() / steps as f64;
        println!(
            "coursework SWE 65×193, {threads} thread(s): {:.1} steps/s ({:.3} ms/step, {:.1} MLUPS)",
            1.0 / dt,
            dt * 1e3,
            65.0 * 193.0 / dt / 1e6
        );
    }
    front(&thread_counts);
}

/// The wet/dry front's cost: a 512² closed basin, a column of water
/// collapsing onto a dry bed (`front_depth` 0.2 h₀), 200 steps; prints the
/// mean step time, the front stage's share and the nodes it advanced.
fn front(thread_counts: &[usize]) {
    let (n, h0) = (512usize, 0.005f32);
    let p = LbmParams {
        width: n,
        height: n,
        spacing: 0.025,
        time_step: 0.01,
        tau: 0.51,
        smagorinsky: 0.3,
        collision: Collision::TRT,
        model: LbmModel::ShallowWater(ShallowWater {
            front_depth: 0.2 * h0,
            ..Default::default()
        }),
        initial_value: h0,
        edges: [LbmEdge::WALL; 4],
        ..Default::default()
    };
    let mid = Vec2::splat(n as f32 * 0.025 / 2.0);
    for &threads in thread_counts {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
        s.init_with(|x| (if (x - mid).length() < 2.0 { h0 } else { 0.0 }, Vec2::ZERO));
        let steps = 200;
        s.begin_update();
        let t = Instant::now();
        pool.install(|| {
            for _ in 0..steps {
                s.step().unwrap();
            }
        });
        let dt = t.elapsed().as_secs_f64() / steps as f64;
        let front = s.timers().get(LbmStage::Front).as_secs_f64() / steps as f64;
        let shallow = (0..n)
            .flat_map(|y| (0..n).map(move |x| (x, y)))
            .filter(|&(x, y)| s.node(x, y).0 < 0.2 * h0)
            .count();
        println!(
            "dry-bed collapse 512² with the wet/dry front, {threads} thread(s): {:.3} ms/step ({:.1} MLUPS), front stage {:.3} ms ({:.0} %), {} of {} nodes finite-volume at the end",
            dt * 1e3,
            (n * n) as f64 / dt / 1e6,
            front * 1e3,
            100.0 * front / dt,
            shallow,
            n * n
        );
    }
}
