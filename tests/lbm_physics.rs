//! LBM physics against analytic solutions and conservation laws.

use bevy_fluid::core::lbm::{Collision, LbmEdge, LbmModel, LbmParams, LbmSolver, ShallowWater};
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

fn closed(mut p: LbmParams) -> LbmParams {
    p.edges = [LbmEdge::WALL; 4];
    p
}

/// A 1024-wide lattice has a padded row pitch (its population rows would sit
/// 4 KiB apart): a density bump at the centre of a closed box must spread
/// mirror-symmetrically (the right wall behaves as the left one) and keep
/// its mass.
#[test]
fn padded_row_pitch_keeps_mass_and_mirror_symmetry() {
    let (w, h) = (1024, 8);
    let mut p = closed(lattice(w, h));
    p.tau = 0.6;
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.init_with(|x| {
        let d = x.x - w as f32 / 2.0;
        (1.0 + 0.01 * (-d * d / 200.0).exp(), Vec2::ZERO)
    });
    let m0 = s.mass();
    // Long enough for the pulses to reflect off both end walls.
    for _ in 0..1500 {
        s.step().unwrap();
    }
    let drift = ((s.mass() - m0) / m0).abs();
    let mut worst = 0.0f32;
    for y in 0..h {
        for x in 0..w / 2 {
            let (a, b) = (s.node(x, y).0, s.node(w - 1 - x, y).0);
            worst = worst.max((a - b).abs());
        }
    }
    println!("padded lattice: mass drift {drift:e}, mirror asymmetry {worst:e}");
    assert!(drift <= 1e-5, "mass drift {drift}");
    assert!(worst <= 1e-5, "mirror asymmetry {worst}");
}

