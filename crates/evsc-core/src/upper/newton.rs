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
//! Convergence is judged on the true projected gradient of J (the adjoint recursion on the stored
//! Jacobians, cheap), so the Riccati sweep runs only when a step is to be taken.
//!
//! Warm start (same horizon as the previous solve): the first step is taken about the previous
//! solution shifted by one stage — its Jacobians and slip curvature reused, the stage costs'
//! derivatives recomputed for this instance's references — and the feedback of the rollout
//! absorbs the new initial state. That rollout is the first trajectory evaluated on this instance;
//! most solves are converged there. One solve then costs one Riccati sweep, N linearizations with
//! the analytic slip curvature ([`Model::linearize_with_slip_curvature`]) and one adjoint pass;
//! every further iteration a sweep and N linearizations per trial step. Linear in N. No heap.

use super::pmp::{Settings, Status};
use super::{Ocp, MAX_HORIZON};
use crate::inplace::fill;
use crate::params::{Tire, Vehicle};
use crate::vehicle::three_dof::Model;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use nalgebra::{Matrix3, Matrix3x4, Matrix4, SMatrix, SVector, Vector3, Vector4};

type M7 = SMatrix<f64, 7, 7>;
type M47 = SMatrix<f64, 4, 7>;
type V7 = SVector<f64, 7>;

/// The Newton/Riccati solver with its workspace and warm start. The solve works in this
/// workspace alone: no trajectory-sized array on the stack.
#[derive(Clone, Debug)]
pub struct NewtonSolver {
    pub settings: Settings,
    /// The current trajectory; after a solve its solution (the next warm start).
    u: [Vector4<f64>; MAX_HORIZON],
    x: [Vector3<f64>; MAX_HORIZON + 1],
    /// The nominal trajectory of a Newton step: the rollout's feedback is about it, and it is put
    /// back when no trial step is accepted.
    un: [Vector4<f64>; MAX_HORIZON],
    xn: [Vector3<f64>; MAX_HORIZON + 1],
    fx: [Matrix3<f64>; MAX_HORIZON],
    fu: [Matrix3x4<f64>; MAX_HORIZON],
    /// ∂²f/∂κ_i² (column i; each slip ratio acts on its own wheel only).
    fuu: [Matrix3x4<f64>; MAX_HORIZON],
    /// Gradient and Hessian diagonal of ℓ at x(i), from the rollout: only their entries that
    /// vary ([`Ocp::stage2_at`]: ∂ℓ/∂Vx = 0, ∂²ℓ/∂Vx² = 0, ∂²ℓ/∂γ² = 2Γγ), see [`NewtonSolver::grad`].
    lg: [[f64; 2]; MAX_HORIZON + 1],
    lh: [f64; MAX_HORIZON + 1],
    k: [Vector4<f64>; MAX_HORIZON],
    kk: [M47; MAX_HORIZON],
    last_n: usize,
    pub fallbacks: u64,
}

impl Default for NewtonSolver {
    fn default() -> Self {
        NewtonSolver::new(NewtonSolver::default_settings())
    }
}

impl NewtonSolver {
    /// The default solver with the iteration and time caps of `upper.max_iter` / `upper.max_time`.
    pub fn from_params(p: &crate::params::Params) -> Self {
        NewtonSolver::new(NewtonSolver::params_settings(p))
    }

    /// `settings.tol`: converged when the largest projected-gradient component of J is below
    /// it, relative to 1 + J.
    pub fn new(settings: Settings) -> Self {
        crate::inplace::by_value(|slot| NewtonSolver::new_in(slot, settings))
    }

    /// [`NewtonSolver::new`] built where it is to live (a static, say): the workspace is written
    /// in place, element by element, and never passes through the stack.
    pub fn new_in(slot: &mut MaybeUninit<Self>, settings: Settings) -> &mut Self {
        let s = slot.as_mut_ptr();
        // SAFETY: `s` points to the slot, valid for writes; every field is written (as `new`
        // sets it) before the slot is taken as initialized.
        #[allow(unsafe_code)]
        unsafe {
            addr_of_mut!((*s).settings).write(settings);
            fill(addr_of_mut!((*s).u), Vector4::zeros());
            fill(addr_of_mut!((*s).x), Vector3::zeros());
            fill(addr_of_mut!((*s).un), Vector4::zeros());
            fill(addr_of_mut!((*s).xn), Vector3::zeros());
            fill(addr_of_mut!((*s).fx), Matrix3::zeros());
            fill(addr_of_mut!((*s).fu), Matrix3x4::zeros());
            fill(addr_of_mut!((*s).fuu), Matrix3x4::zeros());
            fill(addr_of_mut!((*s).lg), [0.0; 2]);
            fill(addr_of_mut!((*s).lh), 0.0);
            fill(addr_of_mut!((*s).k), Vector4::zeros());
            fill(addr_of_mut!((*s).kk), M47::zeros());
            addr_of_mut!((*s).last_n).write(0);
            addr_of_mut!((*s).fallbacks).write(0);
            slot.assume_init_mut()
        }
    }

