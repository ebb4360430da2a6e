//! # evsc-ipopt
//!
//! The reference optimum of the upper-layer OCP: the same discretized problem as the PMP solvers
//! (model, cost, bounds, from [`evsc_core::upper::evaluate`]) solved by IPOPT, two ways:
//!
//! * [`IpoptSolver`] (`ipopt`), IPOPT run well: the sparse multiple-shooting form (states as
//!   variables, the dynamics as equality constraints, [`ms`]), the exact Hessian of the Lagrangian
//!   (the tires differentiated twice in forward mode), warm-started primal and dual from the
//!   previous solution shifted by one step. The reference the benchmark's speed-ups are against.
//! * [`IpoptLbfgs`] (`ipopt-lbfgs`), single shooting: the 4N slip ratios are the variables, their
//!   bounds the only constraints, the gradient comes from the adjoint recursion and the Hessian is
//!   IPOPT's limited-memory quasi-Newton one. 14–25× slower; kept as a second row.
//!
//! IPOPT is reached through its small C interface (`IpStdCInterface.h`), linked only with the
//! `ipopt` feature; without it [`IpoptSolver::available`] is false and `solve` reports failure.

mod exact;
pub mod ms;

pub use exact::IpoptSolver;

use evsc_core::params::{Tire, Vehicle};
use evsc_core::upper::pmp::Status;
use evsc_core::upper::{Ocp, UpperSolver};
use nalgebra::Vector4;
#[cfg(feature = "ipopt")]
use {
    evsc_core::upper::{evaluate, MAX_HORIZON},
    nalgebra::Vector3,
};

/// IPOPT with the limited-memory Hessian on the single-shooting OCP, warm-started from the previous
/// solution shifted by one step.
pub struct IpoptLbfgs {
    /// Convergence tolerance (IPOPT's `tol`).
    pub tol: f64,
    pub max_iter: i32,
    u: Vec<Vector4<f64>>,
    last: Vec<Vector4<f64>>,
    pub fallbacks: u64,
}

impl Default for IpoptLbfgs {
    fn default() -> Self {
        IpoptLbfgs { tol: 1e-8, max_iter: 3000, u: Vec::new(), last: Vec::new(), fallbacks: 0 }
    }
}

impl IpoptLbfgs {
    /// True when IPOPT was linked in.
    pub fn available() -> bool {
        IpoptSolver::available()
    }
}

#[cfg(feature = "ipopt")]
struct Problem<'a> {
    ocp: &'a Ocp,
    v: &'a Vehicle,
    t: &'a Tire,
    n: usize,
    u: Vec<Vector4<f64>>,
    g: Vec<Vector4<f64>>,
    x: Vec<Vector3<f64>>,
}

#[cfg(feature = "ipopt")]
impl Problem<'_> {
    fn load(&mut self, x: &[f64]) {
        for i in 0..self.n {
            self.u[i] = Vector4::new(x[4 * i], x[4 * i + 1], x[4 * i + 2], x[4 * i + 3]);
        }
    }

    fn cost(&mut self, x: &[f64]) -> f64 {
        self.load(x);
        evaluate(self.ocp, self.v, self.t, &self.u, None, &mut self.x)
    }

    fn gradient(&mut self, x: &[f64], out: &mut [f64]) {
        self.load(x);
        evaluate(self.ocp, self.v, self.t, &self.u, Some(&mut self.g), &mut self.x);
        for i in 0..self.n {
            out[4 * i..4 * i + 4].copy_from_slice(self.g[i].as_slice());
        }
    }
}

#[cfg(feature = "ipopt")]
mod ffi {
    use std::os::raw::{c_char, c_int, c_void};

    pub type Number = f64;
    pub type Index = c_int;
    pub type Bool = c_int;
    pub type UserDataPtr = *mut c_void;
    pub enum IpoptProblemInfo {}
    pub type IpoptProblem = *mut IpoptProblemInfo;