#[test]
fn closed_box_conserves_mass_ns_and_swe() {
    // NS: a density bump sloshing in a box with a moving lid and an obstacle.
    let mut p = closed(lattice(64, 64));
    p.tau = 0.55;
    p.edges[3] = LbmEdge::Wall {
        velocity: Vec2::new(0.05, 0.0),
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.init_with(|x| {
        let d = (x - Vec2::splat(20.0)).length_squared();
        (1.0 + 0.05 * (-d / 40.0).exp(), Vec2::ZERO)
    });
    s.paint(Vec2::new(40.0, 30.0), 5.0, true);
    let m0 = s.mass();
    for _ in 0..10_000 {
        s.step().unwrap();
    }
    let drift = ((s.mass() - m0) / m0).abs();
    println!("NS mass drift {drift:e}");
    assert!(drift <= 1e-5, "NS mass drift {drift}");

    // Shallow water: a depth bump in a closed basin (coursework units).
    let mut p = closed(LbmParams {
        width: 64,
        height: 64,
        spacing: 0.05,
        time_step: 0.016,
        tau: 0.52,
        smagorinsky: 0.18,
        model: LbmModel::ShallowWater(ShallowWater::default()),
        initial_value: 0.1,
        ..Default::default()
    });
    p.collision = Collision::Bgk;
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.init_with(|x| {
        let d = (x - Vec2::splat(1.0)).length_squared();
        (0.1 + 0.02 * (-d / 0.1).exp(), Vec2::ZERO)
    });
    let m0 = s.mass();
    for _ in 0..10_000 {
        s.step().unwrap();
    }
    let drift = ((s.mass() - m0) / m0).abs();
    println!(
        "SWE mass drift {drift:e}, max Froude {}",
        s.stats().max_number
    );
    assert!(drift <= 1e-5, "SWE mass drift {drift}");
}

#[test]
fn lake_at_rest_stays_at_rest() {
    let mut s = LbmSolver::new(
        closed(LbmParams {
            width: 65,
            height: 97,
            spacing: 0.05,
            time_step: 0.016,
            tau: 0.51,
            smagorinsky: 0.18,
            model: LbmModel::ShallowWater(ShallowWater {
                manning: 0.025,
                ..Default::default()
            }),
            initial_value: 0.1,
            ..Default::default()
        }),
        Vec2::ZERO,
    )
    .unwrap();
    s.paint(Vec2::new(1.5, 2.0), 0.3, true);
    s.paint(Vec2::new(2.5, 3.0), 0.1, true);
    let mut max = 0.0f32;
    for _ in 0..10_000 {
        s.step().unwrap();
        max = max.max(s.stats().max_speed);
    }
    println!("lake at rest: max speed {max:e} m/s");
    assert!(max <= 1e-6, "lake moved: {max} m/s");
}

/// Taylor–Green vortex in diffusive scaling (Δt ∝ Δx², Ma ∝ 1/N): the
/// velocity error at one decay time, relative to the amplitude.
fn taylor_green(n: usize) -> f64 {
    let mut p = lattice(n, n);
    p.edges = [LbmEdge::Periodic; 4];
    p.tau = 0.65;
    let nu = (p.tau - 0.5) / 3.0;
    let u0 = 0.04 * 32.0 / n as f32;
    let k = std::f32::consts::TAU / n as f32;
    let td = 1.0 / (nu * 2.0 * k * k);
    let field = |x: Vec2, t: f32| {
        let d = (-t / td).exp();
        let u = Vec2::new(
            -u0 * (k * x.x).cos() * (k * x.y).sin() * d,
            u0 * (k * x.x).sin() * (k * x.y).cos() * d,
        );
        let pr = -0.25 * u0 * u0 * ((2.0 * k * x.x).cos() + (2.0 * k * x.y).cos()) * d * d;
        (1.0 + 3.0 * pr, u)
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.init_with(|x| field(x, 0.0));
    let steps = td.round() as usize;
    for _ in 0..steps {
        s.step().unwrap();
    }
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for y in 0..n {
        for x in 0..n {
            let pos = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let (_, u, _) = s.node(x, y);
            let (_, ue) = field(pos, steps as f32);
            num += (u - ue).length_squared() as f64;
            den += ue.length_squared() as f64;
        }
    }
    (num / den).sqrt()
}

#[test]
fn taylor_green_converges_second_order() {
    let e: Vec<f64> = [32, 64, 128].iter().map(|&n| taylor_green(n)).collect();
    println!("Taylor–Green L2 velocity errors 32²/64²/128²: {e:?}");
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        println!("ratio {ratio:.2}");
        assert!(ratio >= 3.5, "error ratio {ratio} < 3.5 ({e:?})");
    }
}

#[test]
fn lid_driven_cavity_re100_is_steady_and_matches_ghia() {
    let n = 64;
    let lid = 0.1;
    let mut p = closed(lattice(n, n));
    p.collision = Collision::TRT;
    p.tau = 0.5 + 3.0 * lid * n as f32 / 100.0;
    p.edges[3] = LbmEdge::Wall {
        velocity: Vec2::new(lid, 0.0),
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let snapshot =
        |s: &LbmSolver| -> Vec<Vec2> { (0..n * n).map(|i| s.node(i % n, i / n).1).collect() };
    let mut prev = snapshot(&s);
    let mut change = f32::INFINITY;
    let mut steps = 0;
    while steps < 200_000 {
        for _ in 0..1000 {
            s.step().unwrap();
        }
        steps += 1000;
        let now = snapshot(&s);
        change = now
            .iter()
            .zip(&prev)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f32::max)
            / lid;
        prev = now;
        if change < 1e-6 {
            break;
        }
    }
    println!("cavity: change per 1000 steps {change:e} of the lid speed after {steps} steps");
    assert!(change < 1e-6, "not steady: {change}");
    // Ghia et al. (1982), Re = 100: u/U on the vertical centreline has its
    // minimum −0.21090 at y/L = 0.4531.
    let umin = (0..n)
        .map(|y| 0.5 * (s.node(n / 2 - 1, y).1.x + s.node(n / 2, y).1.x) / lid)
        .fold(f32::INFINITY, f32::min);
    println!("cavity: min u/U on the centreline {umin} (Ghia −0.21090)");
    assert!(
        (umin + 0.2109).abs() < 0.02 * 0.2109 + 0.005,
        "u_min {umin}"
    );
}

/// How a 1D dam break is run.
#[derive(Clone, Copy)]
struct DamBreak {
    /// Right (downstream) depth, m.
    h_r: f32,
    tau: f32,
    /// `ShallowWater::dry_depth` (m).
    dry: f32,
    /// `ShallowWater::front_depth` (m).
    front: f32,
    /// Along y (a 1 × 400 lattice) instead of x.
    along_y: bool,
}

/// 1D dam break on a flat frictionless bed: 400 nodes over 10 m, dam at 5 m,
/// h_l = 0.005 m; returns the L1 depth error at t = 6 s relative to Σh, and
/// the relative mass drift.
fn dam_break(d: DamBreak, exact: impl Fn(f32) -> f32) -> (f32, f64) {
    let n = 400;
    let (edges, (width, height)) = if d.along_y {
        (
            [
                LbmEdge::Periodic,
                LbmEdge::Periodic,
                LbmEdge::WALL,
                LbmEdge::WALL,
            ],
            (1, n),
        )
    } else {
        (
            [
                LbmEdge::WALL,
                LbmEdge::WALL,
                LbmEdge::Periodic,
                LbmEdge::Periodic,
            ],
            (n, 1),
        )
    };
    let p = LbmParams {
        width,
        height,
        spacing: 10.0 / n as f32,
        time_step: 0.01,
        tau: d.tau,
        smagorinsky: 0.3,
        collision: Collision::TRT,
        model: LbmModel::ShallowWater(ShallowWater {
            dry_depth: d.dry,
            front_depth: d.front,
            ..Default::default()
        }),
        initial_value: 0.005,
        edges,
        ..Default::default()
    };
    let along = |x: Vec2| if d.along_y { x.y } else { x.x };
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.init_with(|x| (if along(x) < 5.0 { 0.005 } else { d.h_r }, Vec2::ZERO));
    let m0 = s.mass();
    for i in 0..600 {
        s.step().unwrap_or_else(|e| panic!("step {i}: {e}"));
    }
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for i in 0..n {
        let xc = (i as f32 + 0.5) * 10.0 / n as f32;
        let he = exact(xc);
        let h = if d.along_y {
            s.node(0, i).0
        } else {
            s.node(i, 0).0
        };
        num += (h - he).abs();
        den += he;
    }
    (num / den, (s.mass() - m0) / m0)
}

const G: f32 = 9.81;
const HL: f32 = 0.005;
const X0: f32 = 5.0;
const T: f32 = 6.0;

/// The rarefaction fan of both dam breaks.
fn fan(x: f32) -> f32 {
    let c0 = (G * HL).sqrt();
    4.0 / (9.0 * G) * (c0 - (x - X0) / (2.0 * T)).powi(2)
}

#[test]
fn dam_break_matches_stoker() {
    let (g, hl, x0, t) = (G, HL, X0, T);
    let c0 = (g * hl).sqrt();
    // Stoker, h_r/h_l = 0.5 (constants from validation-and-limits.md §4a).
    let cm = 0.852596 * c0;
    let hm = 0.726920 * hl;
    let xa = x0 - t * c0;
    let xb = x0 + t * (2.0 * c0 - 3.0 * cm);
    let xc = x0 + t * 0.944391 * c0;
    let stoker = |x: f32| {
        if x <= xa {
            hl
        } else if x <= xb {
            fan(x)
        } else if x <= xc {
            hm
        } else {
            0.5 * hl
        }
    };
    let (e, _) = dam_break(
        DamBreak {
            h_r: 0.5 * hl,
            tau: 0.5 + 1e-3,
            dry: 0.0,
            front: 0.0,
            along_y: false,
        },
        stoker,
    );
    println!("Stoker L1 depth error {:.2} %", 100.0 * e);
    assert!(e <= 0.05, "Stoker L1 {e}");
}

/// Ritter: the same dam break onto a truly dry bed (h_r = 0), along x and
/// along y. The lattice alone cannot carry it: the first dry node takes the
/// deep side's kinetic populations at the lattice speed and goes negative
/// within ~20 steps (with a "dry nodes relax to rest" threshold it runs but
/// the frozen front lags: L1 7.1 %). Nodes shallower than `front_depth` =
/// 0.2 h_l run as HLL finite volumes coupled to the lattice through the
/// links (`lbm::front`). L1 measured: 4.7 / 3.6 / 2.2 / 1.8 / 1.2 / 0.5 % at
/// front_depth 0.1 / 0.15 / 0.2 / 0.25 / 0.3 / 0.5 h_l; finite volumes
/// everywhere (2 h_l) 0.9 %; 0.05 h_l runs but the thin lattice part rings
/// (5.8 %).
#[test]
fn dam_break_matches_ritter() {
    let (g, hl, x0, t) = (G, HL, X0, T);
    let c0 = (g * hl).sqrt();
    let xa = x0 - t * c0;
    let xb = x0 + 2.0 * t * c0;
    let ritter = |x: f32| {
        if x <= xa {
            hl
        } else if x <= xb {
            fan(x)
        } else {
            0.0
        }
    };
    let run = DamBreak {
        h_r: 0.0,
        tau: 0.501,
        dry: 0.0,
        front: 0.2 * hl,
        along_y: false,
    };
    let (e, drift) = dam_break(run, ritter);
    println!(
        "Ritter L1 depth error {:.2} %, mass drift {drift:e}",
        100.0 * e
    );
    assert!(e <= 0.05, "Ritter L1 {e}");
    assert!(drift.abs() <= 1e-5, "Ritter mass drift {drift}");
    let (ey, drift_y) = dam_break(
        DamBreak {
            along_y: true,
            ..run
        },
        ritter,
    );
    println!(
        "Ritter along y: L1 {:.2} %, mass drift {drift_y:e}",
        100.0 * ey
    );
    assert!(ey <= 0.05, "Ritter along y L1 {ey}");
    assert!(drift_y.abs() <= 1e-5, "Ritter along y mass drift {drift_y}");
}

/// A column of water collapsing onto a dry bed in a closed basin with a
/// painted pillar (the wet/dry front in 2D: every link direction, walls,
/// corners): mass is conserved, no step is rejected, the depth stays
/// non-negative, the flow keeps the setup's mirror symmetry, and the result
/// is bit-identical on 1 and 2 threads. Then a wall dragged fast through the
/// wet and dry nodes never makes a step fail or a NaN.
#[test]
fn dry_bed_collapse_in_2d_conserves_mass_and_symmetry() {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let (n, h0) = (96usize, 0.005f32);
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
        ..Default::default()
    };
    let mid = Vec2::splat(n as f32 * 0.025 / 2.0);
    let run = |threads: usize, steps: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
            s.paint(mid + Vec2::new(0.0, 0.6), 0.1, true);
            s.init_with(|x| {
                let d = ((x - mid) * Vec2::new(1.0, 1.3)).length();
                (if d < 0.4 { h0 } else { 0.0 }, Vec2::ZERO)
            });
            let m0 = s.mass();
            let mut min = f32::INFINITY;
            for i in 0..steps {
                s.step().unwrap_or_else(|e| panic!("step {i}: {e}"));
                min = min.min(s.stats().min_value);
            }
            (s, m0, min)
        })
    };
    let (s, m0, min) = run(2, 400);
    let drift = (s.mass() - m0) / m0;
    let mut asym = 0.0f32;
    let mut wet = 0;
    for y in 0..n {
        for x in 0..n / 2 {
            let (a, b) = (s.node(x, y).0, s.node(n - 1 - x, y).0);
            asym = asym.max((a - b).abs() / h0);
            wet += (a > 1e-3 * h0) as usize;
        }
    }
    println!(
        "2D dry-bed collapse: mass drift {drift:e}, min depth {min:e}, mirror asymmetry {asym:e} h0, {wet} wet nodes in the left half, nonfinite {}",
        s.nonfinite()
    );
    assert!(drift.abs() <= 1e-5, "mass drift {drift}");
    assert!(min >= 0.0, "negative depth {min}");
    assert_eq!(s.nonfinite(), 0);
    assert!(asym <= 1e-3, "mirror asymmetry {asym} h0");
    // The water has spread over the dry bed (the column covered ~7 % of
    // the left half).
    assert!(wet > n * n / 4, "only {wet} wet nodes");
    let bits = |s: &LbmSolver| {
        let mut v = Vec::new();
        for y in 0..n {
            for x in 0..n {
                let (h, u, _) = s.node(x, y);
                v.extend([h.to_bits(), u.x.to_bits(), u.y.to_bits()]);
            }
        }
        v
    };
    let (s1, ..) = run(1, 100);
    let (s2, ..) = run(2, 100);
    assert!(bits(&s1) == bits(&s2), "1 vs 2 threads differ");

    // A wall dragged at ~1.5 m/s (0.6 lattice speeds, clamped to 0.3)
    // through the wet front and the dry bed.
    let mut s = s;
    let mut c = Collider::new(
        SharedShape::cuboid(0.3, 0.04),
        Pose::new(mid - Vec2::new(0.8, 0.0), 0.4),
        Contact::default(),
    );
    for i in 0..300 {
        let t = i as f32 * p.time_step;
        c.move_to(Pose::new(
            mid + Vec2::new(0.8 * (t * 2.0).cos(), 0.8 * (t * 2.0).sin()),
            0.4 + t,
        ));
        s.set_colliders(std::slice::from_ref(&c), p.time_step);
        s.step()
            .unwrap_or_else(|e| panic!("dragged wall, step {i}: {e}"));
    }
    assert_eq!(s.nonfinite(), 0);
}

