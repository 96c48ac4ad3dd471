//! The method report: times every solver variant against element count and
//! sweeps each one's accuracy knob, then writes into `--out DIR`:
//! `scaling.csv`, `stages.csv`, `tradeoff.csv`, `scaling.png`,
//! `tradeoff.png` and `REPORT.md` (the measured comparison table, with the
//! machine it ran on).
//!
//! ```text
//! cargo run --release --example report -- [--quick] [--threads T] --out DIR
//! ```
//!
//! `--quick` (a few minutes) times 1k, 10k and 50k elements with short budgets
//! and small sweeps; the full run (up to an hour) times 1k to 1M.

mod markdown;
mod plots;

use bevy_fluid::report::{self, Budget, ScalingRow, Size, VARIANTS};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::{Duration, Instant};

struct Args {
    quick: bool,
    threads: usize,
    out: PathBuf,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        quick: false,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        out: PathBuf::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--quick" => a.quick = true,
            "--threads" => {
                a.threads = it
                    .next()
                    .and_then(|t| t.parse().ok())
                    .filter(|&t| t > 0)
                    .ok_or("--threads needs a positive number")?
            }
            "--out" => a.out = it.next().ok_or("--out needs a folder")?.into(),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if a.out.as_os_str().is_empty() {
        return Err("--out DIR is required".into());
    }
    Ok(a)
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}\nusage: report [--quick] [--threads T] --out DIR");
            std::process::exit(2);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        eprintln!("error: cannot create {}: {e}", args.out.display());
        std::process::exit(2);
    }
    let start = Instant::now();
    let (sizes, budget, size): (&[usize], Budget, Size) = if args.quick {
        (
            &[1_000, 10_000, 50_000],
            Budget {
                updates: 20,
                time: Duration::from_secs(2),
                max_ms_per_update: 1_000.0,
            },
            Size::Quick,
        )
    } else {
        (
            &[1_000, 10_000, 50_000, 200_000, 1_000_000],
            Budget {
                updates: 60,
                time: Duration::from_secs(20),
                max_ms_per_update: 5_000.0,
            },
            Size::Full,
        )
    };
    let cases = VARIANTS.len() * sizes.len();
    let bar = ProgressBar::new(cases as u64 + 4);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut rows: Vec<ScalingRow> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    for v in VARIANTS {
        let mut over = false;
        for &n in sizes {
            bar.set_message(format!("{} {} at {n}", v.method, v.name));
            if over {
                skipped.push(format!(
                    "{} {} at {n}: the smaller size took over {:.0} ms per update",
                    v.method, v.name, budget.max_ms_per_update
                ));
            } else {
                match report::scaling::measure(*v, n, budget, args.threads) {
                    Ok(r) => {
                        over = r.ms_per_update > budget.max_ms_per_update;
                        rows.push(r);
                    }
                    Err(e) => {
                        skipped.push(format!("{} {} at {n}: {e}", v.method, v.name));
                        over = true;
                    }
                }
            }
            bar.inc(1);
        }
    }
    let tradeoff = report::tradeoff::sweeps(size, |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_with_message(format!("done in {:.0} s", start.elapsed().as_secs_f64()));
    let write = |name: &str, text: String| {
        let path = args.out.join(name);
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("error: cannot write {}: {e}", path.display());
            std::process::exit(1);
        }
    };
    write("scaling.csv", report::write_scaling_csv(&rows));
    write("stages.csv", report::write_stages_csv(&rows));
    write("tradeoff.csv", report::write_tradeoff_csv(&tradeoff));
    if let Err(e) = plots::scaling(&rows, &args.out.join("scaling.png")) {
        eprintln!("error: scaling.png: {e}");
    }
    if let Err(e) = plots::tradeoff(&tradeoff, &args.out.join("tradeoff.png")) {
        eprintln!("error: tradeoff.png: {e}");
    }
    let md = markdown::report(
        &rows,
        &tradeoff,
        &skipped,
        args.threads,
        args.quick,
        start.elapsed(),
    );
    write("REPORT.md", md);
    println!("wrote {}", args.out.display());
}
