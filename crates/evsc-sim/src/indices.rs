//! How a run is scored: the paper's four performance indices, extreme values and events, and the
//! figures of the standard maneuvers. Definitions in `docs/indices.md`.

use crate::course::Course;
use crate::log::Sample;
use crate::runner::RunOutput;
use crate::scenario::Steering;
use serde::Serialize;
use serde_json::{json, Map, Value};

/// Slip ratio beyond which Pκ counts, for every controller alike [-].
pub const EVAL_SLIP_LIMIT: f64 = 0.10;

/// The paper's performance indices (lower is better for all four).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Indices {
    /// Handling: RMS of γ − γref [rad/s].
    pub p_gamma: f64,
    /// Stability: ∫ |Vy| dt [m].
    pub p_vy: f64,
    /// Energy: ∫ Σ |ΔT_i ω_i| dt, the work of the additional torques [J].
    pub p_t: f64,
    /// Anti-skid: ∫ Σ max(0, |κ_i| − 0.1) dt [s].
    pub p_kappa: f64,
}

/// Step-time statistics [µs].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepTimes {
    pub median: f64,
    pub p99: f64,
    pub max: f64,
}

fn step_times(log: &[Sample]) -> StepTimes {
    let mut v: Vec<f64> = log.iter().map(|s| s.step_time * 1e6).filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return StepTimes::default();
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    StepTimes { median: at(0.5), p99: at(0.99), max: v[v.len() - 1] }
}

/// The summary of one run (`summary.json`; fields are added over time, never renamed).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub mu: f64,
    pub duration_s: f64,
    pub completed: bool,
    pub spun: bool,
    pub indices: Indices,
    pub max_abs_beta_deg: f64,
    pub max_abs_vy_mps: f64,
    pub max_abs_yaw_err_radps: f64,
    pub max_abs_slip: f64,
    pub cone_hits: usize,
    pub min_stability_index: Option<f64>,
    pub wall_time_s: f64,
    pub realtime_factor: f64,
    /// Wall time of the controller's step [µs]: median, 99th percentile, largest.
    pub step_us: StepTimes,
    /// Control steps in which the controller fell back (a solver did not converge).
    pub fallbacks: usize,
    /// Why the run stopped early, if a fault stopped it.
    pub failure: Option<String>,
    /// Figures of the maneuver (sine with dwell, step steer, lane change, μ-split).
    pub maneuver: Map<String, Value>,
}

fn max_abs(log: &[Sample], f: impl Fn(&Sample) -> f64) -> f64 {
    log.iter().map(|s| f(s).abs()).fold(0.0, f64::max)
}

/// Indices over a log with uniform spacing.
pub fn indices(log: &[Sample]) -> Indices {
    if log.len() < 2 {
        return Indices::default();
    }
    let dt = log[1].t - log[0].t;
    let n = log.len() - 1;
    let mut ix = Indices::default();
    let mut sq = 0.0;
    // Rectangle rule over the samples after the first (each closes a period).
    for s in &log[1..] {
        sq += (s.yaw_rate - s.yaw_rate_ref).powi(2);
        ix.p_vy += s.vy.abs() * dt;
        ix.p_t += (0..4).map(|i| (s.torque_add[i] * s.omega[i]).abs()).sum::<f64>() * dt;
        ix.p_kappa += s.slip.iter().map(|k| (k.abs() - EVAL_SLIP_LIMIT).max(0.0)).sum::<f64>() * dt;
    }
    ix.p_gamma = (sq / n as f64).sqrt();
    ix
}

/// The part of the log that is scored: all of it, or up to the moment the car spun (after a
/// spin slip ratios and tracking errors describe a sliding wreck, not the maneuver).
pub fn scored(out: &RunOutput) -> &[Sample] {
    match out.spun_at {
        Some(t) => {
            let n = out.log.iter().position(|s| s.t > t + 1e-9).unwrap_or(out.log.len());
            &out.log[..n]
        }
        None => &out.log,
    }
}

