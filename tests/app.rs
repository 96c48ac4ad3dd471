//! Bevy-level tests: the plugins in a headless `App`, diagnostics, emitters
//! at several frame rates, and the documented errors for bad input.

use bevy::diagnostic::DiagnosticsStore;
use bevy::ecs::message::Messages;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fluid::core::boundary::{Boundaries, DomainBox};
use bevy_fluid::core::solver::SolverNotice;
use bevy_fluid::core::sph::{PressureSolver, SphParams, SphSolver};
use bevy_fluid::diagnostics::{FluidProfile, sph as paths};
use bevy_fluid::prelude::*;
use bevy_fluid::scene::scenes_dir;
use std::time::Duration;

fn app() -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, FluidPlugins::default().headless()));
    app.finish();
    app.cleanup();
    app
}

#[test]
fn plugins_step_and_publish_stage_timings() {
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let world = app.world_mut();
    world.spawn(FluidDomain::sph(
        Vec2::ZERO,
        Vec2::new(1.0, 1.0),
        SphParams::default(),
    ));
    world.spawn(FluidBlock {
        min: Vec2::new(0.1, 0.0),
        max: Vec2::new(0.5, 0.3),
        velocity: Vec2::ZERO,
    });
    world.spawn((
        FluidWall::cuboid(Vec2::new(0.1, 0.02)),
        Transform::from_xyz(0.7, 0.3, 0.0),
    ));
    for _ in 0..20 {
        app.update();
    }
    assert!(
        app.world().get_resource::<LbmFluid>().is_none(),
        "an SPH scene allocates no lattice"
    );
    let fluid = app.world().resource::<SphFluid>();
    assert!(fluid.len() > 200, "block filled: {}", fluid.len());
    let store = app.world().resource::<DiagnosticsStore>();
    for name in ["neighbours", "density", "pressure", "integrate", "walls"] {
        let d = store
            .get(&paths::stage(name))
            .unwrap_or_else(|| panic!("{name} registered"));
        let v = d.value().unwrap_or_else(|| panic!("{name} measured"));
        assert!(v > 0.0 && v.is_finite(), "{name} = {v} ms");
    }
    let particles = store
        .get(&paths::PARTICLES)
        .and_then(|d| d.value())
        .unwrap();
    assert_eq!(particles as usize, fluid.len());
    assert!(store.get(&paths::MEMORY).and_then(|d| d.value()).unwrap() > 0.0);
    // No emitter in this scene: the emit stage is reported as skipped.
    let profile = app.world().resource::<FluidProfile>();
    let emit = profile.stages.iter().find(|s| s.name == "emit").unwrap();
    assert!(!emit.ran);
    assert!(store.get(&paths::stage("emit")).unwrap().value().is_none());
}

#[test]
fn no_solver_is_allocated_without_a_domain() {
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    for _ in 0..5 {
        app.update();
    }
    assert!(app.world().get_resource::<SphFluid>().is_none());
}

/// Emitted count over simulated time, at a given frame rate.
fn emitted_at(hz: f64, seconds: f64, cap: Option<u32>) -> (u64, f64, usize) {
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / hz,
    )));
    let world = app.world_mut();
    let p = SphParams {
        gravity: Vec2::ZERO,
        ..Default::default()
    };
    world.spawn(FluidDomain::sph(Vec2::ZERO, Vec2::new(4.0, 4.0), p));
    let mut em = FluidEmitter::new(Vec2::X, 2.0, 97.0);
    em.width = 0.2;
    em.max_particles = cap;
    let e = world.spawn((em, Transform::from_xyz(0.2, 2.0, 0.0))).id();
    for _ in 0..(hz * seconds) as usize {
        app.update();
    }
    let emitted = app
        .world()
        .get::<bevy_fluid::components::EmitterCounter>(e)
        .unwrap()
        .emitted;
    let t = app.world().resource::<FluidClock>().elapsed;
    let alive = app.world().resource::<SphFluid>().len();
    (emitted, t, alive)
}

#[test]
fn emitter_count_is_exact_at_any_frame_rate() {
    for hz in [30.0, 60.0, 144.0] {
        let (n, t, _) = emitted_at(hz, 3.0, None);
        let expect = 97.0 * t;
        assert!(
            (n as f64 - expect).abs() <= 1.0,
            "{hz} Hz: {n} emitted, rate × time = {expect}"
        );
        assert!(t > 2.5, "fluid time advanced: {t}");
    }
}

