//! The coursework's shallow-water lattice (65 × 193, Δx 0.05 m, Δt 0.016 s,
//! τ 0.51, C_s 0.18, Manning 0.025, bed slope (−0.005, 0), h₀ 0.1 m, Zou–He
//! inlet and outlet, side rails; `assets/scenes/lbm_swe_default.ron`).
//!
//! Mouse: drag the round obstacle; elsewhere the left button paints solid
//! nodes and the right button erases them. Keys: `V` field (speed /
//! vorticity / depth / mask), `B` nearest/bilinear, `Space` pause, `Enter`
//! single step, `R` reset, `F1` profiler overlay.
//!
//! `-- --screenshot out.png --frames 180` saves a screenshot after N frames and exits (CI).

#[path = "common/app.rs"]
mod app;
#[path = "common/lbm.rs"]
mod lbm_common;

fn main() {
    lbm_common::run(
        "bevy_fluid: LBM shallow water",
        &["lbm_swe_default"],
        bevy_fluid::render::LbmField::Speed,
    );
}
