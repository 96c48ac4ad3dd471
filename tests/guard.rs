//! The blow-up guard (`core::guard`): a run pushed past its stability limit
//! trips it, the replay names the stage that first wrote a bad value, the
//! update is redone with more substeps or kept as it ran, the problem is
//! reported, and the state never holds a NaN or leaves the box.
//! A sound run never trips it, and non-finite input set through the API is
//! dropped and counted, not taken for a blow-up.

use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::flip::{FlipParams, FlipSolver};
use bevy_fluid::core::guard::{BadValue, BlowUp, START};
use bevy_fluid::core::particles::Particles;
use bevy_fluid::core::solver::{FluidSolver, SolverNotice};
use bevy_fluid::core::sph::{ClavetParams, PressureSolver, SphParams, SphSolver};
use glam::Vec2;

const BOX: Vec2 = Vec2::new(1.0, 0.6);
const DT: f32 = 1.0 / 60.0;

fn boundaries() -> Boundaries {
    Boundaries::new(DomainBox::closed(Vec2::ZERO, BOX))
}

fn sph(p: SphParams) -> SphSolver {
    let mut s = SphSolver::new(p, boundaries()).unwrap();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.3), Vec2::ZERO);
    s
}

fn flip(p: FlipParams) -> FlipSolver {
    let mut s = FlipSolver::new(p, boundaries()).unwrap();
    s.fill_rect(Vec2::ZERO, Vec2::new(0.3, 0.3), Vec2::ZERO);
    s
}

/// Every notice of `updates` updates of 1/60 s.
fn notices_of(s: &mut impl FluidSolver, updates: usize) -> Vec<SolverNotice> {
    let mut all = Vec::new();
    for _ in 0..updates {
        s.update(DT, &mut all).unwrap();
    }
    all
}

fn blow_ups(notices: &[SolverNotice]) -> Vec<&BlowUp> {
    notices
        .iter()
        .filter_map(|n| match n {
            SolverNotice::BlowUp(b) => Some(b),
            _ => None,
        })
        .collect()
}

/// Finite, `n` of them, inside the box, none faster than `vmax`.
fn sound(p: &Particles, n: usize, vmax: f32, what: &str) {
    let vmax = if vmax > 0.0 { vmax } else { f32::INFINITY };
    assert_eq!(p.len(), n, "{what}: particle count");
    for (x, v) in p.pos.iter().zip(&p.vel) {
        assert!(x.is_finite() && v.is_finite(), "{what}: {x} {v}");
        assert!(
            x.cmpge(Vec2::ZERO).all() && x.cmple(BOX).all(),
            "{what}: outside the box at {x}"
        );
        assert!(v.length() <= vmax, "{what}: {} m/s", v.length());
    }
}

#[test]
fn sound_runs_never_trip_the_guard() {
    for solver in [
        PressureSolver::Clavet,
        PressureSolver::Incompressible,
        PressureSolver::PositionBased,
        PressureSolver::DivergenceFree,
    ] {
        let h = if solver == PressureSolver::Incompressible {
            0.04
        } else {
            0.05
        };
        let mut s = sph(SphParams {
            solver,
            smoothing_radius: h,
            ..Default::default()
        });
        let mut notices = Vec::new();
        for _ in 0..60 {
            s.update(DT, &mut notices).unwrap();
        }
        assert_eq!(s.stats.blow_ups, 0, "{solver:?}: {:?}", blow_ups(&notices));
        assert!(blow_ups(&notices).is_empty());
    }
    let mut f = flip(FlipParams::default());
    let mut notices = Vec::new();
    for _ in 0..60 {
        f.update(DT, &mut notices).unwrap();
    }
    assert_eq!(f.stats.blow_ups, 0, "flip: {:?}", blow_ups(&notices));
}

