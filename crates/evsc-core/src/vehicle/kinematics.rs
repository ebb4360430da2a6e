//! Wheel kinematics: where the wheels are, how fast their centres move, and their slip angles.

use crate::math::{smooth_abs_of, Real};
use crate::params::Vehicle;

/// Regularization of the longitudinal speed in the slip-angle's arctangent [m/s]: keeps α finite
/// and smooth at standstill; at 20 m/s it changes α by about 1e-5 relative.
pub const SLIP_ANGLE_VX_EPS: f64 = 0.1;

/// Wheel positions (x forward, y left) relative to the CG [m], in wheel index order.
pub fn wheel_positions(v: &Vehicle) -> [(f64, f64); 4] {
    let h = 0.5 * v.track;
    [(v.lf, h), (v.lf, -h), (-v.lr, h), (-v.lr, -h)]
}

/// Coefficients `c_i` of the wheel-centre longitudinal speeds (13), `Vx_i = Vx + c_i γ`:
///
/// ```text
/// Vx1 = Vx − γ ((d/2) cos δf + Lf sin δf)      Vx2 = Vx + γ ((d/2) cos δf − Lf sin δf)
/// Vx3 = Vx − γ d/2                             Vx4 = Vx + γ d/2
/// ```
///
/// This is the paper's form (it neglects the Vy sin δf terms of the exact projection).
pub fn wheel_speed_coeffs(v: &Vehicle, delta: f64) -> [f64; 4] {
    let (s, c) = libm::sincos(delta);
    let h = 0.5 * v.track;
    [-(h * c + v.lf * s), h * c - v.lf * s, -h, h]
}

/// Slip angle (ISO 8855 sign: positive when the wheel-centre velocity points left of the wheel
/// heading, giving a negative lateral force) of a wheel whose centre moves with body-frame velocity
/// `(vxb, vyb)` and whose steer angle is `steer`:
///
/// `α = atan(vyb / |vxb|_ε) − steer`.
///
/// Returns α and ∂α/∂vxb, ∂α/∂vyb.
#[inline]
pub fn slip_angle(vxb: f64, vyb: f64, steer: f64) -> (f64, f64, f64) {
    slip_angle_lanes(vxb, vyb, steer)
}

/// [`slip_angle`] in f64 or in lanes ([`crate::math::X4`]: four wheels at once, bit for bit).
#[inline(always)]
pub fn slip_angle_lanes<T: Real>(vxb: T, vyb: T, steer: T) -> (T, T, T) {
    let one = T::cst(1.0);
    let r = smooth_abs_of(vxb, SLIP_ANGLE_VX_EPS);
    let inv_r = one / r;
    let inv_den = one / (r * r + vyb * vyb);
    let alpha = (vyb * inv_r).atan() - steer;
    let da_dvyb = r * inv_den;
    // d|vxb|_ε/dvxb = vxb / r.
    let da_dvxb = (-vyb) * inv_den * vxb * inv_r;
    (alpha, da_dvxb, da_dvyb)
}

/// The slip angle alone, in any [`Real`] (the same expression as [`slip_angle`]).
#[inline]
pub fn slip_angle_of<T: Real>(vxb: T, vyb: T, steer: f64) -> T {
    let inv_r = T::cst(1.0) / smooth_abs_of(vxb, SLIP_ANGLE_VX_EPS);
    (vyb * inv_r).atan() - steer
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_running_has_no_slip_angle_and_turning_gives_the_bicycle_angles() {
        let v = Vehicle::default();
        assert_eq!(slip_angle(20.0, 0.0, 0.0).0, 0.0);
        // Wheel centre drifting left with no steer: positive slip angle (force to the right).
        assert!(slip_angle(20.0, 0.5, 0.0).0 > 0.0);
        let _ = v;
        let (a, _, _) = slip_angle(20.0, 0.0, 0.05);
        assert!((a + 0.05).abs() < 1e-15);
        assert!(slip_angle(0.0, 0.0, 0.0).0.is_finite());
    }

    #[test]
    fn slip_angles_in_lanes_are_the_scalar_ones_bit_for_bit() {
        use crate::math::X4;
        let vxb = X4([20.0, 0.0, -3.0, 0.05]);
        let vyb = X4([0.5, -0.0, 1.2, -0.3]);
        let steer = X4([0.04, 0.04, 0.0, 0.0]);
        let (a, dx, dy) = slip_angle_lanes(vxb, vyb, steer);
        for k in 0..4 {
            let one = slip_angle(vxb.0[k], vyb.0[k], steer.0[k]);
            let lane = (a.0[k], dx.0[k], dy.0[k]);
            assert_eq!([lane.0, lane.1, lane.2].map(f64::to_bits), [one.0, one.1, one.2].map(f64::to_bits));
        }
    }

    #[test]
    fn wheel_speed_coeffs_match_the_paper_closed_form() {
        // Paper: Vx1,2 = Vx ∓ γ sqrt(Lf² + d²/4) cos(atan(2 Lf / d) ∓ ... ) expanded; check numerically
        // against the rotated-arm form (d/2) cos δ ± Lf sin δ.
        let v = Vehicle::default();
        let d = 0.07;
        let c = wheel_speed_coeffs(&v, d);
        let r = libm::hypot(v.lf, v.track / 2.0);
        let phi = libm::atan(2.0 * v.lf / v.track);
        assert!((c[0] + r * libm::cos(phi - d)).abs() < 1e-12);
        assert!((c[1] - r * libm::cos(phi + d)).abs() < 1e-12);
        assert_eq!(c[2], -v.track / 2.0);
        assert_eq!(c[3], v.track / 2.0);
    }
}
