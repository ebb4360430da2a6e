//! Upper layer: the NMPC that chooses four desired slip ratios (paper Section III-B1, IV-A).
//!
//! The optimal-control problem (11), (14), (24), (25), Euler-discretized at Ts over N steps:
//!
//! ```text
//! x(i+1) = x(i) + Ts f(x(i), u(i))                 x = [Vx, Vy, γ], u = [κ1 … κ4], i = 0 … N−1
//! J = Σ_{i=1..N} Γγ (γ(i) − γref)² + Γy ((Vy(i) − Vy,ref)² + ζ̃(Vy(i)))
//!   + Σ_{i=0..N−1} Γu ‖u(i) − u_d‖² + Γdu ‖u(i) − u(i−1)‖²   u(−1) = the input applied last,
//!                                                             u_d = the driver's slip ratios
//! u_low ≤ u(i) ≤ u_up
//! ζ̃(Vy) = ν̃ / (1 + exp(τ̃ (1 + Vy/V̄y))) + ν̃ / (1 + exp(τ̃ (1 − Vy/V̄y)))   (the soft |Vy| ≤ V̄y)
//! ```
//!
//! f is the 3-DoF model (11) with the vertical loads from the measured Ax held over the horizon.
//! [`Ocp`] is one instance as plain data (JSON-serializable); [`evaluate`] gives its cost and,
//! by the adjoint recursion, its gradient — the reference every solver is measured against.

pub mod newton;
pub mod pmp;

/// A solver of the upper-layer OCP, as the controllers and the benchmark use it.
pub trait UpperSolver {
    /// Short name for reports (`pmp`, `ipopt`).
    fn name(&self) -> &'static str;
    /// Forget warm starts.
    fn reset(&mut self);
    /// Solves `ocp` warm-started from the previous call; `clock` returns seconds.
    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> pmp::Status;
    /// The inputs u(0..N) of the last solve.
    fn inputs(&self) -> &[Vector4<f64>];
}

use crate::params::{Tire, Vehicle};
use crate::vehicle::loads::wheel_loads;
use crate::vehicle::three_dof::{Context, Model};
use nalgebra::{Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// Longest horizon the fixed-size workspaces hold. A build with `--cfg evsc_small_capacity` (the
/// firmware's option, `docs/embedded.md`) holds only the default horizon, 10.
#[cfg(not(evsc_small_capacity))]
pub const MAX_HORIZON: usize = 50;
#[cfg(evsc_small_capacity)]
pub const MAX_HORIZON: usize = 10;

/// Cost weights.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Γγ: yaw-rate tracking.
    pub gamma_r: f64,
    /// Γy: lateral speed.
    pub gamma_y: f64,
    /// Γu: slip-ratio effort.
    pub gamma_u: f64,
    /// Γdu: slip-ratio rate.
    pub gamma_du: f64,
}

/// What [`Ocp::validate`] found wrong: the field (`u_low`, `weights.gamma_u`), the element of an
/// array field, and the problem. Displays as `u_low[2] = 0.2 is above u_up[2] = 0.1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcpError {
    pub field: &'static str,
    pub index: Option<usize>,
    pub problem: OcpProblem,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OcpProblem {
    NotFinite(f64),
    /// The lower bound and the upper bound it exceeds.
    AboveUpper(f64, f64),
    NotPositive(f64),
    Negative(f64),
    Horizon(usize),
}

impl core::fmt::Display for OcpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.field)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        match self.problem {
            OcpProblem::NotFinite(x) => write!(f, " = {x} is not a finite number"),
            OcpProblem::AboveUpper(low, up) => {
                write!(f, " = {low} is above u_up[{}] = {up}", self.index.unwrap_or(0))
            }
            OcpProblem::NotPositive(x) => write!(f, " = {x} must be positive"),
            OcpProblem::Negative(x) => write!(f, " = {x} must not be negative"),
            OcpProblem::Horizon(n) => write!(f, " = {n} is outside the supported range [1, {MAX_HORIZON}]"),
        }
    }
}

