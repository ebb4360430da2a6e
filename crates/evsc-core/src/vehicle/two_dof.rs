//! 2-DoF lateral/yaw model (paper eq. (1)) with the modified tire (5): the model behind the
//! stability space.
//!
//! State `(Vy, γ)`; the operating context ([`Operating`]) holds what the model takes as given:
//! longitudinal speed, longitudinal acceleration, road-wheel steering angle and friction.
//!
//! ```text
//! Vy' = −γ Vx + ((Fy1 + Fy2) cos δf + Fy3 + Fy4) / m
//! γ'  = (Lf (Fy1 + Fy2) cos δf − Lr (Fy3 + Fy4) + (d/2)(Fy1 − Fy2) sin δf) / Iz
//! ```
//!
//! Each `Fyi` is the modified lateral force (5) with `Fx = m Ax / 4`, the vertical load from
//! longitudinal load transfer, the wheel speed `Vx ∓ γ d/2` (paper appendix) and the slip angle of
//! [`slip_angle`](crate::vehicle::kinematics::slip_angle).

use crate::math::X4;
use crate::params::{Tire, Vehicle};
use crate::tire::modified_lateral_partials_x4;
use crate::vehicle::kinematics::{slip_angle_lanes, wheel_positions};
use crate::vehicle::loads::wheel_loads;
use nalgebra::{Matrix2, Vector2};

/// What the 2-DoF model holds fixed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Operating {
    /// Longitudinal speed Vx [m/s].
    pub vx: f64,
    /// Longitudinal acceleration Ax [m/s²] (sets Fx = m Ax / 4 and the load transfer).
    pub ax: f64,
    /// Road-wheel steering angle δf [rad].
    pub delta: f64,
    /// Friction coefficient μ [-].
    pub mu: f64,
}

/// Derivative `(Vy', γ')` and its Jacobians `Ao = ∂f/∂(Vy, γ)`, `Bo = ∂f/∂δf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearization {
    pub f: Vector2<f64>,
    pub a: Matrix2<f64>,
    pub b: Vector2<f64>,
}

/// Lateral forces of the four tires and their partials with respect to (Vy, γ, δf), and each
/// tire's local slope ∂Fy/∂vry.
fn lateral_forces(v: &Vehicle, t: &Tire, op: &Operating, vy: f64, gamma: f64) -> ([[f64; 4]; 4], [f64; 4]) {
    let fz = wheel_loads(v, op.ax, 0.0);
    let fx = v.mass * op.ax / 4.0;
    let pos = wheel_positions(v);
    let mut out = [[0.0; 4]; 4];
    let mut slope = [0.0; 4];
    // The four wheels' slip angles and tires as four lanes side by side (the same arithmetic as
    // one wheel at a time): their chains of roots, divisions, atan and exp overlap.
    let lane = |f: &dyn Fn(usize) -> f64| X4(core::array::from_fn(f));
    let vxws = lane(&|i| op.vx - pos[i].1 * gamma);
    let vybs = lane(&|i| vy + pos[i].0 * gamma);
    let (alphas, da_dvxs, da_dvys) =
        slip_angle_lanes(vxws, vybs, lane(&|i| if i < 2 { op.delta } else { 0.0 }));
    let ls: [f64; 4] = core::array::from_fn(|i| t.lateral_scale(i));
    let vrys = lane(&|i| -vxws.0[i] * alphas.0[i] * ls[i]);
    let tires = modified_lateral_partials_x4(t, op.mu, fz, [fx; 4], vrys, vxws);
    for i in 0..4 {
        let (xi, yi) = pos[i];
        let (vxw, alpha, da_dvx, da_dvy) = (vxws.0[i], alphas.0[i], da_dvxs.0[i], da_dvys.0[i]);
        let ls = ls[i];
        let (fy, dfy_dvry, dfy_dvxw) = tires[i];
        let dfy_dvry = dfy_dvry * ls;
        // Partials of (vxw, alpha) with respect to (Vy, γ, δf).
        let dvxw = [0.0, -yi, 0.0];
        let dalpha = [da_dvy, da_dvy * xi - da_dvx * yi, if i < 2 { -1.0 } else { 0.0 }];
        out[i][0] = fy;
        slope[i] = dfy_dvry;
        for k in 0..3 {
            let dvry = -dvxw[k] * alpha - vxw * dalpha[k];
            out[i][k + 1] = dfy_dvry * dvry + dfy_dvxw * dvxw[k];
        }
    }
    (out, slope)
}

/// The model's right-hand side `(Vy', γ')`.
pub fn two_dof(v: &Vehicle, t: &Tire, op: &Operating, vy: f64, gamma: f64) -> Vector2<f64> {
    linearize(v, t, op, vy, gamma).f
}

/// The model's right-hand side with its analytic Jacobians.
pub fn linearize(v: &Vehicle, t: &Tire, op: &Operating, vy: f64, gamma: f64) -> Linearization {
    linearize_with_slopes(v, t, op, vy, gamma).0
}

