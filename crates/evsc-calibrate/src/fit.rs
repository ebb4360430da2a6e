//! The identification: from logs to the car's understeer gradient, axle cornering stiffnesses,
//! lateral relaxation, roll gradient and sensor offsets, each with a 95 % interval or refused with
//! the manoeuvre it needs (`docs/calibration.md`, "How the fit works").
//!
//! The model is the linear bicycle with lagged tire forces. With the axle forces from the body's
//! equations of motion (declared mass, yaw inertia and CG position),
//!
//! ```text
//! Fyf = (m Ay Lr + Iz γ')/L,   Fyr = (m Ay Lf − Iz γ')/L
//! αf − αr = δ − L γ/Vx         (kinematics: no lateral speed needed)
//! αi = (Fyi + τ Fyi')/Ci,      τ = σ/Vx (first-order tire relaxation of length σ)
//! ```
//!
//! so that `δ − L γ/Vx = Kus (Ay + τ Ay') + Kd (γ' + τ γ'') + c0 + c1/Vx`, linear in the understeer
//! gradient `Kus = m (Lr/Cf − Lf/Cr)/L` and `Kd = Iz (1/Cf + 1/Cr)/L`, with `c0`, `c1` taking what
//! is left of the steering and gyro offsets. σ is found by a line search on the residual. Cf and
//! Cr follow from Kus and Kd; they are apart only when the logs hold transient steering (steps, a
//! sweep), where γ' moves independently of Ay.

use crate::log::{Error, Log};
use crate::signal::{derivative, lowpass, mean_std, resample, runs_at_least};
use evsc_core::params::{Params, Tire};
use evsc_core::G;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// The fit's time grid [s].
pub const DT: f64 = 0.01;
/// Cut-off of the zero-phase low-pass applied to every signal [Hz].
pub const CUTOFF_HZ: f64 = 4.0;
/// Cut-off of the filter that finds steady running [Hz].
pub const STEADY_CUTOFF_HZ: f64 = 1.0;
/// Below this speed samples are left out (slip angles are ill-conditioned) [m/s].
pub const MIN_SPEED: f64 = 8.0;
/// The linear range: samples up to this lateral acceleration [m/s²].
pub const LINEAR_AY: f64 = 0.4 * G;
/// A straight run for the offsets, and a steady state for the roll gradient, last at least [s].
pub const STEADY_TIME: f64 = 1.0;
/// Nearby samples are not independent (the filter and the car's own dynamics correlate them):
/// intervals count one independent sample per this time [s].
pub const CORRELATION_TIME: f64 = 0.1;

/// What the fit takes as declared: what scales, a tape and the steering's specification give.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Declared {
    pub mass: f64,
    pub yaw_inertia: f64,
    pub lf: f64,
    pub lr: f64,
    pub track: f64,
    pub steering_ratio: f64,
    pub wheel_radius: f64,
    /// The controllers' LuGre tire, to which the axle stiffnesses are fitted as scale factors.
    pub tire: Tire,
    /// The estimator's load sensitivity of cornering stiffness, kept when the axle loads are too
    /// close to tell it.
    pub estimator_load: f64,
}

impl Declared {
    /// The declared car of a parameter set (`[vehicle]` and `[tire]`: what the controllers read).
    pub fn of(p: &Params) -> Self {
        let v = &p.vehicle;
        Declared {
            mass: v.mass,
            yaw_inertia: v.yaw_inertia,
            lf: v.lf,
            lr: v.lr,
            track: v.track,
            steering_ratio: v.steering_ratio,
            wheel_radius: v.wheel_radius,
            tire: p.tire,
            estimator_load: p.estimation.tire_cornering_load,
        }
    }

    pub fn wheelbase(&self) -> f64 {
        self.lf + self.lr
    }

    /// Static axle loads, front and rear [N].
    pub fn axle_loads(&self) -> [f64; 2] {
        let w = self.mass * G / self.wheelbase();
        [w * self.lr, w * self.lf]
    }
}

/// An identified value with its 95 % interval (± `ci95`) and the independent samples behind it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub ci95: f64,
    pub samples: usize,
}

impl Estimate {
    /// The interval as a share of the value.
    pub fn relative(&self) -> f64 {
        self.ci95 / self.value.abs().max(f64::MIN_POSITIVE)
    }
}

/// Identified, or refused with the reason (the manoeuvre that is missing).
pub type Fitted = Result<Estimate, String>;

/// Steady yaw gain at one speed: measured (mean over its quasi-steady samples) and the fitted model's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GainPoint {
    pub speed: f64,
    pub measured: f64,
    pub fitted: f64,
    pub samples: usize,
}

