//! The scenes that once broke the crate (`tests/bad_scenes/`, each saying how
//! in its first comment): every one now ends in a clear error naming the
//! field, or in a sound run, and the headless run reports what it bounded.

use bevy_fluid::headless::{EXIT_UNSOUND, HeadlessRun};
use bevy_fluid::scene::{FluidScene, SceneError};
use std::path::PathBuf;

fn path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/bad_scenes")
        .join(name)
}

/// Loads a scene that must be rejected and returns the field path and message.
fn rejected(name: &str) -> (String, String) {
    match FluidScene::load(path(name)) {
        Err(SceneError::Invalid { error, .. }) => (error.field.clone(), error.to_string()),
        Err(e) => panic!("{name}: expected a validation error, got {e}"),
        Ok(_) => panic!("{name}: loaded, expected a rejection"),
    }
}

#[test]
fn each_bad_scene_is_rejected_naming_its_field() {
    let cases = [
        (
            "hang_flip_correction_iterations.ron",
            "solver.correction_iterations",
        ),
        (
            "hang_sph_initial_relaxation.ron",
            "domain.initial_relaxation",
        ),
        ("hang_sph_kernel_ratio.ron", "solver.smoothing_radius"),
        ("misleading_lbm_tiny_spacing.ron", "solver.spacing"),
        ("misleading_lbm_width0.ron", "solver.width"),
        ("nan_flip_block_velocity.ron", "blocks[0].velocity"),
        ("nan_flip_huge_viscosity.ron", "solver.viscosity"),
        ("nan_lbm_huge_body_force.ron", "solver.body_force"),
        ("nan_lbm_huge_outlet.ron", "solver.edges.right.value"),
        ("nan_lbm_swe_tiny_depth.ron", "solver.initial_value"),
        ("nan_sph_huge_stiffness.ron", "solver.clavet.stiffness"),
        ("oom_flip_grid_overflow.ron", "domain.max"),
        ("oom_lbm_max_lattice.ron", "solver.width×height"),
        ("oom_sph_emitter_rate.ron", "emitters[0].rate"),
        ("panic_flip_grid_overflow.ron", "solver.cell_size"),
        (
            "panic_polygon_duplicate_points.ron",
            "walls[0].shape.points",
        ),
        ("panic_polygon_empty.ron", "walls[0].shape.points"),
        ("panic_polygon_tiny.ron", "walls[0].shape.points"),
        ("panic_sink_polygon_one_point.ron", "sinks[0].shape.points"),
        ("panic_sph_grid_overflow.ron", "domain.max"),
        ("silent_nan_rotation_and_sink.ron", "walls[0].rotation"),
        ("unclear_no_solver.ron", "solver.cell_size"),
    ];
    for (file, field) in cases {
        let (got, message) = rejected(file);
        assert_eq!(got, field, "{file}: {message}");
        // The message says what would be accepted, in readable numbers.
        assert!(message.contains("expected"), "{file}: {message}");
        assert!(!message.contains("0.0000000000"), "{file}: {message}");
    }
    // The memory it would need is part of the message.
    let (_, m) = rejected("oom_lbm_max_lattice.ron");
    assert!(m.contains("GB"), "{m}");
}

#[test]
fn an_oversized_block_is_clipped_to_the_domain() {
    // The block asks for 10⁴ m × 10⁴ m; the 1 m × 1 m box holds 25 × 25 at 4 cm.
    let scene = FluidScene::load(path("oom_sph_block_unbounded.ron")).unwrap();
    let run = HeadlessRun::new(&scene).run(5).unwrap();
    assert_eq!(run.report.elements, 625);
    assert_eq!(run.report.exit_code(), 0, "{:?}", run.report.problems);
}

#[test]
fn a_frozen_lattice_is_reported_and_exits_unsound() {
    // τ = 0.5000001 without Smagorinsky: the steps are rejected, the lattice
    // keeps its last good state; the run must say so, not exit 0 silently.
    let scene = FluidScene::load(path("silent_lbm_frozen.ron")).unwrap();
    let run = HeadlessRun::new(&scene).run(60).unwrap();
    let r = &run.report;
    assert!(r.count("failed") > 0, "{:?}", r.problems);
    assert!(r.frozen, "{:?}", r.problems);
    assert_eq!(r.exit_code(), EXIT_UNSOUND);
    assert!(r.diagnostics["fluid/lbm/problems"] > 0.0);
    // The kept state is the last good one: finite everywhere.
    assert_eq!(r.nonfinite, 0);
}

#[test]
fn a_lattice_lagging_the_clock_is_reported() {
    // 1/60 s per update over 1e-4 s lattice steps needs 167 steps: capped at 64.
    let text = r#"(
        time_step: 0.016666667,
        domain: (min: (0.0, 0.0)),
        solver: Lbm((width: 16, height: 16, spacing: 0.001, time_step: 0.0001, tau: 0.8)),
    )"#;
    let scene = FluidScene::from_ron(text, "lag.ron").unwrap();
    let run = HeadlessRun::new(&scene).run(3).unwrap();
    let r = &run.report;
    assert!(r.count("bounded") >= 3, "{:?}", r.problems);
    assert_eq!(r.substeps, 3 * 64);
    assert_eq!(r.exit_code(), 0);
}

