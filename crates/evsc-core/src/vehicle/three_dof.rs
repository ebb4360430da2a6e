//! 3-DoF double-track body model (paper eq. (11)) driven by the four slip ratios: the upper NMPC's
//! prediction model.
//!
//! State `x = [Vx, Vy, γ]`:
//!
//! * `x[0]` Vx — longitudinal speed of the CG in the body frame [m/s];
//! * `x[1]` Vy — lateral speed of the CG in the body frame [m/s];
//! * `x[2]` γ  — yaw rate [rad/s].
//!
//! Input `u = [κ1, κ2, κ3, κ4]`, the wheels' slip ratios [-]. Context ([`Context`]): road-wheel
//! angle δf, friction μ and the four vertical loads (held over the horizon, e.g. from the measured
//! Ax via [`crate::vehicle::loads::wheel_loads`]).
//!
//! Each wheel's forces are the combined-slip LuGre forces with `vrx = κ Vx_i`, `vry = −Vx_i α_i`,
//! `Re ω = Vx_i (1 + κ)`, where `Vx_i` is the wheel-centre speed (13) and α_i the slip angle
//! ([`slip_angle`]). The body equations are
//!
//! ```text
//! Vx' =  γ Vy + ((Fx1 + Fx2) cos δf − (Fy1 + Fy2) sin δf + Fx3 + Fx4) / m
//! Vy' = −γ Vx + ((Fy1 + Fy2) cos δf + (Fx1 + Fx2) sin δf + Fy3 + Fy4) / m
//! γ'  = ( Lf (Fx1 + Fx2) sin δf + Lf (Fy1 + Fy2) cos δf − Lr (Fy3 + Fy4)
//!       + (d/2)(Fx2 − Fx1) cos δf + (d/2)(Fx4 − Fx3) + (d/2)(Fy1 − Fy2) sin δf ) / Iz
//! ```
//!
//! i.e. `f = [γVy, −γVx, 0] + diag(1/m, 1/m, 1/Iz) · M(δf) · [Fx1, Fy1, …, Fx4, Fy4]`.
//! As in the paper, aerodynamic drag and rolling resistance are not in this model.

use crate::math::Real;
use crate::math::X4;
use crate::params::{Tire, Vehicle};
use crate::tire::{lugre_of, lugre_partials_slip2_x4, lugre_partials_x4, ForcePartials, Forces};
use crate::vehicle::kinematics::{slip_angle_lanes, slip_angle_of, wheel_positions, wheel_speed_coeffs};
use nalgebra::{Matrix3, Matrix3x4, Vector3, Vector4};

/// What the 3-DoF model holds fixed over a prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Context {
    /// Road-wheel steering angle δf [rad].
    pub delta: f64,
    /// Friction coefficient μ [-].
    pub mu: f64,
    /// Vertical loads Fz of the four wheels [N].
    pub fz: [f64; 4],
}

/// `f(x, u)` with its Jacobians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearization {
    pub f: Vector3<f64>,
    /// ∂f/∂x (3×3).
    pub fx: Matrix3<f64>,
    /// ∂f/∂u (3×4).
    pub fu: Matrix3x4<f64>,
    /// The wheel forces at (x, u), wheel frame.
    pub forces: [Forces; 4],
}

/// How wheel i's (Fx, Fy) enter (Vx', Vy', γ') before division by m, m, Iz: rows of M(δf).
fn force_map(v: &Vehicle, delta: f64) -> [[[f64; 2]; 3]; 4] {
    let (s, c) = libm::sincos(delta);
    let pos = wheel_positions(v);
    let mut m = [[[0.0; 2]; 3]; 4];
    for (i, &(xi, yi)) in pos.iter().enumerate() {
        let (si, ci) = if i < 2 { (s, c) } else { (0.0, 1.0) };
        // Body-frame force components of (Fx, Fy) rotated by the steer angle.
        m[i][0] = [ci, -si];
        m[i][1] = [si, ci];
        // Yaw moment x_i F_y,body − y_i F_x,body.
        m[i][2] = [xi * si - yi * ci, xi * ci + yi * si];
    }
    m
}

