//! Scene files: a fluid domain, its solver and parameters, walls, emitters,
//! sinks and initial blocks, as RON data in `assets/scenes/*.ron`.
//!
//! ```ron
//! (
//!     name: "Bath",
//!     time_step: 0.016666667,
//!     domain: (min: (0.0, 0.0), max: (4.0, 2.0), edges: (Wall, Wall, Wall, Open)),
//!     solver: Sph((solver: Clavet, particle_spacing: 0.04, smoothing_radius: 0.1)),
//!     walls: [(shape: Cuboid(half_extents: (0.1, 1.0)), position: (1.0, 1.0), rotation: 15.0)],
//!     emitters: [(position: (0.5, 1.5), direction: (1.0, 0.0), speed: 0.5, rate: 100.0)],
//!     sinks: [],
//!     blocks: [(min: (0.0, 0.0), max: (1.0, 0.5))],
//! )
//! ```
//!
//! Every field but `domain` and `solver` may be left out. Loading checks the
//! syntax (errors give line and column) and every value (errors name the field
//! path, e.g. `walls[1].friction`, and the valid range); nothing panics.

use crate::components::{
    FluidBlock, FluidDomain, FluidEmitter, FluidSink, FluidWall, SolverKind, WallShape,
};
use crate::core::boundary::EdgeKind;
use crate::core::error::ParamError;
use crate::core::limits::MAX_PARTICLES;

/// Largest scene file (bytes).
pub const MAX_SCENE_BYTES: usize = 1 << 20;
/// Most backslash escapes in a scene file.
pub const MAX_ESCAPES: usize = 10_000;
use bevy::asset::io::Reader;
use bevy::asset::{AssetLoader, AssetPath, LoadContext};
use bevy::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A whole scene (also an asset: `asset_server.load::<FluidScene>("scenes/x.ron")`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Asset, TypePath)]
#[serde(deny_unknown_fields)]
pub struct FluidScene {
    /// Display name.
    #[serde(default)]
    pub name: String,
    /// Fixed time step of one update (s).
    #[serde(default = "default_dt")]
    pub time_step: f32,
    /// The domain.
    pub domain: DomainDesc,
    /// Solver and parameters.
    pub solver: SolverKind,
    /// Walls.
    #[serde(default)]
    pub walls: Vec<WallDesc>,
    /// Emitters.
    #[serde(default)]
    pub emitters: Vec<EmitterDesc>,
    /// Sinks.
    #[serde(default)]
    pub sinks: Vec<SinkDesc>,
    /// Initial fluid blocks.
    #[serde(default)]
    pub blocks: Vec<BlockDesc>,
}

fn default_dt() -> f32 {
    1.0 / 60.0
}

/// The domain box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainDesc {
    /// Lower-left corner (m).
    pub min: Vec2,
    /// Upper-right corner (m). LBM scenes may leave it out: the lattice's
    /// width × height × spacing defines the box.
    #[serde(default)]
    pub max: Vec2,
    /// Left, right, bottom, top.
    #[serde(default = "closed")]
    pub edges: (EdgeKind, EdgeKind, EdgeKind, EdgeKind),
    /// Restitution of the box walls.
    #[serde(default)]
    pub restitution: f32,
    /// Friction of the box walls.
    #[serde(default)]
    pub friction: f32,
    /// Damped relaxation substeps after filling blocks.
    #[serde(default)]
    pub initial_relaxation: u32,
}

fn closed() -> (EdgeKind, EdgeKind, EdgeKind, EdgeKind) {
    (
        EdgeKind::Wall,
        EdgeKind::Wall,
        EdgeKind::Wall,
        EdgeKind::Wall,
    )
}

/// A wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallDesc {
    /// Shape in local coordinates.
    pub shape: WallShape,
    /// Centre (m).
    pub position: Vec2,
    /// Rotation (degrees, counter-clockwise).
    #[serde(default)]
    pub rotation: f32,
    /// Restitution in [0, 1].
    #[serde(default)]
    pub restitution: f32,
    /// Friction in [0, 1].
    #[serde(default)]
    pub friction: f32,
    /// Draggable with the pointer.
    #[serde(default = "yes")]
    pub draggable: bool,
}

fn yes() -> bool {
    true
}

/// An emitter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmitterDesc {
    /// Nozzle centre (m).
    pub position: Vec2,
    /// Direction.
    pub direction: Vec2,
    /// Exit speed (m/s).
    pub speed: f32,
    /// Particles per second.
    pub rate: f32,
    /// Nozzle width (m).
    #[serde(default)]
    pub width: f32,
    /// Particle cap of the domain while this emitter runs.
    #[serde(default)]
    pub max_particles: Option<u32>,
}

