//! State estimation: what the controllers need and a production car does not measure.
//!
//! A car measures the yaw rate, the longitudinal and lateral accelerations, four wheel speeds, the
//! steering angle and the driver's torque demand ([`Sensors`]). The [`Observer`] estimates from them
//! the vehicle speed ([`speed`]), the lateral velocity ([`lateral`], an extended Kalman filter on
//! the controller's tire model fused with the kinematics), the road friction under each wheel
//! ([`friction`]), the tire forces (each wheel's spin balance, [`spin_balance_force`]) and the gyro's
//! offset, and finds faulty sensors. [`Estimated`] puts an [`Estimator`] in front of any
//! [`Controller`]: sensors → estimator → controller. On a sensor fault it goes passive (zero
//! additional torque, status `SensorFault`), as a production ESC does with its warning lamp on.
//!
//! No heap; every filter is a few fixed-size numbers (`docs/estimation.md`).

pub mod friction;
pub mod lateral;
pub mod lead;
pub mod speed;
pub mod tire;

use crate::control::{
    additional_torque_range, field, Confidence, Controller, Diagnostics, EstimateDiag, Measurement, Output,
    Status,
};
use crate::params::Params;
use crate::vehicle::kinematics::wheel_speed_coeffs;
use crate::vehicle::loads::wheel_loads;
use crate::vehicle::wheel::slip_ratio;
use crate::G;
use friction::Friction;
use lateral::{Lateral, LateralData};
use speed::{Speed, WheelData};

/// What a production car measures, each control period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    /// Time [s].
    pub t: f64,
    /// Yaw-rate gyro [rad/s].
    pub yaw_rate: f64,
    /// Longitudinal and lateral accelerometers [m/s²] (they see the body's pitch and roll).
    pub ax: f64,
    pub ay: f64,
    /// Road-wheel angle from the steering-angle sensor [rad].
    pub delta_f: f64,
    /// Wheel speeds [rad/s], fl, fr, rl, rr.
    pub omega: [f64; 4],
    /// Driver's torque demand per wheel [N·m].
    pub torque_driver: f64,
}

impl Sensors {
    /// The measured channels of a [`Measurement`] (its Vx, Vy and μ are not read).
    pub fn of(m: &Measurement) -> Self {
        Sensors {
            t: m.t,
            yaw_rate: m.yaw_rate,
            ax: m.ax,
            ay: m.ay,
            delta_f: m.delta_f,
            omega: m.omega,
            torque_driver: m.torque_driver,
        }
    }

    /// All channels finite.
    pub fn is_finite(&self) -> bool {
        [self.t, self.yaw_rate, self.ax, self.ay, self.delta_f, self.torque_driver]
            .iter()
            .chain(&self.omega)
            .all(|v| v.is_finite())
    }
}

/// Sensor faults found (latched until [`Estimator::reset`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Faults {
    /// A wheel-speed sensor stuck or dropped out.
    pub wheel: [bool; 4],
    /// The gyro disagrees with the wheels' yaw rate in calm driving.
    pub gyro: bool,
    /// A channel stayed non-finite for `estimation.fault_time`.
    pub non_finite: bool,
}

impl Faults {
    pub fn any(&self) -> bool {
        self.wheel.iter().any(|&w| w) || self.gyro || self.non_finite
    }

    /// Bit set for logs: bits 0–3 the wheels, 4 the gyro, 5 a non-finite channel.
    pub fn code(&self) -> u8 {
        let mut c = 0;
        for (i, &w) in self.wheel.iter().enumerate() {
            c |= (w as u8) << i;
        }
        c | (self.gyro as u8) << 4 | (self.non_finite as u8) << 5
    }
}

/// What the estimator gives each period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimate {
    /// Vx, Vy [m/s].
    pub vx: f64,
    pub vy: f64,
    /// Yaw rate less the learnt gyro offset [rad/s].
    pub yaw_rate: f64,
    /// Accelerations less pitch, roll and offsets [m/s²].
    pub ax: f64,
    pub ay: f64,
    /// Friction the controller is told: the lowest wheel's [-].
    pub mu: f64,
    /// Friction under each wheel [-] and the confidence of the lowest one (0…1).
    pub mu_wheel: [f64; 4],
    pub mu_confidence: f64,
    /// Standard deviation of Vy, the lateral filter's [m/s].
    pub vy_std: f64,
    /// Tire forces from the wheels' spin balance [N].
    pub fx: [f64; 4],
    /// Wheel spins, filtered [rad/s].
    pub omega: [f64; 4],
    /// What the torques applied since the wheel-speed readings add to them up to the loops' next
    /// action [rad/s] (`lead`; 0 without a lead), for the slip loops.
    pub wheel_speed_lead: [f64; 4],
    /// This period's sensors were usable (finite).
    pub valid: bool,
    pub faults: Faults,
}

/// A state estimator: a user's own plugs in here.
pub trait Estimator {
    /// Forget all state.
    fn reset(&mut self);
    /// One period: `s` the sensors, `torque` the total torque commanded on each wheel over the
    /// period that just ended (driver plus additional) [N·m].
    fn step(&mut self, s: &Sensors, torque: &[f64; 4]) -> Estimate;
    /// [`Estimator::step`] on a period whose signals in `held` (a bit per
    /// `Measurement::to_fields` entry) were substituted by the plausibility checks: a held
    /// value is a prediction, not a measurement, and is not learnt from.
    fn step_held(&mut self, s: &Sensors, torque: &[f64; 4], held: u16) -> Estimate {
        let _ = held;
        self.step(s, torque)
    }
}

/// The held signals the observer treats specially.
const HELD_WHEELS: [u16; 4] = [
    Measurement::bit(field::OMEGA),
    Measurement::bit(field::OMEGA + 1),
    Measurement::bit(field::OMEGA + 2),
    Measurement::bit(field::OMEGA + 3),
];
/// The body's motion as the lateral filter, the gyro check and the friction read it.
const HELD_MOTION: u16 = Measurement::bit(field::YAW_RATE)
    | Measurement::bit(field::AX)
    | Measurement::bit(field::AY)
    | Measurement::bit(field::DELTA_F);

