//! FLIP physics: the projection's divergence, volume conservation, the
//! standing-wave period, a tank at rest, PIC vs FLIP dissipation, the
//! default CFL on a collapsing column, fast walls, determinism and parameter
//! validation. Figures are printed (`--nocapture`).

use bevy_fluid::core::boundary::{Boundaries, Collider, Contact, DomainBox};
use bevy_fluid::core::flip::{
    Container, FlipParams, FlipPressure, FlipSolver, Transfer, TransferKernel,
};
use glam::Vec2;
use parry2d::math::Pose;
use parry2d::shape::SharedShape;

fn solver(min: Vec2, max: Vec2, params: FlipParams) -> FlipSolver {
    FlipSolver::new(params, Boundaries::new(DomainBox::closed(min, max))).unwrap()
}

/// Height below which a circle of radius `r` centred at 0 holds `fraction` of its area.
fn fill_level(r: f32, fraction: f32) -> f32 {
    let area = |y: f32| {
        // Area of the circle below y.
        let d = (y + r).clamp(0.0, 2.0 * r);
        let a = r - d;
        r * r * (a / r).acos() - a * (2.0 * r * d - d * d).max(0.0).sqrt()
    };
    let target = fraction * std::f32::consts::PI * r * r;
    let (mut lo, mut hi) = (-r, r);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if area(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

fn slosh(params: FlipParams, r: f32) -> FlipSolver {
    let p = FlipParams {
        container: Container::Circle {
            centre: Vec2::ZERO,
            radius: r,
        },
        ..params
    };
    let mut s = solver(Vec2::splat(-r), Vec2::splat(r), p);
    let top = fill_level(r, 2.0 / 3.0);
    s.fill_rect(Vec2::splat(-r), Vec2::new(r, top), Vec2::new(1.0, 0.0));
    s
}

#[test]
fn pcg_projection_reaches_the_requested_divergence() {
    let p = FlipParams {
        cell_size: 1.0 / 64.0,
        pressure: FlipPressure::Pcg,
        tolerance: 1e-6,
        max_iterations: 2000,
        ..Default::default()
    };
    let mut s = solver(Vec2::ZERO, Vec2::ONE, p);
    s.fill_rect(Vec2::ZERO, Vec2::new(0.4, 0.8), Vec2::ZERO);
    let mut worst: f64 = 0.0;
    for _ in 0..60 {
        s.step(1.0 / 60.0).unwrap();
        assert!(s.stats.residual <= 1e-6, "residual {}", s.stats.residual);
        worst = worst.max(s.stats.divergence);
    }
    println!(
        "PCG tol 1e-6: worst relative L2 divergence {worst:.2e}, last {} iterations",
        s.stats.pressure_iterations
    );
    assert!(worst <= 1e-6, "divergence after projection {worst:e}");
    // Jacobi with the coursework's 15 sweeps leaves far more.
    let mut j = solver(
        Vec2::ZERO,
        Vec2::ONE,
        FlipParams {
            pressure: FlipPressure::Jacobi,
            ..p
        },
    );
    j.fill_rect(Vec2::ZERO, Vec2::new(0.4, 0.8), Vec2::ZERO);
    j.step(1.0 / 60.0).unwrap();
    println!("Jacobi 15: relative divergence {:.2e}", j.stats.divergence);
    assert!(j.stats.divergence > 1e-3);
}

#[test]
fn sor_holds_a_deep_fluid_better_than_jacobi_at_equal_sweeps() {
    // The 50k sloshing container (150 cells deep) with the coursework's
    // settings: 40 warm-started sweeps of either, 2 s.
    let run = |pressure: FlipPressure| {
        let p = FlipParams {
            cell_size: 0.013,
            pressure,
            jacobi_iterations: 40,
            sor_iterations: 40,
            ..FlipParams::coursework()
        };
        let mut s = slosh(p, 1.0);
        let mut worst: f64 = 0.0;
        for _ in 0..120 {
            s.step(1.0 / 60.0).unwrap();
            worst = worst.max(-s.stats.volume_drift);
        }
        assert_eq!(s.particles.nonfinite(), 0);
        (worst, s.stats.kinetic_energy)
    };
    let (jac, ke_j) = run(FlipPressure::Jacobi);
    let (sor, ke_s) = run(FlipPressure::Sor);
    println!(
        "deep slosh, 2 s, 40 sweeps: volume lost at worst Jacobi {:.1}% (KE {ke_j:.0} J/m), SOR ω 1.8 {:.1}% (KE {ke_s:.0} J/m)",
        jac * 100.0,
        sor * 100.0
    );
    assert!(sor < 0.5 * jac, "SOR {sor} vs Jacobi {jac}");
}

#[test]
fn closed_container_keeps_its_volume_over_20_s() {
    let r = 0.5;
    let base = FlipParams {
        cell_size: 0.02,
        ..Default::default()
    };
    let run = |params: FlipParams| {
        let mut s = slosh(params, r);
        let n = s.particles.len();
        let mut worst: f64 = 0.0;
        for _ in 0..1200 {
            s.step(1.0 / 60.0).unwrap();
            worst = worst.max(s.stats.volume_drift.abs());
        }
        assert_eq!(s.particles.len(), n, "particles lost");
        assert_eq!(s.particles.nonfinite(), 0);
        (worst, s.stats.volume_drift, n)
    };
    let (on, on_end, n) = run(base);
    let (off, off_end, _) = run(FlipParams {
        density_correction: false,
        ..base
    });
    println!(
        "{n} particles, 20 s: |volume drift| max {:.2}% (end {:+.2}%) with correction, {:.2}% (end {:+.2}%) without",
        on * 100.0,
        on_end * 100.0,
        off * 100.0,
        off_end * 100.0
    );
    assert!(on <= 0.02, "volume drift {on}");
}

#[test]
fn a_collapsing_column_at_the_default_cfl_takes_fewer_substeps_and_keeps_its_volume() {
    // A 0.6 × 0.8 m column collapsing in a 2 × 1 m tank (h = 1/64 m): the
    // front reaches √(2gH) ≈ 4 m/s, over 4 cells per 1/60 s update, so the
    // CFL bound decides the substeps. 3 s at the default against Bridson's
    // CFL 5: the projection still meets its tolerance after every substep,
    // no particle is lost or leaves the tank.
    let run = |cfl: f32| {
        let p = FlipParams {
            cell_size: 1.0 / 64.0,
            separation: 1.0,
            cfl,
            ..Default::default()
        };
        let mut s = solver(Vec2::ZERO, Vec2::new(2.0, 1.0), p);
        s.fill_rect(Vec2::ZERO, Vec2::new(0.6, 0.8), Vec2::ZERO);
        let n = s.particles.len();
        let (mut worst, mut divergence, mut substeps) = (0.0f64, 0.0f64, 0);
        for _ in 0..180 {
            s.step(1.0 / 60.0).unwrap();
            worst = worst.max(s.stats.volume_drift.abs());
            divergence = divergence.max(s.stats.divergence);
            substeps += s.stats.substeps;
            assert!(s.stats.max_cfl <= cfl + 1e-3, "{} cells", s.stats.max_cfl);
        }
        assert_eq!(s.particles.len(), n, "particles lost");
        assert_eq!(s.particles.nonfinite(), 0);
        let inside = s
            .particles
            .pos
            .iter()
            .all(|p| p.x > 0.0 && p.y > 0.0 && p.x < 2.0 && p.y < 1.0);
        assert!(inside, "a particle left the tank");
        (worst, divergence, substeps, n)
    };
    let default = FlipParams::default().cfl;
    let (w5, d5, n5, n) = run(5.0);
    let (w, d, sub, _) = run(default);
    println!(
        "collapsing column, {n} particles, 3 s: CFL 5: {n5} substeps, |volume drift| max {:.2}%, divergence ≤ {d5:.1e}; CFL {default}: {sub} substeps, {:.2}%, ≤ {d:.1e}",
        w5 * 100.0,
        w * 100.0
    );
    assert!(
        sub * 10 <= n5 * 9,
        "{sub} substeps at CFL {default} against {n5} at 5"
    );
    // What the longer substeps cost: the volume correction runs once per
    // substep, so the worst drift of the collapse grows (documented bound:
    // one percentage point over CFL 5).
    assert!(w <= w5 + 0.01, "volume drift {w} (CFL 5: {w5})");
    let tol = FlipParams::default().tolerance as f64;
    assert!(d <= tol && d5 <= tol, "divergence {d} / {d5} over {tol}");
}

/// Horizontal centre of mass; its zero crossings give the sloshing period.
fn centre_x(s: &FlipSolver) -> f64 {
    let p = &s.particles.pos;
    p.iter().map(|q| q.x as f64).sum::<f64>() / p.len() as f64
}

fn wave_params() -> FlipParams {
    FlipParams {
        cell_size: 1.0 / 64.0,
        tolerance: 1e-5,
        ..Default::default()
    }
}

/// Tank 1 m × 1 m, water 0.5 m deep with the surface `η = a cos(πx)`, a = 5 cm.
fn wave_tank(p: FlipParams) -> FlipSolver {
    let mut s = solver(Vec2::ZERO, Vec2::new(1.0, 1.0), p);
    let k = std::f32::consts::PI;
    s.fill_where(Vec2::ZERO, Vec2::ONE, Vec2::ZERO, |q| {
        q.y < 0.5 + 0.05 * (k * q.x).cos()
    });
    s
}

/// The same tank with a flat surface (the wave's rest state).
fn wave_tank_flat(p: FlipParams) -> FlipSolver {
    let mut s = solver(Vec2::ZERO, Vec2::new(1.0, 1.0), p);
    s.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.5), Vec2::ZERO);
    s
}

