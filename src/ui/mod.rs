//! Overlay.
use bevy::prelude::*;
/// Overlay.
pub struct FluidOverlayPlugin;
impl Plugin for FluidOverlayPlugin { fn build(&self, _app: &mut App) {} }