/// Longitudinal tire force [N] from a wheel's spin balance over one period of `ts`:
/// `Fx = (T − Iw ω') / Re` with ω' the spin change seen.
pub fn spin_balance_force(
    v: &crate::params::Vehicle,
    torque: f64,
    omega: f64,
    omega_prev: f64,
    ts: f64,
) -> f64 {
    (torque - v.wheel_inertia * (omega - omega_prev) / ts) / v.wheel_radius
}

/// Wheel spin below which a sensor that reads it while the others read more is "dropped out"
/// [rad/s].
const DROPOUT_OMEGA: f64 = 0.5;
/// The car must be at least this fast for a dropout or a stuck sensor to be told [m/s].
const FAULT_SPEED: f64 = 5.0;
/// A reading that has not changed while the car's speed moved by this much (as a spin) is
/// stuck [rad/s].
const STUCK_SPAN: f64 = 1.0;
/// Above this yaw acceleration the tires' forces lag their slips (relaxation) too much for the
/// friction inversion [rad/s²].
const TRANSIENT_YAW_ACCEL: f64 = 0.5;
/// Share of each new yaw acceleration in its low-pass [-] (little lag: it splits the lateral
/// force between the axles).
const YAW_ACCEL_FILTER: f64 = 0.7;
/// Gains of the wheel speeds' α–β filter [-].
const WHEEL_ALPHA: f64 = 0.3;
const WHEEL_BETA: f64 = 0.05;

/// Below this yaw acceleration the car is quasi-steady and `ay / Vx` is its yaw rate [rad/s²].
const STEADY_YAW_ACCEL: f64 = 0.2;
/// The `ay / Vx` check of the gyro needs at least this speed [m/s] and at most this sideslip
/// [rad].
const GYRO_CHECK_SPEED: f64 = 10.0;
const GYRO_CHECK_SIDESLIP: f64 = 0.03;
/// Time constant of the gyro check's low-pass [s].
const GYRO_ERROR_TAU: f64 = 0.1;
/// Largest gyro offset the learning may take [rad/s].
const GYRO_BIAS_MAX: f64 = 0.05;

/// The estimator evsc ships: speed, lateral filter, friction, forces, gyro offset, fault checks.
#[derive(Clone, Copy, Debug)]
pub struct Observer {
    p: Params,
    started: bool,
    last: Sensors,
    /// Wheel spins and spin accelerations, α–β filtered [rad/s], [rad/s²].
    omega: [f64; 4],
    omega_rate: [f64; 4],
    /// The motors' torques as the model of their lag follows the commands [N·m].
    torque: [f64; 4],
    /// Their last periods, to carry the wheel-speed readings forward for the slip loops.
    lead: lead::Lead,
    /// Yaw acceleration, low-passed lightly (little lag, for the axle forces and the transient
    /// gate) and over 0.1 s (for the steadiness of the gyro check) [rad/s²].
    yaw_accel: f64,
    yaw_accel_slow: f64,
    gyro_bias: f64,
    /// Gyro less the wheels' yaw rate, low-passed [rad/s].
    gyro_error: f64,
    speed: Speed,
    lateral: Lateral,
    friction: Friction,
    /// The estimator's tire, its load-independent part found once.
    tire: tire::Tire,
    non_finite_time: f64,
    /// How long the motion signals have been held [s].
    held_motion_time: f64,
    gyro_time: f64,
    dropout_time: [f64; 4],
    /// Reading and the others' mean when a wheel's reading last changed.
    stuck_since: [(f64, f64); 4],
    /// How long each reading has not changed [s].
    stuck_time: [f64; 4],
    faults: Faults,
    last_estimate: Estimate,
}

impl Observer {
    pub fn new(p: &Params) -> Self {
        Observer {
            p: *p,
            started: false,
            last: Sensors::default(),
            omega: [0.0; 4],
            omega_rate: [0.0; 4],
            torque: [0.0; 4],
            lead: lead::Lead::new(p.estimation.wheel_speed_lead_periods),
            yaw_accel: 0.0,
            yaw_accel_slow: 0.0,
            gyro_bias: 0.0,
            gyro_error: 0.0,
            speed: Speed::default(),
            lateral: Lateral::default(),
            friction: Friction::new(&p.estimation),
            tire: tire::Tire::new(&p.estimation),
            non_finite_time: 0.0,
            held_motion_time: 0.0,
            gyro_time: 0.0,
            dropout_time: [0.0; 4],
            stuck_since: [(0.0, 0.0); 4],
            stuck_time: [0.0; 4],
            faults: Faults::default(),
            last_estimate: Estimate { mu: p.estimation.mu_initial, ..Estimate::default() },
        }
    }

    /// The lateral filter (its covariance and innovations, for consistency checks).
    pub fn lateral(&self) -> &Lateral {
        &self.lateral
    }

    /// Stuck and dropped-out wheel-speed sensors, judged against the speed estimate.
    fn check_wheels(&mut self, s: &Sensors, ts: f64, held: u16) {
        let e = &self.p.estimation;
        let speed = self.speed.vx;
        let fast = speed > FAULT_SPEED;
        // A held reading is the plausibility checks' (not stuck, not dropped out).
        for i in (0..4).filter(|&i| held & HELD_WHEELS[i] == 0) {
            self.dropout_time[i] =
                if fast && s.omega[i].abs() < DROPOUT_OMEGA { self.dropout_time[i] + ts } else { 0.0 };
            if s.omega[i] != self.stuck_since[i].0 {
                self.stuck_since[i] = (s.omega[i], speed);
                self.stuck_time[i] = 0.0;
            } else {
                self.stuck_time[i] += ts;
            }
            // A turning wheel's sensor gives new edges or, after its timeout, zero: a reading held
            // longer than the fault time while the car changes speed is a stuck sensor.
            let moved = (speed - self.stuck_since[i].1).abs() > STUCK_SPAN * self.p.vehicle.wheel_radius;
            let stuck = fast && self.stuck_time[i] > e.fault_time && moved;
            if self.dropout_time[i] > e.fault_time || stuck {
                self.faults.wheel[i] = true;
            }
        }
    }

