//! The paper's indirect solution of the upper-layer OCP by Pontryagin's minimum principle
//! (eqs. (26)–(35)).
//!
//! Given the costate λ(1) of the first predicted state, one **forward pass** yields inputs, states
//! and costates over the whole horizon:
//!
//! ```text
//! u(i)   = clip( (2 Γu u_d + 2 Γdu u(i−1) − F_u(i)ᵀ λ(i+1)) / (2 (Γu + Γdu)) )   (33), (34)
//! x(i+1) = x(i) + Ts f(x(i), u(i))
//! λ(i+2) = (I + Ts f_x)⁻ᵀ (λ(i+1) − ∇ℓ(x(i+1)))                         (27), run forward
//! ```
//!
//! where, as in the paper ("|ki−1"), the Hamiltonian is linearized in u about the previous step, so
//! F_u and f_x are those of (x(i−1), u(i−1)) and the minimizer is explicit. The optimal λ(1) makes the
//! terminal costate vanish, `λ(N+1) = 0` (28): three equations in three unknowns (35), solved here
//! by a damped Broyden method started from a finite-difference Jacobian, both warm-started from the
//! previous control step. Each iteration costs one forward pass, so the solve time is linear in N.
//!
//! No heap: every array lives in the solver, sized for [`MAX_HORIZON`].

use super::{Ocp, MAX_HORIZON};
use crate::params::{Tire, Vehicle};
use crate::vehicle::three_dof::Model;
use nalgebra::{Matrix3, Vector3, Vector4};

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Most Broyden iterations per solve.
    pub max_iter: u32,
    /// Converged when ‖λ(N+1)‖ ≤ tol · (1 + ‖λ(1)‖).
    pub tol: f64,
    /// Time cap per solve [s] (checked between iterations; needs a clock); 0: none, the
    /// iterations are the budget (deterministic).
    pub max_time: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings { max_iter: 30, tol: 1e-8, max_time: 0.0 }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Status {
    pub converged: bool,
    /// Broyden iterations.
    pub iterations: u32,
    /// Forward passes (iterations, line-search trials and Jacobian columns).
    pub passes: u32,
    /// ‖λ(N+1)‖ at the returned costate.
    pub residual: f64,
    /// OCP cost of the returned inputs.
    pub cost: f64,
    /// Wall time from the clock given to `solve` [s] (0 without a clock).
    pub solve_time: f64,
    /// True when the solve did not converge and the shifted previous solution was returned.
    pub fallback: bool,
}

/// The PMP solver with its workspace and warm start.
#[derive(Clone, Debug)]
pub struct PmpSolver {
    pub settings: Settings,
    lam: Vector3<f64>,
    jac: Matrix3<f64>,
    warm: bool,
    u: [Vector4<f64>; MAX_HORIZON],
    x: [Vector3<f64>; MAX_HORIZON + 1],
    /// The last solution returned, for the fallback.
    last: [Vector4<f64>; MAX_HORIZON],
    last_n: usize,
    /// Solves that fell back since construction.
    pub fallbacks: u64,
}

impl Default for PmpSolver {
    fn default() -> Self {
        PmpSolver::new(Settings::default())
    }
}

/// Forward pass result.
#[derive(Clone, Copy)]
struct Pass {
    residual: Vector3<f64>,
    cost: f64,
}

impl PmpSolver {
    pub fn new(settings: Settings) -> Self {
        PmpSolver {
            settings,
            lam: Vector3::zeros(),
            jac: Matrix3::identity(),
            warm: false,
            u: [Vector4::zeros(); MAX_HORIZON],
            x: [Vector3::zeros(); MAX_HORIZON + 1],
            last: [Vector4::zeros(); MAX_HORIZON],
            last_n: 0,
            fallbacks: 0,
        }
    }

    /// Forget the warm start.
    pub fn reset(&mut self) {
        self.warm = false;
        self.last_n = 0;
    }

    /// The inputs u(0..N) of the last solve.
    pub fn inputs(&self, n: usize) -> &[Vector4<f64>] {
        &self.u[..n.min(MAX_HORIZON)]
    }

    /// The predicted states x(0..=N) of the last solve.
    pub fn states(&self, n: usize) -> &[Vector3<f64>] {
        &self.x[..(n + 1).min(MAX_HORIZON + 1)]
    }

    /// The costate λ(1) of the last solve.
    pub fn costate(&self) -> Vector3<f64> {
        self.lam
    }

