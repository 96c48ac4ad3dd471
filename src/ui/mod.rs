//! The egui profiling overlay (feature `egui`), shown while
//! [`OverlayState::visible`]. One panel per solver (`sph.rs`, `flip.rs`,
//! `lbm.rs`) shows its figures and parameters.
//!
//! It shows the per-stage table (last / mean / max ms, share of the update,
//! "skipped" for stages the scene makes no-ops), a stacked history plot of
//! stage times, FPS and frame time, element counts, memory and accuracy
//! indicators, and controls for the clock, the scene, the solver and its key
//! parameters, and the emitters. Stage figures come from `DiagnosticsStore`;
//! while the pointer is over the window, wall drags are blocked.

mod flip;
mod lbm;
mod sph;

use crate::FluidDomain;
use crate::components::{FluidEmitter, SolverKind};
use crate::diagnostics::{FluidProfile, HISTORY};
use crate::flip::FlipFluid;
use crate::lbm::LbmFluid;
use crate::render::{LbmField, LbmView, ParticleColoring, PointerCaptured};
use crate::scene::SceneLibrary;
use crate::schedule::FluidClock;
use crate::sph::SphFluid;
use bevy::diagnostic::{DiagnosticPath, DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use egui_plot::{Legend, Line, Plot, PlotPoints};
use std::collections::VecDeque;

/// Width (logical px) the overlay's panel takes at the window's right edge
/// when it opens: a camera can leave that part free ([`OverlayState::covered_width`]).
pub const PANEL_WIDTH: f32 = 440.0;

/// Overlay state.
#[derive(Resource, Debug, Clone)]
pub struct OverlayState {
    /// Shown or hidden (the examples bind `F1` to it).
    pub visible: bool,
    history: VecDeque<Vec<f64>>,
    last_update: u64,
}

impl OverlayState {
    /// Logical pixels the overlay covers at the window's right edge (0 when hidden).
    pub fn covered_width(&self) -> f32 {
        if self.visible { PANEL_WIDTH } else { 0.0 }
    }
}

impl Default for OverlayState {
    fn default() -> Self {
        Self {
            visible: true,
            history: VecDeque::new(),
            last_update: 0,
        }
    }
}

/// The egui profiler and control panel.
pub struct FluidOverlayPlugin;

impl Plugin for FluidOverlayPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        if !app.is_plugin_added::<FrameTimeDiagnosticsPlugin>() {
            app.add_plugins(FrameTimeDiagnosticsPlugin::default());
        }
        app.init_resource::<OverlayState>()
            .add_systems(Update, record_history)
            .add_systems(EguiPrimaryContextPass, overlay);
    }
}