/// The standing wave's measured period against ω² = g k tanh(kh): the
/// relative error, from 10 zero crossings of the centre of mass.
fn wave_period_error(p: FlipParams) -> f64 {
    // Tank L = 1 m, depth H = 0.5 m, mode 1 (k = π/L), amplitude 5 cm (ka = 0.157,
    // the validation setup of `validation-and-limits.md` §5 scaled ×10; its third-order
    // frequency shift is −0.24 %).
    let (l, depth) = (1.0f32, 0.5f32);
    let k = std::f32::consts::PI / l;
    let g = 9.81f32;
    let omega = (g * k * (k * depth).tanh()).sqrt();
    let period = 2.0 * std::f32::consts::PI / omega;
    let mut s = wave_tank(p);
    let dt = 1.0 / 120.0;
    let mean = l as f64 * 0.5;
    let mut crossings = Vec::new();
    let mut prev = centre_x(&s) - mean;
    let mut t = 0.0f64;
    while crossings.len() < 11 && t < 12.0 * period as f64 {
        s.step(dt).unwrap();
        t += dt as f64;
        let x = centre_x(&s) - mean;
        if std::env::var("FLIP_DEBUG").is_ok() && (t * 120.0).round() as i64 % 6 == 0 {
            eprintln!("t {t:.3} x {x:+.6} n {}", s.particles.len());
        }
        if prev != 0.0 && (x > 0.0) != (prev > 0.0) {
            // Linear interpolation of the crossing time.
            crossings.push(t - dt as f64 * x / (x - prev));
        }
        prev = x;
    }
    assert!(crossings.len() >= 11, "only {} crossings", crossings.len());
    // 10 half periods between the first and the 11th crossing.
    let measured = (crossings[10] - crossings[0]) / 5.0;
    let err = (measured / period as f64 - 1.0).abs();
    println!(
        "standing wave{}: T = {measured:.4} s, theory {period:.4} s (ω² = gk tanh kh), error {:.2}%",
        if p.ghost_fluid { " (ghost fluid)" } else { "" },
        err * 100.0
    );
    err
}

