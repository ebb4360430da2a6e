//! PMP conditions solved by Newton's method with a Riccati sweep (control-limited DDP): the
//! improved variant beside the paper's shooting ([`super::pmp`]).
//!
//! The stationarity conditions of the Hamiltonian, the state equation and the costate recursion
//! (26)–(29) form a two-point boundary-value problem. Newton's method on it, with the model
//! linearized about the current trajectory, is a linear-quadratic problem whose solution is a
//! backward Riccati recursion — the costate's stable direction, where the paper's forward shooting
//! runs the unstable one — followed by a forward rollout. The rate penalty Γdu couples u(i) and
//! u(i−1), so the Riccati state is z = [δx; δu(i−1)] (7). The box on u is handled per stage as in
//! control-limited DDP (Tassa et al., 2014): a 4-variable box QP, clamped components get no
//! feedback. The state-cost Hessian is the Gauss–Newton one (the barrier's curvature floored at
//! zero). The rollout uses the full model with a backtracking line search on the cost.
//!
//! Warm-started from the previous solution, one or two iterations converge; each costs about 2N
//! linearizations (the second for the slip curvature) and N Riccati steps, so the time is linear
//! in N. No heap.

use super::pmp::{Settings, Status};
use super::{Ocp, MAX_HORIZON};
use crate::params::{Tire, Vehicle};
use crate::vehicle::three_dof::Model;
use nalgebra::{Matrix3, Matrix3x4, Matrix4, SMatrix, SVector, Vector3, Vector4};

type M7 = SMatrix<f64, 7, 7>;
type M47 = SMatrix<f64, 4, 7>;
type V7 = SVector<f64, 7>;
/// A Newton step to roll out: step length α and the nominal inputs and states.
type Step<'a> = (f64, &'a [Vector4<f64>; MAX_HORIZON], &'a [Vector3<f64>; MAX_HORIZON + 1]);

/// Slip-ratio step of the second-derivative difference [-].
const FD_SLIP: f64 = 1e-5;

/// The Newton/Riccati solver with its workspace and warm start.
#[derive(Clone, Debug)]
pub struct NewtonSolver {
    pub settings: Settings,
    u: [Vector4<f64>; MAX_HORIZON],
    x: [Vector3<f64>; MAX_HORIZON + 1],
    un: [Vector4<f64>; MAX_HORIZON],
    xn: [Vector3<f64>; MAX_HORIZON + 1],
    fx: [Matrix3<f64>; MAX_HORIZON],
    fu: [Matrix3x4<f64>; MAX_HORIZON],
    /// ∂²f/∂κ_i² (column i): each slip ratio acts on its own wheel only, so one evaluation of
    /// ∂f/∂u at u + h gives all four by a difference.
    fuu: [Matrix3x4<f64>; MAX_HORIZON],
    /// Gradient and Hessian diagonal of ℓ at x(i), from the rollout.
    lg: [Vector3<f64>; MAX_HORIZON + 1],
    lh: [Vector3<f64>; MAX_HORIZON + 1],
    k: [Vector4<f64>; MAX_HORIZON],
    kk: [M47; MAX_HORIZON],
    last_n: usize,
    pub fallbacks: u64,
}

impl Default for NewtonSolver {
    fn default() -> Self {
        NewtonSolver::new(Settings { tol: 5e-3, max_iter: 20, ..Settings::default() })
    }
}

impl NewtonSolver {
    /// The default solver with the iteration and time caps of `upper.max_iter` / `upper.max_time`.
    pub fn from_params(p: &crate::params::Params) -> Self {
        let mut s = NewtonSolver::default();
        s.settings.max_iter = p.upper.max_iter as u32;
        s.settings.max_time = p.upper.max_time;
        s
    }

    /// `settings.tol`: converged when the largest projected-gradient component of J is below
    /// it, relative to 1 + J.
    pub fn new(settings: Settings) -> Self {
        NewtonSolver {
            settings,
            u: [Vector4::zeros(); MAX_HORIZON],
            x: [Vector3::zeros(); MAX_HORIZON + 1],
            un: [Vector4::zeros(); MAX_HORIZON],
            xn: [Vector3::zeros(); MAX_HORIZON + 1],
            fx: [Matrix3::zeros(); MAX_HORIZON],
            fu: [Matrix3x4::zeros(); MAX_HORIZON],
            fuu: [Matrix3x4::zeros(); MAX_HORIZON],
            lg: [Vector3::zeros(); MAX_HORIZON + 1],
            lh: [Vector3::zeros(); MAX_HORIZON + 1],
            k: [Vector4::zeros(); MAX_HORIZON],
            kk: [M47::zeros(); MAX_HORIZON],
            last_n: 0,
            fallbacks: 0,
        }
    }