/// A step steer's yaw response time (ISO 7401: 50 % of the steering to 90 % of the steady yaw
/// rate), measured and the fitted model's on the same steering.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepResponse {
    pub log: String,
    pub speed: f64,
    pub measured: f64,
    pub fitted: f64,
}

/// How much of each log the fit used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LogUse {
    pub name: String,
    pub duration: f64,
    pub max_ay_g: f64,
    pub straight_s: f64,
    pub steady_s: f64,
    pub linear_s: f64,
}

/// Everything `evsc calibrate` finds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Calibration {
    pub logs: Vec<LogUse>,
    /// Offsets of the road-wheel angle [rad], the gyro [rad/s] and the lateral accelerometer [m/s²].
    pub steering_offset: Fitted,
    pub gyro_offset: Fitted,
    pub ay_offset: Fitted,
    /// Body roll the lateral accelerometer sees, per lateral acceleration [rad/(m/s²)].
    pub roll_gradient: Fitted,
    /// Understeer gradient Kus(V) = `understeer` + `understeer_speed` V² [rad/(m/s²)], and its value
    /// at `reference_speed`.
    pub understeer: Fitted,
    pub understeer_speed: Fitted,
    pub understeer_ref: Fitted,
    /// The handling curve δ − Lγ/V = (k0 + k2 V²) Ay + k3 Ay³ apart: its small-Ay gradient k0
    /// [rad/(m/s²)] and its cubic k3 [rad·s⁴/m³] (`understeer` is k0 plus k3 times the mean
    /// square of 0.05–0.4 g, ISO 4138's secant).
    pub understeer_linear: Fitted,
    pub understeer_cubic: Fitted,
    /// Axle cornering stiffnesses [N/rad].
    pub cornering_front: Fitted,
    pub cornering_rear: Fitted,
    /// Lateral relaxation length of the tires [m].
    pub relaxation_length: Fitted,
    /// The axles' stiffnesses as multiples of the LuGre tire's at static load [-].
    pub lateral_scale_front: Fitted,
    pub lateral_scale_rear: Fitted,
    /// The estimator's tire: cornering stiffness per load at 4 kN [1/rad] and its load sensitivity.
    pub estimator_stiffness: Fitted,
    pub estimator_load: Fitted,
    pub gain: Vec<GainPoint>,
    pub steps: Vec<StepResponse>,
    /// Points of the handling diagram (Ay [m/s²], δ − Lγ/Vx [rad]), quasi-steady samples.
    pub handling: Vec<(f64, f64)>,
    /// RMS of the dynamic fit's residual [rad] and its samples.
    pub residual_rms: f64,
    /// Lateral force per load against slip angle, front and rear, where the logs have Vy.
    pub axle_curves: Option<[Vec<(f64, f64)>; 2]>,
    /// The speed at which the LuGre scale factors are taken [m/s].
    pub reference_speed: f64,
    /// The declared car's static axle loads, front and rear [N].
    pub axle_loads: [f64; 2],
}

/// One log on the fit's grid, filtered.
struct Prepared {
    name: String,
    t: Vec<f64>,
    vx: Vec<f64>,
    delta: Vec<f64>,
    gamma: Vec<f64>,
    ay: Vec<f64>,
    vy: Option<Vec<f64>>,
    dgamma: Vec<f64>,
    ddgamma: Vec<f64>,
    day: Vec<f64>,
    dvx: Vec<f64>,
    /// Rates of the yaw rate and the steering through a slower filter ([`STEADY_CUTOFF_HZ`]),
    /// which tell steady running from noise.
    slow_dgamma: Vec<f64>,
    slow_ddelta: Vec<f64>,
    slow_gamma_wheels: Option<Vec<f64>>,
    /// Away from the log's ends, where the filter has no transient.
    inner: Vec<bool>,
}

