//! Physics tests of the SPH core: analytic references and conservation laws.

use bevy_fluid::core::boundary::{Boundaries, Collider, Contact, DomainBox};
use bevy_fluid::core::sph::{PressureLinearSolver, PressureSolver, SphParams, SphSolver};
use bevy_fluid::report::scenes::pressure_fit;
use glam::Vec2;
use parry2d::math::Pose;
use parry2d::shape::SharedShape;

const G: f32 = 9.81;

/// Test parameters; `Incompressible` solves its pressure with Jacobi unless `gmres`.
fn params_with(solver: PressureSolver, s: f32, gmres: bool) -> SphParams {
    let mut p = params(solver, s);
    if gmres {
        p.incompressible.linear_solver = PressureLinearSolver::Gmres;
    }
    p
}

fn params(solver: PressureSolver, s: f32) -> SphParams {
    let mut p = SphParams {
        solver,
        particle_spacing: s,
        smoothing_radius: 2.5 * s,
        ..Default::default()
    };
    if solver == PressureSolver::Incompressible {
        p.smoothing_radius = 2.0 * s;
    }
    p
}

/// Kinetic + gravitational potential energy (J per metre of depth), floor at y = 0.
fn energy(s: &SphSolver) -> f64 {
    let m = s.params().particle_mass() as f64;
    s.particles
        .pos
        .iter()
        .zip(&s.particles.vel)
        .map(|(x, v)| m * (0.5 * v.length_squared() as f64 + G as f64 * x.y as f64))
        .sum()
}

fn kinetic(s: &SphSolver) -> f64 {
    let m = s.params().particle_mass() as f64;
    s.particles
        .vel
        .iter()
        .map(|v| 0.5 * m * v.length_squared() as f64)
        .sum()
}

#[test]
fn hydrostatic_column_incompressible() {
    // 0.5 m of water in a 0.4 m wide tank, s = 1 cm.
    let (w, depth, s) = (0.4f32, 0.5f32, 0.01f32);
    let mut p = params(PressureSolver::Incompressible, s);
    // A wider kernel (≈ 20 neighbours) for an accurate discrete pressure gradient.
    p.smoothing_radius = 2.5 * s;
    p.incompressible.viscosity = 0.01; // settles the start-up transient faster
    // The solver stops once its *predicted* mean error is below the tolerance; half
    // the 0.1 % target keeps the measured error (after the step) below it.
    p.incompressible.tolerance = 5e-4;
    // The accurate pressure solve: Jacobi's stop on the mean compression lets
    // smooth pressure errors through (the floor pressure swings ±25 % from step
    // to step, and surface particles jitter at up to 0.5 m/s).
    p.incompressible.linear_solver = PressureLinearSolver::Gmres;
    p.incompressible.max_iterations = 300;
    let mut sph = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(w, 1.0))),
    )
    .unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(w, depth), Vec2::ZERO);
    let n0 = sph.particles.len();
    // Settling takes 3.2 s: traced to t = 6 s, the top corner particles slide
    // into the wall corners during t = 2.9–3.2 s (at up to 0.022 m/s), and after
    // that no particle exceeded 0.009 m/s.
    for _ in 0..(4.0 * 60.0) as usize {
        sph.step(1.0 / 60.0).unwrap();
    }
    // Settled: measure over the final second.
    let mut worst_speed = 0.0f32;
    for _ in 0..60 {
        sph.step(1.0 / 60.0).unwrap();
        worst_speed = worst_speed.max(sph.stats.max_speed);
    }
    assert_eq!(sph.particles.len(), n0);
    let st = sph.stats.clone();
    println!("hydrostatic: {st:?}, worst speed over the last second {worst_speed}");
    assert!(
        st.density_error_mean <= 1e-3,
        "mean density error {}",
        st.density_error_mean
    );
    assert!(
        st.density_error_max <= 1e-2,
        "max density error {}",
        st.density_error_max
    );
    // Pressure: least-squares line p(y) through the interior (away from the
    // floor and the free surface), extrapolated to the floor, against ρ₀ g H.
    let (p_floor, slope) = pressure_fit(&sph, w, depth);
    let expect = (p.density * G * depth) as f64;
    println!(
        "p_floor {p_floor} expect {expect} slope {slope} (−ρg = {})",
        -(p.density * G)
    );
    assert!(
        (p_floor / expect - 1.0).abs() <= 0.02,
        "bottom pressure {p_floor} vs ρ₀gH {expect}"
    );
    assert!(
        (slope / -(p.density * G) as f64 - 1.0).abs() <= 0.02,
        "pressure gradient {slope}"
    );
    let cref = (G * depth).sqrt();
    let fast = (0..sph.particles.len())
        .max_by(|&a, &b| {
            sph.particles.vel[a]
                .length()
                .total_cmp(&sph.particles.vel[b].length())
        })
        .unwrap();
    println!(
        "fastest at {} v {}",
        sph.particles.pos[fast], sph.particles.vel[fast]
    );
    assert!(
        worst_speed < 0.01 * cref,
        "max speed {worst_speed} vs 1 % of √(gH) = {}",
        0.01 * cref
    );
}

