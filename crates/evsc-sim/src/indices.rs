//! How a run is scored: the paper's four performance indices, extreme values and events, and the
//! figures of the standard maneuvers. Definitions in `docs/indices.md`.

use crate::course::Course;
use crate::driver::SpeedMode;
use crate::log::Sample;
use crate::metrics;
use crate::road::Road;
use crate::runner::RunOutput;
use crate::scenario::{Direction, Scenario, Steering};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{json, Map, Value};

/// A summary read back (a resumed campaign's records): `null`, how JSON writes a NaN, is NaN.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Slip ratio beyond which Pκ counts, for every controller alike [-].
pub const EVAL_SLIP_LIMIT: f64 = 0.10;

/// The paper's performance indices (lower is better for all four).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Indices {
    /// Handling: RMS of γ − γref [rad/s].
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_gamma: f64,
    /// Stability: ∫ |Vy| dt [m].
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_vy: f64,
    /// Energy: ∫ Σ |ΔT_i ω_i| dt, the work of the additional torques [J].
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_t: f64,
    /// Anti-skid: ∫ Σ max(0, |κ_i| − 0.1) dt [s].
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_kappa: f64,
}

/// Step-time statistics [µs].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepTimes {
    #[serde(deserialize_with = "f64_or_nan")]
    pub median: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub p99: f64,
    #[serde(deserialize_with = "f64_or_nan")]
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
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    #[serde(deserialize_with = "f64_or_nan")]
    pub mu: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub duration_s: f64,
    pub completed: bool,
    pub spun: bool,
    pub indices: Indices,
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_abs_beta_deg: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_abs_vy_mps: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_abs_yaw_err_radps: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_abs_slip: f64,
    pub cone_hits: usize,
    pub min_stability_index: Option<f64>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_time_s: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub realtime_factor: f64,
    /// Wall time of the controller's step [µs]: median, 99th percentile, largest.
    pub step_us: StepTimes,
    /// Control steps in which the controller fell back (a solver did not converge).
    pub fallbacks: usize,
    /// Why the run is not `completed`, in words, whenever it is not: the fault ("the simulation
    /// became non-finite …", a target out of reach), "spun at 9.70 s", or the unfinished maneuver
    /// ("time ran out 63 m before the end of the course", "stopped 12 m before the end of the
    /// course"). Null for a completed run.
    pub failure: Option<String>,
    /// Chatter of the additional torques.
    pub torque_oscillation: TorqueOscillation,
    /// Longest uninterrupted time [s] with a wheel's |slip ratio| beyond 0.2 while the car runs at
    /// 15 km/h or more (UN ECE R13 allows wheel lock below that speed).
    #[serde(deserialize_with = "f64_or_nan")]
    pub longest_wheel_slip_s: f64,
    /// Mean over the run of Σ|ΔT| over the four wheels [N·m]: how much the controller intervenes.
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean_abs_torque_add_nm: f64,
    /// Figures of the maneuver (sine with dwell, step steer, lane change, μ-split).
    pub maneuver: Map<String, Value>,
    /// How well the estimator did, when the controller ran on estimates.
    pub estimation: Option<EstimationErrors>,
}

/// The estimator against the plant's truth (`docs/estimation.md`). Each estimate is set against
/// the truth at the instant of the measurement it came from (the sample before it), at Vx ≥
/// [`ESTIMATION_MIN_SPEED`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimationErrors {
    /// RMS errors of Vx and Vy [m/s] and of the sideslip β [deg].
    #[serde(deserialize_with = "f64_or_nan")]
    pub vx_rms_mps: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub vy_rms_mps: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub beta_rms_deg: f64,
    /// Largest |Vy| error [m/s].
    #[serde(deserialize_with = "f64_or_nan")]
    pub vy_max_mps: f64,
    /// When the car first used half the road's friction (√(ax² + ay²) ≥ 0.5 μ g) [s], if it did.
    pub excited_at_s: Option<f64>,
    /// |μ̂ − μ| one second after that [-].
    pub mu_error_1s: Option<f64>,
    /// Longest stretch with μ̂ > μ + 0.1 while the car used half the friction or more [s].
    #[serde(deserialize_with = "f64_or_nan")]
    pub mu_over_s: f64,
    /// Periods with a sensor fault flagged.
    pub fault_periods: usize,
}

