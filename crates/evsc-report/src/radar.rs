//! Radar ("web") chart of normalized indices, as in the paper's Figs. 14 and 20.

use crate::plot::PALETTE;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// One polygon: a name and one value in [0, 1] per axis.
pub struct RadarSeries {
    pub name: String,
    pub values: Vec<f64>,
}

/// Writes `<base>.png` and `<base>.svg` (each atomically).
pub fn save(base: &Path, title: &str, axes: &[&str], polygons: &[RadarSeries]) -> Result<Vec<PathBuf>> {
    let size = (640, 640);
    crate::plot::save_png_svg(
        base,
        size,
        |root| draw(root, title, axes, polygons),
        |root| draw(root, title, axes, polygons),
    )
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    axes: &[&str],
    polygons: &[RadarSeries],
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let font = |s: u32| (crate::plot::FAMILY, s).into_font();
    root.draw(&Text::new(title.to_string(), (20, 14), font(18))).map_err(e)?;
    let (w, h) = root.dim_in_pixel();
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0 + 20.0);
    let r = 0.34 * w.min(h) as f64;
    let n = axes.len().max(3);
    let at = |i: usize, v: f64| {
        let a = PI / 2.0 - 2.0 * PI * i as f64 / n as f64;
        ((cx + r * v * a.cos()) as i32, (cy - r * v * a.sin()) as i32)
    };
    // Grid rings at 0.25 … 1 and the spokes.
    for ring in [0.25, 0.5, 0.75, 1.0] {
        let pts: Vec<_> = (0..=n).map(|i| at(i % n, ring)).collect();
        root.draw(&PathElement::new(pts, RGBColor(200, 200, 200))).map_err(e)?;
        let (x, y) = at(0, ring);
        root.draw(&Text::new(format!("{ring}"), (x + 4, y), font(11))).map_err(e)?;
    }
    for (i, name) in axes.iter().enumerate() {
        root.draw(&PathElement::new(vec![at(i, 0.0), at(i, 1.0)], RGBColor(170, 170, 170))).map_err(e)?;
        let (x, y) = at(i, 1.13);
        root.draw(&Text::new(name.to_string(), (x - 18, y - 6), font(15))).map_err(e)?;
    }
    for (k, p) in polygons.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        let pts: Vec<_> =
            (0..=n).map(|i| at(i % n, p.values.get(i % n).copied().unwrap_or(0.0).clamp(0.0, 1.0))).collect();
        root.draw(&Polygon::new(pts.clone(), c.mix(0.15))).map_err(e)?;
        root.draw(&PathElement::new(pts, ShapeStyle::from(&c).stroke_width(3))).map_err(e)?;
        let ly = (h as i32) - 24 * (polygons.len() - k) as i32;
        root.draw(&Rectangle::new([(20, ly - 6), (40, ly + 6)], c.filled())).map_err(e)?;
        root.draw(&Text::new(p.name.clone(), (48, ly - 8), font(14))).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