fn dam_break(solver: PressureSolver, gmres: bool) {
    let s = 0.02;
    let (w, hgt) = (1.6f32, 0.8f32);
    let mut p = params_with(solver, s, gmres);
    p.incompressible.viscosity = 1e-3;
    let mut b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(w, hgt)));
    // An obstacle in the flow's path.
    b.colliders.push(Collider::new(
        SharedShape::cuboid(0.05, 0.1),
        Pose::new(Vec2::new(1.1, 0.15), 0.3),
        Contact::default(),
    ));
    let mut sph = SphSolver::new(p, b).unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(0.4, 0.4), Vec2::ZERO);
    if solver == PressureSolver::Clavet {
        sph.relax(1000);
    }
    let n0 = sph.particles.len();
    let e0 = energy(&sph);
    let mut e_max = e0;
    let mut worst_compression = 0.0f32;
    let mut worst_measured = (0.0f32, 0.0f32);
    let mut maxima = Vec::new();
    // Ritter's shallow-water front speed 2√(gH) bounds the leading edge.
    let (x0, depth) = (0.4f32, 0.4f32);
    let ritter = 2.0 * (G * depth).sqrt();
    let mut front_excess = f32::MIN;
    for k in 0..600 {
        sph.step(1.0 / 60.0).unwrap();
        worst_compression = worst_compression.max(sph.stats.density_error_max);
        if matches!(
            solver,
            PressureSolver::PositionBased | PressureSolver::DivergenceFree
        ) {
            let (mean, max) = sph.measured_compression();
            worst_measured = (worst_measured.0.max(mean), worst_measured.1.max(max));
            maxima.push(max);
        }
        let t = (k + 1) as f32 / 60.0;
        let front = sph.particles.pos.iter().map(|x| x.x).fold(0.0, f32::max);
        // A particle's width of slack: the block's last column starts s/2 in.
        front_excess = front_excess.max(front - (x0 + ritter * t + s));
        assert_eq!(sph.particles.len(), n0, "particle count");
        for x in &sph.particles.pos {
            assert!(
                x.x >= 0.0 && x.x <= w && x.y >= 0.0 && x.y <= hgt,
                "outside the box: {x}"
            );
            assert_eq!(
                sph.boundaries.inside_count(*x),
                0,
                "inside the obstacle: {x}"
            );
        }
        e_max = e_max.max(energy(&sph));
    }
    println!(
        "{solver:?} (gmres {gmres}): E0 {e0:.4} max {e_max:.4} final {:.4}; worst max compression {worst_compression}, {} substeps redone; front ahead of Ritter's by {front_excess} m at most; measured compression mean/max {worst_measured:?}",
        energy(&sph),
        sph.stats.rejected_substeps
    );
    assert!(
        front_excess <= 0.0,
        "the leading edge outran 2√(gH) by {front_excess} m"
    );
    if solver == PressureSolver::PositionBased {
        // Defaults (8 iterations, g Δt² ≤ 0.01 s) on this 20-particle-deep
        // block: the largest compression stays below 5 % at 99 % of the
        // updates; the impacts of the chaotic splash (its exact path moves with
        // rounding) may briefly reach twice that.
        maxima.sort_by(f32::total_cmp);
        let p99 = maxima[maxima.len() * 99 / 100];
        println!(
            "compression max: median {} p99 {p99}",
            maxima[maxima.len() / 2]
        );
        assert!(p99 <= 0.05, "max compression {p99} at the 99th percentile");
        assert!(
            worst_measured.1 <= 0.10,
            "max compression {}",
            worst_measured.1
        );
        assert!(
            worst_measured.0 <= 0.01,
            "mean compression {}",
            worst_measured.0
        );
    }
    if solver == PressureSolver::DivergenceFree {
        // The defaults' targets (0.1 % mean, 2 % max), measured from positions
        // after every update, impacts on the obstacle included: the substeps
        // whose moved particles would exceed the max are redone shorter. That
        // check takes the walls to first order and the walls stage moves
        // particles after it: the max within 1.25× (measured 1.05×; 1.00× before
        // the check allowed half a compressed neighbour's start).
        let df = p.divergence_free;
        assert!(
            worst_measured.0 <= df.density_error,
            "mean compression {}",
            worst_measured.0
        );
        assert!(
            worst_measured.1 <= 1.25 * df.density_error_max,
            "max compression {}",
            worst_measured.1
        );
    }
    if gmres {
        // `step_error` (1 %) bounds what a substep leaves; the check sums the
        // moved particles over the pre-move pairs with the wall to first order,
        // and the wall resolve moves particles after it: within 2×.
        let bound = 2.0 * p.incompressible.step_error;
        assert!(
            worst_compression <= bound,
            "max compression {worst_compression} > {bound}"
        );
    }
    // Stated tolerance: 0.1 % of E0 (round-off and the residual packing energy).
    assert!(e_max <= e0 * (1.0 + 1e-3), "energy grew: {e_max} > {e0}");
    assert_eq!(sph.stats.nonfinite_removed, 0);
}