/// Below this speed the estimates are not scored [m/s] (the lateral filter relaxes to zero
/// below 3 m/s).
pub const ESTIMATION_MIN_SPEED: f64 = 5.0;

/// The estimation errors of a log, `None` when it holds no estimates.
pub fn estimation_errors(log: &[Sample]) -> Option<EstimationErrors> {
    if !log.iter().any(|s| s.est_vx.is_finite()) {
        return None;
    }
    let dt = if log.len() > 1 { log[1].t - log[0].t } else { 0.0 };
    let mu_true = |s: &Sample| s.mu.iter().copied().fold(f64::INFINITY, f64::min);
    let used = |s: &Sample| s.ax.hypot(s.ay) >= 0.5 * mu_true(s) * evsc_core::G;
    let (mut n, mut ex, mut ey, mut eb, mut vy_max) = (0usize, 0.0, 0.0, 0.0, 0.0f64);
    let (mut over, mut over_max) = (0.0, 0.0f64);
    let mut excited_at = None;
    let mut faults = 0;
    for w in log.windows(2) {
        let (truth, s) = (&w[0], &w[1]);
        if s.est_faults.is_finite() && s.est_faults != 0.0 {
            faults += 1;
        }
        if !s.est_vx.is_finite() || truth.vx < ESTIMATION_MIN_SPEED {
            continue;
        }
        n += 1;
        ex += (s.est_vx - truth.vx).powi(2);
        let e = s.est_vy - truth.vy;
        ey += e * e;
        vy_max = vy_max.max(e.abs());
        eb += (s.est_vy.atan2(s.est_vx) - truth.vy.atan2(truth.vx)).to_degrees().powi(2);
        if used(truth) {
            excited_at.get_or_insert(truth.t);
            over = if s.est_mu > mu_true(truth) + 0.1 { over + dt } else { 0.0 };
            over_max = over_max.max(over);
        } else {
            over = 0.0;
        }
    }
    let rms = |x: f64| if n > 0 { (x / n as f64).sqrt() } else { f64::NAN };
    let mu_error_1s = excited_at.and_then(|t0: f64| {
        let w = log.windows(2).find(|w| w[0].t >= t0 + 1.0 - 1e-9)?;
        Some((w[1].est_mu - mu_true(&w[0])).abs())
    });
    Some(EstimationErrors {
        vx_rms_mps: rms(ex),
        vy_rms_mps: rms(ey),
        beta_rms_deg: rms(eb),
        vy_max_mps: vy_max,
        excited_at_s: excited_at,
        mu_error_1s,
        mu_over_s: over_max,
        fault_periods: faults,
    })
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

/// One column of the log.
fn col(log: &[Sample], f: impl Fn(&Sample) -> f64) -> Vec<f64> {
    log.iter().map(f).collect()
}

/// NaN and infinities become null in the JSON.
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

fn opt(v: Option<f64>) -> Value {
    v.map_or(Value::Null, num)
}

/// FMVSS 126 figures of a sine with dwell (from the whole log: the standard's instants come after
/// the steering ends).
fn sine_dwell(
    out: &RunOutput,
    frequency: f64,
    dwell: f64,
    t_start: f64,
    first: Direction,
) -> Map<String, Value> {
    let log = &out.log;
    let (amp, a) = out.sine_dwell_amplitude.unwrap_or((f64::NAN, f64::NAN));
    let sign = first.sign();
    let t = col(log, |s| s.t);
    let t_reversal = t_start + 0.5 / frequency;
    let t_cos = t_start + 1.0 / frequency + dwell;
    let (peak, r1, r175) = metrics::sine_dwell_yaw(&t, &col(log, |s| s.yaw_rate), sign, t_reversal, t_cos);
    let lat = metrics::lateral_displacement(
        &t,
        &col(log, |s| s.x),
        &col(log, |s| s.y),
        &col(log, |s| s.psi),
        t_start,
        1.07,
        sign,
    );
    let pass_1 = r1.map(|r| r <= 0.35);
    let pass_175 = r175.map(|r| r <= 0.20);
    // The lateral-displacement criterion applies from 5 A on.
    // A relative tolerance: an amplitude written to a file as 5 A may read back a hair below it.
    let applies = a.is_finite() && amp >= 5.0 * a * (1.0 - 1e-6);
    let pass_lat = if applies { Some(lat.is_some_and(|l| l >= 1.83)) } else { None };
    let pass = pass_1 == Some(true) && pass_175 == Some(true) && pass_lat != Some(false);
    let mut m = Map::new();
    m.insert("kind".into(), json!("sine-dwell"));
    m.insert("direction".into(), json!(first.name()));
    m.insert("amplitude_deg".into(), num(amp));
    m.insert("a_deg".into(), num(a));
    m.insert("amplitude_over_a".into(), num(amp / a));
    m.insert("yaw_rate_peak_radps".into(), opt(peak));
    m.insert("yaw_ratio_1s".into(), opt(r1));
    m.insert("yaw_ratio_1_75s".into(), opt(r175));
    m.insert("lateral_displacement_m".into(), opt(lat));
    m.insert("pass_yaw_1s".into(), json!(pass_1));
    m.insert("pass_yaw_1_75s".into(), json!(pass_175));
    m.insert("pass_lateral".into(), json!(pass_lat));
    m.insert("pass".into(), json!(pass));
    if let Some(sis) = &out.sis {
        m.insert("sis_slope_g_per_deg".into(), num(sis.slope_g_per_deg));
        m.insert("sis_max_ay_g".into(), num(sis.max_ay_g));
    }
    m
}

/// Mean of `f` over the samples in `[from, to]`.
fn mean_over(log: &[Sample], from: f64, to: f64, f: impl Fn(&Sample) -> f64) -> Option<f64> {
    let v: Vec<f64> = log.iter().filter(|s| s.t >= from - 1e-9 && s.t <= to + 1e-9).map(f).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn step_steer(
    out: &RunOutput,
    log: &[Sample],
    angle_deg: Option<f64>,
    ay_g: Option<f64>,
    rate_degps: f64,
    t_start: f64,
) -> Map<String, Value> {
    let angle = angle_deg.or(out.handwheel_deg).unwrap_or(f64::NAN);
    let t_end = log.last().map_or(0.0, |s| s.t);
    // Steady state: the means of the last 0.5 s.
    let steady = |f: fn(&Sample) -> f64| mean_over(log, t_end - 0.5, t_end, f).unwrap_or(f64::NAN);
    let (gamma, ay, beta) = (steady(|s| s.yaw_rate), steady(|s| s.ay), steady(|s| s.beta));
    let t50 = t_start + 0.5 * angle.abs() / rate_degps;
    let after: Vec<&Sample> = log.iter().filter(|s| s.t >= t_start - 1e-9).collect();
    let t: Vec<f64> = after.iter().map(|s| s.t).collect();
    let yaw = metrics::step_response(&t, &after.iter().map(|s| s.yaw_rate).collect::<Vec<_>>(), t50, gamma);
    let lat = metrics::step_response(&t, &after.iter().map(|s| s.ay).collect::<Vec<_>>(), t50, ay);
    let mut m = Map::new();
    m.insert("kind".into(), json!("step-steer"));
    m.insert("angle_deg".into(), num(angle));
    m.insert("target_ay_g".into(), opt(ay_g));
    m.insert("steady_yaw_rate_radps".into(), num(gamma));
    m.insert("steady_ay_mps2".into(), num(ay));
    m.insert("yaw_rate_gain_1ps".into(), num(gamma / angle.to_radians()));
    m.insert("steady_beta_deg".into(), num(beta.to_degrees()));
    m.insert("response_time_s".into(), opt(yaw.response_time));
    m.insert("peak_response_time_s".into(), opt(yaw.peak_response_time));
    m.insert("overshoot".into(), num(yaw.overshoot));
    m.insert("lateral_acceleration_response_time_s".into(), opt(lat.response_time));
    m.insert("lateral_acceleration_overshoot".into(), num(lat.overshoot));
    m
}

fn lane_change(log: &[Sample], course: &Course) -> Map<String, Value> {
    let exit = course.exit_x();
    let t_exit = exit.and_then(|x| log.iter().find(|s| s.x >= x).map(|s| s.t));
    let speed_at_x = |x: Option<f64>| {
        let x = x?;
        // Interpolate the speed at the crossing of X.
        let i = log.iter().position(|s| s.x >= x)?;
        if i == 0 {
            return Some(log[0].vx * 3.6);
        }
        let (a, b) = (&log[i - 1], &log[i]);
        let w = (x - a.x) / (b.x - a.x);
        Some((a.vx + w * (b.vx - a.vx)) * 3.6)
    };
    let mut m = Map::new();
    m.insert("kind".into(), json!("lane-change"));
    m.insert("course".into(), json!(course.name));
    m.insert("exit_time_s".into(), json!(t_exit));
    m.insert("max_abs_path_error_m".into(), json!(max_abs(log, |s| s.y - s.y_ref)));
    m.insert("entry_speed_kmh".into(), opt(speed_at_x(course.entry_x())));
    m.insert("exit_speed_kmh".into(), opt(speed_at_x(exit)));
    m
}

/// A sine sweep is a calibration manoeuvre (`evsc calibrate`): its figures are the peaks it reached.
fn sweep(log: &[Sample]) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("kind".into(), json!("sweep"));
    m.insert("max_abs_yaw_rate_radps".into(), json!(max_abs(log, |s| s.yaw_rate)));
    m.insert("max_abs_ay_g".into(), json!(max_abs(log, |s| s.ay) / evsc_core::G));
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

/// Wheel slip beyond which the μ-split figures count a wheel as slipping [-].
pub const SPLIT_SLIP: f64 = 0.2;

/// μ-split braking or acceleration: the straight figures plus distance or time, yaw, sideslip,
/// the driver's correction and the slip stretches.
fn mu_split(log: &[Sample], scenario: &Scenario, braking: bool) -> Map<String, Value> {
    let mut m = straight(log, scenario.speed.t_start);
    let t0 = scenario.speed.t_start;
    let during: Vec<&Sample> = log.iter().filter(|s| s.t >= t0 - 1e-9).collect();
    let first = during.first().copied();
    let last = log.last();
    m.insert("kind".into(), json!(if braking { "mu-split-braking" } else { "mu-split-accel" }));
    if braking {
        let d = first.zip(last).map(|(a, b)| b.x - a.x);
        m.insert("stopping_distance_m".into(), opt(d));
    } else {
        let target = scenario.speed.limit_kmh.map(|k| k / 3.6);
        let t_reach = target.and_then(|v| during.iter().find(|s| s.vx >= v - 0.5 / 3.6)).map(|s| s.t - t0);
        m.insert("time_to_target_s".into(), opt(t_reach));
    }
    let mean = first.zip(last).and_then(|(a, b)| {
        let dt = b.t - a.t;
        (dt > 0.0).then(|| (b.vx - a.vx) / dt)
    });
    m.insert(if braking { "mean_decel_mps2" } else { "mean_accel_mps2" }.into(), opt(mean.map(|a| a.abs())));
    m.insert("max_abs_yaw_rate_radps".into(), json!(max_abs(log, |s| s.yaw_rate)));
    m.insert("max_abs_beta_deg".into(), json!(max_abs(log, |s| s.beta).to_degrees()));
    m.insert("max_abs_handwheel_deg".into(), json!(max_abs(log, |s| s.handwheel).to_degrees()));
    let dt = if log.len() > 1 { log[1].t - log[0].t } else { 0.0 };
    let over: Vec<bool> = log.iter().skip(1).map(|s| s.slip.iter().any(|k| k.abs() > SPLIT_SLIP)).collect();
    let (total, longest) = metrics::time_over(&over, dt);
    m.insert("time_slip_over_0_2_s".into(), json!(total));
    m.insert("longest_slip_over_0_2_s".into(), json!(longest));
    m
}

/// ISO 7975 braking in a turn.
fn braking_in_turn(out: &RunOutput, log: &[Sample], radius_m: Option<f64>) -> Map<String, Value> {
    let sc = &out.scenario;
    let tb = sc.speed.t_start;
    let steady = |f: fn(&Sample) -> f64| mean_over(log, tb - 0.5, tb, f);
    let (gamma, beta, speed) = (steady(|s| s.yaw_rate), steady(|s| s.beta), steady(|s| s.vx.hypot(s.vy)));
    // The steady circle: tangent to the velocity at brake start, of radius V/γ (the means over
    // the 0.5 s before braking).
    let circle = match (gamma, speed, value_at(log, tb, |s| s.x), value_at(log, tb, |s| s.y)) {
        (Some(g), Some(v), Some(x), Some(y)) if g.abs() > 1e-6 => {
            let course = value_at(log, tb, |s| s.psi + s.beta).unwrap_or(0.0);
            Some(metrics::Circle::tangent(x, y, course, v / g))
        }
        _ => None,
    };
    let stop = sc.stop_kmh / 3.6;
    let end = log.iter().rev().find(|s| s.vx >= stop && s.t >= tb).copied();
    let at1 = |f: fn(&Sample) -> f64| {
        value_at(log, tb + 1.0, f).filter(|_| log.last().is_some_and(|l| l.t >= tb + 1.0 - 1e-9))
    };
    let dev = |x: Option<f64>, y: Option<f64>| Some(circle?.deviation(x?, y?));
    let diff = |a: Option<f64>, b: Option<f64>| Some(a? - b?);
    let mut m = Map::new();
    m.insert("kind".into(), json!("braking-in-turn"));
    m.insert("radius_m".into(), opt(radius_m));
    m.insert(
        "handwheel_deg".into(),
        opt(out.handwheel_deg.or(match sc.steering {
            Steering::Hold { angle_deg, .. } => angle_deg,
            _ => None,
        })),
    );
    m.insert("brake_ax_mps2".into(), json!(sc.speed.ax));
    m.insert("steady_radius_m".into(), opt(circle.map(|c| c.radius)));
    m.insert("steady_yaw_rate_radps".into(), opt(gamma));
    m.insert("steady_beta_deg".into(), opt(beta.map(f64::to_degrees)));
    m.insert("yaw_rate_dev_1s_radps".into(), opt(diff(at1(|s| s.yaw_rate), gamma)));
    m.insert("beta_dev_1s_deg".into(), opt(diff(at1(|s| s.beta), beta).map(f64::to_degrees)));
    m.insert("yaw_rate_dev_end_radps".into(), opt(diff(end.map(|s| s.yaw_rate), gamma)));
    m.insert("beta_dev_end_deg".into(), opt(diff(end.map(|s| s.beta), beta).map(f64::to_degrees)));
    m.insert("path_deviation_1s_m".into(), opt(dev(at1(|s| s.x), at1(|s| s.y))));
    m.insert("path_deviation_end_m".into(), opt(dev(end.map(|s| s.x), end.map(|s| s.y))));
    m.insert("end_time_s".into(), opt(end.map(|s| s.t)));
    m.insert("spun".into(), json!(out.spun_at.is_some()));
    m
}

/// Chatter of the additional torques (docs/indices.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TorqueOscillation {
    /// Share of the ΔT power above 10 Hz, power-weighted over the wheels [-].
    #[serde(deserialize_with = "f64_or_nan")]
    pub hf_share: f64,
    /// Direction reversals of ΔT per second (5 N·m hysteresis), the largest over the wheels [1/s].
    #[serde(deserialize_with = "f64_or_nan")]
    pub reversals_per_s: f64,
}

/// The chatter index over a log (its first sample, before any control, left out).
pub fn torque_oscillation(log: &[Sample]) -> TorqueOscillation {
    if log.len() < 3 {
        return TorqueOscillation::default();
    }
    let dt = log[1].t - log[0].t;
    let wheels: Vec<Vec<f64>> = (0..4).map(|i| log[1..].iter().map(|s| s.torque_add[i]).collect()).collect();
    let refs: Vec<&[f64]> = wheels.iter().map(|w| w.as_slice()).collect();
    TorqueOscillation {
        hf_share: metrics::hf_share(&refs, dt, metrics::CHATTER_HZ, metrics::CHATTER_MIN_RMS),
        reversals_per_s: wheels
            .iter()
            .map(|w| metrics::reversals_per_s(w, dt, metrics::CHATTER_HYSTERESIS))
            .fold(0.0, f64::max),
    }
}

/// Why the run is not complete, in words: a fault, a spin, or the maneuver left unfinished.
pub fn failure_reason(out: &RunOutput) -> Option<String> {
    out.failure
        .clone()
        .or_else(|| out.spun_at.map(|t| format!("spun at {t:.2} s")))
        .or_else(|| out.incomplete.clone())
}

/// Summary of a run.
pub fn summarize(out: &RunOutput) -> Summary {
    let log = scored(out);
    let spun = out.spun_at.is_some();
    let sc = &out.scenario;
    let mut maneuver = match sc.steering {
        Steering::SineDwell { frequency, dwell, t_start, first, .. } => {
            sine_dwell(out, frequency, dwell, t_start, first)
        }
        Steering::Step { angle_deg, ay_g, rate_degps, t_start } => {
            step_steer(out, log, angle_deg, ay_g, rate_degps, t_start)
        }
        Steering::Hold { radius_m, .. } => braking_in_turn(out, log, radius_m),
        Steering::Sweep { .. } => sweep(log),
        Steering::Driver if out.course.exit_x().is_some() => lane_change(log, &out.course),
        Steering::Driver => {
            let split = matches!(sc.road, Road::Split { .. });
            let braking = sc.speed.mode == SpeedMode::Track && sc.speed.ax < 0.0;
            let accel =
                sc.speed.mode == SpeedMode::Full || (sc.speed.mode == SpeedMode::Track && sc.speed.ax > 0.0);
            if split && (braking || accel) {
                mu_split(log, sc, braking)
            } else {
                straight(log, sc.speed.t_start)
            }
        }
    };
    if out.log.len() < 2 {
        // Nothing ran (a target out of reach, A undefined): no figures to measure.
        maneuver.retain(|k, _| k == "kind");
    }
    let failure = failure_reason(out);
    let completed = failure.is_none();
    if maneuver.get("kind") == Some(&json!("lane-change")) {
        maneuver.insert("pass".into(), json!(completed && out.cones_hit.is_empty() && !spun));
    }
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
        completed,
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
        failure,
        torque_oscillation: torque_oscillation(log),
        longest_wheel_slip_s: longest_wheel_slip(log),
        mean_abs_torque_add_nm: mean_abs_torque_add(log),
        maneuver,
        estimation: estimation_errors(&out.log),
    }
}