    /// [`NewtonSolver::from_params`] built in place ([`NewtonSolver::new_in`]).
    pub fn from_params_in<'a>(slot: &'a mut MaybeUninit<Self>, p: &crate::params::Params) -> &'a mut Self {
        NewtonSolver::new_in(slot, NewtonSolver::params_settings(p))
    }

    /// The settings of [`NewtonSolver::default`].
    fn default_settings() -> Settings {
        Settings { tol: 5e-3, max_iter: 20, ..Settings::default() }
    }

    /// The default settings with the caps of `upper.max_iter` / `upper.max_time`.
    fn params_settings(p: &crate::params::Params) -> Settings {
        Settings { max_iter: p.upper.max_iter as u32, max_time: p.upper.max_time, ..Self::default_settings() }
    }

    pub fn reset(&mut self) {
        self.last_n = 0;
    }

    pub fn inputs(&self, n: usize) -> &[Vector4<f64>] {
        &self.u[..n.min(MAX_HORIZON)]
    }

    /// Rollout (into `x`, Jacobians stored); returns the cost. With `step = Some(α)` the inputs
    /// come from the Newton step with feedback about the nominal (u0, x0) = (`un`, `xn`):
    /// `u(i) = clip(u0(i) + α d(i) + K(i) [x(i) − x0(i); u(i−1) − u0(i−1)])`; with `None` they
    /// are `u` as it is. The second slip derivatives are evaluated with the Jacobians, at every
    /// trial point.
    fn rollout(&mut self, ocp: &Ocp, m: &Model<'_>, step: Option<f64>) -> f64 {
        let n = ocp.horizon();
        let scale = ocp.barrier_scale();
        let mut before = Vector4::from(ocp.u_prev);
        self.x[0] = Vector3::from(ocp.x0);
        let mut cost = 0.0;
        for i in 0..n {
            if let Some(alpha) = step {
                let (u0, x0) = (&self.un, &self.xn);
                let mut dz = V7::zeros();
                dz.fixed_view_mut::<3, 1>(0, 0).copy_from(&(self.x[i] - x0[i]));
                if i > 0 {
                    dz.fixed_view_mut::<4, 1>(3, 0).copy_from(&(self.u[i - 1] - u0[i - 1]));
                }
                let mut u = u0[i] + alpha * self.k[i] + self.kk[i] * dz;
                ocp.clip(&mut u);
                self.u[i] = u;
            }
            let (lin, fuu) = m.linearize_with_slip_curvature(&self.x[i], &self.u[i]);
            self.fuu[i] = fuu;
            self.fx[i] = lin.fx;
            self.fu[i] = lin.fu;
            self.x[i + 1] = self.x[i] + ocp.ts * lin.f;
            let (l, g, h) = ocp.stage2_at(&self.x[i + 1], scale);
            self.keep_stage(ocp, i + 1, &g, &h);
            cost += ocp.input_cost(&self.u[i], &before) + l;
            before = self.u[i];
        }
        cost
    }

    /// The previous solution (same horizon) moved one step ahead as the nominal trajectory: inputs
    /// clipped to today's bounds, states, the model's Jacobians and curvature; the stage costs'
    /// derivatives recomputed for today's references.
    fn shift(&mut self, ocp: &Ocp) {
        let n = ocp.horizon();
        // In place, forward: stage i takes stage i + 1's, not yet overwritten.
        for i in 0..n {
            let j = (i + 1).min(n - 1);
            let mut u = self.u[j];
            ocp.clip(&mut u);
            self.u[i] = u;
            self.fx[i] = self.fx[j];
            self.fu[i] = self.fu[j];
            self.fuu[i] = self.fuu[j];
        }
        for i in 0..=n {
            self.x[i] = self.x[(i + 1).min(n)];
        }
        let scale = ocp.barrier_scale();
        for i in 1..=n {
            let (_, g, h) = ocp.stage2_at(&self.x[i], scale);
            self.keep_stage(ocp, i, &g, &h);
        }
    }

    /// Keeps ℓ's gradient `g` and Hessian diagonal `h` at x(i) by their varying entries.
    fn keep_stage(&mut self, ocp: &Ocp, i: usize, g: &Vector3<f64>, h: &Vector3<f64>) {
        self.lg[i] = [g[1], g[2]];
        self.lh[i] = h[1];
        let bits = |v: Vector3<f64>| v.map(f64::to_bits);
        debug_assert!(bits(*g) == bits(self.grad(i)) && bits(*h) == bits(self.hess(ocp, i)));
    }

    /// ∇ℓ at x(i), as [`Ocp::stage2_at`] gave it.
    fn grad(&self, i: usize) -> Vector3<f64> {
        Vector3::new(0.0, self.lg[i][0], self.lg[i][1])
    }

    /// ℓ's Hessian diagonal at x(i), as [`Ocp::stage2_at`] gave it (the same expression for Γγ's).
    fn hess(&self, ocp: &Ocp, i: usize) -> Vector3<f64> {
        Vector3::new(0.0, self.lh[i], 2.0 * ocp.weights.gamma_r)
    }

    /// The current trajectory (`u`, `x` over horizon `n`) kept as the nominal (`un`, `xn`).
    fn keep_nominal(&mut self, n: usize) {
        self.un[..n].copy_from_slice(&self.u[..n]);
        self.xn[..=n].copy_from_slice(&self.x[..=n]);
    }

    /// One backward Riccati sweep about the current trajectory (after a solve: its solution) —
    /// what a Newton iteration costs beside its rollout, for the benchmark of the iteration's
    /// lower bound. The gains it leaves are not used again.
    pub fn sweep(&mut self, ocp: &Ocp) {
        self.backward(ocp)
    }

    /// The largest component of ∂J/∂u not held by an active bound (the KKT residual of the
    /// current inputs), by the adjoint recursion on the stored Jacobians.
    fn projected_gradient(&self, ocp: &Ocp) -> f64 {
        let n = ocp.horizon();
        let mut kkt: f64 = 0.0;
        let mut lam = Vector3::zeros(); // λ(i+1) while handling step i
        for i in (0..n).rev() {
            lam += self.grad(i + 1);
            let g = ocp.input_gradient(&self.u[..n], i, ocp.ts * self.fu[i].transpose() * lam);
            for j in 0..4 {
                let at_lo = self.u[i][j] <= ocp.u_low[j] + 1e-12 && g[j] > 0.0;
                let at_hi = self.u[i][j] >= ocp.u_up[j] - 1e-12 && g[j] < 0.0;
                if !(at_lo || at_hi) {
                    kkt = kkt.max(g[j].abs());
                }
            }
            lam += ocp.ts * self.fx[i].transpose() * lam;
        }
        kkt
    }

    /// Backward Riccati sweep about the current trajectory; fills the gains.
    fn backward(&mut self, ocp: &Ocp) {
        let n = ocp.horizon();
        let w = ocp.weights;
        let ts = ocp.ts;
        // Value function in z = [δx; δu_prev]: V(z) = ½ zᵀ Vzz z + vzᵀ z.
        let (hn, gn) = (Matrix3::from_diagonal(&self.hess(ocp, n)), self.grad(n));
        let mut vzz = M7::zeros();
        let mut vz = V7::zeros();
        vzz.fixed_view_mut::<3, 3>(0, 0).copy_from(&hn);
        vz.fixed_view_mut::<3, 1>(0, 0).copy_from(&gn);
        let rate = 2.0 * w.gamma_du;
        for i in (0..n).rev() {
            let a = Matrix3::identity() + ts * self.fx[i];
            let b = ts * self.fu[i];
            let before = if i == 0 { Vector4::from(ocp.u_prev) } else { self.u[i - 1] };
            let e = self.u[i] - before;
            // Next-state blocks: x' = A δx + B δu, u_prev' = δu.
            let vxx: Matrix3<f64> = vzz.fixed_view::<3, 3>(0, 0).into_owned();
            let vxu: Matrix3x4<f64> = vzz.fixed_view::<3, 4>(0, 3).into_owned();
            let vuu: Matrix4<f64> = vzz.fixed_view::<4, 4>(3, 3).into_owned();
            let vx: Vector3<f64> = vz.fixed_view::<3, 1>(0, 0).into_owned();
            let vu: Vector4<f64> = vz.fixed_view::<4, 1>(3, 0).into_owned();
            // Q over (z = [δx; δu_prev], δu). W = Vxx B + Vxu: Quu = c I + Bᵀ W + Vxuᵀ B + Vuu,
            // Qux = [Wᵀ A | −2Γdu I].
            let wm = vxx * b + vxu;
            let qu = 2.0 * w.gamma_u * (self.u[i] - Vector4::from(ocp.u_nominal))
                + rate * e
                + b.transpose() * vx
                + vu;
            // λᵀ ∂²F/∂u² (diagonal), with the value gradient as the costate; floored so that the
            // stage stays convex in u.
            let curv = (ts * self.fuu[i]).transpose() * vx;
            let mut quu = b.transpose() * wm + vxu.transpose() * b + vuu;
            for j in 0..4 {
                quu[(j, j)] += 2.0 * (w.gamma_u + w.gamma_du) + curv[j].max(-(w.gamma_u + w.gamma_du));
            }
            let qux_x: SMatrix<f64, 4, 3> = wm.transpose() * a;
            // Box QP min ½ dᵀ Quu d + quᵀ d, lo ≤ d ≤ hi, by active-set iterations; the factor of
            // the last free set's Hessian is kept for the gains. Each pass that changes the set
            // clamps at least one more of the four components, so the fifth cannot: it settles.
            let lo = Vector4::from(ocp.u_low) - self.u[i];
            let hi = Vector4::from(ocp.u_up) - self.u[i];
            let mut free = [true; 4];
            let mut d: Vector4<f64> = Vector4::zeros();
            let mut factor = None;
            for _ in 0..5 {
                let (h, g) = reduced(&quu, &qu, &free, &d);
                factor = ldl4(&h);
                let sol = factor.as_ref().map_or(d, |l| solve4(l, &(-g)));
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
            // K = −Quu_F⁻¹ Qux on the free rows, zero on the clamped ones.
            let mut kk = M47::zeros();
            if let Some(l) = &factor {
                for c in 0..7 {
                    // The columns of δu_prev have a right-hand side only on their own free row
                    // (and none at the first stage): a zero one solves to the zero column.
                    if c >= 3 && !(i > 0 && free[c - 3]) {
                        continue;
                    }
                    let mut rhs = Vector4::zeros();
                    for j in 0..4 {
                        if free[j] {
                            rhs[j] = if c < 3 {
                                -qux_x[(j, c)]
                            } else if i > 0 && c - 3 == j {
                                rate
                            } else {
                                0.0
                            };
                        }
                    }
                    kk.set_column(c, &solve4(l, &rhs));
                }
            }
            self.k[i] = d;
            self.kk[i] = kk;
            let mut qux = M47::zeros();
            qux.fixed_view_mut::<4, 3>(0, 0).copy_from(&qux_x);
            if i > 0 {
                for j in 0..4 {
                    qux[(j, 3 + j)] = -rate;
                }
            }
            // V(z) = Qzz + Kᵀ Quu K + Kᵀ Qux + Quxᵀ K, vz = qz + Kᵀ Quu d + Kᵀ qu + Quxᵀ d. On the
            // free rows Quu K = −Qux and Quu d = −qu, and K, d's rows are zero on the clamped
            // ones (K) or irrelevant to Kᵀ (d): both reduce to their last terms (with K = 0 when
            // the factorization failed, too).
            let mut qzz = M7::zeros();
            qzz.fixed_view_mut::<3, 3>(0, 0).copy_from(&(a.transpose() * vxx * a));
            let mut qz = V7::zeros();
            qz.fixed_view_mut::<3, 1>(0, 0).copy_from(&(a.transpose() * vx));
            if i > 0 {
                for j in 0..4 {
                    qzz[(3 + j, 3 + j)] = rate;
                    qz[3 + j] = -rate * e[j];
                }
            }
            vzz = qzz + qux_t_kk(&qux_x, &kk, rate, i > 0);
            vz = qz + qux.transpose() * d;
            vzz = 0.5 * (vzz + vzz.transpose());
            if i > 0 {
                let (h, g) = (self.hess(ocp, i), self.grad(i));
                for j in 0..3 {
                    vzz[(j, j)] += h[j];
                    vz[j] += g[j];
                }
            }
        }
    }

    pub fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        let t0 = clock();
        let n = ocp.horizon();
        let ctx = ocp.context(v);
        let m = Model::new(v, t, &ctx);
        let mut st = Status::default();
        let mut cost = if self.last_n == n && n > 1 {
            // Warm: the first Newton step is taken on the previous solution shifted by one step
            // (its linearizations, re-costed for this instance), with the feedback absorbing the
            // new initial state; its rollout is the first trajectory of this instance.
            self.shift(ocp);
            self.backward(ocp);
            self.keep_nominal(n);
            st.iterations = 1;
            self.rollout(ocp, &m, Some(1.0))
        } else {
            // The last solution (`u` over the last horizon) as the nominal, shifted into `u`.
            let last = self.last_n;
            self.un[..last].copy_from_slice(&self.u[..last]);
            ocp.shifted_inputs(&self.un[..last], &mut self.u[..n]);
            self.rollout(ocp, &m, None)
        };
        st.passes = 1;
        loop {
            // The true projected gradient (adjoint recursion, cheap) decides convergence; the
            // Riccati sweep runs only when a step is to be taken.
            let kkt = self.projected_gradient(ocp);
            st.residual = kkt;
            if kkt <= self.settings.tol * (1.0 + cost) {
                st.converged = true;
                break;
            }
            let late = self.settings.max_time > 0.0 && clock() - t0 > self.settings.max_time;
            if st.iterations >= self.settings.max_iter || late {
                break;
            }
            self.backward(ocp);
            st.iterations += 1;
            // Forward pass with feedback, backtracking on the cost; what a rejected trial
            // overwrites is put back.
            self.keep_nominal(n);
            let mut accepted = false;
            let mut alpha = 1.0;
            for _ in 0..8 {
                let c = self.rollout(ocp, &m, Some(alpha));
                st.passes += 1;
                if c < cost || (c - cost).abs() <= 1e-14 * cost.abs().max(1.0) {
                    cost = c;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                // The nominal back: its inputs, and by their rollout (the one that made them the
                // current trajectory, repeated: the same bits) its states, Jacobians and costs.
                self.u[..n].copy_from_slice(&self.un[..n]);
                let again = self.rollout(ocp, &m, None);
                debug_assert_eq!(again.to_bits(), cost.to_bits());
                break;
            }
        }
        st.cost = cost;
        if !st.converged {
            st.fallback = true;
            self.fallbacks += 1;
        }
        self.last_n = n;
        st.solve_time = clock() - t0;
        st
    }
}