#[test]
fn dam_break_conserves_clavet() {
    dam_break(PressureSolver::Clavet, false);
}

#[test]
fn dam_break_conserves_incompressible() {
    dam_break(PressureSolver::Incompressible, false);
}

#[test]
fn dam_break_conserves_incompressible_gmres() {
    dam_break(PressureSolver::Incompressible, true);
}

#[test]
fn dam_break_conserves_position_based() {
    dam_break(PressureSolver::PositionBased, false);
}

#[test]
fn dam_break_conserves_divergence_free() {
    dam_break(PressureSolver::DivergenceFree, false);
}

#[test]
fn hydrostatic_column_position_based() {
    // 0.3 m of water in a 0.2 m wide tank, s = 1 cm: density and height held,
    // at rest.
    let (w, depth, s) = (0.2f32, 0.3f32, 0.01f32);
    let mut p = params(PressureSolver::PositionBased, s);
    // Jacobi passes leave a compression ∝ depth × gΔt² / iterations: 8
    // substeps per update hold this 30-particle-deep column within 1 %.
    p.min_substeps = 8;
    let mut sph = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(w, 1.0))),
    )
    .unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(w, depth), Vec2::ZERO);
    let n0 = sph.particles.len();
    for _ in 0..120 {
        sph.step(1.0 / 60.0).unwrap();
    }
    let mut worst_speed = 0.0f32;
    let mut worst = (0.0f32, 0.0f32);
    for _ in 0..60 {
        sph.step(1.0 / 60.0).unwrap();
        worst_speed = worst_speed.max(sph.stats.max_speed);
        let (mean, max) = sph.measured_compression();
        worst = (worst.0.max(mean), worst.1.max(max));
    }
    assert_eq!(sph.particles.len(), n0);
    println!(
        "position-based column: {:?}; measured compression mean/max {worst:?}, worst speed {worst_speed}",
        sph.stats
    );
    assert!(worst.0 <= 0.01, "mean compression {}", worst.0);
    assert!(worst.1 <= 0.05, "max compression {}", worst.1);
    // An incompressible column keeps its height: the top particles at
    // depth − s/2 within 2 % of the depth (the multipliers as pressures are
    // not hydrostatic here: at 8 substeps they correct the jitter more than
    // the substep's g Δt², and their fitted gradient was 2.4 ρ₀g).
    let top = sph.particles.pos.iter().map(|x| x.y).fold(0.0, f32::max);
    println!("top {top} vs {}", depth - 0.5 * s);
    assert!(
        (top - (depth - 0.5 * s)).abs() <= 0.02 * depth,
        "column top at {top} m, filled to {depth} m"
    );
    // At rest up to the jitter of the per-substep gravity correction.
    let cref = (G * depth).sqrt();
    assert!(
        worst_speed < 0.05 * cref,
        "max speed {worst_speed} vs 5 % of √(gH) = {}",
        0.05 * cref
    );
}