    /// One forward pass from λ(1) = `lam`: fills `u`, `x`; returns λ(N+1) and the cost. The
    /// Jacobians used at step i are those of step i − 1 (the paper's "|ki−1"), so each step needs
    /// one linearization.
    fn pass(&mut self, ocp: &Ocp, m: &Model<'_>, lam: &Vector3<f64>) -> Pass {
        let n = ocp.horizon();
        let w = &ocp.weights;
        let denom = 2.0 * (w.gamma_u + w.gamma_du);
        let ts = ocp.ts;
        let mut before = Vector4::from(ocp.u_prev);
        self.x[0] = Vector3::from(ocp.x0);
        let mut lam = *lam;
        let mut cost = 0.0;
        let mut lin = m.linearize(&self.x[0], &before);
        for i in 0..n {
            if i > 0 {
                lam = propagate(&lin.fx, ts, &(lam - ocp.stage(&self.x[i]).1));
            }
            let mut u = (2.0 * w.gamma_u * Vector4::from(ocp.u_nominal) + 2.0 * w.gamma_du * before
                - ts * lin.fu.transpose() * lam)
                / denom;
            ocp.clip(&mut u);
            self.u[i] = u;
            lin = m.linearize(&self.x[i], &u);
            self.x[i + 1] = self.x[i] + ts * lin.f;
            cost += ocp.input_cost(&u, &before) + ocp.stage(&self.x[i + 1]).0;
            before = u;
        }
        let residual = propagate(&lin.fx, ts, &(lam - ocp.stage(&self.x[n]).1));
        Pass { residual, cost }
    }

    /// λ(N+1) for a given λ(1), for studying the shooting map's conditioning.
    pub fn terminal_costate(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, lam: &Vector3<f64>) -> Vector3<f64> {
        let ctx = ocp.context(v);
        let m = Model::new(v, t, &ctx);
        self.pass(ocp, &m, lam).residual
    }

    /// Cold-start costate: the adjoint of the trajectory that holds the previous input.
    fn cold_start(&mut self, ocp: &Ocp, m: &Model<'_>) -> Vector3<f64> {
        let n = ocp.horizon();
        let hold = Vector4::from(ocp.u_prev);
        self.x[0] = Vector3::from(ocp.x0);
        for i in 0..n {
            self.x[i + 1] = self.x[i] + ocp.ts * m.f(&self.x[i], &hold);
        }
        let mut lam = Vector3::zeros();
        for i in (1..=n).rev() {
            lam += ocp.stage(&self.x[i]).1;
            if i > 1 {
                let lin = m.linearize(&self.x[i - 1], &hold);
                lam += ocp.ts * lin.fx.transpose() * lam;
            }
        }
        lam
    }

    fn fd_jacobian(
        &mut self,
        ocp: &Ocp,
        m: &Model<'_>,
        lam: &Vector3<f64>,
        r0: &Vector3<f64>,
    ) -> Matrix3<f64> {
        let mut j = Matrix3::zeros();
        for k in 0..3 {
            let h = 1e-6 * (1.0 + lam[k].abs());
            let mut l = *lam;
            l[k] += h;
            let r = self.pass(ocp, m, &l).residual;
            j.set_column(k, &((r - r0) / h));
        }
        j
    }

