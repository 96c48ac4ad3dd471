//! Navier–Stokes channel flow around a draggable cylinder: a vortex street at
//! Re ≈ 150 (`assets/scenes/lbm_obstacle.ron`).
//!
//! Mouse: drag the cylinder (wheel/`Q`/`E` rotate); elsewhere the left button
//! paints solid nodes and the right button erases them. Keys: `V` field
//! (speed / vorticity / density / mask), `B` nearest/bilinear, `Space` pause,
//! `Enter` single step, `R` reset, `F1` profiler overlay.
//!
//! `-- --screenshot out.png --frames 180` saves a screenshot after N frames and exits (CI).

#[path = "common/app.rs"]
mod app;
#[path = "common/lbm.rs"]
mod lbm_common;

fn main() {
    lbm_common::run(
        "bevy_fluid: LBM obstacle",
        &["lbm_obstacle"],
        bevy_fluid::render::LbmField::Vorticity,
    );
}
