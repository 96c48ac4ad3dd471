//! Rendering and pointer interaction (feature `render`).
//!
//! * All particles are one dynamic mesh (a textured quad each, no entity per
//!   particle), rewritten every frame from the solver's arrays and coloured by
//!   [`ParticleColoring`].
//! * Walls get a mesh of their outline; the domain box is drawn with gizmos.
//! * An LBM lattice is one texture ([`LbmView`]: speed, vorticity, density or
//!   depth, mask; nearest or bilinear); the pointer paints (left) and erases
//!   (right) solid clusters.
//! * Moving the pointer with no button held pushes FLIP fluid ([`FlipPointer`]).
//! * Walls can be dragged with the left mouse button and rotated with the
//!   wheel or `Q`/`E` while held; [`PointerCaptured`] (set by the overlay)
//!   keeps UI clicks from grabbing walls.

mod lbm;
mod water;

pub use lbm::{LbmField, LbmView};
pub use water::WaterMaterial;

use crate::colliders::{ColliderShape, pose_of};
use crate::components::{FluidDomain, FluidEmitter, FluidWall};
use crate::core::flip::Container;
use crate::flip::{FlipFluid, FlipPointer};
use crate::sph::SphFluid;
use bevy::asset::RenderAssetUsages;
use bevy::input::mouse::MouseWheel;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy::sprite_render::AlphaMode2d;

/// How particles are coloured.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
#[reflect(Resource)]
pub enum ParticleColoring {
    /// Blue (slow) to white (fast).
    #[default]
    Speed,
    /// Blue (under-dense) to red (compressed).
    Density,
    /// A water surface: soft blobs drawn offscreen, thresholded into one
    /// body with a foam band along its surface (the coursework's look).
    Water,
}

/// Set by UIs while the pointer is over them, so wall drags do not start there.
#[derive(Resource, Debug, Clone, Copy, Default)]
pub struct PointerCaptured(pub bool);

/// The wall being dragged.
#[derive(Resource, Debug, Clone, Copy, Default)]
pub struct WallDrag {
    /// Dragged entity and the grab offset from its centre.
    pub active: Option<(Entity, Vec2)>,
    /// Turn rate (rad/s, counter-clockwise) the game asks for the held wall,
    /// e.g. from keys; the mouse wheel turns it too.
    pub turn_rate: f32,
}

/// Speed (m/s) mapped to the top of the colour scale.
#[derive(Resource, Debug, Clone, Copy, Reflect)]
#[reflect(Resource)]
pub struct ColorScale(pub f32);

impl Default for ColorScale {
    fn default() -> Self {
        Self(3.0)
    }
}

#[derive(Component)]
struct ParticleMesh;

#[derive(Resource)]
struct ParticleAssets {
    mesh: Handle<Mesh>,
}

/// Draws particles and walls and lets the pointer drag walls.
pub struct FluidRenderPlugin;

impl Plugin for FluidRenderPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<ParticleColoring>()
            .init_resource::<ColorScale>()
            .init_resource::<PointerCaptured>()
            .init_resource::<WallDrag>()
            .register_type::<ParticleColoring>()
            .add_systems(Startup, setup_assets)
            .add_systems(
                Update,
                (
                    drag_walls,
                    wall_visuals,
                    emitter_visuals,
                    draw_domain,
                    push_flip.run_if(resource_exists::<FlipFluid>),
                ),
            )
            .add_systems(PostUpdate, update_particle_mesh);
        lbm::plugin(app);
        water::plugin(app);
    }
}

/// A soft radial blob: opaque core, smooth falloff.
fn blob_image() -> Image {
    let n = 64u32;
    let mut data = Vec::with_capacity((n * n * 4) as usize);
    for y in 0..n {
        for x in 0..n {
            let dx = (x as f32 + 0.5) / n as f32 * 2.0 - 1.0;
            let dy = (y as f32 + 0.5) / n as f32 * 2.0 - 1.0;
            let r = (dx * dx + dy * dy).sqrt();
            let a = (1.0 - r).clamp(0.0, 1.0);
            let a = a * a * (3.0 - 2.0 * a);
            data.extend_from_slice(&[255, 255, 255, (a * 255.0) as u8]);
        }
    }
    Image::new(
        Extent3d {
            width: n,
            height: n,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    )
}

fn setup_assets(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut images: ResMut<Assets<Image>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    // One degenerate triangle until there are particles: Bevy's mesh
    // allocator skips a mesh with no vertices but still copies its data, and
    // logs "Use-after-free" twice (vertex and index buffers).
    let mesh = meshes.add(
        Mesh::new(
            PrimitiveTopology::TriangleList,
            RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
        )
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, vec![[0.0f32; 3]; 3])
        .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, vec![[0.0f32; 2]; 3])
        .with_inserted_attribute(Mesh::ATTRIBUTE_COLOR, vec![[0.0f32; 4]; 3])
        .with_inserted_indices(Indices::U32(vec![0, 1, 2])),
    );
    let blob = images.add(blob_image());
    let material = materials.add(ColorMaterial {
        color: Color::WHITE,
        alpha_mode: AlphaMode2d::Blend,
        texture: Some(blob),
        ..default()
    });
    commands.spawn((
        ParticleMesh,
        Mesh2d(mesh.clone()),
        MeshMaterial2d(material),
        Transform::from_xyz(0.0, 0.0, 1.0),
    ));
    commands.insert_resource(ParticleAssets { mesh });
}