    pub fn reset(&mut self) {
        self.last_n = 0;
    }

    pub fn inputs(&self, n: usize) -> &[Vector4<f64>] {
        &self.u[..n.min(MAX_HORIZON)]
    }

    /// Rollout (into `x`, Jacobians stored); returns the cost. With `step = Some((α, u0, x0))`
    /// the inputs come from the Newton step with feedback about the nominal (u0, x0):
    /// `u(i) = clip(u0(i) + α d(i) + K(i) [x(i) − x0(i); u(i−1) − u0(i−1)])`. With `curvature`
    /// the second slip derivatives are evaluated too (at every trial point; at the start of a
    /// warm solve they are the previous solve's, shifted).
    fn rollout(&mut self, ocp: &Ocp, m: &Model<'_>, step: Option<Step<'_>>, curvature: bool) -> f64 {
        let n = ocp.horizon();
        let mut before = Vector4::from(ocp.u_prev);
        self.x[0] = Vector3::from(ocp.x0);
        let mut cost = 0.0;
        for i in 0..n {
            if let Some((alpha, u0, x0)) = step {
                let mut dz = V7::zeros();
                dz.fixed_view_mut::<3, 1>(0, 0).copy_from(&(self.x[i] - x0[i]));
                if i > 0 {
                    dz.fixed_view_mut::<4, 1>(3, 0).copy_from(&(self.u[i - 1] - u0[i - 1]));
                }
                let mut u = u0[i] + alpha * self.k[i] + self.kk[i] * dz;
                ocp.clip(&mut u);
                self.u[i] = u;
            }
            let lin = m.linearize(&self.x[i], &self.u[i]);
            self.fx[i] = lin.fx;
            self.fu[i] = lin.fu;
            if curvature {
                let fuh = m.linearize(&self.x[i], &(self.u[i] + Vector4::repeat(FD_SLIP))).fu;
                self.fuu[i] = (fuh - lin.fu) / FD_SLIP;
            }
            self.x[i + 1] = self.x[i] + ocp.ts * lin.f;
            let (l, g, h) = ocp.stage2(&self.x[i + 1]);
            self.lg[i + 1] = g;
            self.lh[i + 1] = h;
            cost += ocp.input_cost(&self.u[i], &before) + l;
            before = self.u[i];
        }
        cost
    }

