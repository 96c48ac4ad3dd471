//! The overlay's lattice Boltzmann panel: its figures and its parameters.

use crate::core::lbm::{Collision, LbmEdge, LbmModel, LbmParams};
use crate::diagnostics::lbm as paths;
use crate::lbm::LbmFluid;
use bevy::diagnostic::DiagnosticPath;
use bevy_egui::egui;

/// The figures of the last update.
pub(super) fn stats(
    ui: &mut egui::Ui,
    value: &impl Fn(&DiagnosticPath) -> f64,
    l: &LbmFluid,
    solver: &str,
) {
    ui.label(format!(
        "{} nodes   {:.1} MLUPS   memory {:.2} MB",
        value(&paths::NODES),
        value(&paths::MLUPS),
        value(&paths::MEMORY) / 1e6
    ));
    let p = l.solver.params();
    let open = p.edges[..2]
        .iter()
        .any(|e| !matches!(e, LbmEdge::Wall { .. } | LbmEdge::Periodic));
    if open {
        // On an open channel the mass changes by what flows in and out.
        ui.label(format!(
            "mass {:+.3}% = net inflow {:+.3}% + unaccounted {:+.4}%",
            value(&paths::MASS_DRIFT),
            value(&paths::NET_INFLOW),
            value(&paths::MASS_UNACCOUNTED),
        ));
    }
    ui.label(format!(
        "{}max {} {:.3}   v_max {:.3} m/s",
        if open {
            String::new()
        } else {
            format!("mass drift {:+.4}%   ", value(&paths::MASS_DRIFT))
        },
        if solver.contains("shallow") {
            "Froude"
        } else {
            "Mach"
        },
        value(&paths::MAX_NUMBER),
        value(&paths::MAX_SPEED)
    ));
    for (i, f) in l.solver.collider_forces().iter().enumerate() {
        ui.label(format!("wall {i}: drag {:.4} N, lift {:.4} N", f.x, f.y));
    }
}

/// The parameters a user may change live.
pub(super) fn controls(ui: &mut egui::Ui, p: &mut LbmParams) {
    ui.horizontal(|ui| {
        // Switching the model rebuilds the lattice at rest-like
        // defaults: density 1 (NS) or 0.1 m of water (SWE).
        ui.label("model");
        let swe = matches!(p.model, LbmModel::ShallowWater(_));
        let value = |v: f32| {
            move |e: LbmEdge| match e {
                LbmEdge::Pressure { .. } => LbmEdge::Pressure { value: v },
                LbmEdge::Velocity {
                    speed,
                    profile,
                    value: Some(_),
                } => LbmEdge::Velocity {
                    speed,
                    profile,
                    value: Some(v),
                },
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
    ui.add(
        egui::Slider::new(&mut p.tau, 0.5001..=2.0)
            .logarithmic(true)
            .text("τ"),
    );
    ui.label(format!("ν = {:.3e} m²/s", p.viscosity()));
    ui.add(egui::Slider::new(&mut p.smagorinsky, 0.0..=0.5).text("Smagorinsky C_s"));
    let h0 = p.initial_value;
    if let LbmModel::ShallowWater(sw) = &mut p.model {
        // 0 = the lattice everywhere; see `ShallowWater::front_depth`.
        ui.add(
            egui::Slider::new(&mut sw.front_depth, 0.0..=0.5 * h0).text("wet/dry front depth (m)"),
        );
    }
    let e = p.lattice_speed();
    if let LbmEdge::Velocity { speed, .. } = &mut p.edges[0] {
        ui.add(egui::Slider::new(speed, 0.0..=0.3 * e).text("inlet speed (m/s)"));
    }
}