pub(crate) fn ramp(t: f32, stops: &[[f32; 3]]) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0) * (stops.len() - 1) as f32;
    let i = (t as usize).min(stops.len() - 2);
    let f = t - i as f32;
    let (a, b) = (stops[i], stops[i + 1]);
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
    ]
}

#[allow(clippy::too_many_arguments)]
fn update_particle_mesh(
    fluid: Option<Res<SphFluid>>,
    flip: Option<Res<FlipFluid>>,
    assets: Option<Res<ParticleAssets>>,
    mut meshes: ResMut<Assets<Mesh>>,
    coloring: Res<ParticleColoring>,
    scale: Res<ColorScale>,
    mut vis: Query<&mut Visibility, With<ParticleMesh>>,
) {
    let Some(mut mesh) = assets.as_ref().and_then(|a| meshes.get_mut(&a.mesh)) else {
        return;
    };
    // The particles of whichever particle solver runs (SPH or FLIP).
    let (parts, spacing, dens, rho0) = if let Some(f) = fluid.as_ref() {
        let s = &f.solver;
        let dens = if *coloring == ParticleColoring::Density {
            s.densities()
        } else {
            Vec::new()
        };
        (
            &s.particles,
            s.params().particle_spacing,
            dens,
            s.params().density,
        )
    } else if let Some(f) = flip.as_ref() {
        // FLIP keeps no per-particle density: the density colouring shows speed.
        (
            &f.solver.particles,
            f.solver.particle_spacing(),
            Vec::new(),
            1.0,
        )
    } else {
        for mut v in &mut vis {
            *v = Visibility::Hidden;
        }
        return;
    };
    for mut v in &mut vis {
        *v = Visibility::Visible;
    }
    let n = parts.len();
    let (radius, alpha) = match *coloring {
        ParticleColoring::Water => (1.6 * spacing, 0.55),
        _ => (0.75 * spacing, 1.0),
    };
    let mut pos = Vec::with_capacity(n * 4);
    let mut uv = Vec::with_capacity(n * 4);
    let mut col = Vec::with_capacity(n * 4);
    let mut idx = Vec::with_capacity(n * 6);
    let slow = [0.02, 0.25, 0.75];
    let mid = [0.1, 0.65, 0.95];
    let fast = [0.92, 0.97, 1.0];
    for i in 0..n {
        let p = parts.pos[i];
        let speed = || ramp(parts.vel[i].length() / scale.0, &[slow, mid, fast]);
        let c = match *coloring {
            ParticleColoring::Speed => speed(),
            ParticleColoring::Density if dens.is_empty() => speed(),
            ParticleColoring::Density => {
                let e = dens
                    .get(i)
                    .map(|d| (d / rho0 - 1.0) * 10.0 + 0.5)
                    .unwrap_or(0.5);
                ramp(e, &[[0.1, 0.3, 0.9], [0.9, 0.9, 0.9], [0.9, 0.15, 0.1]])
            }
            ParticleColoring::Water => [0.0, 0.55, 0.95],
        };
        let base = (i * 4) as u32;
        for (dx, dy, u, v) in [
            (-1.0, -1.0, 0.0, 1.0),
            (1.0, -1.0, 1.0, 1.0),
            (1.0, 1.0, 1.0, 0.0),
            (-1.0, 1.0, 0.0, 0.0),
        ] {
            pos.push([p.x + dx * radius, p.y + dy * radius, 0.0]);
            uv.push([u, v]);
            col.push([c[0], c[1], c[2], alpha]);
        }
        idx.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    if n == 0 {
        // Keep one degenerate triangle: Bevy's mesh allocator dislikes empty buffers.
        pos.extend([[0.0, 0.0, 0.0]; 3]);
        uv.extend([[0.0, 0.0]; 3]);
        col.extend([[0.0, 0.0, 0.0, 0.0]; 3]);
        idx.extend([0, 1, 2]);
    }
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, pos);
    mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, uv);
    mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, col);
    mesh.insert_indices(Indices::U32(idx));
}

