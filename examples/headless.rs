//! Runs a scene without a window and reports timings and diagnostics.
//!
//! `cargo run --release --example headless -- --scene assets/scenes/sph_dam_break_50k.ron --steps 100 [--threads 2] [--json out.json] [--dump particles.csv]`

use bevy::diagnostic::DiagnosticsStore;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fluid::diagnostics::FluidProfile;
use bevy_fluid::plugin::stage_names;
use bevy_fluid::prelude::*;
use bevy_fluid::scene::SceneLibrary;
use std::collections::BTreeMap;
use std::io::Write;

struct Args {
    scene: String,
    steps: u64,
    threads: Option<usize>,
    json: Option<String>,
    dump: Option<String>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        scene: String::new(),
        steps: 100,
        threads: None,
        json: None,
        dump: None,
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
                "error: {e}\nusage: headless --scene FILE --steps N [--threads T] [--json OUT] [--dump CSV]"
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
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, FluidPlugins::default().headless()))
        .insert_resource(Time::<Fixed>::from_seconds(scene.time_step as f64))
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1))
        .insert_resource(SceneLibrary::new(vec![scene.clone()]));
    app.finish();
    app.cleanup();
    let mut stage_sum: BTreeMap<String, (f64, bool)> = BTreeMap::new();
    let mut update_ms = 0.0;
    let mut substeps = 0u64;
    let mut guard = 0;
    while app.world().resource::<FluidClock>().updates < args.steps && guard < args.steps + 10 {
        let before = app.world().resource::<FluidClock>().updates;
        app.update();
        guard += 1;
        if app.world().resource::<FluidClock>().updates > before {
            let p = app.world().resource::<FluidProfile>();
            update_ms += p.update_ms;
            substeps += p.substeps as u64;
            for s in &p.stages {
                let e = stage_sum.entry(s.name.to_string()).or_insert((0.0, false));
                e.0 += s.ms;
                e.1 |= s.ran;
            }
        }
    }
    let world = app.world();
    let updates = world.resource::<FluidClock>().updates.max(1);
    // What the active solver holds, whichever it is.
    struct Summary {
        elements: usize,
        unit: &'static str,
        memory: usize,
        nonfinite: u64,
        forces: Vec<[f32; 2]>,
        stage_names: Vec<&'static str>,
    }
    // The particle solvers report alike.
    let particles = |p: &bevy_fluid::core::particles::Particles,
                     memory: usize,
                     removed: u64,
                     stage_names: Vec<&'static str>| Summary {
        elements: p.len(),
        unit: "particles",
        memory,
        nonfinite: p.nonfinite() as u64 + removed,
        forces: Vec::new(),
        stage_names,
    };
    let summary = if let Some(f) = world.get_resource::<SphFluid>() {
        let s = &f.solver;
        particles(
            &s.particles,
            s.memory_bytes(),
            s.stats.nonfinite_removed,
            stage_names::<bevy_fluid::core::sph::SphSolver>().collect(),
        )
    } else if let Some(f) = world.get_resource::<FlipFluid>() {
        let s = &f.solver;
        particles(
            &s.particles,
            s.memory_bytes(),
            s.stats.nonfinite_removed,
            stage_names::<bevy_fluid::core::flip::FlipSolver>().collect(),
        )
    } else if let Some(f) = world.get_resource::<LbmFluid>() {
        let s = &f.solver;
        let (w, h) = s.size();
        Summary {
            elements: w * h,
            unit: "lattice nodes",
            memory: s.memory_bytes(),
            nonfinite: s.nonfinite() as u64,
            forces: s.collider_forces().iter().map(|v| [v.x, v.y]).collect(),
            stage_names: stage_names::<bevy_fluid::core::lbm::LbmSolver>().collect(),
        }
    } else {
        eprintln!("error: the scene produced no solver (see the log above)");
        std::process::exit(1);
    };
    let threads = rayon::current_num_threads();
    println!(
        "scene {:?}: {} updates, {} solver steps, {} {}, {} threads",
        scene.name, updates, substeps, summary.elements, summary.unit, threads
    );
    println!("{:<12} {:>10} {:>7}", "stage", "ms/update", "share");
    let total: f64 = stage_sum.values().map(|v| v.0).sum::<f64>().max(1e-12);
    for &name in &summary.stage_names {
        if let Some((ms, ran)) = stage_sum.get(name) {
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
    let ms_per_update = update_ms / updates as f64;
    let ms_per_step = update_ms / substeps.max(1) as f64;
    println!("ms/update {ms_per_update:.3}  ms/step {ms_per_step:.4}");
    let store = world.resource::<DiagnosticsStore>();
    let mut diag = BTreeMap::new();
    for d in store.iter() {
        let path = d.path().as_str();
        if path.starts_with("fluid/")
            && let Some(v) = d.value()
        {
            diag.insert(path.to_string(), v);
        }
    }
    for (k, v) in &diag {
        println!("  {k} = {v}");
    }
    let nonfinite = summary.nonfinite;
    if let Some(path) = &args.json {
        let stages: BTreeMap<_, _> = stage_sum
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    serde_json::json!(if v.1 { v.0 / updates as f64 } else { 0.0 }),
                )
            })
            .collect();
        let j = serde_json::json!({
            "scene": scene.name,
            "file": args.scene,
            "steps": updates,
            "threads": threads,
            "elements": summary.elements,
            "element_kind": summary.unit,
            "ms_per_step": ms_per_step,
            "substeps": substeps,
            "ms_per_update": ms_per_update,
            "stages": stages,
            "skipped": stage_sum.iter().filter(|(_, v)| !v.1).map(|(k, _)| k.clone()).collect::<Vec<_>>(),
            "nonfinite": nonfinite,
            "memory_bytes": summary.memory,
            "bytes_per_element": summary.memory as f64 / summary.elements.max(1) as f64,
            "collider_forces": summary.forces,
            "diagnostics": diag,
        });
        std::fs::write(path, serde_json::to_string_pretty(&j).unwrap()).expect("write json");
    }
    if let Some(path) = &args.dump {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create csv"));
        let particles = world
            .get_resource::<SphFluid>()
            .map(|f| &f.solver.particles)
            .or(world
                .get_resource::<FlipFluid>()
                .map(|f| &f.solver.particles));
        if let Some(p) = particles {
            writeln!(f, "id,x,y,vx,vy").unwrap();
            for i in 0..p.len() {
                writeln!(
                    f,
                    "{},{},{},{},{}",
                    p.id[i], p.pos[i].x, p.pos[i].y, p.vel[i].x, p.vel[i].y
                )
                .unwrap();
            }
        } else if let Some(fluid) = world.get_resource::<LbmFluid>() {
            // Node centres (m); density (NS, lattice units) or depth (m); velocity (m/s).
            let s = &fluid.solver;
            let (w, h) = s.size();
            writeln!(f, "x,y,value,u,v,solid").unwrap();
            for y in 0..h {
                for x in 0..w {
                    let p = s.node_pos(x, y);
                    let (r, u, solid) = s.node(x, y);
                    writeln!(f, "{},{},{},{},{},{}", p.x, p.y, r, u.x, u.y, solid as u8).unwrap();
                }
            }
        }
    }
    if nonfinite > 0 {
        eprintln!("error: {nonfinite} non-finite values");
        std::process::exit(3);
    }
}