fn prepare(log: &Log, d: &Declared) -> Prepared {
    let r = |x: &[f64]| lowpass(&resample(&log.t, x, DT), DT, CUTOFF_HZ);
    let slow = |x: &[f64]| lowpass(&resample(&log.t, x, DT), DT, STEADY_CUTOFF_HZ);
    let vx = match (&log.vx, &log.omega) {
        (Some(v), _) => r(v),
        // The rear wheels are not steered; their mean is the body's speed when they do not slip.
        (None, Some(w)) => {
            let v: Vec<f64> = (0..log.len()).map(|i| 0.5 * (w[2][i] + w[3][i]) * d.wheel_radius).collect();
            r(&v)
        }
        (None, None) => unreachable!("a log has vx or the wheel speeds"),
    };
    let wheel_yaw = log.omega.as_ref().map(|w| {
        (0..log.len()).map(|i| (w[3][i] - w[2][i]) * d.wheel_radius / d.track).collect::<Vec<f64>>()
    });
    let slow_gamma_wheels = wheel_yaw.as_deref().map(slow);
    let slow_dgamma = derivative(&slow(&log.yaw_rate), DT);
    let slow_ddelta: Vec<f64> =
        derivative(&slow(&log.handwheel), DT).iter().map(|h| h / d.steering_ratio).collect();
    let delta: Vec<f64> = r(&log.handwheel).iter().map(|h| h / d.steering_ratio).collect();
    let gamma = r(&log.yaw_rate);
    let ay = r(&log.ay);
    let n = gamma.len();
    let t: Vec<f64> = (0..n).map(|k| log.t[0] + k as f64 * DT).collect();
    let dgamma = derivative(&gamma, DT);
    let ddgamma = derivative(&dgamma, DT);
    let edge = (0.5 / DT) as usize;
    Prepared {
        name: log.name.clone(),
        inner: (0..n).map(|k| k >= edge && k + edge < n).collect(),
        day: derivative(&ay, DT),
        dvx: derivative(&vx, DT),
        slow_dgamma,
        slow_ddelta,
        slow_gamma_wheels,
        vy: log.vy.as_ref().map(|v| r(v)),
        t,
        vx,
        delta,
        gamma,
        ay,
        dgamma,
        ddgamma,
    }
}

/// Samples running straight at speed: no yaw (by the wheels where there are wheel speeds),
/// steering near its zero and still.
fn straight_mask(p: &Prepared) -> Vec<bool> {
    let m: Vec<bool> = (0..p.t.len())
        .map(|k| {
            let yaw = p.slow_gamma_wheels.as_ref().map_or(p.gamma[k], |g| g[k]);
            p.inner[k]
                && p.vx[k] > 5.0
                && yaw.abs() < 0.01
                && p.delta[k].abs() < 0.005
                && p.slow_ddelta[k].abs() < 0.001
                && p.slow_dgamma[k].abs() < 0.01
        })
        .collect();
    runs_at_least(&m, (STEADY_TIME / DT) as usize)
}

/// Samples in a steady turn: yaw rate, steering and speed still for at least [`STEADY_TIME`].
fn steady_mask(p: &Prepared) -> Vec<bool> {
    let m: Vec<bool> = (0..p.t.len())
        .map(|k| {
            p.inner[k]
                && p.vx[k] > MIN_SPEED
                && p.slow_dgamma[k].abs() < 0.004
                && p.slow_ddelta[k].abs() < 0.0005
                && p.dvx[k].abs() < 0.3
                && p.ay[k].abs() > 0.05 * G
        })
        .collect();
    runs_at_least(&m, (STEADY_TIME / DT) as usize)
}

/// Independent samples among `n` on the grid.
fn independent(n: usize) -> usize {
    ((n as f64 * DT / CORRELATION_TIME) as usize).max(1)
}

/// The mean of `x` over the marked samples of every log, with its interval.
fn offset(logs: &[Prepared], masks: &[Vec<bool>], x: impl Fn(&Prepared, usize) -> f64) -> Fitted {
    let vals: Vec<f64> = logs
        .iter()
        .zip(masks)
        .flat_map(|(p, m)| (0..p.t.len()).filter(|&k| m[k]).map(|k| x(p, k)).collect::<Vec<_>>())
        .collect();
    if vals.is_empty() {
        return Err(format!(
            "no straight run of {STEADY_TIME} s at speed in the logs; drive straight before or after a manoeuvre"
        ));
    }
    let (m, s, n) = mean_std(vals.iter().copied());
    let ni = independent(n);
    Ok(Estimate { value: m, ci95: 1.96 * s / (ni as f64).sqrt(), samples: ni })
}

/// Least squares `y ≈ X β` with the covariance of β, the residual RMS and the residuals.
struct Ls {
    beta: DVector<f64>,
    cov: DMatrix<f64>,
    rms: f64,
}

