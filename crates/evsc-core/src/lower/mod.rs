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
//! [`ipm::DenseIpm`] is the heap-free backend an ECU would run; `evsc-qp` plugs in Clarabel.

pub mod hinge;
pub mod ipm;

use crate::inplace::fill;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

/// Longest lower-layer horizon. A build with `--cfg evsc_small_capacity` (the firmware's option,
/// `docs/embedded.md`) holds only the default horizon, 5.
#[cfg(not(evsc_small_capacity))]
pub const MAX_LOWER_HORIZON: usize = 10;
#[cfg(evsc_small_capacity)]
pub const MAX_LOWER_HORIZON: usize = 5;
/// The least stopping tolerance of the QP solvers: 32 units of rounding of the scalar (7e-15 in
/// f64, below every tolerance set; 3.8e-6 in an f32 build, where 1e-12 and 1e-9 cannot be met
/// and the solvers would run to their caps).
pub const TOL_FLOOR: f64 = 32.0 * f64::EPSILON;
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

impl DenseQp {
    /// [`DenseQp::default`] built where it is to live ([`crate::inplace`]), row by row.
    pub fn default_in(slot: &mut MaybeUninit<Self>) -> &mut Self {
        let s = slot.as_mut_ptr();
        // SAFETY: `s` points to the slot, valid for writes; every field is written (as `default`
        // sets it) before the slot is taken as initialized.
        #[allow(unsafe_code)]
        unsafe {
            addr_of_mut!((*s).nv).write(0);
            addr_of_mut!((*s).nc).write(0);
            fill(addr_of_mut!((*s).p), [0.0; MAX_VARS]);
            addr_of_mut!((*s).q).write([0.0; MAX_VARS]);
            fill(addr_of_mut!((*s).a), [0.0; MAX_VARS]);
            addr_of_mut!((*s).b).write([0.0; MAX_CONS]);
            slot.assume_init_mut()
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
    /// solve them as one block-diagonal problem; by default they are solved one by one. The
    /// controller calls [`QpSolver::solve_wheel_qps`]: a backend that overrides this must override
    /// that too (as Clarabel does) for the controller to use it.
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

    /// Solves the four wheels' problems given in their structure ([`condense`]); `x[w]` holds
    /// wheel w's previous primal on entry (a warm start) and its new one on return. By default
    /// each becomes its dense QP ([`to_dense`]), one at a time in one buffer on the stack, for
    /// [`QpSolver::solve`]: the controller keeps no dense QPs of its own. A backend that uses the
    /// structure ([`hinge::HingeNewton`]) skips them; one that solves the four as one problem
    /// (Clarabel) keeps its own four.
    fn solve_wheel_qps(
        &mut self,
        wheels: &[WheelQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let mut qp = DenseQp::default();
        let mut z = [0.0; MAX_CONS];
        let mut out = [Ok(0); 4];
        for w in 0..4 {
            to_dense(&wheels[w], &mut qp);
            out[w] = self.solve(&qp, &mut x[w], &mut z);
        }
        out
    }
}

/// One wheel's lower-layer problem in its structure: the slips κ(k+1) = κfree(k) + Σ_{j≤k}
/// h(k−j) v(j) that the torques v = ΔT/ΔTmax give over the horizon, and the weights and limits
/// of the cost. [`to_dense`] makes it the condensed QP (36).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelQp {
    /// Horizon.
    pub n: usize,
    /// Free response κfree(k) and the impulse response h(d) of the slip to v [-].
    pub kfree: [f64; MAX_LOWER_HORIZON],
    pub h: [f64; MAX_LOWER_HORIZON],
    /// Desired slips κ̃, the limit κup and the slack's bound ρmax [-].
    pub slip_ref: [f64; MAX_LOWER_HORIZON],
    pub slip_limit: f64,
    pub rho_max: f64,
    /// Γκ, ΓT, Γρ.
    pub gamma_kappa: f64,
    pub gamma_t: f64,
    pub gamma_rho: f64,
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

impl WheelProblem {
    /// Four representative wheels of one step (at 21 m/s, driver torques and tire forces from
    /// braking to driving, each asked for a different slip within ±8 %), for tests and benches.
    pub fn examples() -> [WheelProblem; 4] {
        core::array::from_fn(|w| WheelProblem {
            omega: 21.0 * (0.97 + 0.02 * w as f64) / 0.31,
            vx_wheel: 21.0,
            torque_driver: -100.0 + 50.0 * w as f64,
            fx: -400.0 + 300.0 * w as f64,
            stiffness: 5.0e4,
            slip_ref: [-0.04 + 0.03 * w as f64; MAX_LOWER_HORIZON],
            slip_limit: 0.08,
        })
    }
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
    /// Longitudinal relaxation length of the tire [m]; 0: the force answers slip at once.
    pub relaxation_length: f64,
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
            relaxation_length: l.relaxation_length,
        }
    }
}

/// Builds one wheel's condensed QP. Variables: x = [v(0..n), ρ(0..n)].
pub fn build_qp(s: &LowerSettings, w: &WheelProblem, qp: &mut DenseQp) {
    to_dense(&condense(s, w), qp);
}

/// One wheel's problem in its structure: the wheel model over the horizon.
pub fn condense(s: &LowerSettings, w: &WheelProblem) -> WheelQp {
    let n = s.horizon.clamp(1, MAX_LOWER_HORIZON);
    let a = s.wheel_radius / w.vx_wheel.abs().max(crate::vehicle::wheel::SLIP_RATIO_VX_MIN);
    // Wheel spin with the tire force linear in slip about now, Fx = F̃x + Cs (κ − κ0):
    // Iw ω' = Td + ΔT − Re F̃x + Re Cs (1 + κ0) − Re Cs a ω, discretized exactly (the wheel mode is
    // faster than Ts). With Cs = 0 this is the paper's model with the force held.
    let kappa0 = a * w.omega - 1.0;
    let cs = w.stiffness.max(0.0);
    // κ(k) = κfree(k) + Σ_{j<k} h(k−1−j) v(j), k = 1..n.
    let mut kfree = [0.0; MAX_LOWER_HORIZON];
    let mut h = [0.0; MAX_LOWER_HORIZON];
    if s.relaxation_length > 0.0 {
        // The force follows its slip-linear value with the lag σ/Vx:
        // F' = (Vx/σ)(F̃x + Cs (κ − κ0) − F), F(0) = F̃x. Exact ZOH over Ts on the deviations from
        // now, δω = ω − ω0 and δF = (F − F̃x) / u, both 0 at the start: the force's affine term
        // Cs (1 + κ0) − F̃x (large, cancelling Cs a ω) drops out, and u, a power of two that
        // balances the two couplings, keeps the exponential's norm and so its squarings (each
        // doubles the rounding error) few. κ(k) = κ0 + a δω(k).
        let r = w.vx_wheel.abs().max(crate::vehicle::wheel::SLIP_RATIO_VX_MIN) / s.relaxation_length;
        let (re, iw) = (s.wheel_radius, s.wheel_inertia);
        let u = libm::exp2(libm::round(0.5 * libm::log2((r * cs * a * iw / re).max(1.0))));
        let m = [
            [0.0, -re * u / iw, s.torque_max / iw, (w.torque_driver - re * w.fx) / iw],
            [r * cs * a / u, -r, 0.0, 0.0],
            [0.0; 4],
            [0.0; 4],
        ];
        let e = expm4(m, s.ts);
        let (mut om, mut f) = (0.0, 0.0);
        // Response of (δω, δF) to v(j) = 1 after d more steps.
        let (mut gw, mut gf) = (e[0][2], e[1][2]);
        for k in 0..n {
            (om, f) = (e[0][0] * om + e[0][1] * f + e[0][3], e[1][0] * om + e[1][1] * f + e[1][3]);
            kfree[k] = kappa0 + a * om;
            h[k] = a * gw;
            (gw, gf) = (e[0][0] * gw + e[0][1] * gf, e[1][0] * gw + e[1][1] * gf);
        }
    } else {
        // Force at its slip-linear value at once: Iw ω' = Td + ΔT − Re F̃x + Re Cs (1 + κ0) − Re Cs a ω,
        // discretized exactly. With Cs = 0 this is the paper's model with the force held.
        let lam = s.wheel_radius * cs * a / s.wheel_inertia;
        let phi = libm::exp(-lam * s.ts);
        let beta =
            if lam * s.ts > 1e-9 { (1.0 - phi) / (lam * s.wheel_inertia) } else { s.ts / s.wheel_inertia };
        let b0 = w.torque_driver - s.wheel_radius * w.fx + s.wheel_radius * cs * (1.0 + kappa0);
        let g = a * beta * s.torque_max;
        let mut omega = w.omega;
        for k in 0..n {
            omega = phi * omega + beta * b0;
            kfree[k] = a * omega - 1.0;
            h[k] = if k == 0 { g } else { h[k - 1] * phi };
        }
    }
    // The most the torque can move a slip within the horizon (|v| ≤ 1).
    let reach: f64 = h[..n].iter().map(|v| v.abs()).sum();
    let worst = kfree[..n].iter().fold(0.0f64, |m, k| m.max(k.abs() - w.slip_limit + reach));
    WheelQp {
        n,
        kfree,
        h,
        slip_ref: w.slip_ref,
        slip_limit: w.slip_limit,
        rho_max: s.slack_max.max(worst),
        gamma_kappa: s.gamma_kappa,
        gamma_t: s.gamma_t,
        gamma_rho: s.gamma_rho,
    }
}

/// The condensed QP (36) of one wheel's problem: `min ½ xᵀPx + qᵀx, Ax ≤ b` over
/// x = [v(0..n), ρ(0..n)].
pub fn to_dense(w: &WheelQp, qp: &mut DenseQp) {
    let n = w.n;
    // Cleared in place: a `DenseQp::default()` to assign would be a temporary of the QP's size.
    qp.nv = 2 * n;
    qp.nc = 6 * n;
    qp.p.iter_mut().for_each(|r| r.fill(0.0));
    qp.q.fill(0.0);
    qp.a.iter_mut().for_each(|r| r.fill(0.0));
    qp.b.fill(0.0);
    let (h, kfree, rho_max) = (&w.h, &w.kfree, w.rho_max);
    let (gamma_kappa, gamma_t, gamma_rho) = (w.gamma_kappa, w.gamma_t, w.gamma_rho);
    // Weight of v(j) in κ(k+1).
    let coef = |k: usize, j: usize| h[k - j];
    for (k, &kf) in kfree.iter().enumerate().take(n) {
        // Tracking term Γκ (κfree + g Σ_{j≤k} v − κ̃)².
        let e = kf - w.slip_ref[k];
        for i in 0..=k {
            qp.q[i] += 2.0 * gamma_kappa * coef(k, i) * e;
            for j in 0..=k {
                qp.p[i][j] += 2.0 * gamma_kappa * coef(k, i) * coef(k, j);
            }
        }
        qp.p[k][k] += 2.0 * gamma_t;
        qp.p[n + k][n + k] += 2.0 * gamma_rho;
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

/// exp(M t) of a 4×4 matrix by scaling and squaring with a Taylor series (the wheel's (ω, F)
/// model augmented with its two inputs, so that one exponential gives the exact ZOH step).
fn expm4(m: [[f64; 4]; 4], t: f64) -> [[f64; 4]; 4] {
    let norm = (0..4).map(|i| (0..4).map(|j| libm::fabs(m[i][j] * t)).sum::<f64>()).fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = t;
    while norm * scale / t > 0.5 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let a: [[f64; 4]; 4] = core::array::from_fn(|i| core::array::from_fn(|j| m[i][j] * scale));
    let mul = |x: &[[f64; 4]; 4], y: &[[f64; 4]; 4]| -> [[f64; 4]; 4] {
        core::array::from_fn(|i| core::array::from_fn(|j| (0..4).map(|k| x[i][k] * y[k][j]).sum()))
    };
    let mut e: [[f64; 4]; 4] =
        core::array::from_fn(|i| core::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }));
    let mut term = e;
    for fact in &FACT[1..] {
        term = mul(&term, &a);
        for (ei, ti) in e.iter_mut().zip(&term) {
            for (x, y) in ei.iter_mut().zip(ti) {
                *x += y / fact;
            }
        }
    }
    for _ in 0..squarings {
        e = mul(&e, &e);
    }
    e
}

const FACT: [f64; 15] = {
    let mut f = [1.0; 15];
    let mut k = 1;
    while k < 15 {
        f[k] = f[k - 1] * k as f64;
        k += 1;
    }
    f
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condensed_model_matches_the_wheel_recursion_with_the_force_held_and_with_its_slope() {
        for relaxation in [0.0, 0.15, 1.0] {
            for stiffness in [0.0, 9.0e4] {
                check_recursion(stiffness, relaxation);
            }
        }
    }

    #[test]
    fn a_short_relaxation_length_tends_to_the_instant_force_model() {
        let mut s = LowerSettings::from_params(&crate::params::Params::default());
        let w = WheelProblem {
            omega: 70.0,
            vx_wheel: 21.0,
            torque_driver: -150.0,
            fx: -800.0,
            stiffness: 9.0e4,
            slip_ref: [-0.03; MAX_LOWER_HORIZON],
            slip_limit: 0.1,
        };
        let (mut instant, mut short) = (DenseQp::default(), DenseQp::default());
        s.relaxation_length = 0.0;
        build_qp(&s, &w, &mut instant);
        s.relaxation_length = 1e-6;
        build_qp(&s, &w, &mut short);
        for k in 0..instant.nc {
            for j in 0..instant.nv {
                let (x, y) = (instant.a[k][j], short.a[k][j]);
                assert!((x - y).abs() < 1e-3 * (1e-3 + x.abs()), "a[{k}][{j}]: {x} vs {y}");
            }
            assert!((instant.b[k] - short.b[k]).abs() < 1e-4, "row {k}");
        }
    }

    fn check_recursion(stiffness: f64, relaxation: f64) {
        let mut s = LowerSettings::from_params(&crate::params::Params::default());
        s.relaxation_length = relaxation;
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
        let (mut omega, mut force) = (w.omega, w.fx);
        let kappa0 = s.wheel_radius * w.omega / w.vx_wheel - 1.0;
        let dt = s.ts / 1000.0;
        for k in 0..5 {
            // Fine RK4 integration of the same linear wheel model over one step.
            let f = |om: f64, fo: f64| {
                let target = w.fx + stiffness * (s.wheel_radius * om / w.vx_wheel - 1.0 - kappa0);
                let fx = if relaxation > 0.0 { fo } else { target };
                let dom = (w.torque_driver + s.torque_max * v[k] - s.wheel_radius * fx) / s.wheel_inertia;
                let dfo = if relaxation > 0.0 { w.vx_wheel / relaxation * (target - fo) } else { 0.0 };
                (dom, dfo)
            };
            for _ in 0..1000 {
                let k1 = f(omega, force);
                let k2 = f(omega + 0.5 * dt * k1.0, force + 0.5 * dt * k1.1);
                let k3 = f(omega + 0.5 * dt * k2.0, force + 0.5 * dt * k2.1);
                let k4 = f(omega + dt * k3.0, force + dt * k3.1);
                omega += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                force += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            }
            let kappa = s.wheel_radius * omega / w.vx_wheel - 1.0;
            let row = &qp.a[6 * k + 4];
            let lhs: f64 = (0..5).map(|i| row[i] * v[i]).sum();
            // lhs = κ − κfree, and b = κup − κfree.
            let model = lhs + w.slip_limit - qp.b[6 * k + 4];
            assert!((model - kappa).abs() < 1e-9, "k {k} Cs {stiffness} σ {relaxation}: {model} vs {kappa}");
        }
    }
}
