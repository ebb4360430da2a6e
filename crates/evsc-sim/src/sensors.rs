//! What a production car measures, instead of the plant's exact states:
//!
//! * yaw-rate gyro — white noise, a constant offset and a random-walk drift, read on the rolled and
//!   pitched body;
//! * longitudinal and lateral accelerometers — the same errors, plus the gravity components that
//!   the body's pitch and roll put on their axes (they measure specific force);
//! * four wheel-speed sensors — a toothed ring (or pole-pair encoder) per wheel with a fixed
//!   tooth-spacing error pattern, edge times captured by a timer of finite resolution, the speed
//!   taken as the nominal tooth pitch times the edges counted over the period over the time they
//!   took (the mean over about a period), 0 after a timeout;
//! * steering-angle sensor — the handwheel angle plus an offset, quantized to the resolution;
//! * CAN-like transport — every reading reaches the controller `delay` seconds late;
//! * fault injection — a stuck or dropped-out wheel sensor, a gyro offset step, a NaN yaw rate.
//!
//! The sample rate is the control period: one reading (one noise draw) per [`Sensors::read`].
//! `docs/sensors.md` has the equations, the default values and their sources.

use evsc_core::control::Measurement;
use evsc_core::params::{Field, ParamError};
use evsc_core::G;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_xorshift::XorShiftRng;
use std::collections::VecDeque;
use std::f64::consts::TAU;

/// An injected sensor fault, active from `fault_at` on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fault {
    #[default]
    None,
    /// Wheel `fault_wheel` keeps its last reading.
    WheelStuck,
    /// Wheel `fault_wheel` reads 0.
    WheelDropout,
    /// `fault_size` rad/s is added to the yaw rate.
    GyroOffset,
    /// The yaw rate reads NaN.
    Nan,
}

/// `[sensors]` of the parameter file.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// Off by default: the controllers read the plant's exact states (the paper's reproductions).
    pub enabled: bool,
    /// Seed of the noise generators.
    pub seed: u64,
    /// Yaw-rate noise, RMS of one sample at the control rate [rad/s].
    pub gyro_noise: f64,
    /// Yaw-rate offset left after the car's offset learning [rad/s].
    pub gyro_bias: f64,
    /// Random walk of the yaw-rate offset [rad/s/√s].
    pub gyro_bias_drift: f64,
    /// Accelerometer noise, RMS of one sample at the control rate [m/s²].
    pub accel_noise: f64,
    /// Longitudinal and lateral accelerometer offsets [m/s²].
    pub accel_bias_x: f64,
    pub accel_bias_y: f64,
    /// Random walk of the accelerometer offsets [m/s²/√s].
    pub accel_bias_drift: f64,
    /// Body roll per lateral acceleration [rad/(m/s²)].
    pub roll_gradient: f64,
    /// Body pitch per longitudinal acceleration [rad/(m/s²)].
    pub pitch_gradient: f64,
    /// Teeth (or pole pairs) per revolution of the wheel-speed ring; a whole number.
    pub wheel_teeth: f64,
    /// Resolution of the edge-capture timer [s]; 0 is exact.
    pub wheel_timer: f64,
    /// RMS tooth-spacing error, relative to the pitch [-].
    pub wheel_tooth_error: f64,
    /// A wheel reads 0 when no edge came for this long [s].
    pub wheel_timeout: f64,
    /// Steering-angle sensor resolution, handwheel [rad]; 0 is exact.
    pub steering_resolution: f64,
    /// Steering-angle offset left after the end-of-line zeroing, handwheel [rad] (an ESC learns it
    /// in service: `estimation.steering_offset`, from the car's calibration, takes it off).
    pub steering_offset: f64,
    /// Transport delay from sensor to controller [s].
    pub delay: f64,
    pub fault: Fault,
    /// Time the fault starts [s].
    pub fault_at: f64,
    /// Wheel of the wheel faults, 0..=3 (fl, fr, rl, rr).
    pub fault_wheel: f64,
    /// Yaw-rate step of `gyro_offset` [rad/s].
    pub fault_size: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            enabled: false,
            seed: 1,
            gyro_noise: 0.0017,
            gyro_bias: 0.0026,
            gyro_bias_drift: 1.75e-5,
            accel_noise: 0.01,
            accel_bias_x: 0.1,
            accel_bias_y: -0.1,
            accel_bias_drift: 0.001,
            roll_gradient: 0.0089,
            pitch_gradient: 0.0027,
            wheel_teeth: 48.0,
            wheel_timer: 1e-6,
            wheel_tooth_error: 0.001,
            wheel_timeout: 0.2,
            steering_resolution: 0.1f64.to_radians(),
            steering_offset: 0.5f64.to_radians(),
            delay: 0.01,
            fault: Fault::None,
            fault_at: 0.0,
            fault_wheel: 0.0,
            fault_size: 0.05,
        }
    }
}