#[test]
fn standing_wave_period_matches_linear_theory() {
    let err = wave_period_error(wave_params());
    assert!(err <= 0.03, "period error {err}");
}

#[test]
fn ghost_fluid_surface_holds_the_wave_period_within_1_percent() {
    // The surface between the cell centres removes the first-order error of
    // `p = 0` at the air centres (2.85 % on this grid): measured 0.61 %.
    let p = FlipParams {
        ghost_fluid: true,
        ..wave_params()
    };
    let err = wave_period_error(p);
    assert!(err <= 0.01, "period error {err}");
}

#[test]
fn tank_at_rest_stays_at_rest() {
    let depth = 0.5f32;
    // With the ghost-fluid surface too: any θ gives a hydrostatic balance.
    for (pressure, ghost_fluid) in [
        (FlipPressure::Pcg, false),
        (FlipPressure::Pcg, true),
        (FlipPressure::Jacobi, false),
    ] {
        let p = FlipParams {
            cell_size: 1.0 / 64.0,
            pressure,
            ghost_fluid,
            jacobi_iterations: 200,
            tolerance: 1e-6,
            ..Default::default()
        };
        let mut s = solver(Vec2::ZERO, Vec2::new(1.0, 1.0), p);
        s.fill_rect(Vec2::ZERO, Vec2::new(1.0, depth), Vec2::ZERO);
        let limit = 1e-3 * (9.81 * depth).sqrt();
        let mut worst = 0.0f32;
        for _ in 0..300 {
            s.step(1.0 / 60.0).unwrap();
            worst = worst.max(s.stats.max_speed);
        }
        println!(
            "{pressure:?}{}: max speed over 5 s {worst:.2e} m/s (limit {limit:.2e})",
            if ghost_fluid { " (ghost fluid)" } else { "" }
        );
        // Jacobi (a fixed sweep count) is reported, not held to the bound.
        if pressure == FlipPressure::Pcg {
            assert!(
                s.stats.max_speed < limit,
                "{pressure:?}: {}",
                s.stats.max_speed
            );
        }
    }
}