    pub type EvalF = extern "C" fn(Index, *mut Number, Bool, *mut Number, UserDataPtr) -> Bool;
    pub type EvalGradF = extern "C" fn(Index, *mut Number, Bool, *mut Number, UserDataPtr) -> Bool;
    pub type EvalG = extern "C" fn(Index, *mut Number, Bool, Index, *mut Number, UserDataPtr) -> Bool;
    pub type EvalJacG = extern "C" fn(
        Index,
        *mut Number,
        Bool,
        Index,
        Index,
        *mut Index,
        *mut Index,
        *mut Number,
        UserDataPtr,
    ) -> Bool;
    pub type EvalH = extern "C" fn(
        Index,
        *mut Number,
        Bool,
        Number,
        Index,
        *mut Number,
        Bool,
        Index,
        *mut Index,
        *mut Index,
        *mut Number,
        UserDataPtr,
    ) -> Bool;

    pub type IntermediateCb = extern "C" fn(
        Index,
        Index,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Number,
        Index,
        UserDataPtr,
    ) -> Bool;

    #[link(name = "ipopt")]
    extern "C" {
        pub fn CreateIpoptProblem(
            n: Index,
            x_l: *mut Number,
            x_u: *mut Number,
            m: Index,
            g_l: *mut Number,
            g_u: *mut Number,
            nele_jac: Index,
            nele_hess: Index,
            index_style: Index,
            eval_f: EvalF,
            eval_g: EvalG,
            eval_grad_f: EvalGradF,
            eval_jac_g: EvalJacG,
            eval_h: EvalH,
        ) -> IpoptProblem;
        pub fn FreeIpoptProblem(p: IpoptProblem);
        pub fn SetIntermediateCallback(p: IpoptProblem, cb: IntermediateCb) -> Bool;
        pub fn AddIpoptStrOption(p: IpoptProblem, key: *mut c_char, val: *mut c_char) -> Bool;
        pub fn AddIpoptNumOption(p: IpoptProblem, key: *mut c_char, val: Number) -> Bool;
        pub fn AddIpoptIntOption(p: IpoptProblem, key: *mut c_char, val: Index) -> Bool;
        pub fn IpoptSolve(
            p: IpoptProblem,
            x: *mut Number,
            g: *mut Number,
            obj_val: *mut Number,
            mult_g: *mut Number,
            mult_x_l: *mut Number,
            mult_x_u: *mut Number,
            user_data: UserDataPtr,
        ) -> c_int;
    }
}

/// What the callbacks ask of a problem; the structures are fixed for one solve.
#[cfg(feature = "ipopt")]
trait Nlp {
    fn cost(&mut self, x: &[f64]) -> f64;
    fn gradient(&mut self, x: &[f64], g: &mut [f64]);
    fn constraints(&mut self, _x: &[f64], _c: &mut [f64]) {}
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        &[]
    }
    fn jacobian(&mut self, _x: &[f64], _vals: &mut [f64]) {}
    fn hessian_structure(&self) -> &[(usize, usize)] {
        &[]
    }
    /// Told each iteration's count.
    fn iteration(&mut self, _k: u32) {}
    /// False when there is no exact Hessian (the limited-memory one is used then).
    fn hessian(&mut self, _x: &[f64], _sigma: f64, _lambda: &[f64], _vals: &mut [f64]) -> bool {
        false
    }
}

#[cfg(feature = "ipopt")]
impl Nlp for Problem<'_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        Problem::cost(self, x)
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
        Problem::gradient(self, x, g)
    }
}

#[cfg(feature = "ipopt")]
mod callbacks {
    use super::ffi::*;
    use super::Nlp;
    use std::panic::{catch_unwind, AssertUnwindSafe};

    fn with<P: Nlp, R>(user: UserDataPtr, f: impl FnOnce(&mut P) -> R) -> Option<R> {
        // SAFETY: `user` is the `&mut P` handed to IpoptSolve, alive for the whole solve.
        let p = unsafe { &mut *(user as *mut P) };
        catch_unwind(AssertUnwindSafe(|| f(p))).ok()
    }

    fn slice<'a>(x: *mut Number, n: Index) -> &'a [f64] {
        // SAFETY: IPOPT passes arrays of the stated length.
        unsafe { std::slice::from_raw_parts(x, n as usize) }
    }

