//! The stress matrix, through the core [`FluidSolver`] API of all three
//! solvers: time steps far beyond the stable one, no particle, one particle,
//! all particles at one point, colliders teleported across the domain,
//! covering it or removed mid-run, invalid parameters at run time, τ at the
//! edge of stability, fast inlets, 1 × 1 and 3 × 3 lattices. Each case
//! asserts no panic, no NaN/inf, the particle count conserved (closed boxes),
//! nothing left inside a solid, and either a sound run or a reported error
//! with the last good state kept.

use bevy_fluid::core::boundary::{Boundaries, Collider, Contact, DomainBox};
use bevy_fluid::core::flip::{FlipParams, FlipSolver};
use bevy_fluid::core::lbm::{LbmParams, LbmSolver};
use bevy_fluid::core::particles::Particles;
use bevy_fluid::core::solver::{FluidSolver, SolverNotice};
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver};
use glam::Vec2;
use parry2d::math::Pose;
use parry2d::shape::SharedShape;

const BOX: Vec2 = Vec2::new(1.0, 0.6);

fn boundaries() -> Boundaries {
    Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))
}

fn wall(half: Vec2, at: Vec2) -> Collider {
    Collider::new(
        SharedShape::cuboid(half.x, half.y),
        Pose::from_translation(at),
        Contact::default(),
    )
}

/// A particle solver under test, with its particles.
trait Particled: FluidSolver {
    fn parts(&self) -> &Particles;
}
impl Particled for SphSolver {
    fn parts(&self) -> &Particles {
        &self.particles
    }
}
impl Particled for FlipSolver {
    fn parts(&self) -> &Particles {
        &self.particles
    }
}

/// Finite, inside the box, outside every collider, `n` of them.
fn sound<S: Particled>(s: &mut S, n: usize, what: &str) {
    let p = s.parts();
    assert_eq!(p.len(), n, "{what}: particle count");
    for i in 0..p.len() {
        let (x, v) = (p.pos[i], p.vel[i]);
        assert!(
            x.is_finite() && v.is_finite(),
            "{what}: particle {i} at {x}, {v}"
        );
        assert!(
            x.x >= 0.0 && x.y >= 0.0 && x.x <= BOX.x && x.y <= BOX.y,
            "{what}: particle {i} outside the box at {x}"
        );
    }
    let pos = p.pos.clone();
    for c in s.colliders_mut().iter() {
        for (i, x) in pos.iter().enumerate() {
            assert!(!c.contains(*x), "{what}: particle {i} inside a wall at {x}");
        }
    }
}

fn update<S: FluidSolver>(s: &mut S, dt: f32) -> Vec<SolverNotice> {
    let mut notices = Vec::new();
    s.update(dt, &mut notices).expect("update");
    notices
}

/// The matrix for one particle solver; `make` builds it in the closed box.
fn particle_matrix<S: Particled>(name: &str, make: impl Fn() -> S) {
    // No particle.
    let mut s = make();
    for _ in 0..5 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, 0, &format!("{name} empty"));

    // One particle falls and rests on the floor.
    let mut s = make();
    s.spawn(Vec2::new(0.5, 0.5), Vec2::ZERO);
    for _ in 0..60 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, 1, &format!("{name} one particle"));
    assert!(
        s.parts().pos[0].y < 0.1,
        "{name}: one particle did not fall"
    );

    // 50 particles at one point (IISPH pays its n² neighbour passes at the
    // substep cap until they separate: 200 cost 26 s).
    let mut s = make();
    for _ in 0..50 {
        s.spawn(Vec2::new(0.5, 0.3), Vec2::ZERO);
    }
    for _ in 0..30 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, 50, &format!("{name} one point"));

    // A block stepped with 1 s updates (60× the frame, far beyond the stable step).
    let mut s = make();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.3), Vec2::ZERO);
    let n = s.elements();
    assert!(n > 50);
    for _ in 0..3 {
        update(&mut s, 1.0);
    }
    sound(&mut s, n, &format!("{name} dt 1 s"));

    // A wall teleported across the domain into the fluid in one update, then
    // one covering the whole domain, then none.
    let mut s = make();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.4, 0.3), Vec2::ZERO);
    let n = s.elements();
    s.colliders_mut()
        .push(wall(Vec2::new(0.02, 0.2), Vec2::new(0.9, 0.2)));
    update(&mut s, 1.0 / 60.0);
    s.colliders_mut()[0].move_to(Pose::from_translation(Vec2::new(0.2, 0.2)));
    update(&mut s, 1.0 / 60.0);
    sound(&mut s, n, &format!("{name} teleported wall"));
    for _ in 0..10 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, n, &format!("{name} after the teleported wall"));
    s.colliders_mut().clear();
    s.colliders_mut().push(wall(BOX, BOX * 0.5));
    update(&mut s, 1.0 / 60.0);
    // Nowhere to go: finite and in the box is what can be asked.
    let p = s.parts();
    assert_eq!(p.len(), n, "{name}: covering wall lost particles");
    assert!(
        p.pos.iter().chain(&p.vel).all(|v| v.is_finite()),
        "{name}: covered"
    );
    s.colliders_mut().clear();
    for _ in 0..10 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, n, &format!("{name} wall removed"));
}

