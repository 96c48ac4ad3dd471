//! parry2d colliders from [`FluidWall`] components.
//!
//! Shapes are rebuilt only when a wall's component changes; poses are read
//! from `Transform` every step, and the pose of the previous step is kept so
//! that the solver sees each wall's motion over the step.

use crate::components::{FluidSink, FluidWall};
use crate::core::boundary::{Collider, Contact, Sink};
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

/// The walls a solver reads each step.
pub type WallQuery<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static FluidWall,
        &'static ColliderShape,
        &'static Transform,
        Option<&'static mut LastPose>,
    ),
>;

/// Collects the walls in entity order (deterministic) as solver colliders,
/// each moving from its last pose to its current one.
pub fn gather_colliders(walls: &mut WallQuery, commands: &mut Commands, out: &mut Vec<Collider>) {
    let mut list: Vec<_> = walls.iter_mut().collect();
    list.sort_by_key(|(e, ..)| *e);
    out.clear();
    for (e, w, shape, t, last) in list {
        let pose = pose_of(t);
        let mut c = Collider::new(
            shape.0.clone(),
            pose,
            Contact {
                restitution: w.restitution,
                friction: w.friction,
            },
        );
        match last {
            Some(mut l) => {
                c.prev = l.0;
                l.0 = pose;
            }
            None => {
                commands.entity(e).insert(LastPose(pose));
            }
        }
        out.push(c);
    }
}

/// Collects sinks.
pub fn gather_sinks(
    sinks: &Query<(Entity, &ColliderShape, &Transform), With<FluidSink>>,
) -> Vec<Sink> {
    let mut list: Vec<_> = sinks.iter().collect();
    list.sort_by_key(|(e, ..)| *e);
    list.into_iter()
        .map(|(_, s, t)| Sink {
            shape: s.0.clone(),
            pose: pose_of(t),
        })
        .collect()
}
