//! The overlay's FLIP panel: its figures and its parameters.

use crate::core::flip::{Advection, FlipParams, FlipPressure, Transfer, TransferKernel};
use crate::diagnostics::flip as paths;
use crate::flip::FlipFluid;
use bevy::diagnostic::DiagnosticPath;
use bevy_egui::egui;

/// The figures of the last update.
pub(super) fn stats(ui: &mut egui::Ui, value: &impl Fn(&DiagnosticPath) -> f64, _f: &FlipFluid) {
    ui.label(format!(
        "particles {:.0}   fluid cells {:.0}   memory {:.2} MB",
        value(&paths::PARTICLES),
        value(&paths::FLUID_CELLS),
        value(&paths::MEMORY) / 1e6
    ));
    ui.label(format!(
        "projection: {:.0} iterations, residual {:.1e}, divergence {:.1e}",
        value(&paths::PRESSURE_ITERATIONS),
        value(&paths::RESIDUAL),
        value(&paths::DIVERGENCE),
    ));
    ui.label(format!(
        "volume drift {:+.2}%   CFL {:.2}   v_max {:.2} m/s   KE {:.3} J/m",
        value(&paths::VOLUME_DRIFT),
        value(&paths::MAX_CFL),
        value(&paths::MAX_SPEED),
        value(&paths::KINETIC_ENERGY),
    ));
}

/// The parameters a user may change live.
pub(super) fn controls(ui: &mut egui::Ui, p: &mut FlipParams) {
    ui.horizontal(|ui| {
        ui.label("projection");
        ui.radio_value(&mut p.pressure, FlipPressure::Jacobi, "Jacobi");
        ui.radio_value(&mut p.pressure, FlipPressure::Sor, "SOR");
        ui.radio_value(&mut p.pressure, FlipPressure::Pcg, "PCG (MIC(0))");
        ui.radio_value(&mut p.pressure, FlipPressure::Multigrid, "multigrid PCG");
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
        FlipPressure::Pcg | FlipPressure::Multigrid => {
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
            if p.pressure == FlipPressure::Multigrid {
                ui.add(egui::Slider::new(&mut p.multigrid_sweeps, 1..=8).text("smoothing sweeps"));
            }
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
        ui.checkbox(&mut p.ghost_fluid, "ghost-fluid surface");
    });
    ui.add(egui::Slider::new(&mut p.band_sweeps, 0..=20).text("air band sweeps"));
    ui.add(egui::Slider::new(&mut p.max_substeps, 1..=64).text("max substeps"));
}