fn value_at(log: &[Sample], t: f64, f: impl Fn(&Sample) -> f64) -> Option<f64> {
    let i = log.iter().position(|s| s.t >= t - 1e-9)?;
    if i == 0 {
        return Some(f(&log[0]));
    }
    let (a, b) = (&log[i - 1], &log[i]);
    let w = (t - a.t) / (b.t - a.t);
    Some(f(a) + w * (f(b) - f(a)))
}

/// FMVSS 126 figures of a sine with dwell steered left first.
fn sine_dwell(out: &RunOutput, frequency: f64, dwell: f64, t_start: f64) -> Map<String, Value> {
    let log = &out.log;
    let (amp, a) = out.sine_dwell_amplitude.unwrap_or((f64::NAN, f64::NAN));
    let t_sign = t_start + 0.5 / frequency;
    let t_cos = t_start + 1.0 / frequency + dwell;
    // First peak of yaw rate after the steering changes sign (negative lobe).
    let peak = log
        .iter()
        .filter(|s| s.t >= t_sign && s.t <= t_cos + 1.0)
        .map(|s| -s.yaw_rate)
        .fold(f64::NEG_INFINITY, f64::max);
    let r1 = value_at(log, t_cos + 1.0, |s| -s.yaw_rate).map(|v| v / peak);
    let r175 = value_at(log, t_cos + 1.75, |s| -s.yaw_rate).map(|v| v / peak);
    // Lateral displacement of the CG 1.07 s after the beginning of steer, in the initial frame.
    let start = value_at(log, t_start, |s| s.psi).unwrap_or(0.0);
    let x0 = value_at(log, t_start, |s| s.x).unwrap_or(0.0);
    let y0 = value_at(log, t_start, |s| s.y).unwrap_or(0.0);
    let lat = value_at(log, t_start + 1.07, |s| -(s.x - x0) * start.sin() + (s.y - y0) * start.cos());
    let mut m = Map::new();
    m.insert("kind".into(), json!("sine-dwell"));
    m.insert("amplitude_deg".into(), json!(amp));
    m.insert("a_deg".into(), json!(a));
    m.insert("yaw_rate_peak_radps".into(), json!(peak));
    m.insert("yaw_ratio_1s".into(), json!(r1));
    m.insert("yaw_ratio_1_75s".into(), json!(r175));
    m.insert("lateral_displacement_m".into(), json!(lat));
    m.insert("pass_yaw_1s".into(), json!(r1.map(|r| r <= 0.35)));
    m.insert("pass_yaw_1_75s".into(), json!(r175.map(|r| r <= 0.20)));
    // The lateral-displacement criterion applies from 5 A on.
    let applies = a.is_finite() && amp >= 5.0 * a - 1e-9;
    m.insert("pass_lateral".into(), json!(if applies { lat.map(|l| l >= 1.83) } else { None }));
    m
}

fn step_steer(log: &[Sample], angle_deg: f64, rate_degps: f64, t_start: f64) -> Map<String, Value> {
    let t_end = log.last().map_or(0.0, |s| s.t);
    let tail: Vec<f64> = log.iter().filter(|s| s.t >= t_end - 0.5).map(|s| s.yaw_rate).collect();
    let steady = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let t50 = t_start + 0.5 * angle_deg.abs() / rate_degps;
    let t90 = log.iter().find(|s| s.t >= t_start && s.yaw_rate.abs() >= 0.9 * steady.abs()).map(|s| s.t);
    let peak = max_abs(log, |s| s.yaw_rate);
    let mut m = Map::new();
    m.insert("kind".into(), json!("step-steer"));
    m.insert("steady_yaw_rate_radps".into(), json!(steady));
    m.insert("response_time_s".into(), json!(t90.map(|t| t - t50)));
    m.insert("overshoot".into(), json!(peak / steady.abs() - 1.0));
    m
}