impl SensorParams {
    /// Every numeric field with its range (`seed` is an integer and takes any value).
    pub fn fields(&self) -> [Field; 19] {
        [
            Field::new("sensors.gyro_noise", self.gyro_noise, 0.0, 0.1, "rad/s"),
            Field::new("sensors.gyro_bias", self.gyro_bias, -0.1, 0.1, "rad/s"),
            Field::new("sensors.gyro_bias_drift", self.gyro_bias_drift, 0.0, 0.01, "rad/s/√s"),
            Field::new("sensors.accel_noise", self.accel_noise, 0.0, 2.0, "m/s²"),
            Field::new("sensors.accel_bias_x", self.accel_bias_x, -2.0, 2.0, "m/s²"),
            Field::new("sensors.accel_bias_y", self.accel_bias_y, -2.0, 2.0, "m/s²"),
            Field::new("sensors.accel_bias_drift", self.accel_bias_drift, 0.0, 0.1, "m/s²/√s"),
            Field::new("sensors.roll_gradient", self.roll_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("sensors.pitch_gradient", self.pitch_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("sensors.wheel_teeth", self.wheel_teeth, 1.0, 1000.0, "-"),
            Field::new("sensors.wheel_timer", self.wheel_timer, 0.0, 1e-3, "s"),
            Field::new("sensors.wheel_tooth_error", self.wheel_tooth_error, 0.0, 0.1, "-"),
            Field::new("sensors.wheel_timeout", self.wheel_timeout, 1e-3, 10.0, "s"),
            Field::new("sensors.steering_resolution", self.steering_resolution, 0.0, 0.1, "rad"),
            Field::new("sensors.steering_offset", self.steering_offset, -0.5, 0.5, "rad"),
            Field::new("sensors.delay", self.delay, 0.0, 0.05, "s"),
            Field::new("sensors.fault_at", self.fault_at, 0.0, 1e4, "s"),
            Field::new("sensors.fault_wheel", self.fault_wheel, 0.0, 3.0, "-"),
            Field::new("sensors.fault_size", self.fault_size, -10.0, 10.0, "rad/s"),
        ]
    }

    /// [`SensorParams::fields`] checked, plus `wheel_teeth` and `fault_wheel` whole numbers.
    pub fn validate(&self) -> Result<(), ParamError> {
        for f in self.fields() {
            f.check()?;
        }
        for (key, value) in
            [("sensors.wheel_teeth", self.wheel_teeth), ("sensors.fault_wheel", self.fault_wheel)]
        {
            if value.trunc() != value {
                return Err(ParamError::Relation { key, value, rule: "must be a whole number" });
            }
        }
        Ok(())
    }
}

impl evsc_config::Validate for SensorParams {
    fn validate(&self) -> Result<(), ParamError> {
        SensorParams::validate(self)
    }
}

/// What the sensors see of the plant at one instant (the runner fills it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Truth {
    pub t: f64,
    pub vx: f64,
    pub vy: f64,
    pub yaw_rate: f64,
    /// Body-frame accelerations of the CG [m/s²].
    pub ax: f64,
    pub ay: f64,
    /// The plant's lagged accelerations that drive its load transfer: the body's pitch and roll
    /// are the gradients times these.
    pub ax_lag: f64,
    pub ay_lag: f64,
    /// Handwheel angle [rad].
    pub handwheel: f64,
    pub steering_ratio: f64,
    /// Wheel spins [rad/s], fl, fr, rl, rr.
    pub omega: [f64; 4],
    pub torque_driver: f64,
    pub mu: f64,
}

/// One wheel's toothed ring and the edge timing of its sensor.
#[derive(Clone, Debug)]
struct Wheel {
    /// Edge angles on the ring within one revolution, ascending from 0 [rad].
    edges: Vec<f64>,
    /// Ring angle under the sensor, in [0, 2π).
    angle: f64,
    /// Captured (quantized) times of the last two edges and the direction of the last one.
    t_last: f64,
    t_prev: f64,
    dir: f64,
    /// Edges in a row in the same direction (saturating).
    run: u32,
    /// Time of the first edge of the current reading's window and the edges counted since.
    window_start: f64,
    window_edges: u32,
    /// Until the first two edges the true spin is reported (edges before the run are unknown).
    warm: bool,
}

/// One undelayed reading of every channel.
#[derive(Clone, Copy, Debug)]
struct Raw {
    t: f64,
    yaw_rate: f64,
    ax: f64,
    ay: f64,
    handwheel: f64,
    omega: [f64; 4],
    torque_driver: f64,
}

/// The sensor set of one run: noise generators, offsets, the wheels' rings and edge times, the
/// readings in transit.
#[derive(Clone, Debug)]
pub struct Sensors {
    p: SensorParams,
    rng: XorShiftRng,
    pitch: f64,
    fault_wheel: usize,
    wheels: [Wheel; 4],
    /// When edge timing started (first `advance`); the timeout of a wheel without edges runs from it.
    t_start: Option<f64>,
    gyro_walk: f64,
    ax_walk: f64,
    ay_walk: f64,
    last_read: Option<Raw>,
    stuck: Option<f64>,
    /// Readings not yet delivered, oldest first: the newest at or before t − delay and those after.
    transit: VecDeque<Raw>,
}

/// A standard normal draw.
fn normal(rng: &mut XorShiftRng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

/// Seeds a generator from `seed` and a stream number, so that the streams are independent.
fn generator(seed: u64, stream: u64) -> XorShiftRng {
    XorShiftRng::seed_from_u64(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

impl Sensors {
    /// The sensors of one run. `p` is not validated here; values that would break the model (a
    /// non-finite tooth count or wheel index) are clamped.
    pub fn new(p: &SensorParams) -> Self {
        // A ring's pattern and phase are fixed by the seed alone, not by the noise settings.
        let mut ring_rng = generator(p.seed, 1);
        let teeth =
            if p.wheel_teeth.is_finite() { p.wheel_teeth.round().clamp(1.0, 1e5) as usize } else { 48 };
        let pitch = TAU / teeth as f64;
        let wheels = std::array::from_fn(|_| {
            let mut err: Vec<f64> = (0..teeth).map(|_| p.wheel_tooth_error * normal(&mut ring_rng)).collect();
            // Spacings add up to one revolution; clipped so that no tooth vanishes.
            let mean = err.iter().sum::<f64>() / teeth as f64;
            err.iter_mut().for_each(|e| *e = (*e - mean).clamp(-0.5, 0.5));
            let scale = TAU / err.iter().map(|e| pitch * (1.0 + e)).sum::<f64>();
            let mut edges = Vec::with_capacity(teeth);
            let mut a = 0.0;
            for e in &err {
                edges.push(a);
                a += pitch * (1.0 + e) * scale;
            }
            Wheel {
                edges,
                angle: ring_rng.gen::<f64>() * TAU,
                t_last: f64::NAN,
                t_prev: f64::NAN,
                window_start: f64::NAN,
                window_edges: 0,
                dir: 0.0,
                run: 0,
                warm: true,
            }
        });
        Sensors {
            p: *p,
            rng: generator(p.seed, 2),
            pitch,
            fault_wheel: if p.fault_wheel.is_finite() { p.fault_wheel.clamp(0.0, 3.0) as usize } else { 0 },
            wheels,
            t_start: None,
            gyro_walk: 0.0,
            ax_walk: 0.0,
            ay_walk: 0.0,
            last_read: None,
            stuck: None,
            transit: VecDeque::new(),
        }
    }

    /// Wheel angles advance over one plant substep of length `h` from spins `omega0` to `omega1`
    /// (trapezoidal); edge times interpolated inside the substep. Called by the runner after every
    /// plant substep.
    pub fn advance(&mut self, t0: f64, h: f64, omega0: &[f64; 4], omega1: &[f64; 4]) {
        if !self.p.enabled || h.is_nan() || h <= 0.0 || !t0.is_finite() {
            return;
        }
        self.t_start.get_or_insert(t0);
        let timer = self.p.wheel_timer;
        for (i, w) in self.wheels.iter_mut().enumerate() {
            let (w0, w1) = (omega0[i], omega1[i]);
            if !(w0.is_finite() && w1.is_finite()) {
                continue;
            }
            // The spin is linear in the substep: split it where it changes sign, so that each
            // piece turns one way.
            if w0 * w1 < 0.0 {
                let tz = h * w0 / (w0 - w1);
                w.turn(t0, tz, w0, 0.0, timer);
                w.turn(t0 + tz, h - tz, 0.0, w1, timer);
            } else {
                w.turn(t0, h, w0, w1, timer);
            }
        }
    }

    /// The reading delivered to the controller at `truth.t`: yaw rate, accelerations, δf (measured
    /// handwheel / steering ratio), wheel spins and driver torque as the sensors give them, `delay`
    /// late (all but the wheel speeds, which are wired to the unit); vx, vy and μ copied from the truth (not measured). Disabled: the exact values.
    pub fn read(&mut self, truth: &Truth) -> Measurement {
        let exact = Measurement {
            t: truth.t,
            vx: truth.vx,
            vy: truth.vy,
            yaw_rate: truth.yaw_rate,
            ax: truth.ax,
            ay: truth.ay,
            delta_f: truth.handwheel / truth.steering_ratio,
            omega: truth.omega,
            torque_driver: truth.torque_driver,
            mu: truth.mu,
        };
        if !self.p.enabled {
            return exact;
        }
        let raw = self.sample(truth);
        let r = self.deliver(raw);
        Measurement {
            yaw_rate: r.yaw_rate,
            ax: r.ax,
            ay: r.ay,
            delta_f: r.handwheel / truth.steering_ratio,
            // The wheel-speed sensors are wired to the brake/ESC unit itself: no bus in between.
            omega: raw.omega,
            torque_driver: r.torque_driver,
            ..exact
        }
    }

    /// The sensors' undelayed reading at `truth.t` (one noise draw per channel).
    fn sample(&mut self, truth: &Truth) -> Raw {
        let p = self.p;
        let t = truth.t;
        let dt = self.last_read.map_or(0.0, |r| (t - r.t).max(0.0));
        let sqrt_dt = dt.sqrt();
        // Always the same draws in the same order: a fault or a zero σ does not shift the stream.
        let (n_g, n_x, n_y) = (normal(&mut self.rng), normal(&mut self.rng), normal(&mut self.rng));
        let (d_g, d_x, d_y) = (normal(&mut self.rng), normal(&mut self.rng), normal(&mut self.rng));
        self.gyro_walk += p.gyro_bias_drift * sqrt_dt * d_g;
        self.ax_walk += p.accel_bias_drift * sqrt_dt * d_x;
        self.ay_walk += p.accel_bias_drift * sqrt_dt * d_y;

        // ISO 8855 body angles: roll φ > 0 right side down (outward in a left turn, ay > 0), pitch
        // θ > 0 nose down (braking, ax < 0). The sensors read specific force on the tilted axes.
        let phi = p.roll_gradient * truth.ay_lag;
        let theta = -p.pitch_gradient * truth.ax_lag;
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let ax = truth.ax * ct - G * st + p.accel_bias_x + self.ax_walk + p.accel_noise * n_x;
        let ay = truth.ay * cp
            + (G * ct + truth.ax * st) * sp
            + p.accel_bias_y
            + self.ay_walk
            + p.accel_noise * n_y;
        let mut yaw_rate = truth.yaw_rate * ct * cp + p.gyro_bias + self.gyro_walk + p.gyro_noise * n_g;

        let handwheel = quantize(truth.handwheel + p.steering_offset, p.steering_resolution);
        let mut omega: [f64; 4] = std::array::from_fn(|i| self.wheel_speed(i, t, truth.omega[i]));

        if t >= p.fault_at {
            let w = self.fault_wheel;
            match p.fault {
                Fault::None => {}
                Fault::WheelStuck => {
                    let held = *self.stuck.get_or_insert(self.last_read.map_or(omega[w], |r| r.omega[w]));
                    omega[w] = held;
                }
                Fault::WheelDropout => omega[w] = 0.0,
                Fault::GyroOffset => yaw_rate += p.fault_size,
                Fault::Nan => yaw_rate = f64::NAN,
            }
        }
        let raw = Raw { t, yaw_rate, ax, ay, handwheel, omega, torque_driver: truth.torque_driver };
        self.last_read = Some(raw);
        raw
    }

    /// Wheel `i`'s speed reading at `t`, as ABS units count it: the nominal pitch times the edges
    /// since the first edge of this reading's window, over the time between the window's first and
    /// last edges (the tooth errors average out over the teeth of one period); with a single edge
    /// in the window, the last edge interval; signed by the direction; 0 when no edge came for
    /// `wheel_timeout`; `truth` until the first two edges. The next window starts at the last edge.
    fn wheel_speed(&mut self, i: usize, t: f64, truth: f64) -> f64 {
        let since = if self.wheels[i].run > 0 { self.wheels[i].t_last } else { self.t_start.unwrap_or(t) };
        if t - since > self.p.wheel_timeout {
            return 0.0;
        }
        let w = &mut self.wheels[i];
        if w.run >= 2 {
            // Two edges in one timer tick only at absurd speeds: one tick then.
            let (edges, dt) = if w.window_edges >= 2 {
                ((w.window_edges - 1) as f64, w.t_last - w.window_start)
            } else {
                (1.0, w.t_last - w.t_prev)
            };
            w.window_start = w.t_last;
            w.window_edges = 1;
            w.dir * self.pitch * edges / dt.max(self.p.wheel_timer).max(1e-12)
        } else if w.warm {
            truth
        } else {
            // Just reversed: one edge in the new direction gives no interval yet; it is ~standing.
            0.0
        }
    }

    /// Delivers the reading of t − delay, linear between the stored readings around it; a newer
    /// non-finite value is not blended in before its time.
    fn deliver(&mut self, raw: Raw) -> Raw {
        if self.transit.back().is_some_and(|r| raw.t < r.t) {
            self.transit.clear();
        }
        self.transit.push_back(raw);
        // The controller's times are period counts times a float period: a hair's tolerance.
        let target = raw.t - self.p.delay;
        let eps = 1e-9 * raw.t.abs().max(1.0);
        while self.transit.len() >= 2 && self.transit[1].t <= target + eps {
            self.transit.pop_front();
        }
        let a = self.transit[0];
        let Some(b) = self.transit.get(1).copied() else { return a };
        if target <= a.t + eps {
            return a;
        }
        let s = ((target - a.t) / (b.t - a.t)).clamp(0.0, 1.0);
        let lerp = |x: f64, y: f64| if x.is_finite() && y.is_finite() { x + s * (y - x) } else { x };
        Raw {
            t: target,
            yaw_rate: lerp(a.yaw_rate, b.yaw_rate),
            ax: lerp(a.ax, b.ax),
            ay: lerp(a.ay, b.ay),
            handwheel: lerp(a.handwheel, b.handwheel),
            omega: std::array::from_fn(|i| lerp(a.omega[i], b.omega[i])),
            torque_driver: lerp(a.torque_driver, b.torque_driver),
        }
    }
}

impl Wheel {
    /// Turns the ring over `[t0, t0 + dur]` with the spin going linearly from `w0` to `w1` (one
    /// sign), recording the edges that pass the sensor.
    fn turn(&mut self, t0: f64, dur: f64, w0: f64, w1: f64, timer: f64) {
        let sweep = 0.5 * (w0 + w1) * dur;
        if dur.is_nan() || dur <= 0.0 || sweep == 0.0 {
            return;
        }
        let dir = sweep.signum();
        let (n, a0, end) = (self.edges.len(), self.angle, self.angle + sweep);
        // Forward an edge e passes when a0 < e ≤ end, backward when end < e ≤ a0: a reversal on an
        // edge gives it twice, as a real sensor does.
        let mut idx = self.edges.partition_point(|&e| e <= a0);
        let mut rev = 0.0;
        loop {
            let e = if dir > 0.0 {
                if idx == n {
                    idx = 0;
                    rev += TAU;
                }
                self.edges[idx] + rev
            } else {
                if idx == 0 {
                    idx = n;
                    rev -= TAU;
                }
                self.edges[idx - 1] + rev
            };
            if (dir > 0.0 && e > end) || (dir < 0.0 && e <= end) {
                break;
            }
            let tau = crossing_time(dir * (e - a0), dir * w0, dir * w1, dur);
            self.edge(t0 + tau, dir, timer);
            if dir > 0.0 {
                idx += 1;
            } else {
                idx -= 1;
            }
        }
        let mut a = end.rem_euclid(TAU);
        if a >= TAU {
            a = 0.0;
        }
        self.angle = a;
    }

    fn edge(&mut self, t: f64, dir: f64, timer: f64) {
        let t = if timer > 0.0 { (t / timer).floor() * timer } else { t };
        self.run = if self.run > 0 && dir == self.dir { self.run.saturating_add(1) } else { 1 };
        if self.run >= 2 {
            self.warm = false;
        } else if self.dir != 0.0 {
            // A reversal after the start: the true spin is no longer reported.
            self.warm = false;
        }
        if self.run == 1 || self.window_edges == 0 {
            self.window_start = t;
            self.window_edges = 0;
        }
        self.window_edges += 1;
        self.t_prev = self.t_last;
        self.t_last = t;
        self.dir = dir;
    }
}

/// Time τ ∈ [0, dur] at which a ring turning forward at w0 → w1 (both ≥ 0, linear in time) has
/// turned by d ≥ 0: d = w0 τ + (w1 − w0) τ² / (2 dur).
fn crossing_time(d: f64, w0: f64, w1: f64, dur: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let c = (w1 - w0) / (2.0 * dur);
    let disc = (w0 * w0 + 4.0 * c * d).max(0.0);
    // The root without cancellation (w0 + √disc > 0 since d > 0 and the ring turns).
    let denom = w0 + disc.sqrt();
    if denom > 0.0 {
        (2.0 * d / denom).clamp(0.0, dur)
    } else {
        dur
    }
}

/// `x` rounded to a multiple of `res` (`res` = 0: unchanged).
fn quantize(x: f64, res: f64) -> f64 {
    if res > 0.0 {
        (x / res).round() * res
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: f64 = 0.01;
    const SUBSTEPS: usize = 4;

    /// Sensors with every random error off (biases, noise, drift, tooth error, offset) and no delay.
    fn clean() -> SensorParams {
        SensorParams {
            enabled: true,
            gyro_noise: 0.0,
            gyro_bias: 0.0,
            gyro_bias_drift: 0.0,
            accel_noise: 0.0,
            accel_bias_x: 0.0,
            accel_bias_y: 0.0,
            accel_bias_drift: 0.0,
            wheel_tooth_error: 0.0,
            steering_resolution: 0.0,
            steering_offset: 0.0,
            delay: 0.0,
            ..SensorParams::default()
        }
    }

    fn truth(t: f64) -> Truth {
        Truth {
            t,
            vx: 20.0,
            vy: 0.3,
            yaw_rate: 0.2,
            ax: -1.0,
            ay: 4.0,
            ax_lag: -0.9,
            ay_lag: 3.8,
            handwheel: 0.5,
            steering_ratio: 16.0,
            omega: [64.0, 65.0, 63.5, 64.5],
            torque_driver: -120.0,
            mu: 0.9,
        }
    }

    /// Runs `periods` control periods: read at each t_k, then the plant substeps with the spins
    /// `omega(t)`; returns the readings.
    fn run(s: &mut Sensors, periods: usize, mut make: impl FnMut(f64) -> Truth) -> Vec<Measurement> {
        let h = PERIOD / SUBSTEPS as f64;
        let mut out = Vec::with_capacity(periods + 1);
        for k in 0..=periods {
            let t = k as f64 * PERIOD;
            out.push(s.read(&make(t)));
            for j in 0..SUBSTEPS {
                let t0 = t + j as f64 * h;
                s.advance(t0, h, &make(t0).omega, &make(t0 + h).omega);
            }
        }
        out
    }

    #[test]
    fn disabled_reads_the_exact_truth() {
        let mut s = Sensors::new(&SensorParams::default());
        let m = run(&mut s, 20, truth);
        let x = truth(0.2);
        let last = m.last().unwrap();
        assert_eq!(
            *last,
            Measurement {
                t: x.t,
                vx: x.vx,
                vy: x.vy,
                yaw_rate: x.yaw_rate,
                ax: x.ax,
                ay: x.ay,
                delta_f: x.handwheel / x.steering_ratio,
                omega: x.omega,
                torque_driver: x.torque_driver,
                mu: x.mu,
            }
        );
    }

    #[test]
    fn enabled_copies_the_unmeasured_states_and_delays_the_rest() {
        let mut s = Sensors::new(&SensorParams { enabled: true, ..SensorParams::default() });
        let m = run(&mut s, 50, truth);
        let last = m.last().unwrap();
        let x = truth(0.5);
        assert_eq!((last.t, last.vx, last.vy, last.mu), (x.t, x.vx, x.vy, x.mu));
        assert_eq!(last.torque_driver, x.torque_driver);
        assert!(last.yaw_rate != x.yaw_rate && (last.yaw_rate - x.yaw_rate).abs() < 0.02);
        // Handwheel 0.5 rad + 0.5° offset, on the 0.1° grid.
        let hw = last.delta_f * x.steering_ratio;
        assert!((hw - (0.5 + 0.5f64.to_radians())).abs() <= 0.05f64.to_radians() + 1e-12, "{hw}");
        assert!(((hw / 0.1f64.to_radians()).round() * 0.1f64.to_radians() - hw).abs() < 1e-12);
    }

    #[test]
    fn constant_wheel_speed_is_read_within_the_timer_bound() {
        // No tooth error: each reading is pitch / Δt_q with Δt_q = Δt ± one timer tick T (both edges
        // floored to the tick), so |reading/ω − 1| < T / (Δt − T): at 80 rad/s with 48 teeth
        // Δt = 1.636 ms and T = 1 µs, 6.1e-4.
        let p = SensorParams { wheel_tooth_error: 0.0, delay: 0.01, ..clean() };
        let w = 80.0;
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 100, |t| Truth { omega: [w, -w, w, w], ..truth(t) });
        let dt = TAU / 48.0 / w;
        let bound = p.wheel_timer / (dt - p.wheel_timer);
        for r in &m[1..] {
            for (i, &v) in r.omega.iter().enumerate() {
                let want = if i == 1 { -w } else { w };
                assert!((v / want - 1.0).abs() < bound, "wheel {i} reads {v} at {}", r.t);
            }
        }
        // The quantization is seen at all (the readings are not the truth).
        assert!(m[1..].iter().any(|r| r.omega[0] != w));
    }

    #[test]
    fn wheel_speed_with_tooth_errors_averages_to_the_truth() {
        let p = SensorParams { enabled: true, ..SensorParams::default() };
        let w = 80.0;
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 100, |t| Truth { omega: [w; 4], ..truth(t) });
        for i in 0..4 {
            let v: Vec<f64> = m[1..].iter().map(|r| r.omega[i]).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            assert!((mean / w - 1.0).abs() < 0.002, "wheel {i}: mean {mean}");
            // The tooth pattern shows, but averaged over the ~6 edges of a period: a reading's error is
            // the difference of two edges' position errors over the ~5 pitches between them
            // (σ ≈ √2 ε / 5 ≈ 0.28 ε; the largest of 100 within 2 ε), far above the timer's 1 µs
            // over 10 ms; a one-tooth reading would spread by √2 ε × 3.5 ≈ 5 ε.
            let eps = p.wheel_tooth_error;
            let spread = v.iter().map(|x| (x / w - 1.0).abs()).fold(0.0, f64::max);
            assert!(spread > 0.1 * eps && spread < 2.0 * eps, "wheel {i}: spread {spread}");
        }
    }

    #[test]
    fn a_stopped_wheel_reads_zero_after_the_timeout() {
        let p = SensorParams { delay: 0.01, ..clean() };
        let t_stop = 0.3;
        let spin = |t: f64| if t < t_stop - 1e-9 { 40.0 } else { 0.0 };
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 100, |t| Truth { omega: [spin(t), 40.0, 40.0, 40.0], ..truth(t) });
        let at = |t: f64| m[(t / PERIOD).round() as usize];
        // Within the timeout the last interval's speed stays (a real ECU's stale reading).
        // (An edge inside the stopping substep gives a slower last interval: ≥ 29 rad/s.)
        let stale = at(t_stop + 0.5 * p.wheel_timeout).omega[0];
        assert!(stale > 25.0 && stale < 40.1, "{stale}");
        // No edge since about t_stop: 0 once the timeout and the transport delay have passed.
        let after = t_stop + p.wheel_timeout + p.delay + PERIOD;
        for r in m.iter().filter(|r| r.t >= after) {
            assert_eq!(r.omega[0], 0.0, "at {}", r.t);
            assert!((r.omega[1] - 40.0).abs() < 0.1);
        }
        // A wheel standing from the start reads 0 as well.
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 40, |t| Truth { omega: [0.0, 0.0, 10.0, 10.0], ..truth(t) });
        assert!(m.iter().all(|r| r.omega[0] == 0.0 && r.omega[1] == 0.0));
    }

    #[test]
    fn reversing_wheel_reads_the_direction() {
        // −30 → +30 rad/s over 1 s: the reading follows with the sign of the spin.
        let p = SensorParams { delay: 0.0, ..clean() };
        let spin = |t: f64| -30.0 + 60.0 * t;
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 100, |t| Truth { omega: [spin(t); 4], ..truth(t) });
        for r in &m {
            let want = spin(r.t);
            // Away from the reversal the last interval's mean lags the ramp by up to 1.5 intervals
            // (half of it, plus the time since its last edge); 2.5 allows for their growth.
            if want.abs() > 5.0 {
                let lag = 60.0 * 2.5 * TAU / 48.0 / want.abs();
                assert!((r.omega[0] - want).abs() < lag + 0.05, "{} at {}: {want}", r.omega[0], r.t);
            }
        }
    }

