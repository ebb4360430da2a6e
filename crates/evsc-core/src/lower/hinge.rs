//! The lower layer's wheel QP solved on its own structure, in a few microseconds.
//!
//! Each slack ρ(k) appears only in its own two slip rows and in Γρ ρ(k)², and its upper bound
//! ρmax never binds (it is set wide enough for any torque), so at the optimum
//! ρ(k) = max(0, |κ(k)| − κup). Putting that in leaves a problem in the torques v = ΔT/ΔTmax alone:
//!
//! ```text
//! min J(v) = Σ_k Γκ (κ(k) − κ̃(k))² + ΓT v(k)² + Γρ max(0, |κ(k)| − κup)²    s.t. |v(k)| ≤ 1
//! κ(k) = κfree(k) + Σ_{j≤k} h(k−j) v(j)
//! ```
//!
//! — convex, once differentiable and piecewise quadratic (a squared hinge per slip limit), with
//! n ≤ 10 variables in a box. [`HingeNewton`] minimizes it by projected Newton steps (Bertsekas
//! 1982): Newton on the variables off their bounds with the hinges' current pieces, a gradient
//! step on those held at a bound, a backtracking search along the projection arc. On a piecewise
//! quadratic the step is exact once the pieces and bounds are the optimum's, so it ends in a few
//! iterations at machine precision; the tests check it against the dense QP solved by
//! [`DenseIpm`] and by Clarabel. Should it not converge, it solves that wheel's dense QP with
//! [`DenseIpm`] instead.

// The horizon's convolutions read as the sums over k and j they are.
#![allow(clippy::needless_range_loop)]

use super::ipm::DenseIpm;
use super::{to_dense, DenseQp, QpError, QpSolver, WheelQp, MAX_CONS, MAX_LOWER_HORIZON, MAX_VARS};
use crate::inplace;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

const N: usize = MAX_LOWER_HORIZON;

/// Settings of [`HingeNewton`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HingeSettings {
    /// Iteration cap (a wheel typically takes 2–5).
    pub max_iter: u32,
    /// Stop when the projected gradient, relative to the cost's curvature, is below this.
    pub tol: f64,
}

impl Default for HingeSettings {
    fn default() -> Self {
        HingeSettings { max_iter: 50, tol: 1e-12 }
    }
}

/// The structured solver of the lower layer's wheel problems (see the module's text); as a
/// [`QpSolver`] on a general dense QP it is [`DenseIpm`].
#[derive(Clone, Debug, Default)]
pub struct HingeNewton {
    pub settings: HingeSettings,
    ipm: DenseIpm,
    /// The dense QP of a wheel that needs the fallback.
    dense: DenseQp,
    /// Wheels solved by the fallback since the solver was made (for tests and benches).
    pub fallbacks: u32,
}

impl HingeNewton {
    pub fn new(settings: HingeSettings) -> Self {
        HingeNewton { settings, ..HingeNewton::default() }
    }

    /// [`HingeNewton::default`] built where it is to live ([`crate::inplace`]): the fallback's
    /// dense QP is written in place.
    pub fn default_in(slot: &mut MaybeUninit<Self>) -> &mut Self {
        let s = slot.as_mut_ptr();
        // SAFETY: `s` points to the slot, valid for writes; every field is written (as `default`
        // sets it) before the slot is taken as initialized.
        #[allow(unsafe_code)]
        unsafe {
            addr_of_mut!((*s).settings).write(HingeSettings::default());
            addr_of_mut!((*s).ipm).write(DenseIpm::default());
            inplace::build_field(addr_of_mut!((*s).dense), DenseQp::default_in);
            addr_of_mut!((*s).fallbacks).write(0);
            slot.assume_init_mut()
        }
    }
}

/// κ(k) for the torques `v`.
fn slips(w: &WheelQp, v: &[f64; N], kappa: &mut [f64; N]) {
    for k in 0..w.n {
        let mut x = w.kfree[k];
        for j in 0..=k {
            x += w.h[k - j] * v[j];
        }
        kappa[k] = x;
    }
}

/// How far beyond its limit a slip is (0 within it).
fn excess(w: &WheelQp, kappa: f64) -> f64 {
    if kappa > w.slip_limit {
        kappa - w.slip_limit
    } else if kappa < -w.slip_limit {
        kappa + w.slip_limit
    } else {
        0.0
    }
}