/// Schäfer–Turek 2D-1 (Re = 20) in a shortened 1.1 m channel around a
/// D = 0.1 m cylinder resolved by `n` nodes per diameter, with the given
/// outlet and `outlet_hold`. The parabolic inflow ramps up over `ramp` s
/// (sin², to keep the start-up pressure pulse small); `sample(t, solver)`
/// sees every step up to `total` s. Returns the mean inlet speed.
fn schafer_turek(
    n: usize,
    outlet: LbmEdge,
    hold: f32,
    (ramp, total): (f32, f32),
    mut sample: impl FnMut(f32, &LbmSolver),
) -> f32 {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use bevy_fluid::core::lbm::Profile;
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let dx = 0.1 / n as f32;
    let (umax, nu) = (0.3f32, 1e-3f32);
    let u_lat = 0.06;
    let dt = u_lat * dx / umax;
    let inlet = |speed| LbmEdge::Velocity {
        speed,
        profile: Profile::Parabolic,
        value: None,
    };
    let mut p = LbmParams {
        width: (1.1 / dx).round() as usize,
        height: (0.41 / dx).round() as usize,
        spacing: dx,
        time_step: dt,
        collision: Collision::TRT,
        edges: [inlet(umax), outlet, LbmEdge::WALL, LbmEdge::WALL],
        outlet_hold: hold,
        ..Default::default()
    };
    p.tau = p.tau_for_viscosity(nu);
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let c = Collider::new(
        SharedShape::ball(0.05),
        Pose::new(Vec2::new(0.2, 0.2), 0.0),
        Contact::default(),
    );
    s.set_colliders(&[c], dt);
    let steps = (total / dt) as usize;
    for i in 0..steps {
        let t = (i + 1) as f32 * dt;
        if t <= ramp + dt {
            let r = (std::f32::consts::FRAC_PI_2 * (t / ramp).min(1.0))
                .sin()
                .powi(2);
            let mut q = *s.params();
            q.edges[0] = inlet(umax * r);
            s.set_params(q).unwrap();
        }
        s.step().unwrap();
        sample(t, &s);
    }
    2.0 / 3.0 * umax
}