    /// Backward Riccati sweep; fills the gains; returns the largest projected-gradient
    /// component (the KKT residual of the current inputs).
    fn backward(&mut self, ocp: &Ocp) -> f64 {
        let n = ocp.horizon();
        let w = ocp.weights;
        let ts = ocp.ts;
        let mut kkt: f64 = 0.0;
        // Value function in z = [δx; δu_prev]: V(z) = ½ zᵀ Vzz z + vzᵀ z.
        let (hn, gn) = (Matrix3::from_diagonal(&self.lh[n]), self.lg[n]);
        let mut vzz = M7::zeros();
        let mut vz = V7::zeros();
        vzz.fixed_view_mut::<3, 3>(0, 0).copy_from(&hn);
        vz.fixed_view_mut::<3, 1>(0, 0).copy_from(&gn);
        for i in (0..n).rev() {
            let a = Matrix3::identity() + ts * self.fx[i];
            let b = ts * self.fu[i];
            let before = if i == 0 { Vector4::from(ocp.u_prev) } else { self.u[i - 1] };
            let e = self.u[i] - before;
            // Next-state blocks: x' = A δx + B δu, u_prev' = δu.
            let vxx = vzz.fixed_view::<3, 3>(0, 0).into_owned();
            let vxu = vzz.fixed_view::<3, 4>(0, 3).into_owned();
            let vuu = vzz.fixed_view::<4, 4>(3, 3).into_owned();
            let vx = vz.fixed_view::<3, 1>(0, 0).into_owned();
            let vu = vz.fixed_view::<4, 1>(3, 0).into_owned();
            // Q over (z = [δx; δu_prev], δu).
            let qu = 2.0 * w.gamma_u * (self.u[i] - Vector4::from(ocp.u_nominal))
                + 2.0 * w.gamma_du * e
                + b.transpose() * vx
                + vu;
            // λᵀ ∂²F/∂u² (diagonal), with the value gradient as the costate; floored so that the
            // stage stays convex in u.
            let curv = (ts * self.fuu[i]).transpose() * vx;
            let mut quu = Matrix4::identity() * (2.0 * (w.gamma_u + w.gamma_du))
                + b.transpose() * vxx * b
                + b.transpose() * vxu
                + vxu.transpose() * b
                + vuu;
            for j in 0..4 {
                quu[(j, j)] += curv[j].max(-(w.gamma_u + w.gamma_du));
            }
            let mut qux = M47::zeros();
            qux.fixed_view_mut::<4, 3>(0, 0).copy_from(&(b.transpose() * vxx * a + vxu.transpose() * a));
            if i > 0 {
                qux.fixed_view_mut::<4, 4>(0, 3).copy_from(&(Matrix4::identity() * (-2.0 * w.gamma_du)));
            }
            let mut qzz = M7::zeros();
            qzz.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a.transpose() * vxx * a));
            if i > 0 {
                qzz.fixed_view_mut::<4, 4>(3, 3).copy_from(&(Matrix4::identity() * (2.0 * w.gamma_du)));
            }
            let mut qz = V7::zeros();
            qz.fixed_view_mut::<3, 1>(0, 0).copy_from(&(a.transpose() * vx));
            if i > 0 {
                qz.fixed_view_mut::<4, 1>(3, 0).copy_from(&(-2.0 * w.gamma_du * e));
            }
            // Projected gradient of J at u(i) is qu (the value function carries λ).
            for j in 0..4 {
                let at_lo = self.u[i][j] <= ocp.u_low[j] + 1e-12 && qu[j] > 0.0;
                let at_hi = self.u[i][j] >= ocp.u_up[j] - 1e-12 && qu[j] < 0.0;
                if !(at_lo || at_hi) {
                    kkt = kkt.max(qu[j].abs());
                }
            }
            // Box QP min ½ dᵀ Quu d + quᵀ d, lo ≤ d ≤ hi, by active-set iterations.
            let lo = Vector4::from(ocp.u_low) - self.u[i];
            let hi = Vector4::from(ocp.u_up) - self.u[i];
            let mut free = [true; 4];
            let mut d: Vector4<f64> = Vector4::zeros();
            for _ in 0..5 {
                let mut h = quu;
                let mut g = qu;
                for j in 0..4 {
                    if !free[j] {
                        // Fixed component: d_j at its bound, folded into g.
                        for r in 0..4 {
                            if free[r] {
                                g[r] += quu[(r, j)] * d[j];
                            }
                        }
                    }
                }
                for j in 0..4 {
                    if !free[j] {
                        for r in 0..4 {
                            h[(j, r)] = 0.0;
                            h[(r, j)] = 0.0;
                        }
                        h[(j, j)] = 1.0;
                        g[j] = -d[j];
                    }
                }
                let sol = h.cholesky().map(|c| c.solve(&(-g))).unwrap_or(d);
                let mut changed = false;
                for j in 0..4 {
                    if free[j] && (sol[j] < lo[j] || sol[j] > hi[j]) {
                        free[j] = false;
                        d[j] = sol[j].clamp(lo[j], hi[j]);
                        changed = true;
                    } else if free[j] {
                        d[j] = sol[j];
                    }
                }
                if !changed {
                    break;
                }
            }
            let mut kk = M47::zeros();
            if free.iter().all(|f| *f) {
                if let Some(c) = quu.cholesky() {
                    kk = c.solve(&(-qux));
                }
            } else if let Some(c) = {
                let mut hf = quu;
                for j in 0..4 {
                    if !free[j] {
                        for r in 0..4 {
                            hf[(j, r)] = 0.0;
                            hf[(r, j)] = 0.0;
                        }
                        hf[(j, j)] = 1.0;
                    }
                }
                hf.cholesky()
            } {
                let mut rhs = -qux;
                for (j, f) in free.iter().enumerate() {
                    if !f {
                        rhs.row_mut(j).fill(0.0);
                    }
                }
                kk = c.solve(&rhs);
            }
            self.k[i] = d;
            self.kk[i] = kk;
            // V(z) = Qzz + Kᵀ Quu K + Kᵀ Qux + Quxᵀ K, vz = qz + Kᵀ Quu d + Kᵀ qu + Quxᵀ d.
            if free.iter().all(|f| *f) {
                // d and K solve Quu d = −qu, Quu K = −Qux exactly: the update simplifies.
                vzz = qzz + qux.transpose() * kk;
                vz = qz + qux.transpose() * d;
            } else {
                vzz = qzz + kk.transpose() * quu * kk + kk.transpose() * qux + qux.transpose() * kk;
                vz = qz + kk.transpose() * (quu * d) + kk.transpose() * qu + qux.transpose() * d;
            }
            vzz = 0.5 * (vzz + vzz.transpose());
            if i > 0 {
                for j in 0..3 {
                    vzz[(j, j)] += self.lh[i][j];
                    vz[j] += self.lg[i][j];
                }
            }
        }
        kkt
    }

    pub fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        let t0 = clock();
        let n = ocp.horizon();
        let ctx = ocp.context(v);
        let m = Model::new(v, t, &ctx);
        // Warm start: the previous solution shifted, clipped to today's bounds.
        for i in 0..n {
            let mut u = if self.last_n > 1 {
                self.un[(i + 1).min(self.last_n - 1)]
            } else {
                Vector4::from(ocp.u_prev)
            };
            ocp.clip(&mut u);
            self.u[i] = u;
        }
        let mut st = Status::default();
        // Curvature: shifted from the previous solve when warm, else evaluated now.
        let warm = self.last_n > 1;
        if warm {
            for i in 0..n {
                self.fuu[i] = self.fuu[(i + 1).min(self.last_n - 1)];
            }
        }
        let mut cost = self.rollout(ocp, &m, None, !warm);
        st.passes = 1;
        loop {
            let kkt = self.backward(ocp);
            st.residual = kkt;

            if kkt <= self.settings.tol * (1.0 + cost) {
                st.converged = true;
                break;
            }
            if st.iterations >= self.settings.max_iter || clock() - t0 > self.settings.max_time {
                break;
            }
            st.iterations += 1;
            // Forward pass with feedback, backtracking on the cost.
            let (u0, x0) = (self.u, self.x);
            let (fx0, fu0) = (self.fx, self.fu);
            let mut accepted = false;
            let mut alpha = 1.0;
            for _ in 0..8 {
                let c = self.rollout(ocp, &m, Some((alpha, &u0, &x0)), true);
                st.passes += 1;
                if c < cost || (c - cost).abs() <= 1e-14 * cost.abs().max(1.0) {
                    cost = c;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                self.u = u0;
                self.x = x0;
                self.fx = fx0;
                self.fu = fu0;
                break;
            }
        }
        st.cost = cost;
        if !st.converged {
            st.fallback = true;
            self.fallbacks += 1;
        }
        self.un[..n].copy_from_slice(&self.u[..n]);
        self.xn[..=n].copy_from_slice(&self.x[..=n]);
        self.last_n = n;
        st.solve_time = clock() - t0;
        st
    }
}

impl super::UpperSolver for NewtonSolver {
    fn name(&self) -> &'static str {
        "pmp-newton"
    }

    fn reset(&mut self) {
        NewtonSolver::reset(self);
    }

    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        NewtonSolver::solve(self, ocp, v, t, clock)
    }

    fn inputs(&self) -> &[Vector4<f64>] {
        &self.u[..self.last_n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::upper::tests::instance;

    #[test]
    fn newton_converges_on_the_test_instance() {
        let p = Params::default();
        let ocp = instance();
        let mut s = NewtonSolver::default();
        let st = s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
        assert!(st.converged, "{st:?}");
        // Warm-started (the previous solution shifted) it needs fewer iterations.
        let again = s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
        assert!(again.converged && again.iterations <= st.iterations, "{again:?}");
    }
}
