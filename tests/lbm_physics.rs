//! LBM physics against analytic solutions and conservation laws.

use bevy_fluid::core::lbm::{Collision, LbmEdge, LbmParams, LbmSolver};
use glam::Vec2;

/// Lattice units: Δx = Δt = 1 (so m/s = lattice speed).
fn lattice(width: usize, height: usize) -> LbmParams {
    LbmParams {
        width,
        height,
        spacing: 1.0,
        time_step: 1.0,
        ..Default::default()
    }
}

/// Body-force Poiseuille flow between half-way bounce-back walls; returns the
/// largest error relative to the analytic centre speed.
fn poiseuille(collision: Collision, tau: f32) -> f32 {
    let h = 16;
    let mut p = lattice(4, h);
    p.collision = collision;
    p.tau = tau;
    p.edges = [
        LbmEdge::Periodic,
        LbmEdge::Periodic,
        LbmEdge::WALL,
        LbmEdge::WALL,
    ];
    let nu = (tau - 0.5) / 3.0;
    let umax = 0.01;
    let a = 8.0 * nu * umax / (h * h) as f32;
    p.body_force = Vec2::new(a, 0.0);
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let steps = (30.0 * (h * h) as f32 / nu) as usize;
    for _ in 0..steps {
        s.step().unwrap();
    }
    let mut err = 0.0f32;
    for y in 0..h {
        let d = y as f32 + 0.5;
        let exact = a / (2.0 * nu) * d * (h as f32 - d);
        let (_, u, _) = s.node(1, y);
        err = err.max((u.x - exact).abs() / umax);
        assert!(u.y.abs() < 1e-4 * umax, "cross flow {}", u.y);
    }
    err
}

#[test]
fn poiseuille_bgk_at_magic_tau() {
    let err = poiseuille(Collision::Bgk, 0.5 + (3.0f32 / 16.0).sqrt());
    println!("BGK τ=0.933: max error {err:e}");
    assert!(err <= 1e-4, "BGK error {err}");
}

#[test]
fn poiseuille_trt_any_tau() {
    for tau in [0.6, 1.5] {
        let err = poiseuille(Collision::TRT, tau);
        println!("TRT τ={tau}: max error {err:e}");
        assert!(err <= 1e-4, "TRT τ={tau} error {err}");
    }
    // BGK at τ = 1.5 is visibly off (the wall slips): the test can tell.
    let bgk = poiseuille(Collision::Bgk, 1.5);
    println!("BGK τ=1.5: max error {bgk:e}");
    assert!(
        bgk > 1e-3,
        "BGK at τ=1.5 should miss the parabola, error {bgk}"
    );
}