/// Drag coefficient of the Schäfer–Turek cylinder at `n` nodes per diameter,
/// averaged over the last 3 s of 8 (two periods of the channel's quarter-wave
/// acoustic mode, 4L/c_s ≈ 1.5 s, which the reflecting inlet still excites).
fn cylinder_drag(n: usize) -> f32 {
    let (total, avg) = (8.0f32, 3.0f32);
    let (mut sum, mut count) = (0.0f64, 0usize);
    let hold = LbmParams::default().outlet_hold;
    let outlet = LbmEdge::Pressure { value: 1.0 };
    let umean = schafer_turek(n, outlet, hold, (2.0, total), |t, s| {
        if t > total - avg {
            sum += s.collider_forces()[0].x as f64;
            count += 1;
        }
    });
    2.0 * (sum / count as f64) as f32 / (1000.0 * umean * umean * 0.1)
}

/// With interpolated bounce-back on the collider and the held open outlet:
/// C_D = 5.724 / 5.661 / 5.670 at D = 8 / 16 / 32 nodes (differences 0.063
/// then 0.009; with the reflecting Zou–He outlet 5.700 / 5.646 / 5.645). Plain
/// half-way bounce-back on the rasterised staircase gave 5.80 / 5.76 / 5.70,
/// whose differences (0.036, then 0.061) did not shrink.
#[test]
fn cylinder_drag_converges_with_resolution() {
    let cd: Vec<f32> = [8, 16, 32].iter().map(|&n| cylinder_drag(n)).collect();
    println!("cylinder C_D at D = 8/16/32 nodes: {cd:?} (Schäfer–Turek full channel: 5.58)");
    let (d1, d2) = ((cd[1] - cd[0]).abs(), (cd[2] - cd[1]).abs());
    assert!(d2 < d1, "differences do not shrink: {d1} then {d2}");
    assert!(
        (cd[2] - 5.58).abs() < 0.1 * 5.58,
        "C_D {} far from 5.58",
        cd[2]
    );
}