/// Per-wheel slip velocities and their partials with respect to (Vx, Vy, γ, κ_i).
struct WheelSlip {
    vrx: f64,
    vry: f64,
    re_omega: f64,
    d_vrx: [f64; 4],
    d_vry: [f64; 4],
    d_re_omega: [f64; 4],
}

/// Wheel `pos`'s slip velocities from its slip angle `(α, ∂α/∂vxb, ∂α/∂vyb)`
/// ([`crate::vehicle::kinematics::slip_angle`]).
fn wheel_slip(
    pos: (f64, f64),
    coeff: f64,
    angle: (f64, f64, f64),
    x: &Vector3<f64>,
    kappa: f64,
) -> WheelSlip {
    let (xi, yi) = pos;
    let (vx, g) = (x[0], x[2]);
    let vxw = vx + coeff * g;
    let (alpha, da_dvxb, da_dvyb) = angle;
    let d_vxw = [1.0, 0.0, coeff, 0.0];
    let d_alpha = [da_dvxb, da_dvyb, da_dvyb * xi - da_dvxb * yi, 0.0];
    let mut s = WheelSlip {
        vrx: kappa * vxw,
        vry: -vxw * alpha,
        re_omega: vxw * (1.0 + kappa),
        d_vrx: [0.0; 4],
        d_vry: [0.0; 4],
        d_re_omega: [0.0; 4],
    };
    for k in 0..3 {
        s.d_vrx[k] = kappa * d_vxw[k];
        s.d_vry[k] = -d_vxw[k] * alpha - vxw * d_alpha[k];
        s.d_re_omega[k] = (1.0 + kappa) * d_vxw[k];
    }
    s.d_vrx[3] = vxw;
    s.d_re_omega[3] = vxw;
    s
}

/// The model prepared for one context: what does not change over a prediction (wheel geometry,
/// the steer-dependent force map and wheel-speed coefficients) is computed once.
#[derive(Clone, Copy, Debug)]
pub struct Model<'a> {
    t: &'a Tire,
    ctx: Context,
    pos: [(f64, f64); 4],
    coeffs: [f64; 4],
    /// Rows of M(δf) divided by m, m, Iz.
    map: [[[f64; 2]; 3]; 4],
}

impl<'a> Model<'a> {
    pub fn new(v: &'a Vehicle, t: &'a Tire, ctx: &Context) -> Self {
        let inv = [1.0 / v.mass, 1.0 / v.mass, 1.0 / v.yaw_inertia];
        let mut map = force_map(v, ctx.delta);
        for wheel in map.iter_mut() {
            for (r, row) in wheel.iter_mut().enumerate() {
                row[0] *= inv[r];
                row[1] *= inv[r];
            }
        }
        Model { t, ctx: *ctx, pos: wheel_positions(v), coeffs: wheel_speed_coeffs(v, ctx.delta), map }
    }

    fn steer(&self, i: usize) -> f64 {
        if i < 2 {
            self.ctx.delta
        } else {
            0.0
        }
    }

    /// Right-hand side `f(x, u)`.
    pub fn f(&self, x: &Vector3<f64>, u: &Vector4<f64>) -> Vector3<f64> {
        let mut f = Vector3::new(x[2] * x[1], -x[2] * x[0], 0.0);
        for i in 0..4 {
            let (fx, fy) = self.wheel_forces(i, [x[0], x[1], x[2]], u[i]);
            for r in 0..3 {
                f[r] += self.map[i][r][0] * fx + self.map[i][r][1] * fy;
            }
        }
        f
    }

    /// Wheel `i`'s LuGre forces (Fx, Fy) in the wheel frame, a function of (Vx, Vy, γ) and its own
    /// slip ratio only, in any [`Real`] (the exact Hessian of the IPOPT baseline differentiates it).
    pub fn wheel_forces<T: Real>(&self, i: usize, x: [T; 3], kappa: T) -> (T, T) {
        let (xi, yi) = self.pos[i];
        let [vx, vy, g] = x;
        let vxw = vx + g * self.coeffs[i];
        let alpha = slip_angle_of(vx - g * yi, vy + g * xi, self.steer(i));
        let (vrx, vry, re_omega) = (kappa * vxw, -(vxw * alpha), vxw * (kappa + 1.0));
        // The axle's lateral stiffness scales the lateral slip velocity (anisotropic LuGre).
        lugre_of(self.t, self.ctx.mu, self.ctx.fz[i], vrx, vry * self.t.lateral_scale(i), re_omega)
    }

