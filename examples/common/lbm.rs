//! Shared app of the two LBM examples (not an example itself).

use crate::app::{ExamplePlugin, default_plugins};
use bevy::prelude::*;
use bevy_fluid::prelude::*;
use bevy_fluid::render::{LbmField, LbmView};

/// Opens a window on scene `assets/scenes/<scene>.ron`.
pub fn run(title: &str, scene: &'static [&'static str], field: LbmField) {
    App::new()
        .add_plugins(default_plugins(title))
        .add_plugins(FluidPlugins::default())
        .add_plugins(ExamplePlugin {
            scenes: scene,
            first: 0,
        })
        .insert_resource(LbmView { field, ..default() })
        .add_systems(Startup, |mut commands: Commands| {
            commands.spawn(Camera2d);
        })
        .add_systems(Update, keys)
        .run();
}

/// `B` toggles bilinear filtering (the rest are the common keys).
fn keys(input: Res<ButtonInput<KeyCode>>, mut view: ResMut<LbmView>) {
    if input.just_pressed(KeyCode::KeyB) {
        view.bilinear = !view.bilinear;
    }
}