/// One instance of the upper-layer OCP.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ocp {
    /// Initial state [Vx, Vy, γ].
    pub x0: [f64; 3],
    /// Road-wheel angle δf, held [rad].
    pub delta: f64,
    /// Friction μ.
    pub mu: f64,
    /// Measured Ax, sets the vertical loads [m/s²].
    pub ax: f64,
    /// References γref [rad/s] and Vy,ref [m/s], held.
    pub gamma_ref: f64,
    pub vy_ref: f64,
    pub weights: Weights,
    /// Input bounds.
    pub u_low: [f64; 4],
    pub u_up: [f64; 4],
    /// Barrier ζ̃: height ν̃ [m²/s²], steepness τ̃, bound V̄y [m/s].
    pub barrier_height: f64,
    pub barrier_steepness: f64,
    pub vy_bound: f64,
    /// Input applied in the previous control step.
    pub u_prev: [f64; 4],
    /// The slip ratios the driver's torque alone would produce: Γu penalizes the departure from
    /// them, so the controller corrects the driver rather than replacing the demand.
    #[serde(default)]
    pub u_nominal: [f64; 4],
    /// Step Ts [s] and horizon N.
    pub ts: f64,
    pub horizon: usize,
}

/// p = 1/(1 + e) and q = e p = e/(1 + e), finite for every e ≥ 0, infinite included.
fn logistic(e: f64) -> (f64, f64) {
    let p = 1.0 / (1.0 + e);
    (p, if e.is_finite() { e * p } else { 1.0 })
}

impl Ocp {
    /// The instance a controller builds from a measurement: state, steering, friction and Ax
    /// measured; the yaw-rate reference; weights Γγ, Γy (fixed or adaptive) and slip limits
    /// (front, rear); the previous input.
    #[allow(clippy::too_many_arguments)]
    pub fn from_measurement(
        m: &crate::control::Measurement,
        cfg: &crate::params::Upper,
        gamma_ref: f64,
        gamma_r: f64,
        gamma_y: f64,
        kappa_limits: [f64; 2],
        u_prev: [f64; 4],
        u_nominal: [f64; 4],
    ) -> Ocp {
        let vy_bound = m.vx.abs().max(1.0) * (cfg.beta_factor * m.mu * crate::G);
        let [f, r] = kappa_limits;
        Ocp {
            x0: [m.vx, m.vy, m.yaw_rate],
            delta: m.delta_f,
            mu: m.mu,
            ax: m.ax,
            gamma_ref,
            vy_ref: 0.0,
            weights: Weights { gamma_r, gamma_y, gamma_u: cfg.gamma_u, gamma_du: cfg.gamma_du },
            u_low: [-f, -f, -r, -r],
            u_up: [f, f, r, r],
            barrier_height: cfg.barrier_height * vy_bound * vy_bound,
            barrier_steepness: cfg.barrier_steepness,
            vy_bound,
            u_prev,
            u_nominal,
            ts: cfg.ts,
            horizon: cfg.horizon as usize,
        }
    }

    /// A representative instance (braking in a left turn at 22 m/s on μ 0.6, N = 10), for tests
    /// and examples.
    pub fn example() -> Ocp {
        Ocp {
            x0: [22.0, -0.3, 0.25],
            delta: 0.03,
            mu: 0.6,
            ax: -1.5,
            gamma_ref: 0.3,
            vy_ref: 0.0,
            weights: Weights { gamma_r: 99.0, gamma_y: 1.0, gamma_u: 50.0, gamma_du: 100.0 },
            u_low: [-0.1; 4],
            u_up: [0.1; 4],
            barrier_height: 8.0,
            barrier_steepness: 10.0,
            vy_bound: 2.2,
            u_prev: [-0.01, -0.01, -0.02, -0.02],
            u_nominal: [-0.005; 4],
            ts: 0.01,
            horizon: 10,
        }
    }