/// Clavet at 100× its default stiffness, held to 4 substeps per update (its
/// stiffness bound asks for ~300): the relaxation throws particles at 170 m/s
/// in the first substep.
#[test]
fn clavet_past_its_stiffness_bound_is_caught_and_named() {
    let mut s = sph(SphParams {
        clavet: ClavetParams {
            stiffness: 2e4,
            near_stiffness: 2e3,
            ..Default::default()
        },
        max_substeps: 4,
        ..Default::default()
    });
    let n = s.particles.len();
    // 4 (√(2 g |box|) + 0 + 0) + 10 h / Δt, the guard's limit for this scene.
    let limit = 4.0 * (2.0 * 9.81 * BOX.length()).sqrt() + 10.0 * 0.05 / DT;
    let mut notices = Vec::new();
    s.update(DT, &mut notices).unwrap();
    let b = blow_ups(&notices);
    assert_eq!(b.len(), 1, "{notices:?}");
    let b = b[0];
    assert_eq!(b.stage, Some("pressure"), "{b}");
    assert_eq!(b.substep, 0, "{b}");
    assert!(
        matches!(b.what, BadValue::Speed { speed, limit: l } if speed > l && (l - limit).abs() < 1e-3 * limit),
        "{b}"
    );
    // Capped at 4: no longer update to redo it with, so it is kept as it ran.
    assert!(!b.recovered && b.substeps == 4, "{b}");
    assert!(notices.contains(&SolverNotice::SubstepsCapped { max_substeps: 4 }));
    sound(&s.particles, n, 0.0, "after the first update");
    for u in 1..30 {
        let mut notices = Vec::new();
        s.update(DT, &mut notices).unwrap();
        sound(&s.particles, n, 0.0, &format!("update {u}"));
    }
    assert!(s.stats.blow_ups >= 1);
}

/// FLIP under 10⁴ m/s² of gravity in one substep of a 1/60 s update at CFL 5:
/// the grid-to-particle transfer hands particles speeds past four times the
/// free-fall speed across the box.
#[test]
fn flip_past_its_step_bound_is_caught_and_named() {
    let g = 1e4;
    let mut f = flip(FlipParams {
        gravity: Vec2::new(0.0, -g),
        cfl: 5.0,
        max_substeps: 1,
        ..Default::default()
    });
    let n = f.particles.len();
    let mut all = Vec::new();
    for u in 0..30 {
        let mut notices = Vec::new();
        f.update(DT, &mut notices).unwrap();
        sound(&f.particles, n, 0.0, &format!("update {u}"));
        all.extend(notices);
    }
    let b = blow_ups(&all);
    assert!(!b.is_empty(), "no blow-up caught");
    assert_eq!(b[0].stage, Some("g2p"), "{}", b[0]);
    for b in b {
        // Later ones may start over the limit: the last was kept as it ran.
        assert!(matches!(b.stage, Some("g2p") | Some(START)), "{b}");
        assert!(!b.recovered, "{b}");
    }
}

#[test]
fn non_finite_input_is_dropped_and_counted_not_taken_for_a_blow_up() {
    let mut s = sph(SphParams::default());
    let n = s.particles.len();
    s.particles.vel[3] = Vec2::new(f32::NAN, 0.0);
    s.particles.pos[7] = Vec2::new(0.1, f32::INFINITY);
    let mut notices = Vec::new();
    s.update(DT, &mut notices).unwrap();
    assert!(blow_ups(&notices).is_empty(), "{notices:?}");
    assert!(notices.contains(&SolverNotice::NonFiniteRemoved { count: 2 }));
    sound(&s.particles, n - 2, 10.0, "sph");

    let mut f = flip(FlipParams::default());
    let n = f.particles.len();
    f.particles.vel[3] = Vec2::new(f32::NAN, 0.0);
    let mut notices = Vec::new();
    f.update(DT, &mut notices).unwrap();
    assert!(blow_ups(&notices).is_empty(), "{notices:?}");
    assert!(notices.contains(&SolverNotice::NonFiniteRemoved { count: 1 }));
    sound(&f.particles, n - 1, 10.0, "flip");
}