#[test]
fn hydrostatic_column_divergence_free() {
    // The incompressible column's test at the defaults: 0.5 m of water in a
    // 0.4 m wide tank, s = 1 cm.
    let (w, depth, s) = (0.4f32, 0.5f32, 0.01f32);
    let p = params(PressureSolver::DivergenceFree, s);
    let mut sph = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(w, 1.0))),
    )
    .unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(w, depth), Vec2::ZERO);
    let n0 = sph.particles.len();
    for _ in 0..(2.0 * 60.0) as usize {
        sph.step(1.0 / 60.0).unwrap();
    }
    let mut worst_speed = 0.0f32;
    let mut worst = (0.0f32, 0.0f32);
    // The pressure of one substep carries that substep's share of the two
    // solves' corrections; its mean over the final second is hydrostatic.
    let (mut p_floor, mut slope) = (0.0f64, 0.0f64);
    for _ in 0..60 {
        sph.step(1.0 / 60.0).unwrap();
        worst_speed = worst_speed.max(sph.stats.max_speed);
        let (mean, max) = sph.measured_compression();
        worst = (worst.0.max(mean), worst.1.max(max));
        let (a, b) = pressure_fit(&sph, w, depth);
        p_floor += a / 60.0;
        slope += b / 60.0;
    }
    assert_eq!(sph.particles.len(), n0);
    println!(
        "divergence-free column: {:?}; measured compression mean/max {worst:?}, worst speed {worst_speed}",
        sph.stats
    );
    let expect = (p.density * G * depth) as f64;
    println!("p_floor {p_floor} expect {expect} slope {slope}");
    let top = sph.particles.pos.iter().map(|x| x.y).fold(0.0, f32::max);
    println!("top {top} vs {}", depth - 0.5 * s);
    // The solves' targets, measured from positions after every update.
    let df = p.divergence_free;
    assert!(worst.0 <= df.density_error, "mean compression {}", worst.0);
    assert!(
        worst.1 <= df.density_error_max,
        "max compression {}",
        worst.1
    );
    // Height held: the top particles at depth − s/2 within 2 % of the depth.
    assert!(
        (top - (depth - 0.5 * s)).abs() <= 0.02 * depth,
        "column top at {top} m, filled to {depth} m"
    );
    // Hydrostatic within 5 %: the pressures are the two solves' per-substep
    // corrections (no pressure equation is solved), measured −3.6 % at the
    // floor and −3.5 % in gradient.
    assert!(
        (p_floor / expect - 1.0).abs() <= 0.05,
        "bottom pressure {p_floor} vs ρ₀gH {expect}"
    );
    assert!(
        (slope / -(p.density * G) as f64 - 1.0).abs() <= 0.05,
        "pressure gradient {slope}"
    );
    // At rest up to the jitter of the per-substep corrections (measured 3 %).
    let cref = (G * depth).sqrt();
    assert!(
        worst_speed < 0.05 * cref,
        "max speed {worst_speed} vs 5 % of √(gH) = {}",
        0.05 * cref
    );
}