fn lane_change(log: &[Sample], course: &Course) -> Map<String, Value> {
    let exit = course.exit_x();
    let t_exit = exit.and_then(|x| log.iter().find(|s| s.x >= x).map(|s| s.t));
    let mut m = Map::new();
    m.insert("kind".into(), json!("lane-change"));
    m.insert("exit_time_s".into(), json!(t_exit));
    m.insert("max_abs_path_error_m".into(), json!(max_abs(log, |s| s.y - s.y_ref)));
    m
}

fn straight(log: &[Sample], t_brake: f64) -> Map<String, Value> {
    let x0 = value_at(log, t_brake, |s| s.x).unwrap_or(0.0);
    let mut m = Map::new();
    m.insert("kind".into(), json!("straight"));
    m.insert("distance_from_brake_m".into(), json!(log.last().map_or(0.0, |s| s.x - x0)));
    m.insert("max_abs_lateral_deviation_m".into(), json!(max_abs(log, |s| s.y)));
    m.insert("max_abs_heading_deg".into(), json!(max_abs(log, |s| s.psi).to_degrees()));
    m
}

/// Summary of a run.
pub fn summarize(out: &RunOutput) -> Summary {
    let log = scored(out);
    let spun = out.spun_at.is_some();
    let reached_exit = match out.course.exit_x() {
        Some(x) => out.log.iter().any(|s| s.x >= x),
        None => true,
    };
    let maneuver = match out.scenario.steering {
        Steering::SineDwell { frequency, dwell, t_start, .. } => sine_dwell(out, frequency, dwell, t_start),
        Steering::Step { angle_deg, rate_degps, t_start } => step_steer(log, angle_deg, rate_degps, t_start),
        Steering::Driver if out.course.exit_x().is_some() => lane_change(log, &out.course),
        Steering::Driver => straight(log, out.scenario.speed.t_start),
    };
    let min_xi = log
        .iter()
        .map(|s| s.stability_index)
        .filter(|v| v.is_finite())
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))));
    Summary {
        scenario: out.scenario.name.clone(),
        controller: out.controller.clone(),
        mu: out.mu,
        duration_s: out.sim_time,
        completed: reached_exit && !spun && out.failure.is_none(),
        spun,
        indices: indices(log),
        max_abs_beta_deg: max_abs(log, |s| s.beta).to_degrees(),
        max_abs_vy_mps: max_abs(log, |s| s.vy),
        max_abs_yaw_err_radps: max_abs(log, |s| s.yaw_rate - s.yaw_rate_ref),
        max_abs_slip: log.iter().flat_map(|s| s.slip.iter()).map(|k| k.abs()).fold(0.0, f64::max),
        cone_hits: out.cones_hit.len(),
        min_stability_index: min_xi,
        wall_time_s: out.wall_time,
        realtime_factor: if out.wall_time > 0.0 { out.sim_time / out.wall_time } else { f64::INFINITY },
        step_us: step_times(&out.log),
        fallbacks: out.log.iter().filter(|s| s.status == 1.0).count(),
        failure: out.failure.clone(),
        maneuver,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_of_a_synthetic_log() {
        let mut log = Vec::new();
        for k in 0..=100 {
            let mut s =
                Sample { t: k as f64 * 0.01, vy: 0.5, yaw_rate: 0.2, yaw_rate_ref: 0.1, ..Sample::default() };
            s.slip = [0.15, 0.0, -0.2, 0.05];
            s.torque_add = [100.0, 0.0, 0.0, 0.0];
            s.omega = [50.0; 4];
            log.push(s);
        }
        let ix = indices(&log);
        assert!((ix.p_gamma - 0.1).abs() < 1e-12);
        assert!((ix.p_vy - 0.5).abs() < 1e-12);
        assert!((ix.p_t - 5000.0).abs() < 1e-9);
        assert!((ix.p_kappa - 0.15).abs() < 1e-12);
    }
}