fn least_squares(rows: &[Vec<f64>], y: &[f64], independent_samples: usize) -> Option<Ls> {
    let (n, p) = (rows.len(), rows.first()?.len());
    if n <= p + 2 {
        return None;
    }
    let x = DMatrix::from_fn(n, p, |i, j| rows[i][j]);
    let yv = DVector::from_column_slice(y);
    // Columns scaled to unit norm so that the normal equations stay well conditioned.
    let scale: Vec<f64> = (0..p).map(|j| x.column(j).norm().max(1e-300)).collect();
    let xs = DMatrix::from_fn(n, p, |i, j| x[(i, j)] / scale[j]);
    let xtx = xs.transpose() * &xs;
    let inv = xtx.clone().try_inverse()?;
    // Refuse a nearly singular problem: the directions it cannot tell apart.
    let eig = xtx.symmetric_eigenvalues();
    if eig.min() <= 1e-10 * eig.max() {
        return None;
    }
    let bs = &inv * (xs.transpose() * &yv);
    let resid = &yv - &xs * &bs;
    let sigma2 = resid.norm_squared() / (n - p) as f64;
    // The residuals of neighbouring samples are correlated: inflate the variance to the
    // independent samples.
    let inflate = n as f64 / independent_samples.max(p + 1) as f64;
    let beta = DVector::from_fn(p, |j, _| bs[j] / scale[j]);
    let cov = DMatrix::from_fn(p, p, |i, j| inv[(i, j)] * sigma2 * inflate / (scale[i] * scale[j]));
    Some(Ls { beta, cov, rms: (resid.norm_squared() / n as f64).sqrt() })
}

/// What the dynamic fit needs of each sample.
struct Row {
    vx: f64,
    y: f64,
    ay: f64,
    day: f64,
    dgamma: f64,
    ddgamma: f64,
}

fn dynamic_fit(rows: &[Row], sigma: f64, with_speed_term: bool, n_ind: usize) -> Option<Ls> {
    let x: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            let tau = sigma / r.vx;
            let ay = r.ay + tau * r.day;
            let mut v = vec![ay, r.dgamma + tau * r.ddgamma, 1.0, ay * ay * ay];
            if with_speed_term {
                v.push(ay * r.vx * r.vx);
                v.push(1.0 / r.vx);
            }
            v
        })
        .collect();
    let y: Vec<f64> = rows.iter().map(|r| r.y).collect();
    least_squares(&x, &y, n_ind)
}