    fn slice_mut<'a>(x: *mut Number, n: Index) -> &'a mut [f64] {
        // SAFETY: as above, for its output arrays.
        unsafe { std::slice::from_raw_parts_mut(x, n as usize) }
    }

    #[allow(clippy::too_many_arguments)]
    pub extern "C" fn intermediate<P: Nlp>(
        _mode: Index,
        iter: Index,
        _obj: Number,
        _inf_pr: Number,
        _inf_du: Number,
        _mu: Number,
        _d_norm: Number,
        _reg: Number,
        _alpha_du: Number,
        _alpha_pr: Number,
        _ls: Index,
        user: UserDataPtr,
    ) -> Bool {
        with(user, |p: &mut P| p.iteration(iter.max(0) as u32));
        1
    }

    /// Writes a structure (0-based) into IPOPT's row and column arrays.
    fn structure(s: &[(usize, usize)], rows: *mut Index, cols: *mut Index) {
        // SAFETY: IPOPT sizes both arrays by the nonzero count it was given, `s.len()`.
        let (r, c) = unsafe {
            (std::slice::from_raw_parts_mut(rows, s.len()), std::slice::from_raw_parts_mut(cols, s.len()))
        };
        for (k, &(i, j)) in s.iter().enumerate() {
            r[k] = i as Index;
            c[k] = j as Index;
        }
    }

    pub extern "C" fn eval_f<P: Nlp>(
        n: Index,
        x: *mut Number,
        _new: Bool,
        obj: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        match with(user, |p: &mut P| p.cost(slice(x, n))) {
            Some(v) if v.is_finite() => {
                // SAFETY: a valid output pointer.
                unsafe { *obj = v };
                1
            }
            _ => 0,
        }
    }

    pub extern "C" fn eval_grad_f<P: Nlp>(
        n: Index,
        x: *mut Number,
        _new: Bool,
        g: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        with(user, |p: &mut P| p.gradient(slice(x, n), slice_mut(g, n))).map_or(0, |_| 1)
    }

    pub extern "C" fn eval_g<P: Nlp>(
        n: Index,
        x: *mut Number,
        _new: Bool,
        m: Index,
        g: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        if m == 0 {
            return 1;
        }
        with(user, |p: &mut P| p.constraints(slice(x, n), slice_mut(g, m))).map_or(0, |_| 1)
    }

    pub extern "C" fn eval_jac_g<P: Nlp>(
        n: Index,
        x: *mut Number,
        _new: Bool,
        _m: Index,
        nele: Index,
        rows: *mut Index,
        cols: *mut Index,
        vals: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        if nele == 0 {
            return 1;
        }
        with(user, |p: &mut P| {
            if vals.is_null() {
                structure(p.jacobian_structure(), rows, cols);
            } else {
                p.jacobian(slice(x, n), slice_mut(vals, nele));
            }
        })
        .map_or(0, |_| 1)
    }

    pub extern "C" fn eval_h<P: Nlp>(
        n: Index,
        x: *mut Number,
        _new: Bool,
        sigma: Number,
        m: Index,
        lambda: *mut Number,
        _new_lambda: Bool,
        nele: Index,
        rows: *mut Index,
        cols: *mut Index,
        vals: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        with(user, |p: &mut P| {
            if vals.is_null() {
                structure(p.hessian_structure(), rows, cols);
                true
            } else {
                let lambda: &[f64] = if m > 0 { slice(lambda, m) } else { &[] };
                p.hessian(slice(x, n), sigma, lambda, slice_mut(vals, nele))
            }
        })
        .map_or(0, |ok| ok as Bool)
    }
}

/// The iteration count IPOPT reports, for [`Outcome::iterations`].
#[cfg(feature = "ipopt")]
struct Counted<'p, P> {
    prob: &'p mut P,
    iterations: u32,
}