/// Wheel slip counts from this vehicle speed up [m/s] (15 km/h, UN ECE R13 Annex 13).
pub const WHEEL_SLIP_MIN_SPEED: f64 = 15.0 / 3.6;

/// Longest stretch [s] with a wheel's |κ| > 0.2 at Vx ≥ [`WHEEL_SLIP_MIN_SPEED`].
pub fn longest_wheel_slip(log: &[Sample]) -> f64 {
    let dt = if log.len() > 1 { log[1].t - log[0].t } else { 0.0 };
    let over: Vec<bool> = log
        .iter()
        .skip(1)
        .map(|s| s.vx >= WHEEL_SLIP_MIN_SPEED && s.slip.iter().any(|k| k.abs() > SPLIT_SLIP))
        .collect();
    metrics::time_over(&over, dt).1
}

/// Mean of Σ|ΔT| [N·m] over the samples after the first.
pub fn mean_abs_torque_add(log: &[Sample]) -> f64 {
    if log.len() < 2 {
        return 0.0;
    }
    log[1..].iter().map(|s| s.torque_add.iter().map(|t| t.abs()).sum::<f64>()).sum::<f64>()
        / (log.len() - 1) as f64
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

    #[test]
    fn wheel_slip_counts_only_above_15_kmh_and_torque_is_averaged() {
        let mut log = Vec::new();
        for k in 0..=100 {
            // 20 m/s falling by 0.2 m/s a sample: 4.17 m/s (15 km/h) is passed after sample 79.
            let vx = 20.0 - 0.2 * k as f64;
            let mut s = Sample { t: k as f64 * 0.01, vx, ..Sample::default() };
            // A locked wheel from sample 50 to the end, and a short stretch at 10..15.
            if k >= 50 || (10..15).contains(&k) {
                s.slip = [0.0, -1.0, 0.0, 0.0];
            }
            s.torque_add = [100.0, -100.0, 0.0, 50.0];
            log.push(s);
        }
        // Samples 50..=79 are above 15 km/h: 30 periods.
        assert!((longest_wheel_slip(&log) - 0.30).abs() < 1e-9, "{}", longest_wheel_slip(&log));
        assert!((mean_abs_torque_add(&log) - 250.0).abs() < 1e-9);
        assert_eq!(mean_abs_torque_add(&log[..1]), 0.0);
    }
}