/// J(v) (without the constant the QP leaves out).
fn cost(w: &WheelQp, v: &[f64; N]) -> f64 {
    let mut kappa = [0.0; N];
    slips(w, v, &mut kappa);
    (0..w.n)
        .map(|k| {
            let e = kappa[k] - w.slip_ref[k];
            let r = excess(w, kappa[k]);
            w.gamma_kappa * e * e + w.gamma_t * v[k] * v[k] + w.gamma_rho * r * r
        })
        .sum()
}

/// The gradient of J and its Hessian on the hinges' current pieces.
fn gradient_hessian(w: &WheelQp, v: &[f64; N], g: &mut [f64; N], hess: &mut [[f64; N]; N]) {
    let n = w.n;
    let mut kappa = [0.0; N];
    slips(w, v, &mut kappa);
    for j in 0..n {
        g[j] = 2.0 * w.gamma_t * v[j];
        hess[j][..n].fill(0.0);
        hess[j][j] = 2.0 * w.gamma_t;
    }
    for k in 0..n {
        let r = excess(w, kappa[k]);
        // ∂/∂κ(k) of the row's terms, and their curvature on this piece.
        let dk = 2.0 * w.gamma_kappa * (kappa[k] - w.slip_ref[k]) + 2.0 * w.gamma_rho * r;
        let ck = 2.0 * w.gamma_kappa + if r != 0.0 { 2.0 * w.gamma_rho } else { 0.0 };
        for i in 0..=k {
            let ci = w.h[k - i];
            g[i] += ci * dk;
            for j in 0..=k {
                hess[i][j] += ck * ci * w.h[k - j];
            }
        }
    }
}

/// Solves H_FF d_F = r_F in place on the `free` variables by Cholesky; false if H_FF is not
/// positive definite (it always is: ΓT > 0 on the diagonal).
fn solve_free(h: &[[f64; N]; N], free: &[bool; N], n: usize, r: &mut [f64; N]) -> bool {
    let mut idx = [0usize; N];
    let mut m = 0;
    for i in 0..n {
        if free[i] {
            idx[m] = i;
            m += 1;
        }
    }
    let mut l = [[0.0; N]; N];
    for a in 0..m {
        for b in 0..=a {
            let mut s = h[idx[a]][idx[b]];
            for c in 0..b {
                s -= l[a][c] * l[b][c];
            }
            if a == b {
                if s <= 0.0 || !s.is_finite() {
                    return false;
                }
                l[a][a] = libm::sqrt(s);
            } else {
                l[a][b] = s / l[b][b];
            }
        }
    }
    let mut y = [0.0; N];
    for a in 0..m {
        let mut s = r[idx[a]];
        for c in 0..a {
            s -= l[a][c] * y[c];
        }
        y[a] = s / l[a][a];
    }
    for a in (0..m).rev() {
        let mut s = y[a];
        for c in a + 1..m {
            s -= l[c][a] * y[c];
        }
        y[a] = s / l[a][a];
    }
    for a in 0..m {
        r[idx[a]] = y[a];
    }
    true
}

