//! The report's charts: PNG through plotters' bitmap backend (egui's
//! embedded Ubuntu font, so no system font is needed) and the png crate.

use bevy_fluid::report::{self, ScalingRow, TradeoffRow, VARIANTS};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::path::Path;

type Result<T> = std::result::Result<T, Box<dyn Error>>;

const FONT: &str = "sans-serif";

/// Colour of a variant (blues SPH, greens FLIP, reds LBM).
fn colour(name: &str) -> RGBColor {
    match name {
        "clavet" => RGBColor(31, 119, 180),
        "iisph" => RGBColor(23, 190, 207),
        "pbf" => RGBColor(64, 64, 200),
        "dfsph" => RGBColor(140, 86, 200),
        "multigrid" => RGBColor(44, 160, 44),
        "fast" => RGBColor(150, 200, 40),
        "mic" => RGBColor(0, 110, 80),
        "jacobi" => RGBColor(188, 150, 34),
        "ns_bgk" => RGBColor(214, 39, 40),
        "ns_trt" => RGBColor(255, 127, 14),
        "swe" => RGBColor(140, 40, 75),
        _ => RGBColor(90, 90, 90),
    }
}

/// Draws into an RGB buffer of `w × h` and writes it as PNG.
fn png(
    path: &Path,
    (w, h): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    // Registering twice is harmless (the map keeps the first).
    plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
        .map_err(|_| "the embedded font did not load")?;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&buf)?;
    Ok(())
}

/// Range of positive values with a margin of a fifth of a decade each side.
fn decades(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return (1.0, 10.0);
    }
    (lo / 10f64.powf(0.2), hi.max(lo * 10.0) * 10f64.powf(0.2))
}

/// A log axis tick: plain for 0.01 … 10⁴, else in e-notation.
fn tick(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (0.01..1e4).contains(&a) {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// A knob value as the legend shows it.
fn knob_fmt(v: f64) -> String {
    if v != 0.0 && (v.abs() < 0.01 || v.abs() >= 1e5) {
        format!("{v:.0e}")
    } else {
        tick(&v)
    }
}

/// A method's coursework points: (elements, FPS) at 1k and 50k.
type Points = [(f64, f64); 2];

/// The coursework's Fig. 3.8 (Unity, frames per second with rendering).
const COURSEWORK: [(&str, RGBColor, Points); 3] = [
    ("SPH", RGBColor(31, 119, 180), [(1e3, 60.0), (5e4, 4.0)]),
    ("FLIP", RGBColor(44, 160, 44), [(1e3, 192.0), (5e4, 95.0)]),
    ("LBM", RGBColor(214, 39, 40), [(1e3, 119.0), (5e4, 42.0)]),
];

/// `scaling.png`: ms per update against elements (log–log) beside the
/// per-stage split of every variant at the size nearest 50k.
pub fn scaling(rows: &[ScalingRow], path: &Path) -> Result<()> {
    png(path, (1800, 900), |root| {
        let (left, right) = root.split_horizontally(1000);
        let (x0, x1) = decades(rows.iter().map(|r| r.elements as f64).chain([1e3, 5e4]));
        let (y0, y1) = decades(
            rows.iter()
                .map(|r| r.ms_per_update)
                .chain(
                    COURSEWORK
                        .iter()
                        .flat_map(|c| c.2.iter().map(|p| 1e3 / p.1)),
                )
                .chain([1000.0 / 60.0]),
        );
        let mut chart = ChartBuilder::on(&left)
            .caption("wall time per 1/60 s update", (FONT, 28))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("elements (particles or lattice nodes)")
            .y_desc("ms per update (all substeps)")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .draw()?;
        // Real time at 60 Hz.
        let rt = 1000.0 / 60.0;
        chart
            .draw_series(DashedLineSeries::new(
                [(x0, rt), (x1, rt)],
                6,
                4,
                BLACK.stroke_width(1),
            ))?
            .label("real time (16.7 ms)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        for v in VARIANTS {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.variant == *v)
                .map(|r| (r.elements as f64, r.ms_per_update))
                .collect();
            if pts.is_empty() {
                continue;
            }
            let c = colour(v.name);
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
                .label(format!("{} {}", v.method, v.name))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))?;
        }
        for (method, c, pts) in COURSEWORK {
            let ms: Vec<(f64, f64)> = pts.iter().map(|&(n, fps)| (n, 1e3 / fps)).collect();
            chart
                .draw_series(DashedLineSeries::new(ms.clone(), 3, 5, c.stroke_width(1)))?
                .label(format!("coursework {method} (Unity frame)"))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, c));
            chart.draw_series(ms.iter().map(|&p| TriangleMarker::new(p, 7, c)))?;
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        stage_split(rows, &right)
    })
}