#[test]
fn clavet_block_settles_without_clustering() {
    let s = 0.02;
    let p = params(PressureSolver::Clavet, s);
    let mut sph = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(0.6, 0.8))),
    )
    .unwrap();
    sph.fill_rect(Vec2::ZERO, Vec2::new(0.6, 0.4), Vec2::ZERO);
    let mut ke = Vec::new();
    for k in 0..(6 * 60) {
        sph.step(1.0 / 60.0).unwrap();
        if k % 60 == 59 {
            ke.push(kinetic(&sph));
        }
    }
    println!("kinetic energy per second: {ke:?}");
    let peak = ke.iter().cloned().fold(0.0, f64::max);
    assert!(
        *ke.last().unwrap() < 0.05 * peak.max(1e-9),
        "kinetic energy does not decay: {ke:?}"
    );
    // No clusters: pairing/clumping collapses pairs to a small fraction of the
    // spacing; hydrostatic compression of this compressible fluid (k = 200) packs
    // the bottom corner to ~0.4 s. No pair closer than a quarter spacing, and no
    // particle 1.5 × denser than rest.
    let x = &sph.particles.pos;
    let mut closest = (f32::MAX, Vec2::ZERO);
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let d = x[i].distance(x[j]);
            if d < closest.0 {
                closest = (d, x[i]);
            }
        }
    }
    println!("closest pair {:.3} s at {}", closest.0 / s, closest.1);
    assert!(
        closest.0 > 0.25 * s,
        "cluster at {}: pair {:.3} s apart",
        closest.1,
        closest.0 / s
    );
    let rest = p.density;
    let dmax = sph.densities().iter().cloned().fold(0.0, f32::max);
    assert!(dmax < 1.5 * rest, "max density {dmax} vs rest {rest}");
}

#[test]
fn wall_dragged_at_50_m_per_s_leaves_no_particle_inside_clavet() {
    wall_drag(PressureSolver::Clavet, false);
}

#[test]
fn wall_dragged_at_50_m_per_s_leaves_no_particle_inside_incompressible() {
    wall_drag(PressureSolver::Incompressible, false);
}

#[test]
fn wall_dragged_at_50_m_per_s_leaves_no_particle_inside_position_based() {
    wall_drag(PressureSolver::PositionBased, false);
}

#[test]
fn wall_dragged_at_50_m_per_s_leaves_no_particle_inside_divergence_free() {
    wall_drag(PressureSolver::DivergenceFree, false);
}

#[test]
fn wall_dragged_at_50_m_per_s_leaves_no_particle_inside_incompressible_gmres() {
    wall_drag(PressureSolver::Incompressible, true);
}

fn wall_drag(solver: PressureSolver, gmres: bool) {
    {
        let s = 0.02;
        let p = params_with(solver, s, gmres);
        let mut b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(2.0, 1.0)));
        // A thin blade: 0.1 h thick.
        let thick = 0.1 * p.smoothing_radius;
        let start = Pose::new(Vec2::new(0.05, 0.2), 0.0);
        b.colliders.push(Collider::new(
            SharedShape::cuboid(thick * 0.5, 0.15),
            start,
            Contact::default(),
        ));
        let mut sph = SphSolver::new(p, b).unwrap();
        sph.fill_rect(Vec2::new(0.1, 0.0), Vec2::new(1.9, 0.3), Vec2::ZERO);
        let n0 = sph.particles.len();
        let dt = 1.0 / 60.0;
        let mut x = 0.05f32;
        for k in 0..60 {
            // 50 m/s to the right, bouncing at the box ends, slightly rotating.
            x += 50.0 * dt * if (k / 2) % 2 == 0 { 1.0 } else { -1.0 };
            x = x.clamp(0.02, 1.98);
            let pose = Pose::new(Vec2::new(x, 0.2), 0.05 * k as f32);
            sph.boundaries.colliders[0].move_to(pose);
            sph.step(dt).unwrap();
            let inside = sph
                .particles
                .pos
                .iter()
                .filter(|q| sph.boundaries.inside_count(**q) > 0)
                .count();
            assert_eq!(
                inside, 0,
                "{solver:?} step {k}: {inside} particles inside the wall"
            );
            assert_eq!(
                sph.particles.len(),
                n0,
                "{solver:?} step {k}: {:?}",
                sph.stats
            );
        }
        println!(
            "{solver:?} (gmres {gmres}) after the blade: {:?}",
            sph.stats
        );
    }
}

