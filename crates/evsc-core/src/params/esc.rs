//! `[esc]`: the ESC baseline controller's yaw-rate, sideslip and slip loops, their defaults and
//! field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// The ESC baseline controller `esc` (`docs/esc.md`): yaw-rate PID with deadband, sideslip limit,
/// differential motor torque on one axle, per-wheel slip control.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Esc {
    /// Understeer gradient of the controller's reference model, Kus [rad/(m/s²)] (0: the neutral
    /// reference of the NMPC).
    pub understeer_gradient: f64,
    /// Yaw-rate deadband floor [rad/s].
    pub deadband: f64,
    /// Speed-dependent part of the deadband, as a lateral-acceleration error [m/s²]: the deadband is
    /// `deadband + deadband_ay / Vx`.
    pub deadband_ay: f64,
    /// Proportional gain, yaw acceleration per yaw-rate error [1/s] (Mz = Iz · kp · e).
    pub kp: f64,
    /// Integral gain [1/s²].
    pub ki: f64,
    /// Derivative gain on the filtered error [-].
    pub kd: f64,
    /// Leak of the integral [1/s]: it forgets an old error with this rate.
    pub leak: f64,
    /// Time constant of the error and sideslip filters feeding the derivatives [s].
    pub filter: f64,
    /// Share of the demand applied when it corrects understeer [-].
    pub understeer_gain: f64,
    /// Allowed sideslip at μ = 1 [rad]; tan β_max scales with μ.
    pub beta_max: f64,
    /// Allowed sideslip never below this [rad].
    pub beta_min: f64,
    /// Sideslip is judged at β + horizon · β' [s].
    pub beta_horizon: f64,
    /// Yaw acceleration per radian of sideslip beyond the limit [1/s²].
    pub k_beta: f64,
    /// Limit of the yaw-moment demand [N·m].
    pub mz_max: f64,
    /// Only brake the wheel on the side the moment needs (no drive torque on the other wheel).
    pub brake_only: bool,
    /// Slip-ratio threshold of anti-lock and anti-spin control, front and rear wheels [-].
    pub slip_target_front: f64,
    pub slip_target_rear: f64,
    /// Under braking, release both rear wheels as much as the one that needs most (select-low).
    pub rear_select_low: bool,
    /// Smallest slip speed the slip control acts on [m/s] (the threshold is at least this / Vx).
    pub slip_speed: f64,
    /// A wheel's slip control ends once its correction is back to zero and its slip is this far
    /// inside the threshold [-].
    pub slip_hysteresis: f64,
    /// The slip loop acts on the slip predicted this far ahead from its rate of rise [s].
    pub slip_horizon: f64,
    /// Slip-loop proportional gain, per Iw Vx / Re [1/s]: the bandwidth of the slip dynamics.
    pub slip_kp: f64,
    /// Slip-loop integral gain [N·m/s per unit slip].
    pub slip_ki: f64,
    /// Below this speed the controller is inactive [m/s].
    pub vx_min: f64,
    /// Slip control reaches full strength at this speed, fading in from `vx_min` [m/s].
    pub vx_slip: f64,
    /// Yaw control reaches full strength at this speed, fading in from `vx_min` [m/s].
    pub vx_yaw: f64,
}

impl Default for Esc {
    fn default() -> Self {
        Esc {
            understeer_gradient: 0.002,
            deadband: 0.02,
            deadband_ay: 0.5,
            kp: 8.0,
            ki: 20.0,
            kd: 0.3,
            leak: 1.0,
            filter: 0.03,
            understeer_gain: 0.5,
            beta_max: 0.14,
            beta_min: 0.04,
            beta_horizon: 0.2,
            k_beta: 30.0,
            mz_max: 3000.0,
            brake_only: false,
            slip_target_front: 0.10,
            slip_target_rear: 0.08,
            rear_select_low: true,
            slip_speed: 0.3,
            slip_hysteresis: 0.03,
            slip_kp: 60.0,
            slip_ki: 50_000.0,
            slip_horizon: 0.03,
            vx_min: 0.5,
            vx_slip: 1.5,
            vx_yaw: 5.0,
        }
    }
}

impl Esc {
    pub fn fields(&self) -> [Field; 24] {
        [
            Field::new("esc.understeer_gradient", self.understeer_gradient, 0.0, 0.02, "rad/(m/s²)"),
            Field::new("esc.deadband", self.deadband, 0.0, 0.5, "rad/s"),
            Field::new("esc.deadband_ay", self.deadband_ay, 0.0, 5.0, "m/s²"),
            Field::new("esc.kp", self.kp, 0.0, 100.0, "1/s"),
            Field::new("esc.ki", self.ki, 0.0, 1000.0, "1/s²"),
            Field::new("esc.kd", self.kd, 0.0, 10.0, "-"),
            Field::new("esc.leak", self.leak, 0.0, 100.0, "1/s"),
            Field::new("esc.filter", self.filter, 0.001, 1.0, "s"),
            Field::new("esc.understeer_gain", self.understeer_gain, 0.0, 1.0, "-"),
            Field::new("esc.beta_max", self.beta_max, 0.005, 0.5, "rad"),
            Field::new("esc.beta_min", self.beta_min, 0.005, 0.5, "rad"),
            Field::new("esc.beta_horizon", self.beta_horizon, 0.0, 2.0, "s"),
            Field::new("esc.k_beta", self.k_beta, 0.0, 1000.0, "1/s²"),
            Field::new("esc.mz_max", self.mz_max, 0.0, 50_000.0, "N·m"),
            Field::new("esc.slip_target_front", self.slip_target_front, 0.02, 0.5, "-"),
            Field::new("esc.slip_target_rear", self.slip_target_rear, 0.02, 0.5, "-"),
            Field::new("esc.slip_speed", self.slip_speed, 0.0, 5.0, "m/s"),
            Field::new("esc.slip_hysteresis", self.slip_hysteresis, 0.0, 0.2, "-"),
            Field::new("esc.slip_horizon", self.slip_horizon, 0.0, 0.5, "s"),
            Field::new("esc.slip_kp", self.slip_kp, 0.0, 1000.0, "1/s"),
            Field::new("esc.slip_ki", self.slip_ki, 0.0, 1e6, "N·m/s"),
            Field::new("esc.vx_min", self.vx_min, 0.1, 30.0, "m/s"),
            Field::new("esc.vx_slip", self.vx_slip, 0.1, 30.0, "m/s"),
            Field::new("esc.vx_yaw", self.vx_yaw, 0.1, 30.0, "m/s"),
        ]
    }
}

#[cfg(test)]
mod tests {
    use crate::params::{ParamError, Params};

    #[test]
    fn esc_values_are_checked_with_their_key() {
        let mut p = Params::default();
        p.esc.kp = 500.0;
        assert!(matches!(p.validate(), Err(ParamError::OutOfRange { key: "esc.kp", .. })));
        let mut p = Params::default();
        p.esc.slip_target_front = f64::NAN;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { key: "esc.slip_target_front", .. })));
        let mut p = Params::default();
        p.esc.vx_yaw = 0.2;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "esc.vx_yaw", .. })));
        let mut p = Params::default();
        p.esc.beta_min = 0.3;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "esc.beta_min", .. })));
    }
}