/// Runs the whole identification on `logs` of a car declared as `d`.
pub fn calibrate(logs: &[Log], d: &Declared) -> Result<Calibration, Error> {
    if logs.is_empty() {
        return Err(Error("no logs given".into()));
    }
    let prepared: Vec<Prepared> = logs.iter().map(|l| prepare(l, d)).collect();
    let l = d.wheelbase();
    let straight: Vec<Vec<bool>> = prepared.iter().map(straight_mask).collect();
    let steady: Vec<Vec<bool>> = prepared.iter().map(steady_mask).collect();

    // 1. Offsets, from straight running: the car goes straight when its steering is at zero.
    let steering_offset = offset(&prepared, &straight, |p, k| p.delta[k]);
    let gyro_offset = offset(&prepared, &straight, |p, k| p.gamma[k]);
    let ay_offset = offset(&prepared, &straight, |p, k| p.ay[k]);
    let off = |f: &Fitted| f.as_ref().map_or(0.0, |e| e.value);
    let (o_delta, o_gamma, o_ay) = (off(&steering_offset), off(&gyro_offset), off(&ay_offset));

    // 2. Roll gradient, from steady turns: there Ay = Vx γ, and the accelerometer, rolled with the
    //    body, sees (1 + g kφ) of it.
    let mut num = 0.0;
    let mut den = 0.0;
    let mut pts = Vec::new();
    for (p, m) in prepared.iter().zip(&steady) {
        for k in (0..p.t.len()).filter(|&k| m[k]) {
            let kin = p.vx[k] * (p.gamma[k] - o_gamma);
            let meas = p.ay[k] - o_ay;
            num += kin * meas;
            den += kin * kin;
            pts.push((kin, meas));
        }
    }
    let spread = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
        - pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let roll_gradient: Fitted = if pts.len() * 10 < (STEADY_TIME / DT) as usize * 10 || spread < 0.1 * G {
        Err("no steady turn of 1 s in the logs (or all at one lateral acceleration): drive a ramp steer held at \
             its end (ISO 4138) or step steers to the left and to the right"
            .into())
    } else {
        let s = num / den;
        let var = pts.iter().map(|(x, y)| (y - s * x).powi(2)).sum::<f64>() / (pts.len() - 1) as f64;
        let ni = independent(pts.len());
        let ci = 1.96 * (var / den * pts.len() as f64 / ni as f64).sqrt() / G;
        // A body rolls out of the turn: a negative gradient within its interval of zero is none.
        let k = (s - 1.0) / G;
        Ok(Estimate { value: if k < 0.0 && k + ci >= 0.0 { 0.0 } else { k }, ci95: ci, samples: ni })
    };
    let ay_gain = 1.0 + G * roll_gradient.as_ref().map_or(0.0, |e| e.value);

    // 3. The dynamic fit over the linear range.
    let mut rows = Vec::new();
    let mut handling = Vec::new();
    let mut axle_curves: Option<[Vec<(f64, f64)>; 2]> = None;
    let [fzf, fzr] = d.axle_loads();
    let mut used = Vec::new();
    for (i, p) in prepared.iter().enumerate() {
        let mut linear = 0;
        for k in (0..p.t.len()).filter(|&k| p.inner[k]) {
            let ay = (p.ay[k] - o_ay) / ay_gain;
            if p.vx[k] < MIN_SPEED || ay.abs() > LINEAR_AY || p.dvx[k].abs() > 1.0 {
                continue;
            }
            linear += 1;
            let y = (p.delta[k] - o_delta) - l * (p.gamma[k] - o_gamma) / p.vx[k];
            if k % 5 == 0 {
                rows.push(Row {
                    vx: p.vx[k],
                    y,
                    ay,
                    day: p.day[k] / ay_gain,
                    dgamma: p.dgamma[k],
                    ddgamma: p.ddgamma[k],
                });
            }
            if steady[i][k] && k % 10 == 0 {
                handling.push((ay, y));
            }
            if let Some(vy) = &p.vy {
                if k % 5 == 0 {
                    let (g, v) = (p.gamma[k] - o_gamma, p.vx[k]);
                    let af = (p.delta[k] - o_delta) - (vy[k] + d.lf * g) / v;
                    let ar = -(vy[k] - d.lr * g) / v;
                    let ff = (d.mass * ay * d.lr + d.yaw_inertia * p.dgamma[k]) / l;
                    let fr = (d.mass * ay * d.lf - d.yaw_inertia * p.dgamma[k]) / l;
                    let c = axle_curves.get_or_insert_with(Default::default);
                    c[0].push((af, ff / fzf));
                    c[1].push((ar, fr / fzr));
                }
            }
        }
        let count = |m: &Vec<bool>| m.iter().filter(|v| **v).count() as f64 * DT;
        used.push(LogUse {
            name: p.name.clone(),
            duration: p.t.last().unwrap_or(&0.0) - p.t[0],
            max_ay_g: p.ay.iter().map(|a| ((a - o_ay) / ay_gain).abs()).fold(0.0, f64::max) / G,
            straight_s: count(&straight[i]),
            steady_s: count(&steady[i]),
            linear_s: linear as f64 * DT,
        });
    }
    let speeds = rows.iter().map(|r| r.vx);
    let (vmin, vmax) = (speeds.clone().fold(f64::INFINITY, f64::min), speeds.fold(0.0, f64::max));
    let with_speed_term = vmax > 1.2 * vmin;
    let n_ind = independent(rows.len() * 5);
    let rss = |sigma: f64| dynamic_fit(&rows, sigma, with_speed_term, n_ind).map_or(f64::INFINITY, |f| f.rms);
    // Without turning there is nothing to fit: the car must have been at 0.1 g at least.
    let reach = rows.iter().map(|r| r.ay.abs()).fold(0.0, f64::max);
    let no_linear = || {
        format!(
            "the logs do not turn the car in the linear range (above 8 m/s, 0.1 to 0.4 g; they reach {:.2} g): drive \
             a ramp steer (ISO 4138), step steers (ISO 7401) or a sine sweep at speed",
            reach / G
        )
    };
    let sigma = evsc_core::math::maximize(|s| -rss(s), 0.0, 2.0, 20).0;
    let fit = if reach >= 0.1 * G { dynamic_fit(&rows, sigma, with_speed_term, n_ind) } else { None };
    let reference_speed =
        if rows.is_empty() { 20.0 } else { rows.iter().map(|r| r.vx).sum::<f64>() / rows.len() as f64 };
    // δ − Lγ/V = (k0 + k2 V²) Ay + k3 Ay³ + …: the understeer grows with speed (k2) and with
    // lateral acceleration (k3). What the linear reference gets is the secant over 0.05–0.4 g
    // (ISO 4138's figure over the linear range): k0 + S k3, S the slope of Ay³ against Ay on an
    // even grid there. The axles are apart at small slip: from k0 + k2 V², at the logs' mean speed.
    let grid: Vec<f64> = (0..8).map(|i| (0.05 + 0.35 * i as f64 / 7.0) * G).collect();
    let gm = grid.iter().sum::<f64>() / 8.0;
    let cube = grid.iter().map(|a| a.powi(3)).sum::<f64>() / 8.0;
    let secant_s = grid.iter().map(|a| (a - gm) * (a.powi(3) - cube)).sum::<f64>()
        / grid.iter().map(|a| (a - gm).powi(2)).sum::<f64>();
    let (
        understeer,
        understeer_speed,
        understeer_ref,
        kd,
        residual_rms,
        cov,
        understeer_linear,
        understeer_cubic,
    ) = match &fit {
        Some(f) => {
            let c = &f.cov;
            let v2 = reference_speed.powi(2);
            // A linear combination of the coefficients, with its variance.
            let combo = |w: &[(usize, f64)]| {
                let value: f64 = w.iter().map(|&(j, a)| a * f.beta[j]).sum();
                let var: f64 =
                    w.iter().flat_map(|&(i, a)| w.iter().map(move |&(j, b)| a * b * c[(i, j)])).sum();
                (value, var)
            };
            let e = |(value, var): (f64, f64)| Estimate {
                value,
                ci95: 1.96 * var.max(0.0).sqrt(),
                samples: n_ind,
            };
            let speed_w = if with_speed_term { v2 } else { 0.0 };
            let secant = [(0, 1.0), (3, secant_s)];
            let secant_ref: Vec<(usize, f64)> =
                if with_speed_term { vec![(0, 1.0), (3, secant_s), (4, speed_w)] } else { secant.to_vec() };
            let linear_ref: Vec<(usize, f64)> =
                if with_speed_term { vec![(0, 1.0), (4, speed_w)] } else { vec![(0, 1.0)] };
            let (kl, var_l) = combo(&linear_ref);
            let cross: f64 = linear_ref.iter().map(|&(i, a)| a * c[(i, 1)]).sum();
            let cov2 = DMatrix::from_row_slice(2, 2, &[var_l, cross, cross, c[(1, 1)]]);
            let speed: Fitted = if with_speed_term {
                Ok(e(combo(&[(4, 1.0)])))
            } else {
                Err("the logs are all at one speed: drive the step steers at 50, 80 and 110 km/h".into())
            };
            let linear = Estimate { value: kl, ci95: 1.96 * var_l.sqrt(), samples: n_ind };
            (
                Ok(e(combo(&secant))),
                speed,
                Ok(e(combo(&secant_ref))),
                Ok(e(combo(&[(1, 1.0)]))),
                f.rms,
                Some((cov2, linear)),
                Ok(e(combo(&[(0, 1.0)]))),
                Ok(e(combo(&[(3, 1.0)]))),
            )
        }
        None => (
            Err(no_linear()),
            Err(no_linear()),
            Err(no_linear()),
            Err(no_linear()),
            f64::NAN,
            None,
            Err(no_linear()),
            Err(no_linear()),
        ),
    };
    let transient =
        "the steering in the logs is too slow to tell the axles apart: add step steers (ISO 7401) or a \
                     sine sweep";
    // Cf and Cr from (Kus, Kd), their intervals by the Jacobian.
    let (cornering_front, cornering_rear) = match (&understeer_ref, &kd, &cov) {
        (Ok(_), Ok(kd), Some((cov, k))) if kd.value > 0.0 && kd.relative() < 0.3 => {
            let (m, iz) = (d.mass, d.yaw_inertia);
            let axles = |kus: f64, kd: f64| {
                let s = kd * l / iz;
                let dd = kus * l / m;
                let a = (dd + d.lf * s) / l;
                [1.0 / a, 1.0 / (s - a)]
            };
            let c = axles(k.value, kd.value);
            let h = [k.value.abs() * 1e-4 + 1e-9, kd.value * 1e-4];
            let ck = axles(k.value + h[0], kd.value);
            let cd = axles(k.value, kd.value + h[1]);
            let ci = |i: usize| {
                let j = [(ck[i] - c[i]) / h[0], (cd[i] - c[i]) / h[1]];
                let var =
                    j[0] * j[0] * cov[(0, 0)] + 2.0 * j[0] * j[1] * cov[(0, 1)] + j[1] * j[1] * cov[(1, 1)];
                1.96 * var.max(0.0).sqrt()
            };
            let est = |i: usize| {
                if c[i] > 0.0 && c[i].is_finite() {
                    Ok(Estimate { value: c[i], ci95: ci(i), samples: n_ind })
                } else {
                    Err(format!("the fit gives no positive stiffness ({:.0} N/rad): {transient}", c[i]))
                }
            };
            (est(0), est(1))
        }
        (Ok(_), _, _) => (Err(transient.into()), Err(transient.into())),
        _ => (Err(no_linear()), Err(no_linear())),
    };
    let relaxation_length = match &fit {
        Some(_) if cornering_front.is_ok() => {
            // The interval from where the residual rises by its standard error.
            let best = rss(sigma);
            let limit = best * (1.0 + 1.0 / (n_ind as f64).sqrt());
            let lo = (0..=40).map(|i| sigma * i as f64 / 40.0).find(|&s| rss(s) <= limit).unwrap_or(sigma);
            let hi =
                (0..=40).map(|i| sigma + (2.0 - sigma) * i as f64 / 40.0).rev().find(|&s| rss(s) <= limit);
            Ok(Estimate { value: sigma, ci95: (sigma - lo).max(hi.unwrap_or(sigma) - sigma), samples: n_ind })
        }
        _ => Err(transient.into()),
    };

    // 4. The controllers' LuGre per axle and the estimator's tire, from Cf and Cr.
    let k_lugre = evsc_core::tire::stiffness_per_load(&d.tire, reference_speed);
    let scale = |c: &Fitted, fz: f64| -> Fitted {
        c.clone().map(|e| Estimate {
            value: e.value / (fz * k_lugre),
            ci95: e.ci95 / (fz * k_lugre),
            samples: e.samples,
        })
    };
    let lateral_scale_front = scale(&cornering_front, fzf);
    let lateral_scale_rear = scale(&cornering_rear, fzr);
    let (estimator_stiffness, estimator_load) = estimator_tire(&cornering_front, &cornering_rear, d);

    // 5. What the fitted bicycle gives against what was measured: yaw gain over speed, step
    //    response times.
    // The fitted handling curve's local gradient at speed V and lateral acceleration Ay.
    let (k_lin, k3) = fit.as_ref().map_or((f64::NAN, 0.0), |f| (f.beta[0], f.beta[3]));
    let k2 = understeer_speed.as_ref().map_or(0.0, |e| e.value);
    let kus = |v: f64, ay2: f64| k_lin + k2 * v * v + k3 * ay2;
    let mut bins: Vec<(f64, f64, usize, f64, f64)> = Vec::new();
    for (p, m) in prepared.iter().zip(&steady) {
        for k in (0..p.t.len()).filter(|&k| m[k]) {
            let dc = p.delta[k] - o_delta;
            if dc.abs() < 0.002 || ((p.ay[k] - o_ay) / ay_gain).abs() > LINEAR_AY {
                continue;
            }
            let v = p.vx[k];
            let ay2 = ((p.ay[k] - o_ay) / ay_gain).powi(2);
            let bin = (v / 5.0).round() * 5.0;
            let g = (p.gamma[k] - o_gamma) / dc;
            match bins.iter_mut().find(|b| b.0 == bin) {
                Some(b) => {
                    b.1 += g;
                    b.2 += 1;
                    b.3 += v;
                    b.4 += ay2;
                }
                None => bins.push((bin, g, 1, v, ay2)),
            }
        }
    }
    bins.sort_by(|a, b| a.0.total_cmp(&b.0));
    let gain = bins
        .iter()
        .filter(|b| b.2 >= 50)
        .map(|&(_, g, n, vsum, ay2)| {
            let (v, ay2) = (vsum / n as f64, ay2 / n as f64);
            GainPoint { speed: v, measured: g / n as f64, fitted: v / (l + kus(v, ay2) * v * v), samples: n }
        })
        .collect();
    let steps = match (&cornering_front, &cornering_rear) {
        (Ok(cf), Ok(cr)) => prepared
            .iter()
            .filter_map(|p| step_response(p, d, cf.value, cr.value, sigma, o_delta, o_gamma))
            .collect(),
        _ => Vec::new(),
    };

    Ok(Calibration {
        logs: used,
        steering_offset,
        gyro_offset,
        ay_offset,
        roll_gradient,
        understeer,
        understeer_speed,
        understeer_ref,
        understeer_linear,
        understeer_cubic,
        cornering_front,
        cornering_rear,
        relaxation_length,
        lateral_scale_front,
        lateral_scale_rear,
        estimator_stiffness,
        estimator_load,
        gain,
        steps,
        handling,
        residual_rms,
        axle_curves,
        reference_speed,
        axle_loads: d.axle_loads(),
    })
}