/// Positions after `steps` updates of a block hit by a moving ball, as bits.
fn run_hash(threads: usize, solver: PressureSolver, gmres: bool, s: f32, steps: usize) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut p = params_with(solver, s, gmres);
        if gmres && solver == PressureSolver::PositionBased {
            // Every optional stage on: warm start, vorticity confinement.
            p.position_based.warm_start = 0.5;
            p.position_based.vorticity = 0.1;
            p.position_based.tensile_correction = 0.01;
        }
        let mut b = Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(1.2, 0.8)));
        b.colliders.push(Collider::new(
            SharedShape::ball(0.08),
            Pose::new(Vec2::new(0.8, 0.1), 0.0),
            Contact::default(),
        ));
        let mut sph = SphSolver::new(p, b).unwrap();
        sph.fill_rect(Vec2::ZERO, Vec2::new(0.5, 0.5), Vec2::ZERO);
        for k in 0..steps {
            let pose = Pose::new(Vec2::new(0.8 - 0.001 * k as f32, 0.1), 0.0);
            sph.boundaries.colliders[0].move_to(pose);
            sph.step(1.0 / 120.0).unwrap();
        }
        let mut out = Vec::new();
        for i in 0..sph.particles.len() {
            out.extend([
                sph.particles.pos[i].x.to_bits(),
                sph.particles.pos[i].y.to_bits(),
                sph.particles.id[i],
            ]);
        }
        out
    })
}

#[test]
fn bit_identical_with_one_and_two_threads() {
    // GMRES at s = 1 cm: 2,500 particles, so its f64 dot products span two
    // reduction chunks.
    for (solver, gmres, s, steps) in [
        (PressureSolver::Clavet, false, 0.02, 500),
        (PressureSolver::Incompressible, false, 0.02, 500),
        (PressureSolver::Incompressible, true, 0.01, 120),
        (PressureSolver::PositionBased, false, 0.02, 120),
        // `true` here: every optional position-based stage on.
        (PressureSolver::PositionBased, true, 0.02, 120),
        // 2,500 particles: several pair-list blocks and reduction chunks.
        (PressureSolver::DivergenceFree, false, 0.01, 60),
    ] {
        let a = run_hash(1, solver, gmres, s, steps);
        let b = run_hash(2, solver, gmres, s, steps);
        assert!(!a.is_empty());
        assert!(
            a == b,
            "{solver:?} (GMRES {gmres}): positions differ between 1 and 2 threads"
        );
    }
}

/// Particles spawned half a spacing off the lattice into a settled
/// divergence-free column start compressed, and so do their neighbours once
/// they spread. No shorter step removes that, so the moved-compression retry
/// must not chase it: measured against the most compressed start in each
/// neighbourhood it rejects 6 substeps in 30 updates (79 when each particle
/// was measured against its own start alone, with 25 updates at the
/// 64-substep cap and a worst max compression of 5.3 %), never reaches the
/// cap, and the worst max compression stays within the solver's 2 % target
/// (measured 1.6 %).
#[test]
fn divergence_free_absorbs_particles_spawned_into_a_settled_column() {
    let s0 = 0.02;
    let p = SphParams {
        solver: PressureSolver::DivergenceFree,
        particle_spacing: s0,
        smoothing_radius: 2.5 * s0,
        ..Default::default()
    };
    let target = p.divergence_free.density_error_max;
    let mut s = SphSolver::new(
        p,
        Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(0.4, 1.0))),
    )
    .unwrap();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.4, 0.3), Vec2::ZERO);
    for _ in 0..60 {
        s.step(1.0 / 60.0).unwrap();
    }
    for k in 0..5 {
        s.spawn(
            Vec2::new(0.1 + 0.05 * k as f32 + 0.5 * s0, 0.1 + 0.5 * s0),
            Vec2::ZERO,
        );
    }
    let n = s.particles.len();
    let r0 = s.stats.rejected_substeps;
    let mut worst = 0.0f32;
    for u in 0..30 {
        s.step(1.0 / 60.0).unwrap();
        assert!(!s.stats.substeps_capped, "update {u} at the substep cap");
        worst = worst.max(s.stats.density_error_max);
    }
    let rejected = s.stats.rejected_substeps - r0;
    println!("after the spawn: {rejected} substeps redone, worst max compression {worst}");
    assert!(rejected <= 30, "{rejected} substeps rejected in 30 updates");
    assert!(
        worst <= target,
        "max compression {worst} over the {target} target"
    );
    assert_eq!(s.particles.len(), n);
}