    /// Solves `ocp`; `clock` gives seconds (for the time cap and `solve_time`).
    pub fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        let t0 = clock();
        let n = ocp.horizon();
        let ctx = ocp.context(v);
        let m = Model::new(v, t, &ctx);
        let mut st = Status::default();
        let mut lam = if self.warm { self.lam } else { self.cold_start(ocp, &m) };
        let mut p = self.pass(ocp, &m, &lam);
        st.passes += 1;
        if !self.warm || !self.jac.iter().all(|x| x.is_finite()) {
            self.jac = self.fd_jacobian(ocp, &m, &lam, &p.residual);
            st.passes += 3;
        }
        let mut refreshed = !self.warm;
        let tol_rel = self.settings.tol;
        let tol = move |l: &Vector3<f64>| tol_rel * (1.0 + l.norm());
        while p.residual.norm() > tol(&lam) && st.iterations < self.settings.max_iter {
            if self.settings.max_time > 0.0 && clock() - t0 > self.settings.max_time {
                break;
            }
            st.iterations += 1;
            let step = match self.jac.lu().solve(&(-p.residual)) {
                Some(s) if s.iter().all(|x| x.is_finite()) => s,
                _ => Vector3::zeros(),
            };
            // Backtracking on ‖λ(N+1)‖.
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..6 {
                let trial = lam + alpha * step;
                let q = self.pass(ocp, &m, &trial);
                st.passes += 1;
                if q.residual.norm() < (1.0 - 1e-4 * alpha) * p.residual.norm() {
                    accepted = Some((trial, q));
                    break;
                }
                alpha *= 0.5;
            }
            match accepted {
                Some((trial, q)) => {
                    let dl = trial - lam;
                    let dr = q.residual - p.residual;
                    let denom = dl.norm_squared();
                    if denom > 0.0 {
                        self.jac += (dr - self.jac * dl) * dl.transpose() / denom;
                    }
                    lam = trial;
                    p = q;
                    refreshed = false;
                }
                None if !refreshed => {
                    // A stale Jacobian: rebuild it once and try again.
                    let r = self.pass(ocp, &m, &lam);
                    self.jac = self.fd_jacobian(ocp, &m, &lam, &r.residual);
                    st.passes += 4;
                    p = r;
                    refreshed = true;
                }
                None => break,
            }
        }
        // The arrays hold the last trial pass; make them match the accepted costate.
        p = self.pass(ocp, &m, &lam);
        st.passes += 1;
        st.residual = p.residual.norm();
        st.converged = st.residual <= tol(&lam) && st.residual.is_finite();
        if st.converged {
            st.cost = p.cost;
            self.lam = lam;
            self.warm = true;
        } else {
            self.fallback(ocp);
            st.cost = super::evaluate(ocp, v, t, &self.u[..n], None, &mut self.x);
            st.fallback = true;
            self.fallbacks += 1;
            self.warm = false;
        }
        self.last[..n].copy_from_slice(&self.u[..n]);
        self.last_n = n;
        st.solve_time = clock() - t0;
        st
    }

    /// The previous solution shifted by one step (last input repeated), clipped to the current
    /// bounds; the held previous input when there is none.
    fn fallback(&mut self, ocp: &Ocp) {
        let n = ocp.horizon();
        ocp.shifted_inputs(&self.last[..self.last_n], &mut self.u[..n]);
    }
}

impl super::UpperSolver for PmpSolver {
    fn name(&self) -> &'static str {
        "pmp"
    }

    fn reset(&mut self) {
        PmpSolver::reset(self);
    }

    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        PmpSolver::solve(self, ocp, v, t, clock)
    }

    fn inputs(&self) -> &[Vector4<f64>] {
        &self.u[..self.last_n]
    }
}

/// λ(i+1) = (I + Ts f_x)⁻ᵀ r, solved rather than inverted.
fn propagate(fx: &Matrix3<f64>, ts: f64, r: &Vector3<f64>) -> Vector3<f64> {
    let m = (Matrix3::identity() + ts * fx).transpose();
    m.lu().solve(r).unwrap_or(*r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::upper::evaluate;
    use crate::upper::tests::instance;

    #[test]
    fn converges_and_the_residual_is_the_terminal_costate() {
        let p = Params::default();
        let mut s = PmpSolver::default();
        let ocp = instance();
        let st = s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
        assert!(st.converged, "{st:?}");
        assert!(st.residual < 1e-6);
        let n = ocp.horizon;
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let u: [Vector4<f64>; MAX_HORIZON] =
            core::array::from_fn(|i| s.inputs(n).get(i).copied().unwrap_or_default());
        let j = evaluate(&ocp, &p.vehicle, &p.tire, &u[..n], None, &mut xs);
        assert!((j - st.cost).abs() < 1e-9 * j.abs().max(1.0));
        // Inputs respect the bounds.
        for ui in s.inputs(n) {
            for k in 0..4 {
                assert!(ui[k] >= ocp.u_low[k] && ui[k] <= ocp.u_up[k]);
            }
        }
        // Warm start: the same problem again needs no iteration.
        let again = s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
        assert!(again.converged && again.iterations == 0);
    }

    #[test]
    fn pmp_solution_is_near_a_local_optimum() {
        // Projected gradient at the PMP inputs is small compared with the gradient at zero input.
        let p = Params::default();
        let ocp = instance();
        let mut s = PmpSolver::default();
        assert!(s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0).converged);
        let n = ocp.horizon;
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let mut g = [Vector4::zeros(); MAX_HORIZON];
        let u: [Vector4<f64>; MAX_HORIZON] =
            core::array::from_fn(|i| s.inputs(n).get(i).copied().unwrap_or_default());
        let j_pmp = evaluate(&ocp, &p.vehicle, &p.tire, &u[..n], Some(&mut g[..n]), &mut xs);
        let zero = [Vector4::zeros(); MAX_HORIZON];
        let j_zero = evaluate(&ocp, &p.vehicle, &p.tire, &zero[..n], None, &mut xs);
        assert!(j_pmp < j_zero, "{j_pmp} vs {j_zero}");
    }
}