fn energy(s: &FlipSolver) -> f64 {
    s.stats.kinetic_energy + s.stats.potential_energy
}

#[test]
fn pic_dissipates_more_than_flip() {
    // The standing wave of the period test: mechanical energy lost over 3 s,
    // relative to the wave's initial potential energy above the flat state.
    let run = |flipness: f32| {
        let p = FlipParams {
            flipness,
            ..wave_params()
        };
        let mut s = wave_tank(p);
        s.step(1.0 / 120.0).unwrap();
        let e0 = energy(&s);
        let mut flat = wave_tank_flat(p);
        flat.step(1.0 / 120.0).unwrap();
        let wave = e0 - energy(&flat);
        for _ in 0..360 {
            s.step(1.0 / 120.0).unwrap();
        }
        (e0 - energy(&s)) / wave
    };
    let pic = run(0.0);
    let flip = run(0.95);
    println!("standing wave, 3 s: energy lost / wave energy: PIC {pic:.3}, FLIP 0.95 {flip:.3}");
    assert!(pic > 1.5 * flip, "PIC {pic} vs FLIP {flip}");
}

#[test]
fn no_transfer_gains_energy_while_sloshing() {
    // Mechanical energy may only fall (numerical dissipation, wall impacts);
    // allowed rise: 2 % of the initial kinetic energy.
    for (transfer, kernel) in [
        (Transfer::PicFlip, TransferKernel::Linear),
        (Transfer::PicFlip, TransferKernel::Quadratic),
        (Transfer::Apic, TransferKernel::Linear),
        (Transfer::Apic, TransferKernel::Quadratic),
    ] {
        let p = FlipParams {
            cell_size: 0.02,
            transfer,
            kernel,
            ..Default::default()
        };
        let mut s = slosh(p, 0.5);
        s.step(1.0 / 60.0).unwrap();
        let (e0, ke0) = (energy(&s), s.stats.kinetic_energy);
        let mut worst = f64::MIN;
        for _ in 0..120 {
            s.step(1.0 / 60.0).unwrap();
            worst = worst.max(energy(&s) - e0);
        }
        println!(
            "{transfer:?} {kernel:?}: largest energy rise {:+.2}% of KE0, lost after 2 s {:.1}%",
            100.0 * worst / ke0,
            100.0 * (e0 - energy(&s)) / ke0
        );
        assert!(
            worst <= 0.02 * ke0,
            "{transfer:?} {kernel:?} gained {worst} J/m"
        );
    }
}

#[test]
fn fast_wall_never_holds_particles_and_count_is_kept() {
    let p = FlipParams {
        cell_size: 1.0 / 48.0,
        ..Default::default()
    };
    let mut s = solver(Vec2::ZERO, Vec2::new(1.0, 1.0), p);
    s.fill_rect(Vec2::ZERO, Vec2::new(1.0, 0.5), Vec2::ZERO);
    let n = s.particles.len();
    // A paddle 0.1 cells thick swept back and forth at up to 20 m/s.
    let thin = SharedShape::cuboid(0.05 * p.cell_size, 0.2);
    let pose_at = |x: f32| Pose::new(Vec2::new(x, 0.25), 0.3);
    s.boundaries
        .colliders
        .push(Collider::new(thin, pose_at(0.1), Contact::default()));
    let dt = 1.0 / 60.0;
    for step in 0..180 {
        let x = 0.5 + 0.4 * (step as f32 * 0.35).sin();
        s.boundaries.colliders[0].move_to(pose_at(x));
        s.step(dt).unwrap();
        let inside = s
            .particles
            .pos
            .iter()
            .filter(|&&q| s.boundaries.inside_count(q) > 0)
            .count();
        assert_eq!(inside, 0, "step {step}: {inside} particles inside the wall");
        assert_eq!(s.particles.len(), n, "step {step}: particle count changed");
    }
    assert_eq!(s.particles.nonfinite(), 0);
}