/// The coursework lattice (65 × 193, Δx 0.05 m, Δt 0.016 s, Zou–He in/out,
/// rails) at τ = 0.5001 with Smagorinsky.
fn coursework(tau: f32) -> LbmParams {
    let (dx, dt) = (0.05f32, 0.016f32);
    let e = dx / dt;
    let g = 9.81;
    let hmax = e * e / g - 0.001;
    let u_in = (0.1 / hmax) * (e - 0.001).min((g * hmax).sqrt()) / 2f32.sqrt();
    LbmParams {
        width: 65,
        height: 193,
        spacing: dx,
        time_step: dt,
        tau,
        smagorinsky: 0.18,
        model: LbmModel::ShallowWater(ShallowWater {
            gravity: g,
            bed_slope: Vec2::new(-0.005, 0.0),
            manning: 0.025,
            dry_depth: 0.0,
            front_depth: 0.0,
        }),
        initial_value: 0.1,
        initial_velocity: Vec2::new(u_in, 0.0),
        edges: [
            LbmEdge::Velocity {
                speed: u_in,
                profile: Default::default(),
                // Depth and velocity both fixed, as in the coursework.
                value: Some(0.1),
            },
            LbmEdge::Pressure { value: 0.1 },
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    }
}

/// The coursework's scene runs 100,000 steps at τ = 0.5001 (Smagorinsky on,
/// no velocity limiter) while clusters are painted and erased: every step
/// accepted, no NaN. Then a wall is dragged up and down across the channel
/// for up to 20,000 steps: in 10 cm of water its wake draws down to a dry
/// spot (Froude ≫ 1) within ~60 steps, which the solver detects and rejects
/// (state kept, no NaN anywhere).
#[test]
fn coursework_scene_survives_100k_steps_with_painting_and_moving_walls() {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let p = coursework(0.5001);
    let dt = p.time_step;
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let mut worst = 0.0f32;
    for i in 0..100_000u32 {
        if i % 2000 == 0 && i < 40_000 {
            let at = Vec2::new(
                0.8 + (i / 2000) as f32 * 0.07,
                2.0 + (i / 4000) as f32 * 0.3,
            );
            s.paint(at, 0.05, true);
        }
        if i == 60_000 {
            s.paint(Vec2::new(1.2, 2.5), 0.4, false);
        }
        s.step().unwrap_or_else(|e| panic!("step {i}: {e}"));
        worst = worst.max(s.stats().max_number);
    }
    assert_eq!(s.nonfinite(), 0);
    println!(
        "coursework 100k steps: max Froude {worst}, mass drift {:e}, painted {}",
        s.stats().mass_drift,
        s.painted_nodes()
    );
    let drag = |s: &mut LbmSolver, steps: u32| -> Result<(), String> {
        let mut c = Collider::new(
            SharedShape::cuboid(0.3, 0.05),
            Pose::new(Vec2::new(1.5, 4.0), 0.3),
            Contact::default(),
        );
        for i in 0..steps {
            let y = 4.0 + 2.0 * ((i as f32) * dt * 0.25).sin();
            c.move_to(Pose::new(Vec2::new(1.5, y), 0.3));
            s.set_colliders(std::slice::from_ref(&c), dt);
            s.step().map_err(|e| format!("step {i}: {e}"))?;
            assert_eq!(s.nonfinite(), 0);
        }
        Ok(())
    };
    let mut free = s.clone();
    let r = drag(&mut free, 20_000);
    println!("moving wall without limiter: {r:?}");
    assert_eq!(free.nonfinite(), 0, "a rejected step must leave no NaN");
}

/// The same dragged wall runs 20,000 steps (every step accepted, no NaN) with
/// the coursework's Froude limiter (0.75) and a 5 mm wet/dry threshold, the
/// two opt-in safeguards; either one alone still lets the wake dry out.
/// Runs the coursework lattice for 20,000 steps while a wall is dragged up
/// and down through its 10 cm of water; returns the smallest depth seen and
/// the last max Froude number.
fn dragged_wall(p: LbmParams) -> (f32, f32) {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let dt = p.time_step;
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    let mut c = Collider::new(
        SharedShape::cuboid(0.3, 0.05),
        Pose::new(Vec2::new(1.5, 4.0), 0.3),
        Contact::default(),
    );
    let mut min = f32::INFINITY;
    for i in 0..20_000u32 {
        let y = 4.0 + 2.0 * ((i as f32) * dt * 0.25).sin();
        c.move_to(Pose::new(Vec2::new(1.5, y), 0.3));
        s.set_colliders(std::slice::from_ref(&c), dt);
        s.step().unwrap_or_else(|e| panic!("step {i}: {e}"));
        min = min.min(s.stats().min_value);
    }
    assert_eq!(s.nonfinite(), 0);
    (min, s.stats().max_number)
}

#[test]
fn coursework_scene_with_a_dragged_wall_runs_with_limiter_and_wet_dry() {
    use bevy_fluid::core::lbm::Limiter;
    let mut p = coursework(0.5001);
    p.limiter = Some(Limiter { max_number: 0.75 });
    if let LbmModel::ShallowWater(s) = &mut p.model {
        s.dry_depth = 0.005;
    }
    let (_, froude) = dragged_wall(p);
    println!("dragged wall: max Froude {froude}");
}

/// The same dragged wall with neither the limiter nor the threshold, but the
/// wet/dry front at half the depth: the shallow, supercritical wake behind
/// the wall (Froude up to ~1.3) runs as finite volumes. (At a quarter of the
/// depth, 2.5 cm, a lattice node in the wake fails near step 1,700: the
/// lattice's shallow water does not survive Froude > 1; with the limiter the
/// wake stays 3.5 cm deep and the front never engages.)
#[test]
fn coursework_scene_with_a_dragged_wall_runs_with_the_wet_dry_front() {
    let mut p = coursework(0.5001);
    if let LbmModel::ShallowWater(s) = &mut p.model {
        s.front_depth = 0.05;
    }
    let (min, froude) = dragged_wall(p);
    assert!(min >= 0.0, "negative depth {min}");
    println!("dragged wall with the front: min depth {min} m, max Froude {froude}");
}

#[test]
fn bit_identical_with_one_and_two_threads() {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let p = coursework(0.52);
            let dt = p.time_step;
            let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
            let mut c = Collider::new(
                SharedShape::ball(0.3),
                Pose::new(Vec2::new(1.5, 3.0), 0.0),
                Contact::default(),
            );
            s.paint(Vec2::new(1.0, 6.0), 0.2, true);
            for i in 0..500 {
                c.move_to(Pose::new(Vec2::new(1.5, 3.0 + i as f32 * 0.004), 0.0));
                s.set_colliders(std::slice::from_ref(&c), dt);
                s.step().unwrap();
            }
            let mut out = Vec::new();
            for y in 0..193 {
                for x in 0..65 {
                    let (h, u, _) = s.node(x, y);
                    out.extend([h.to_bits(), u.x.to_bits(), u.y.to_bits()]);
                }
            }
            (out, s.collider_forces()[0].x.to_bits(), s.mass().to_bits())
        })
    };
    assert!(run(1) == run(2), "1 vs 2 threads differ");
}