    #[test]
    fn gyro_noise_and_bias_have_the_set_statistics() {
        let p = SensorParams {
            enabled: true,
            gyro_bias_drift: 0.0,
            delay: 0.0,
            seed: 7,
            ..SensorParams::default()
        };
        let mut s = Sensors::new(&p);
        let n = 10_000;
        let e: Vec<f64> = (0..n)
            .map(|k| {
                let x = Truth { ay_lag: 0.0, ax_lag: 0.0, ..truth(k as f64 * PERIOD) };
                s.read(&x).yaw_rate - x.yaw_rate - p.gyro_bias
            })
            .collect();
        let mean = e.iter().sum::<f64>() / n as f64;
        let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!((sd / p.gyro_noise - 1.0).abs() < 0.05, "std {sd}");
        assert!(mean.abs() < 4.0 * p.gyro_noise / (n as f64).sqrt(), "mean {mean}");
        // With drift the offset wanders: over 100 s its spread is drift·√100 (400 seeds).
        let x = |t| Truth { ay_lag: 0.0, ax_lag: 0.0, ..truth(t) };
        let walk: Vec<f64> = (0..400)
            .map(|seed| {
                let mut s =
                    Sensors::new(&SensorParams { gyro_noise: 0.0, gyro_bias_drift: 1.75e-5, seed, ..p });
                s.read(&x(0.0));
                s.read(&x(100.0)).yaw_rate - 0.2 - p.gyro_bias
            })
            .collect();
        let sd = (walk.iter().map(|x| x * x).sum::<f64>() / walk.len() as f64).sqrt();
        assert!((sd / 1.75e-4 - 1.0).abs() < 0.15, "walk spread {sd}");
    }

