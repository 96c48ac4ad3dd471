//! The method report's measurements at a tiny size: every CSV row is finite
//! and has the expected columns, and each accuracy knob does what it says
//! (the PCG residual falls with the tolerance and the iteration cap, the
//! Taylor–Green error with the resolution, the SPH compression with the
//! position-based iterations; the tightest divergence-free solve is
//! hydrostatic).

use bevy_fluid::report::{
    self, Budget, SCALING_COLUMNS, Size, TRADEOFF_COLUMNS, TradeoffRow, VARIANTS,
};
use std::time::Duration;

/// Parses a CSV written by the report: the header, then rows of as many
/// fields, the numeric ones (all but the text columns) finite.
fn check_csv(text: &str, columns: &[&str], text_columns: &[&str]) -> usize {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    assert_eq!(header, columns, "columns");
    let mut rows = 0;
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), columns.len(), "row {line:?}");
        for (name, f) in columns.iter().zip(&fields) {
            if text_columns.contains(name) {
                assert!(!f.is_empty(), "{name} empty in {line:?}");
            } else {
                let v: f64 = f
                    .parse()
                    .unwrap_or_else(|_| panic!("{name} = {f:?} is not a number"));
                assert!(v.is_finite(), "{name} = {v} in {line:?}");
            }
        }
        rows += 1;
    }
    rows
}

#[test]
fn scaling_rows_are_finite_for_every_variant() {
    let budget = Budget {
        updates: 2,
        time: Duration::from_secs(1),
        max_ms_per_update: 1e4,
    };
    let rows: Vec<_> = VARIANTS
        .iter()
        .map(|v| {
            report::scaling::measure(*v, 300, budget, 2)
                .unwrap_or_else(|e| panic!("{}: {e}", v.name))
        })
        .collect();
    for r in &rows {
        assert!(r.elements > 0, "{}: no elements", r.variant.name);
        assert!(r.ms_per_update > 0.0 && r.bytes_per_element > 0.0, "{r:?}");
        assert!(!r.stages.is_empty(), "{}: no stage timed", r.variant.name);
    }
    let n = check_csv(
        &report::write_scaling_csv(&rows),
        SCALING_COLUMNS,
        &["method", "variant"],
    );
    assert_eq!(n, VARIANTS.len());
}

/// The errors of one curve, in knob order.
fn curve(rows: &[TradeoffRow], variant: &str, knob: &str, error: &str) -> Vec<(f64, f64)> {
    let mut c: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.variant == variant && r.knob == knob && r.error == error)
        .map(|r| (r.value, r.error_value))
        .collect();
    c.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert!(c.len() >= 3, "{variant} {knob} {error}: {} points", c.len());
    c
}

#[test]
fn tradeoff_errors_fall_as_the_knobs_tighten() {
    let rows = report::tradeoff::sweeps(Size::Tiny, |_| {});
    check_csv(
        &report::write_tradeoff_csv(&rows),
        TRADEOFF_COLUMNS,
        &["method", "variant", "knob", "error"],
    );
    // Looser tolerance → larger residual: sorted by tolerance, the residual
    // rises, for both preconditioners.
    for variant in ["multigrid", "mic"] {
        let res = curve(&rows, variant, "tolerance", "residual");
        println!("{variant} residual by tolerance: {res:?}");
        for w in res.windows(2) {
            assert!(w[0].1 < w[1].1, "{variant}: {:?} then {:?}", w[0], w[1]);
            // Each solve stops at its tolerance.
            assert!(
                w[0].1 <= w[0].0,
                "{variant}: residual {} above its tolerance {}",
                w[0].1,
                w[0].0
            );
        }
    }
    // The fast preset's iteration cap: each further iteration lowers the residual.
    let fast = curve(&rows, "fast", "iterations", "residual");
    println!("fast residual by iteration cap: {fast:?}");
    for w in fast.windows(2) {
        assert!(w[1].1 < w[0].1, "fast: {:?} then {:?}", w[0], w[1]);
    }
    // The divergence-free solver at its tightest tolerance holds a hydrostatic
    // floor pressure within 5 % of ρ₀gH (the bound of the full-size column test).
    let hydro = curve(&rows, "dfsph", "tolerance", "hydrostatic_pressure");
    println!("DFSPH floor pressure error by tolerance: {hydro:?}");
    assert!(
        hydro[0].1 <= 0.05,
        "DFSPH at {}: {}",
        hydro[0].0,
        hydro[0].1
    );
    for variant in ["ns_bgk", "ns_trt"] {
        let tg = curve(&rows, variant, "resolution", "taylor_green_l2");
        println!("{variant} Taylor–Green error by resolution: {tg:?}");
        for w in tg.windows(2) {
            // Second order: doubling the resolution divides the error by ≥ 3.
            assert!(
                w[0].1 >= 3.0 * w[1].1,
                "{variant}: {:?} then {:?}",
                w[0],
                w[1]
            );
        }
    }
    let pbf = curve(&rows, "pbf", "iterations", "compression_mean");
    println!("PBF worst mean compression by iterations: {pbf:?}");
    for w in pbf.windows(2) {
        assert!(w[1].1 < w[0].1, "PBF: {:?} then {:?}", w[0], w[1]);
    }
    for r in &rows {
        assert!(r.cost_ms_per_s > 0.0 && r.error_value >= 0.0, "{r:?}");
    }
}
