//! The coursework's four SPH scenes (Bath, Jet, Slides, Fountain) at SI scale.
//!
//! Keys: `1`–`4` scene, `Space` pause, `Enter` single step, `R` reset,
//! `C` colouring (speed / density / water), `F1` profiler overlay.
//! Drag walls with the left mouse button; rotate the held wall with the wheel or `Q`/`E`.
//!
//! `-- --screenshot out.png --frames 180` saves a screenshot after N frames and exits (CI);
//! `-- --water` starts with the water look, `-- --scene N` with scene N.

use bevy::camera::ScalingMode;
use bevy::prelude::*;
use bevy_fluid::prelude::*;
use bevy_fluid::render::ParticleColoring;
use bevy_fluid::scene::SceneLibrary;

#[path = "common/app.rs"]
mod app;

use app::{ExamplePlugin, default_plugins, scene_arg};

fn main() {
    // `--water`: start with the water look (threshold + foam) instead of speed colours.
    let coloring = if std::env::args().any(|a| a == "--water") {
        ParticleColoring::Water
    } else {
        ParticleColoring::Speed
    };
    App::new()
        .add_plugins(default_plugins("bevy_fluid: SPH tap"))
        .add_plugins(FluidPlugins::default())
        .add_plugins(ExamplePlugin {
            scenes: &["sph_bath", "sph_jet", "sph_slides", "sph_fountain"],
            first: scene_arg(),
        })
        .insert_resource(coloring)
        .add_systems(Startup, camera)
        .add_systems(Update, keys.run_if(resource_exists::<SceneLibrary>))
        .run();
}

fn camera(mut commands: Commands) {
    commands.spawn((
        Camera2d,
        Projection::Orthographic(OrthographicProjection {
            scaling_mode: ScalingMode::AutoMin {
                min_width: 8.4,
                min_height: 4.0,
            },
            ..OrthographicProjection::default_2d()
        }),
        Transform::from_xyz(4.1, -0.3, 10.0),
    ));
}

fn keys(input: Res<ButtonInput<KeyCode>>, mut coloring: ResMut<ParticleColoring>) {
    if input.just_pressed(KeyCode::KeyC) {
        *coloring = match *coloring {
            ParticleColoring::Speed => ParticleColoring::Density,
            ParticleColoring::Density => ParticleColoring::Water,
            ParticleColoring::Water => ParticleColoring::Speed,
        };
    }
}
