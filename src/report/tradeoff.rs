//! Trade-off: error against cost (wall ms per simulated second) as each
//! solver's accuracy knob sweeps, against analytic references where they
//! exist and conservation laws where they do not.
//!
//! | method | knob | errors |
//! |---|---|---|
//! | SPH (PBF, DFSPH, IISPH, Clavet) | iterations / tolerance / stiffness / substeps on the dam break | mean and max compression (worst sampled update) |
//! | SPH (PBF, DFSPH, IISPH) | iterations / tolerance on a still column | floor pressure against ρ₀ g H |
//! | FLIP multigrid-PCG, fast, MIC-PCG, Jacobi | tolerance / iterations / CFL / sweeps on the slosh | mean relative residual, max divergence, \|volume drift\| |
//! | FLIP multigrid-PCG | resolution, flipness on a standing wave | period error against linear theory, amplitude lost per period |
//! | LBM BGK, TRT | resolution (diffusive scaling) | Taylor–Green L2 velocity error at a quarter decay time; Poiseuille max error |
//! | LBM BGK, TRT | lattice Mach number (acoustic scaling, fixed ν) | Taylor–Green L2 error |
//! | LBM BGK, TRT | τ (bisection) | the lowest stable viscosity behind a cylinder at lattice speed 0.1 |

use super::scaling::UPDATE;
use super::scenes;
use crate::core::flip::{FlipParams, FlipPressure, FlipSolver};
use crate::core::lbm::{Collision, LbmEdge, LbmParams, LbmSolver};
use crate::core::sph::{
    DivergenceFreeParams, IncompressibleParams, PositionBasedParams, PressureSolver, SphParams,
    SphSolver,
};
use glam::Vec2;
use std::time::Instant;

/// One point of a sweep: the knob's value, what it cost and one error it left.
#[derive(Debug, Clone, PartialEq)]
pub struct TradeoffRow {
    /// `SPH`, `FLIP` or `LBM`.
    pub method: &'static str,
    /// The solver variant (a curve of the plot).
    pub variant: &'static str,
    /// The knob swept.
    pub knob: &'static str,
    /// Its value.
    pub value: f64,
    /// Wall time per simulated second (ms).
    pub cost_ms_per_s: f64,
    /// The error's name.
    pub error: &'static str,
    /// The error (relative, dimensionless, unless its name says otherwise).
    pub error_value: f64,
}

/// How large the sweeps' scenes are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// For the test: seconds in all.
    Tiny,
    /// `--quick`: a few minutes.
    Quick,
    /// The full report.
    Full,
}

impl Size {
    fn pick<T: Copy>(self, tiny: T, quick: T, full: T) -> T {
        match self {
            Size::Tiny => tiny,
            Size::Quick => quick,
            Size::Full => full,
        }
    }
}

/// Every sweep, in order; `progress` is told each sweep's name as it starts.
pub fn sweeps(size: Size, mut progress: impl FnMut(&str)) -> Vec<TradeoffRow> {
    let mut rows = Vec::new();
    progress("SPH sweeps");
    rows.extend(sph(size));
    progress("FLIP sweeps");
    rows.extend(flip(size));
    progress("LBM Taylor–Green and Poiseuille");
    rows.extend(lbm_accuracy(size));
    progress("LBM stability limit");
    rows.extend(lbm_stability(size));
    rows
}

/// Runs a dam break for `seconds`; (ms per simulated s, worst mean and max
/// compression of the updates).
fn sph_run(n: usize, params: SphParams, seconds: f32) -> (f64, f64, f64) {
    let mut s: SphSolver = scenes::sph_dam_break(n, params);
    let updates = (seconds / UPDATE).round().max(1.0) as u32;
    let (mut wall, mut mean, mut max) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..updates {
        let t = Instant::now();
        s.step(UPDATE).expect("valid step");
        wall += t.elapsed().as_secs_f64();
        let (a, b) = s.measured_compression();
        mean = mean.max(a as f64);
        max = max.max(b as f64);
    }
    (wall * 1e3 / (updates as f64 * UPDATE as f64), mean, max)
}