    #[test]
    fn roll_and_pitch_put_gravity_on_the_accelerometers() {
        let p = clean();
        let mut s = Sensors::new(&p);
        let x = Truth { ay: 5.0, ay_lag: 5.0, ax: 0.0, ax_lag: 0.0, ..truth(0.0) };
        let m = s.read(&x);
        let phi = p.roll_gradient * 5.0;
        // ay cos φ + g sin φ: the gravity term less the cosine's 5 (1 − cos φ) ≈ 5 φ²/2.
        let excess = m.ay - 5.0;
        assert!((excess - G * phi.sin()).abs() <= 5.0 * phi * phi / 2.0 + 1e-12, "{excess}");
        assert!(excess > 0.95 * G * phi.sin());
        assert_eq!(m.ax, 0.0);
        // Braking: the nose dips and the accelerometer reads more deceleration than there is.
        let mut s = Sensors::new(&p);
        let m = s.read(&Truth { ax: -5.0, ax_lag: -5.0, ay: 0.0, ay_lag: 0.0, ..truth(0.0) });
        let theta = p.pitch_gradient * 5.0;
        assert!((m.ax - (-5.0 * theta.cos() - G * theta.sin())).abs() < 1e-12, "{}", m.ax);
        assert!(m.ax < -5.0 - 0.95 * G * theta.sin());
    }

