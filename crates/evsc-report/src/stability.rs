//! The stability space of the paper's Fig. 2: 2-D slices in the (Vy, γ) plane for several Ax with
//! the Θin and stability boundaries, a 3-D view of the space in (Vy, γ, Ax), and the data behind
//! them. Boundaries come from the same ray search as the stability index.

use crate::csv::{Cell, CsvWriter};
use crate::plot::{Figure, Legend, Panel, Series, PALETTE};
use anyhow::Result;
use evsc_core::params::Params;
use evsc_core::stability::Space;
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Rays per slice.
pub const RAYS: usize = 180;

/// One (Vy, γ) slice of the space at a longitudinal acceleration.
#[derive(Clone, Debug, Serialize)]
pub struct Slice {
    pub ax_mps2: f64,
    /// Area of the stability space and of Θin [m/s · rad/s].
    pub area: f64,
    pub area_in: f64,
    pub vy_min: f64,
    pub vy_max: f64,
    pub gamma_min: f64,
    pub gamma_max: f64,
    /// Slip angle at the boundary along the oversteer direction (rear slip growing, front at
    /// zero), mean of both turning directions [rad].
    pub oversteer_extent_rad: f64,
    /// Likewise along the understeer direction (front slip growing, rear at zero) [rad].
    pub understeer_extent_rad: f64,
    #[serde(skip)]
    pub boundary_in: Vec<(f64, f64)>,
    #[serde(skip)]
    pub boundary_out: Vec<(f64, f64)>,
}

/// Computes a slice at (vx, mu, ax), straight-ahead steering.
pub fn slice(p: &Params, vx: f64, mu: f64, ax: f64) -> Slice {
    let s = Space::new(&p.vehicle, &p.tire, &p.stability, vx, ax, 0.0, mu);
    let (mut bin, mut bout) = (Vec::with_capacity(RAYS), Vec::with_capacity(RAYS));
    for k in 0..RAYS {
        let (a, b) = s.boundary_points(2.0 * std::f64::consts::PI * k as f64 / RAYS as f64);
        bin.push(a);
        bout.push(b);
    }
    let shoelace = |pts: &[(f64, f64)]| {
        let n = pts.len();
        0.5 * (0..n).map(|i| pts[i].0 * pts[(i + 1) % n].1 - pts[(i + 1) % n].0 * pts[i].1).sum::<f64>().abs()
    };
    let fold =
        |f: fn(f64, f64) -> f64, init: f64, g: fn(&(f64, f64)) -> f64| bout.iter().map(g).fold(init, f);
    let l = p.vehicle.wheelbase();
    let slip = |d: (f64, f64)| {
        let (fw, bw) = s.extent(d.0, d.1);
        0.5 * (fw + bw) * l / vx
    };
    Slice {
        ax_mps2: ax,
        area: shoelace(&bout),
        area_in: shoelace(&bin),
        vy_min: fold(f64::min, f64::INFINITY, |q| q.0),
        vy_max: fold(f64::max, f64::NEG_INFINITY, |q| q.0),
        gamma_min: fold(f64::min, f64::INFINITY, |q| q.1),
        gamma_max: fold(f64::max, f64::NEG_INFINITY, |q| q.1),
        oversteer_extent_rad: slip((-p.vehicle.lf, 1.0)),
        understeer_extent_rad: slip((p.vehicle.lr, 1.0)),
        boundary_in: bin,
        boundary_out: bout,
    }
}

/// The `--json` document.
#[derive(Serialize)]
pub struct Report {
    pub vx_mps: f64,
    pub mu: f64,
    pub slices: Vec<Slice>,
}

pub fn report(p: &Params, vx: f64, mu: f64, axs: &[f64]) -> Report {
    Report { vx_mps: vx, mu, slices: axs.iter().map(|&ax| slice(p, vx, mu, ax)).collect() }
}

fn closed(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut v = pts.to_vec();
    if let Some(&f) = pts.first() {
        v.push(f);
    }
    v
}

