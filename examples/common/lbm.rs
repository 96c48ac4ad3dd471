//! Shared app of the two LBM examples (not an example itself).

use bevy::camera::ScalingMode;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_fluid::prelude::*;
use bevy_fluid::render::{LbmField, LbmView};
use bevy_fluid::scene::{SceneLibrary, scenes_dir};

#[derive(Resource, Default)]
struct Shot {
    path: Option<String>,
    frames: u32,
    frame: u32,
}

/// Opens a window on scene `assets/scenes/<scene>.ron`.
pub fn run(title: &str, scene: &str, field: LbmField) {
    let mut shot = Shot {
        frames: 180,
        ..default()
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--screenshot" => shot.path = it.next(),
            "--frames" => shot.frames = it.next().and_then(|v| v.parse().ok()).unwrap_or(180),
            _ => {}
        }
    }
    let scene = FluidScene::load(scenes_dir().join(format!("{scene}.ron")))
        .unwrap_or_else(|e| panic!("{e}"));
    App::new()
        .add_plugins(DefaultPlugins.set(WindowPlugin {
            primary_window: Some(Window {
                title: title.into(),
                resolution: (1280, 720).into(),
                ..default()
            }),
            ..default()
        }))
        .add_plugins(FluidPlugins::default())
        .insert_resource(ClearColor(Color::srgb(0.06, 0.07, 0.09)))
        .insert_resource(SceneLibrary::new(vec![scene]))
        .insert_resource(LbmView { field, ..default() })
        .insert_resource(shot)
        .add_systems(Startup, |mut commands: Commands| {
            commands.spawn(Camera2d);
        })
        .add_systems(Update, (keys, fit_camera, screenshot))
        .run();
}

fn fit_camera(
    domains: Query<&FluidDomain, Changed<FluidDomain>>,
    mut cams: Query<(&mut Transform, &mut Projection), With<Camera2d>>,
) {
    for d in &domains {
        for (mut t, mut p) in &mut cams {
            t.translation = ((d.min + d.max) * 0.5).extend(10.0);
            if let Projection::Orthographic(o) = &mut *p {
                let size = d.max - d.min;
                o.scaling_mode = ScalingMode::AutoMin {
                    min_width: size.x * 1.05,
                    min_height: size.y * 1.05,
                };
            }
        }
    }
}

fn keys(
    input: Res<ButtonInput<KeyCode>>,
    mut lib: ResMut<SceneLibrary>,
    mut clock: ResMut<FluidClock>,
    mut view: ResMut<LbmView>,
) {
    if input.just_pressed(KeyCode::KeyR) {
        lib.reload = true;
    }
    if input.just_pressed(KeyCode::Space) {
        clock.paused = !clock.paused;
    }
    if input.just_pressed(KeyCode::Enter) {
        clock.step_once();
    }
    if input.just_pressed(KeyCode::KeyV) {
        view.field = match view.field {
            LbmField::Speed => LbmField::Vorticity,
            LbmField::Vorticity => LbmField::Density,
            LbmField::Density => LbmField::Mask,
            LbmField::Mask => LbmField::Speed,
        };
    }
    if input.just_pressed(KeyCode::KeyB) {
        view.bilinear = !view.bilinear;
    }
}

fn screenshot(mut commands: Commands, mut shot: ResMut<Shot>, mut exit: MessageWriter<AppExit>) {
    let Some(path) = shot.path.clone() else {
        return;
    };
    shot.frame += 1;
    if shot.frame == shot.frames {
        commands
            .spawn(Screenshot::primary_window())
            .observe(save_to_disk(path));
    }
    if shot.frame == shot.frames + 30 {
        exit.write(AppExit::Success);
    }
}