/// `Quxᵀ K` for `Qux = [Qux_x | −2Γdu I]` (the identity block only after the first stage) by
/// blocks: the products with Qux's zeros left out, the sums in nalgebra's order. Bit for bit
/// `Quxᵀ * K` once added to Qzz: a zero product only adds to Qzz's +0 or 2Γdu there.
#[inline]
fn qux_t_kk(qux_x: &SMatrix<f64, 4, 3>, kk: &M47, rate: f64, rate_block: bool) -> M7 {
    let mut p = M7::zeros();
    for c in 0..7 {
        for r in 0..3 {
            let mut s = qux_x[(0, r)] * kk[(0, c)];
            for j in 1..4 {
                s += qux_x[(j, r)] * kk[(j, c)];
            }
            p[(r, c)] = s;
        }
        if rate_block {
            for j in 0..4 {
                p[(3 + j, c)] = -rate * kk[(j, c)];
            }
        }
    }
    p
}

/// The box QP's system on the free set: clamped components fixed at `d`, their rows and columns
/// replaced by the identity, their effect folded into the gradient.
fn reduced(
    quu: &Matrix4<f64>,
    qu: &Vector4<f64>,
    free: &[bool; 4],
    d: &Vector4<f64>,
) -> (Matrix4<f64>, Vector4<f64>) {
    let mut h = *quu;
    let mut g = *qu;
    for j in 0..4 {
        if !free[j] {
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
    (h, g)
}

/// LDLᵀ factor of a symmetric 4×4 matrix — the unit lower triangle L and the reciprocals of D —,
/// `None` unless it is positive definite. No square roots: the sweep is one chain of dependent
/// stages, and a Cholesky factor's square root and division per column were most of its latency.
#[inline]
fn ldl4(a: &Matrix4<f64>) -> Option<(Matrix4<f64>, Vector4<f64>)> {
    let mut l = Matrix4::identity();
    let mut d = Vector4::zeros();
    let mut inv = Vector4::zeros();
    for j in 0..4 {
        // l[(j, k)] d[k], reused by the column below.
        let mut ld = [0.0; 4];
        let mut djj = a[(j, j)];
        for k in 0..j {
            ld[k] = l[(j, k)] * d[k];
            djj -= l[(j, k)] * ld[k];
        }
        // Not positive (or NaN): not positive definite.
        if djj.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
            return None;
        }
        d[j] = djj;
        inv[j] = 1.0 / djj;
        for r in j + 1..4 {
            let mut s = a[(r, j)];
            for k in 0..j {
                s -= l[(r, k)] * ld[k];
            }
            l[(r, j)] = s * inv[j];
        }
    }
    Some((l, inv))
}

/// Solves `L D Lᵀ x = b` with the factor from [`ldl4`].
#[inline]
fn solve4((l, inv): &(Matrix4<f64>, Vector4<f64>), b: &Vector4<f64>) -> Vector4<f64> {
    let mut y = *b;
    for r in 1..4 {
        for k in 0..r {
            y[r] -= l[(r, k)] * y[k];
        }
    }
    for r in 0..4 {
        y[r] *= inv[r];
    }
    for r in (0..3).rev() {
        for k in r + 1..4 {
            y[r] -= l[(k, r)] * y[k];
        }
    }
    y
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
    fn the_ldl_factor_solves_a_positive_definite_system_and_refuses_an_indefinite_one() {
        // A symmetric positive definite matrix of the sweep's kind (a dominant diagonal and
        // couplings of both signs), and a right-hand side.
        let a =
            Matrix4::new(4.0, 1.2, -0.7, 0.3, 1.2, 3.0, 0.4, -0.9, -0.7, 0.4, 2.5, 0.6, 0.3, -0.9, 0.6, 1.8);
        let b = Vector4::new(1.0, -2.0, 0.5, 3.0);
        let f = ldl4(&a).expect("positive definite");
        let (l, inv) = &f;
        // L D Lᵀ = A, L unit lower triangular.
        let d = Matrix4::from_diagonal(&inv.map(|x| 1.0 / x));
        assert!((l * d * l.transpose() - a).abs().max() < 1e-12);
        assert!((0..4).all(|i| l[(i, i)] == 1.0 && (i + 1..4).all(|j| l[(i, j)] == 0.0)));
        // The solve against nalgebra's Cholesky and the residual.
        let x = solve4(&f, &b);
        let reference = a.cholesky().unwrap().solve(&b);
        assert!((x - reference).abs().max() < 1e-12, "{x} vs {reference}");
        assert!((a * x - b).abs().max() < 1e-12);
        // Indefinite (a negative pivot) and NaN: no factor.
        let mut bad = a;
        bad[(2, 2)] = -1.0;
        assert!(ldl4(&bad).is_none());
        bad[(2, 2)] = f64::NAN;
        assert!(ldl4(&bad).is_none());
    }

    #[test]
    fn a_warm_start_after_a_jump_of_the_state_reaches_the_cold_starts_optimum() {
        let p = Params::default();
        let ocp = instance();
        let mut warm = NewtonSolver::default();
        assert!(warm.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0).converged);
        // The next instance far from the shifted prediction: sideslip, yaw rate and reference
        // jump (a gust, a new steering input).
        let mut next = ocp;
        next.x0 = [ocp.x0[0] - 0.5, ocp.x0[1] + 0.6, ocp.x0[2] - 0.15];
        next.gamma_ref = -0.1;
        next.delta = -0.02;
        let w = warm.solve(&next, &p.vehicle, &p.tire, &|| 0.0);
        let c = NewtonSolver::default().solve(&next, &p.vehicle, &p.tire, &|| 0.0);
        assert!(w.converged && c.converged, "{w:?} {c:?}");
        assert!((w.cost - c.cost).abs() <= 1e-3 * c.cost.abs(), "warm {} vs cold {}", w.cost, c.cost);
        // And its cost is the cost of its inputs.
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let j = crate::upper::evaluate(&next, &p.vehicle, &p.tire, warm.inputs(next.horizon), None, &mut xs);
        assert!((j - w.cost).abs() <= 1e-9 * j.abs());
    }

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