fn sph(solver: PressureSolver) -> SphSolver {
    let p = SphParams {
        solver,
        particle_spacing: 0.02,
        smoothing_radius: 0.05,
        ..Default::default()
    };
    SphSolver::new(p, boundaries()).unwrap()
}

#[test]
fn sph_clavet_stress_matrix() {
    particle_matrix("clavet", || sph(PressureSolver::Clavet));
}

#[test]
fn sph_incompressible_stress_matrix() {
    particle_matrix("iisph", || sph(PressureSolver::Incompressible));
}

#[test]
fn sph_position_based_stress_matrix() {
    particle_matrix("pbf", || sph(PressureSolver::PositionBased));
}

#[test]
fn sph_divergence_free_stress_matrix() {
    particle_matrix("dfsph", || sph(PressureSolver::DivergenceFree));
}

#[test]
fn flip_stress_matrix() {
    particle_matrix("flip", || {
        let p = FlipParams {
            cell_size: 0.02,
            ..Default::default()
        };
        FlipSolver::new(p, boundaries()).unwrap()
    });
}

#[test]
fn fills_are_clipped_to_the_box_and_count_what_they_add() {
    // A rectangle a thousand times the box, with a wall across part of it:
    // only the box's lattice spots outside the wall are filled, and the
    // count returned is the count added (SPH and FLIP alike).
    let huge = (Vec2::splat(-500.0), Vec2::splat(500.0));
    let w = wall(Vec2::new(0.1, 0.3), Vec2::new(0.5, 0.3));
    let mut s = sph(PressureSolver::Clavet);
    s.colliders_mut().push(w.clone());
    let added = s.fill_rect(huge.0, huge.1, Vec2::ZERO);
    assert_eq!(added, s.elements());
    // 50 × 30 spots at 2 cm, minus the 10 columns the 0.2 m wall covers.
    assert_eq!(added, 40 * 30, "sph {added}");
    let mut f = FlipSolver::new(
        FlipParams {
            cell_size: 0.02,
            ..Default::default()
        },
        boundaries(),
    )
    .unwrap();
    f.colliders_mut().push(w);
    let added = f.fill_rect(huge.0, huge.1, Vec2::ZERO);
    assert_eq!(added, f.elements());
    assert!(added > 0 && added <= 4 * 50 * 30, "flip {added}");
    for p in [&s.particles, &f.particles] {
        assert!(
            p.pos
                .iter()
                .all(|x| x.cmpgt(Vec2::ZERO).all() && x.cmplt(BOX).all())
        );
    }
}

