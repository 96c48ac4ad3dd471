//! One SPH substep (neighbour search, density, pressure, viscosity, walls) on a
//! dam-break block, at 1k–200k particles, both solvers, 1 and 2 threads.
//! Prints bytes per particle beside criterion's timings.

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec2;
use std::time::Duration;

fn dam_break(n: usize, solver: PressureSolver) -> SphSolver {
    // A 2 m × 1 m block in a 4 m × 2 m box.
    let s = (2.0 / n as f32).sqrt();
    let p = SphParams {
        solver,
        particle_spacing: s,
        smoothing_radius: if solver == PressureSolver::Clavet {
            2.5 * s
        } else {
            2.0 * s
        },
        ..Default::default()
    };
    let mut sph = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(4.0, 2.0))),
    )
    .unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(2.0, 1.0), Vec2::ZERO);
    // Let the block collapse for 0.2 s first (adaptive substeps): a moving,
    // splashing fluid's neighbour pattern is irregular, and a fresh lattice
    // flatters both caches and branch prediction.
    for _ in 0..12 {
        let _ = sph.step(1.0 / 60.0);
    }
    sph
}

fn bench(c: &mut Criterion) {
    let sizes: Vec<usize> = std::env::var("SPH_BENCH_SIZES")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or(vec![1_000, 10_000, 50_000, 200_000]);
    for solver in [PressureSolver::Clavet, PressureSolver::Incompressible] {
        let mut g = c.benchmark_group(format!("sph_substep/{solver:?}"));
        g.sample_size(10)
            .measurement_time(Duration::from_secs(3))
            .warm_up_time(Duration::from_millis(500));
        for &n in &sizes {
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut sph = pool.install(|| dam_break(n, solver));
                let count = sph.particles.len();
                eprintln!(
                    "{solver:?} n={count} threads={threads}: {:.1} bytes/particle",
                    sph.memory_bytes() as f64 / count as f64
                );
                g.throughput(Throughput::Elements(count as u64));
                g.bench_with_input(
                    BenchmarkId::new(format!("{threads}t"), count),
                    &count,
                    |b, _| {
                        b.iter(|| pool.install(|| sph.substep(2e-4)));
                    },
                );
            }
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