    /// Learns the gyro's offset against the rear wheels' yaw rate in calm driving (rear wheels
    /// trusted and carrying little and equal force) and tells a gyro that departs from its
    /// references: the rear wheels' yaw rate then, and `ay / Vx` in quasi-steady driving (small yaw
    /// acceleration, moderate ay; the wheels may then be braked apart, by the controller itself
    /// reacting to a false yaw rate).
    fn check_gyro(&mut self, s: &Sensors, ay: f64, fx: &[f64; 4], fz: &[f64; 4], ts: f64) {
        let (v, e) = (&self.p.vehicle, &self.p.estimation);
        let vx = self.speed.vx;
        let moving = vx > FAULT_SPEED && ay.abs() < 0.3 * G;
        let rear_calm = self.speed.trusted[2]
            && self.speed.trusted[3]
            && (fx[2] - fx[3]).abs() < 0.03 * fz[2].min(fz[3])
            && fx[2].abs().max(fx[3].abs()) < 0.1 * fz[2].min(fz[3]);
        // Quasi-steady and not sliding: then ay / Vx is the yaw rate (a sliding car's Vy' is not
        // small, and at low speed a little Vy' is a large error in ay / Vx).
        let steady = self.yaw_accel_slow.abs() < STEADY_YAW_ACCEL
            && vx > GYRO_CHECK_SPEED
            && (self.lateral.vy / vx).abs() < GYRO_CHECK_SIDESLIP
            && ay.abs() < 0.5 * self.friction.mu[self.lowest()] * G;
        let gyro = s.yaw_rate - self.gyro_bias;
        let reference = if !moving {
            None
        } else if rear_calm {
            let wheels = v.wheel_radius * (self.omega[3] - self.omega[2]) / v.track;
            self.gyro_bias = (self.gyro_bias + ts / e.gyro_bias_tau * (gyro - wheels))
                .clamp(-GYRO_BIAS_MAX, GYRO_BIAS_MAX);
            Some(wheels)
        } else if steady {
            // Not less the lateral filter's offset: that offset can absorb a gyro fault.
            Some(ay / vx)
        } else {
            None
        };
        let Some(reference) = reference else { return };
        // The references carry noise (the wheels' teeth, ≈ 0.01 rad/s a sample): the test is on
        // the disagreement low-passed over 0.1 s.
        self.gyro_error += (ts / GYRO_ERROR_TAU).min(1.0) * (gyro - reference - self.gyro_error);
        self.gyro_time = if self.gyro_error.abs() > e.gyro_fault { self.gyro_time + ts } else { 0.0 };
        if self.gyro_time > e.fault_time {
            self.faults.gyro = true;
        }
    }
}

impl Estimator for Observer {
    fn reset(&mut self) {
        *self = Observer::new(&self.p);
    }

    fn step(&mut self, s: &Sensors, torque: &[f64; 4]) -> Estimate {
        self.step_held(s, torque, 0)
    }

    /// Sensors → corrected signals → wheels → speed → gyro check → slips → lateral filter →
    /// axle forces → friction, each a stage below. A held wheel speed is predicted by its filter
    /// and left out of the speed and the friction; held motion signals (yaw rate, accelerations,
    /// steering) leave the lateral filter predicting and the gyro and the friction as they were.
    fn step_held(&mut self, s: &Sensors, torque: &[f64; 4], held: u16) -> Estimate {
        if let Some(refused) = self.refuse(s) {
            return refused;
        }
        self.start(s, torque);
        self.check_wheels(s, self.p.upper.ts, held);
        let (ax, ay, gamma) = self.corrected(s);
        let delta = s.delta_f - self.p.estimation.steering_offset;
        let fx = self.filter_wheels(s, torque, held);
        self.filter_yaw_accel(s);
        let fz = wheel_loads(&self.p.vehicle, ax, ay);
        self.speed_step(ax, gamma, delta, &fx, &fz, torque, held);
        let motion = held & HELD_MOTION == 0;
        if motion && held & (HELD_WHEELS[2] | HELD_WHEELS[3]) == 0 {
            self.check_gyro(s, ay, &fx, &fz, self.p.upper.ts);
        }
        let kappa = self.slips(delta, gamma, held);
        let tires = self.tire.wheels(&self.p.estimation, &fz);
        let mu = self.friction.mu[self.lowest()];
        let vx = self.speed.vx;
        self.held_motion_time = if motion { 0.0 } else { self.held_motion_time + self.p.upper.ts };
        let integrate = self.held_motion_time <= self.p.estimation.fault_time;
        let data =
            LateralData { vx, yaw_rate: gamma, ay, delta, kappa, fz, tires, mu, update: motion, integrate };
        self.lateral.step(&self.p.estimation, &self.p.vehicle, self.p.upper.ts, &data);
        let force = self.axle_forces(ay, delta, &fx, &fz);
        let before = self.friction;
        self.friction_step(gamma, delta, &kappa, &fz, &tires, &force);
        for i in (0..4).filter(|&i| !motion || held & HELD_WHEELS[i] != 0) {
            self.friction.mu[i] = before.mu[i];
            self.friction.var[i] = before.var[i];
        }
        self.last = *s;
        self.lead.push(&self.torque);
        let lead = self.lead.added_spin(&self.p.vehicle, self.p.upper.ts);
        self.estimate(gamma, ax, ay, fx, lead)
    }
}

