//! Files of a closed-loop run: `timeseries.csv`, `summary.json` and the figures of `evsc simulate`
//! and `evsc compare`.

use crate::csv::CsvWriter;
use crate::plot::{Figure, Legend, Panel, Series, PALETTE};
use crate::radar::{self, RadarSeries};
use anyhow::Result;
use evsc_core::WHEEL_NAMES;
use evsc_sim::indices::{Summary, EVAL_SLIP_LIMIT};
use evsc_sim::log::Sample;
use evsc_sim::runner::RunOutput;
use plotters::style::RGBColor;
use std::path::{Path, PathBuf};

const GREY: RGBColor = RGBColor(110, 110, 110);
const CONE: RGBColor = RGBColor(255, 127, 14);

/// Writes a run's log as CSV.
pub fn write_timeseries(out: &RunOutput, path: &Path) -> Result<PathBuf> {
    let header = Sample::header();
    // The columns of the parts that ran (no `est_*` without the estimator).
    let keep = Sample::columns_in_use(&out.log);
    let refs: Vec<&str> = keep.iter().map(|&i| header[i].as_str()).collect();
    let mut w = CsvWriter::create(path, &refs)?;
    let (mut row, mut kept) = (Vec::with_capacity(header.len()), Vec::with_capacity(keep.len()));
    for s in &out.log {
        s.values(&mut row);
        kept.clear();
        kept.extend(keep.iter().map(|&i| row[i]));
        w.nums(&kept)?;
    }
    w.finish()
}

/// Writes pretty JSON.
pub fn write_json(value: &impl serde::Serialize, path: &Path) -> Result<PathBuf> {
    let text = serde_json::to_string_pretty(value)?;
    crate::atomic::write(path, (text + "\n").as_bytes())
}

fn series(log: &[Sample], f: impl Fn(&Sample) -> f64) -> Vec<(f64, f64)> {
    log.iter().map(|s| (s.t, f(s))).collect()
}

fn panel(title: &str, y: &str, series: Vec<Series>) -> Panel {
    Panel { title: title.into(), x_label: "time [s]".into(), y_label: y.into(), series, ..Panel::default() }
}

/// The path with the cones and the reference line.
fn path_panel(runs: &[&RunOutput]) -> Panel {
    let mut s = Vec::new();
    let first = runs[0];
    if !first.course.cones.is_empty() {
        s.push(Series::points("cones", CONE, first.course.cones.clone()));
        let xs: Vec<f64> = first.log.iter().map(|l| l.x).collect();
        s.push(Series::dashed(
            "reference line",
            GREY,
            xs.iter().map(|&x| (x, first.course.reference(x).0)).collect(),
        ));
    }
    for (k, r) in runs.iter().enumerate() {
        let label = if runs.len() > 1 { r.controller.clone() } else { "CG path".into() };
        s.push(Series::solid(
            label,
            PALETTE[if runs.len() > 1 { k } else { 0 }],
            r.log.iter().map(|l| (l.x, l.y)).collect(),
        ));
        let hits: Vec<(f64, f64)> = r.cones_hit.iter().map(|&i| r.course.cones[i]).collect();
        if !hits.is_empty() {
            s.push(Series::points(format!("cones hit ({})", r.controller), RGBColor(214, 39, 40), hits));
        }
    }
    Panel {
        title: "Path".into(),
        x_label: "X [m]".into(),
        y_label: "Y [m]".into(),
        series: s,
        legend: Legend::LowerRight,
        ..Panel::default()
    }
}

/// Stability index panel (paper Figs. 15, 21) with the Θin (0) and stability (−1) lines.
fn xi_panel(runs: &[&RunOutput]) -> Panel {
    let s = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let label = if runs.len() > 1 { r.controller.clone() } else { "ξ".into() };
            Series::solid(label, PALETTE[k], series(&r.log, |s| s.stability_index))
        })
        .collect();
    let mut p = panel("Stability index (0: leaves Θin, −1: leaves the space)", "ξ [-]", s);
    p.hlines = vec![(0.0, "Θin boundary".into()), (-1.0, "stability boundary".into())];
    p.y_range = Some((-2.1, 1.1));
    p.legend = Legend::LowerLeft;
    p
}