/// Horizontal bars: each variant's update split into its stages (share of
/// the update), at the size nearest 50k; the bar's label gives the size and
/// the ms per update.
fn stage_split(rows: &[ScalingRow], area: &DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()> {
    let mut bars: Vec<&ScalingRow> = Vec::new();
    for v in VARIANTS {
        let near = report::scaling::nearest(rows, *v, 50_000);
        bars.extend(near);
    }
    let labels: Vec<String> = bars
        .iter()
        .map(|r| {
            format!(
                "{} {} · {:.0}k · {:.1} ms",
                r.variant.method,
                r.variant.name,
                r.elements as f64 / 1e3,
                r.ms_per_update
            )
        })
        .collect();
    let n = bars.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption("where an update's time goes (size nearest 50k)", (FONT, 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(300)
        .build_cartesian_2d(0f64..100f64, -0.5f64..(n as f64 - 0.5))?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n)
        .y_label_formatter(&|y| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc("share of the update (%)")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 18))
        .draw()?;
    let palette = [
        RGBColor(166, 206, 227),
        RGBColor(178, 223, 138),
        RGBColor(251, 154, 153),
        RGBColor(253, 191, 111),
        RGBColor(202, 178, 214),
        RGBColor(255, 255, 153),
        RGBColor(141, 211, 199),
        RGBColor(190, 186, 218),
        RGBColor(252, 205, 229),
        RGBColor(217, 217, 217),
        RGBColor(204, 235, 197),
        RGBColor(255, 237, 111),
    ];
    for (i, r) in bars.iter().enumerate() {
        let total: f64 = r.stages.iter().map(|s| s.1).sum();
        if total <= 0.0 {
            continue;
        }
        let mut x = 0.0;
        let y = i as f64;
        for (k, (name, ms)) in r.stages.iter().enumerate() {
            let w = 100.0 * ms / total;
            let c = palette[k % palette.len()];
            chart.draw_series([Rectangle::new(
                [(x, y - 0.38), (x + w, y + 0.38)],
                c.filled(),
            )])?;
            chart.draw_series([Rectangle::new(
                [(x, y - 0.38), (x + w, y + 0.38)],
                BLACK.stroke_width(1),
            )])?;
            if w >= 9.0 {
                chart.draw_series([Text::new(
                    name.to_string(),
                    (x + 0.8, y + 0.12),
                    (FONT, 13),
                )])?;
            }
            x += w;
        }
    }
    Ok(())
}

/// `tradeoff.png`: one log–log panel per error, cost on x, one curve per
/// variant and knob (points joined in knob order).
pub fn tradeoff(rows: &[TradeoffRow], path: &Path) -> Result<()> {
    let panels: [(&str, &str, &str); 10] = [
        (
            "SPH",
            "compression_mean",
            "SPH: worst mean compression (dam break)",
        ),
        (
            "SPH",
            "compression_max",
            "SPH: worst max compression (dam break)",
        ),
        (
            "SPH",
            "hydrostatic_pressure",
            "SPH: floor pressure error against ρ₀gH (still column)",
        ),
        (
            "FLIP",
            "residual",
            "FLIP: mean relative residual of the pressure solve",
        ),
        (
            "FLIP",
            "divergence",
            "FLIP: max relative divergence after projection",
        ),
        (
            "FLIP",
            "volume_drift",
            "FLIP: |volume drift| after the slosh",
        ),
        ("FLIP", "wave_period", "FLIP: standing-wave period error"),
        (
            "FLIP",
            "wave_damping",
            "FLIP: standing-wave amplitude lost per period",
        ),
        (
            "LBM",
            "taylor_green_l2",
            "LBM: Taylor–Green L2 velocity error",
        ),
        ("LBM", "poiseuille_max", "LBM: Poiseuille max error"),
    ];
    png(path, (1800, 2500), |root| {
        let areas = root.split_evenly((5, 2));
        for (area, (method, error, title)) in areas.iter().zip(panels) {
            let pts: Vec<&TradeoffRow> = rows
                .iter()
                .filter(|r| {
                    r.method == method
                        && r.error == error
                        && r.error_value > 0.0
                        && r.cost_ms_per_s > 0.0
                })
                .collect();
            let (x0, x1) = decades(pts.iter().map(|r| r.cost_ms_per_s));
            let (y0, y1) = decades(pts.iter().map(|r| r.error_value));
            let mut chart = ChartBuilder::on(area)
                .caption(title, (FONT, 22))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
            chart
                .configure_mesh()
                .x_desc("cost: wall ms per simulated second")
                .y_desc(error)
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            let mut curves: Vec<(&str, &str)> = Vec::new();
            for r in &pts {
                if !curves.contains(&(r.variant, r.knob)) {
                    curves.push((r.variant, r.knob));
                }
            }
            for (variant, knob) in curves {
                let mut line: Vec<(f64, f64, f64)> = pts
                    .iter()
                    .filter(|r| r.variant == variant && r.knob == knob)
                    .map(|r| (r.value, r.cost_ms_per_s, r.error_value))
                    .collect();
                line.sort_by(|a, b| a.0.total_cmp(&b.0));
                let xy: Vec<(f64, f64)> = line.iter().map(|p| (p.1, p.2)).collect();
                let c = colour(variant);
                let style = if matches!(knob, "lattice_mach" | "flipness" | "substeps" | "cfl") {
                    c.mix(0.6).stroke_width(2)
                } else {
                    c.stroke_width(2)
                };
                let (lo, hi) = (
                    line.first().map_or(0.0, |p| p.0),
                    line.last().map_or(0.0, |p| p.0),
                );
                chart
                    .draw_series(LineSeries::new(xy.clone(), style))?
                    .label(format!(
                        "{variant}: {knob} {}–{}",
                        knob_fmt(lo),
                        knob_fmt(hi)
                    ))
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
                chart.draw_series(xy.iter().map(|&p| Circle::new(p, 4, c.filled())))?;
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }
        Ok(())
    })
}