/// The observer's stages.
impl Observer {
    /// A sample with a non-finite channel: the last estimate held (invalid); a channel that stays
    /// non-finite is a fault.
    fn refuse(&mut self, s: &Sensors) -> Option<Estimate> {
        if s.is_finite() {
            self.non_finite_time = 0.0;
            return None;
        }
        self.non_finite_time += self.p.upper.ts;
        if self.non_finite_time > self.p.estimation.fault_time {
            self.faults.non_finite = true;
        }
        Some(Estimate { valid: false, faults: self.faults, ..self.last_estimate })
    }

    /// The first usable sample starts the filters: the speed from the wheels.
    fn start(&mut self, s: &Sensors, torque: &[f64; 4]) {
        if self.started {
            return;
        }
        self.started = true;
        self.last = *s;
        self.torque = *torque;
        self.lead.start(torque);
        self.speed = Speed::start(&self.p.vehicle, &s.omega, &self.faults.wheel);
        self.omega = s.omega;
    }

    /// The accelerations less pitch and roll (they make the accelerometers read g sin(angle) more,
    /// docs/sensors.md), the yaw rate less the gyro's learnt offset.
    fn corrected(&self, s: &Sensors) -> (f64, f64, f64) {
        let e = &self.p.estimation;
        let ax = s.ax / (1.0 + G * e.pitch_gradient);
        let ay = s.ay / (1.0 + G * e.roll_gradient);
        (ax, ay, s.yaw_rate - self.gyro_bias)
    }

    /// Wheel speeds through an α–β filter (the speed and its rate: the sensors' tooth and timer
    /// noise out of the slips, the spin accelerations and the forces), the motors' torques through
    /// their lag; each wheel's longitudinal force from its spin balance [N].
    fn filter_wheels(&mut self, s: &Sensors, torque: &[f64; 4], held: u16) -> [f64; 4] {
        let (v, ts) = (&self.p.vehicle, self.p.upper.ts);
        let tau = v.motor_time_constant;
        let c = if tau > 0.0 { 1.0 - libm::exp(-ts / tau) } else { 1.0 };
        for i in 0..4 {
            let predicted = self.omega[i] + ts * self.omega_rate[i];
            // A held reading: the filter's own prediction.
            let r = if held & Measurement::bit(field::OMEGA + i) != 0 { 0.0 } else { s.omega[i] - predicted };
            self.omega[i] = predicted + WHEEL_ALPHA * r;
            self.omega_rate[i] += WHEEL_BETA * r / ts;
        }
        core::array::from_fn(|i| {
            self.torque[i] += c * (torque[i] - self.torque[i]);
            (self.torque[i] - v.wheel_inertia * self.omega_rate[i]) / v.wheel_radius
        })
    }

    /// The yaw acceleration from the gyro, low-passed lightly and over 0.1 s.
    fn filter_yaw_accel(&mut self, s: &Sensors) {
        let ts = self.p.upper.ts;
        let yaw_accel = (s.yaw_rate - self.last.yaw_rate) / ts;
        self.yaw_accel += YAW_ACCEL_FILTER * (yaw_accel - self.yaw_accel);
        self.yaw_accel_slow += (ts / 0.1).min(1.0) * (yaw_accel - self.yaw_accel_slow);
    }

    /// The vehicle speed from the wheels that can be trusted (not faulty, not held) and the
    /// accelerometer.
    #[allow(clippy::too_many_arguments)]
    fn speed_step(
        &mut self,
        ax: f64,
        gamma: f64,
        delta: f64,
        fx: &[f64; 4],
        fz: &[f64; 4],
        torque: &[f64; 4],
        held: u16,
    ) {
        let (v, e) = (&self.p.vehicle, &self.p.estimation);
        let wheels = WheelData {
            omega: self.omega,
            accel: self.omega_rate.map(|r| v.wheel_radius * r),
            fx: *fx,
            fz: *fz,
            faulty: core::array::from_fn(|i| self.faults.wheel[i] || held & HELD_WHEELS[i] != 0),
            torque_sum: torque.iter().sum(),
        };
        self.speed.step(e, v, self.p.upper.ts, ax, self.lateral.vy, gamma, delta, &wheels);
    }

    /// Slip ratios at the estimated speed (zero on a faulty wheel or a held reading: unknown).
    fn slips(&self, delta: f64, gamma: f64, held: u16) -> [f64; 4] {
        let v = &self.p.vehicle;
        let coeffs = wheel_speed_coeffs(v, delta);
        core::array::from_fn(|i| {
            let k = slip_ratio(v.wheel_radius * self.omega[i], self.speed.vx + coeffs[i] * gamma);
            if self.faults.wheel[i] || held & HELD_WHEELS[i] != 0 {
                0.0
            } else {
                k.clamp(-1.0, 1.0)
            }
        })
    }

    /// Each wheel's (Fx, Fy): the lateral force per axle from the body's balance, shared by load.
    fn axle_forces(&self, ay: f64, delta: f64, fx: &[f64; 4], fz: &[f64; 4]) -> [[f64; 2]; 4] {
        let v = &self.p.vehicle;
        let l = v.wheelbase();
        let m_ay = v.mass * ay;
        let axle = [
            (m_ay * v.lr + v.yaw_inertia * self.yaw_accel) / l / libm::cos(delta),
            (m_ay * v.lf - v.yaw_inertia * self.yaw_accel) / l,
        ];
        core::array::from_fn(|i| {
            let (a, b) = (i / 2 * 2, i / 2 * 2 + 1);
            let share = fz[i] / (fz[a] + fz[b]).max(1.0);
            [fx[i], axle[i / 2] * share]
        })
    }