#[test]
fn invalid_parameters_are_rejected() {
    let bad = |f: &dyn Fn(&mut LbmParams), field: &str| {
        let mut p = LbmParams::default();
        f(&mut p);
        let e = LbmSolver::new(p, Vec2::ZERO).unwrap_err();
        assert!(e.field.contains(field), "{e} should name {field}");
        println!("{e}");
    };
    bad(&|p| p.tau = 0.5, "tau");
    bad(&|p| p.tau = f32::NAN, "tau");
    bad(&|p| p.width = 0, "width");
    bad(&|p| p.spacing = -1.0, "spacing");
    bad(&|p| p.time_step = 0.0, "time_step");
    bad(&|p| p.edges[0] = LbmEdge::Periodic, "edges.left");
    bad(
        &|p| {
            p.edges[3] = LbmEdge::Velocity {
                speed: 0.1,
                profile: Default::default(),
                value: None,
            }
        },
        "edges.top",
    );
    bad(
        &|p| p.initial_velocity = Vec2::new(100.0, 0.0),
        "initial_velocity",
    );
    bad(
        &|p| {
            p.model = LbmModel::ShallowWater(ShallowWater::default());
            p.initial_value = 100.0;
        },
        "initial_value",
    );
    bad(
        &|p| {
            p.model = LbmModel::ShallowWater(ShallowWater {
                front_depth: -0.01,
                ..Default::default()
            });
            p.initial_value = 0.1;
        },
        "model.front_depth",
    );
}

