//! The README snippet: add the plugins, spawn a domain, a wall and an emitter.

use bevy::prelude::*;
use bevy_fluid::prelude::*;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, FluidPlugins::default()))
        .add_systems(Startup, setup)
        .run();
}

fn setup(mut commands: Commands) {
    commands.spawn((Camera2d, Transform::from_scale(Vec3::splat(0.005))));
    commands.spawn(FluidDomain::sph(
        Vec2::new(-2.0, -1.5),
        Vec2::new(2.0, 1.5),
        SphParams::default(),
    ));
    commands.spawn((
        FluidWall::cuboid(Vec2::new(0.8, 0.05)),
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));
    commands.spawn((
        FluidEmitter::new(Vec2::NEG_Y, 1.0, 400.0),
        Transform::from_xyz(-0.3, 1.2, 0.0),
    ));
}
