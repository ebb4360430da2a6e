//! # evsc-ipopt
//!
//! The reference optimum of the upper-layer OCP: the same discretized problem as the PMP solver
//! (model, cost, bounds, from [`evsc_core::upper::evaluate`]) solved by IPOPT in single-shooting
//! form — the 4N slip ratios are the variables, their bounds the only constraints, the gradient
//! comes from the adjoint recursion and the Hessian is IPOPT's limited-memory quasi-Newton one.
//!
//! IPOPT is reached through its small C interface (`IpStdCInterface.h`), linked only with the
//! `ipopt` feature; without it [`IpoptSolver::available`] is false and `solve` reports failure.

use evsc_core::params::{Tire, Vehicle};
use evsc_core::upper::pmp::Status;
use evsc_core::upper::{Ocp, UpperSolver};
use nalgebra::Vector4;
#[cfg(feature = "ipopt")]
use {
    evsc_core::upper::{evaluate, MAX_HORIZON},
    nalgebra::Vector3,
};

/// IPOPT on the upper-layer OCP, warm-started from the previous solution shifted by one step.
pub struct IpoptSolver {
    /// Convergence tolerance (IPOPT's `tol`).
    pub tol: f64,
    pub max_iter: i32,
    u: Vec<Vector4<f64>>,
    last: Vec<Vector4<f64>>,
    pub fallbacks: u64,
}

impl Default for IpoptSolver {
    fn default() -> Self {
        IpoptSolver { tol: 1e-8, max_iter: 3000, u: Vec::new(), last: Vec::new(), fallbacks: 0 }
    }
}

impl IpoptSolver {
    /// True when IPOPT was linked in.
    pub fn available() -> bool {
        cfg!(feature = "ipopt")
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

#[cfg(feature = "ipopt")]
mod callbacks {
    use super::ffi::*;
    use super::Problem;
    use std::panic::{catch_unwind, AssertUnwindSafe};

    fn with<R>(user: UserDataPtr, f: impl FnOnce(&mut Problem<'_>) -> R) -> Option<R> {
        // SAFETY: `user` is the `&mut Problem` handed to IpoptSolve, alive for the whole solve.
        let p = unsafe { &mut *(user as *mut Problem<'_>) };
        catch_unwind(AssertUnwindSafe(|| f(p))).ok()
    }

    pub extern "C" fn eval_f(
        n: Index,
        x: *mut Number,
        _new: Bool,
        obj: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        // SAFETY: IPOPT passes arrays of length n and a valid output pointer.
        let xs = unsafe { std::slice::from_raw_parts(x, n as usize) };
        match with(user, |p| p.cost(xs)) {
            Some(v) if v.is_finite() => {
                unsafe { *obj = v };
                1
            }
            _ => 0,
        }
    }

    pub extern "C" fn eval_grad_f(
        n: Index,
        x: *mut Number,
        _new: Bool,
        g: *mut Number,
        user: UserDataPtr,
    ) -> Bool {
        // SAFETY: as above.
        let xs = unsafe { std::slice::from_raw_parts(x, n as usize) };
        let gs = unsafe { std::slice::from_raw_parts_mut(g, n as usize) };
        with(user, |p| p.gradient(xs, gs)).map_or(0, |_| 1)
    }

    pub extern "C" fn eval_g(
        _n: Index,
        _x: *mut Number,
        _new: Bool,
        _m: Index,
        _g: *mut Number,
        _u: UserDataPtr,
    ) -> Bool {
        1
    }

    pub extern "C" fn eval_jac_g(
        _n: Index,
        _x: *mut Number,
        _new: Bool,
        _m: Index,
        _nele: Index,
        _i: *mut Index,
        _j: *mut Index,
        _v: *mut Number,
        _u: UserDataPtr,
    ) -> Bool {
        1
    }

    pub extern "C" fn eval_h(
        _n: Index,
        _x: *mut Number,
        _new: Bool,
        _of: Number,
        _m: Index,
        _l: *mut Number,
        _nl: Bool,
        _nele: Index,
        _i: *mut Index,
        _j: *mut Index,
        _v: *mut Number,
        _u: UserDataPtr,
    ) -> Bool {
        // Never called with the limited-memory Hessian.
        0
    }
}

impl IpoptSolver {
    /// Runs IPOPT from `start`; returns (IPOPT status code, cost, inputs).
    #[cfg(feature = "ipopt")]
    fn run(&self, ocp: &Ocp, v: &Vehicle, t: &Tire, start: &[Vector4<f64>]) -> (i32, f64, Vec<Vector4<f64>>) {
        use std::ffi::CString;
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
        let mut obj = 0.0;
        let status;
        // Debian's IPOPT uses sequential MUMPS, which is not thread-safe: one solve at a time.
        static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        // SAFETY: every pointer passed lives until FreeIpoptProblem; the callbacks only read and
        // write the arrays IPOPT gives them and the `Problem` behind `user_data`.
        unsafe {
            let p = ffi::CreateIpoptProblem(
                (4 * n) as ffi::Index,
                lo.as_mut_ptr(),
                hi.as_mut_ptr(),
                0,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                0,
                0,
                0,
                callbacks::eval_f,
                callbacks::eval_g,
                callbacks::eval_grad_f,
                callbacks::eval_jac_g,
                callbacks::eval_h,
            );
            if p.is_null() {
                return (-100, f64::NAN, start.to_vec());
            }
            let s = |k: &str| CString::new(k).unwrap_or_default();
            let set_str = |k: &str, v: &str| {
                ffi::AddIpoptStrOption(p, s(k).as_ptr() as *mut _, s(v).as_ptr() as *mut _)
            };
            set_str("hessian_approximation", "limited-memory");
            set_str("sb", "yes");
            set_str("mu_strategy", "adaptive");
            ffi::AddIpoptIntOption(p, s("print_level").as_ptr() as *mut _, 0);
            ffi::AddIpoptIntOption(p, s("max_iter").as_ptr() as *mut _, self.max_iter);
            ffi::AddIpoptNumOption(p, s("tol").as_ptr() as *mut _, self.tol);
            ffi::AddIpoptNumOption(p, s("acceptable_tol").as_ptr() as *mut _, 1e-6);
            let mut zl = vec![0.0; 4 * n];
            let mut zu = vec![0.0; 4 * n];
            status = ffi::IpoptSolve(
                p,
                x.as_mut_ptr(),
                std::ptr::null_mut(),
                &mut obj,
                std::ptr::null_mut(),
                zl.as_mut_ptr(),
                zu.as_mut_ptr(),
                &mut prob as *mut Problem<'_> as *mut std::os::raw::c_void,
            );
            ffi::FreeIpoptProblem(p);
        }
        let u = (0..n).map(|i| Vector4::new(x[4 * i], x[4 * i + 1], x[4 * i + 2], x[4 * i + 3])).collect();
        (status, obj, u)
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

impl UpperSolver for IpoptSolver {
    fn name(&self) -> &'static str {
        "ipopt"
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
