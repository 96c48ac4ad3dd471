//! Runs a scene without a window and reports timings, diagnostics and every
//! problem the solver reported. Exits 1 on a bad scene or output path, 3 when
//! the run ended frozen or with non-finite values (see [`bevy_fluid::headless`]).
//!
//! `cargo run --release --example headless -- --scene assets/scenes/sph_dam_break_50k.ron --steps 100 [--threads 2] [--json out.json] [--dump particles.csv] [--window K]`
//!
//! `--window K` makes it a soak run: every K updates it prints the time per
//! update over the window, the solver's memory and the non-finite values held,
//! then the change of both from the second window (after warm-up) to the last.

use bevy_fluid::headless::HeadlessRun;
use bevy_fluid::prelude::*;
use std::collections::BTreeMap;
use std::io::Write;

struct Args {
    scene: String,
    steps: u64,
    threads: Option<usize>,
    json: Option<String>,
    dump: Option<String>,
    window: u64,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        scene: String::new(),
        steps: 100,
        threads: None,
        json: None,
        dump: None,
        window: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut val = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--scene" => a.scene = val()?,
            "--steps" => a.steps = val()?.parse().map_err(|e| format!("--steps: {e}"))?,
            "--threads" => a.threads = Some(val()?.parse().map_err(|e| format!("--threads: {e}"))?),
            "--json" => a.json = Some(val()?),
            "--dump" => a.dump = Some(val()?),
            "--window" => a.window = val()?.parse().map_err(|e| format!("--window: {e}"))?,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if a.scene.is_empty() {
        return Err("--scene FILE is required".into());
    }
    Ok(a)
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!(
                "error: {e}\nusage: headless --scene FILE --steps N [--threads T] [--json OUT] [--dump CSV] [--window K]"
            );
            std::process::exit(2);
        }
    };
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .expect("rayon pool");
    }
    let scene = match FluidScene::load(&args.scene) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    // Fail before the run, not after it, when an output cannot be written.
    for path in [&args.json, &args.dump].into_iter().flatten() {
        if let Err(e) = std::fs::File::create(path) {
            eprintln!("error: cannot write {path}: {e}");
            std::process::exit(1);
        }
    }
    // Each window is printed as it is sampled; the summary follows at the end.
    let mut run = HeadlessRun::new(&scene).window(args.window);
    if args.window > 0 {
        println!(
            "{:>10} {:>10} {:>12} {:>10} {:>9}",
            "updates", "ms/update", "memory (B)", "elements", "nonfinite"
        );
        run = run.on_window(|w| {
            println!(
                "{:>10} {:>10.3} {:>12} {:>10} {:>9}",
                w.updates, w.ms_per_update, w.memory, w.elements, w.nonfinite
            );
        });
    }
    let run = match run.run(args.steps) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", args.scene);
            std::process::exit(1);
        }
    };
    let r = &run.report;
    let updates = r.updates.max(1);
    let threads = rayon::current_num_threads();
    println!(
        "scene {:?}: {} updates, {} solver steps, {} {}, {} threads",
        r.scene, r.updates, r.substeps, r.elements, r.unit, threads
    );
    println!("{:<12} {:>10} {:>7}", "stage", "ms/update", "share");
    let total: f64 = r.stages.values().map(|v| v.0).sum::<f64>().max(1e-12);
    for &name in &r.stage_names {
        if let Some((ms, ran)) = r.stages.get(name) {
            if *ran {
                println!(
                    "{name:<12} {:>10.3} {:>6.1}%",
                    ms / updates as f64,
                    100.0 * ms / total
                );
            } else {
                println!("{name:<12} {:>10} {:>7}", "skipped", "");
            }
        }
    }
    let ms_per_update = r.ms_per_update();
    let ms_per_step = r.update_ms / r.substeps.max(1) as f64;
    println!(
        "ms/update {ms_per_update:.3}  updates/s {:.1}  substeps/update {:.2}  ms/substep {ms_per_step:.4}  real-time factor {:.2}",
        1e3 / ms_per_update.max(1e-12),
        r.substeps_per_update(),
        r.real_time_factor()
    );
    for (k, v) in &r.diagnostics {
        println!("  {k} = {v}");
    }
    if let (Some(a), Some(b)) = (r.windows.get(1), r.windows.last()) {
        println!(
            "soak: from update {} to {}: time per update {:+.1} %, memory {:+} B",
            a.updates,
            b.updates,
            100.0 * (b.ms_per_update / a.ms_per_update.max(1e-12) - 1.0),
            b.memory as i64 - a.memory as i64
        );
    }

    for p in &r.problems {
        println!(
            "{}: {} (×{}, first at update {})",
            p.kind, p.message, p.count, p.first_update
        );
    }
    if let Some(path) = &args.json {
        let stages: BTreeMap<_, _> = r
            .stages
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    serde_json::json!(if v.1 { v.0 / updates as f64 } else { 0.0 }),
                )
            })
            .collect();
        let problems: Vec<_> = r
            .problems
            .iter()
            .map(|p| {
                serde_json::json!({
                    "kind": p.kind,
                    "message": p.message,
                    "count": p.count,
                    "first_update": p.first_update,
                })
            })
            .collect();
        let j = serde_json::json!({
            "scene": r.scene,
            "file": args.scene,
            "steps": r.updates,
            "threads": threads,
            "elements": r.elements,
            "element_kind": r.unit,
            "ms_per_step": ms_per_step,
            "substeps": r.substeps,
            "ms_per_update": ms_per_update,
            "updates_per_second": 1e3 / ms_per_update.max(1e-12),
            "substeps_per_update": r.substeps_per_update(),
            "real_time_factor": r.real_time_factor(),
            "stages": stages,
            "skipped": r.stages.iter().filter(|(_, v)| !v.1).map(|(k, _)| k.clone()).collect::<Vec<_>>(),
            "nonfinite": r.nonfinite,
            "frozen": r.frozen,
            "problems": problems,
            "windows": r.windows.iter().map(|w| serde_json::json!({
                "updates": w.updates,
                "ms_per_update": w.ms_per_update,
                "memory": w.memory,
                "elements": w.elements,
                "nonfinite": w.nonfinite,
            })).collect::<Vec<_>>(),
            "exit_code": r.exit_code(),
            "memory_bytes": r.memory,
            "bytes_per_element": r.memory as f64 / r.elements.max(1) as f64,
            "collider_forces": r.forces,
            "diagnostics": r.diagnostics,
        });
        if let Err(e) = std::fs::write(path, serde_json::to_string_pretty(&j).unwrap()) {
            eprintln!("error: cannot write {path}: {e}");
            std::process::exit(1);
        }
    }
    if let Some(path) = &args.dump
        && let Err(e) = dump(&run, path)
    {
        eprintln!("error: cannot write {path}: {e}");
        std::process::exit(1);
    }
    if r.nonfinite > 0 {
        eprintln!("error: {} non-finite values", r.nonfinite);
    }
    if r.frozen {
        eprintln!("error: the run ended frozen (its last update failed)");
    }
    std::process::exit(r.exit_code());
}

/// Particles (`id,x,y,vx,vy`) or lattice nodes (`x,y,value,u,v,solid`) as CSV.
fn dump(run: &HeadlessRun, path: &str) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    if let Some(p) = run.particles() {
        writeln!(f, "id,x,y,vx,vy")?;
        for i in 0..p.len() {
            writeln!(
                f,
                "{},{},{},{},{}",
                p.id[i], p.pos[i].x, p.pos[i].y, p.vel[i].x, p.vel[i].y
            )?;
        }
    } else if let Some(fluid) = run.app.world().get_resource::<LbmFluid>() {
        // Node centres (m); density (NS, lattice units) or depth (m); velocity (m/s).
        let s = &fluid.solver;
        let (w, h) = s.size();
        writeln!(f, "x,y,value,u,v,solid")?;
        for y in 0..h {
            for x in 0..w {
                let p = s.node_pos(x, y);
                let (r, u, solid) = s.node(x, y);
                writeln!(f, "{},{},{},{},{},{}", p.x, p.y, r, u.x, u.y, solid as u8)?;
            }
        }
    }
    f.flush()
}