#[test]
fn sph_solvers_switch_live_mid_flow() {
    // The overlay's solver radio: each switch mid-run keeps every particle,
    // finite, in the box; the kept pressures carry over or restart cleanly.
    let mut s = sph(PressureSolver::Clavet);
    s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.3), Vec2::ZERO);
    let n = s.elements();
    let order = [
        PressureSolver::PositionBased,
        PressureSolver::Incompressible,
        PressureSolver::DivergenceFree,
        PressureSolver::PositionBased,
        PressureSolver::DivergenceFree,
        PressureSolver::Clavet,
        PressureSolver::Incompressible,
        PressureSolver::Clavet,
    ];
    for solver in order {
        for _ in 0..10 {
            update(&mut s, 1.0 / 60.0);
        }
        let mut p = *s.params();
        p.solver = solver;
        FluidSolver::set_params(&mut s, p).unwrap();
        sound(&mut s, n, &format!("switched to {solver:?}"));
    }
    for _ in 0..10 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, n, "after the switches");
}

#[test]
fn invalid_parameters_at_run_time_keep_the_previous_ones() {
    let mut s = sph(PressureSolver::Clavet);
    let before = *s.params();
    let mut bad = before;
    bad.gravity = Vec2::new(f32::NAN, 0.0);
    assert!(FluidSolver::set_params(&mut s, bad).is_err());
    assert_eq!(*s.params(), before);
    let mut extreme = before;
    extreme.clavet.stiffness = 1e6;
    FluidSolver::set_params(&mut s, extreme).unwrap();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.3), Vec2::ZERO);
    let n = s.elements();
    for _ in 0..10 {
        update(&mut s, 1.0 / 60.0);
    }
    sound(&mut s, n, "clavet at the largest stiffness");

    let mut f = FlipSolver::new(FlipParams::default(), boundaries()).unwrap();
    let before = *f.params();
    let mut bad = before;
    bad.flipness = 2.0;
    assert!(FluidSolver::set_params(&mut f, bad).is_err());
    assert_eq!(*f.params(), before);

    let mut l = LbmSolver::new(LbmParams::default(), Vec2::ZERO).unwrap();
    let before = *l.params();
    let mut bad = before;
    bad.tau = 0.5;
    assert!(FluidSolver::set_params(&mut l, bad).is_err());
    assert_eq!(*l.params(), before);
}

/// Runs `updates` LBM updates; a failed one must keep a finite state.
fn lbm_run(l: &mut LbmSolver, updates: usize) -> (usize, usize) {
    let (mut ok, mut failed) = (0, 0);
    for _ in 0..updates {
        let mut notices = Vec::new();
        match FluidSolver::update(l, 1.0 / 60.0, &mut notices) {
            Ok(()) => ok += 1,
            Err(_) => failed += 1,
        }
        assert_eq!(l.nonfinite(), 0, "the kept lattice holds non-finite values");
    }
    (ok, failed)
}

fn channel(tau: f32, smagorinsky: f32, inlet_lattice: f32) -> LbmSolver {
    let spacing = 0.005;
    let time_step = 1.0 / 600.0;
    let p = LbmParams {
        tau,
        smagorinsky,
        ..LbmParams::channel(
            60,
            24,
            spacing,
            time_step,
            inlet_lattice * spacing / time_step,
        )
    };
    let mut l = LbmSolver::new(p, Vec2::ZERO).unwrap();
    l.paint(Vec2::new(0.08, 0.06), 0.015, true);
    l
}

#[test]
fn lbm_at_the_edge_of_stability_is_sound_or_reported() {
    // τ = 0.5 + 10⁻⁴ with and without Smagorinsky, inlets at Mach 0.3 and 0.67
    // (0.39 lattice units, the largest accepted).
    for (tau, smag, u) in [
        (0.5001, 0.0, 0.05),
        (0.5001, 0.2, 0.05),
        (0.6, 0.0, 0.3 / 3f32.sqrt()),
        (0.6, 0.2, 0.39),
    ] {
        let mut l = channel(tau, smag, u);
        let (ok, failed) = lbm_run(&mut l, 40);
        assert_eq!(ok + failed, 40);
        println!("τ {tau}, C_s {smag}, inlet {u}: {ok} updates sound, {failed} failed");
    }
    // Smagorinsky keeps the low-τ channel stable.
    let mut l = channel(0.5001, 0.2, 0.05);
    assert_eq!(lbm_run(&mut l, 40).1, 0);
}