    /// How wheel `i`'s (Fx, Fy) enter `f`: `f[r] += map[r][0] Fx + map[r][1] Fy`.
    pub fn force_map(&self, i: usize) -> [[f64; 2]; 3] {
        self.map[i]
    }

    /// `f(x, u)` with analytic ∂f/∂x and ∂f/∂u.
    pub fn linearize(&self, x: &Vector3<f64>, u: &Vector4<f64>) -> Linearization {
        self.linearize_core::<false>(x, u).0
    }

    /// [`Self::linearize`] and ∂²f/∂κ_i² (column i; each slip ratio acts on its own wheel only, so
    /// the other second input derivatives are zero), analytic.
    pub fn linearize_with_slip_curvature(
        &self,
        x: &Vector3<f64>,
        u: &Vector4<f64>,
    ) -> (Linearization, Matrix3x4<f64>) {
        self.linearize_core::<true>(x, u)
    }

    #[inline(always)]
    fn linearize_core<const SLIP2: bool>(
        &self,
        x: &Vector3<f64>,
        u: &Vector4<f64>,
    ) -> (Linearization, Matrix3x4<f64>) {
        let mut f = [x[2] * x[1], -x[2] * x[0], 0.0];
        let mut fx = [[0.0, x[2], x[1]], [-x[2], 0.0, -x[0]], [0.0; 3]];
        let mut fu = [[0.0; 4]; 3];
        let mut fuu = Matrix3x4::zeros();
        let mut forces = [Forces::default(); 4];
        // The four wheels' slip angles and tires each computed as four lanes side by side (the
        // same arithmetic as one wheel at a time): their square roots, divisions, atan and exp
        // chains overlap.
        let lane = |f: &dyn Fn(usize) -> f64| X4(core::array::from_fn(f));
        let (vxb, vyb) = (lane(&|i| x[0] - self.pos[i].1 * x[2]), lane(&|i| x[1] + self.pos[i].0 * x[2]));
        let (alpha, da_dvxb, da_dvyb) = slip_angle_lanes(vxb, vyb, lane(&|i| self.steer(i)));
        let slips: [WheelSlip; 4] = core::array::from_fn(|i| {
            let angle = (alpha.0[i], da_dvxb.0[i], da_dvyb.0[i]);
            wheel_slip(self.pos[i], self.coeffs[i], angle, x, u[i])
        });
        let ls: [f64; 4] = core::array::from_fn(|i| self.t.lateral_scale(i));
        let (fz, vrx) = (X4(self.ctx.fz), lane(&|i| slips[i].vrx));
        let (vry, re_omega) = (lane(&|i| slips[i].vry * ls[i]), lane(&|i| slips[i].re_omega));
        let tires: [(Forces, ForcePartials, [f64; 2]); 4] = if SLIP2 {
            lugre_partials_slip2_x4(self.t, self.ctx.mu, fz, vrx, vry, re_omega)
        } else {
            lugre_partials_x4(self.t, self.ctx.mu, fz, vrx, vry, re_omega).map(|(f, p)| (f, p, [0.0; 2]))
        };
        for i in 0..4 {
            let (s, ls) = (&slips[i], ls[i]);
            let (fw, mut p, c) = tires[i];
            // The scaled lateral slip velocity's chain rule.
            p.fx[1] *= ls;
            p.fy[1] *= ls;
            forces[i] = fw;
            // Chain rule: d(Fx, Fy)/d(Vx, Vy, γ, κ_i).
            let mut dfx = [0.0; 4];
            let mut dfy = [0.0; 4];
            for k in 0..4 {
                dfx[k] = p.fx[0] * s.d_vrx[k] + p.fx[1] * s.d_vry[k] + p.fx[2] * s.d_re_omega[k];
                dfy[k] = p.fy[0] * s.d_vrx[k] + p.fy[1] * s.d_vry[k] + p.fy[2] * s.d_re_omega[k];
            }
            // ∂(vrx, Re ω)/∂κ_i = Vx_i both: ∂²F/∂κ_i² = Vx_i² F'' along (1, 0, 1).
            let v2 = s.d_vrx[3] * s.d_vrx[3];
            for r in 0..3 {
                let [mx, my] = self.map[i][r];
                f[r] += mx * fw.fx + my * fw.fy;
                for k in 0..3 {
                    fx[r][k] += mx * dfx[k] + my * dfy[k];
                }
                fu[r][i] = mx * dfx[3] + my * dfy[3];
                if SLIP2 {
                    fuu[(r, i)] = v2 * (mx * c[0] + my * c[1]);
                }
            }
        }
        let lin = Linearization {
            f: Vector3::from(f),
            fx: Matrix3::new(
                fx[0][0], fx[0][1], fx[0][2], fx[1][0], fx[1][1], fx[1][2], fx[2][0], fx[2][1], fx[2][2],
            ),
            fu: Matrix3x4::new(
                fu[0][0], fu[0][1], fu[0][2], fu[0][3], fu[1][0], fu[1][1], fu[1][2], fu[1][3], fu[2][0],
                fu[2][1], fu[2][2], fu[2][3],
            ),
            forces,
        };
        (lin, fuu)
    }
}