/// A sink.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinkDesc {
    /// Shape.
    pub shape: WallShape,
    /// Centre (m).
    pub position: Vec2,
}

/// An initial block of fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockDesc {
    /// Lower-left corner (m).
    pub min: Vec2,
    /// Upper-right corner (m).
    pub max: Vec2,
    /// Initial velocity (m/s).
    #[serde(default)]
    pub velocity: Vec2,
}

/// Why a scene could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// File.
        file: String,
        /// OS error.
        message: String,
    },
    /// RON syntax or type error.
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// File.
        file: String,
        /// Line (1-based).
        line: usize,
        /// Column (1-based).
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A value out of range.
    #[error("{file}: {error}")]
    Invalid {
        /// File.
        file: String,
        /// Field path, value and valid range.
        error: ParamError,
    },
}

/// RON's message, with what it means where RON's own words mislead: a
/// fraction in a field that counts ("Expected comma" at the decimal point),
/// a number where a name was expected ("try the raw identifier `r#0.05`").
fn explain(code: &ron::Error, text: &str, line: usize, column: usize) -> String {
    let msg = code.to_string();
    let row: Vec<char> = text
        .lines()
        .nth(line.saturating_sub(1))
        .unwrap_or("")
        .chars()
        .collect();
    let i = column.saturating_sub(1);
    let prev = i.checked_sub(1).and_then(|j| row.get(j)).copied();
    let here = row.get(i).copied();
    match code {
        ron::Error::ExpectedComma
            if prev.is_some_and(|c| c.is_ascii_digit())
                && matches!(here, Some('.' | 'e' | 'E')) =>
        {
            format!("{msg}: this field holds a whole number (a count), not a fraction")
        }
        ron::Error::SuggestRawIdentifier(id)
            if id
                .trim_start_matches('-')
                .starts_with(|c: char| c.is_ascii_digit()) =>
        {
            format!("expected a name here, found the number `{id}`")
        }
        _ => msg,
    }
}

impl FluidScene {
    /// Parses and validates RON text; `file` names the source in errors.
    pub fn from_ron(text: &str, file: &str) -> Result<Self, SceneError> {
        // Scene files are small; RON's string unescaping is quadratic in the
        // escapes, so a hostile file is refused before parsing.
        let escapes = text.bytes().filter(|&b| b == b'\\').count();
        if text.len() > MAX_SCENE_BYTES || escapes > MAX_ESCAPES {
            return Err(SceneError::Parse {
                file: file.to_string(),
                line: 1,
                column: 1,
                message: format!(
                    "a scene file holds at most {MAX_SCENE_BYTES} bytes and {MAX_ESCAPES} backslash escapes (this one: {} bytes, {escapes} escapes)",
                    text.len()
                ),
            });
        }
        let scene: FluidScene = ron::from_str(text).map_err(|e| SceneError::Parse {
            file: file.to_string(),
            line: e.position.line,
            column: e.position.col,
            message: explain(&e.code, text, e.position.line, e.position.col),
        })?;
        scene.validate().map_err(|error| SceneError::Invalid {
            file: file.to_string(),
            error,
        })?;
        Ok(scene)
    }

