//! Shared app of the two LBM examples (not an example itself).

use crate::app::{Shot, common_keys, default_plugins, fit_camera, load_scenes, screenshot};
use bevy::prelude::*;
use bevy_fluid::prelude::*;
use bevy_fluid::render::{LbmField, LbmView};
use bevy_fluid::scene::SceneLibrary;

/// Opens a window on scene `assets/scenes/<scene>.ron`.
pub fn run(title: &str, scene: &'static [&'static str], field: LbmField) {
    let shot = Shot::from_args();
    App::new()
        .add_plugins(default_plugins(title))
        .add_plugins(FluidPlugins::default())
        .insert_resource(ClearColor(Color::srgb(0.06, 0.07, 0.09)))
        .insert_resource(LbmView { field, ..default() })
        .insert_resource(shot)
        .add_systems(
            Startup,
            (
                |mut commands: Commands| {
                    commands.spawn(Camera2d);
                },
                load_scenes(scene, 0),
            ),
        )
        .add_systems(
            Update,
            (
                keys.run_if(resource_exists::<SceneLibrary>),
                common_keys,
                fit_camera,
                screenshot,
            ),
        )
        .run();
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