/// Right-hand side `f(x, u)` of (11).
pub fn three_dof(v: &Vehicle, t: &Tire, ctx: &Context, x: &Vector3<f64>, u: &Vector4<f64>) -> Vector3<f64> {
    Model::new(v, t, ctx).f(x, u)
}

/// `f(x, u)` of (11) with analytic ∂f/∂x and ∂f/∂u.
pub fn linearize(v: &Vehicle, t: &Tire, ctx: &Context, x: &Vector3<f64>, u: &Vector4<f64>) -> Linearization {
    Model::new(v, t, ctx).linearize(x, u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::vehicle::loads::wheel_loads;
    use std::{vec, vec::Vec};

    fn cases(v: &Vehicle) -> impl Iterator<Item = (Context, Vector3<f64>, Vector4<f64>)> + '_ {
        let raw = [
            // (delta, mu, ax, ay, x, u)
            (0.0, 0.85, 0.0, 0.0, [16.7, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]),
            (0.04, 0.85, -1.5, 3.0, [23.0, -0.4, 0.3], [-0.02, -0.03, -0.05, -0.04]),
            (-0.06, 0.35, 1.5, -2.0, [8.3, 0.3, -0.35], [0.05, 0.08, 0.12, 0.1]),
            // Large slip: locked rear, spinning front, big sideslip.
            (0.12, 0.85, -6.0, 5.0, [20.0, -3.0, 0.8], [-0.3, -0.15, -0.95, -1.0]),
            (-0.2, 0.35, 2.0, -3.0, [12.0, 2.0, -0.7], [0.6, 0.4, 0.25, 0.9]),
            (0.3, 0.85, 0.0, 0.0, [1.0, 0.1, 0.2], [0.2, -0.2, 0.0, 0.1]), // near standstill
        ];
        raw.into_iter().map(move |(delta, mu, ax, ay, x, u)| {
            let ctx = Context { delta, mu, fz: wheel_loads(v, ax, ay) };
            (ctx, Vector3::from(x), Vector4::from(u))
        })
    }

    /// Entrywise error relative to the largest entry of the same row of the analytic Jacobian.
    fn check_rows(name: &str, analytic: &[Vec<f64>], numeric: &[Vec<f64>]) {
        for (r, (a, n)) in analytic.iter().zip(numeric).enumerate() {
            let scale = a.iter().fold(1e-9_f64, |m, v| m.max(v.abs()));
            for (k, (ak, nk)) in a.iter().zip(n).enumerate() {
                let err = (ak - nk).abs() / scale;
                assert!(err < 1e-6, "{name} row {r} col {k}: analytic {ak} vs numeric {nk} (rel {err:e})");
            }
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        for (ctx, x, u) in cases(v) {
            let lin = linearize(v, t, &ctx, &x, &u);
            assert!((lin.f - three_dof(v, t, &ctx, &x, &u)).norm() <= 1e-12 * (1.0 + lin.f.norm()));
            let mut nfx = vec![vec![0.0; 3]; 3];
            let mut nfu = vec![vec![0.0; 4]; 3];
            for k in 0..3 {
                let h = 1e-6 * (1.0 + x[k].abs());
                let (mut xp, mut xm) = (x, x);
                xp[k] += h;
                xm[k] -= h;
                let d = (three_dof(v, t, &ctx, &xp, &u) - three_dof(v, t, &ctx, &xm, &u)) / (2.0 * h);
                for r in 0..3 {
                    nfx[r][k] = d[r];
                }
            }
            for k in 0..4 {
                let h = 1e-7;
                let (mut up, mut um) = (u, u);
                up[k] += h;
                um[k] -= h;
                let d = (three_dof(v, t, &ctx, &x, &up) - three_dof(v, t, &ctx, &x, &um)) / (2.0 * h);
                for r in 0..3 {
                    nfu[r][k] = d[r];
                }
            }
            let afx: Vec<Vec<f64>> = (0..3).map(|r| (0..3).map(|k| lin.fx[(r, k)]).collect()).collect();
            let afu: Vec<Vec<f64>> = (0..3).map(|r| (0..4).map(|k| lin.fu[(r, k)]).collect()).collect();
            check_rows("df/dx", &afx, &nfx);
            check_rows("df/du", &afu, &nfu);
        }
    }

    #[test]
    fn slip_curvature_matches_central_differences_of_the_input_jacobian() {
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        for (ctx, x, u) in cases(v) {
            let m = Model::new(v, t, &ctx);
            let (lin, fuu) = m.linearize_with_slip_curvature(&x, &u);
            assert_eq!(lin, m.linearize(&x, &u));
            for i in 0..4 {
                let h = 1e-6;
                let (mut up, mut um) = (u, u);
                up[i] += h;
                um[i] -= h;
                let d = (m.linearize(&x, &up).fu.column(i) - m.linearize(&x, &um).fu.column(i)) / (2.0 * h);
                let scale = d.amax().max(fuu.column(i).amax()).max(1e-3);
                assert!(
                    (d - fuu.column(i)).amax() < 1e-5 * scale,
                    "wheel {i} at x {x:?}, u {u:?}: analytic {} vs numeric {d}",
                    fuu.column(i)
                );
            }
        }
    }

    #[test]
    fn straight_free_rolling_is_an_equilibrium_and_symmetric_slip_drives_straight() {
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        let ctx = Context { delta: 0.0, mu: 0.85, fz: wheel_loads(v, 0.0, 0.0) };
        let x = Vector3::new(20.0, 0.0, 0.0);
        let f0 = three_dof(v, t, &ctx, &x, &Vector4::zeros());
        assert!(f0.norm() < 1e-12);
        let f1 = three_dof(v, t, &ctx, &x, &Vector4::repeat(0.05));
        assert!(f1[0] > 0.0 && f1[1].abs() < 1e-12 && f1[2].abs() < 1e-12);
        // Braking the left wheels more yaws the car to the left (positive γ').
        let f2 = three_dof(v, t, &ctx, &x, &Vector4::new(-0.1, 0.0, -0.1, 0.0));
        assert!(f2[2] > 0.0, "{f2}");
    }

    #[test]
    fn longitudinal_acceleration_equals_total_force_over_mass() {
        // Newton's second law along x when the car goes straight.
        let p = Params::default();
        let (v, t) = (&p.vehicle, &p.tire);
        let ctx = Context { delta: 0.0, mu: 0.85, fz: wheel_loads(v, 0.0, 0.0) };
        let x = Vector3::new(20.0, 0.0, 0.0);
        let u = Vector4::new(0.02, 0.03, 0.04, 0.05);
        let lin = linearize(v, t, &ctx, &x, &u);
        let total: f64 = lin.forces.iter().map(|f| f.fx).sum();
        assert!((lin.f[0] - total / v.mass).abs() < 1e-12);
    }
}