fn run_threads(
    threads: usize,
    transfer: Transfer,
    kernel: TransferKernel,
    pressure: FlipPressure,
) -> Vec<(u32, Vec2, Vec2)> {
    let p = FlipParams {
        cell_size: 0.025,
        transfer,
        kernel,
        pressure,
        ..Default::default()
    };
    run_threads_at(threads, 90, p)
}

/// `updates` of the slosh with a moving ball and the pointer, `p` with a
/// little viscosity, on `threads` threads.
fn run_threads_at(threads: usize, updates: usize, p: FlipParams) -> Vec<(u32, Vec2, Vec2)> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let p = FlipParams {
            viscosity: 1e-3,
            ..p
        };
        let mut s = slosh(p, 0.5);
        s.boundaries.colliders.push(Collider::new(
            SharedShape::ball(0.08),
            Pose::from_translation(Vec2::new(-0.2, -0.2)),
            Contact::default(),
        ));
        for step in 0..updates {
            s.boundaries.colliders[0].move_to(Pose::from_translation(Vec2::new(
                -0.2 + 0.005 * step as f32,
                -0.2,
            )));
            s.set_pointer(Some(bevy_fluid::core::flip::Pointer {
                position: Vec2::new(0.1, -0.1),
                velocity: Vec2::new(0.0, 2.0),
            }));
            s.step(1.0 / 60.0).unwrap();
        }
        let mut out: Vec<_> = (0..s.particles.len())
            .map(|i| (s.particles.id[i], s.particles.pos[i], s.particles.vel[i]))
            .collect();
        out.sort_by_key(|e| e.0);
        out
    })
}

fn assert_same(a: &[(u32, Vec2, Vec2)], b: &[(u32, Vec2, Vec2)]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.0, y.0);
        assert_eq!(
            x.1.to_array().map(f32::to_bits),
            y.1.to_array().map(f32::to_bits)
        );
        assert_eq!(
            x.2.to_array().map(f32::to_bits),
            y.2.to_array().map(f32::to_bits)
        );
    }
}

#[test]
fn multigrid_and_separation_are_bit_identical_on_one_and_two_threads() {
    // 105 × 105 cells: the fine level's red-black sweeps, residuals and
    // transfers run in parallel bands; the separation push on ~23k particles;
    // with and without the ghost-fluid surface.
    for ghost_fluid in [false, true] {
        let p = FlipParams {
            cell_size: 0.0095,
            separation: 1.0,
            pressure: FlipPressure::Multigrid,
            ghost_fluid,
            ..Default::default()
        };
        let run = |threads| run_threads_at(threads, 20, p);
        assert_same(&run(1), &run(2));
    }
}

#[test]
fn bit_identical_for_one_and_two_threads() {
    for (t, k, pr) in [
        (
            Transfer::PicFlip,
            TransferKernel::Linear,
            FlipPressure::Multigrid,
        ),
        (Transfer::PicFlip, TransferKernel::Linear, FlipPressure::Pcg),
        (Transfer::Apic, TransferKernel::Quadratic, FlipPressure::Pcg),
        (Transfer::PicFlip, TransferKernel::Linear, FlipPressure::Sor),
        (
            Transfer::PicFlip,
            TransferKernel::Linear,
            FlipPressure::Jacobi,
        ),
    ] {
        assert_same(&run_threads(1, t, k, pr), &run_threads(2, t, k, pr));
    }
    // The cheapest preset: forward Euler riding on g2p's pass.
    let fast = FlipParams {
        cell_size: 0.025,
        ..FlipParams::fast()
    };
    assert_same(&run_threads_at(1, 90, fast), &run_threads_at(2, 90, fast));
}