/// The redo path: a substep count the solver chose (not capped) that still
/// blows up. Clavet at the largest CFL number the scene allows (1) on a
/// block packed at half its spacing (four times its rest density) breaks
/// the stiffness bound, which assumes rest packing; the update redone at
/// 4× the substeps holds, and the block ends sound.
#[test]
fn a_blow_up_below_the_substep_cap_is_redone_and_recovers() {
    let tank = Vec2::new(0.4, 1.0);
    let mut s = SphSolver::new(
        SphParams {
            solver: PressureSolver::Clavet,
            particle_spacing: 0.01,
            smoothing_radius: 0.025,
            cfl: 1.0,
            ..Default::default()
        },
        Boundaries::new(DomainBox::closed(Vec2::ZERO, tank)),
    )
    .unwrap();
    let d = 0.005;
    for j in 0..60 {
        for i in 0..40 {
            let x = Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * d;
            s.spawn(x, Vec2::ZERO);
        }
    }
    let n = s.particles.len();
    let all = notices_of(&mut s, 180);
    let b = blow_ups(&all);
    println!("{} blow-ups: {b:?}", b.len());
    assert!(!b.is_empty(), "the packed block no longer trips the guard");
    assert!(b.iter().any(|b| b.recovered), "no redo recovered: {b:?}");
    // Every particle kept, inside the tank and under the guard's limit for
    // it: 4 √(2 g |tank|) + 10 h / Δt = 33.9 m/s.
    let limit = 4.0 * (2.0 * 9.81 * tank.length()).sqrt() + 10.0 * 0.025 / DT;
    assert_eq!(s.particles.len(), n);
    for (x, v) in s.particles.pos.iter().zip(&s.particles.vel) {
        assert!(x.is_finite() && v.is_finite(), "{x} {v}");
        assert!(x.cmpge(Vec2::ZERO).all() && x.cmple(tank).all(), "{x}");
        assert!(v.length() < limit, "{} m/s", v.length());
    }
}

/// Jacobi IISPH at loose tolerances (1 %, 0.3 %) used to lengthen its
/// substeps until a still column's floor exploded (3 and 10 guard trips in
/// 3 s); its steps are now bounded by `g Δt² ≤ 0.02` spacings, and the
/// column stays at rest: no trip, every particle slower than 0.1 m/s
/// (measured 0.050 and 0.029; √(gH) = 1.7 m/s) and the mean compression
/// within 1.5× the tolerance.
#[test]
fn a_loose_jacobi_tolerance_keeps_a_still_column_at_rest() {
    for tol in [1e-2f32, 3e-3] {
        let mut s = SphSolver::new(
            SphParams {
                solver: PressureSolver::Incompressible,
                particle_spacing: 0.01,
                smoothing_radius: 0.02,
                incompressible: bevy_fluid::core::sph::IncompressibleParams {
                    tolerance: tol,
                    ..Default::default()
                },
                ..Default::default()
            },
            Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::new(0.2, 1.0))),
        )
        .unwrap();
        s.fill_rect(Vec2::ZERO, Vec2::new(0.2, 0.3), Vec2::ZERO);
        let n = s.particles.len();
        let all = notices_of(&mut s, 180);
        let b = blow_ups(&all);
        assert!(b.is_empty(), "tolerance {tol}: {b:?}");
        assert_eq!(s.particles.len(), n);
        let vmax = s
            .particles
            .vel
            .iter()
            .map(|v| v.length())
            .fold(0.0, f32::max);
        assert!(vmax < 0.1, "tolerance {tol}: {vmax} m/s");
        let mean = s.stats.density_error_mean;
        assert!(
            mean <= 1.5 * tol,
            "tolerance {tol}: mean compression {mean}"
        );
    }
}