/// [`linearize`], plus each tire's local slope ∂Fy/∂vry [N·s/m] (the cornering stiffness per unit
/// slip velocity; ∂Fy/∂α = −Vx_i ∂Fy/∂vry), attenuation by Ax included.
pub fn linearize_with_slopes(
    v: &Vehicle,
    t: &Tire,
    op: &Operating,
    vy: f64,
    gamma: f64,
) -> (Linearization, [f64; 4]) {
    let (w, slopes) = lateral_forces(v, t, op, vy, gamma);
    let (s, c) = libm::sincos(op.delta);
    let h = 0.5 * v.track;
    // Column k of each sum: k = 0 the value, k = 1..3 its partials by (Vy, γ, δf).
    let sum = |k: usize, i: usize, j: usize| w[i][k] + w[j][k];
    let mut f = [0.0; 2];
    let mut jac = [[0.0; 3]; 2];
    for k in 0..4 {
        let ff = sum(k, 0, 1);
        let fr = sum(k, 2, 3);
        let dfl = w[0][k] - w[1][k];
        let vyd = (ff * c + fr) / v.mass;
        let gd = (v.lf * ff * c - v.lr * fr + h * dfl * s) / v.yaw_inertia;
        if k == 0 {
            f = [vyd, gd];
        } else {
            jac[0][k - 1] = vyd;
            jac[1][k - 1] = gd;
        }
    }
    // Terms from δf appearing explicitly through cos δf and sin δf.
    let ff = sum(0, 0, 1);
    let dfl = w[0][0] - w[1][0];
    jac[0][2] += -ff * s / v.mass;
    jac[1][2] += (-v.lf * ff * s + h * dfl * c) / v.yaw_inertia;
    // Kinematic term −γ Vx.
    f[0] -= gamma * op.vx;
    jac[0][1] -= op.vx;
    let lin = Linearization {
        f: Vector2::new(f[0], f[1]),
        a: Matrix2::new(jac[0][0], jac[0][1], jac[1][0], jac[1][1]),
        b: Vector2::new(jac[0][2], jac[1][2]),
    };
    (lin, slopes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    fn ops() -> impl Iterator<Item = (Operating, f64, f64)> {
        let cases = [
            // (vx, ax, delta, mu, vy, gamma)
            (16.7, 0.0, 0.0, 0.85, 0.0, 0.0),
            (16.7, -3.0, 0.03, 0.85, -0.3, 0.25),
            (23.0, 1.5, -0.05, 0.35, 1.2, -0.4),
            (8.3, 4.0, 0.2, 0.85, -1.5, 0.9),    // large slip
            (23.0, -6.0, 0.08, 0.85, -2.5, 0.6), // far into saturation, braking
            (3.0, 0.0, 0.3, 0.35, 0.5, 0.5),
        ];
        cases.into_iter().map(|(vx, ax, delta, mu, vy, g)| (Operating { vx, ax, delta, mu }, vy, g))
    }

    #[test]
    fn jacobians_match_central_differences() {
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        for (op, vy, g) in ops() {
            let lin = linearize(v, t, &op, vy, g);
            let h = 1e-6;
            let num = |dvy: f64, dg: f64, dd: f64| {
                let o = Operating { delta: op.delta + dd, ..op };
                two_dof(v, t, &o, vy + dvy, g + dg)
            };
            let cols = [
                (num(h, 0.0, 0.0) - num(-h, 0.0, 0.0)) / (2.0 * h),
                (num(0.0, h, 0.0) - num(0.0, -h, 0.0)) / (2.0 * h),
                (num(0.0, 0.0, h) - num(0.0, 0.0, -h)) / (2.0 * h),
            ];
            let analytic = [lin.a.column(0).into_owned(), lin.a.column(1).into_owned(), lin.b];
            for row in 0..2 {
                let scale = (0..3).map(|k| analytic[k][row].abs()).fold(1e-9, f64::max);
                for k in 0..3 {
                    let err = (analytic[k][row] - cols[k][row]).abs() / scale;
                    assert!(
                        err < 1e-6,
                        "row {row} col {k} at {op:?}: {} vs {}",
                        analytic[k][row],
                        cols[k][row]
                    );
                }
            }
        }
    }

    #[test]
    fn small_slip_limit_is_the_linear_bicycle_model() {
        // At zero lateral state and Ax = 0, Ao must equal the classic linear bicycle matrix with
        // axle cornering stiffnesses 2 Fz σ0/σ2 (σ1 = 0 in the defaults is not assumed).
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        let vx = 20.0;
        let op = Operating { vx, ax: 0.0, delta: 0.0, mu: 0.85 };
        let lin = linearize(v, t, &op, 0.0, 0.0);
        let fz = wheel_loads(v, 0.0, 0.0);
        let c1 = t.sigma0 / t.sigma2 + t.sigma1 * vx;
        let cf = 2.0 * fz[0] * c1;
        let cr = 2.0 * fz[2] * c1;
        let (m, iz, a, b) = (v.mass, v.yaw_inertia, v.lf, v.lr);
        let expect = Matrix2::new(
            -(cf + cr) / (m * vx),
            -vx - (a * cf - b * cr) / (m * vx),
            -(a * cf - b * cr) / (iz * vx),
            -(a * a * cf + b * b * cr) / (iz * vx),
        );
        let eb = Vector2::new(cf / m, a * cf / iz);
        // Track width makes the wheel speeds differ with γ; at γ = 0 only the regularizations remain.
        assert!((lin.a - expect).norm() / expect.norm() < 1e-3, "{} vs {}", lin.a, expect);
        assert!((lin.b - eb).norm() / eb.norm() < 1e-3);
    }
}