/// Drag on the Schäfer–Turek cylinder (D = 8 nodes, Re 20: a steady flow)
/// with the given outlet and hold: `(drag samples over the last 4 of 10 s at
/// 10 Hz, mean density drift)`.
fn open_channel(outlet: LbmEdge, hold: f32) -> (Vec<f32>, f64) {
    let (total, window) = (10.0f32, 4.0f32);
    let mut drag = Vec::new();
    let (mut m0, mut m1, mut next) = (None, 0.0, total - window);
    schafer_turek(8, outlet, hold, (1.0, total), |t, s| {
        m0.get_or_insert_with(|| s.mass());
        if t >= next {
            drag.push(s.collider_forces()[0].x);
            next += 0.1;
        }
        m1 = s.mass();
    });
    (drag, m1 / m0.unwrap() - 1.0)
}

/// Relative swing (max − min over mean) and drift (second half's mean over
/// the first half's, minus one) of a series.
fn swing_and_drift(x: &[f32]) -> (f32, f32) {
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    let m = mean(x);
    let (lo, hi) = x
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let (a, b) = x.split_at(x.len() / 2);
    ((hi - lo) / m, mean(b) / mean(a) - 1.0)
}

/// Both open outlets reach a steady drag behind a reflecting inlet with the
/// default `outlet_hold`, and the zero-gradient outlet no longer fills the
/// channel; without the hold the `Pressure` edge rings and `ZeroGradient` fills.
/// (Scan of the hold on this channel, drag swing over the last 4 s: 0.016 %
/// at 0.01, 0.087 % at 0.02, 6.3 % at 0.05, 22 % at 0.1.)
#[test]
fn open_outlets_reach_a_steady_drag_and_hold_their_mass() {
    let hold = LbmParams::default().outlet_hold;
    for (name, outlet) in [
        ("Pressure", LbmEdge::Pressure { value: 1.0 }),
        ("ZeroGradient", LbmEdge::ZeroGradient),
    ] {
        let (drag, mass) = open_channel(outlet, hold);
        let (swing, drift) = swing_and_drift(&drag);
        let (plain, plain_mass) = open_channel(outlet, 0.0);
        let (plain_swing, plain_drift) = swing_and_drift(&plain);
        let mean = drag.iter().sum::<f32>() / drag.len() as f32;
        let cd = 2.0 * mean / (1000.0 * 0.2 * 0.2 * 0.1);
        println!(
            "{name}: held {hold}: drag swing {:.3} %, drift {:.3} %, mass {:+.3} %, C_D {cd:.3}; \
             plain: swing {:.3} %, drift {:.3} %, mass {:+.3} %",
            swing * 100.0,
            drift * 100.0,
            mass * 100.0,
            plain_swing * 100.0,
            plain_drift * 100.0,
            plain_mass * 100.0
        );
        // Steady: the drag moves by less than 0.5 % over 4 s, its halves agree to 0.1 %.
        assert!(swing < 5e-3 && drift.abs() < 1e-3, "{name}: not steady");
        // The mean density stays within 1 % of the held one (no filling up).
        assert!(mass.abs() < 0.01, "{name}: mass {mass}");
        // Schäfer–Turek 2D-1: C_D = 5.58 (this coarse, short channel within 10 %).
        assert!((cd - 5.58).abs() < 0.1 * 5.58, "{name}: C_D {cd}");
        match outlet {
            LbmEdge::Pressure { .. } => assert!(plain_swing > 10.0 * swing),
            _ => assert!(plain_mass > 4.0 * mass.abs()),
        }
    }
}

