//! The report's section of each test row: a paragraph on the test and its figures, drawn into the
//! row's folder as PNG and SVG and inlined into `report.html`.

use crate::battery::{fig, Plan, Row};
use crate::Kept;
use anyhow::{Context, Result};
use evsc_report::html::{Figure as HtmlFigure, Section};
use evsc_report::plot::{Figure, Legend, Panel, Series, PALETTE};
use evsc_report::scorecard::Cell;
use evsc_sim::runner::RunOutput;
use std::path::{Path, PathBuf};

/// The SVG of a figure just written (`Figure::save` returns the PNG and the SVG), for the page.
fn inline(caption: &str, files: &[PathBuf]) -> Result<HtmlFigure> {
    let svg = files
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "svg"))
        .context("a figure was written without its SVG")?;
    HtmlFigure::from_file(caption, svg)
}

fn intro(row: &Row, a_deg: Option<f64>) -> String {
    let text = match row.test {
        "fmvss126" => {
            let a = a_deg.map_or("could not be determined".to_string(), |a| format!("is {a:.1}°"));
            format!(
                "FMVSS 126 (49 CFR 571.126): A, the handwheel angle giving 0.3 g in the slowly increasing \
                 steer at 80 km/h (13.5 °/s, linear fit between 0.1 and 0.375 g, both directions), {a}. \
                 Two series of sine with dwell (0.7 Hz, 500 ms dwell), counter-clockwise first (solid) and \
                 clockwise first (dashed), from 1.5 A in steps of 0.5 A to the final amplitude, coasting \
                 from 80 km/h. Each run passes when the yaw rate 1.00 s after completion of steer is at \
                 most 35 % of its first peak and at 1.75 s at most 20 %, and, from 5 A on and on the dry \
                 road only, when the CG has moved at least 1.83 m sideways 1.07 s after the beginning of \
                 steer. The series passes when every run passes. The lower figure shows the final \
                 amplitude, counter-clockwise first."
            )
        }
        "iso3888-2" => "ISO 3888-2 obstacle avoidance: entry at the tried speed, throttle released at the entry \
                        gate, the driver model steering through the course. A run passes without a cone hit \
                        and without a spin; the figure of merit is the highest entry speed passed (5 km/h \
                        steps, then 1 km/h above the best). The standard has no pass mark: the cells are \
                        information. The lower figure shows each controller's fastest passed run."
            .into(),
        "iso3888-1" => "ISO 3888-1 double lane change at the standard entry speed, coasting from the entry \
                        gate. A run passes when it completes the course without a cone and without a spin."
            .into(),
        "step-steer" => "ISO 7401 step steer: a handwheel step at 400 °/s to the angle that holds the given \
                         lateral acceleration in steady state on the uncontrolled car. Figures: steady \
                         yaw-rate gain, steady sideslip, response and peak-response times, overshoot. ISO \
                         7401 sets no pass mark; up to 0.45 g evsc judges each controller against the \
                         uncontrolled car (do no harm: gain within ±10 %, sideslip at most 0.5° more, \
                         response time at most 10 % longer)."
            .into(),
        "braking-in-turn" => "ISO 7975 braking in a turn: a steady circle, then braking with the handwheel \
                              held. Figures: the changes of yaw rate and sideslip from their steady values 1 s \
                              after braking starts and at its end, the path's deviation from the circle. ISO \
                              7975 sets no pass mark; a spin fails."
            .into(),
        "mu-split-braking" => "ISO 14512 straight braking on a μ-split road with the driver model steering. \
                               Figures: stopping distance, largest yaw rate and sideslip, lateral deviation, \
                               the driver's correction, time with any wheel beyond 0.2 slip. No pass mark; \
                               a spin fails."
            .into(),
        "mu-split-accel" => "Acceleration with full motor demand on a μ-split road, the driver model \
                             steering. Figures: time to the target speed, largest yaw rate and sideslip, \
                             lateral deviation, time with any wheel beyond 0.2 slip. No pass mark; a spin \
                             fails."
            .into(),
        _ => "A scenario as it is, scored by the paper's indices and its own figures; a spin fails.".into(),
    };
    format!("{} — {}. {text}", row.title, row.conditions)
}

