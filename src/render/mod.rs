//! Rendering.
use bevy::prelude::*;
/// Rendering.
pub struct FluidRenderPlugin;
impl Plugin for FluidRenderPlugin { fn build(&self, _app: &mut App) {} }
