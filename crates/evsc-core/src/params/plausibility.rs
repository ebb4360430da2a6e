//! `[plausibility]`: the signal checks in front of every controller (ranges, rates, cross-check,
//! fault and recovery times), their defaults and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// The plausibility checks in front of every controller (`crate::plausibility`): each signal's
/// physical range and rate limit, the yaw rate's cross-check, and the fault and recovery times
/// (sources in `docs/reliability.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Plausibility {
    /// |yaw rate| at most [rad/s] (a spinning car stays below 2.5).
    pub yaw_rate_max: f64,
    /// |Ax|, |Ay| at most [m/s²] (3 g: beyond any tire, within any accelerometer's range).
    pub accel_max: f64,
    /// Wheel circumferential speed |ω R| at most [m/s].
    pub wheel_speed_max: f64,
    /// |handwheel angle| at most [rad] (the road-wheel angle times the steering ratio).
    pub handwheel_max: f64,
    /// Vx within [vx_min, vx_max] [m/s] and |Vy| at most vy_max [m/s] (states mode).
    pub vx_min: f64,
    pub vx_max: f64,
    pub vy_max: f64,
    /// |driver torque| per wheel at most [N·m].
    pub torque_driver_max: f64,
    /// Rate limits: yaw acceleration [rad/s²], jerk of Ax, Ay [m/s³], wheel acceleration
    /// [rad/s²], handwheel rate [rad/s], Vx and Vy rates [m/s²]. A signal further from its last
    /// plausible value than the limit times the time since is implausible.
    pub yaw_accel_max: f64,
    pub jerk_max: f64,
    pub wheel_accel_max: f64,
    pub handwheel_rate_max: f64,
    pub vx_rate_max: f64,
    pub vy_rate_max: f64,
    /// The yaw rate is implausible when it differs by more than this [rad/s] (plus 30 % of
    /// itself) from both the rear wheels' speed difference and Ay/Vx while those two agree
    /// within it, for 0.15 s, above 5 m/s.
    pub yaw_cross_tolerance: f64,
    /// A signal implausible for longer than this is a latched fault: the safe mode, status 4 [s].
    pub fault_time: f64,
    /// A latched fault ends once every signal has been plausible this long [s].
    pub recovery_time: f64,
}

impl Default for Plausibility {
    fn default() -> Self {
        Plausibility {
            yaw_rate_max: 3.0,
            accel_max: 30.0,
            wheel_speed_max: 120.0,
            handwheel_max: 15.0,
            vx_min: -20.0,
            vx_max: 120.0,
            vy_max: 40.0,
            torque_driver_max: 10_000.0,
            yaw_accel_max: 40.0,
            jerk_max: 3000.0,
            wheel_accel_max: 3000.0,
            handwheel_rate_max: 40.0,
            vx_rate_max: 40.0,
            vy_rate_max: 80.0,
            yaw_cross_tolerance: 0.15,
            fault_time: 0.2,
            recovery_time: 0.2,
        }
    }
}

impl Plausibility {
    pub fn fields(&self) -> [Field; 17] {
        [
            Field::new("plausibility.yaw_rate_max", self.yaw_rate_max, 0.1, 100.0, "rad/s"),
            Field::new("plausibility.accel_max", self.accel_max, 1.0, 1000.0, "m/s²"),
            Field::new("plausibility.wheel_speed_max", self.wheel_speed_max, 1.0, 1000.0, "m/s"),
            Field::new("plausibility.handwheel_max", self.handwheel_max, 0.1, 100.0, "rad"),
            Field::new("plausibility.vx_min", self.vx_min, -1000.0, 0.0, "m/s"),
            Field::new("plausibility.vx_max", self.vx_max, 1.0, 1000.0, "m/s"),
            Field::new("plausibility.vy_max", self.vy_max, 0.1, 1000.0, "m/s"),
            Field::new("plausibility.torque_driver_max", self.torque_driver_max, 1.0, 1e6, "N·m"),
            Field::new("plausibility.yaw_accel_max", self.yaw_accel_max, 0.1, 1e5, "rad/s²"),
            Field::new("plausibility.jerk_max", self.jerk_max, 1.0, 1e6, "m/s³"),
            Field::new("plausibility.wheel_accel_max", self.wheel_accel_max, 1.0, 1e6, "rad/s²"),
            Field::new("plausibility.handwheel_rate_max", self.handwheel_rate_max, 0.1, 1e4, "rad/s"),
            Field::new("plausibility.vx_rate_max", self.vx_rate_max, 0.1, 1e4, "m/s²"),
            Field::new("plausibility.vy_rate_max", self.vy_rate_max, 0.1, 1e4, "m/s²"),
            Field::new("plausibility.yaw_cross_tolerance", self.yaw_cross_tolerance, 0.01, 100.0, "rad/s"),
            Field::new("plausibility.fault_time", self.fault_time, 0.0, 10.0, "s"),
            Field::new("plausibility.recovery_time", self.recovery_time, 0.0, 10.0, "s"),
        ]
    }
}
