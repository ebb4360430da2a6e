//! Lower layer: the linear MPC that turns the upper layer's desired slip ratios into four
//! additional motor torques (paper Section III-B2, IV-B, eqs. (16)–(18), (36)).
//!
//! Per wheel (the wheels are independent in this model once the vehicle speed is given), with the
//! tire force linearized about its current value (the paper holds it, Cs = 0; with the slope Cs the
//! model knows that the force answers a torque change within milliseconds, which holding it misses —
//! the held-force model reads any braking torque as a wheel about to lock and counteracts it):
//!
//! ```text
//! Iw ω' = Td + ΔT − Re (F̃x + Cs (κ − κ0)), exact over Ts       κ(k) = Re ω(k) / Ṽx − 1
//! min Σ_{k=1..n} Γκ (κ(k) − κ̃(k−1))² + ΓT (ΔT(k−1)/ΔTmax)² + Γρ ρ(k−1)²
//! s.t. |ΔT| ≤ ΔTmax,  0 ≤ ρ ≤ ρmax,  −κup − ρ(k−1) ≤ κ(k) ≤ κup + ρ(k−1)
//! ```
//!
//! Condensed over v = ΔT/ΔTmax and ρ into the dense QP `min ½ xᵀPx + qᵀx, Ax ≤ b` (36) of
//! [`DenseQp`], solved through the [`QpSolver`] trait (Clarabel in `evsc-qp`). ρmax widens to what
//! the current slip needs, so the QP is always feasible: the slack absorbs what torque cannot fix.

/// Longest lower-layer horizon.
pub const MAX_LOWER_HORIZON: usize = 10;
/// Variables of one wheel's QP: v and ρ over the horizon.
pub const MAX_VARS: usize = 2 * MAX_LOWER_HORIZON;
/// Constraints of one wheel's QP.
pub const MAX_CONS: usize = 6 * MAX_LOWER_HORIZON;

/// A dense QP `min ½ xᵀ P x + qᵀ x` subject to `A x ≤ b`, sized `nv` × `nc`, in fixed storage.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseQp {
    pub nv: usize,
    pub nc: usize,
    pub p: [[f64; MAX_VARS]; MAX_VARS],
    pub q: [f64; MAX_VARS],
    pub a: [[f64; MAX_VARS]; MAX_CONS],
    pub b: [f64; MAX_CONS],
}

impl Default for DenseQp {
    fn default() -> Self {
        DenseQp {
            nv: 0,
            nc: 0,
            p: [[0.0; MAX_VARS]; MAX_VARS],
            q: [0.0; MAX_VARS],
            a: [[0.0; MAX_VARS]; MAX_CONS],
            b: [0.0; MAX_CONS],
        }
    }
}

/// Why a QP solve failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpError {
    Infeasible,
    NotConverged,
    Setup,
}

/// A QP solver: fills the primal `x` (length nv) and the inequality multipliers `z` (length nc,
/// z ≥ 0, so that `P x + q + Aᵀ z = 0` at the optimum); returns the iteration count.
pub trait QpSolver {
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64], z: &mut [f64]) -> Result<u32, QpError>;

    /// Solves the four wheels' independent QPs; `x[w]` receives wheel w's primal. A backend may
    /// solve them as one block-diagonal problem; by default they are solved one by one.
    fn solve_wheels(
        &mut self,
        qps: &[DenseQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let mut z = [0.0; MAX_CONS];
        let mut out = [Ok(0); 4];
        for w in 0..4 {
            out[w] = self.solve(&qps[w], &mut x[w], &mut z);
        }
        out
    }
}

/// One wheel's data for the lower layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelProblem {
    /// Wheel speed ω [rad/s], wheel-centre speed Ṽx [m/s].
    pub omega: f64,
    pub vx_wheel: f64,
    /// Driver torque Td [N·m] and the tire force F̃x now [N].
    pub torque_driver: f64,
    pub fx: f64,
    /// Slope ∂Fx/∂κ of the tire force at the current slip [N per unit slip]; 0 holds the force
    /// constant over the horizon, as the paper does.
    pub stiffness: f64,
    /// Desired slip ratios κ̃ over the horizon (the upper layer's inputs).
    pub slip_ref: [f64; MAX_LOWER_HORIZON],
    /// Slip limit κup [-].
    pub slip_limit: f64,
}

/// Lower-layer settings (`[lower]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowerSettings {
    pub horizon: usize,
    pub ts: f64,
    pub wheel_radius: f64,
    pub wheel_inertia: f64,
    pub torque_max: f64,
    pub gamma_kappa: f64,
    pub gamma_t: f64,
    pub gamma_rho: f64,
    pub slack_max: f64,
}

impl LowerSettings {
    /// The settings of a parameter set: `[lower]`, the wheel from `[vehicle]`, Ts from `[upper]`.
    pub fn from_params(p: &crate::params::Params) -> Self {
        let (v, l) = (&p.vehicle, &p.lower);
        LowerSettings {
            horizon: l.horizon as usize,
            ts: p.upper.ts,
            wheel_radius: v.wheel_radius,
            wheel_inertia: v.wheel_inertia,
            torque_max: v.torque_add_max,
            gamma_kappa: l.gamma_kappa,
            gamma_t: l.gamma_t,
            gamma_rho: l.gamma_rho,
            slack_max: l.slack_max,
        }
    }
}