#[test]
fn a_long_time_step_runs_every_update_asked() {
    // Bevy clamps a frame's virtual time to 0.25 s; a 0.5 s step must still run.
    let text = r#"(
        time_step: 0.5,
        domain: (min: (0.0, 0.0), max: (1.0, 1.0)),
        solver: Sph((particle_spacing: 0.05, smoothing_radius: 0.12)),
        blocks: [(min: (0.0, 0.0), max: (0.4, 0.4))],
    )"#;
    let scene = FluidScene::from_ron(text, "long.ron").unwrap();
    let run = HeadlessRun::new(&scene).run(4).unwrap();
    let r = &run.report;
    assert_eq!(r.updates, 4);
    assert_eq!(r.exit_code(), 0, "{:?}", r.problems);
    // Particles stay in the closed box.
    let p = run.particles().unwrap();
    assert!(
        p.pos
            .iter()
            .all(|x| x.x >= 0.0 && x.x <= 1.0 && x.y >= 0.0 && x.y <= 1.0)
    );
}

#[test]
fn no_solver_says_why() {
    // Built from components (not a scene file), the grid check still comes back
    // as the reason, not as "see the log".
    let text = r#"(
        domain: (min: (0.0, 0.0), max: (1.0, 0.6)),
        solver: Flip((cell_size: 0.04)),
    )"#;
    let mut scene = FluidScene::from_ron(text, "x.ron").unwrap();
    if let bevy_fluid::components::SolverKind::Flip(p) = &mut scene.solver {
        p.cell_size = 1.0;
    }
    let Err(why) = HeadlessRun::new(&scene).run(1) else {
        panic!("a 1 m cell in a 0.6 m box built a solver");
    };
    assert!(why.contains("cell_size"), "{why}");
}

#[test]
fn hostile_text_is_refused_quickly() {
    // RON unescapes strings in quadratic time: many escapes are refused up front.
    let name = "\\n".repeat(200_000);
    let text =
        format!("(name: \"{name}\", domain: (min: (0.0, 0.0), max: (1.0, 1.0)), solver: Flip(()))");
    let e = FluidScene::from_ron(&text, "esc.ron").unwrap_err();
    assert!(e.to_string().contains("escapes"), "{e}");
    // Invalid UTF-8 gets a line and a column.
    let dir = std::env::temp_dir().join("bevy_fluid_utf8");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.ron");
    std::fs::write(&f, b"(\n  name: \"a\xff\",\n)").unwrap();
    match FluidScene::load(&f) {
        Err(SceneError::Parse { line, column, .. }) => assert_eq!((line, column), (2, 11)),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_thin_wall_on_the_floor_holds_the_fluid_back() {
    // A 0.2 mm wall (particles 20 mm) spanning the box; the block hits it at 3 m/s.
    let scene = FluidScene::load(path("tunnel_sph_thin_wall.ron")).unwrap();
    let run = HeadlessRun::new(&scene).run(20).unwrap();
    let p = run.particles().unwrap();
    assert_eq!(p.len(), 594);
    let through = p.pos.iter().filter(|x| x.x > 0.5001).count();
    assert_eq!(through, 0, "{through} particles beyond the wall");
    assert_eq!(run.report.exit_code(), 0);
}

#[test]
fn a_fraction_in_a_counting_field_says_so() {
    let text = "(\n    domain: (min: (0.0, 0.0)),\n    solver: Lbm((width: 0.05, height: 32)),\n)";
    match FluidScene::from_ron(text, "w.ron") {
        Err(SceneError::Parse { line, message, .. }) => {
            assert_eq!(line, 3);
            assert!(message.contains("whole number"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_soak_window_samples_time_and_memory() {
    // The shipped shallow-water scene, sampled every 10 updates: the memory is
    // allocated in the first update and never grows.
    let scene =
        FluidScene::load(bevy_fluid::scene::scenes_dir().join("lbm_swe_default.ron")).unwrap();
    // The live callback sees each window as it is sampled.
    let seen = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    let live = seen.clone();
    let run = HeadlessRun::new(&scene)
        .window(10)
        .on_window(move |w| live.borrow_mut().push(*w))
        .run(40)
        .unwrap();
    let w = &run.report.windows;
    assert_eq!(
        w.iter().map(|w| w.updates).collect::<Vec<_>>(),
        [10, 20, 30, 40]
    );
    assert_eq!(*seen.borrow(), *w);
    assert!(w.iter().all(|x| x.memory == w[0].memory && x.memory > 0));
    assert!(w.iter().all(|w| w.nonfinite == 0 && w.ms_per_update > 0.0));
}
