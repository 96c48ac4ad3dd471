//! `REPORT.md`: the measured comparison table (the coursework's Table 3.1 made
//! quantitative), the scaling and trade-off figures, and the machine.

use bevy_fluid::report::{self, ScalingRow, TradeoffRow, VARIANTS};
use std::fmt::Write as _;
use std::time::Duration;

/// Today's date (UTC) from the system clock.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    // Days to civil date (H. Hinnant's algorithm).
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// What each variant is for (the table's last column).
fn good_for(name: &str) -> &'static str {
    match name {
        "clavet" => "lively splashes at small counts; compressible by design",
        "iisph" => "accurate hydrostatic pressure (GMRES); slow at depth",
        "pbf" => "stable large steps; density held by iterations",
        "dfsph" => "incompressible with a max-compression stop",
        "multigrid" => "the default: volume and divergence held at any depth",
        "fast" => "games: fixed cost, volume held by the correction",
        "mic" => "small grids; its iterations grow with the side",
        "jacobi" => "the coursework's look; loses volume",
        "ns_bgk" => "cheapest lattice; least stable at low viscosity",
        "ns_trt" => "walls exactly half-way at any τ; more stable",
        "swe" => "rivers and floods over a bed (depth-averaged)",
        _ => "",
    }
}

/// The errors each method's accuracy is judged by in the table.
fn primary_errors(method: &str) -> &'static [&'static str] {
    match method {
        "SPH" => &["compression_mean", "hydrostatic_pressure"],
        "FLIP" => &["divergence", "wave_period"],
        _ => &["taylor_green_l2"],
    }
}

/// The lowest value of each of the method's errors over the variant's sweeps
/// (the lattice Mach sweep excluded: it is a stability knob, not accuracy).
fn best_accuracy(variant: &str, method: &str, rows: &[TradeoffRow]) -> String {
    let best: Vec<String> = primary_errors(method)
        .iter()
        .filter_map(|&error| {
            rows.iter()
                .filter(|r| r.variant == variant && r.error == error && r.knob != "lattice_mach")
                .min_by(|a, b| a.error_value.total_cmp(&b.error_value))
                .map(|r| {
                    format!(
                        "{error} {:.2e} at {} {} ({:.0} ms/s)",
                        r.error_value, r.knob, r.value, r.cost_ms_per_s
                    )
                })
        })
        .collect();
    if best.is_empty() {
        "–".into()
    } else {
        best.join("; ")
    }
}

fn stability(variant: &str, rows: &[TradeoffRow]) -> String {
    rows.iter()
        .find(|r| r.variant == variant && r.knob == "stability")
        .map_or("see docs/stability.md".into(), |r| {
            format!(
                "ν ≥ {:.2e} m²/s behind a cylinder at lattice speed 0.1",
                r.error_value
            )
        })
}

pub fn report(
    rows: &[ScalingRow],
    tradeoff: &[TradeoffRow],
    skipped: &[String],
    threads: usize,
    quick: bool,
    took: Duration,
) -> String {
    let (cpu, cores, simd) = report::machine();
    let compiled = if cfg!(target_feature = "avx2") {
        "AVX2"
    } else {
        "the x86-64 baseline (SSE2)"
    };
    let mut md = String::new();
    let _ = writeln!(md, "# bevy_fluid method report\n");
    let _ = writeln!(
        md,
        "{} · {cpu} · {cores} logical cores · {threads} threads · CPU offers {simd}, the build uses {compiled} · {} run in {:.0} s.\n",
        today(),
        if quick { "quick" } else { "full" },
        took.as_secs_f64()
    );
    let _ = writeln!(
        md,
        "Regenerate: `cargo run --release --example report -- {}--threads {threads} --out DIR`. \
         Figures are from this machine in this run; compare across machines only by re-running.\n",
        if quick { "--quick " } else { "" }
    );
    let _ = writeln!(md, "## Methods compared\n");
    let _ = writeln!(
        md,
        "Each row at the size nearest 50,000 elements. Scenes: SPH dam break, FLIP slosh, LBM cylinder channel and the coursework's shallow-water bed, timed from release (see `bevy_fluid::report::scenes`).\n"
    );
    let _ = writeln!(
        md,
        "| method | variant | elements | ms/update | updates/s | real-time factor | substeps/update | B/element | best accuracy reached (cost) | stability limit | good for |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---|---|---|");
    for v in VARIANTS {
        let near = report::scaling::nearest(rows, *v, 50_000);
        let Some(r) = near else { continue };
        let _ = writeln!(
            md,
            "| {} | {} ({}) | {} | {:.2} | {:.1} | {:.3} | {:.2} | {:.0} | {} | {} | {} |",
            v.method,
            v.name,
            v.label,
            r.elements,
            r.ms_per_update,
            r.updates_per_second(),
            r.real_time_factor,
            r.substeps_per_update,
            r.bytes_per_element,
            best_accuracy(v.name, v.method, tradeoff),
            stability(v.name, tradeoff),
            good_for(v.name)
        );
    }
    let _ = writeln!(md, "\n## Scaling\n\n![scaling](scaling.png)\n");
    let _ = writeln!(
        md,
        "The coursework's points (triangles) are Unity frames with rendering on its own machine (Fig. 3.8: SPH 60 → 4 FPS, FLIP 192 → 95, LBM 119 → 42 from 1,000 to 50,000 elements), drawn for reference only.\n"
    );
    let _ = writeln!(
        md,
        "| method | variant | elements | updates timed | ms/update | updates/s | substeps/update | ms/substep | real-time factor | B/element |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {:.1} | {:.2} | {:.4} | {:.3} | {:.0} |",
            r.variant.method,
            r.variant.name,
            r.elements,
            r.updates,
            r.ms_per_update,
            r.updates_per_second(),
            r.substeps_per_update,
            r.ms_per_substep,
            r.real_time_factor,
            r.bytes_per_element
        );
    }
    if !skipped.is_empty() {
        let _ = writeln!(md, "\nNot timed:\n");
        for s in skipped {
            let _ = writeln!(md, "- {s}");
        }
    }
    let _ = writeln!(
        md,
        "\n## Speed against accuracy\n\n![tradeoff](tradeoff.png)\n"
    );
    let _ = writeln!(
        md,
        "| method | variant | knob | value | cost (ms per simulated s) | error | value |"
    );
    let _ = writeln!(md, "|---|---|---|---:|---:|---|---:|");
    for r in tradeoff {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.1} | {} | {:.3e} |",
            r.method, r.variant, r.knob, r.value, r.cost_ms_per_s, r.error, r.error_value
        );
    }
    let _ = writeln!(
        md,
        "\nFiles: `scaling.csv`, `stages.csv` (per-stage ms per update), `tradeoff.csv`."
    );
    md
}
