//! Pieces shared by the windowed examples (not an example itself): the
//! `--screenshot PATH --frames N` option, a camera that fits the domain, and
//! the keys every example binds (`F1` overlay, `Q`/`E` turn the held wall,
//! `Space` pause, `Enter` step, `R` reset, `V` lattice field).

use bevy::camera::ScalingMode;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy_fluid::prelude::*;
use bevy_fluid::render::WallDrag;
use bevy_fluid::scene::SceneAssets;

/// `--screenshot PATH --frames N`: save a screenshot after N frames, then exit.
#[derive(Resource, Default)]
struct Shot {
    path: Option<String>,
    frames: u32,
    frame: u32,
}

impl Shot {
    /// From the command line.
    fn from_args() -> Self {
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

/// Fits the camera to the domain in the part of the window the overlay
/// leaves free, again whenever the domain, the window size or the overlay's
/// visibility changes.
fn fit_camera(
    domains: Query<Ref<FluidDomain>>,
    windows: Query<&Window, With<bevy::window::PrimaryWindow>>,
    #[cfg(feature = "egui")] overlay: Res<bevy_fluid::ui::OverlayState>,
    mut last: Local<Option<(Vec2, f32)>>,
    mut cams: Query<(&mut Transform, &mut Projection), With<Camera2d>>,
) {
    let Ok(window) = windows.single() else { return };
    let Some(d) = domains.iter().next() else {
        return;
    };
    let size = Vec2::new(window.width(), window.height());
    #[cfg(feature = "egui")]
    let covered = overlay.covered_width().min(0.6 * size.x);
    #[cfg(not(feature = "egui"))]
    let covered = 0.0;
    if !d.is_changed() && *last == Some((size, covered)) {
        return;
    }
    *last = Some((size, covered));
    // The free part is the window's left `f`; the domain, with a 3 % margin,
    // fits in it and is centred there.
    let f = ((size.x - covered) / size.x).max(0.1);
    let extent = (d.max - d.min) * 1.03;
    let aspect = size.x / size.y.max(1.0);
    let visible_w = (extent.x / f).max(extent.y * aspect);
    for (mut t, mut p) in &mut cams {
        let centre = (d.min + d.max) * 0.5;
        t.translation = Vec3::new(centre.x + 0.5 * visible_w * (1.0 - f), centre.y, 10.0);
        if let Projection::Orthographic(o) = &mut *p {
            o.scaling_mode = ScalingMode::AutoMin {
                min_width: visible_w,
                min_height: extent.y,
            };
        }
    }
}

/// `F1` shows or hides the profiler overlay; `Q`/`E` turn the held wall;
/// `Space` pauses, `Enter` takes one step, `R` reloads the scene, `1`–`4`
/// pick a scene (when there are several), `V` cycles the lattice field.
fn common_keys(
    input: Res<ButtonInput<KeyCode>>,
    #[cfg(feature = "egui")] mut overlay: ResMut<bevy_fluid::ui::OverlayState>,
    mut drag: ResMut<WallDrag>,
    mut clock: ResMut<FluidClock>,
    library: Option<ResMut<bevy_fluid::scene::SceneLibrary>>,
    mut view: ResMut<bevy_fluid::render::LbmView>,
) {
    use bevy_fluid::render::LbmField;
    if input.just_pressed(KeyCode::Space) {
        clock.paused = !clock.paused;
    }
    if input.just_pressed(KeyCode::Enter) {
        clock.step_once();
    }
    if let Some(mut lib) = library {
        if input.just_pressed(KeyCode::KeyR) {
            lib.reload = true;
        }
        if lib.scenes.len() > 1 {
            let digits = [
                KeyCode::Digit1,
                KeyCode::Digit2,
                KeyCode::Digit3,
                KeyCode::Digit4,
            ];
            for (i, k) in digits.into_iter().enumerate() {
                if input.just_pressed(k) {
                    lib.select(i);
                }
            }
        }
    }
    if input.just_pressed(KeyCode::KeyV) {
        view.field = match view.field {
            LbmField::Speed => LbmField::Vorticity,
            LbmField::Vorticity => LbmField::Density,
            LbmField::Density => LbmField::Mask,
            LbmField::Mask => LbmField::Speed,
        };
    }
    #[cfg(feature = "egui")]
    if input.just_pressed(KeyCode::F1) {
        overlay.visible = !overlay.visible;
    }
    let turn = 90f32.to_radians();
    drag.turn_rate = match (input.pressed(KeyCode::KeyQ), input.pressed(KeyCode::KeyE)) {
        (true, false) => turn,
        (false, true) => -turn,
        _ => 0.0,
    };
}

/// `DefaultPlugins` with a 1280 × 720 window titled `title` and the crate's assets.
pub fn default_plugins(title: &str) -> bevy::app::PluginGroupBuilder {
    DefaultPlugins
        .set(WindowPlugin {
            primary_window: Some(Window {
                title: title.into(),
                resolution: (1280, 720).into(),
                ..default()
            }),
            ..default()
        })
        .set(assets())
}

/// The crate's `assets/` folder as the asset root, wherever the binary runs from.
fn assets() -> AssetPlugin {
    AssetPlugin {
        file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
        ..default()
    }
}

/// What every windowed example shares: the screenshot option, the
/// background, the scenes (`assets/scenes/<name>.ron` through the asset
/// server, starting with `names[first]`), the common keys and the fitted camera.
pub struct ExamplePlugin {
    /// Scene file names, in key order.
    pub scenes: &'static [&'static str],
    /// The scene to start with.
    pub first: usize,
}

impl Plugin for ExamplePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Shot::from_args())
            .insert_resource(ClearColor(Color::srgb(0.06, 0.07, 0.09)))
            .add_systems(Startup, load_scenes(self.scenes, self.first))
            .add_systems(Update, (common_keys, fit_camera, screenshot));
    }
}

/// A startup system loading `assets/scenes/<name>.ron` for each name through
/// the asset server, starting with `names[first]`.
fn load_scenes(
    names: &'static [&'static str],
    first: usize,
) -> impl FnMut(Commands, Res<AssetServer>) {
    move |mut commands: Commands, server: Res<AssetServer>| {
        let mut scenes =
            SceneAssets::load(&server, names.iter().map(|n| format!("scenes/{n}.ron")));
        scenes.first = first;
        commands.insert_resource(scenes);
    }
}

/// `--scene N` (1-based) from the command line, as a 0-based index.
#[allow(dead_code)] // the LBM examples have one scene
pub fn scene_arg() -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--scene")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse::<usize>().ok())
        .map_or(0, |n| n.saturating_sub(1))
}
