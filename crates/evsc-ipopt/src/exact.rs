//! [`IpoptSolver`]: IPOPT run well on the upper-layer OCP — multiple shooting ([`crate::ms`]), the
//! exact Hessian of the Lagrangian, warm-started primal and dual.

#[cfg(feature = "ipopt")]
use crate::ms::MsNlp;
use evsc_core::params::{Tire, Vehicle};
use evsc_core::upper::pmp::Status;
use evsc_core::upper::{evaluate, Ocp, UpperSolver, MAX_HORIZON};
use nalgebra::{Vector3, Vector4};

/// The previous solution: variables, constraint multipliers, bound multipliers, by stage.
#[cfg_attr(not(feature = "ipopt"), allow(dead_code))]
struct Warm {
    n: usize,
    z: Vec<f64>,
    lambda: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
}

/// IPOPT on the multiple-shooting OCP with the exact Hessian, warm-started from the previous
/// solution (inputs, states and multipliers) shifted by one step.
pub struct IpoptSolver {
    /// Convergence tolerance (IPOPT's `tol`).
    pub tol: f64,
    pub max_iter: i32,
    /// Also start from the previous multipliers (IPOPT's `warm_start_init_point`); otherwise only
    /// the shifted primal point is reused.
    pub warm_dual: bool,
    u: Vec<Vector4<f64>>,
    last: Option<Warm>,
    pub fallbacks: u64,
    /// IPOPT iterations of the last solve.
    pub iterations: u32,
    /// IPOPT's objective at its last solution (the multiple-shooting cost: equal to the inputs'
    /// single-shooting cost when the dynamics constraints hold).
    pub objective: f64,
}

impl Default for IpoptSolver {
    fn default() -> Self {
        IpoptSolver {
            tol: 1e-8,
            // Converged solves take 4–60 iterations here; one that takes hundreds is cycling
            // and is retried from the cold start.
            max_iter: 200,
            warm_dual: true,
            u: Vec::new(),
            last: None,
            fallbacks: 0,
            iterations: 0,
            objective: f64::NAN,
        }
    }
}

impl IpoptSolver {
    /// True when IPOPT was linked in.
    pub fn available() -> bool {
        cfg!(feature = "ipopt")
    }
}

/// Shifts per-stage data (`width` numbers a stage) one stage ahead, repeating the last stage.
#[cfg_attr(not(feature = "ipopt"), allow(dead_code))]
fn shift(v: &[f64], width: usize) -> Vec<f64> {
    let n = v.len() / width;
    (0..n)
        .flat_map(|i| v[width * (i + 1).min(n - 1)..width * ((i + 1).min(n - 1) + 1)].iter().copied())
        .collect()
}

#[cfg(feature = "ipopt")]
struct Exact<'a> {
    nlp: MsNlp<'a>,
    jac: Vec<(usize, usize)>,
    hess: Vec<(usize, usize)>,
}

#[cfg(feature = "ipopt")]
impl crate::Nlp for Exact<'_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        self.nlp.cost(x)
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
        self.nlp.gradient(x, g)
    }
    fn constraints(&mut self, x: &[f64], c: &mut [f64]) {
        self.nlp.constraints(x, c)
    }
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        &self.jac
    }
    fn jacobian(&mut self, x: &[f64], vals: &mut [f64]) {
        self.nlp.jacobian(x, vals)
    }
    fn hessian_structure(&self) -> &[(usize, usize)] {
        &self.hess
    }
    fn hessian(&mut self, x: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) -> bool {
        self.nlp.hessian(x, sigma, lambda, vals);
        true
    }
}

impl IpoptSolver {
    /// Runs IPOPT; returns the status code and the inputs, and keeps the solution for the next start.
    #[cfg(feature = "ipopt")]
    fn run(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire) -> (i32, Vec<Vector4<f64>>) {
        use crate::Opt;
        let nlp = MsNlp::new(ocp, v, t);
        let (n, vars, m) = (nlp.horizon(), nlp.vars(), nlp.constraints_len());
        let warm = self.last.take().filter(|w| w.n == n);
        let (mut z, mut lambda, mut zl, mut zu) = match &warm {
            Some(w) => {
                let z = shift(&w.z, 7);
                let u: Vec<Vector4<f64>> = (0..n).map(|i| nlp.input(&z, i)).collect();
                (nlp.point(&u), shift(&w.lambda, 3), shift(&w.zl, 7), shift(&w.zu, 7))
            }
            None => (nlp.point(&[Vector4::from(ocp.u_prev)]), vec![0.0; m], vec![0.0; vars], vec![0.0; vars]),
        };
        let (mut lo, mut hi) = nlp.bounds(1e20);
        let mut prob = Exact { jac: nlp.jacobian_structure(), hess: nlp.hessian_structure(), nlp };
        let mut options = vec![
            Opt::Int("max_iter", self.max_iter),
            Opt::Num("tol", self.tol),
            Opt::Num("acceptable_tol", 1e-6),
        ];
        if warm.is_some() && self.warm_dual {
            options.extend([
                Opt::Str("warm_start_init_point", "yes"),
                Opt::Num("warm_start_bound_push", 1e-6),
                Opt::Num("warm_start_mult_bound_push", 1e-6),
                Opt::Num("mu_init", 1e-6),
            ]);
        }
        let out =
            crate::ipopt(&mut prob, &mut lo, &mut hi, m, &mut z, &mut lambda, &mut zl, &mut zu, &options);
        let u = (0..n).map(|i| prob.nlp.input(&z, i)).collect();
        if out.status == 0 || out.status == 1 {
            self.last = Some(Warm { n, z, lambda, zl, zu });
        }
        self.iterations = out.iterations;
        self.objective = out.obj;
        (out.status, u)
    }

    #[cfg(not(feature = "ipopt"))]
    fn run(&mut self, ocp: &Ocp, _v: &Vehicle, _t: &Tire) -> (i32, Vec<Vector4<f64>>) {
        (-100, vec![Vector4::from(ocp.u_prev); ocp.horizon()])
    }
}

impl UpperSolver for IpoptSolver {
    fn name(&self) -> &'static str {
        "ipopt"
    }

    fn reset(&mut self) {
        self.last = None;
    }

    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> Status {
        let t0 = clock();
        let warm = self.last.is_some();
        let (mut code, mut u) = self.run(ocp, v, t);
        let mut iterations = self.iterations;
        if warm && code != 0 && code != 1 {
            // A warm start that fails is retried from the cold start (the held input).
            (code, u) = self.run(ocp, v, t);
            iterations += self.iterations;
        }
        self.iterations = iterations;
        // 0: solved, 1: solved to acceptable level.
        let converged = code == 0 || code == 1;
        if !converged {
            self.fallbacks += 1;
        }
        let solve_time = clock() - t0;
        // The cost of the inputs as applied (the single-shooting cost every solver reports).
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let cost = evaluate(ocp, v, t, &u, None, &mut xs);
        self.u = u;
        Status {
            converged,
            iterations: self.iterations,
            passes: 0,
            residual: f64::NAN,
            cost,
            solve_time,
            fallback: !converged,
        }
    }

    fn inputs(&self) -> &[Vector4<f64>] {
        &self.u
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn shift_moves_each_stage_one_ahead_and_repeats_the_last() {
        let v: Vec<f64> = (0..6).map(f64::from).collect();
        assert_eq!(super::shift(&v, 2), vec![2.0, 3.0, 4.0, 5.0, 4.0, 5.0]);
    }
}