#[test]
fn invalid_parameters_are_rejected_with_the_field() {
    let ok = FlipParams::default();
    let cases: Vec<(FlipParams, &str)> = vec![
        (
            FlipParams {
                cell_size: -0.1,
                ..ok
            },
            "cell_size",
        ),
        (
            FlipParams {
                cell_size: f32::NAN,
                ..ok
            },
            "cell_size",
        ),
        (
            FlipParams {
                flipness: 1.5,
                ..ok
            },
            "flipness",
        ),
        (
            FlipParams {
                particles_per_cell: 3,
                ..ok
            },
            "particles_per_cell",
        ),
        (
            // A square, but too few to hold the volume.
            FlipParams {
                particles_per_cell: 1,
                ..ok
            },
            "particles_per_cell",
        ),
        (
            FlipParams {
                tolerance: 0.0,
                ..ok
            },
            "tolerance",
        ),
        (
            FlipParams {
                viscosity: -1.0,
                ..ok
            },
            "viscosity",
        ),
        (
            FlipParams {
                jacobi_iterations: 0,
                ..ok
            },
            "jacobi_iterations",
        ),
        (FlipParams { cfl: 0.0, ..ok }, "cfl"),
        (
            FlipParams {
                sor_omega: 2.0,
                ..ok
            },
            "sor_omega",
        ),
        (
            FlipParams {
                container: Container::Circle {
                    centre: Vec2::ZERO,
                    radius: 0.01,
                },
                ..ok
            },
            "container.radius",
        ),
    ];
    for (p, field) in cases {
        let e = FlipSolver::new(p, Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::ONE)))
            .err()
            .unwrap_or_else(|| panic!("{field} accepted"));
        assert_eq!(e.field, field, "{e}");
        assert!(!e.expected.is_empty());
    }
    // A grid too coarse for the domain, and an empty domain.
    let e = FlipSolver::new(
        FlipParams {
            cell_size: 0.5,
            ..ok
        },
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::ONE)),
    )
    .err()
    .unwrap();
    assert_eq!(e.field, "cell_size");
    assert!(FlipSolver::new(ok, Boundaries::new(DomainBox::closed(Vec2::ONE, Vec2::ONE))).is_err());
    let mut s = solver(Vec2::ZERO, Vec2::ONE, ok);
    assert_eq!(s.step(-1.0).unwrap_err().field, "dt");
    assert_eq!(s.step(f32::NAN).unwrap_err().field, "dt");
}

#[test]
fn huge_time_step_is_substepped() {
    // The default, and the fast preset (its Euler advection rides on G2P).
    for p in [FlipParams::default(), FlipParams::fast()] {
        let mut s = solver(Vec2::ZERO, Vec2::ONE, p);
        s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.7), Vec2::ZERO);
        for _ in 0..10 {
            s.step(0.25).unwrap();
            // The CFL bound the parameters ask for is honoured.
            let cfl = s.params().cfl;
            assert!(s.stats.max_cfl <= cfl + 1e-3 || s.stats.substeps_capped);
        }
        assert_eq!(s.particles.nonfinite(), 0);
        assert!(s.stats.substeps > 1, "{}", s.stats.substeps);
    }
}

/// The first projection of a dam break (a block 0.5 × 0.8 of a 1 m box) on
/// an `n × n` grid: iterations to a relative residual of 1e-6, and the residual.
fn dam_break_first_solve(n: usize, pressure: FlipPressure) -> (u32, f64) {
    let p = FlipParams {
        cell_size: 1.0 / n as f32,
        pressure,
        tolerance: 1e-6,
        max_iterations: 5000,
        ..Default::default()
    };
    let mut s = solver(Vec2::ZERO, Vec2::ONE, p);
    s.fill_rect(Vec2::ZERO, Vec2::new(0.5, 0.8), Vec2::ZERO);
    // One substep from rest: the solve starts cold.
    s.step(0.004).unwrap();
    assert_eq!(s.stats.substeps, 1);
    (s.stats.pressure_iterations, s.stats.residual)
}

#[test]
fn multigrid_iterations_hardly_grow_with_the_grid() {
    let (m64, r64) = dam_break_first_solve(64, FlipPressure::Multigrid);
    let (m256, r256) = dam_break_first_solve(256, FlipPressure::Multigrid);
    let (c64, _) = dam_break_first_solve(64, FlipPressure::Pcg);
    let (c256, _) = dam_break_first_solve(256, FlipPressure::Pcg);
    println!(
        "dam break, cold solve to 1e-6: multigrid-PCG {m64} (64²) → {m256} (256²) iterations, MIC(0)-PCG {c64} → {c256}"
    );
    assert!(r64 <= 1e-6 && r256 <= 1e-6, "residuals {r64:e} {r256:e}");
    assert!(m256 < 2 * m64, "multigrid {m64} → {m256}");
    assert!(m256 <= 40, "{m256} iterations at 256²");
}

