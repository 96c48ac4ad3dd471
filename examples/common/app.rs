//! Pieces shared by the windowed examples (not an example itself): the
//! `--screenshot PATH --frames N` option and a camera that fits the domain.

use bevy::camera::ScalingMode;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_fluid::prelude::*;

/// `--screenshot PATH --frames N`: save a screenshot after N frames, then exit.
#[derive(Resource, Default)]
pub struct Shot {
    path: Option<String>,
    frames: u32,
    frame: u32,
}

impl Shot {
    /// From the command line.
    pub fn from_args() -> Self {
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
        shot
    }
}

/// Saves the screenshot and exits when asked to.
pub fn screenshot(
    mut commands: Commands,
    mut shot: ResMut<Shot>,
    mut exit: MessageWriter<AppExit>,
) {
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

/// Centres the camera on a new or changed domain and fits it in the window.
pub fn fit_camera(
    domains: Query<&FluidDomain, Changed<FluidDomain>>,
    mut cams: Query<(&mut Transform, &mut Projection), With<Camera2d>>,
) {
    for d in &domains {
        for (mut t, mut p) in &mut cams {
            t.translation = ((d.min + d.max) * 0.5).extend(10.0);
            if let Projection::Orthographic(o) = &mut *p {
                let size = d.max - d.min;
                o.scaling_mode = ScalingMode::AutoMin {
                    min_width: size.x * 1.03,
                    min_height: size.y * 1.03,
                };
            }
        }
    }
}