/// Builds one wheel's condensed QP. Variables: x = [v(0..n), ρ(0..n)].
pub fn build_qp(s: &LowerSettings, w: &WheelProblem, qp: &mut DenseQp) {
    let n = s.horizon.clamp(1, MAX_LOWER_HORIZON);
    *qp = DenseQp { nv: 2 * n, nc: 6 * n, ..DenseQp::default() };
    let a = s.wheel_radius / w.vx_wheel.abs().max(crate::vehicle::wheel::SLIP_RATIO_VX_MIN);
    // Wheel spin with the tire force linear in slip about now, Fx = F̃x + Cs (κ − κ0):
    // Iw ω' = Td + ΔT − Re F̃x + Re Cs (1 + κ0) − Re Cs a ω, discretized exactly (the wheel mode is
    // faster than Ts). With Cs = 0 this is the paper's model with the force held.
    let kappa0 = a * w.omega - 1.0;
    let lam = s.wheel_radius * w.stiffness.max(0.0) * a / s.wheel_inertia;
    let phi = libm::exp(-lam * s.ts);
    let beta = if lam * s.ts > 1e-9 { (1.0 - phi) / (lam * s.wheel_inertia) } else { s.ts / s.wheel_inertia };
    let b0 = w.torque_driver - s.wheel_radius * w.fx + s.wheel_radius * w.stiffness.max(0.0) * (1.0 + kappa0);
    // κ(k) = κfree(k) + Σ_{j<k} G φ^{k−1−j} v(j), k = 1..n.
    let g = a * beta * s.torque_max;
    let mut kfree = [0.0; MAX_LOWER_HORIZON];
    let mut pw = [0.0; MAX_LOWER_HORIZON];
    let mut worst: f64 = 0.0;
    let mut omega = w.omega;
    for k in 0..n {
        omega = phi * omega + beta * b0;
        kfree[k] = a * omega - 1.0;
        pw[k] = if k == 0 { 1.0 } else { pw[k - 1] * phi };
        worst = worst.max(kfree[k].abs() - w.slip_limit + g * n as f64);
    }
    // Weight of v(j) in κ(k+1): G φ^{k−j}.
    let coef = |k: usize, j: usize| g * pw[k - j];
    let rho_max = s.slack_max.max(worst);
    for (k, &kf) in kfree.iter().enumerate().take(n) {
        // Tracking term Γκ (κfree + g Σ_{j≤k} v − κ̃)².
        let e = kf - w.slip_ref[k];
        for i in 0..=k {
            qp.q[i] += 2.0 * s.gamma_kappa * coef(k, i) * e;
            for j in 0..=k {
                qp.p[i][j] += 2.0 * s.gamma_kappa * coef(k, i) * coef(k, j);
            }
        }
        qp.p[k][k] += 2.0 * s.gamma_t;
        qp.p[n + k][n + k] += 2.0 * s.gamma_rho;
        // Bounds on v and ρ.
        let r = 6 * k;
        qp.a[r][k] = 1.0;
        qp.b[r] = 1.0;
        qp.a[r + 1][k] = -1.0;
        qp.b[r + 1] = 1.0;
        qp.a[r + 2][n + k] = 1.0;
        qp.b[r + 2] = rho_max;
        qp.a[r + 3][n + k] = -1.0;
        qp.b[r + 3] = 0.0;
        // Softened slip limits: ±κ(k+1) − ρ(k) ≤ κup ∓ κfree.
        for i in 0..=k {
            qp.a[r + 4][i] = coef(k, i);
            qp.a[r + 5][i] = -coef(k, i);
        }
        qp.a[r + 4][n + k] = -1.0;
        qp.a[r + 5][n + k] = -1.0;
        qp.b[r + 4] = w.slip_limit - kf;
        qp.b[r + 5] = w.slip_limit + kf;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condensed_model_matches_the_wheel_recursion_with_the_force_held_and_with_its_slope() {
        for stiffness in [0.0, 9.0e4] {
            check_recursion(stiffness);
        }
    }

    fn check_recursion(stiffness: f64) {
        let s = LowerSettings::from_params(&crate::params::Params::default());
        let w = WheelProblem {
            omega: 70.0,
            vx_wheel: 21.0,
            torque_driver: -150.0,
            fx: -800.0,
            stiffness,
            slip_ref: [-0.03; MAX_LOWER_HORIZON],
            slip_limit: 0.1,
        };
        let mut qp = DenseQp::default();
        build_qp(&s, &w, &mut qp);
        // Row 6k+4 gives g Σ v − ρ ≤ κup − κfree: evaluate κ(k+1) for some v and compare with
        // stepping the wheel.
        let v = [0.3, -0.2, 0.5, 0.0, 0.1];
        let mut omega = w.omega;
        let kappa0 = s.wheel_radius * w.omega / w.vx_wheel - 1.0;
        for k in 0..5 {
            // Fine explicit integration of the same linear wheel model over one step.
            for _ in 0..10_000 {
                let kappa = s.wheel_radius * omega / w.vx_wheel - 1.0;
                let fx = w.fx + stiffness * (kappa - kappa0);
                omega += s.ts / 10_000.0 / s.wheel_inertia
                    * (w.torque_driver + s.torque_max * v[k] - s.wheel_radius * fx);
            }
            let kappa = s.wheel_radius * omega / w.vx_wheel - 1.0;
            let row = &qp.a[6 * k + 4];
            let lhs: f64 = (0..5).map(|i| row[i] * v[i]).sum();
            // lhs = κ − κfree, and b = κup − κfree.
            let model = lhs + w.slip_limit - qp.b[6 * k + 4];
            // The reference integration is explicit Euler at Ts/10⁴: its own error is ~1e-7.
            assert!((model - kappa).abs() < 1e-6, "k {k} stiffness {stiffness}: {model} vs {kappa}");
        }
    }
}