/// The estimator's Magic Formula stiffness per load at 4 kN and its load sensitivity, through
/// the two axles' per-wheel stiffness at their loads.
fn estimator_tire(cf: &Fitted, cr: &Fitted, d: &Declared) -> (Fitted, Fitted) {
    use evsc_core::estimation::tire::FZ_NOMINAL;
    let (Ok(cf), Ok(cr)) = (cf, cr) else {
        let why = "needs both axles' cornering stiffness".to_string();
        return (Err(why.clone()), Err(why));
    };
    let [af, ar] = d.axle_loads();
    let (wf, wr) = (af / 2.0, ar / 2.0);
    let (kf, kr) = (cf.value / af, cr.value / ar);
    let (ekf, ekr) = (cf.ci95 / af, cr.ci95 / ar);
    let samples = cf.samples.min(cr.samples);
    if (wf - wr).abs() < 0.1 * 0.5 * (wf + wr) {
        // Loads too close to tell the sensitivity: the declared one, the level from the mean.
        let kl = d.estimator_load;
        let zbar = 0.5 * (wf + wr) / FZ_NOMINAL - 1.0;
        let k0 = 0.5 * (kf + kr) / (1.0 + kl * zbar);
        let why = format!(
            "the axle loads ({wf:.0} and {wr:.0} N per wheel) are within 10 % of each other: the load sensitivity \
             cannot be told from them; the declared {kl} is kept"
        );
        return (Ok(Estimate { value: k0, ci95: 0.5 * (ekf + ekr) / (1.0 + kl * zbar), samples }), Err(why));
    }
    let slope = (kf - kr) / (wf - wr);
    let k0 = kf + slope * (FZ_NOMINAL - wf);
    let kl = slope * FZ_NOMINAL / k0;
    let e_slope = (ekf * ekf + ekr * ekr).sqrt() / (wf - wr).abs();
    let e_k0 = ekf + e_slope * (FZ_NOMINAL - wf).abs();
    (
        Ok(Estimate { value: k0, ci95: e_k0, samples }),
        Ok(Estimate { value: kl, ci95: e_slope * FZ_NOMINAL / k0 + kl.abs() * e_k0 / k0, samples }),
    )
}

