//! All four methods in one window: the SPH tap (Bath), FLIP sloshing in a
//! round container, the LBM vortex street behind a cylinder and the
//! coursework's shallow-water lattice, with the profiler overlay. The camera
//! fits each scene into the part of the window the overlay leaves free.
//!
//! Keys: `1`–`4` or `Tab` scene (or the overlay's tabs), `Space` pause,
//! `Enter` single step, `R` reset, `C` particle colouring, `V` lattice field,
//! `F1` overlay. Drag walls with the left mouse button (wheel or `Q`/`E`
//! turns the held wall); over the lattice the left button paints solid
//! nodes and the right erases; over FLIP water the pointer pushes it.
//!
//! `-- --scene N` starts with scene N; `-- --screenshot out.png --frames 180`
//! saves a screenshot after N frames and exits.

use bevy::prelude::*;
use bevy_fluid::prelude::*;
use bevy_fluid::render::ParticleColoring;
use bevy_fluid::scene::SceneLibrary;

#[path = "common/app.rs"]
mod app;

use app::{ExamplePlugin, default_plugins, scene_arg};

fn main() {
    App::new()
        .add_plugins(default_plugins("bevy_fluid: SPH, FLIP and LBM"))
        .add_plugins(FluidPlugins::default())
        .add_plugins(ExamplePlugin {
            scenes: &["sph_bath", "flip_slosh", "lbm_obstacle", "lbm_swe_default"],
            first: scene_arg(),
        })
        .add_systems(Startup, |mut commands: Commands| {
            commands.spawn(Camera2d);
        })
        .add_systems(Update, keys.run_if(resource_exists::<SceneLibrary>))
        .run();
}

fn keys(
    input: Res<ButtonInput<KeyCode>>,
    mut lib: ResMut<SceneLibrary>,
    mut coloring: ResMut<ParticleColoring>,
) {
    if input.just_pressed(KeyCode::Tab) {
        let next = (lib.current + 1) % lib.scenes.len().max(1);
        lib.select(next);
    }
    if input.just_pressed(KeyCode::KeyC) {
        *coloring = match *coloring {
            ParticleColoring::Speed => ParticleColoring::Density,
            ParticleColoring::Density => ParticleColoring::Water,
            ParticleColoring::Water => ParticleColoring::Speed,
        };
    }
}