fn record_history(
    profile: Res<FluidProfile>,
    clock: Res<FluidClock>,
    mut state: ResMut<OverlayState>,
) {
    if clock.updates != state.last_update && !profile.stages.is_empty() {
        state.last_update = clock.updates;
        state
            .history
            .push_back(profile.stages.iter().map(|s| s.ms).collect());
        while state.history.len() > HISTORY {
            state.history.pop_front();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn overlay(
    mut contexts: EguiContexts,
    state: Res<OverlayState>,
    store: Res<DiagnosticsStore>,
    profile: Res<FluidProfile>,
    fixed: Res<Time<Fixed>>,
    sph: Option<Res<SphFluid>>,
    lbm: Option<Res<LbmFluid>>,
    flip: Option<Res<FlipFluid>>,
    mut view: ResMut<LbmView>,
    mut clock: ResMut<FluidClock>,
    mut library: Option<ResMut<SceneLibrary>>,
    mut domains: Query<&mut FluidDomain>,
    mut emitters: Query<&mut FluidEmitter>,
    mut coloring: ResMut<ParticleColoring>,
    mut captured: ResMut<PointerCaptured>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    if !state.visible {
        captured.0 = false;
        return Ok(());
    }
    let value =
        |p: &bevy::diagnostic::DiagnosticPath| store.get(p).and_then(|d| d.value()).unwrap_or(0.0);
    // Top right by default, so the scene's left side (where the coursework
    // scenes put their taps and obstacles) stays visible.
    let right = ctx.content_rect().right();
    egui::Window::new("Fluid profiler")
        .default_width(PANEL_WIDTH - 80.0)
        .default_pos(egui::pos2(right - PANEL_WIDTH + 20.0, 10.0))
        .show(ctx, |ui| {
            let fps = store
                .get(&FrameTimeDiagnosticsPlugin::FPS)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            let ft = store
                .get(&FrameTimeDiagnosticsPlugin::FRAME_TIME)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            // Per update (one fixed step of simulated time, all its substeps):
            // what the frame rate feels.
            let (u, n) = (profile.update_ms, profile.substeps.max(1));
            let rtf = fixed.timestep().as_secs_f64() * 1e3 / u.max(1e-9);
            ui.label(format!(
                "{fps:.0} FPS, frame {ft:.2} ms | update {u:.2} ms: {} substeps × {:.2} ms, real time ×{rtf:.2}",
                profile.substeps,
                u / n as f64
            ));
            // Per-stage table.
            let total: f64 = profile.stages.iter().map(|s| s.ms).sum::<f64>().max(1e-9);
            egui::Grid::new("stages").striped(true).show(ui, |ui| {
                for h in ["stage", "last", "mean", "max", "share"] {
                    ui.strong(h);
                }
                ui.end_row();
                for s in &profile.stages {
                    ui.label(s.name);
                    if s.ran {
                        let d = store.get(&DiagnosticPath::new(s.path));
                        let mean = d.and_then(|d| d.average()).unwrap_or(0.0);
                        let max = d
                            .map(|d| d.values().cloned().fold(0.0, f64::max))
                            .unwrap_or(0.0);
                        ui.label(format!("{:.3}", s.ms));
                        ui.label(format!("{mean:.3}"));
                        ui.label(format!("{max:.3}"));
                        ui.label(format!("{:.0}%", 100.0 * s.ms / total));
                    } else {
                        ui.weak("skipped");
                    }
                    ui.end_row();
                }
            });
            // Stacked history of stage times (stages skipped in the last
            // step are left out of the legend, which must fit the plot).
            let stages: Vec<(&str, bool)> =
                profile.stages.iter().map(|s| (s.name, s.ran)).collect();
            Plot::new("stage_history")
                .height(170.0)
                .legend(
                    Legend::default()
                        .text_style(egui::TextStyle::Small)
                        .follow_insertion_order(true)
                        .background_alpha(0.6),
                )
                .show(ui, |plot| {
                    let mut base = vec![0.0; state.history.len()];
                    for (k, &(name, ran)) in stages.iter().enumerate() {
                        let pts: Vec<[f64; 2]> = state
                            .history
                            .iter()
                            .enumerate()
                            .map(|(i, row)| {
                                base[i] += row.get(k).copied().unwrap_or(0.0);
                                [i as f64, base[i]]
                            })
                            .collect();
                        if ran {
                            plot.line(Line::new(name, PlotPoints::from(pts)).fill(0.0));
                        }
                    }
                });
            ui.separator();
            if let Some(l) = lbm.as_ref() {
                lbm::stats(ui, &value, l, profile.solver);
            } else if let Some(f) = flip.as_ref() {
                flip::stats(ui, &value, f);
            } else if let Some(f) = sph.as_ref() {
                sph::stats(ui, &value, f);
            }
            let last_error = (lbm.as_ref().and_then(|f| f.last_error.as_ref()))
                .or_else(|| flip.as_ref().and_then(|f| f.last_error.as_ref()))
                .or_else(|| sph.as_ref().and_then(|f| f.last_error.as_ref()));
            if let Some(err) = last_error {
                ui.colored_label(egui::Color32::LIGHT_RED, err.to_string());
            }
            ui.separator();
            // Controls.
            ui.horizontal(|ui| {
                if ui
                    .button(if clock.paused { "Run" } else { "Pause" })
                    .clicked()
                {
                    clock.paused = !clock.paused;
                }
                if ui.button("Step").clicked() {
                    clock.paused = true;
                    clock.step_once();
                }
                if let Some(lib) = library.as_mut()
                    && ui.button("Reset").clicked()
                {
                    lib.reload = true;
                }
                ui.add(egui::Slider::new(&mut clock.speed, 0.1..=2.0).text("speed"));
            });
            if let Some(lib) = library.as_mut() {
                let mut current = lib.current;
                if lib.scenes.len() <= 4 {
                    // A few scenes: one tab each.
                    ui.horizontal_wrapped(|ui| {
                        for (i, s) in lib.scenes.iter().enumerate() {
                            ui.selectable_value(&mut current, i, format!("{} {}", i + 1, s.name));
                        }
                    });
                } else {
                    egui::ComboBox::from_label("scene")
                        .selected_text(lib.active().map(|s| s.name.clone()).unwrap_or_default())
                        .show_ui(ui, |ui| {
                            for (i, s) in lib.scenes.iter().enumerate() {
                                ui.selectable_value(&mut current, i, s.name.clone());
                            }
                        });
                }
                if current != lib.current {
                    lib.select(current);
                }
            }
            if lbm.is_some() {
                ui.horizontal(|ui| {
                    ui.label("view");
                    ui.radio_value(&mut view.field, LbmField::Speed, "speed");
                    ui.radio_value(&mut view.field, LbmField::Vorticity, "vorticity");
                    ui.radio_value(&mut view.field, LbmField::Density, "density/depth");
                    ui.radio_value(&mut view.field, LbmField::Mask, "mask");
                    ui.checkbox(&mut view.bilinear, "bilinear");
                });
                ui.add(
                    egui::Slider::new(&mut view.brush, 0.005..=0.5)
                        .logarithmic(true)
                        .text("brush (m)"),
                );
            } else {
                ui.horizontal(|ui| {
                    ui.label("colour");
                    ui.radio_value(&mut *coloring, ParticleColoring::Speed, "speed");
                    ui.radio_value(&mut *coloring, ParticleColoring::Density, "density");
                    ui.radio_value(&mut *coloring, ParticleColoring::Water, "water");
                });
            }
            for mut d in &mut domains {
                let mut solver = d.solver.clone();
                match &mut solver {
                    SolverKind::Sph(p) => sph::controls(ui, p),
                    SolverKind::Flip(p) => flip::controls(ui, p),
                    SolverKind::Lbm(p) => lbm::controls(ui, p),
                }
                // Only a real edit marks the domain changed (a rebuild or re-validation).
                if solver != d.solver {
                    d.solver = solver;
                }
            }
            for (i, mut e) in emitters.iter_mut().enumerate() {
                let (mut rate, mut cap) = (e.rate, e.max_particles.unwrap_or(0));
                ui.horizontal(|ui| {
                    ui.add(
                        egui::Slider::new(&mut rate, 0.0..=2000.0)
                            .text(format!("emitter {i} rate/s")),
                    );
                    ui.add(egui::DragValue::new(&mut cap).prefix("cap "));
                });
                if rate != e.rate {
                    e.rate = rate;
                }
                let cap = (cap > 0).then_some(cap);
                if cap != e.max_particles {
                    e.max_particles = cap;
                }
            }
        });
    captured.0 = ctx.egui_wants_pointer_input() || ctx.is_pointer_over_egui();
    Ok(())
}