/// `run.png` / `run.svg`: one run in ten panels.
pub fn plot_run(out: &RunOutput, base: &Path) -> Result<Vec<PathBuf>> {
    let log = &out.log;
    let mut slip = Vec::new();
    let mut torque = vec![Series::dashed("Td (each wheel)", GREY, series(log, |s| s.torque_driver))];
    for i in 0..4 {
        slip.push(Series::solid(WHEEL_NAMES[i], PALETTE[i], series(log, |s| s.slip[i])));
        torque.push(Series::solid(
            format!("ΔT {}", WHEEL_NAMES[i]),
            PALETTE[i],
            series(log, |s| s.torque_add[i]),
        ));
    }
    if log.iter().any(|s| s.slip_limit_front.is_finite()) {
        slip.push(Series::dashed("limit front", PALETTE[4], series(log, |s| s.slip_limit_front)));
        slip.push(Series::dashed("limit rear", PALETTE[5], series(log, |s| s.slip_limit_rear)));
    }
    let mut slip_panel = panel("Slip ratios", "κ [-]", slip);
    // A locked or spinning wheel reaches |κ| ≥ 1; beyond that the scale would hide the rest.
    let (lo, hi) =
        log.iter().flat_map(|s| s.slip).fold((-0.12_f64, 0.12_f64), |(a, b), k| (a.min(k), b.max(k)));
    slip_panel.y_range = Some((lo.max(-1.1), hi.min(1.1)));
    slip_panel.hlines = vec![(EVAL_SLIP_LIMIT, "±0.1 (Pκ)".into()), (-EVAL_SLIP_LIMIT, String::new())];
    let panels = vec![
        path_panel(&[out]),
        panel(
            "Yaw rate",
            "γ [rad/s]",
            vec![
                Series::solid("γ", PALETTE[0], series(log, |s| s.yaw_rate)),
                Series::dashed("γref", GREY, series(log, |s| s.yaw_rate_ref)),
            ],
        ),
        panel("Lateral speed", "Vy [m/s]", vec![Series::solid("Vy", PALETTE[0], series(log, |s| s.vy))]),
        slip_panel,
        panel("Torques", "T [N·m]", torque),
        panel(
            "Steering",
            "handwheel [deg]",
            vec![Series::solid("handwheel", PALETTE[0], series(log, |s| s.handwheel.to_degrees()))],
        ),
        panel("Speed", "Vx [km/h]", vec![Series::solid("Vx", PALETTE[0], series(log, |s| s.vx * 3.6))]),
        panel(
            "Accelerations",
            "[m/s²]",
            vec![
                Series::solid("Ax", PALETTE[0], series(log, |s| s.ax)),
                Series::solid("Ay", PALETTE[1], series(log, |s| s.ay)),
            ],
        ),
        xi_panel(&[out]),
        panel(
            "Sideslip",
            "β [deg]",
            vec![Series::solid("β", PALETTE[0], series(log, |s| s.beta.to_degrees()))],
        ),
    ];
    Figure {
        title: format!("{} — controller {} — μ = {}", out.scenario.name, out.controller, out.mu),
        columns: 2,
        panels,
        panel_size: (760, 360),
    }
    .save(base)
}

/// `compare.png` / `.svg`: several controllers on one scenario, overlaid.
pub fn plot_compare(runs: &[&RunOutput], base: &Path) -> Result<Vec<PathBuf>> {
    let over = |title: &str, y: &str, f: &dyn Fn(&Sample) -> f64| {
        let s = runs
            .iter()
            .enumerate()
            .map(|(k, r)| Series::solid(r.controller.clone(), PALETTE[k], series(&r.log, f)))
            .collect();
        panel(title, y, s)
    };
    let mut yaw = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        yaw.push(Series::solid(format!("γ {}", r.controller), PALETTE[k], series(&r.log, |s| s.yaw_rate)));
    }
    // The bench reference of the longest run (a spun run's ends early); each controller's own
    // reference is in the per-controller figure.
    if let Some(r) = runs.iter().max_by_key(|r| r.log.len()) {
        yaw.push(Series::dashed(
            format!("γref ({})", r.controller),
            GREY,
            series(&r.log, |s| s.yaw_rate_ref),
        ));
    }
    let panels = vec![
        path_panel(runs),
        panel("Yaw rate tracking", "γ [rad/s]", yaw),
        over("Lateral speed", "Vy [m/s]", &|s| s.vy),
        over("Largest slip ratio", "max |κ| [-]", &|s| s.slip.iter().fold(0.0_f64, |m, k| m.max(k.abs()))),
        over("Additional torque", "Σ|ΔT| [N·m]", &|s| s.torque_add.iter().map(|t| t.abs()).sum()),
        over("Steering", "handwheel [deg]", &|s| s.handwheel.to_degrees()),
        over("Speed", "Vx [km/h]", &|s| s.vx * 3.6),
        over("Longitudinal acceleration", "Ax [m/s²]", &|s| s.ax),
        xi_panel(runs),
        over("Sideslip", "β [deg]", &|s| s.beta.to_degrees()),
    ];
    Figure {
        title: format!(
            "{} — μ = {} — {}",
            runs[0].scenario.name,
            runs[0].mu,
            runs.iter().map(|r| r.controller.as_str()).collect::<Vec<_>>().join(" vs ")
        ),
        columns: 2,
        panels,
        panel_size: (760, 360),
    }
    .save(base)
}