/// The FLIP parameters of a shipped scene.
fn scene_flip_params(path: &str) -> FlipParams {
    let scene = bevy_fluid::prelude::FluidScene::load(path).unwrap();
    let bevy_fluid::SolverKind::Flip(p) = scene.solver else {
        panic!("{path}: not a FLIP scene");
    };
    p
}

#[test]
fn the_shipped_fast_scenes_are_the_cheapest_preset() {
    // The benchmark scenes and the test below run the same setting: each
    // scene's own size and flow on top of the preset, every other field
    // the preset's.
    let slosh = FlipParams {
        cell_size: 0.013,
        particles_per_cell: 4,
        flipness: 0.96,
        container: Container::Circle {
            centre: Vec2::ZERO,
            radius: 1.0,
        },
        ..FlipParams::fast()
    };
    let dam = FlipParams {
        cell_size: 0.02165,
        particles_per_cell: 4,
        flipness: 0.9,
        ..FlipParams::fast()
    };
    for (path, expected) in [
        ("assets/scenes/flip_slosh_50k_fast.ron", slosh),
        ("assets/scenes/flip_dam_break_tmp_fast.ron", dam),
    ] {
        assert_eq!(scene_flip_params(path), expected, "{path}");
    }
}

#[test]
fn cheapest_setting_holds_the_volume_over_10_s() {
    // The cheapest setting (`FlipParams::fast`, the shipped fast scene's):
    // two multigrid-PCG iterations per projection, one correction V-cycle,
    // Euler advection, no separation; 10 s of sloshing.
    let p = FlipParams {
        cell_size: 0.02,
        flipness: 0.96,
        ..FlipParams::fast()
    };
    let mut s = slosh(p, 0.5);
    let mut worst: f64 = 0.0;
    for _ in 0..600 {
        s.step(1.0 / 60.0).unwrap();
        worst = worst.max(s.stats.volume_drift.abs());
    }
    println!(
        "fast setting, {} particles, 10 s: |volume drift| max {:.2}% (end {:.2}%)",
        s.particles.len(),
        worst * 100.0,
        s.stats.volume_drift * 100.0
    );
    assert_eq!(s.particles.nonfinite(), 0);
    assert!(worst <= 0.02, "volume drift {worst}");
}

#[test]
fn a_thrown_blob_follows_its_ballistic_path() {
    // A 5 × 5-cell blob thrown at 6.7 m/s moves 5.6 cells per update (one
    // substep at CFL 10): its RK2 midpoints land beyond the two extrapolated
    // layers ahead of it, where the faces hold no flow. In free fall the
    // pressure is zero, so the centroid must fly as a point: x exactly, y
    // with the first-order offset of gravity applied before the move
    // (n g dt² / 2 after n updates).
    let (h, dt, n) = (0.02f32, 1.0 / 60.0f32, 20);
    let (v0, c0) = (Vec2::new(6.0, 3.0), Vec2::new(0.35, 3.05));
    for (name, p) in [
        ("default", FlipParams::default()),
        ("fast", FlipParams::fast()),
    ] {
        let mut s = solver(
            Vec2::ZERO,
            Vec2::splat(4.0),
            FlipParams { cell_size: h, ..p },
        );
        let count = s.fill_rect(c0 - 0.05, c0 + 0.05, v0);
        for _ in 0..n {
            s.step(dt).unwrap();
        }
        assert_eq!(s.particles.len(), count);
        let centre = s.particles.pos.iter().copied().sum::<Vec2>() / count as f32;
        let t = n as f32 * dt;
        let g = 9.81f32;
        let x = c0.x + v0.x * t;
        let y = c0.y + v0.y * t - 0.5 * g * t * t - 0.5 * g * dt * dt * n as f32;
        let err = centre - Vec2::new(x, y);
        println!(
            "thrown blob ({name}), {count} particles, {n} updates: centroid off by ({:.2e}, {:.2e}) m (h = {h})",
            err.x, err.y
        );
        assert!(err.abs().max_element() <= 0.1 * h, "{name}: {err}");
    }
}