    #[test]
    fn a_ramp_is_read_one_period_late() {
        // Level body (no roll or pitch), so that the gyro reads γ itself.
        let ramp = |t: f64| Truth { yaw_rate: 0.1 + 0.5 * t, ax_lag: 0.0, ay_lag: 0.0, ..truth(t) };
        let mut s = Sensors::new(&SensorParams { delay: 0.01, ..clean() });
        let m = run(&mut s, 50, ramp);
        assert_eq!(m[0].yaw_rate, ramp(0.0).yaw_rate);
        for r in &m[1..] {
            assert!((r.yaw_rate - ramp(r.t - 0.01).yaw_rate).abs() < 1e-12, "at {}", r.t);
        }
        // Half a period: linear between the stored readings, exact on a ramp.
        let mut s = Sensors::new(&SensorParams { delay: 0.005, ..clean() });
        let m = run(&mut s, 50, ramp);
        for r in &m[1..] {
            assert!((r.yaw_rate - ramp(r.t - 0.005).yaw_rate).abs() < 1e-12, "at {}", r.t);
        }
        // No delay: the current reading.
        let mut s = Sensors::new(&clean());
        let m = run(&mut s, 10, ramp);
        assert!(m.iter().all(|r| r.yaw_rate == ramp(r.t).yaw_rate));
    }

