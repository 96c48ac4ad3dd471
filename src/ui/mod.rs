//! The egui profiling overlay (feature `egui`), toggled with `F1`.
//!
//! It shows the per-stage table (last / mean / max ms, share of the update,
//! "skipped" for stages the scene makes no-ops), a stacked history plot of
//! stage times, FPS and frame time, element counts, memory and accuracy
//! indicators, and controls for the clock, the scene, the solver and its key
//! parameters, and the emitters. Stage figures come from `DiagnosticsStore`;
//! while the pointer is over the window, wall drags are blocked.

use crate::FluidDomain;
use crate::components::FluidEmitter;
use crate::core::flip::{Advection, FlipPressure, Transfer, TransferKernel};
use crate::core::lbm::{Collision, LbmEdge, LbmModel};
use crate::core::sph::{PressureLinearSolver, PressureSolver};
use crate::diagnostics::flip as flip_paths;
use crate::diagnostics::lbm as lbm_paths;
use crate::diagnostics::{FluidProfile, HISTORY, sph as paths};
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

/// Overlay state.
#[derive(Resource, Debug, Clone)]
pub struct OverlayState {
    /// Shown or hidden (`F1`).
    pub visible: bool,
    history: VecDeque<Vec<f64>>,
    last_update: u64,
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
            .add_systems(Update, (toggle, record_history))
            .add_systems(EguiPrimaryContextPass, overlay);
    }
}