    /// Reads, parses and validates a file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| SceneError::Io {
            file: file.clone(),
            message: e.to_string(),
        })?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            // Where the first invalid byte is, as a line and column.
            let ok = &bytes[..e.valid_up_to()];
            let line = ok.iter().filter(|&&b| b == b'\n').count() + 1;
            let column = ok.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
            SceneError::Parse {
                file: file.clone(),
                line,
                column,
                message: "invalid UTF-8 (scene files are UTF-8 text)".to_string(),
            }
        })?;
        Self::from_ron(text, &file)
    }

    /// Checks every value, naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        use crate::core::error::check_finite_vec;
        crate::core::error::check_range("time_step", self.time_step, 1e-6, 1.0)?;
        // Solver errors keep their own path (`solver.*`, as in the file).
        self.domain_component().validate().map_err(|e| {
            if e.field.starts_with("solver.") {
                e
            } else {
                e.within("domain")
            }
        })?;
        for (i, w) in self.walls.iter().enumerate() {
            let at = format!("walls[{i}]");
            check_finite_vec("position", w.position).map_err(|e| e.within(&at))?;
            crate::core::error::check_range("rotation", w.rotation, -1e6, 1e6)
                .map_err(|e| e.within(&at))?;
            self.wall_component(w)
                .validate()
                .map_err(|e| e.within(&at))?;
        }
        for (i, e) in self.emitters.iter().enumerate() {
            let at = format!("emitters[{i}]");
            check_finite_vec("position", e.position).map_err(|er| er.within(&at))?;
            emitter_component(e)
                .validate()
                .map_err(|er| er.within(&at))?;
        }
        for (i, s) in self.sinks.iter().enumerate() {
            let at = format!("sinks[{i}]");
            check_finite_vec("position", s.position).map_err(|e| e.within(&at))?;
            s.shape
                .to_shared()
                .map_err(|e| e.within(&format!("{at}.shape")))?;
        }
        let domain = self.domain_component();
        let mut particles = 0.0f64;
        for (i, b) in self.blocks.iter().enumerate() {
            let at = format!("blocks[{i}]");
            if !(b.min.is_finite() && b.max.is_finite() && b.max.x > b.min.x && b.max.y > b.min.y) {
                return Err(ParamError::new(
                    format!("{at}.max"),
                    b.max,
                    format!("finite and greater than min {} on both axes", b.min),
                ));
            }
            let block = block_component(b);
            block.validate().map_err(|e| e.within(&at))?;
            if let Some(s) = domain.particle_spacing() {
                particles += block.clipped(domain.min, domain.max, s).2;
            }
        }
        if particles > MAX_PARTICLES as f64 {
            return Err(ParamError::new(
                "blocks",
                format!("{particles:.3e} particles"),
                format!("at most {MAX_PARTICLES} particles in all blocks"),
            ));
        }
        Ok(())
    }

    /// The domain as a component.
    pub fn domain_component(&self) -> FluidDomain {
        let d = &self.domain;
        if let SolverKind::Lbm(p) = &self.solver {
            return FluidDomain::lbm(d.min, *p);
        }
        FluidDomain {
            min: d.min,
            max: d.max,
            edges: [d.edges.0, d.edges.1, d.edges.2, d.edges.3],
            restitution: d.restitution,
            friction: d.friction,
            initial_relaxation: d.initial_relaxation,
            solver: self.solver.clone(),
        }
    }

    fn wall_component(&self, w: &WallDesc) -> FluidWall {
        FluidWall {
            shape: w.shape.clone(),
            restitution: w.restitution,
            friction: w.friction,
            draggable: w.draggable,
        }
    }

    /// Spawns the scene's entities, each tagged with [`SceneMember`].
    pub fn spawn(&self, commands: &mut Commands) {
        commands.spawn((
            SceneMember,
            self.domain_component(),
            Name::new(format!("domain {}", self.name)),
        ));
        for w in &self.walls {
            commands.spawn((
                SceneMember,
                self.wall_component(w),
                Transform::from_translation(w.position.extend(0.0))
                    .with_rotation(Quat::from_rotation_z(w.rotation.to_radians())),
            ));
        }
        for e in &self.emitters {
            commands.spawn((
                SceneMember,
                emitter_component(e),
                Transform::from_translation(e.position.extend(0.0)),
            ));
        }
        for s in &self.sinks {
            commands.spawn((
                SceneMember,
                FluidSink {
                    shape: s.shape.clone(),
                },
                Transform::from_translation(s.position.extend(0.0)),
            ));
        }
        for b in &self.blocks {
            commands.spawn((SceneMember, block_component(b)));
        }
    }
}

fn block_component(b: &BlockDesc) -> FluidBlock {
    FluidBlock {
        min: b.min,
        max: b.max,
        velocity: b.velocity,
    }
}

fn emitter_component(e: &EmitterDesc) -> FluidEmitter {
    FluidEmitter {
        direction: e.direction,
        speed: e.speed,
        rate: e.rate,
        width: e.width,
        max_particles: e.max_particles,
    }
}

/// Marks entities spawned from a scene (despawned on reset or scene change).
#[derive(Component, Debug, Clone, Copy, Default, Reflect)]
#[reflect(Component)]
pub struct SceneMember;

/// The scenes an app can switch between, and the active one.
#[derive(Resource, Debug, Clone, Default)]
pub struct SceneLibrary {
    /// Scenes.
    pub scenes: Vec<FluidScene>,
    /// Index of the active scene.
    pub current: usize,
    /// Set to reload `current` on the next frame.
    pub reload: bool,
}

impl SceneLibrary {
    /// A library that spawns `scenes[0]` first.
    pub fn new(scenes: Vec<FluidScene>) -> Self {
        Self {
            scenes,
            current: 0,
            reload: true,
        }
    }

    /// Switches to scene `i` (and respawns it).
    pub fn select(&mut self, i: usize) {
        if i < self.scenes.len() {
            self.current = i;
            self.reload = true;
        }
    }

    /// The active scene.
    pub fn active(&self) -> Option<&FluidScene> {
        self.scenes.get(self.current)
    }
}