/// Against amplitude/A, one series per controller and direction, from the cells' summaries.
fn fmvss_figure(row: &Row, cells: &[(Cell, Kept)], base: &Path) -> Result<Vec<PathBuf>> {
    let panel = |title: &str, y: &str, key: &str, line: Option<(f64, &str)>| {
        let mut series = Vec::new();
        for (k, (cell, kept)) in cells.iter().enumerate() {
            for dir in ["left", "right"] {
                let mut pts: Vec<(f64, f64)> = kept
                    .summaries
                    .iter()
                    .filter(|s| s.maneuver.get("direction").and_then(|d| d.as_str()) == Some(dir))
                    .filter_map(|s| Some((fig(s, "amplitude_over_a")?, fig(s, key)?)))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                let label = format!("{} {}", cell.controller, if dir == "left" { "ccw" } else { "cw" });
                series.push(if dir == "left" {
                    Series::solid(label, PALETTE[k % 10], pts)
                } else {
                    Series::dashed(label, PALETTE[k % 10], pts)
                });
            }
        }
        Panel {
            title: title.into(),
            x_label: "amplitude / A [-]".into(),
            y_label: y.into(),
            series,
            hlines: line.map(|(v, l)| vec![(v, l.to_string())]).unwrap_or_default(),
            legend: Legend::UpperLeft,
            ..Panel::default()
        }
    };
    Figure {
        title: format!("{} — {}", row.title, row.conditions),
        columns: 3,
        panels: vec![
            panel("Yaw-rate ratio 1.00 s after COS", "ratio [-]", "yaw_ratio_1s", Some((0.35, "limit 0.35"))),
            panel(
                "Yaw-rate ratio 1.75 s after COS",
                "ratio [-]",
                "yaw_ratio_1_75s",
                Some((0.20, "limit 0.20")),
            ),
            panel(
                "Lateral displacement 1.07 s after BOS",
                "[m]",
                "lateral_displacement_m",
                Some((1.83, "1.83 m (from 5 A)")),
            ),
        ],
        panel_size: (560, 380),
    }
    .save(base)
}

fn search_figure(row: &Row, cells: &[(Cell, Kept)], base: &Path) -> Result<Vec<PathBuf>> {
    let n = cells.len() as f64;
    let series = cells
        .iter()
        .enumerate()
        .map(|(k, (cell, kept))| {
            // Each controller on its own band: passed above it, failed below it.
            let off = k as f64 / (n + 1.0) * 0.6;
            let pts = kept.tries.iter().map(|&(v, ok)| (v, if ok { 1.0 + off } else { off })).collect();
            Series::points(cell.controller.clone(), PALETTE[k % 10], pts)
        })
        .collect();
    Figure {
        title: format!("{} — {}", row.title, row.conditions),
        columns: 1,
        panels: vec![Panel {
            title: "Runs over entry speed: passed (upper band) and failed (lower band)".into(),
            x_label: "entry speed [km/h]".into(),
            y_label: "outcome".into(),
            series,
            y_range: Some((-0.2, 2.0)),
            legend: Legend::UpperRight,
            ..Panel::default()
        }],
        panel_size: (1100, 300),
    }
    .save(base)
}

/// The sections of every row; figures go to `<dir>/<row id>/`.
pub(crate) fn sections(
    rows: &[Row],
    grid: &[Vec<(Cell, Kept)>],
    dir: &Path,
    a_deg: Option<f64>,
) -> Result<Vec<Section>> {
    let mut out = Vec::new();
    for (row, cells) in rows.iter().zip(grid) {
        let folder = dir.join(&row.id);
        std::fs::create_dir_all(&folder).with_context(|| format!("cannot create {}", folder.display()))?;
        let mut figures = Vec::new();
        let shown: Vec<&RunOutput> = cells.iter().filter_map(|c| c.1.shown.as_ref()).collect();
        match row.plan {
            Plan::Fmvss { .. } => {
                if cells.iter().any(|c| !c.1.summaries.is_empty()) {
                    let f = fmvss_figure(row, cells, &folder.join("series"))?;
                    let caption =
                        "Both series: the yaw-rate ratios and the lateral displacement against the amplitude";
                    figures.push(inline(caption, &f)?);
                }
            }
            Plan::Iso3888_2 { .. } => {
                if cells.iter().any(|c| !c.1.tries.is_empty()) {
                    let f = search_figure(row, cells, &folder.join("search"))?;
                    figures.push(inline("The entry-speed search", &f)?);
                }
            }
            Plan::Single { .. } => {}
        }
        if !shown.is_empty() {
            let f = evsc_report::run::plot_compare(&shown, &folder.join("compare"))?;
            let caption = match row.plan {
                Plan::Fmvss { .. } => "The final amplitude, counter-clockwise first, for every controller",
                Plan::Iso3888_2 { .. } => "Each controller's fastest passed run (or its slowest tried)",
                Plan::Single { .. } => "Every controller's run",
            };
            figures.push(inline(caption, &f)?);
        }
        out.push(Section {
            id: row.id.clone(),
            title: format!("{} — {}", row.title, row.conditions),
            intro: intro(row, a_deg),
            figures,
        });
    }
    Ok(out)
}