/// On an open channel the mass changes by what streams in and out: the
/// mass drift is the net inflow through the edge faces plus what the
/// lattice itself does not conserve (here, without colliders, nothing).
#[test]
fn open_channel_mass_is_accounted_by_its_edge_fluxes() {
    use bevy_fluid::core::lbm::Profile;
    for outlet in [LbmEdge::Pressure { value: 1.0 }, LbmEdge::ZeroGradient] {
        for hold in [0.0, LbmParams::default().outlet_hold] {
            let p = LbmParams {
                width: 80,
                height: 30,
                spacing: 0.01,
                time_step: 1e-3,
                tau: 0.8,
                outlet_hold: hold,
                edges: [
                    LbmEdge::Velocity {
                        speed: 0.5,
                        profile: Profile::Parabolic,
                        value: None,
                    },
                    outlet,
                    LbmEdge::WALL,
                    LbmEdge::WALL,
                ],
                ..Default::default()
            };
            let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
            for _ in 0..3000 {
                s.step().unwrap();
            }
            let st = *s.stats();
            println!(
                "{outlet:?}, hold {hold}: drift {:+.4} %, net inflow {:+.4} %, unaccounted {:+.2e}",
                st.mass_drift * 100.0,
                st.net_inflow / (st.mass / (1.0 + st.mass_drift)) * 100.0,
                st.mass_unaccounted
            );
            assert!(
                st.mass_drift.abs() > 1e-3,
                "the channel did not fill or drain"
            );
            // The balance closes to f32 rounding over 3,000 steps.
            assert!(
                st.mass_unaccounted.abs() < 2e-5,
                "{outlet:?}: unaccounted {} of a drift {}",
                st.mass_unaccounted,
                st.mass_drift
            );
        }
    }
}

/// Interpolated (Bouzidi) bounce-back does not conserve mass by itself; the
/// loss of each step is handed back over the links in the next, so a channel
/// past an interpolated cylinder leaves no more mass unaccounted than the
/// same channel with half-way bounce-back (before: 1.2 × 10⁻³ more over 600
/// updates of `lbm_obstacle.ron`).
#[test]
fn interpolated_walls_lose_no_more_mass_than_bounce_back() {
    use bevy_fluid::core::boundary::{Collider, Contact};
    use bevy_fluid::core::solver::FluidSolver;
    use parry2d::math::Pose;
    use parry2d::shape::SharedShape;
    let unaccounted = |interpolated: bool| {
        let (spacing, time_step) = (0.005, 1.0 / 600.0);
        let p = LbmParams {
            tau: 0.56,
            interpolated_walls: interpolated,
            ..LbmParams::channel(120, 40, spacing, time_step, 0.08 * spacing / time_step)
        };
        let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
        s.colliders_mut().push(Collider::new(
            SharedShape::ball(0.021),
            Pose::from_translation(Vec2::new(0.15, 0.1)),
            Contact::default(),
        ));
        let mut notices = Vec::new();
        for _ in 0..300 {
            FluidSolver::update(&mut s, 1.0 / 60.0, &mut notices).unwrap();
        }
        s.stats().mass_unaccounted
    };
    let (bb, bouzidi) = (unaccounted(false), unaccounted(true));
    println!("unaccounted: bounce-back {bb:+.3e}, interpolated {bouzidi:+.3e}");
    assert!(
        (bouzidi - bb).abs() < 2e-5,
        "interpolated walls lose {:+.3e} more than bounce-back",
        bouzidi - bb
    );
}
