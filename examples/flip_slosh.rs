//! The coursework's FLIP scene in 2D: water sloshing in a round container,
//! pushed by the pointer (`assets/scenes/flip_slosh.ron`); scene 2 is a dam
//! break in a box (`flip_dam_break.ron`).
//!
//! Mouse: move with no button held to push the fluid; drag walls with the
//! left button (wheel/`Q`/`E` rotate). Keys: `1`/`2` scene, `Space` pause,
//! `Enter` single step, `R` reset, `C` colouring (speed / water), `F1` profiler overlay.
//!
//! `-- --screenshot out.png --frames 180` saves a screenshot after N frames and exits (CI);
//! `-- --water` starts with the water look, `-- --scene N` with scene N.

use bevy::prelude::*;
use bevy_fluid::prelude::*;
use bevy_fluid::render::{ColorScale, ParticleColoring};
use bevy_fluid::scene::SceneLibrary;

#[path = "common/app.rs"]
mod app;

use app::{ExamplePlugin, default_plugins, scene_arg};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let coloring = if args.iter().any(|a| a == "--water") {
        ParticleColoring::Water
    } else {
        ParticleColoring::Speed
    };
    App::new()
        .add_plugins(default_plugins("bevy_fluid: FLIP slosh"))
        .add_plugins(FluidPlugins::default())
        .add_plugins(ExamplePlugin {
            scenes: &["flip_slosh", "flip_dam_break", "flip_dam_break_tmp"],
            first: scene_arg(),
        })
        .insert_resource(coloring)
        // The coursework's ramp spans 2–8 units/s; at this scale 0–3 m/s shows the slosh.
        .insert_resource(ColorScale(3.0))
        .add_systems(Startup, |mut commands: Commands| {
            commands.spawn(Camera2d);
        })
        .add_systems(Update, keys.run_if(resource_exists::<SceneLibrary>))
        .run();
}

fn keys(input: Res<ButtonInput<KeyCode>>, mut coloring: ResMut<ParticleColoring>) {
    if input.just_pressed(KeyCode::KeyC) {
        *coloring = match *coloring {
            ParticleColoring::Water => ParticleColoring::Speed,
            _ => ParticleColoring::Water,
        };
    }
}