/// Position-based with exactly `iterations` per substep (no early stop).
fn pbf(iterations: u32) -> SphParams {
    SphParams {
        solver: PressureSolver::PositionBased,
        position_based: PositionBasedParams {
            iterations,
            max_density_error: 0.0,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Divergence-free to a mean `tol`; the max target follows the mean's (the
/// default pair is 0.1 % / 2 %).
fn dfsph(tol: f64) -> SphParams {
    SphParams {
        solver: PressureSolver::DivergenceFree,
        divergence_free: DivergenceFreeParams {
            density_error: tol as f32,
            density_error_max: (20.0 * tol as f32).min(0.5),
            ..Default::default()
        },
        ..Default::default()
    }
}

/// IISPH (its default Jacobi solve) to a mean `tol`.
fn iisph(tol: f64) -> SphParams {
    SphParams {
        solver: PressureSolver::Incompressible,
        incompressible: IncompressibleParams {
            tolerance: tol as f32,
            ..Default::default()
        },
        ..Default::default()
    }
}

fn sph(size: Size) -> Vec<TradeoffRow> {
    let n = size.pick(300, 2_000, 5_000);
    let seconds = size.pick(0.25, 0.5, 1.0);
    let mut rows = Vec::new();
    let mut push = |variant, knob, value: f64, (cost, mean, max): (f64, f64, f64)| {
        for (error, e) in [("compression_mean", mean), ("compression_max", max)] {
            rows.push(TradeoffRow {
                method: "SPH",
                variant,
                knob,
                value,
                cost_ms_per_s: cost,
                error,
                error_value: e,
            });
        }
    };
    for it in [1u32, 2, 4, 8, 16] {
        push("pbf", "iterations", it as f64, sph_run(n, pbf(it), seconds));
    }
    for tol in [3e-2, 1e-2, 3e-3, 1e-3] {
        push("dfsph", "tolerance", tol, sph_run(n, dfsph(tol), seconds));
    }
    for tol in [3e-2, 1e-2, 3e-3, 1e-3] {
        push("iisph", "tolerance", tol, sph_run(n, iisph(tol), seconds));
    }
    // Clavet's density is held by its stiffness (its substeps follow it:
    // the stable step shrinks as 1/√k).
    for k in [50.0, 100.0, 200.0, 400.0, 800.0] {
        let d = crate::core::sph::ClavetParams::default();
        let p = SphParams {
            solver: PressureSolver::Clavet,
            clavet: crate::core::sph::ClavetParams {
                stiffness: k as f32,
                near_stiffness: k as f32 * d.near_stiffness / d.stiffness,
                ..d
            },
            ..Default::default()
        };
        push("clavet", "stiffness", k, sph_run(n, p, seconds));
    }
    // Position-based substeps (at the default 8 iterations): the other way
    // to buy density, Δt² per pass.
    for sub in [1u32, 2, 4, 8] {
        let p = SphParams {
            solver: PressureSolver::PositionBased,
            min_substeps: sub,
            ..Default::default()
        };
        push("pbf", "substeps", sub as f64, sph_run(n, p, seconds));
    }
    rows.extend(sph_hydrostatic(size));
    rows
}

/// Settles a still column and fits its pressure: (ms per simulated s, the
/// floor pressure's relative error against ρ₀ g H, averaged over the last
/// quarter of the run, since one substep's pressure carries its share of
/// the correction).
fn hydrostatic_run(size: Size, params: SphParams) -> (f64, f64) {
    let (w, depth) = size.pick((0.1, 0.15), (0.2, 0.3), (0.4, 0.5));
    let (settle, measure) = size.pick((45u32, 15u32), (120, 60), (120, 60));
    let mut s = scenes::sph_column(w, depth, 0.01, params);
    let expect = (params.density * -params.gravity.y * depth) as f64;
    let (mut wall, mut floor) = (0.0f64, 0.0f64);
    for k in 0..settle + measure {
        let t = Instant::now();
        s.step(UPDATE).expect("valid step");
        wall += t.elapsed().as_secs_f64();
        if k >= settle {
            floor += scenes::pressure_fit(&s, w, depth).0 / measure as f64;
        }
    }
    let simulated = (settle + measure) as f64 * UPDATE as f64;
    (wall * 1e3 / simulated, (floor / expect - 1.0).abs())
}

/// The hydrostatic pressure error of the solvers whose pressure is in pascals
/// (Clavet's relaxation has none), as their accuracy knobs sweep.
fn sph_hydrostatic(size: Size) -> Vec<TradeoffRow> {
    let mut rows = Vec::new();
    let mut push = |variant, knob, value: f64, (cost, e): (f64, f64)| {
        rows.push(TradeoffRow {
            method: "SPH",
            variant,
            knob,
            value,
            cost_ms_per_s: cost,
            error: "hydrostatic_pressure",
            error_value: e,
        });
    };
    for tol in [3e-2, 1e-2, 3e-3, 1e-3] {
        push("dfsph", "tolerance", tol, hydrostatic_run(size, dfsph(tol)));
    }
    for tol in [3e-2, 1e-2, 3e-3, 1e-3] {
        push("iisph", "tolerance", tol, hydrostatic_run(size, iisph(tol)));
    }
    for it in [2u32, 4, 8, 16] {
        push(
            "pbf",
            "iterations",
            it as f64,
            hydrostatic_run(size, pbf(it)),
        );
    }
    rows
}

/// Sloshes for `seconds`; (ms per simulated s, mean residual, max
/// divergence, |volume drift| at the end).
fn flip_run(n: usize, params: FlipParams, seconds: f32) -> (f64, f64, f64, f64) {
    let mut s: FlipSolver = scenes::flip_slosh(n, params);
    let updates = (seconds / UPDATE).round().max(1.0) as u32;
    let (mut wall, mut residual, mut divergence) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..updates {
        let t = Instant::now();
        s.step(UPDATE).expect("valid step");
        wall += t.elapsed().as_secs_f64();
        residual += s.stats.residual;
        divergence = divergence.max(s.stats.divergence);
    }
    (
        wall * 1e3 / (updates as f64 * UPDATE as f64),
        residual / updates as f64,
        divergence,
        s.stats.volume_drift.abs(),
    )
}

fn flip(size: Size) -> Vec<TradeoffRow> {
    let n = size.pick(1_000, 5_000, 20_000);
    let seconds = size.pick(0.5, 1.0, 2.0);
    let mut rows = Vec::new();
    let mut push = |variant, knob, value: f64, (cost, res, div, drift): (f64, f64, f64, f64)| {
        for (error, e) in [
            ("residual", res),
            ("divergence", div),
            ("volume_drift", drift),
        ] {
            rows.push(TradeoffRow {
                method: "FLIP",
                variant,
                knob,
                value,
                cost_ms_per_s: cost,
                error,
                error_value: e,
            });
        }
    };
    for tol in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6] {
        let p = FlipParams {
            tolerance: tol as f32,
            ..Default::default()
        };
        push("multigrid", "tolerance", tol, flip_run(n, p, seconds));
    }
    // The fast preset: multigrid-PCG capped at a few iterations.
    for it in [1u32, 2, 4, 8] {
        let p = FlipParams {
            max_iterations: it,
            ..FlipParams::fast()
        };
        push("fast", "iterations", it as f64, flip_run(n, p, seconds));
    }
    for tol in [1e-1, 1e-2, 1e-3, 1e-4, 1e-5] {
        let p = FlipParams {
            pressure: FlipPressure::Pcg,
            tolerance: tol as f32,
            ..Default::default()
        };
        push("mic", "tolerance", tol, flip_run(n, p, seconds));
    }
    // The CFL number sets the substeps: the volume held per substep.
    for cfl in [0.5, 1.0, 2.0, 5.0, 10.0] {
        let p = FlipParams {
            cfl: cfl as f32,
            ..Default::default()
        };
        push("multigrid", "cfl", cfl, flip_run(n, p, seconds));
    }
    for sweeps in [5u32, 15, 50, 150] {
        let p = FlipParams {
            jacobi_iterations: sweeps,
            ..FlipParams::coursework()
        };
        push("jacobi", "sweeps", sweeps as f64, flip_run(n, p, seconds));
    }
    let mut wave = |knob, value: f64, p: FlipParams| {
        if let Some((cost, period, damping)) = standing_wave(p) {
            for (error, e) in [("wave_period", period), ("wave_damping", damping)] {
                rows.push(TradeoffRow {
                    method: "FLIP",
                    variant: "multigrid",
                    knob,
                    value,
                    cost_ms_per_s: cost,
                    error,
                    error_value: e,
                });
            }
        }
    };
    // The wave's flow is slow: at 60 updates/s the CFL never binds, so
    // the resolution is the knob (cells per metre).
    let cells: &[f64] = size.pick(
        &[16.0, 24.0, 32.0],
        &[16.0, 32.0, 48.0],
        &[16.0, 32.0, 48.0, 64.0],
    );
    for &n in cells {
        wave(
            "resolution",
            n,
            FlipParams {
                cell_size: 1.0 / n as f32,
                ..Default::default()
            },
        );
    }
    let h = 1.0 / cells[cells.len() - 1] as f32;
    for flipness in [0.0, 0.5, 0.9, 0.95, 0.99] {
        wave(
            "flipness",
            flipness,
            FlipParams {
                cell_size: h,
                flipness: flipness as f32,
                ..Default::default()
            },
        );
    }
    rows
}

/// A standing wave (1 m tank, 0.5 m deep, η = 5 cm cos πx) for two
/// periods after its first crossing: (ms per simulated s, relative period
/// error against ω² = g k tanh kh from the centre of mass's zero crossings,
/// amplitude lost per period as a fraction of the first full swing). `None`
/// without 5 crossings.
fn standing_wave(p: FlipParams) -> Option<(f64, f64, f64)> {
    let b = crate::core::boundary::Boundaries::new(crate::core::boundary::DomainBox::closed(
        Vec2::ZERO,
        Vec2::ONE,
    ));
    let mut s = FlipSolver::new(p, b).ok()?;
    let k = std::f32::consts::PI;
    s.fill_where(Vec2::ZERO, Vec2::ONE, Vec2::ZERO, |q| {
        q.y < 0.5 + 0.05 * (k * q.x).cos()
    });
    let omega = (9.81f64 * k as f64 * (k as f64 * 0.5).tanh()).sqrt();
    let period = std::f64::consts::TAU / omega;
    let centre = |s: &FlipSolver| {
        let q = &s.particles.pos;
        q.iter().map(|q| q.x as f64).sum::<f64>() / q.len() as f64 - 0.5
    };
    let (mut crossings, mut peaks) = (Vec::new(), vec![0.0f64]);
    let (mut prev, mut t, mut wall) = (centre(&s), 0.0f64, 0.0f64);
    while crossings.len() < 5 && t < 4.0 * period {
        let clock = Instant::now();
        s.step(UPDATE).ok()?;
        wall += clock.elapsed().as_secs_f64();
        t += UPDATE as f64;
        let x = centre(&s);
        if (x > 0.0) != (prev > 0.0) {
            crossings.push(t - UPDATE as f64 * x / (x - prev));
            peaks.push(0.0);
        }
        let last = peaks.last_mut().expect("one swing");
        *last = last.max(x.abs());
        prev = x;
    }
    if crossings.len() < 5 {
        return None;
    }
    let measured = (crossings[4] - crossings[0]) / 2.0;
    // Swings 1..=4 between crossings (swing 0 is the release's half swing).
    let (first, last) = (peaks[1], peaks[4]);
    let damping = if first > 0.0 {
        (1.0 - last / first).max(0.0) / 1.5
    } else {
        0.0
    };
    Some((wall * 1e3 / t, (measured / period - 1.0).abs(), damping))
}

/// Taylor–Green vortex (1 m periodic box, U₀ = 1 cm/s, ν = 10⁻³ m²/s) on
/// `n²` nodes with substep `dt`, run to a quarter of the decay time; (ms per
/// simulated s, L2 velocity error relative to the amplitude). `None` if the
/// lattice rejects the settings or goes unstable.
fn taylor_green(n: usize, dt: f32, collision: Collision) -> Option<(f64, f64)> {
    let (u0, nu) = (0.01f32, 1e-3f32);
    let dx = 1.0 / n as f32;
    let mut p = LbmParams {
        width: n,
        height: n,
        spacing: dx,
        time_step: dt,
        collision,
        edges: [LbmEdge::Periodic; 4],
        ..Default::default()
    };
    p.tau = p.tau_for_viscosity(nu);
    let k = std::f32::consts::TAU;
    let td = 1.0 / (2.0 * nu * k * k);
    let field = |x: Vec2, t: f32| {
        let d = (-t / td).exp();
        let u = Vec2::new(
            -u0 * (k * x.x).cos() * (k * x.y).sin() * d,
            u0 * (k * x.x).sin() * (k * x.y).cos() * d,
        );
        // ρ = 1 + p / c_s² in lattice units, c_s² = e²/3.
        let e2 = (dx / dt) * (dx / dt);
        let pr = -0.25 * u0 * u0 * ((2.0 * k * x.x).cos() + (2.0 * k * x.y).cos()) * d * d;
        (1.0 + 3.0 * pr / e2, u)
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).ok()?;
    s.init_with(|x| field(x, 0.0));
    let steps = ((0.25 * td) / dt).round().max(1.0) as usize;
    let t = Instant::now();
    for _ in 0..steps {
        s.step().ok()?;
    }
    let wall = t.elapsed().as_secs_f64();
    let time = steps as f32 * dt;
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for y in 0..n {
        for x in 0..n {
            let (_, u, _) = s.node(x, y);
            let (_, ue) = field(s.node_pos(x, y), time);
            num += (u - ue).length_squared() as f64;
            den += ue.length_squared() as f64;
        }
    }
    Some((wall * 1e3 / time as f64, (num / den).sqrt()))
}

/// Body-force Poiseuille flow across a 0.1 m channel (ν = 10⁻³ m²/s, 1 cm/s
/// on the axis) on `h` nodes, τ fixed (diffusive scaling), run to steady
/// state; (ms per simulated s, max error relative to the centre speed).
fn poiseuille(h: usize, tau: f32, collision: Collision) -> Option<(f64, f64)> {
    let (width, nu, umax) = (0.1f32, 1e-3f32, 0.01f32);
    let dx = width / h as f32;
    let dt = (tau - 0.5) / 3.0 * dx * dx / nu;
    let a = 8.0 * nu * umax / (width * width);
    let p = LbmParams {
        width: 4,
        height: h,
        spacing: dx,
        time_step: dt,
        tau,
        collision,
        body_force: Vec2::new(a, 0.0),
        edges: [
            LbmEdge::Periodic,
            LbmEdge::Periodic,
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).ok()?;
    // Ten viscous times of the channel (width² / ν) reach steady state.
    let time = 3.0 * width * width / nu;
    let steps = (time / dt).round() as usize;
    let t = Instant::now();
    for _ in 0..steps {
        s.step().ok()?;
    }
    let wall = t.elapsed().as_secs_f64();
    let mut err = 0.0f64;
    for y in 0..h {
        let d = (y as f32 + 0.5) * dx;
        let exact = a / (2.0 * nu) * d * (width - d);
        let (_, u, _) = s.node(1, y);
        err = err.max(((u.x - exact).abs() / umax) as f64);
    }
    Some((wall * 1e3 / (steps as f64 * dt as f64), err))
}

fn lbm_accuracy(size: Size) -> Vec<TradeoffRow> {
    let mut rows = Vec::new();
    let curves = [("ns_bgk", Collision::Bgk), ("ns_trt", Collision::TRT)];
    let resolutions: &[usize] = size.pick(&[8, 16, 32], &[16, 32, 64], &[16, 32, 64, 128]);
    for (variant, c) in curves {
        for &n in resolutions {
            // τ = 0.65 at every resolution: Δt ∝ Δx², the lattice Mach ∝ 1/n.
            let dx = 1.0 / n as f32;
            let dt = 0.05 * dx * dx / 1e-3;
            if let Some((cost, e)) = taylor_green(n, dt, c) {
                rows.push(TradeoffRow {
                    method: "LBM",
                    variant,
                    knob: "resolution",
                    value: n as f64,
                    cost_ms_per_s: cost,
                    error: "taylor_green_l2",
                    error_value: e,
                });
            }
        }
        let n = size.pick(16, 32, 64);
        for mach in [0.02, 0.05, 0.1, 0.2] {
            // The lattice Mach U₀Δt/Δx sets Δt (acoustic scaling at fixed ν).
            let dt = mach as f32 / n as f32 / 0.01;
            if let Some((cost, e)) = taylor_green(n, dt, c) {
                rows.push(TradeoffRow {
                    method: "LBM",
                    variant,
                    knob: "lattice_mach",
                    value: mach,
                    cost_ms_per_s: cost,
                    error: "taylor_green_l2",
                    error_value: e,
                });
            }
        }
        for &h in size.pick(&[8usize, 16][..], &[8, 16, 32], &[8, 16, 32, 64]) {
            if let Some((cost, e)) = poiseuille(h, 0.8, c) {
                rows.push(TradeoffRow {
                    method: "LBM",
                    variant,
                    knob: "resolution",
                    value: h as f64,
                    cost_ms_per_s: cost,
                    error: "poiseuille_max",
                    error_value: e,
                });
            }
        }
    }
    rows
}

/// Whether the cylinder channel of [`scenes::lbm_channel`] runs `steps`
/// lattice steps at `tau` without a rejected step or a speed above three
/// times the inlet's; and its wall ms per simulated s.
fn channel_stable(nodes: usize, collision: Collision, tau: f32, steps: u32) -> (bool, f64) {
    let mut s = scenes::lbm_channel(nodes, collision);
    let mut p = *s.params();
    p.tau = tau;
    if s.set_params(p).is_err() {
        return (false, 0.0);
    }
    let inlet = scenes::LBM_CHANNEL_INLET;
    let t = Instant::now();
    let mut notices = Vec::new();
    use crate::core::solver::FluidSolver;
    let mut done = 0;
    let ok = loop {
        if done >= steps {
            break true;
        }
        if s.update(p.time_step, &mut notices).is_err() || s.stats().max_speed > 3.0 * inlet {
            break false;
        }
        done += 1;
    };
    let sim = done.max(1) as f64 * p.time_step as f64;
    (ok, t.elapsed().as_secs_f64() * 1e3 / sim)
}

fn lbm_stability(size: Size) -> Vec<TradeoffRow> {
    let nodes = size.pick(1_500, 4_000, 16_000);
    let steps = size.pick(400, 1_500, 4_000);
    let mut rows = Vec::new();
    for (variant, c) in [("ns_bgk", Collision::Bgk), ("ns_trt", Collision::TRT)] {
        // Bisection on τ − ½ over a log scale between 10⁻⁴ and 0.1.
        let (mut lo, mut hi) = (1e-4f32.ln(), 0.1f32.ln());
        let (stable_hi, mut cost) = channel_stable(nodes, c, 0.5 + hi.exp(), steps);
        if !stable_hi {
            continue;
        }
        for _ in 0..size.pick(5, 8, 10) {
            let mid = 0.5 * (lo + hi);
            let (ok, c_ms) = channel_stable(nodes, c, 0.5 + mid.exp(), steps);
            if ok {
                hi = mid;
                cost = c_ms;
            } else {
                lo = mid;
            }
        }
        // ν = (τ − ½)/3 · Δx²/Δt on the scene's own lattice.
        let lp = *scenes::lbm_channel(nodes, c).params();
        let nu = hi.exp() / 3.0 * lp.spacing * lp.spacing / lp.time_step;
        rows.push(TradeoffRow {
            method: "LBM",
            variant,
            knob: "stability",
            value: nodes as f64,
            cost_ms_per_s: cost,
            error: "lowest_stable_viscosity_m2_s",
            error_value: nu as f64,
        });
    }
    rows
}