fn toggle(keys: Res<ButtonInput<KeyCode>>, mut state: ResMut<OverlayState>) {
    if keys.just_pressed(KeyCode::F1) {
        state.visible = !state.visible;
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
    fluid: Option<Res<SphFluid>>,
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
        .default_width(360.0)
        .default_pos(egui::pos2(right - 420.0, 10.0))
        .show(ctx, |ui| {
            let fps = store
                .get(&FrameTimeDiagnosticsPlugin::FPS)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            let ft = store
                .get(&FrameTimeDiagnosticsPlugin::FRAME_TIME)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            ui.label(format!(
                "{fps:.0} FPS, frame {ft:.2} ms, update {:.2} ms, {} substeps",
                profile.update_ms, profile.substeps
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
                        let d = store.get(&DiagnosticPath::new(s.path.clone()));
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
            let stages: Vec<(&str, bool)> = profile.stages.iter().map(|s| (s.name, s.ran)).collect();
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
                ui.label(format!(
                    "{} nodes   {:.1} MLUPS   memory {:.2} MB",
                    value(&lbm_paths::NODES),
                    value(&lbm_paths::MLUPS),
                    value(&lbm_paths::MEMORY) / 1e6
                ));
                ui.label(format!(
                    "mass drift {:+.4}%   max {} {:.3}   v_max {:.3} m/s",
                    value(&lbm_paths::MASS_DRIFT),
                    if profile.solver.contains("shallow") {
                        "Froude"
                    } else {
                        "Mach"
                    },
                    value(&lbm_paths::MAX_NUMBER),
                    value(&lbm_paths::MAX_SPEED)
                ));
                for (i, f) in l.solver.collider_forces().iter().enumerate() {
                    ui.label(format!(
                        "wall {i}: drag {:.4} N, lift {:.4} N",
                        f.x, f.y
                    ));
                }
                if let Some(err) = l.last_error.clone() {
                    ui.colored_label(egui::Color32::LIGHT_RED, err);
                }
            } else if let Some(f) = flip.as_ref() {
                ui.label(format!(
                    "particles {:.0}   fluid cells {:.0}   memory {:.2} MB",
                    value(&flip_paths::PARTICLES),
                    value(&flip_paths::FLUID_CELLS),
                    value(&flip_paths::MEMORY) / 1e6
                ));
                ui.label(format!(
                    "projection: {:.0} iterations, residual {:.1e}, divergence {:.1e}",
                    value(&flip_paths::PRESSURE_ITERATIONS),
                    value(&flip_paths::RESIDUAL),
                    value(&flip_paths::DIVERGENCE),
                ));
                ui.label(format!(
                    "volume drift {:+.2}%   CFL {:.2}   v_max {:.2} m/s   KE {:.3} J/m",
                    value(&flip_paths::VOLUME_DRIFT),
                    value(&flip_paths::MAX_CFL),
                    value(&flip_paths::MAX_SPEED),
                    value(&flip_paths::KINETIC_ENERGY),
                ));
                if let Some(err) = f.last_error.clone() {
                    ui.colored_label(egui::Color32::LIGHT_RED, err);
                }
            } else {
                ui.label(format!(
                    "particles {:.0}   neighbours {:.1}   memory {:.2} MB",
                    value(&paths::PARTICLES),
                    value(&paths::MEAN_NEIGHBOURS),
                    value(&paths::MEMORY) / 1e6
                ));
                ui.label(format!(
                    "density error mean {:.3}% max {:.2}%   CFL {:.2}   v_max {:.2} m/s   iterations {:.0}",
                    value(&paths::DENSITY_ERROR_MEAN),
                    value(&paths::DENSITY_ERROR_MAX),
                    value(&paths::MAX_CFL),
                    value(&paths::MAX_SPEED),
                    value(&paths::PRESSURE_ITERATIONS)
                ));
            }
            if let Some(err) = fluid.as_ref().and_then(|f| f.last_error.clone()) {
                ui.colored_label(egui::Color32::LIGHT_RED, err);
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
                egui::ComboBox::from_label("scene")
                    .selected_text(lib.active().map(|s| s.name.clone()).unwrap_or_default())
                    .show_ui(ui, |ui| {
                        for (i, s) in lib.scenes.iter().enumerate() {
                            ui.selectable_value(&mut current, i, s.name.clone());
                        }
                    });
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
                ui.add(egui::Slider::new(&mut view.brush, 0.005..=0.5).logarithmic(true).text("brush (m)"));
            } else {
                ui.horizontal(|ui| {
                    ui.label("colour");
                    ui.radio_value(&mut *coloring, ParticleColoring::Speed, "speed");
                    ui.radio_value(&mut *coloring, ParticleColoring::Density, "density");
                    ui.radio_value(&mut *coloring, ParticleColoring::Water, "water");
                });
            }
            for mut d in &mut domains {
                let Some(p0) = d.lbm_params().copied() else {
                    continue;
                };
                let mut p = p0;
                ui.horizontal(|ui| {
                    // Switching the model rebuilds the lattice at rest-like
                    // defaults: density 1 (NS) or 0.1 m of water (SWE).
                    ui.label("model");
                    let swe = matches!(p.model, LbmModel::ShallowWater(_));
                    let value = |v: f32| {
                        move |e: LbmEdge| match e {
                            LbmEdge::Pressure { .. } => LbmEdge::Pressure { value: v },
                            LbmEdge::Velocity { speed, profile, value: Some(_) } => {
                                LbmEdge::Velocity { speed, profile, value: Some(v) }
                            }
                            other => other,
                        }
                    };
                    if ui.radio(!swe, "Navier–Stokes").clicked() && swe {
                        p.model = LbmModel::NavierStokes;
                        p.initial_value = 1.0;
                        p.edges = p.edges.map(value(1.0));
                    }
                    if ui.radio(swe, "shallow water").clicked() && !swe {
                        p.model = LbmModel::ShallowWater(Default::default());
                        p.initial_value = 0.1;
                        p.edges = p.edges.map(value(0.1));
                    }
                });
                ui.horizontal(|ui| {
                    ui.label("collision");
                    let trt = matches!(p.collision, Collision::Trt { .. });
                    if ui.radio(!trt, "BGK").clicked() {
                        p.collision = Collision::Bgk;
                    }
                    if ui.radio(trt, "TRT (Λ = 3/16)").clicked() && !trt {
                        p.collision = Collision::TRT;
                    }
                });
                ui.add(egui::Slider::new(&mut p.tau, 0.5001..=2.0).logarithmic(true).text("τ"));
                ui.label(format!("ν = {:.3e} m²/s", p.viscosity()));
                ui.add(egui::Slider::new(&mut p.smagorinsky, 0.0..=0.5).text("Smagorinsky C_s"));
                let h0 = p.initial_value;
                if let LbmModel::ShallowWater(sw) = &mut p.model {
                    // 0 = the lattice everywhere; see `ShallowWater::front_depth`.
                    ui.add(
                        egui::Slider::new(&mut sw.front_depth, 0.0..=0.5 * h0)
                            .text("wet/dry front depth (m)"),
                    );
                }
                let e = p.lattice_speed();
                if let LbmEdge::Velocity { speed, .. } = &mut p.edges[0] {
                    ui.add(egui::Slider::new(speed, 0.0..=0.3 * e).text("inlet speed (m/s)"));
                }
                if p != p0
                    && let Some(dst) = d.lbm_params_mut()
                {
                    *dst = p;
                }
            }
            for mut d in &mut domains {
                let Some(p0) = d.flip_params().copied() else {
                    continue;
                };
                let mut p = p0;
                ui.horizontal(|ui| {
                    ui.label("projection");
                    ui.radio_value(&mut p.pressure, FlipPressure::Jacobi, "Jacobi");
                    ui.radio_value(&mut p.pressure, FlipPressure::Sor, "SOR");
                    ui.radio_value(&mut p.pressure, FlipPressure::Pcg, "PCG (MIC(0))");
                });
                match p.pressure {
                    FlipPressure::Jacobi => {
                        ui.add(
                            egui::Slider::new(&mut p.jacobi_iterations, 1..=500)
                                .logarithmic(true)
                                .text("Jacobi sweeps"),
                        );
                    }
                    FlipPressure::Sor => {
                        ui.add(
                            egui::Slider::new(&mut p.sor_iterations, 1..=500)
                                .logarithmic(true)
                                .text("SOR sweeps"),
                        );
                        ui.add(egui::Slider::new(&mut p.sor_omega, 0.5..=1.99).text("ω"));
                    }
                    FlipPressure::Pcg => {
                        ui.add(
                            egui::Slider::new(&mut p.tolerance, 1e-8..=1e-1)
                                .logarithmic(true)
                                .text("tolerance"),
                        );
                        ui.add(
                            egui::Slider::new(&mut p.max_iterations, 1..=2000)
                                .logarithmic(true)
                                .text("max iterations"),
                        );
                    }
                }
                ui.horizontal(|ui| {
                    ui.label("transfer");
                    ui.radio_value(&mut p.transfer, Transfer::PicFlip, "PIC/FLIP");
                    ui.radio_value(&mut p.transfer, Transfer::Apic, "APIC");
                    ui.label("kernel");
                    ui.radio_value(&mut p.kernel, TransferKernel::Linear, "linear");
                    ui.radio_value(&mut p.kernel, TransferKernel::Quadratic, "quadratic");
                });
                if p.transfer == Transfer::PicFlip {
                    ui.add(egui::Slider::new(&mut p.flipness, 0.0..=1.0).text("flipness"));
                }
                ui.horizontal(|ui| {
                    ui.label("advection");
                    ui.radio_value(&mut p.advection, Advection::Euler, "Euler");
                    ui.radio_value(&mut p.advection, Advection::Rk2, "RK2");
                    ui.radio_value(&mut p.advection, Advection::Rk3, "RK3");
                });
                ui.add(
                    egui::Slider::new(&mut p.viscosity, 0.0..=0.1)
                        .logarithmic(true)
                        .text("viscosity ν (m²/s)"),
                );
                ui.horizontal(|ui| {
                    ui.checkbox(&mut p.density_correction, "volume correction");
                    ui.checkbox(&mut p.reseed, "reseed");
                });
                ui.add(egui::Slider::new(&mut p.max_substeps, 1..=64).text("max substeps"));
                if p != p0
                    && let Some(dst) = d.flip_params_mut()
                {
                    *dst = p;
                }
            }
            for mut d in &mut domains {
                let Some(p0) = d.sph_params().copied() else {
                    continue;
                };
                let mut p = p0;
                ui.horizontal(|ui| {
                    ui.label("solver");
                    ui.radio_value(&mut p.solver, PressureSolver::Clavet, "Clavet");
                    ui.radio_value(
                        &mut p.solver,
                        PressureSolver::Incompressible,
                        "incompressible",
                    );
                });
                let s = p.particle_spacing;
                ui.add(
                    egui::Slider::new(&mut p.smoothing_radius, (1.5 * s)..=(3.5 * s)).text("h (m)"),
                );
                match p.solver {
                    PressureSolver::Clavet => {
                        ui.add(
                            egui::Slider::new(&mut p.clavet.stiffness, 10.0..=2000.0)
                                .logarithmic(true)
                                .text("stiffness k"),
                        );
                        ui.add(
                            egui::Slider::new(&mut p.clavet.near_stiffness, 0.0..=2000.0)
                                .text("near stiffness"),
                        );
                        ui.add(
                            egui::Slider::new(&mut p.clavet.linear_viscosity, 0.0..=20.0)
                                .text("viscosity σ (1/s)"),
                        );
                    }
                    PressureSolver::Incompressible => {
                        let ls = &mut p.incompressible.linear_solver;
                        ui.horizontal(|ui| {
                            ui.radio_value(ls, PressureLinearSolver::Jacobi, "Jacobi");
                            ui.radio_value(ls, PressureLinearSolver::Gmres, "GMRES");
                        });
                        if *ls == PressureLinearSolver::Gmres {
                            ui.add(
                                egui::Slider::new(&mut p.incompressible.residual, 1e-4..=0.1)
                                    .logarithmic(true)
                                    .text("relative residual"),
                            );
                            ui.add(
                                egui::Slider::new(&mut p.incompressible.step_error, 1e-3..=0.1)
                                    .logarithmic(true)
                                    .text("max step compression"),
                            );
                        }
                        ui.add(
                            egui::Slider::new(&mut p.incompressible.tolerance, 1e-4..=1e-1)
                                .logarithmic(true)
                                .text("tolerance"),
                        );
                        ui.add(
                            egui::Slider::new(&mut p.incompressible.max_iterations, 2..=500)
                                .text("max iterations"),
                        );
                        ui.add(
                            egui::Slider::new(&mut p.incompressible.viscosity, 0.0..=0.05)
                                .text("viscosity ν (m²/s)"),
                        );
                    }
                }
                ui.add(
                    egui::Slider::new(&mut p.max_substeps, p.min_substeps..=256)
                        .text("max substeps"),
                );
                if p != p0
                    && let Some(dst) = d.sph_params_mut()
                {
                    *dst = p;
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