impl HingeNewton {
    /// Minimizes J over |v| ≤ 1 from `v` (a warm start, clipped into the box); returns the
    /// iterations, or `None` when it did not converge.
    pub fn minimize(&self, w: &WheelQp, v: &mut [f64; N]) -> Option<u32> {
        let n = w.n;
        // ΓT > 0 makes J strictly convex; NaN weights fail these checks too.
        let weights_ok = w.gamma_t > 0.0 && w.gamma_kappa >= 0.0 && w.gamma_rho >= 0.0;
        if n == 0 || n > N || !weights_ok {
            return None;
        }
        for x in v[..n].iter_mut() {
            *x = if x.is_finite() { x.clamp(-1.0, 1.0) } else { 0.0 };
        }
        // Never below what the scalar can resolve (an f32 build: 1e-12 is under its epsilon).
        let tol = self.settings.tol.max(super::TOL_FLOOR);
        let (mut g, mut hess) = ([0.0; N], [[0.0; N]; N]);
        let mut f = cost(w, v);
        for it in 0..self.settings.max_iter {
            gradient_hessian(w, v, &mut g, &mut hess);
            // Projected gradient: the first-order optimality measure on the box.
            let mut pg = 0.0f64;
            for j in 0..n {
                pg = pg.max(libm::fabs((v[j] - g[j]).clamp(-1.0, 1.0) - v[j]));
            }
            // Scaled by the curvature, so that tol is a precision of v.
            let curv = (0..n).fold(0.0f64, |m, j| m.max(hess[j][j]));
            if !pg.is_finite() {
                return None;
            }
            if pg <= tol * curv.max(1.0) {
                return Some(it);
            }
            // ε-active bounds: at (or within ε of) a bound with the gradient pushing out.
            let eps = pg.min(1e-3);
            let mut free = [false; N];
            let mut d = [0.0; N];
            for j in 0..n {
                let at_low = v[j] <= -1.0 + eps && g[j] > 0.0;
                let at_up = v[j] >= 1.0 - eps && g[j] < 0.0;
                free[j] = !(at_low || at_up);
                d[j] = -g[j];
            }
            if !solve_free(&hess, &free, n, &mut d) {
                return None;
            }
            for j in 0..n {
                if !free[j] {
                    d[j] = -g[j] / hess[j][j];
                }
            }
            // Backtracking along the projection arc with Bertsekas' sufficient decrease.
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                let mut trial = *v;
                for j in 0..n {
                    trial[j] = (v[j] + alpha * d[j]).clamp(-1.0, 1.0);
                }
                let mut decrease = 0.0;
                for j in 0..n {
                    decrease += if free[j] { -alpha * g[j] * d[j] } else { g[j] * (v[j] - trial[j]) };
                }
                let ft = cost(w, &trial);
                if ft <= f - 1e-4 * decrease || (ft <= f && decrease <= 1e-300) {
                    *v = trial;
                    f = ft;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                // No decrease left at machine precision: optimal if the gradient says so.
                return (pg <= 1e3 * tol * curv.max(1.0)).then_some(it);
            }
        }
        None
    }
}

impl QpSolver for HingeNewton {
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64], z: &mut [f64]) -> Result<u32, QpError> {
        self.ipm.solve(qp, x, z)
    }

    fn solve_wheel_qps(
        &mut self,
        wheels: &[WheelQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let mut out = [Ok(0); 4];
        for (i, w) in wheels.iter().enumerate() {
            // Warm start: the previous step's plan, one period on.
            let mut v = [0.0; N];
            for k in 0..w.n {
                v[k] = x[i][(k + 1).min(w.n - 1)];
            }
            out[i] = match self.minimize(w, &mut v) {
                Some(it) => {
                    x[i][..w.n].copy_from_slice(&v[..w.n]);
                    // The slacks the QP would give.
                    let mut kappa = [0.0; N];
                    slips(w, &v, &mut kappa);
                    for k in 0..w.n {
                        x[i][w.n + k] = libm::fabs(excess(w, kappa[k]));
                    }
                    Ok(it)
                }
                None => self.fallback(w, &mut x[i]),
            };
        }
        out
    }
}