/// `controllers.png` / `.svg`: one row per run, as the paper shows each controller (Figs. 11–13,
/// 17–19): yaw rate against that controller's own reference, the four slip ratios with the slip
/// limits in force (±, dashed; front and rear), and the four additional torques.
pub fn plot_controllers(runs: &[&RunOutput], base: &Path) -> Result<Vec<PathBuf>> {
    const WHEELS: [&str; 4] = ["fl", "fr", "rl", "rr"];
    let mut panels = Vec::new();
    for r in runs {
        let c = &r.controller;
        // The controller's own reference where it logs one, the bench's otherwise (off).
        let own = r.log.iter().any(|l| l.ctrl_yaw_rate_ref.is_finite());
        let reference =
            if own { series(&r.log, |l| l.ctrl_yaw_rate_ref) } else { series(&r.log, |l| l.yaw_rate_ref) };
        panels.push(panel(
            &format!("{c}: yaw rate"),
            "γ [rad/s]",
            vec![
                Series::solid("γ", PALETTE[0], series(&r.log, |l| l.yaw_rate)),
                Series::dashed("γref", GREY, reference),
            ],
        ));
        let mut slips: Vec<Series> = (0..4)
            .map(|w| Series::solid(format!("κ {}", WHEELS[w]), PALETTE[w], series(&r.log, |l| l.slip[w])))
            .collect();
        for (sign, label) in [(1.0, true), (-1.0, false)] {
            for (axle, f) in [("front", 0usize), ("rear", 1)] {
                let pts =
                    series(&r.log, |l| sign * if f == 0 { l.slip_limit_front } else { l.slip_limit_rear });
                if pts.iter().any(|p| p.1.is_finite()) {
                    let name = if label { format!("±κup {axle}") } else { String::new() };
                    slips.push(Series::dashed(name, if f == 0 { GREY } else { PALETTE[7] }, pts));
                }
            }
        }
        panels.push(panel(&format!("{c}: slip ratios and limits"), "κ [-]", slips));
        panels.push(panel(
            &format!("{c}: additional torques"),
            "ΔT [N·m]",
            (0..4)
                .map(|w| {
                    Series::solid(
                        format!("ΔT {}", WHEELS[w]),
                        PALETTE[w],
                        series(&r.log, |l| l.torque_add[w]),
                    )
                })
                .collect(),
        ));
    }
    Figure {
        title: format!("{} — μ = {} — each controller", runs[0].scenario.name, runs[0].mu),
        columns: 3,
        panels,
        panel_size: (640, 330),
    }
    .save(base)
}

/// Indices normalized by the largest value among the runs (1 = worst of them, lower is better).
pub fn normalized_indices(summaries: &[Summary]) -> Vec<[f64; 4]> {
    let raw: Vec<[f64; 4]> = summaries
        .iter()
        .map(|s| [s.indices.p_gamma, s.indices.p_vy, s.indices.p_t, s.indices.p_kappa])
        .collect();
    let mut max = [0.0_f64; 4];
    for r in &raw {
        for i in 0..4 {
            max[i] = max[i].max(r[i]);
        }
    }
    raw.iter().map(|r| std::array::from_fn(|i| if max[i] > 0.0 { r[i] / max[i] } else { 0.0 })).collect()
}

/// `radar.png` / `.svg` of the four normalized indices.
pub fn plot_radar(summaries: &[Summary], base: &Path) -> Result<Vec<PathBuf>> {
    let norm = normalized_indices(summaries);
    let polys: Vec<RadarSeries> = summaries
        .iter()
        .zip(norm)
        .map(|(s, v)| RadarSeries { name: s.controller.clone(), values: v.to_vec() })
        .collect();
    let title = format!("{}: indices / largest (smaller is better)", summaries[0].scenario);
    radar::save(base, &title, &["Pγ", "PVy", "PT", "Pκ"], &polys)
}

#[cfg(test)]
mod tests {
    use super::*;
    use evsc_sim::indices::Indices;
    use serde_json::Map;

    fn summary(name: &str, ix: [f64; 4]) -> Summary {
        Summary {
            scenario: "s".into(),
            controller: name.into(),
            mu: 0.5,
            duration_s: 1.0,
            completed: true,
            spun: false,
            indices: Indices { p_gamma: ix[0], p_vy: ix[1], p_t: ix[2], p_kappa: ix[3] },
            max_abs_beta_deg: 0.0,
            max_abs_vy_mps: 0.0,
            max_abs_yaw_err_radps: 0.0,
            max_abs_slip: 0.0,
            cone_hits: 0,
            min_stability_index: None,
            wall_time_s: 0.0,
            realtime_factor: 1.0,
            step_us: Default::default(),
            fallbacks: 0,
            failure: None,
            torque_oscillation: Default::default(),
            longest_wheel_slip_s: 0.0,
            mean_abs_torque_add_nm: 0.0,
            maneuver: Map::new(),
            estimation: None,
        }
    }

    #[test]
    fn indices_are_normalized_by_the_worst_run() {
        let n = normalized_indices(&[summary("a", [0.2, 4.0, 0.0, 1.0]), summary("b", [0.1, 8.0, 0.0, 0.0])]);
        assert_eq!(n[0], [1.0, 0.5, 0.0, 1.0]);
        assert_eq!(n[1], [0.5, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn radar_chart_is_written() {
        let d = std::env::temp_dir().join(format!("evsc-radar-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let files = plot_radar(&[summary("a", [0.2, 4.0, 1.0, 1.0])], &d.join("radar")).unwrap();
        for f in files {
            assert!(std::fs::metadata(&f).unwrap().len() > 1000);
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