    /// The friction under each wheel from its forces against the tire model; a faulty wheel's
    /// readings say nothing of its road. Every period: updating every other one (half the
    /// estimator's cost) let A on estimates spin in FMVSS 126 on μ 0.35 (the estimate came down
    /// too slowly).
    fn friction_step(
        &mut self,
        gamma: f64,
        delta: f64,
        kappa: &[f64; 4],
        fz: &[f64; 4],
        tires: &[tire::WheelTire; 4],
        force: &[[f64; 2]; 4],
    ) {
        let x = [self.speed.vx, self.lateral.vy, gamma];
        let before = self.friction;
        let transient = self.yaw_accel.abs() > TRANSIENT_YAW_ACCEL;
        let (e, v) = (&self.p.estimation, &self.p.vehicle);
        self.friction.step(e, v, self.p.upper.ts, x, delta, kappa, fz, tires, force, transient);
        for i in (0..4).filter(|&i| self.faults.wheel[i]) {
            self.friction.mu[i] = before.mu[i];
        }
    }

    /// This period's estimate, kept to hold over an invalid sample.
    fn estimate(
        &mut self,
        gamma: f64,
        ax: f64,
        ay: f64,
        fx: [f64; 4],
        wheel_speed_lead: [f64; 4],
    ) -> Estimate {
        let low = self.lowest();
        let est = Estimate {
            vx: self.speed.vx,
            vy: self.lateral.vy,
            yaw_rate: gamma,
            ax,
            ay,
            mu: self.friction.mu[low],
            mu_wheel: self.friction.mu,
            mu_confidence: self.friction.confidence(low),
            vy_std: libm::sqrt(self.lateral.p[0][0].max(0.0)),
            fx,
            omega: self.omega,
            wheel_speed_lead,
            valid: true,
            faults: self.faults,
        };
        self.last_estimate = est;
        est
    }
}

impl Observer {
    /// The wheel with the lowest friction estimate: what the controller is told (as it is told the
    /// lowest μ under the car on true states).
    fn lowest(&self) -> usize {
        (0..4).fold(0, |b, i| if self.friction.mu[i] < self.friction.mu[b] { i } else { b })
    }
}

/// A controller on estimated states: each step the estimator's Vx, Vy, μ, corrected yaw rate and
/// accelerations replace the measurement's own, then the inner controller runs. On a sensor fault
/// (latched) the output is zero additional torque with status `SensorFault`; a single non-finite
/// reading gives zero torque with status `InvalidInput`.
pub struct Estimated<E: Estimator, C: Controller> {
    pub estimator: E,
    pub inner: C,
    torque_add_max: f64,
    /// The steering sensor's calibrated offset at the road wheels [rad]
    /// (`estimation.steering_offset`): the controller sees the steering less it, whatever the
    /// estimator.
    steering_offset: f64,
    /// Wheel torques commanded last period [N·m], `None` before the first step.
    last_command: Option<[f64; 4]>,
}

impl<E: Estimator, C: Controller> Estimated<E, C> {
    pub fn new(p: &Params, estimator: E, inner: C) -> Self {
        Estimated {
            estimator,
            inner,
            torque_add_max: p.vehicle.torque_add_max,
            steering_offset: p.estimation.steering_offset,
            last_command: None,
        }
    }

    /// The measurement the controller sees: the estimator's Vx, Vy, μ, corrected yaw rate,
    /// accelerations and filtered wheel speeds in place of the measurement's own, and the
    /// steering less its calibrated offset.
    fn seen(&self, m: &Measurement, est: &Estimate) -> Measurement {
        Measurement {
            vx: est.vx,
            vy: est.vy,
            yaw_rate: est.yaw_rate,
            ax: est.ax,
            ay: est.ay,
            delta_f: m.delta_f - self.steering_offset,
            omega: est.omega,
            mu: est.mu,
            ..*m
        }
    }
}

impl<E: Estimator, C: Controller> Controller for Estimated<E, C> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.estimator.reset();
        self.inner.reset();
        self.last_command = None;
    }

    fn step(&mut self, m: &Measurement) -> Output {
        self.step_held(m, 0)
    }

    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        let command = self.last_command.unwrap_or([m.torque_driver; 4]);
        let est = self.estimator.step_held(&Sensors::of(m), &command, held);
        let diag = EstimateDiag { vx: est.vx, vy: est.vy, mu: est.mu, faults: est.faults.code() };
        let passive = |status| Output {
            torque_add: [0.0; 4],
            diag: Diagnostics { status, estimate: Some(diag), ..Diagnostics::default() },
        };
        if est.faults.any() {
            self.inner.reset();
            self.last_command = Some([m.torque_driver; 4]).filter(|c| c[0].is_finite());
            return passive(Status::SensorFault);
        }
        if !est.valid {
            self.last_command = None;
            return passive(Status::InvalidInput);
        }
        self.inner.confide(&confidence(&est, m));
        let mut out = self.inner.step_held(&self.seen(m, &est), held);
        out.diag.estimate = Some(diag);
        let (lo, hi) = additional_torque_range(m.torque_driver, self.torque_add_max);
        self.last_command =
            Some(out.torque_add.map(|a| m.torque_driver + if a.is_finite() { a.clamp(lo, hi) } else { 0.0 }));
        out
    }

    /// The safe mode: the estimator goes on (with what was applied), and so does what the
    /// controller keeps current; on the way back the estimates are there. A held wheel speed is
    /// the plausibility checks' substitute, not a reading: the slip loops do not act on it.
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        let command = self.last_command.unwrap_or([m.torque_driver; 4]);
        let est = self.estimator.step_held(&Sensors::of(m), &command, held);
        let torque = if est.valid && !est.faults.any() {
            self.inner.confide(&confidence(&est, m));
            self.inner.idle(&self.seen(m, &est), held)
        } else {
            [0.0; 4]
        };
        let (lo, hi) = additional_torque_range(m.torque_driver, self.torque_add_max);
        self.last_command =
            Some(torque.map(|a| m.torque_driver + if a.is_finite() { a.clamp(lo, hi) } else { 0.0 }))
                .filter(|c| c[0].is_finite());
        torque
    }

    fn restart(&mut self) {
        self.inner.restart();
    }
}