/// Loads `.ron` scene files through Bevy's asset server (a game's own
/// `assets/` folder; hot reload with Bevy's `file_watcher` feature). Errors
/// are the same `file:line:column` and field messages as [`FluidScene::load`].
#[derive(Debug, Default, TypePath)]
pub struct FluidSceneLoader;

impl AssetLoader for FluidSceneLoader {
    type Asset = FluidScene;
    type Settings = ();
    type Error = SceneError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        load_context: &mut LoadContext<'_>,
    ) -> Result<FluidScene, SceneError> {
        let file = load_context.path().to_string();
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| SceneError::Io {
                file: file.clone(),
                message: e.to_string(),
            })?;
        let text = String::from_utf8(bytes).map_err(|e| SceneError::Io {
            file: file.clone(),
            message: format!("not UTF-8: {e}"),
        })?;
        FluidScene::from_ron(&text, &file)
    }

    fn extensions(&self) -> &[&str] {
        &["ron"]
    }
}

/// Scenes to load through the asset server, in library order. Once all are
/// loaded they become the [`SceneLibrary`]; when a file changes on disk (hot
/// reload), the library takes the new version and respawns it if it is active.
#[derive(Resource, Debug, Clone, Default)]
pub struct SceneAssets {
    /// The scenes' handles, in library order.
    pub handles: Vec<Handle<FluidScene>>,
    /// The scene to start with.
    pub first: usize,
}

impl SceneAssets {
    /// Starts loading `paths` (relative to the asset folder, e.g. `scenes/sph_bath.ron`).
    pub fn load<'a>(
        server: &AssetServer,
        paths: impl IntoIterator<Item = impl Into<AssetPath<'a>>>,
    ) -> Self {
        Self {
            handles: paths
                .into_iter()
                .map(|p| server.load(p.into().into_owned()))
                .collect(),
            first: 0,
        }
    }
}

/// Builds the library once every scene asset is loaded; takes reloaded files.
fn sync_scene_assets(
    mut commands: Commands,
    wanted: Option<Res<SceneAssets>>,
    assets: Res<Assets<FluidScene>>,
    mut events: MessageReader<AssetEvent<FluidScene>>,
    lib: Option<ResMut<SceneLibrary>>,
) {
    let Some(wanted) = wanted else {
        events.clear();
        return;
    };
    let modified: Vec<AssetId<FluidScene>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    let Some(scenes) = wanted
        .handles
        .iter()
        .map(|h| assets.get(h).cloned())
        .collect::<Option<Vec<_>>>()
    else {
        return;
    };
    match lib {
        None => {
            let mut lib = SceneLibrary::new(scenes);
            lib.select(wanted.first);
            commands.insert_resource(lib);
        }
        Some(mut lib) if !modified.is_empty() => {
            let active = wanted.handles.get(lib.current).map(|h| h.id());
            if active.is_some_and(|id| modified.contains(&id)) {
                lib.reload = true;
            }
            lib.scenes = scenes;
        }
        Some(_) => {}
    }
}

/// The project's `assets/scenes` folder (works from any working directory).
pub fn scenes_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/scenes")
}

/// Spawns the [`SceneLibrary`]'s active scene when asked, replacing the last one.
pub struct FluidScenePlugin;

impl Plugin for FluidScenePlugin {
    fn build(&self, app: &mut App) {
        // Scenes as assets where the app has an asset server (headless runs read files).
        if app.is_plugin_added::<AssetPlugin>() {
            app.init_asset::<FluidScene>()
                .init_asset_loader::<FluidSceneLoader>()
                .add_systems(PreUpdate, sync_scene_assets.before(load_active_scene));
        }
        app.register_type::<SceneMember>().add_systems(
            PreUpdate,
            load_active_scene
                .run_if(resource_exists::<SceneLibrary>)
                .before(crate::colliders::ColliderSystems),
        );
    }
}

fn load_active_scene(
    mut commands: Commands,
    mut lib: ResMut<SceneLibrary>,
    members: Query<Entity, With<SceneMember>>,
    mut fixed: ResMut<Time<Fixed>>,
    mut virt: ResMut<Time<Virtual>>,
) {
    if !lib.reload {
        return;
    }
    lib.reload = false;
    for e in &members {
        commands.entity(e).despawn();
    }
    if let Some(scene) = lib.active() {
        fixed.set_timestep_seconds(scene.time_step as f64);
        // Bevy clamps a frame's virtual time (0.25 s by default): a longer
        // fluid step would then never complete.
        let dt = std::time::Duration::from_secs_f64(scene.time_step as f64);
        if virt.max_delta() < dt {
            virt.set_max_delta(dt);
        }
        scene.spawn(&mut commands);
        info!("scene {:?}", scene.name);
    }
}