#[test]
fn emitter_cap_is_respected() {
    let (_, _, alive) = emitted_at(60.0, 3.0, Some(120));
    assert_eq!(alive, 120);
}

#[test]
fn invalid_parameters_name_the_field_and_range() {
    let domain = || Boundaries::new(DomainBox::closed(Vec2::ZERO, Vec2::ONE));
    type Edit = fn(&mut SphParams);
    let cases: [(Edit, &str); 19] = [
        (|p| p.smoothing_radius = f32::NAN, "smoothing_radius"),
        // IISPH blows up past 2.5 × the spacing (docs/stability.md).
        (
            |p| {
                p.solver = PressureSolver::Incompressible;
                p.smoothing_radius = 3.0 * p.particle_spacing;
            },
            "smoothing_radius",
        ),
        (|p| p.particle_spacing = -1.0, "particle_spacing"),
        (
            |p| p.incompressible.tolerance = 0.0,
            "incompressible.tolerance",
        ),
        (
            |p| p.incompressible.residual = 1.0,
            "incompressible.residual",
        ),
        (
            |p| p.incompressible.step_error = -0.1,
            "incompressible.step_error",
        ),
        (|p| p.cfl = 3.0, "cfl"),
        (|p| p.clavet.stiffness = -5.0, "clavet.stiffness"),
        (
            |p| p.position_based.iterations = 0,
            "position_based.iterations",
        ),
        (
            |p| p.position_based.warm_start = 1.5,
            "position_based.warm_start",
        ),
        (
            |p| p.position_based.relaxation = f32::NAN,
            "position_based.relaxation",
        ),
        (|p| p.position_based.cfl = 0.0, "position_based.cfl"),
        (
            |p| p.position_based.max_density_error = -0.01,
            "position_based.max_density_error",
        ),
        (
            |p| p.divergence_free.density_error = 0.0,
            "divergence_free.density_error",
        ),
        (
            |p| p.divergence_free.density_error_max = f32::NAN,
            "divergence_free.density_error_max",
        ),
        (
            |p| p.divergence_free.max_iterations = 0,
            "divergence_free.max_iterations",
        ),
        (
            |p| p.divergence_free.warm_start = -0.5,
            "divergence_free.warm_start",
        ),
        (|p| p.divergence_free.cfl = 2.0, "divergence_free.cfl"),
        (
            |p| p.divergence_free.viscosity = f32::INFINITY,
            "divergence_free.viscosity",
        ),
    ];
    for (edit, field) in cases {
        let mut p = SphParams::default();
        edit(&mut p);
        let err = SphSolver::new(p, domain()).err().expect("rejected");
        assert_eq!(err.field, field);
        assert!(err.to_string().contains("expected"), "{err}");
    }
    let empty = Boundaries::new(DomainBox::closed(Vec2::ONE, Vec2::ONE));
    assert_eq!(
        SphSolver::new(SphParams::default(), empty)
            .err()
            .unwrap()
            .field,
        "domain"
    );
    let mut s = SphSolver::new(SphParams::default(), domain()).unwrap();
    assert_eq!(s.step(-0.1).unwrap_err().field, "dt");
    assert_eq!(s.step(f32::INFINITY).unwrap_err().field, "dt");
}