#[test]
fn tiny_lattices_and_extreme_colliders() {
    for (w, h) in [(1, 1), (3, 3)] {
        let p = LbmParams {
            width: w,
            height: h,
            ..Default::default()
        };
        let mut l = LbmSolver::new(p, Vec2::ZERO).unwrap();
        lbm_run(&mut l, 5);
        let m = l.mass();
        assert!(m.is_finite() && m > 0.0, "{w}×{h}: mass {m}");
    }
    // A collider teleported across the channel, one covering it all, then none.
    let mut l = channel(0.6, 0.0, 0.05);
    let (lo, hi) = l.bounds();
    l.colliders_mut()
        .push(wall(Vec2::new(0.01, 0.02), Vec2::new(lo.x + 0.02, 0.06)));
    lbm_run(&mut l, 2);
    l.colliders_mut()[0].move_to(Pose::from_translation(Vec2::new(hi.x - 0.05, 0.06)));
    lbm_run(&mut l, 5);
    let (x, y) = l.node_at(Vec2::new(hi.x - 0.05, 0.06)).unwrap();
    assert!(
        l.node(x, y).2,
        "the teleported collider is not solid where it went"
    );
    l.colliders_mut().clear();
    l.colliders_mut()
        .push(wall((hi - lo) * 0.6, (lo + hi) * 0.5));
    lbm_run(&mut l, 3);
    l.colliders_mut().clear();
    let (ok, _) = lbm_run(&mut l, 10);
    assert!(
        ok > 0,
        "the channel never recovered after the covering collider left"
    );
}

/// At size: a million particles (Clavet held to 2 substeps per update, far
/// below its stiffness bound at this spacing, so the blow-up guard works at
/// size too; FLIP at its defaults) and a 4096 × 4096 lattice (1.7 GB).
#[test]
fn a_million_particles_and_a_4096_squared_lattice() {
    let n = 1_000_000;
    // Clavet: a block over the lower half of the box.
    let block = Vec2::new(BOX.x, BOX.y * 0.5);
    let s = (block.x * block.y / n as f32).sqrt();
    let p = SphParams {
        particle_spacing: s,
        smoothing_radius: 2.5 * s,
        max_substeps: 2,
        ..Default::default()
    };
    let mut sph = SphSolver::new(p, boundaries()).unwrap();
    let added = sph.fill_rect(Vec2::ZERO, block, Vec2::ZERO);
    assert!(added >= n * 99 / 100, "{added} particles");
    for _ in 0..2 {
        update(&mut sph, 1.0 / 60.0);
    }
    sound(&mut sph, added, "1M Clavet");
    println!(
        "1M Clavet: {} particles, {} B/particle, {} substeps, {} blow-ups",
        added,
        sph.memory_bytes() / added,
        sph.stats.substeps,
        sph.stats.blow_ups
    );

    // FLIP: 4 particles per cell over the same block.
    let h = (block.x * block.y / (n / 4) as f32).sqrt();
    let p = FlipParams {
        cell_size: h,
        ..Default::default()
    };
    let mut flip = FlipSolver::new(p, boundaries()).unwrap();
    let added = flip.fill_rect(Vec2::ZERO, block, Vec2::ZERO);
    assert!(added >= n * 95 / 100, "{added} particles");
    for _ in 0..2 {
        update(&mut flip, 1.0 / 60.0);
    }
    sound(&mut flip, added, "1M FLIP");
    println!(
        "1M FLIP: {} particles, {} substeps, {} blow-ups",
        added, flip.stats.substeps, flip.stats.blow_ups
    );

    // LBM: 4096², a few lattice steps, mass held (closed box).
    let p = LbmParams {
        width: 4096,
        height: 4096,
        ..Default::default()
    };
    let mut l = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let m0 = l.mass();
    l.advance(3).expect("4096² steps");
    assert_eq!(l.nonfinite(), 0);
    let drift = (l.mass() / m0 - 1.0).abs();
    assert!(drift < 1e-5, "4096² mass drift {drift}");
    println!("4096²: {} MB", FluidSolver::memory_bytes(&l) / 1_000_000);
}