    /// Why a solver cannot take this instance (one read from a file, say), naming the field:
    /// a non-finite number, `u_low > u_up`, a non-positive step, friction or bound, a negative
    /// weight or barrier, a horizon outside 1 … [`MAX_HORIZON`]. The solvers clip to the bounds,
    /// which must therefore be ordered.
    pub fn validate(&self) -> Result<(), OcpError> {
        let w = &self.weights;
        let err = |field, index, problem| Err(OcpError { field, index, problem });
        let scalars = [
            ("delta", self.delta),
            ("mu", self.mu),
            ("ax", self.ax),
            ("gamma_ref", self.gamma_ref),
            ("vy_ref", self.vy_ref),
            ("weights.gamma_r", w.gamma_r),
            ("weights.gamma_y", w.gamma_y),
            ("weights.gamma_u", w.gamma_u),
            ("weights.gamma_du", w.gamma_du),
            ("barrier_height", self.barrier_height),
            ("barrier_steepness", self.barrier_steepness),
            ("vy_bound", self.vy_bound),
            ("ts", self.ts),
        ];
        if let Some(&(name, x)) = scalars.iter().find(|(_, x)| !x.is_finite()) {
            return err(name, None, OcpProblem::NotFinite(x));
        }
        let arrays: [(&'static str, &[f64]); 5] = [
            ("x0", &self.x0),
            ("u_low", &self.u_low),
            ("u_up", &self.u_up),
            ("u_prev", &self.u_prev),
            ("u_nominal", &self.u_nominal),
        ];
        for (name, a) in arrays {
            if let Some((i, &x)) = a.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return err(name, Some(i), OcpProblem::NotFinite(x));
            }
        }
        for i in 0..4 {
            if self.u_low[i] > self.u_up[i] {
                return err("u_low", Some(i), OcpProblem::AboveUpper(self.u_low[i], self.u_up[i]));
            }
        }
        let positive = [("mu", self.mu), ("vy_bound", self.vy_bound), ("ts", self.ts)];
        if let Some(&(name, x)) = positive.iter().find(|(_, x)| *x <= 0.0) {
            return err(name, None, OcpProblem::NotPositive(x));
        }
        let nonnegative = [
            ("weights.gamma_r", w.gamma_r),
            ("weights.gamma_y", w.gamma_y),
            ("weights.gamma_u", w.gamma_u),
            ("weights.gamma_du", w.gamma_du),
            ("barrier_height", self.barrier_height),
            ("barrier_steepness", self.barrier_steepness),
        ];
        if let Some(&(name, x)) = nonnegative.iter().find(|(_, x)| *x < 0.0) {
            return err(name, None, OcpProblem::Negative(x));
        }
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return err("horizon", None, OcpProblem::Horizon(self.horizon));
        }
        Ok(())
    }

    /// The model context held over the horizon.
    pub fn context(&self, v: &Vehicle) -> Context {
        Context { delta: self.delta, mu: self.mu, fz: wheel_loads(v, self.ax, 0.0) }
    }

    pub fn horizon(&self) -> usize {
        self.horizon.clamp(1, MAX_HORIZON)
    }

    /// Stage cost ℓ(x) on the states and its gradient.
    pub fn stage(&self, x: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let w = &self.weights;
        let ey = x[1] - self.vy_ref;
        let eg = x[2] - self.gamma_ref;
        let (z, dz) = self.barrier(x[1]);
        let cost = w.gamma_r * eg * eg + w.gamma_y * (ey * ey + z);
        (cost, Vector3::new(0.0, w.gamma_y * (2.0 * ey + dz), 2.0 * w.gamma_r * eg))
    }

    /// ζ̃(Vy) and its derivative.
    pub fn barrier(&self, vy: f64) -> (f64, f64) {
        let (z, dz, _) = self.barrier2(vy);
        (z, dz)
    }

    /// ζ̃(Vy) with its first and second derivatives.
    pub fn barrier2(&self, vy: f64) -> (f64, f64, f64) {
        self.barrier2_at(vy, self.barrier_scale())
    }

    /// e^τ̃, the barrier's factor common to its two terms: constant over an instance, so that a
    /// solve computes it once ([`Ocp::stage2_at`]).
    pub fn barrier_scale(&self) -> f64 {
        libm::exp(self.barrier_steepness)
    }

    /// [`Ocp::barrier2`] with `scale` = [`Ocp::barrier_scale`]: e^{τ̃(1 ± Vy/V̄)} = e^τ̃ e^{±τ̃ Vy/V̄},
    /// one exponential a call (two were a tenth of a Newton solve). A scale beyond the float's
    /// range (τ̃ above 709, or above 88 in an f32 build) takes the two exponentials.
    pub fn barrier2_at(&self, vy: f64, scale: f64) -> (f64, f64, f64) {
        let (h, t, b) = (self.barrier_height, self.barrier_steepness, self.vy_bound.max(1e-6));
        let k = t / b;
        let (e1, e2) = if scale.is_finite() {
            let ev = libm::exp(t * (vy / b));
            (scale * ev, scale / ev)
        } else {
            (libm::exp(t * (1.0 + vy / b)), libm::exp(t * (1.0 - vy / b)))
        };
        let ((p1, q1), (p2, q2)) = (logistic(e1), logistic(e2));
        // e p² = p q and e (1 − e) p³ = p q (p − q).
        let z = h * (p1 + p2);
        let dz = h * k * (p2 * q2 - p1 * q1);
        let d2z = -h * k * k * (p1 * q1 * (p1 - q1) + p2 * q2 * (p2 - q2));
        (z, dz, d2z)
    }

    /// ℓ(x), its gradient and its Hessian diagonal (barrier curvature floored at zero) at once,
    /// with the barrier's `scale` ([`Ocp::barrier_scale`]) computed once a solve.
    pub fn stage2_at(&self, x: &Vector3<f64>, scale: f64) -> (f64, Vector3<f64>, Vector3<f64>) {
        let w = &self.weights;
        let ey = x[1] - self.vy_ref;
        let eg = x[2] - self.gamma_ref;
        let (z, dz, d2z) = self.barrier2_at(x[1], scale);
        (
            w.gamma_r * eg * eg + w.gamma_y * (ey * ey + z),
            Vector3::new(0.0, w.gamma_y * (2.0 * ey + dz), 2.0 * w.gamma_r * eg),
            Vector3::new(0.0, w.gamma_y * (2.0 + d2z.max(0.0)), 2.0 * w.gamma_r),
        )
    }

    /// Input cost r(u, u_before).
    pub fn input_cost(&self, u: &Vector4<f64>, before: &Vector4<f64>) -> f64 {
        let w = &self.weights;
        w.gamma_u * (u - Vector4::from(self.u_nominal)).norm_squared()
            + w.gamma_du * (u - before).norm_squared()
    }

    /// ∂J/∂u(i) given the dynamics' part `through_x` (Ts F_uᵀ λ(i+1), zero for none): the input
    /// terms of stage i and the rate term of stage i+1, for the inputs `u[0..N]`.
    pub fn input_gradient(&self, u: &[Vector4<f64>], i: usize, through_x: Vector4<f64>) -> Vector4<f64> {
        let w = &self.weights;
        let before = if i == 0 { Vector4::from(self.u_prev) } else { u[i - 1] };
        let mut g = 2.0 * w.gamma_u * (u[i] - Vector4::from(self.u_nominal))
            + 2.0 * w.gamma_du * (u[i] - before)
            + through_x;
        if i + 1 < u.len() {
            g -= 2.0 * w.gamma_du * (u[i + 1] - u[i]);
        }
        g
    }

    /// The warm start of a solve: the previous solution `last` shifted by one step (its last input
    /// repeated), clipped to the current bounds; the held previous input when there is none.
    pub fn shifted_inputs(&self, last: &[Vector4<f64>], out: &mut [Vector4<f64>]) {
        for (i, o) in out.iter_mut().enumerate() {
            let mut u =
                if last.len() > 1 { last[(i + 1).min(last.len() - 1)] } else { Vector4::from(self.u_prev) };
            self.clip(&mut u);
            *o = u;
        }
    }

    /// Clips `u` to the bounds.
    pub fn clip(&self, u: &mut Vector4<f64>) {
        for j in 0..4 {
            u[j] = u[j].clamp(self.u_low[j], self.u_up[j]);
        }
    }
}