#[cfg(feature = "ipopt")]
impl<P: Nlp> Nlp for Counted<'_, P> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        self.prob.cost(x)
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
        self.prob.gradient(x, g)
    }
    fn constraints(&mut self, x: &[f64], c: &mut [f64]) {
        self.prob.constraints(x, c)
    }
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        self.prob.jacobian_structure()
    }
    fn jacobian(&mut self, x: &[f64], vals: &mut [f64]) {
        self.prob.jacobian(x, vals)
    }
    fn hessian_structure(&self) -> &[(usize, usize)] {
        self.prob.hessian_structure()
    }
    fn iteration(&mut self, k: u32) {
        self.iterations = k;
    }
    fn hessian(&mut self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) -> bool {
        self.prob.hessian(x, sigma, lambda, vals)
    }
}

/// One IPOPT option.
#[cfg(feature = "ipopt")]
enum Opt {
    Str(&'static str, &'static str),
    Num(&'static str, f64),
    Int(&'static str, i32),
}

/// What one IPOPT run returns: status code, objective, and the multipliers (constraints, lower and
/// upper bounds).
#[cfg(feature = "ipopt")]
struct Outcome {
    status: i32,
    obj: f64,
    /// Iterations taken (from the intermediate callback).
    iterations: u32,
}

/// Runs IPOPT on `prob` from `x` (overwritten with the solution); `mult` holds the constraint and
/// bound multipliers, read as the start when warm-starting and overwritten with the solution's.
#[cfg(feature = "ipopt")]
#[allow(clippy::too_many_arguments)]
fn ipopt<P: Nlp>(
    prob: &mut P,
    lo: &mut [f64],
    hi: &mut [f64],
    m: usize,
    x: &mut [f64],
    mult_g: &mut [f64],
    zl: &mut [f64],
    zu: &mut [f64],
    options: &[Opt],
) -> Outcome {
    use std::ffi::CString;
    /// Status for arrays of the wrong lengths or an option IPOPT refuses (not IPOPT's codes).
    const SETUP: Outcome = Outcome { status: -101, obj: f64::NAN, iterations: 0 };
    let n = x.len();
    if lo.len() != n || hi.len() != n || zl.len() != n || zu.len() != n || mult_g.len() != m {
        return SETUP;
    }
    let mut prob = Counted { prob, iterations: 0 };
    let (nj, nh) = (prob.jacobian_structure().len(), prob.hessian_structure().len());
    let (mut gl, mut gu) = (vec![0.0; m], vec![0.0; m]);
    let mut obj = 0.0;
    // Debian's IPOPT uses sequential MUMPS, which is not thread-safe: one solve at a time.
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    // SAFETY: every pointer passed lives until FreeIpoptProblem; the callbacks only read and
    // write the arrays IPOPT gives them and the `P` behind `user_data`.
    unsafe {
        let p = ffi::CreateIpoptProblem(
            x.len() as ffi::Index,
            lo.as_mut_ptr(),
            hi.as_mut_ptr(),
            m as ffi::Index,
            gl.as_mut_ptr(),
            gu.as_mut_ptr(),
            nj as ffi::Index,
            nh as ffi::Index,
            0,
            callbacks::eval_f::<Counted<P>>,
            callbacks::eval_g::<Counted<P>>,
            callbacks::eval_grad_f::<Counted<P>>,
            callbacks::eval_jac_g::<Counted<P>>,
            callbacks::eval_h::<Counted<P>>,
        );
        if p.is_null() {
            return Outcome { status: -100, obj: f64::NAN, iterations: 0 };
        }
        ffi::SetIntermediateCallback(p, callbacks::intermediate::<Counted<P>>);
        let s = |k: &str| CString::new(k).unwrap_or_default();
        ffi::AddIpoptStrOption(p, s("sb").as_ptr() as *mut _, s("yes").as_ptr() as *mut _);
        ffi::AddIpoptIntOption(p, s("print_level").as_ptr() as *mut _, 0);
        for o in options {
            let accepted = match *o {
                Opt::Str(k, v) => ffi::AddIpoptStrOption(p, s(k).as_ptr() as *mut _, s(v).as_ptr() as *mut _),
                Opt::Num(k, v) => ffi::AddIpoptNumOption(p, s(k).as_ptr() as *mut _, v),
                Opt::Int(k, v) => ffi::AddIpoptIntOption(p, s(k).as_ptr() as *mut _, v),
            };
            if accepted == 0 {
                ffi::FreeIpoptProblem(p);
                return SETUP;
            }
        }
        let status = ffi::IpoptSolve(
            p,
            x.as_mut_ptr(),
            std::ptr::null_mut(),
            &mut obj,
            if m > 0 { mult_g.as_mut_ptr() } else { std::ptr::null_mut() },
            zl.as_mut_ptr(),
            zu.as_mut_ptr(),
            &mut prob as *mut Counted<P> as *mut std::os::raw::c_void,
        );
        ffi::FreeIpoptProblem(p);
        Outcome { status, obj, iterations: prob.iterations }
    }
}

impl IpoptLbfgs {
    /// Runs IPOPT from `start`; returns (IPOPT status code, cost, inputs).
    #[cfg(feature = "ipopt")]
    fn run(&self, ocp: &Ocp, v: &Vehicle, t: &Tire, start: &[Vector4<f64>]) -> (i32, f64, Vec<Vector4<f64>>) {
        let n = ocp.horizon();
        let mut lo: Vec<f64> = (0..4 * n).map(|k| ocp.u_low[k % 4]).collect();
        let mut hi: Vec<f64> = (0..4 * n).map(|k| ocp.u_up[k % 4]).collect();
        let mut x: Vec<f64> = start.iter().flat_map(|u| u.iter().copied()).collect();
        for (k, xk) in x.iter_mut().enumerate() {
            *xk = xk.clamp(lo[k], hi[k]);
        }
        let mut prob = Problem {
            ocp,
            v,
            t,
            n,
            u: vec![Vector4::zeros(); n],
            g: vec![Vector4::zeros(); n],
            x: vec![Vector3::zeros(); MAX_HORIZON + 1],
        };
        let (mut zl, mut zu) = (vec![0.0; 4 * n], vec![0.0; 4 * n]);
        let out = ipopt(
            &mut prob,
            &mut lo,
            &mut hi,
            0,
            &mut x,
            &mut [],
            &mut zl,
            &mut zu,
            &[
                Opt::Str("hessian_approximation", "limited-memory"),
                Opt::Str("mu_strategy", "adaptive"),
                Opt::Int("max_iter", self.max_iter),
                Opt::Num("tol", self.tol),
                Opt::Num("acceptable_tol", 1e-6),
            ],
        );
        let u = (0..n).map(|i| Vector4::new(x[4 * i], x[4 * i + 1], x[4 * i + 2], x[4 * i + 3])).collect();
        (out.status, out.obj, u)
    }

    #[cfg(not(feature = "ipopt"))]
    fn run(
        &self,
        _ocp: &Ocp,
        _v: &Vehicle,
        _t: &Tire,
        start: &[Vector4<f64>],
    ) -> (i32, f64, Vec<Vector4<f64>>) {
        (-100, f64::NAN, start.to_vec())
    }
}

impl UpperSolver for IpoptLbfgs {
    fn name(&self) -> &'static str {
        "ipopt-lbfgs"
    }

    fn reset(&mut self) {
        self.last.clear();
    }

    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        let t0 = clock();
        let n = ocp.horizon();
        // Warm start: the previous solution shifted by one step, or the held previous input.
        let start: Vec<Vector4<f64>> = (0..n)
            .map(|i| {
                if self.last.len() > 1 {
                    self.last[(i + 1).min(self.last.len() - 1)]
                } else {
                    Vector4::from(ocp.u_prev)
                }
            })
            .collect();
        let (code, obj, u) = self.run(ocp, v, t, &start);
        // 0: solved, 1: solved to acceptable level.
        let converged = code == 0 || code == 1;
        if !converged {
            self.fallbacks += 1;
        }
        self.u = u;
        self.last = self.u.clone();
        Status {
            converged,
            iterations: 0,
            passes: 0,
            residual: f64::NAN,
            cost: obj,
            solve_time: clock() - t0,
            fallback: !converged,
        }
    }

    fn inputs(&self) -> &[Vector4<f64>] {
        &self.u
    }
}
