//! Scaling: wall time per 1/60 s update against element count for every
//! solver variant, on the flowing scenes of [`super::scenes`], timed from
//! release (the flow's most active phase: the collapse, the first slosh, the
//! channel's start-up).

use super::scenes;
use crate::core::flip::{FlipParams, FlipPressure};
use crate::core::lbm::Collision;
use crate::core::solver::FluidSolver;
use crate::core::sph::{PressureSolver, SphParams};
use crate::core::timing::Stage;
use std::time::{Duration, Instant};

/// One fixed update of simulated time (s).
pub const UPDATE: f32 = 1.0 / 60.0;

/// A solver and the settings the report times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    /// `SPH`, `FLIP` or `LBM`.
    pub method: &'static str,
    /// The setting's short name (a CSV key).
    pub name: &'static str,
    /// What it is, for the report's table.
    pub label: &'static str,
}

/// Every variant the report times, in table order.
pub const VARIANTS: &[Variant] = &[
    Variant {
        method: "SPH",
        name: "clavet",
        label: "Clavet double-density relaxation",
    },
    Variant {
        method: "SPH",
        name: "iisph",
        label: "IISPH, relaxed Jacobi to 0.1 % mean",
    },
    Variant {
        method: "SPH",
        name: "pbf",
        label: "position-based (8 iterations, 1 % max)",
    },
    Variant {
        method: "SPH",
        name: "dfsph",
        label: "divergence-free (0.1 % mean, 2 % max)",
    },
    Variant {
        method: "FLIP",
        name: "multigrid",
        label: "multigrid-PCG to 1e-4 (default)",
    },
    Variant {
        method: "FLIP",
        name: "fast",
        label: "two multigrid-PCG iterations, Euler (cheapest)",
    },
    Variant {
        method: "FLIP",
        name: "mic",
        label: "MIC(0)-PCG to 1e-4",
    },
    Variant {
        method: "FLIP",
        name: "jacobi",
        label: "coursework: Jacobi 15, CFL 1",
    },
    Variant {
        method: "LBM",
        name: "ns_bgk",
        label: "Navier–Stokes, BGK",
    },
    Variant {
        method: "LBM",
        name: "ns_trt",
        label: "Navier–Stokes, TRT",
    },
    Variant {
        method: "LBM",
        name: "swe",
        label: "shallow water, BGK + Smagorinsky",
    },
];

/// What one variant measured at one size.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalingRow {
    /// The variant timed.
    pub variant: Variant,
    /// Particles or fluid nodes.
    pub elements: usize,
    /// Updates timed.
    pub updates: u32,
    /// Wall time per 1/60 s update (ms), all substeps.
    pub ms_per_update: f64,
    /// Substeps (SPH, FLIP) or lattice steps (LBM) per update.
    pub substeps_per_update: f64,
    /// Wall time per substep (ms).
    pub ms_per_substep: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Solver memory per element (B).
    pub bytes_per_element: f64,
    /// Rayon threads.
    pub threads: usize,
    /// Per-stage wall time (ms per update), in run order, stages that ran.
    pub stages: Vec<(&'static str, f64)>,
}

impl ScalingRow {
    /// Updates per wall second.
    pub fn updates_per_second(&self) -> f64 {
        1e3 / self.ms_per_update
    }
}

/// The row of `variant` whose element count is nearest `n` (on a log scale):
/// the size the report's comparison table and stage split show.
pub fn nearest(rows: &[ScalingRow], variant: Variant, n: usize) -> Option<&ScalingRow> {
    let d = |r: &ScalingRow| ((r.elements as f64).ln() - (n as f64).ln()).abs();
    rows.iter()
        .filter(|r| r.variant == variant)
        .min_by(|a, b| d(a).total_cmp(&d(b)))
}

/// How long one case may run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Most updates timed.
    pub updates: u32,
    /// Updates stop once this much wall time is spent (at least 2 run).
    pub time: Duration,
    /// A variant's larger sizes are skipped once an update takes longer (ms).
    pub max_ms_per_update: f64,
}

/// Times `variant` at ~`n` elements; `Err` names why the case did not run.
pub fn measure(
    variant: Variant,
    n: usize,
    budget: Budget,
    threads: usize,
) -> Result<ScalingRow, String> {
    let sph = |solver| {
        scenes::sph_dam_break(
            n,
            SphParams {
                solver,
                ..Default::default()
            },
        )
    };
    let flip = |params| scenes::flip_slosh(n, params);
    match variant.name {
        "clavet" => run(sph(PressureSolver::Clavet), variant, budget, threads),
        "iisph" => run(
            sph(PressureSolver::Incompressible),
            variant,
            budget,
            threads,
        ),
        "pbf" => run(sph(PressureSolver::PositionBased), variant, budget, threads),
        "dfsph" => run(
            sph(PressureSolver::DivergenceFree),
            variant,
            budget,
            threads,
        ),
        "multigrid" => run(flip(FlipParams::default()), variant, budget, threads),
        "fast" => run(flip(FlipParams::fast()), variant, budget, threads),
        "mic" => run(
            flip(FlipParams {
                pressure: FlipPressure::Pcg,
                ..Default::default()
            }),
            variant,
            budget,
            threads,
        ),
        "jacobi" => run(flip(FlipParams::coursework()), variant, budget, threads),
        "ns_bgk" => run(
            scenes::lbm_channel(n, Collision::Bgk),
            variant,
            budget,
            threads,
        ),
        "ns_trt" => run(
            scenes::lbm_channel(n, Collision::TRT),
            variant,
            budget,
            threads,
        ),
        "swe" => run(scenes::swe_channel(n), variant, budget, threads),
        other => Err(format!("unknown variant {other}")),
    }
}

/// Times whole updates of `solver` (built on this thread, stepped in the pool).
fn run<S: FluidSolver>(
    mut solver: S,
    variant: Variant,
    budget: Budget,
    threads: usize,
) -> Result<ScalingRow, String> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())?;
    pool.install(|| {
        let mut notices = Vec::new();
        let mut stages = vec![Duration::ZERO; S::Stage::ALL.len()];
        let (mut total, mut substeps, mut updates) = (Duration::ZERO, 0u64, 0u32);
        // A coarse lattice takes a step only every few updates: run until one ran.
        while (updates < budget.updates.max(2) && (updates < 2 || total < budget.time))
            || (substeps == 0 && updates < 1000)
        {
            let t = Instant::now();
            solver
                .update(UPDATE, &mut notices)
                .map_err(|e| format!("{} at update {updates}: {e}", variant.name))?;
            total += t.elapsed();
            for (k, st) in solver.timers().stages().iter().enumerate() {
                stages[k] += st.time;
            }
            substeps += solver.substeps() as u64;
            updates += 1;
        }
        let ms = total.as_secs_f64() * 1e3 / updates as f64;
        let elements = solver.elements();
        let per_update = |d: &Duration| d.as_secs_f64() * 1e3 / updates as f64;
        Ok(ScalingRow {
            variant,
            elements,
            updates,
            ms_per_update: ms,
            substeps_per_update: substeps as f64 / updates as f64,
            ms_per_substep: total.as_secs_f64() * 1e3 / substeps.max(1) as f64,
            real_time_factor: UPDATE as f64 * 1e3 / ms,
            bytes_per_element: solver.memory_bytes() as f64 / elements.max(1) as f64,
            threads,
            stages: S::Stage::ALL
                .iter()
                .zip(&stages)
                .filter(|(_, d)| !d.is_zero())
                .map(|(s, d)| (s.name(), per_update(d)))
                .collect(),
        })
    })
}