/// Gives new walls a mesh of their outline.
fn wall_visuals(
    mut commands: Commands,
    walls: Query<(Entity, &FluidWall), Changed<FluidWall>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    for (e, w) in &walls {
        let outline = w.shape.outline();
        if outline.len() < 3 {
            continue;
        }
        let mut m = Mesh::new(
            PrimitiveTopology::TriangleList,
            RenderAssetUsages::default(),
        );
        let centre = outline.iter().copied().sum::<Vec2>() / outline.len() as f32;
        let mut pos = vec![[centre.x, centre.y, 0.0]];
        pos.extend(outline.iter().map(|p| [p.x, p.y, 0.0]));
        let k = outline.len() as u32;
        let idx: Vec<u32> = (0..k).flat_map(|i| [0, 1 + i, 1 + (i + 1) % k]).collect();
        m.insert_attribute(Mesh::ATTRIBUTE_POSITION, pos);
        m.insert_indices(Indices::U32(idx));
        commands.entity(e).insert((
            Mesh2d(meshes.add(m)),
            MeshMaterial2d(materials.add(Color::srgb(0.55, 0.58, 0.62))),
        ));
    }
}

fn emitter_visuals(
    mut commands: Commands,
    emitters: Query<Entity, Added<FluidEmitter>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    for e in &emitters {
        commands.entity(e).insert((
            Mesh2d(meshes.add(Rectangle::new(0.08, 0.08))),
            MeshMaterial2d(materials.add(Color::srgb(0.35, 0.35, 0.4))),
        ));
    }
}

fn draw_domain(mut gizmos: Gizmos, domains: Query<&FluidDomain>) {
    for d in &domains {
        if let Some(Container::Circle { centre, radius }) = d.flip_params().map(|p| p.container) {
            gizmos
                .circle_2d(
                    Isometry2d::from_translation(centre),
                    radius,
                    Color::srgba(1.0, 1.0, 1.0, 0.45),
                )
                .resolution(128);
            continue;
        }
        let c = (d.min + d.max) * 0.5;
        gizmos.rect_2d(
            Isometry2d::from_translation(c),
            d.max - d.min,
            Color::srgba(1.0, 1.0, 1.0, 0.25),
        );
    }
}

/// Moving the pointer with no button held pushes FLIP fluid along the motion
/// (the coursework's interaction; buttons drag walls).
fn push_flip(
    buttons: Res<ButtonInput<MouseButton>>,
    windows: Query<&Window>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    captured: Res<PointerCaptured>,
    time: Res<Time>,
    mut last: Local<Option<Vec2>>,
    mut pointer: ResMut<FlipPointer>,
) {
    let at = cursor_world(&windows, &cameras);
    let dt = time.delta_secs();
    if let (Some(p), Some(q)) = (at, *last)
        && dt > 0.0
        && !captured.0
        && buttons.get_pressed().next().is_none()
    {
        let v = (p - q) / dt;
        if v.length_squared() > 0.0 {
            pointer.push = Some((p, v));
        }
    }
    *last = at;
}

/// The pointer's position in world space, if it is over a window.
pub(crate) fn cursor_world(
    windows: &Query<&Window>,
    cameras: &Query<(&Camera, &GlobalTransform)>,
) -> Option<Vec2> {
    let cursor = windows.iter().find_map(|w| w.cursor_position())?;
    cameras
        .iter()
        .find_map(|(c, t)| c.viewport_to_world_2d(t, cursor).ok())
}

/// Drags walls with the left button; the wheel or [`WallDrag::turn_rate`]
/// rotate the held wall.
#[allow(clippy::too_many_arguments)]
pub(crate) fn drag_walls(
    buttons: Res<ButtonInput<MouseButton>>,
    mut wheel: MessageReader<MouseWheel>,
    windows: Query<&Window>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    mut walls: Query<(Entity, &FluidWall, &ColliderShape, &mut Transform)>,
    mut drag: ResMut<WallDrag>,
    captured: Res<PointerCaptured>,
    time: Res<Time>,
) {
    let scroll: f32 = wheel.read().map(|w| w.y).sum();
    let Some(world) = cursor_world(&windows, &cameras) else {
        return;
    };
    if buttons.just_pressed(MouseButton::Left) && !captured.0 {
        drag.active = walls
            .iter()
            .filter(|(_, w, ..)| w.draggable)
            .find(|(_, _, s, t)| s.0.contains_point(&pose_of(t), world))
            .map(|(e, _, _, t)| (e, t.translation.truncate() - world));
    }
    if !buttons.pressed(MouseButton::Left) {
        drag.active = None;
        return;
    }
    if let Some((e, offset)) = drag.active
        && let Ok((_, _, _, mut t)) = walls.get_mut(e)
    {
        t.translation = (world + offset).extend(t.translation.z);
        let turn = scroll * 5f32.to_radians() + drag.turn_rate * time.delta_secs();
        if turn != 0.0 {
            t.rotate_z(turn);
        }
    }
}
