//! The lattice's field view: one texture, one texel per node, on a sprite
//! covering the domain; and painting solid clusters with the pointer (left
//! button paints, right erases) when no wall is being dragged.

use super::{PointerCaptured, WallDrag};
use crate::lbm::LbmFluid;
use bevy::asset::RenderAssetUsages;
use bevy::image::ImageSampler;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

/// Which field the lattice texture shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
pub enum LbmField {
    /// Speed, dark blue (still) to white (fastest).
    #[default]
    Speed,
    /// Vorticity, blue (clockwise) – white – red (anticlockwise).
    Vorticity,
    /// Density (NS) or depth (shallow water) around the reference value.
    Density,
    /// The solid mask only.
    Mask,
}

/// The LBM view settings.
#[derive(Resource, Debug, Clone, Copy, Reflect)]
#[reflect(Resource)]
pub struct LbmView {
    /// Field shown.
    pub field: LbmField,
    /// Bilinear (true) or nearest (false) texture filtering.
    pub bilinear: bool,
    /// Top of the colour scale (m/s, 1/s, or relative deviation); `None`
    /// follows the field's current maximum.
    pub scale: Option<f32>,
    /// Radius of the painting brush (m).
    pub brush: f32,
}

impl Default for LbmView {
    fn default() -> Self {
        Self {
            field: LbmField::Speed,
            bilinear: true,
            scale: None,
            brush: 0.05,
        }
    }
}

#[derive(Component)]
struct LbmSprite {
    size: (usize, usize),
    bilinear: bool,
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<LbmView>()
        .register_type::<LbmView>()
        .add_systems(Update, paint_lbm.after(super::drag_walls))
        .add_systems(PostUpdate, update_lbm_texture);
}

fn ramp(t: f32, stops: &[[f32; 3]]) -> [f32; 3] {
    super::ramp(t, stops)
}

fn update_lbm_texture(
    mut commands: Commands,
    fluid: Option<Res<LbmFluid>>,
    view: Res<LbmView>,
    mut images: ResMut<Assets<Image>>,
    mut sprites: Query<(Entity, &mut LbmSprite, &mut Sprite, &mut Transform)>,
    mut samples: Local<Vec<f32>>,
) {
    let Some(fluid) = fluid else {
        for (e, ..) in &sprites {
            commands.entity(e).despawn();
        }
        return;
    };
    let s = &fluid.solver;
    let (w, h) = s.size();
    let (lo, hi) = s.bounds();
    let centre = ((lo + hi) * 0.5).extend(-1.0);
    let sampler = if view.bilinear {
        ImageSampler::linear()
    } else {
        ImageSampler::nearest()
    };
    let existing = sprites.iter_mut().next();
    let handle = match existing {
        Some((_, mut tag, mut sprite, mut t)) if tag.size == (w, h) => {
            t.translation = centre;
            sprite.custom_size = Some(hi - lo);
            if tag.bilinear != view.bilinear {
                tag.bilinear = view.bilinear;
                if let Some(mut img) = images.get_mut(&sprite.image) {
                    img.sampler = sampler.clone();
                }
            }
            sprite.image.clone()
        }
        other => {
            if let Some((e, ..)) = other {
                commands.entity(e).despawn();
            }
            let mut img = Image::new_fill(
                Extent3d {
                    width: w as u32,
                    height: h as u32,
                    depth_or_array_layers: 1,
                },
                TextureDimension::D2,
                &[0, 0, 0, 255],
                TextureFormat::Rgba8UnormSrgb,
                RenderAssetUsages::default(),
            );
            img.sampler = sampler;
            let handle = images.add(img);
            commands.spawn((
                LbmSprite {
                    size: (w, h),
                    bilinear: view.bilinear,
                },
                Sprite {
                    image: handle.clone(),
                    custom_size: Some(hi - lo),
                    ..default()
                },
                Transform::from_translation(centre),
            ));
            handle
        }
    };
    let Some(mut img) = images.get_mut(&handle) else {
        return;
    };
    let Some(data) = img.data.as_mut() else {
        return;
    };
    let r0 = s.params().initial_value;
    let value = |x: usize, y: usize| -> f32 {
        let (r, u, _) = s.node(x, y);
        match view.field {
            LbmField::Speed => u.length(),
            LbmField::Vorticity => s.vorticity(x, y),
            LbmField::Density => (r - r0) / r0,
            LbmField::Mask => 0.0,
        }
    };
    // Auto scale: the 99th percentile of |value| over fluid nodes (the max
    // sits in one corner or wall node and would wash the field out).
    let scale = view.scale.unwrap_or_else(|| {
        // Reused between frames: no allocation per frame.
        let v = &mut *samples;
        v.clear();
        for y in (0..h).step_by(2) {
            for x in (0..w).step_by(2) {
                if !s.node(x, y).2 {
                    v.push(value(x, y).abs());
                }
            }
        }
        if v.is_empty() {
            return 1.0;
        }
        let k = (v.len() * 99 / 100).min(v.len() - 1);
        v.select_nth_unstable_by(k, f32::total_cmp).1.max(1e-9)
    });
    const SPEED: [[f32; 3]; 4] = [
        [0.03, 0.05, 0.20],
        [0.05, 0.35, 0.75],
        [0.45, 0.80, 0.95],
        [1.0, 1.0, 1.0],
    ];
    const DIVERGING: [[f32; 3]; 3] = [[0.15, 0.35, 0.9], [0.97, 0.97, 0.97], [0.9, 0.2, 0.15]];
    for y in 0..h {
        // Texture rows run top-down, lattice rows bottom-up.
        let row = (h - 1 - y) * w;
        for x in 0..w {
            let (_, _, solid) = s.node(x, y);
            let c = if solid {
                [0.35, 0.33, 0.30]
            } else {
                match view.field {
                    LbmField::Speed => ramp(value(x, y) / scale, &SPEED),
                    LbmField::Vorticity | LbmField::Density => {
                        ramp(0.5 + 0.5 * value(x, y) / scale, &DIVERGING)
                    }
                    LbmField::Mask => [0.08, 0.08, 0.11],
                }
            };
            let i = 4 * (row + x);
            for k in 0..3 {
                // Linear → sRGB-ish for the Srgb texture.
                data[i + k] = (c[k].clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0) as u8;
            }
            data[i + 3] = 255;
        }
    }
}

/// Left button paints solid nodes, right button erases them (not while a
/// wall is dragged or the pointer is over a UI).
fn paint_lbm(
    buttons: Res<ButtonInput<MouseButton>>,
    windows: Query<&Window>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    fluid: Option<ResMut<LbmFluid>>,
    drag: Res<WallDrag>,
    captured: Res<PointerCaptured>,
    view: Res<LbmView>,
) {
    let Some(mut fluid) = fluid else {
        return;
    };
    if captured.0 || drag.active.is_some() {
        return;
    }
    let paint = buttons.pressed(MouseButton::Left);
    let erase = buttons.pressed(MouseButton::Right);
    if !paint && !erase {
        return;
    }
    let Some(world) = super::cursor_world(&windows, &cameras) else {
        return;
    };
    fluid.paint(world, view.brush, paint);
}