/// What the controller is told beside the estimate: its uncertainty, and the wheel speeds as
/// measured (after the plausibility checks) with their lead, for the slip loops.
fn confidence(est: &Estimate, m: &Measurement) -> Confidence {
    Confidence {
        vy_std: est.vy_std,
        mu: est.mu_confidence,
        wheel_speeds: Some(m.omega),
        wheel_speed_lead: est.wheel_speed_lead,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Off;

    const VX: f64 = 20.0;

    /// The sensors of a car running straight at `VX` with free-rolling wheels.
    fn straight(p: &Params, t: f64) -> Sensors {
        Sensors { t, omega: [VX / p.vehicle.wheel_radius; 4], torque_driver: 0.0, ..Sensors::default() }
    }

    fn run(obs: &mut Observer, p: &Params, n: usize, mut edit: impl FnMut(usize, &mut Sensors)) -> Estimate {
        let mut est = Estimate::default();
        for k in 0..n {
            let mut s = straight(p, k as f64 * p.upper.ts);
            edit(k, &mut s);
            est = obs.step(&s, &[0.0; 4]);
        }
        est
    }

    #[test]
    fn the_corrected_stage_takes_out_roll_pitch_and_the_gyro_offset() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        obs.gyro_bias = 0.01;
        let e = &p.estimation;
        let (ax, ay) = (-3.0, 5.0);
        let s = Sensors {
            ax: ax * (1.0 + G * e.pitch_gradient),
            ay: ay * (1.0 + G * e.roll_gradient),
            yaw_rate: 0.3,
            ..straight(&p, 0.0)
        };
        let (cx, cy, gamma) = obs.corrected(&s);
        assert!((cx - ax).abs() < 1e-12 && (cy - ay).abs() < 1e-12, "{cx} {cy}");
        assert!((gamma - 0.29).abs() < 1e-15);
    }

    #[test]
    fn the_wheel_stage_settles_on_the_spin_balance() {
        // A wheel turning steadily under a torque T: no spin acceleration, so Fx = T / Re.
        let p = Params::default();
        let mut obs = Observer::new(&p);
        let s = straight(&p, 0.0);
        obs.start(&s, &[0.0; 4]);
        let torque = [200.0, -100.0, 0.0, 50.0];
        let mut fx = [0.0; 4];
        for _ in 0..2000 {
            fx = obs.filter_wheels(&s, &torque, 0);
        }
        for i in 0..4 {
            let expected = torque[i] / p.vehicle.wheel_radius;
            assert!(
                (fx[i] - expected).abs() < 1e-6 * expected.abs().max(1.0),
                "{i}: {} vs {expected}",
                fx[i]
            );
            assert!(obs.omega_rate[i].abs() < 1e-9);
        }
    }

    #[test]
    fn the_axle_forces_balance_the_body_in_a_steady_turn() {
        let p = Params::default();
        let v = &p.vehicle;
        let obs = Observer::new(&p);
        let (ay, delta) = (4.0, 0.05);
        let fz = wheel_loads(v, 0.0, ay);
        let f = obs.axle_forces(ay, delta, &[0.0; 4], &fz);
        let front = (f[0][1] + f[1][1]) * libm::cos(delta);
        let rear = f[2][1] + f[3][1];
        assert!((front + rear - v.mass * ay).abs() < 1e-9 * v.mass * ay, "Σ Fy = m Ay");
        assert!((v.lf * front - v.lr * rear).abs() < 1e-9 * v.mass * ay, "no yaw moment");
        // Shared by load: the outer wheel carries more.
        assert!((f[1][1] / f[0][1] - fz[1] / fz[0]).abs() < 1e-12);
    }

    #[test]
    fn the_slip_stage_reads_the_wheels_against_the_speed_and_drops_a_faulty_wheel() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        obs.speed.vx = VX;
        obs.omega = [
            1.1 * VX / p.vehicle.wheel_radius,
            VX / p.vehicle.wheel_radius,
            0.9 * VX / p.vehicle.wheel_radius,
            0.0,
        ];
        obs.faults.wheel[3] = true;
        let k = obs.slips(0.0, 0.0, 0);
        assert!((k[0] - 0.1).abs() < 1e-12 && k[1].abs() < 1e-12 && (k[2] + 0.1).abs() < 1e-12, "{k:?}");
        assert_eq!(k[3], 0.0, "a faulty wheel says nothing");
    }

    #[test]
    fn a_held_wheel_speed_is_predicted_and_not_taken_for_a_stuck_sensor() {
        // Braking at 6 m/s² from 25 m/s; one wheel's reading held (as the plausibility checks
        // substitute it) for 0.19 s.
        let p = Params::default();
        let r = p.vehicle.wheel_radius;
        let run = |told: bool| {
            let mut obs = Observer::new(&p);
            let mut est = Estimate::default();
            let mut held_value = 0.0;
            for k in 0..200 {
                let t = k as f64 * p.upper.ts;
                let v = 25.0 - 6.0 * t;
                let mut s = Sensors { t, ax: -6.0, omega: [v / r; 4], ..Sensors::default() };
                let holding = (100..119).contains(&k);
                if k == 100 {
                    held_value = s.omega[0];
                }
                if holding {
                    s.omega[0] = held_value;
                }
                let held = if holding && told { Measurement::bit(field::OMEGA) } else { 0 };
                est = obs.step_held(&s, &[0.0; 4], held);
                if k == 118 {
                    return (est, (obs.omega[0] * r - v).abs(), v);
                }
            }
            (est, f64::NAN, 0.0)
        };
        let (told, told_err, v) = run(true);
        let (raw, raw_err, _) = run(false);
        assert!(!told.faults.any());
        assert!((told.vx - v).abs() < 0.05, "{} vs {v}", told.vx);
        assert!(
            told_err < 0.05 && told_err < 0.2 * raw_err,
            "the filter's prediction {told_err} vs the held reading {raw_err}"
        );
        let _ = raw;
    }

    #[test]
    fn straight_running_gives_the_wheels_speed_and_no_sideslip() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        let est = run(&mut obs, &p, 200, |_, _| {});
        assert!((est.vx - VX).abs() < 1e-9 && est.vy.abs() < 1e-6, "{est:?}");
        assert!(!est.faults.any() && est.valid);
        // Friction is held where nothing tells it.
        assert_eq!(est.mu, p.estimation.mu_initial);
    }

    #[test]
    fn a_spinning_wheel_does_not_carry_the_speed_away() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        // The rear-left wheel spins up by 40 % over 0.5 s while the car keeps its speed.
        let est = run(&mut obs, &p, 300, |k, s| {
            let over = ((k as f64 - 100.0) / 50.0).clamp(0.0, 1.0) * 0.4;
            s.omega[2] *= 1.0 + over;
        });
        assert!((est.vx - VX).abs() < 0.1, "{}", est.vx);
        assert!(!est.faults.any());
    }

    #[test]
    fn the_accelerometer_carries_the_speed_when_every_wheel_locks() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        // Braking at 6 m/s² from 1 s; all four wheels lock at once (no ABS), the car slows.
        let ts = p.upper.ts;
        let est = run(&mut obs, &p, 150, |k, s| {
            let t = k as f64 * ts;
            let v = VX - 6.0 * (t - 1.0).max(0.0);
            s.ax = if t > 1.0 { -6.0 } else { 0.0 };
            s.torque_driver = if t > 1.0 { -800.0 } else { 0.0 };
            let wheel = if t > 1.1 { 0.0 } else { v / p.vehicle.wheel_radius };
            s.omega = [wheel; 4];
        });
        let truth = VX - 6.0 * 0.49;
        assert!((est.vx - truth).abs() < 0.3, "{} vs {truth}", est.vx);
    }

    #[test]
    fn a_dropped_out_wheel_sensor_is_found_and_the_controller_goes_passive() {
        let p = Params::default();
        let mut c = Estimated::new(&p, Observer::new(&p), Off);
        let ts = p.upper.ts;
        let mut flagged_at = None;
        for k in 0..200 {
            let t = k as f64 * ts;
            let s = straight(&p, t);
            let mut m = Measurement {
                t,
                yaw_rate: s.yaw_rate,
                omega: s.omega,
                vx: f64::NAN, // not read: the estimator replaces it
                mu: f64::NAN,
                vy: f64::NAN,
                ..Measurement::default()
            };
            if t >= 1.0 {
                m.omega[1] = 0.0;
            }
            let o = c.step(&m);
            let est = o.diag.estimate.unwrap();
            assert!(est.vx.is_finite() && (est.vx - VX).abs() < 0.5, "t {t}: {est:?}");
            if o.diag.status == Status::SensorFault {
                flagged_at.get_or_insert(t);
                assert_eq!(o.torque_add, [0.0; 4]);
                assert_eq!(est.faults, 1 << 1);
            }
        }
        let t = flagged_at.expect("the dropout was never found");
        let ft = p.estimation.fault_time;
        assert!(t >= 1.0 + ft - ts - 1e-9 && t <= 1.0 + ft + ts, "{t}");
    }

    #[test]
    fn a_stuck_wheel_sensor_is_found_once_the_car_changes_speed() {
        let p = Params::default();
        let mut obs = Observer::new(&p);
        let ts = p.upper.ts;
        let est = run(&mut obs, &p, 300, |k, s| {
            let t = k as f64 * ts;
            let v = VX - 3.0 * (t - 1.0).max(0.0);
            s.ax = if t > 1.0 { -3.0 } else { 0.0 };
            s.omega = [v / p.vehicle.wheel_radius; 4];
            s.omega[3] = VX.min(if t >= 1.0 { VX } else { v }) / p.vehicle.wheel_radius;
        });
        assert_eq!(est.faults.wheel, [false, false, false, true]);
        assert!((est.vx - (VX - 3.0 * 1.99)).abs() < 0.3, "{}", est.vx);
    }

    #[test]
    fn a_gyro_offset_step_in_calm_driving_is_a_gyro_fault_and_a_small_offset_is_learnt() {
        let p = Params::default();
        // A small constant offset is learnt against the rear wheels and no fault is raised.
        let mut obs = Observer::new(&p);
        let est = run(&mut obs, &p, 3000, |_, s| s.yaw_rate = 0.01);
        assert!(!est.faults.gyro, "{est:?}");
        assert!(est.yaw_rate.abs() < 0.002, "offset left: {}", est.yaw_rate);
        // A step beyond `gyro_fault` is a fault after `fault_time`.
        let mut obs = Observer::new(&p);
        let ts = p.upper.ts;
        let est = run(&mut obs, &p, 200, |k, s| s.yaw_rate = if k as f64 * ts >= 1.0 { 0.06 } else { 0.0 });
        assert!(est.faults.gyro && est.faults.code() == 1 << 4, "{est:?}");
    }

    /// The calibrated steering offset comes off the steering the controller sees.
    #[test]
    fn the_controller_sees_the_steering_less_its_calibrated_offset() {
        struct Steer(f64);
        impl Controller for Steer {
            fn name(&self) -> &'static str {
                "steer"
            }
            fn reset(&mut self) {}
            fn step(&mut self, m: &Measurement) -> Output {
                self.0 = m.delta_f;
                Off.step(m)
            }
        }
        let mut p = Params::default();
        p.estimation.steering_offset = 0.002;
        let mut c = Estimated::new(&p, Observer::new(&p), Steer(f64::NAN));
        let m = Measurement {
            vx: VX,
            delta_f: 0.012,
            omega: [VX / p.vehicle.wheel_radius; 4],
            ..Measurement::default()
        };
        c.step(&m);
        assert!((c.inner.0 - 0.010).abs() < 1e-15, "{}", c.inner.0);
    }

    /// With a lead of one period (the default), the lead is what the motors' last torque change
    /// adds to the spin over it, ts ΔT / Iw with ΔT through the motors' lag; none in steady torque
    /// or without a lead.
    #[test]
    fn the_wheel_speeds_lead_is_the_spin_the_last_torque_change_adds() {
        let p = Params::default();
        let (v, ts) = (p.vehicle, p.upper.ts);
        let mut obs = Observer::new(&p);
        let mut none = p;
        none.estimation.wheel_speed_lead_periods = 0.0;
        let mut plain = Observer::new(&none);
        let steady = [-300.0; 4];
        let mut est = Estimate::default();
        for k in 0..20 {
            est = obs.step(&straight(&p, k as f64 * ts), &steady);
            assert_eq!(plain.step(&straight(&p, k as f64 * ts), &steady).wheel_speed_lead, [0.0; 4]);
        }
        let released = [-300.0, 0.0, -300.0, -600.0];
        assert_eq!(plain.step(&straight(&p, 20.0 * ts), &released).wheel_speed_lead, [0.0; 4]);
        assert!(est.wheel_speed_lead.iter().all(|l| l.abs() < 1e-9), "{:?}", est.wheel_speed_lead);
        let before = obs.torque;
        let est = obs.step(&straight(&p, 20.0 * ts), &released);
        let c = 1.0 - libm::exp(-ts / v.motor_time_constant);
        for i in 0..4 {
            let expected = ts * c * (released[i] - before[i]) / v.wheel_inertia;
            let lead = est.wheel_speed_lead[i];
            assert!((lead - expected).abs() < 1e-9, "wheel {i}: {lead} vs {expected}");
        }
        assert!(est.wheel_speed_lead[1] > 0.5, "a released wheel spins up: {:?}", est.wheel_speed_lead);
        // A period on, the lead is the last period's change alone (two periods would add both).
        let before = obs.torque;
        let est = obs.step(&straight(&p, 21.0 * ts), &released);
        for (i, (now, then)) in obs.torque.iter().zip(before).enumerate() {
            let expected = ts * (now - then) / v.wheel_inertia;
            let lead = est.wheel_speed_lead[i];
            assert!((lead - expected).abs() < 1e-9, "wheel {i}: {lead} vs {expected}");
        }
        // Reset forgets the torques: started again on the released ones, no lead.
        obs.reset();
        let est = obs.step(&straight(&p, 0.0), &released);
        assert_eq!(est.wheel_speed_lead, [0.0; 4]);
    }

    #[test]
    fn the_controller_is_told_how_sure_the_estimates_are() {
        struct Spy(Option<Confidence>);
        impl Controller for Spy {
            fn name(&self) -> &'static str {
                "spy"
            }
            fn reset(&mut self) {}
            fn step(&mut self, m: &Measurement) -> Output {
                Off.step(m)
            }
            fn confide(&mut self, c: &Confidence) {
                self.0 = Some(*c);
            }
        }
        let p = Params::default();
        let mut c = Estimated::new(&p, Observer::new(&p), Spy(None));
        let w = VX / p.vehicle.wheel_radius;
        let m = Measurement { vx: VX, omega: [w; 4], ..Measurement::default() };
        for k in 0..50 {
            // The driver brakes in the last period: the next step's torques change.
            let torque_driver = if k == 49 { -500.0 } else { 0.0 };
            c.step(&Measurement { t: k as f64 * p.upper.ts, torque_driver, ..m });
        }
        let told = c.inner.0.expect("told before the step");
        let lateral = c.estimator.lateral.p[0][0];
        assert!(told.vy_std > 0.0 && (told.vy_std * told.vy_std - lateral).abs() < 1e-12, "{told:?}");
        assert!((0.0..=1.0).contains(&told.mu), "{told:?}");
        // A wheel that drops: the slip loops are told its speed as measured, while the
        // estimate's filtered one lags behind it.
        let drop = Measurement { t: 50.0 * p.upper.ts, omega: [w, w, 0.6 * w, w], ..m };
        let out = c.step(&drop);
        let told = c.inner.0.unwrap();
        assert_eq!(told.wheel_speeds, Some(drop.omega));
        assert_eq!(told.wheel_speed_lead, c.estimator.last_estimate.wheel_speed_lead);
        assert!(told.wheel_speed_lead.iter().all(|&l| l < -0.1), "braking slows the wheels: {told:?}");
        assert!(c.estimator.omega[2] > 0.7 * w, "{:?}", c.estimator.omega);
        assert_eq!(out.diag.status, Status::Ok);
        // The safe mode's slip loops are told too.
        let next = Measurement { t: 51.0 * p.upper.ts, omega: [w, w, 0.5 * w, w], ..m };
        c.idle(&next, 0);
        assert_eq!(c.inner.0.unwrap().wheel_speeds, Some(next.omega));
    }

    #[test]
    fn a_non_finite_reading_holds_the_estimate_and_a_lasting_one_is_a_fault() {
        let p = Params::default();
        let mut c = Estimated::new(&p, Observer::new(&p), Off);
        let ts = p.upper.ts;
        let step = |c: &mut Estimated<Observer, Off>, k: usize, nan: bool| {
            let s = straight(&p, k as f64 * ts);
            let m = Measurement {
                t: s.t,
                omega: s.omega,
                yaw_rate: if nan { f64::NAN } else { 0.0 },
                ..Measurement::default()
            };
            c.step(&m)
        };
        for k in 0..100 {
            step(&mut c, k, false);
        }
        // One bad sample: zero torque, input invalid, no fault latched; the estimate is held.
        let o = step(&mut c, 100, true);
        assert_eq!((o.diag.status, o.torque_add), (Status::InvalidInput, [0.0; 4]));
        assert!((o.diag.estimate.unwrap().vx - VX).abs() < 1e-6);
        assert_eq!(step(&mut c, 101, false).diag.status, Status::Ok);
        // A lasting one becomes a latched fault.
        let mut last = Output::default();
        for k in 102..200 {
            last = step(&mut c, k, true);
        }
        assert_eq!(last.diag.estimate.unwrap().faults, 1 << 5);
        assert_eq!(step(&mut c, 200, false).diag.status, Status::SensorFault);
    }
}
