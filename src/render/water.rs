//! The "water" particle look ([`ParticleColoring::Water`](super::ParticleColoring)):
//! particles are drawn as soft blobs by a second camera into an offscreen
//! texture the size of the window; a quad covering the main camera's view
//! thresholds the accumulated coverage (a metaball surface, not blobs),
//! fills it with the water colour and draws a foam band along the surface.

use super::{ParticleColoring, ParticleMesh};
use bevy::asset::{RenderAssetUsages, embedded_asset};
use bevy::camera::RenderTarget;
use bevy::camera::visibility::RenderLayers;
use bevy::prelude::*;
use bevy::render::render_resource::{
    AsBindGroup, Extent3d, TextureDimension, TextureFormat, TextureUsages,
};
use bevy::shader::ShaderRef;
use bevy::sprite_render::{AlphaMode2d, Material2d, Material2dPlugin};

/// Layer the blobs are drawn on (seen only by the offscreen camera).
const BLOB_LAYER: usize = 7;

/// The threshold material.
#[derive(Asset, TypePath, AsBindGroup, Debug, Clone)]
pub struct WaterMaterial {
    /// Water colour.
    #[uniform(0)]
    pub body: LinearRgba,
    /// Foam colour (at the surface).
    #[uniform(0)]
    pub foam: LinearRgba,
    /// x: coverage threshold, y: foam band width, z: edge softness.
    #[uniform(0)]
    pub params: Vec4,
    /// Offscreen blob coverage.
    #[texture(1)]
    #[sampler(2)]
    pub coverage: Handle<Image>,
}

impl Material2d for WaterMaterial {
    fn fragment_shader() -> ShaderRef {
        "embedded://bevy_fluid/render/water.wgsl".into()
    }

    fn alpha_mode(&self) -> AlphaMode2d {
        AlphaMode2d::Blend
    }
}

#[derive(Component)]
struct WaterCamera;

#[derive(Component)]
struct WaterQuad;

#[derive(Resource)]
struct WaterTarget {
    image: Handle<Image>,
    size: UVec2,
}

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "water.wgsl");
    app.add_plugins(Material2dPlugin::<WaterMaterial>::default())
        .add_systems(Startup, setup)
        .add_systems(PostUpdate, sync.before(bevy::camera::CameraUpdateSystems));
}

fn target_image(size: UVec2) -> Image {
    let mut img = Image::new_fill(
        Extent3d {
            width: size.x.max(1),
            height: size.y.max(1),
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        &[0, 0, 0, 0],
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::default(),
    );
    img.texture_descriptor.usage =
        TextureUsages::TEXTURE_BINDING | TextureUsages::COPY_DST | TextureUsages::RENDER_ATTACHMENT;
    img
}

fn setup(
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<WaterMaterial>>,
) {
    let size = UVec2::new(1280, 720);
    let image = images.add(target_image(size));
    commands.spawn((
        WaterQuad,
        Mesh2d(meshes.add(Rectangle::new(1.0, 1.0))),
        MeshMaterial2d(materials.add(WaterMaterial {
            body: LinearRgba::new(0.02, 0.25, 0.75, 0.92),
            foam: LinearRgba::new(0.75, 0.9, 1.0, 1.0),
            params: Vec4::new(0.45, 0.3, 0.04, 0.0),
            coverage: image.clone(),
        })),
        Transform::from_xyz(0.0, 0.0, 1.5),
        Visibility::Hidden,
    ));
    commands.insert_resource(WaterTarget { image, size });
}

/// Follows the main camera, resizes the target with the window, and moves the
/// particle mesh between the screen and the blob layer.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn sync(
    coloring: Res<ParticleColoring>,
    windows: Query<&Window>,
    mut target: ResMut<WaterTarget>,
    mut images: ResMut<Assets<Image>>,
    main: Query<
        (&Transform, &Projection),
        (With<Camera2d>, Without<WaterCamera>, Without<WaterQuad>),
    >,
    mut water_cam: Query<
        (&mut Camera, &mut Transform, &mut Projection),
        (With<WaterCamera>, Without<WaterQuad>),
    >,
    mut quad: Query<(&mut Transform, &mut Visibility), (With<WaterQuad>, Without<Camera2d>)>,
    mut commands: Commands,
    particles: Query<(Entity, Option<&RenderLayers>), With<ParticleMesh>>,
) {
    let water = *coloring == ParticleColoring::Water;
    let Some((mt, mp)) = main.iter().next() else {
        return;
    };
    for (e, layers) in &particles {
        let want = if water {
            RenderLayers::layer(BLOB_LAYER)
        } else {
            RenderLayers::layer(0)
        };
        if layers != Some(&want) {
            commands.entity(e).insert(want);
        }
    }
    if water && water_cam.is_empty() {
        // Spawned on first use, after the game's camera: bevy_egui gives its
        // primary context to the first camera it sees, and the overlay must
        // not be drawn into the offscreen coverage texture.
        commands.spawn((
            WaterCamera,
            Camera2d,
            Camera {
                order: -1,
                clear_color: ClearColorConfig::Custom(Color::NONE),
                ..default()
            },
            RenderTarget::Image(target.image.clone().into()),
            RenderLayers::layer(BLOB_LAYER),
            *mt,
            mp.clone(),
        ));
    }
    for (mut cam, mut t, mut p) in &mut water_cam {
        cam.is_active = water;
        *t = *mt;
        *p = mp.clone();
    }
    for (mut t, mut v) in &mut quad {
        *v = if water {
            Visibility::Visible
        } else {
            Visibility::Hidden
        };
        if let Projection::Orthographic(o) = mp {
            let area = o.area;
            t.translation = (mt.translation.truncate() + area.center()).extend(1.5);
            t.scale = area.size().extend(1.0);
        }
    }
    if !water {
        return;
    }
    if let Some(w) = windows.iter().next() {
        let size = UVec2::new(w.physical_width(), w.physical_height());
        if size != target.size && size.x > 0 && size.y > 0 {
            if let Some(mut img) = images.get_mut(&target.image) {
                img.resize(Extent3d {
                    width: size.x,
                    height: size.y,
                    depth_or_array_layers: 1,
                });
            }
            target.size = size;
        }
    }
}