    /// Readings with `fault` from 0.5 s on (wheel 2), no delay, the wheels speeding up.
    fn faulted(fault: Fault) -> Vec<Measurement> {
        let p =
            SensorParams { fault, fault_at: 0.5, fault_wheel: 2.0, fault_size: 0.05, delay: 0.0, ..clean() };
        let mut s = Sensors::new(&p);
        run(&mut s, 100, |t| Truth { omega: [40.0 + 20.0 * t; 4], ..truth(t) })
    }

    #[test]
    fn each_fault_acts_from_its_time() {
        let healthy = faulted(Fault::None);
        let before = |m: &[Measurement]| m.iter().filter(|r| r.t < 0.5 - 1e-9).count();
        let k0 = before(&healthy);
        assert_eq!(k0, 50);

        let stuck = faulted(Fault::WheelStuck);
        assert_eq!(stuck[..k0], healthy[..k0]);
        let held = healthy[k0 - 1].omega[2];
        assert!(stuck[k0..].iter().all(|r| r.omega[2] == held));
        assert!(healthy[k0..].iter().all(|r| r.omega[2] > held + 0.05), "the healthy wheel moves on");
        assert!(stuck[k0..].iter().zip(&healthy[k0..]).all(|(a, b)| a.omega[0] == b.omega[0]));

        let dropout = faulted(Fault::WheelDropout);
        assert_eq!(dropout[..k0], healthy[..k0]);
        assert!(dropout[k0..].iter().all(|r| r.omega[2] == 0.0 && r.omega[3] > 40.0));

        let offset = faulted(Fault::GyroOffset);
        assert_eq!(offset[..k0], healthy[..k0]);
        for (a, b) in offset[k0..].iter().zip(&healthy[k0..]) {
            assert!((a.yaw_rate - b.yaw_rate - 0.05).abs() < 1e-15);
        }

        let nan = faulted(Fault::Nan);
        assert_eq!(nan[..k0], healthy[..k0]);
        assert!(nan[k0..].iter().all(|r| r.yaw_rate.is_nan() && r.ay.is_finite() && r.omega[2].is_finite()));
    }