#[test]
fn malformed_scene_files_give_place_and_problem() {
    let good = std::fs::read_to_string(scenes_dir().join("sph_bath.ron")).unwrap();
    assert!(FluidScene::from_ron(&good, "bath.ron").is_ok());
    // Syntax error: line and column.
    let broken = good.replacen("walls: [", "walls: [[", 1);
    match FluidScene::from_ron(&broken, "broken.ron") {
        Err(SceneError::Parse { file, line, .. }) => {
            assert_eq!(file, "broken.ron");
            assert!(line > 1);
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    // Unknown field.
    let unknown = good.replacen("time_step", "time_stpe", 1);
    let e = FluidScene::from_ron(&unknown, "u.ron")
        .unwrap_err()
        .to_string();
    assert!(e.contains("time_stpe"), "{e}");
    // Out of range: field path and range.
    let bad = good.replacen("friction: 0.05", "friction: 7.0", 1);
    match FluidScene::from_ron(&bad, "bad.ron") {
        Err(SceneError::Invalid { error, .. }) => {
            assert_eq!(error.field, "walls[0].friction");
            assert!(error.expected.contains("[0, 1]"));
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
    let tau = good.replacen("smoothing_radius: 0.075", "smoothing_radius: -0.075", 1);
    let e = FluidScene::from_ron(&tau, "h.ron").unwrap_err();
    // Named as in the file: `solver:` is a top-level field of a scene.
    assert!(e.to_string().contains("`solver.smoothing_radius`"), "{e}");
    assert!(matches!(
        FluidScene::load("no/such/file.ron"),
        Err(SceneError::Io { .. })
    ));
}

#[test]
fn shipped_scenes_load() {
    for entry in std::fs::read_dir(scenes_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "ron") {
            FluidScene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

#[test]
fn lbm_domain_runs_alone_and_publishes_its_diagnostics() {
    use bevy_fluid::diagnostics::lbm;
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    // 60 Hz updates, lattice Δt = 1/240 s: four lattice steps per update.
    let params = LbmParams {
        width: 64,
        height: 32,
        spacing: 0.01,
        time_step: 1.0 / 240.0,
        edges: [
            LbmEdge::Velocity {
                speed: 0.2,
                profile: Profile::Parabolic,
                value: None,
            },
            LbmEdge::Pressure { value: 1.0 },
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    };
    let world = app.world_mut();
    world.spawn(FluidDomain::lbm(Vec2::ZERO, params));
    let wall = world
        .spawn((FluidWall::ball(0.04), Transform::from_xyz(0.2, 0.16, 0.0)))
        .id();
    for _ in 0..30 {
        app.update();
    }
    assert!(
        app.world().get_resource::<SphFluid>().is_none(),
        "no SPH allocated"
    );
    let fluid = app.world().resource::<LbmFluid>();
    assert_eq!(fluid.solver.steps_last_update(), 4);
    let drag = fluid.force_on(wall).expect("the wall touches the fluid");
    assert!(drag.x > 0.0, "flow pushes the cylinder downstream: {drag}");
    let store = app.world().resource::<DiagnosticsStore>();
    for name in ["boundaries", "collide_stream", "macroscopic", "forces"] {
        let v = store
            .get(&lbm::stage(name))
            .and_then(|d| d.value())
            .unwrap_or_else(|| panic!("{name} measured"));
        assert!(v > 0.0 && v.is_finite(), "{name} = {v} ms");
    }
    let nodes = store.get(&lbm::NODES).and_then(|d| d.value()).unwrap();
    assert!(nodes > 1900.0 && nodes < 2048.0, "fluid nodes {nodes}");
    assert!(store.get(&lbm::MLUPS).and_then(|d| d.value()).unwrap() > 0.0);
    let profile = app.world().resource::<FluidProfile>();
    assert!(profile.solver.starts_with("lbm"));
    assert_eq!(profile.stages.len(), 5);
    // No wet/dry front in this scene: its stage is skipped, and shown so.
    let front = profile.stages.iter().find(|s| s.name == "front").unwrap();
    assert!(!front.ran, "front stage ran in a scene without a front");
    // Despawning the domain frees the lattice.
    let domain = fluid.domain;
    app.world_mut().despawn(domain);
    app.update();
    assert!(app.world().get_resource::<LbmFluid>().is_none());
}

#[test]
fn invalid_lbm_domain_is_rejected_with_the_field() {
    let p = LbmParams {
        tau: 0.5,
        ..Default::default()
    };
    let e = FluidDomain::lbm(Vec2::ZERO, p).validate().unwrap_err();
    // The field of `FluidDomain` that holds the parameters is `solver`.
    assert_eq!(e.field, "solver.tau");
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    app.world_mut().spawn(FluidDomain::lbm(Vec2::ZERO, p));
    for _ in 0..3 {
        app.update();
    }
    assert!(app.world().get_resource::<LbmFluid>().is_none());
}

#[test]
fn switching_the_lbm_model_rebuilds_the_lattice() {
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let params = LbmParams {
        width: 32,
        height: 16,
        spacing: 0.05,
        time_step: 1.0 / 60.0,
        ..Default::default()
    };
    let domain = app
        .world_mut()
        .spawn(FluidDomain::lbm(Vec2::ZERO, params))
        .id();
    for _ in 0..5 {
        app.update();
    }
    assert!(
        app.world()
            .resource::<FluidProfile>()
            .solver
            .contains("Navier")
    );
    {
        let mut d = app.world_mut().get_mut::<FluidDomain>(domain).unwrap();
        let p = d.lbm_params_mut().unwrap();
        p.model = LbmModel::ShallowWater(ShallowWater::default());
        p.initial_value = 0.1;
    }
    for _ in 0..5 {
        app.update();
    }
    let fluid = app.world().resource::<LbmFluid>();
    assert!(matches!(
        fluid.solver.params().model,
        LbmModel::ShallowWater(_)
    ));
    let (depth, _, _) = fluid.solver.node(10, 8);
    assert!((depth - 0.1).abs() < 1e-6, "fresh lake at 0.1 m: {depth}");
    assert!(
        app.world()
            .resource::<FluidProfile>()
            .solver
            .contains("shallow")
    );
}

#[test]
fn flip_scene_runs_alone_and_publishes_its_stages() {
    use bevy_fluid::diagnostics::flip as fpaths;
    use bevy_fluid::scene::SceneLibrary;
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let scene = FluidScene::load(scenes_dir().join("flip_slosh.ron")).unwrap();
    app.insert_resource(SceneLibrary::new(vec![scene]));
    for _ in 0..10 {
        app.update();
    }
    let world = app.world();
    assert!(
        world.get_resource::<SphFluid>().is_none(),
        "no SPH allocated"
    );
    assert!(
        world.get_resource::<LbmFluid>().is_none(),
        "no lattice allocated"
    );
    let fluid = world.resource::<FlipFluid>();
    let n = fluid.len();
    assert!(n > 15_000, "2/3 of the disc seeded: {n}");
    let store = world.resource::<DiagnosticsStore>();
    for name in [
        "sort",
        "classify",
        "p2g",
        "forces",
        "projection",
        "g2p",
        "advection",
        "correction",
    ] {
        let v = store
            .get(&fpaths::stage(name))
            .and_then(|d| d.value())
            .unwrap_or_else(|| panic!("{name} measured"));
        assert!(v > 0.0 && v.is_finite(), "{name} = {v} ms");
    }
    // ν = 0 in this scene: the viscosity stage is skipped and says so.
    let profile = world.resource::<FluidProfile>();
    assert!(
        !profile
            .stages
            .iter()
            .find(|s| s.name == "viscosity")
            .unwrap()
            .ran
    );
    let get = |p| store.get(&p).and_then(|d| d.value()).unwrap();
    assert_eq!(get(fpaths::PARTICLES) as usize, n);
    assert!(get(fpaths::PRESSURE_ITERATIONS) >= 1.0);
    assert!(
        get(fpaths::DIVERGENCE) <= 1e-3,
        "PCG at 1e-4 leaves little divergence"
    );
    assert!(get(fpaths::VOLUME_DRIFT).abs() < 2.0, "volume drift (%)");
    // A pointer push and an invalid runtime edit (reported, the solver keeps running).
    app.world_mut().resource_mut::<FlipPointer>().push =
        Some((Vec2::new(0.0, -0.5), Vec2::new(3.0, 0.0)));
    let mut q = app.world_mut().query::<&mut FluidDomain>();
    let mut d = q.single_mut(app.world_mut()).unwrap();
    d.flip_params_mut().unwrap().flipness = 2.0;
    for _ in 0..3 {
        app.update();
    }
    let fluid = app.world().resource::<FlipFluid>();
    assert!(
        fluid
            .last_error
            .as_ref()
            .map(ToString::to_string)
            .unwrap_or_default()
            .contains("flipness"),
        "{:?}",
        fluid.last_error
    );
    assert_eq!(fluid.len(), n, "particle count conserved");
    assert_eq!(fluid.solver.particles.nonfinite(), 0);
}

#[test]
fn flip_emitters_add_particles_and_lbm_rejects_them() {
    // FLIP: an emitter pours into an empty box, at its rate.
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let p = FlipParams {
        cell_size: 0.05,
        ..Default::default()
    };
    app.world_mut()
        .spawn(FluidDomain::flip(Vec2::ZERO, Vec2::new(2.0, 2.0), p));
    let mut em = FluidEmitter::new(Vec2::NEG_Y, 1.0, 300.0);
    em.width = 0.2;
    let e = app
        .world_mut()
        .spawn((em, Transform::from_xyz(1.0, 1.5, 0.0)))
        .id();
    for _ in 0..60 {
        app.update();
    }
    let emitted = app
        .world()
        .get::<bevy_fluid::components::EmitterCounter>(e)
        .unwrap()
        .emitted;
    let t = app.world().resource::<FluidClock>().elapsed;
    assert!(
        (emitted as f64 - 300.0 * t).abs() <= 1.0,
        "{emitted} emitted in {t} s at 300/s"
    );
    let fluid = app.world().resource::<FlipFluid>();
    assert_eq!(
        fluid.len() as u64,
        emitted,
        "every emitted particle is in the box"
    );
    let store = app.world().resource::<DiagnosticsStore>();
    assert!(
        store
            .get(&bevy_fluid::diagnostics::flip::EMIT)
            .and_then(|d| d.value())
            .is_some(),
        "the emit stage is timed"
    );

    // LBM: the emitter is rejected with a clear message, sent as a FluidEvent.
    let mut app = self::app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let params = LbmParams {
        width: 16,
        height: 16,
        ..Default::default()
    };
    app.world_mut().spawn(FluidDomain::lbm(Vec2::ZERO, params));
    let e = app
        .world_mut()
        .spawn((FluidEmitter::new(Vec2::X, 1.0, 10.0), Transform::default()))
        .id();
    app.update();
    app.update();
    let events = app.world().resource::<Messages<FluidEvent>>();
    let ev = events
        .iter_current_update_messages()
        .find(|ev| ev.entity == e)
        .expect("a FluidEvent names the emitter");
    assert_eq!(ev.solver, "lbm");
    assert!(
        ev.problem.to_string().contains("no particles"),
        "{}",
        ev.problem
    );
    let fluid = app.world().resource::<LbmFluid>();
    assert!(matches!(fluid.last_error, Some(FluidProblem::Rejected(_))));
}

#[test]
fn capped_substeps_are_sent_as_events() {
    // A Clavet block allowed 1 substep per 1/60 s: the stiffness bound wants more.
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let p = SphParams {
        max_substeps: 1,
        ..Default::default()
    };
    app.world_mut()
        .spawn(FluidDomain::sph(Vec2::ZERO, Vec2::new(1.0, 1.0), p));
    app.world_mut().spawn(FluidBlock {
        min: Vec2::new(0.0, 0.0),
        max: Vec2::new(0.4, 0.4),
        velocity: Vec2::ZERO,
    });
    app.update();
    app.update();
    let events = app.world().resource::<Messages<FluidEvent>>();
    assert!(
        events.iter_current_update_messages().any(|ev| matches!(
            ev.problem,
            FluidProblem::Bounded(SolverNotice::SubstepsCapped { max_substeps: 1 })
        )),
        "capped substeps reported"
    );
}

/// Substeps of the update on which a block is filled while the wall moves to `x`.
fn substeps_when_filling_with_the_wall_moved_to(x: f32) -> u32 {
    let mut app = app();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    app.world_mut().spawn(FluidDomain::sph(
        Vec2::ZERO,
        Vec2::new(4.0, 1.0),
        SphParams::default(),
    ));
    let wall = app
        .world_mut()
        .spawn((
            FluidWall::cuboid(Vec2::new(0.05, 0.05)),
            Transform::from_xyz(3.5, 0.8, 0.0),
        ))
        .id();
    // The solver and the wall's last pose exist before the block comes.
    for _ in 0..3 {
        app.update();
    }
    app.world_mut().spawn(FluidBlock {
        min: Vec2::new(0.0, 0.0),
        max: Vec2::new(0.3, 0.3),
        velocity: Vec2::ZERO,
    });
    app.world_mut()
        .get_mut::<Transform>(wall)
        .unwrap()
        .translation
        .x = x;
    app.update();
    let fluid = app.world().resource::<SphFluid>();
    assert!(fluid.len() > 100, "block filled");
    fluid.solver.stats.substeps
}

#[test]
fn a_wall_moving_on_the_frame_blocks_fill_keeps_its_sweep() {
    // Filling the block must not consume the wall's motion: the update sees
    // it sweep 3 m in 1/60 s (180 m/s), which bounds its substeps (CFL).
    let still = substeps_when_filling_with_the_wall_moved_to(3.5);
    let moved = substeps_when_filling_with_the_wall_moved_to(0.5);
    assert!(
        moved > still,
        "substeps with the wall sweeping {moved}, at rest {still}"
    );
}

#[test]
fn scenes_load_through_the_asset_server() {
    use bevy::asset::AssetPlugin;
    use bevy_fluid::scene::SceneAssets;
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
            ..Default::default()
        },
        FluidPlugins::default().headless(),
    ));
    app.finish();
    app.cleanup();
    app.insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    let server = app.world().resource::<AssetServer>().clone();
    app.insert_resource(SceneAssets::load(&server, ["scenes/lbm_swe_default.ron"]));
    for _ in 0..500 {
        app.update();
        if app.world().get_resource::<LbmFluid>().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let fluid = app
        .world()
        .get_resource::<LbmFluid>()
        .expect("the scene asset loaded and spawned its lattice");
    assert_eq!(fluid.solver.size(), (65, 193));
}