/// ISO 7401 response time of a log that holds a step steer, and the fitted bicycle's on the
/// same steering. `None` for a log without a step.
fn step_response(
    p: &Prepared,
    d: &Declared,
    cf: f64,
    cr: f64,
    sigma: f64,
    o_delta: f64,
    o_gamma: f64,
) -> Option<StepResponse> {
    let n = p.t.len();
    let delta: Vec<f64> = p.delta.iter().map(|x| x - o_delta).collect();
    // A step: the steering goes from near zero to a held value within 0.5 s and stays 2 s.
    let final_k = n.checked_sub((0.6 / DT) as usize)?;
    let held = delta[final_k];
    if held.abs() < 0.003 {
        return None;
    }
    let k10 = delta.iter().position(|x| x.abs() > 0.1 * held.abs())?;
    let k50 = delta.iter().position(|x| x.abs() >= 0.5 * held.abs())?;
    let k90 = delta.iter().position(|x| x.abs() >= 0.9 * held.abs())?;
    if (k90 - k10) as f64 * DT > 0.5 || (final_k - k90) as f64 * DT < 2.0 {
        return None;
    }
    let g: Vec<f64> = p.gamma.iter().map(|x| x - o_gamma).collect();
    let t90 = |g: &[f64]| {
        let steady = g[final_k];
        (k50..n).find(|&k| g[k].abs() >= 0.9 * steady.abs()).map(|k| (k - k50) as f64 * DT)
    };
    let measured = t90(&g)?;
    // The fitted bicycle with lagged tires, driven by the same steering and speed.
    let (m, iz, lf, lr) = (d.mass, d.yaw_inertia, d.lf, d.lr);
    let (mut vy, mut r, mut ff, mut fr) = (0.0, g[k10.saturating_sub(1)], 0.0, 0.0);
    let mut model = vec![0.0; n];
    let sub = 10;
    let h = DT / sub as f64;
    for k in 0..n {
        model[k] = r;
        let vx = p.vx[k];
        for _ in 0..sub {
            let af = delta[k] - (vy + lf * r) / vx;
            let ar = -(vy - lr * r) / vx;
            let tau = (sigma / vx).max(1e-3);
            ff += h * (cf * af - ff) / tau;
            fr += h * (cr * ar - fr) / tau;
            vy += h * ((ff + fr) / m - r * vx);
            r += h * (lf * ff - lr * fr) / iz;
        }
    }
    let fitted = t90(&model)?;
    Some(StepResponse { log: p.name.clone(), speed: p.vx[k50], measured, fitted })
}
