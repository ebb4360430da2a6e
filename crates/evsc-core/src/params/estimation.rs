//! `[estimation]`: the state estimator's gains, noises and tire, their defaults and field table.

use serde::{Deserialize, Serialize};

use super::{Field, MU_RANGE};

/// The state estimator (`crate::estimation`): vehicle speed, lateral velocity and road friction
/// from the sensors a production car has (`docs/estimation.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Estimation {
    /// The controllers run on the estimator's Vx, Vy and μ instead of the measurement's own
    /// (off by default: the paper assumes them known).
    pub enabled: bool,
    /// Gain of the speed estimate's correction toward the reliable wheels [1/s].
    pub speed_gain: f64,
    /// Gain of the longitudinal accelerometer's bias estimate [1/s²].
    pub ax_bias_gain: f64,
    /// A wheel whose circumferential acceleration differs from Ax by more is spinning up or
    /// locking and is left out of the speed estimate [m/s²].
    pub wheel_accel_outlier: f64,
    /// Process noise of Vy in the lateral filter [m/s^1.5] (accelerometer noise and unmodelled
    /// dynamics of the kinematic integration).
    pub vy_process: f64,
    /// Random walk of the lateral accelerometer's offset [m/s^2.5].
    pub ay_bias_process: f64,
    /// Standard deviation of the tire model's lateral acceleration in the linear range [m/s²].
    pub ay_model_noise: f64,
    /// Its growth at the friction limit [m/s²] (× utilisation²): the model is poorest there.
    pub ay_model_noise_limit: f64,
    /// Friction assumed until the tires have been used enough to tell [-].
    pub mu_initial: f64,
    /// Random walk of each wheel's friction estimate [1/√s].
    pub mu_process: f64,
    /// Standard deviation of a wheel's measured force utilisation |F|/Fz [-].
    pub mu_noise: f64,
    /// Body roll per lateral acceleration that the accelerometers see [rad/(m/s²)] (0 by default:
    /// the exact states have no roll in them; the `realistic` set gives the car's).
    pub roll_gradient: f64,
    /// Body pitch per longitudinal acceleration [rad/(m/s²)].
    pub pitch_gradient: f64,
    /// What the steering-angle sensor reads, at the road wheels, with the wheels straight [rad]
    /// (0 by default: none known; `evsc calibrate` fits it from straight running, the `realistic`
    /// set gives its sensor's). The estimator and the controllers behind it take it off the
    /// measured steering.
    pub steering_offset: f64,
    /// How far the slip loops carry each wheel-speed reading forward by the torques applied since,
    /// in periods (`estimation::lead`): the reading's age (half a period for speeds counted over the
    /// period, as ABS units count them, plus any bus delay) and half a period more, to the middle
    /// of the period the loops' command acts in, rounded down. 1 by default: speeds counted over
    /// the period and wired to the unit.
    pub wheel_speed_lead_periods: f64,
    /// Time constant of the gyro's offset learning against the rear wheels' yaw rate [s].
    pub gyro_bias_tau: f64,
    /// Gyro and wheel yaw rate disagreeing by more in calm driving is a gyro fault [rad/s].
    pub gyro_fault: f64,
    /// How long a symptom must last to be a fault [s].
    pub fault_time: f64,
    /// The estimator's tire (`estimation::tire`), fitted to the car's tire at 4 kN: cornering
    /// stiffness per load [1/rad] and its relative change per relative load change [-].
    pub tire_cornering_stiffness: f64,
    pub tire_cornering_load: f64,
    /// Longitudinal slip stiffness per load [-] and its load sensitivity [-].
    pub tire_slip_stiffness: f64,
    pub tire_slip_load: f64,
    /// Peaks per μ Fz, lateral and longitudinal [-], and their load sensitivity [-].
    pub tire_peak_lateral: f64,
    pub tire_peak_longitudinal: f64,
    pub tire_peak_load: f64,
    /// Magic Formula shape C and curvature E, lateral and longitudinal [-].
    pub tire_shape_lateral: f64,
    pub tire_curvature_lateral: f64,
    /// Change of the lateral curvature E per relative load change [-].
    pub tire_curvature_load: f64,
    pub tire_shape_longitudinal: f64,
    pub tire_curvature_longitudinal: f64,
    /// The tires' lateral relaxation length [m]: their forces lag the slip angle over this much
    /// rolling, which the lateral filter takes as its model's uncertainty in quick steers (0.5, a
    /// passenger-car tire's; `evsc calibrate` fits the car's).
    pub tire_relaxation_length: f64,
}