/// Cost of the input sequence `u[0..N]`, and (when `grad` is given) its gradient by the adjoint
/// recursion. `states` receives x(0..=N).
pub fn evaluate(
    ocp: &Ocp,
    v: &Vehicle,
    t: &Tire,
    u: &[Vector4<f64>],
    grad: Option<&mut [Vector4<f64>]>,
    states: &mut [Vector3<f64>],
) -> f64 {
    let n = ocp.horizon().min(u.len());
    let ctx = ocp.context(v);
    let model = Model::new(v, t, &ctx);
    let mut cost = 0.0;
    states[0] = Vector3::from(ocp.x0);
    let mut before = Vector4::from(ocp.u_prev);
    for i in 0..n {
        states[i + 1] = states[i] + ocp.ts * model.f(&states[i], &u[i]);
        cost += ocp.input_cost(&u[i], &before) + ocp.stage(&states[i + 1]).0;
        before = u[i];
    }
    if let Some(g) = grad {
        // λ(N+1) = 0; λ(i) = ∇ℓ(x(i)) + F_x(x(i), u(i))ᵀ λ(i+1); ∂J/∂u(i) = ∂r/∂u(i) + F_u(x(i), u(i))ᵀ λ(i+1).
        let mut lam = Vector3::zeros(); // λ(i+1) while handling step i
        for i in (0..n).rev() {
            lam += ocp.stage(&states[i + 1]).1;
            let lin = model.linearize(&states[i], &u[i]);
            g[i] = ocp.input_gradient(&u[..n], i, ocp.ts * lin.fu.transpose() * lam);
            lam += ocp.ts * lin.fx.transpose() * lam;
        }
    }
    cost
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::params::Params;

    pub fn instance() -> Ocp {
        Ocp::example()
    }

    #[test]
    fn adjoint_gradient_matches_central_differences() {
        let p = Params::default();
        let ocp = instance();
        let n = ocp.horizon;
        let mut u = [Vector4::zeros(); MAX_HORIZON];
        for (i, ui) in u.iter_mut().enumerate().take(n) {
            *ui = Vector4::new(-0.03, 0.02, -0.05 + 0.002 * i as f64, 0.01);
        }
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let mut g = [Vector4::zeros(); MAX_HORIZON];
        evaluate(&ocp, &p.vehicle, &p.tire, &u[..n], Some(&mut g[..n]), &mut xs);
        let h = 1e-6;
        let mut scale: f64 = 1e-12;
        for gi in &g[..n] {
            scale = scale.max(gi.amax());
        }
        for i in 0..n {
            for j in 0..4 {
                let (mut up, mut um) = (u, u);
                up[i][j] += h;
                um[i][j] -= h;
                let fd = (evaluate(&ocp, &p.vehicle, &p.tire, &up[..n], None, &mut xs)
                    - evaluate(&ocp, &p.vehicle, &p.tire, &um[..n], None, &mut xs))
                    / (2.0 * h);
                assert!((fd - g[i][j]).abs() < 1e-6 * scale, "u[{i}][{j}]: {} vs {fd}", g[i][j]);
            }
        }
    }

    #[test]
    fn validate_names_the_field_at_fault() {
        assert_eq!(Ocp::example().validate(), Ok(()));
        extern crate std;
        use std::string::{String, ToString};
        let bad = |f: &dyn Fn(&mut Ocp)| -> String {
            let mut o = Ocp::example();
            f(&mut o);
            o.validate().unwrap_err().to_string()
        };
        assert_eq!(bad(&|o| o.u_low[2] = 0.2), "u_low[2] = 0.2 is above u_up[2] = 0.1");
        assert_eq!(bad(&|o| o.x0[1] = f64::NAN), "x0[1] = NaN is not a finite number");
        assert_eq!(
            bad(&|o| o.weights.gamma_u = f64::INFINITY),
            "weights.gamma_u = inf is not a finite number"
        );
        assert_eq!(bad(&|o| o.ts = 0.0), "ts = 0 must be positive");
        assert_eq!(bad(&|o| o.weights.gamma_du = -1.0), "weights.gamma_du = -1 must not be negative");
        assert_eq!(bad(&|o| o.horizon = 0), "horizon = 0 is outside the supported range [1, 50]");
        assert_eq!(bad(&|o| o.horizon = 51), "horizon = 51 is outside the supported range [1, 50]");
    }

    #[test]
    fn the_one_exponential_barrier_is_the_two_exponential_one_and_finite_at_any_steepness() {
        // The barrier as written in (21): two exponentials, in the logistic terms directly.
        let direct = |o: &Ocp, vy: f64| {
            let (h, t, b) = (o.barrier_height, o.barrier_steepness, o.vy_bound);
            let (e1, e2) = (libm::exp(t * (1.0 + vy / b)), libm::exp(t * (1.0 - vy / b)));
            let (p1, p2) = (1.0 / (1.0 + e1), 1.0 / (1.0 + e2));
            let k = t / b;
            let dz = h * k * (e2 * p2 * p2 - e1 * p1 * p1);
            let d2z = -h * k * k * (e1 * (1.0 - e1) * p1 * p1 * p1 + e2 * (1.0 - e2) * p2 * p2 * p2);
            (h * (p1 + p2), dz, d2z)
        };
        let mut o = instance();
        for vy in [-3.0, -2.1, -0.7, 0.0, 0.4, 1.9, 2.6] {
            let (a, b) = (o.barrier2(vy), direct(&o, vy));
            for (x, y) in [(a.0, b.0), (a.1, b.1), (a.2, b.2)] {
                assert!((x - y).abs() <= 1e-12 * (1.0 + y.abs()), "vy {vy}: {a:?} vs {b:?}");
            }
        }
        // Steep (the parameter's largest, 100) and beyond a float's exponent: finite everywhere,
        // the step's height and nothing beyond the bound, nil inside it.
        for t in [100.0, 800.0] {
            o.barrier_steepness = t;
            for vy in [-50.0, -3.0 * o.vy_bound, -o.vy_bound, 0.0, 0.5 * o.vy_bound, 3.0 * o.vy_bound, 50.0] {
                let (z, dz, d2z) = o.barrier2(vy);
                assert!(z.is_finite() && dz.is_finite() && d2z.is_finite(), "τ {t}, vy {vy}");
                let outside = libm::fabs(vy) > 1.5 * o.vy_bound;
                let expected = if outside {
                    o.barrier_height
                } else if vy == 0.0 {
                    0.0
                } else {
                    z
                };
                assert!((z - expected).abs() <= 1e-9 * o.barrier_height, "τ {t}, vy {vy}: {z}");
            }
        }
    }

    #[test]
    fn barrier_is_a_soft_step_at_the_bound() {
        let o = instance();
        let (z0, _) = o.barrier(0.0);
        let (zb, _) = o.barrier(o.vy_bound);
        let (zf, _) = o.barrier(-3.0 * o.vy_bound);
        assert!(z0 < 1e-3 * o.barrier_height);
        assert!((zb - 0.5 * o.barrier_height).abs() < 1e-3 * o.barrier_height);
        assert!((zf - o.barrier_height).abs() < 1e-3 * o.barrier_height);
        let h = 1e-6;
        for vy in [-2.5, -0.5, 1.9, 2.4] {
            let fd = (o.barrier(vy + h).0 - o.barrier(vy - h).0) / (2.0 * h);
            assert!((fd - o.barrier(vy).1).abs() < 1e-6 * (1.0 + fd.abs()));
            let fd2 = (o.barrier(vy + h).1 - o.barrier(vy - h).1) / (2.0 * h);
            assert!(
                (fd2 - o.barrier2(vy).2).abs() < 1e-5 * (1.0 + fd2.abs()),
                "{fd2} vs {}",
                o.barrier2(vy).2
            );
        }
    }
}