/// Writes `stability_slices.{png,svg}`, `stability_3d.{png,svg}`, `stability_slices.csv` and
/// `stability_boundaries.csv` into `dir`.
pub fn write(p: &Params, r: &Report, dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let mut w = CsvWriter::create(
        &dir.join("stability_boundaries.csv"),
        &["ax_mps2", "ray", "boundary", "vy_mps", "gamma_radps"],
    )?;
    for s in &r.slices {
        for (name, pts) in [("in", &s.boundary_in), ("out", &s.boundary_out)] {
            for (k, q) in pts.iter().enumerate() {
                w.row(&[s.ax_mps2.into(), (k as f64).into(), Cell::Text(name), q.0.into(), q.1.into()])?;
            }
        }
    }
    files.push(w.finish()?);
    let mut w = CsvWriter::create(
        &dir.join("stability_slices.csv"),
        &[
            "ax_mps2",
            "area",
            "area_in",
            "vy_min_mps",
            "vy_max_mps",
            "gamma_min_radps",
            "gamma_max_radps",
            "oversteer_extent_rad",
            "understeer_extent_rad",
        ],
    )?;
    for s in &r.slices {
        w.nums(&[
            s.ax_mps2,
            s.area,
            s.area_in,
            s.vy_min,
            s.vy_max,
            s.gamma_min,
            s.gamma_max,
            s.oversteer_extent_rad,
            s.understeer_extent_rad,
        ])?;
    }
    files.push(w.finish()?);

    // 2-D: one panel per Ax, then all stability boundaries together.
    let mut panels = Vec::new();
    let green = RGBColor(44, 160, 44);
    for s in &r.slices {
        panels.push(Panel {
            title: format!("Ax = {:.2} m/s²: area {:.3}, Θin {:.3}", s.ax_mps2, s.area, s.area_in),
            x_label: "Vy [m/s]".into(),
            y_label: "γ [rad/s]".into(),
            series: vec![
                Series::solid("stability boundary", BLACK, closed(&s.boundary_out)),
                Series::solid("Θin boundary", green, closed(&s.boundary_in)),
            ],
            legend: Legend::UpperRight,
            ..Panel::default()
        });
    }
    panels.push(Panel {
        title: "Stability boundaries for all Ax".into(),
        x_label: "Vy [m/s]".into(),
        y_label: "γ [rad/s]".into(),
        series: r
            .slices
            .iter()
            .enumerate()
            .map(|(k, s)| {
                Series::solid(format!("Ax = {:.1}", s.ax_mps2), PALETTE[k % 10], closed(&s.boundary_out))
            })
            .collect(),
        legend: Legend::UpperRight,
        ..Panel::default()
    });
    let fig = Figure {
        title: format!("Stability space at {:.0} km/h, μ = {} (δf = 0)", r.vx_mps * 3.6, r.mu),
        columns: 3,
        panels,
        panel_size: (520, 460),
    };
    files.extend(fig.save(&dir.join("stability_slices"))?);
    files.extend(plot_3d(p, r, &dir.join("stability_3d"))?);
    Ok(files)
}

/// 3-D wire frame of the stability boundary over Ax from −0.9 μg to 0.9 μg.
fn plot_3d(p: &Params, r: &Report, base: &Path) -> Result<Vec<PathBuf>> {
    let levels: Vec<f64> = (0..=18).map(|k| (-0.9 + 0.1 * k as f64) * r.mu * evsc_core::G).collect();
    let slices: Vec<Slice> = levels.iter().map(|&ax| slice(p, r.vx_mps, r.mu, ax)).collect();
    crate::plot::save_png_svg(
        base,
        (900, 760),
        |root| draw_3d(root, r, &slices),
        |root| draw_3d(root, r, &slices),
    )
}

fn draw_3d<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    r: &Report,
    slices: &[Slice],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts = slices.iter().flat_map(|s| s.boundary_out.iter());
    let (mut vy, mut g) = ((0.0_f64, 0.0_f64), (0.0_f64, 0.0_f64));
    for q in pts {
        vy = (vy.0.min(q.0), vy.1.max(q.0));
        g = (g.0.min(q.1), g.1.max(q.1));
    }
    let axr = (slices.first().map_or(-1.0, |s| s.ax_mps2), slices.last().map_or(1.0, |s| s.ax_mps2));
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("Stability space in (Vy, γ, Ax), {:.0} km/h, μ = {}", r.vx_mps * 3.6, r.mu),
            (crate::plot::FAMILY, 20),
        )
        .margin(20)
        .build_cartesian_3d(vy.0..vy.1, axr.0..axr.1, g.0..g.1)
        .map_err(e)?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.6;
        pb.pitch = 0.35;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((crate::plot::FAMILY, 12))
        .x_formatter(&|v| format!("Vy {v:.1}"))
        .y_formatter(&|v| format!("Ax {v:.1}"))
        .z_formatter(&|v| format!("γ {v:.2}"))
        .draw()
        .map_err(e)?;
    // Rings at each Ax (coloured from braking, blue, to accelerating, red) and meridians.
    let n = slices.len().max(2) - 1;
    for (k, s) in slices.iter().enumerate() {
        if s.area <= 0.0 {
            continue;
        }
        let f = k as f64 / n as f64;
        let c = RGBColor((40.0 + 200.0 * f) as u8, 80, (240.0 - 200.0 * f) as u8);
        let ring: Vec<(f64, f64, f64)> =
            closed(&s.boundary_out).iter().map(|q| (q.0, s.ax_mps2, q.1)).collect();
        chart.draw_series(LineSeries::new(ring, ShapeStyle::from(&c).stroke_width(2))).map_err(e)?;
    }
    for ray in (0..RAYS).step_by(RAYS / 12) {
        let line: Vec<(f64, f64, f64)> = slices
            .iter()
            .filter(|s| s.area > 0.0)
            .map(|s| (s.boundary_out[ray].0, s.ax_mps2, s.boundary_out[ray].1))
            .collect();
        chart.draw_series(LineSeries::new(line, RGBColor(150, 150, 150))).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
