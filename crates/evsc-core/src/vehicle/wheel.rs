//! Wheel spin (paper eq. (12)) and the measured slip ratio.

use crate::params::Vehicle;

/// Below this wheel-centre speed [m/s] the slip ratio's denominator is held at it, so that a
/// spinning wheel at standstill gives a large but finite slip ratio.
pub const SLIP_RATIO_VX_MIN: f64 = 0.5;

/// Wheel spin acceleration ω' = (T − Fx Re) / Iw [rad/s²] for total wheel torque `torque` [N·m]
/// (driver demand plus additional torque) and longitudinal tire force `fx` [N].
pub fn spin_acceleration(v: &Vehicle, fx: f64, torque: f64) -> f64 {
    (torque - fx * v.wheel_radius) / v.wheel_inertia
}

/// Slip ratio κ = (Re ω − Vx_i) / Vx_i with the denominator regularized (see [`SLIP_RATIO_VX_MIN`]).
pub fn slip_ratio(re_omega: f64, vx_wheel: f64) -> f64 {
    let den = vx_wheel.abs().max(SLIP_RATIO_VX_MIN);
    (re_omega - vx_wheel) / den
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slip_ratio_limits() {
        assert_eq!(slip_ratio(20.0, 20.0), 0.0);
        assert_eq!(slip_ratio(0.0, 20.0), -1.0); // locked wheel
        assert!((slip_ratio(22.0, 20.0) - 0.1).abs() < 1e-12);
        assert!(slip_ratio(1.0, 0.0).is_finite());
    }

    #[test]
    fn spin_balance() {
        let v = Vehicle::default();
        // Torque that exactly balances the tire force leaves the wheel speed unchanged.
        assert_eq!(spin_acceleration(&v, 1000.0, 1000.0 * v.wheel_radius), 0.0);
        assert!(spin_acceleration(&v, 0.0, 100.0) > 0.0);
    }
}
