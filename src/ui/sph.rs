//! The overlay's SPH panel: its figures and its parameters.

use crate::core::sph::{PressureLinearSolver, PressureSolver, SphParams};
use crate::diagnostics::sph as paths;
use crate::sph::SphFluid;
use bevy::diagnostic::DiagnosticPath;
use bevy_egui::egui;

/// The figures of the last update.
pub(super) fn stats(ui: &mut egui::Ui, value: &impl Fn(&DiagnosticPath) -> f64, _f: &SphFluid) {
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

/// The parameters a user may change live.
pub(super) fn controls(ui: &mut egui::Ui, p: &mut SphParams) {
    ui.horizontal(|ui| {
        ui.label("solver");
        ui.radio_value(&mut p.solver, PressureSolver::Clavet, "Clavet");
        ui.radio_value(
            &mut p.solver,
            PressureSolver::Incompressible,
            "incompressible",
        );
        ui.radio_value(
            &mut p.solver,
            PressureSolver::PositionBased,
            "position-based",
        );
        ui.radio_value(
            &mut p.solver,
            PressureSolver::DivergenceFree,
            "divergence-free",
        );
    });
    let s = p.particle_spacing;
    ui.add(egui::Slider::new(&mut p.smoothing_radius, (1.5 * s)..=(3.5 * s)).text("h (m)"));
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
        PressureSolver::PositionBased => {
            let pb = &mut p.position_based;
            ui.add(egui::Slider::new(&mut pb.iterations, 1..=50).text("iterations"));
            ui.add(egui::Slider::new(&mut pb.cfl, 0.1..=4.0).text("CFL"));
            ui.add(egui::Slider::new(&mut pb.warm_start, 0.0..=1.0).text("warm start"));
            ui.add(
                egui::Slider::new(&mut pb.relaxation, 1e-4..=1.0)
                    .logarithmic(true)
                    .text("relaxation ε"),
            );
            ui.add(egui::Slider::new(&mut pb.tensile_correction, 0.0..=0.1).text("tensile s_corr"));
            ui.add(egui::Slider::new(&mut pb.xsph, 0.0..=0.5).text("XSPH viscosity"));
            ui.add(egui::Slider::new(&mut pb.vorticity, 0.0..=1.0).text("vorticity ε (m/s)"));
        }
        PressureSolver::DivergenceFree => {
            let df = &mut p.divergence_free;
            ui.add(
                egui::Slider::new(&mut df.density_error, 1e-4..=1e-1)
                    .logarithmic(true)
                    .text("mean density error"),
            );
            ui.add(
                egui::Slider::new(&mut df.density_error_max, 1e-3..=0.5)
                    .logarithmic(true)
                    .text("max density error"),
            );
            ui.add(
                egui::Slider::new(&mut df.divergence_error, 1e-4..=1e-1)
                    .logarithmic(true)
                    .text("divergence error"),
            );
            ui.add(egui::Slider::new(&mut df.max_iterations, 1..=500).text("max iterations"));
            ui.add(egui::Slider::new(&mut df.warm_start, 0.0..=1.0).text("warm start"));
            ui.add(egui::Slider::new(&mut df.cfl, 0.05..=1.0).text("CFL"));
            ui.add(egui::Slider::new(&mut df.viscosity, 0.0..=0.05).text("viscosity ν (m²/s)"));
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
    ui.add(egui::Slider::new(&mut p.max_substeps, p.min_substeps..=256).text("max substeps"));
}
