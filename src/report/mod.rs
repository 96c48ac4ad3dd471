//! The method report's measurements (engine-free: the solver core only):
//! [`scaling`] times every solver variant's updates against element count,
//! [`tradeoff`] sweeps each one's accuracy knob against analytic references,
//! on the flowing [`scenes`]. `cargo run --release --example report` runs
//! them, writes the CSV files with [`write_scaling_csv`] and
//! [`write_tradeoff_csv`], and draws the plots and `REPORT.md`.

pub mod scaling;
pub mod scenes;
pub mod tradeoff;

pub use scaling::{Budget, ScalingRow, VARIANTS, Variant};
pub use tradeoff::{Size, TradeoffRow};

use std::fmt::Write as _;

/// The columns of `scaling.csv`.
pub const SCALING_COLUMNS: &[&str] = &[
    "method",
    "variant",
    "elements",
    "threads",
    "updates",
    "ms_per_update",
    "updates_per_s",
    "substeps_per_update",
    "ms_per_substep",
    "real_time_factor",
    "bytes_per_element",
];

/// The columns of `tradeoff.csv`.
pub const TRADEOFF_COLUMNS: &[&str] = &[
    "method",
    "variant",
    "knob",
    "value",
    "cost_ms_per_simulated_s",
    "error",
    "error_value",
];

/// `scaling.csv`: one row per variant and size.
pub fn write_scaling_csv(rows: &[ScalingRow]) -> String {
    let mut out = SCALING_COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{:.4},{:.3},{:.3},{:.5},{:.4},{:.1}",
            r.variant.method,
            r.variant.name,
            r.elements,
            r.threads,
            r.updates,
            r.ms_per_update,
            r.updates_per_second(),
            r.substeps_per_update,
            r.ms_per_substep,
            r.real_time_factor,
            r.bytes_per_element
        );
    }
    out
}

/// `stages.csv`: the per-stage split (ms per update) of each row.
pub fn write_stages_csv(rows: &[ScalingRow]) -> String {
    let mut out = String::from("method,variant,elements,stage,ms_per_update\n");
    for r in rows {
        for (stage, ms) in &r.stages {
            let _ = writeln!(
                out,
                "{},{},{},{},{:.4}",
                r.variant.method, r.variant.name, r.elements, stage, ms
            );
        }
    }
    out
}

/// `tradeoff.csv`: one row per knob value and error.
pub fn write_tradeoff_csv(rows: &[TradeoffRow]) -> String {
    let mut out = TRADEOFF_COLUMNS.join(",");
    out.push('\n');
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{:.4},{},{:.6e}",
            r.method, r.variant, r.knob, r.value, r.cost_ms_per_s, r.error, r.error_value
        );
    }
    out
}

/// The machine the figures come from: CPU model, logical cores and the
/// widest SIMD level the CPU offers.
pub fn machine() -> (String, usize, &'static str) {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cpu, cores, simd())
}

fn simd() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "AVX-512";
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return "AVX2";
        }
        if std::arch::is_x86_feature_detected!("sse4.2") {
            return "SSE4.2";
        }
        "SSE2"
    }
    #[cfg(target_arch = "aarch64")]
    {
        "NEON"
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        "scalar"
    }
}