impl HingeNewton {
    /// Wheel `w` by its dense QP with [`DenseIpm`]. Not inlined: its working arrays (a few KiB)
    /// are on the stack only when it runs, not in every call of the structured solve.
    #[inline(never)]
    fn fallback(&mut self, w: &WheelQp, x: &mut [f64; MAX_VARS]) -> Result<u32, QpError> {
        self.fallbacks += 1;
        to_dense(w, &mut self.dense);
        let mut zs = [0.0; MAX_CONS];
        self.ipm.solve(&self.dense, x, &mut zs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lower::{condense, LowerSettings, WheelProblem};
    use std::vec::Vec;

    fn settings() -> LowerSettings {
        LowerSettings::from_params(&crate::params::Params::default())
    }

    /// The dense QP's primal from the interior-point solver, tight.
    fn ipm_solution(w: &WheelQp) -> [f64; MAX_VARS] {
        let mut qp = DenseQp::default();
        to_dense(w, &mut qp);
        let mut ipm = DenseIpm::new(super::super::ipm::IpmSettings { max_iter: 100, tol: 1e-12 });
        let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        ipm.solve(&qp, &mut x, &mut z).unwrap();
        x
    }

    /// A spread of wheels: braking to driving, inside and beyond the slip limit, on and off the
    /// torque bounds, with and without the tire's slope and relaxation.
    fn wheels() -> Vec<WheelQp> {
        let mut out = Vec::new();
        let mut s = settings();
        for relaxation in [0.0, 0.15] {
            s.relaxation_length = relaxation;
            for w in WheelProblem::examples() {
                out.push(condense(&s, &w));
            }
            for (td, fx, slip, omega) in [
                (-900.0, -2500.0, -0.3, 50.0),
                (800.0, 2500.0, 0.25, 85.0),
                (-100.0, -300.0, 0.15, 66.0),
                (0.0, 0.0, 0.0, 67.74),
                (-400.0, -3800.0, -0.05, 60.0),
            ] {
                for stiffness in [0.0, 5.0e4] {
                    let w = WheelProblem {
                        omega,
                        vx_wheel: 21.0,
                        torque_driver: td,
                        fx,
                        stiffness,
                        slip_ref: core::array::from_fn(|k| slip * (1.0 - 0.1 * k as f64)),
                        slip_limit: 0.08,
                    };
                    out.push(condense(&s, &w));
                }
            }
        }
        out
    }

    #[test]
    fn the_structured_solution_is_the_dense_qps() {
        let solver = HingeNewton::default();
        let tmax = settings().torque_max;
        let mut bounds = 0;
        for (i, w) in wheels().iter().enumerate() {
            let mut v = [0.0; N];
            let it = solver.minimize(w, &mut v).unwrap_or_else(|| panic!("wheel {i} did not converge"));
            assert!(it <= 20, "wheel {i}: {it} iterations");
            let x = ipm_solution(w);
            for k in 0..w.n {
                let dt = (v[k] - x[k]).abs() * tmax;
                assert!(dt < 1e-6, "wheel {i} k {k}: {} vs {} ({dt} N·m)", v[k], x[k]);
            }
            bounds += v[..w.n].iter().filter(|x| x.abs() == 1.0).count();
            // From another start the same optimum (J is strictly convex: ΓT > 0).
            let mut u = [0.7; N];
            solver.minimize(w, &mut u).unwrap();
            assert!((0..w.n).all(|k| (u[k] - v[k]).abs() * tmax < 1e-9), "wheel {i}");
        }
        assert!(bounds > 0, "some wheels end on a torque bound");
    }

    #[test]
    fn its_gradient_is_the_costs() {
        for w in wheels() {
            let v: [f64; N] = core::array::from_fn(|k| 0.3 - 0.17 * k as f64);
            let (mut g, mut h) = ([0.0; N], [[0.0; N]; N]);
            gradient_hessian(&w, &v, &mut g, &mut h);
            for j in 0..w.n {
                let step = 1e-6;
                let (mut a, mut b) = (v, v);
                a[j] += step;
                b[j] -= step;
                let fd = (cost(&w, &a) - cost(&w, &b)) / (2.0 * step);
                assert!((fd - g[j]).abs() <= 1e-6 * (1.0 + g[j].abs()), "{fd} vs {}", g[j]);
            }
        }
    }

    #[test]
    fn the_slacks_and_the_fallback_are_the_qps() {
        let ws = wheels();
        let four: [WheelQp; 4] = core::array::from_fn(|i| ws[8 + i]);
        let mut solver = HingeNewton::default();
        let mut x = [[0.0; MAX_VARS]; 4];
        let r = solver.solve_wheel_qps(&four, &mut x);
        assert!(r.iter().all(|r| r.is_ok()) && solver.fallbacks == 0);
        for (i, w) in four.iter().enumerate() {
            let dense = ipm_solution(w);
            for k in 0..2 * w.n {
                assert!((x[i][k] - dense[k]).abs() < 1e-8, "wheel {i} x[{k}]: {} vs {}", x[i][k], dense[k]);
            }
        }
        // An iteration cap of zero: every wheel goes to the dense solver, with the same answer.
        let mut capped = HingeNewton::new(HingeSettings { max_iter: 0, ..HingeSettings::default() });
        let mut y = [[0.0; MAX_VARS]; 4];
        let r = capped.solve_wheel_qps(&four, &mut y);
        assert!(r.iter().all(|r| r.is_ok()) && capped.fallbacks == 4);
        for i in 0..4 {
            assert!((0..four[i].n).all(|k| (x[i][k] - y[i][k]).abs() < 1e-7));
        }
    }
}