impl Default for Estimation {
    fn default() -> Self {
        Estimation {
            enabled: false,
            speed_gain: 4.0,
            ax_bias_gain: 0.5,
            wheel_accel_outlier: 2.5,
            vy_process: 0.15,
            ay_bias_process: 0.02,
            ay_model_noise: 0.05,
            ay_model_noise_limit: 0.6,
            mu_initial: 0.9,
            mu_process: 0.3,
            mu_noise: 0.1,
            roll_gradient: 0.0,
            pitch_gradient: 0.0,
            steering_offset: 0.0,
            wheel_speed_lead_periods: 1.0,
            gyro_bias_tau: 1.0,
            gyro_fault: 0.035,
            fault_time: 0.3,
            tire_cornering_stiffness: 14.7,
            tire_cornering_load: -0.70,
            tire_slip_stiffness: 32.2,
            tire_slip_load: 0.19,
            tire_peak_lateral: 0.92,
            tire_peak_longitudinal: 1.06,
            tire_peak_load: -0.09,
            tire_shape_lateral: 1.30,
            tire_curvature_lateral: -0.71,
            tire_curvature_load: -1.42,
            tire_shape_longitudinal: 1.65,
            tire_curvature_longitudinal: 0.61,
            tire_relaxation_length: 0.5,
        }
    }
}

impl Estimation {
    pub fn fields(&self) -> [Field; 30] {
        [
            Field::new("estimation.speed_gain", self.speed_gain, 0.0, 100.0, "1/s"),
            Field::new("estimation.ax_bias_gain", self.ax_bias_gain, 0.0, 100.0, "1/s²"),
            Field::new("estimation.wheel_accel_outlier", self.wheel_accel_outlier, 0.1, 50.0, "m/s²"),
            Field::new("estimation.vy_process", self.vy_process, 1e-4, 10.0, "m/s^1.5"),
            Field::new("estimation.ay_bias_process", self.ay_bias_process, 0.0, 1.0, "m/s^2.5"),
            Field::new("estimation.ay_model_noise", self.ay_model_noise, 1e-3, 10.0, "m/s²"),
            Field::new("estimation.ay_model_noise_limit", self.ay_model_noise_limit, 0.0, 100.0, "m/s²"),
            Field::new("estimation.mu_initial", self.mu_initial, MU_RANGE.0, MU_RANGE.1, "-"),
            Field::new("estimation.mu_process", self.mu_process, 0.0, 10.0, "1/√s"),
            Field::new("estimation.mu_noise", self.mu_noise, 1e-3, 1.0, "-"),
            Field::new("estimation.roll_gradient", self.roll_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("estimation.pitch_gradient", self.pitch_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("estimation.steering_offset", self.steering_offset, -0.05, 0.05, "rad"),
            Field::new(
                "estimation.wheel_speed_lead_periods",
                self.wheel_speed_lead_periods,
                0.0,
                crate::estimation::lead::PERIODS_MAX as f64,
                "periods",
            ),
            Field::new("estimation.gyro_bias_tau", self.gyro_bias_tau, 0.1, 1000.0, "s"),
            Field::new("estimation.gyro_fault", self.gyro_fault, 1e-3, 1.0, "rad/s"),
            Field::new("estimation.fault_time", self.fault_time, 0.01, 10.0, "s"),
            Field::new(
                "estimation.tire_cornering_stiffness",
                self.tire_cornering_stiffness,
                1.0,
                100.0,
                "1/rad",
            ),
            Field::new("estimation.tire_cornering_load", self.tire_cornering_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_slip_stiffness", self.tire_slip_stiffness, 1.0, 200.0, "-"),
            Field::new("estimation.tire_slip_load", self.tire_slip_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_peak_lateral", self.tire_peak_lateral, 0.3, 2.0, "-"),
            Field::new("estimation.tire_peak_longitudinal", self.tire_peak_longitudinal, 0.3, 2.0, "-"),
            Field::new("estimation.tire_peak_load", self.tire_peak_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_shape_lateral", self.tire_shape_lateral, 1.0, 1.9, "-"),
            Field::new("estimation.tire_curvature_lateral", self.tire_curvature_lateral, -5.0, 0.95, "-"),
            Field::new("estimation.tire_curvature_load", self.tire_curvature_load, -5.0, 5.0, "-"),
            Field::new("estimation.tire_shape_longitudinal", self.tire_shape_longitudinal, 1.0, 1.9, "-"),
            Field::new(
                "estimation.tire_curvature_longitudinal",
                self.tire_curvature_longitudinal,
                -5.0,
                0.95,
                "-",
            ),
            Field::new("estimation.tire_relaxation_length", self.tire_relaxation_length, 0.0, 3.0, "m"),
        ]
    }
}