    #[test]
    fn a_delayed_nan_arrives_no_earlier_than_the_delay() {
        let p = SensorParams { fault: Fault::Nan, fault_at: 0.5, delay: 0.015, ..clean() };
        let mut s = Sensors::new(&p);
        let m = run(&mut s, 100, truth);
        for r in &m {
            assert_eq!(r.yaw_rate.is_nan(), r.t >= 0.5 + 0.02 - 1e-9, "at {}", r.t);
        }
    }

    #[test]
    fn parameters_are_validated_with_their_keys() {
        SensorParams::default().validate().unwrap();
        let text =
            evsc_config::to_toml(&SensorParams { fault: Fault::WheelStuck, ..SensorParams::default() });
        let back: SensorParams = evsc_config::from_toml_str(&text, "p.toml").unwrap();
        assert_eq!(back.fault, Fault::WheelStuck);
        assert!(evsc_config::from_toml_str::<SensorParams>("foo = 1", "p.toml").is_err());
        let e = evsc_config::from_toml_str::<SensorParams>("gyro_noise = -1.0", "p.toml").unwrap_err();
        assert!(e.to_string().contains("sensors.gyro_noise"), "{e}");
        let e = evsc_config::from_toml_str::<SensorParams>("wheel_teeth = 47.5", "p.toml").unwrap_err();
        assert!(e.to_string().contains("sensors.wheel_teeth = 47.5 must be a whole number"), "{e}");
        let e = evsc_config::from_toml_str::<SensorParams>("fault_wheel = 1.5", "p.toml").unwrap_err();
        assert!(e.to_string().contains("sensors.fault_wheel"), "{e}");
        let e = evsc_config::from_toml_str::<SensorParams>("delay = 0.1", "p.toml").unwrap_err();
        assert!(e.to_string().contains("sensors.delay"), "{e}");
        assert!(evsc_config::from_toml_str::<SensorParams>("fault = \"stuck\"", "p.toml").is_err());
    }

    #[test]
    fn every_key_is_documented() {
        let doc = include_str!("../../../docs/sensors.md");
        for f in SensorParams::default().fields() {
            let key = f.key.split_once('.').unwrap().1;
            assert!(doc.contains(&format!("| `{key}` |")), "docs/sensors.md lacks {}", f.key);
        }
        for key in ["enabled", "seed", "fault"] {
            assert!(doc.contains(&format!("| `{key}` |")), "docs/sensors.md lacks {key}");
        }
    }
}
