//! parry2d colliders from [`FluidWall`] components.
//!
//! Shapes are rebuilt only when a wall's component changes; poses are read
//! from `Transform` every update by the solver plugins' `sync_walls`, and the
//! pose of the previous fluid update ([`LastPose`]) is kept so that the solver
//! sees each wall's motion over the update.

use crate::components::{FluidSink, FluidWall};
use bevy::prelude::*;
use parry2d::math::Pose;
use parry2d::shape::SharedShape;

/// The parry2d shape of a wall (or sink), rebuilt when its component changes.
#[derive(Component, Clone)]
pub struct ColliderShape(pub SharedShape);

/// The wall's pose at the last fluid step.
#[derive(Component, Debug, Clone, Copy)]
pub struct LastPose(pub Pose);

/// The `PreUpdate` set that builds collider shapes (scenes spawn before it).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ColliderSystems;

/// Builds [`ColliderShape`]s; invalid walls are logged and ignored.
pub struct FluidCollidersPlugin;

impl Plugin for FluidCollidersPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<FluidWall>()
            .register_type::<FluidSink>()
            .add_systems(
                PreUpdate,
                (build_wall_shapes, build_sink_shapes).in_set(ColliderSystems),
            );
    }
}

/// A 2D pose from a `Transform` (translation xy, rotation about z).
pub fn pose_of(t: &Transform) -> Pose {
    let (axis, angle) = t.rotation.to_axis_angle();
    let angle = if axis.z < 0.0 { -angle } else { angle };
    Pose::new(t.translation.truncate(), angle)
}

fn build_wall_shapes(
    mut commands: Commands,
    walls: Query<(Entity, &FluidWall), Changed<FluidWall>>,
) {
    for (e, w) in &walls {
        match w.validate() {
            Ok(s) => {
                commands.entity(e).insert(ColliderShape(s));
            }
            Err(err) => {
                error!("wall {e}: {}", err.within("wall"));
                commands.entity(e).remove::<ColliderShape>();
            }
        }
    }
}

fn build_sink_shapes(
    mut commands: Commands,
    sinks: Query<(Entity, &FluidSink), Changed<FluidSink>>,
) {
    for (e, s) in &sinks {
        match s.shape.to_shared() {
            Ok(sh) => {
                commands.entity(e).insert(ColliderShape(sh));
            }
            Err(err) => error!("sink {e}: {}", err.within("sink.shape")),
        }
    }
}
