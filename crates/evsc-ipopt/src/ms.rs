//! The upper-layer OCP in multiple-shooting form with exact first and second derivatives: what
//! IPOPT is given when it is run well (`IpoptSolver`).
//!
//! Variables, stage by stage: `z = [u(0), x(1), u(1), x(2), …, u(N−1), x(N)]` (7N numbers; x(0) is
//! the measurement, not a variable). Constraints, 3 per stage: `c_i = x(i+1) − x(i) − Ts f(x(i), u(i))
//! = 0`. The cost is [`evsc_core::upper::evaluate`]'s, term by term, so a feasible `z` costs what its
//! inputs cost there.
//!
//! The Hessian of the Lagrangian `σ J + Σ λ_i·c_i` is exact: the cost's is analytic (quadratic input
//! terms, the barrier's second derivative), the dynamics' comes from each wheel's LuGre forces
//! differentiated twice in forward mode (`num-dual`) in the four numbers they depend on, (Vx, Vy, γ,
//! κ_j), plus the body terms γVy and −γVx. Wheel j's forces do not depend on the other slip ratios,
//! so the input block of each stage is diagonal.

use evsc_core::math::Real;
use evsc_core::params::{Tire, Vehicle};
use evsc_core::upper::Ocp;
use evsc_core::vehicle::three_dof::Model;
use nalgebra::{Const, Matrix4, SMatrix, Vector3, Vector4};
use num_dual::Dual2SVec64;

/// Numbers per stage: four inputs, then the three states they lead to.
const STAGE: usize = 7;

/// A second-order dual number in four variables (Vx, Vy, γ, κ), as the model's scalar.
#[derive(Clone, Copy, Debug)]
struct D4(Dual2SVec64<4>);

macro_rules! binary {
    ($tr:ident, $f:ident) => {
        impl core::ops::$tr for D4 {
            type Output = D4;
            #[inline]
            fn $f(self, o: D4) -> D4 {
                D4(core::ops::$tr::$f(self.0, o.0))
            }
        }
        impl core::ops::$tr<f64> for D4 {
            type Output = D4;
            #[inline]
            fn $f(self, o: f64) -> D4 {
                D4(core::ops::$tr::$f(self.0, o))
            }
        }
    };
}
binary!(Add, add);
binary!(Sub, sub);
binary!(Mul, mul);
binary!(Div, div);

impl core::ops::Neg for D4 {
    type Output = D4;
    fn neg(self) -> D4 {
        D4(-self.0)
    }
}

impl Real for D4 {
    fn cst(x: f64) -> Self {
        D4(Dual2SVec64::from_re(x))
    }
    fn sqrt(self) -> Self {
        D4(num_dual::DualNum::sqrt(&self.0))
    }
    fn exp(self) -> Self {
        D4(num_dual::DualNum::exp(&self.0))
    }
    fn atan(self) -> Self {
        D4(num_dual::DualNum::atan(&self.0))
    }
}

fn variable(x: f64, k: usize) -> D4 {
    D4(Dual2SVec64::from_re(x).derivative(k))
}

fn hessian4(d: &D4) -> Matrix4<f64> {
    d.0.v2.unwrap_generic(Const::<4>, Const::<4>)
}

/// One instance in multiple-shooting form.
pub struct MsNlp<'a> {
    ocp: &'a Ocp,
    model: Model<'a>,
    n: usize,
}

/// Index of u(i) in `z`.
pub fn u_at(i: usize) -> usize {
    STAGE * i
}

/// Index of x(i), i ≥ 1, in `z`.
pub fn x_at(i: usize) -> usize {
    STAGE * (i - 1) + 4
}

impl<'a> MsNlp<'a> {
    pub fn new(ocp: &'a Ocp, v: &'a Vehicle, t: &'a Tire) -> Self {
        MsNlp { ocp, model: Model::new(v, t, &ocp.context(v)), n: ocp.horizon() }
    }

    pub fn horizon(&self) -> usize {
        self.n
    }

    /// Number of variables, 7N.
    pub fn vars(&self) -> usize {
        STAGE * self.n
    }

    /// Number of equality constraints, 3N.
    pub fn constraints_len(&self) -> usize {
        3 * self.n
    }

    /// Variable bounds: the inputs' box; states free (±`inf`).
    pub fn bounds(&self, inf: f64) -> (Vec<f64>, Vec<f64>) {
        let (mut lo, mut hi) = (vec![-inf; self.vars()], vec![inf; self.vars()]);
        for i in 0..self.n {
            for j in 0..4 {
                lo[u_at(i) + j] = self.ocp.u_low[j];
                hi[u_at(i) + j] = self.ocp.u_up[j];
            }
        }
        (lo, hi)
    }

    /// The point of the given inputs (clipped to the bounds) with the states they lead to: feasible.
    pub fn point(&self, u: &[Vector4<f64>]) -> Vec<f64> {
        let mut z = vec![0.0; self.vars()];
        let mut x = Vector3::from(self.ocp.x0);
        for i in 0..self.n {
            let mut ui = u[i.min(u.len() - 1)];
            self.ocp.clip(&mut ui);
            x += self.ocp.ts * self.model.f(&x, &ui);
            z[u_at(i)..u_at(i) + 4].copy_from_slice(ui.as_slice());
            z[x_at(i + 1)..x_at(i + 1) + 3].copy_from_slice(x.as_slice());
        }
        z
    }

    pub fn input(&self, z: &[f64], i: usize) -> Vector4<f64> {
        Vector4::from_column_slice(&z[u_at(i)..u_at(i) + 4])
    }

    /// x(i), x(0) being the measurement.
    pub fn state(&self, z: &[f64], i: usize) -> Vector3<f64> {
        if i == 0 {
            Vector3::from(self.ocp.x0)
        } else {
            Vector3::from_column_slice(&z[x_at(i)..x_at(i) + 3])
        }
    }

    fn before(&self, z: &[f64], i: usize) -> Vector4<f64> {
        if i == 0 {
            Vector4::from(self.ocp.u_prev)
        } else {
            self.input(z, i - 1)
        }
    }

    /// J(z): the input terms and the stage costs of x(1..=N).
    pub fn cost(&self, z: &[f64]) -> f64 {
        (0..self.n)
            .map(|i| {
                self.ocp.input_cost(&self.input(z, i), &self.before(z, i))
                    + self.ocp.stage(&self.state(z, i + 1)).0
            })
            .sum()
    }

    /// ∇J(z).
    pub fn gradient(&self, z: &[f64], g: &mut [f64]) {
        let u: Vec<Vector4<f64>> = (0..self.n).map(|i| self.input(z, i)).collect();
        for i in 0..self.n {
            let gu = self.ocp.input_gradient(&u, i, Vector4::zeros());
            g[u_at(i)..u_at(i) + 4].copy_from_slice(gu.as_slice());
            let gx = self.ocp.stage(&self.state(z, i + 1)).1;
            g[x_at(i + 1)..x_at(i + 1) + 3].copy_from_slice(gx.as_slice());
        }
    }

    /// c(z), 3N values.
    pub fn constraints(&self, z: &[f64], c: &mut [f64]) {
        for i in 0..self.n {
            let x = self.state(z, i);
            let ci = self.state(z, i + 1) - x - self.ocp.ts * self.model.f(&x, &self.input(z, i));
            c[3 * i..3 * i + 3].copy_from_slice(ci.as_slice());
        }
    }

    /// The Jacobian's nonzeros (row, column), in the order [`Self::jacobian`] fills them: per stage
    /// and row, ∂/∂u(i) (4), ∂/∂x(i) (3, from stage 1 on), ∂/∂x(i+1) (1).
    pub fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let mut s = Vec::new();
        for i in 0..self.n {
            for r in 0..3 {
                let row = 3 * i + r;
                s.extend((0..4).map(|j| (row, u_at(i) + j)));
                if i > 0 {
                    s.extend((0..3).map(|k| (row, x_at(i) + k)));
                }
                s.push((row, x_at(i + 1) + r));
            }
        }
        s
    }

    pub fn jacobian(&self, z: &[f64], vals: &mut [f64]) {
        let ts = self.ocp.ts;
        let mut at = 0;
        for i in 0..self.n {
            let lin = self.model.linearize(&self.state(z, i), &self.input(z, i));
            for r in 0..3 {
                for j in 0..4 {
                    vals[at] = -ts * lin.fu[(r, j)];
                    at += 1;
                }
                if i > 0 {
                    for k in 0..3 {
                        vals[at] = -ts * lin.fx[(r, k)] - if r == k { 1.0 } else { 0.0 };
                        at += 1;
                    }
                }
                vals[at] = 1.0;
                at += 1;
            }
        }
    }

    /// The lower triangle's nonzeros (row ≥ column), in the order [`Self::hessian`] fills them: per
    /// stage, the diagonal of u(i), u(i) against x(i) (from stage 1 on), the lower triangle of
    /// x(i+1), u(i+1) against u(i) (the rate term's diagonal).
    pub fn hessian_structure(&self) -> Vec<(usize, usize)> {
        let mut s = Vec::new();
        for i in 0..self.n {
            s.extend((0..4).map(|j| (u_at(i) + j, u_at(i) + j)));
            if i > 0 {
                for j in 0..4 {
                    s.extend((0..3).map(|k| (u_at(i) + j, x_at(i) + k)));
                }
            }
            for a in 0..3 {
                s.extend((0..=a).map(|b| (x_at(i + 1) + a, x_at(i + 1) + b)));
            }
            if i + 1 < self.n {
                s.extend((0..4).map(|j| (u_at(i + 1) + j, u_at(i) + j)));
            }
        }
        s
    }

    /// Σ_r λ_r ∇² f_r(x, u) over (Vx, Vy, γ, κ1 … κ4): the dynamics' curvature along `lam`.
    pub fn dynamics_hessian(
        &self,
        x: &Vector3<f64>,
        u: &Vector4<f64>,
        lam: &Vector3<f64>,
    ) -> SMatrix<f64, 7, 7> {
        let mut h = SMatrix::<f64, 7, 7>::zeros();
        // Body terms: f_0 ∋ γ Vy, f_1 ∋ −γ Vx.
        h[(1, 2)] += lam[0];
        h[(2, 1)] += lam[0];
        h[(0, 2)] -= lam[1];
        h[(2, 0)] -= lam[1];
        for j in 0..4 {
            let xs = [variable(x[0], 0), variable(x[1], 1), variable(x[2], 2)];
            let (fx, fy) = self.model.wheel_forces(j, xs, variable(u[j], 3));
            let map = self.model.force_map(j);
            let (wx, wy) =
                (0..3).fold((0.0, 0.0), |(a, b), r| (a + lam[r] * map[r][0], b + lam[r] * map[r][1]));
            let w = hessian4(&fx) * wx + hessian4(&fy) * wy;
            let idx = [0, 1, 2, 3 + j];
            for a in 0..4 {
                for b in 0..4 {
                    h[(idx[a], idx[b])] += w[(a, b)];
                }
            }
        }
        h
    }

    /// The Hessian of `sigma J + Σ lambda·c` at `z`, lower triangle in [`Self::hessian_structure`]'s
    /// order.
    pub fn hessian(&self, z: &[f64], sigma: f64, lambda: &[f64], vals: &mut [f64]) {
        let w = &self.ocp.weights;
        let ts = self.ocp.ts;
        let stage_of = |i: usize| -> SMatrix<f64, 7, 7> {
            let lam = Vector3::from_column_slice(&lambda[3 * i..3 * i + 3]);
            self.dynamics_hessian(&self.state(z, i), &self.input(z, i), &lam) * -ts
        };
        let mut at = 0;
        let mut here = stage_of(0);
        for i in 0..self.n {
            let rate = if i + 1 < self.n { 2.0 } else { 1.0 };
            for j in 0..4 {
                vals[at] = sigma * 2.0 * (w.gamma_u + rate * w.gamma_du) + here[(3 + j, 3 + j)];
                at += 1;
            }
            if i > 0 {
                for j in 0..4 {
                    for k in 0..3 {
                        vals[at] = here[(3 + j, k)];
                        at += 1;
                    }
                }
            }
            // x(i+1): its stage cost, and the dynamics of stage i+1 that start from it.
            let next = if i + 1 < self.n { stage_of(i + 1) } else { SMatrix::zeros() };
            let vy = self.state(z, i + 1)[1];
            let cost_diag = [0.0, w.gamma_y * (2.0 + self.ocp.barrier2(vy).2), 2.0 * w.gamma_r];
            for a in 0..3 {
                for b in 0..=a {
                    vals[at] = next[(a, b)] + if a == b { sigma * cost_diag[a] } else { 0.0 };
                    at += 1;
                }
            }
            if i + 1 < self.n {
                for _ in 0..4 {
                    vals[at] = -sigma * 2.0 * w.gamma_du;
                    at += 1;
                }
            }
            here = next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evsc_core::params::Params;
    use evsc_core::upper::{evaluate, MAX_HORIZON};

    fn instance() -> Ocp {
        let mut o = Ocp::example();
        o.horizon = 4;
        o
    }

    fn point(nlp: &MsNlp<'_>) -> Vec<f64> {
        // Inputs that vary by stage, states off the trajectory (not feasible): every term matters.
        let u: Vec<Vector4<f64>> =
            (0..nlp.horizon()).map(|i| Vector4::new(-0.03, 0.02, -0.05 + 0.01 * i as f64, 0.04)).collect();
        let mut z = nlp.point(&u);
        for (k, zk) in z.iter_mut().enumerate() {
            if k % STAGE >= 4 {
                *zk += 0.05 * ((k as f64) * 0.7).sin();
            }
        }
        z
    }

    fn dense(structure: &[(usize, usize)], vals: &[f64], rows: usize, cols: usize) -> Vec<Vec<f64>> {
        let mut m = vec![vec![0.0; cols]; rows];
        for (&(r, c), v) in structure.iter().zip(vals) {
            m[r][c] += v;
        }
        m
    }

    #[test]
    fn a_feasible_point_costs_what_its_inputs_cost_in_single_shooting() {
        let p = Params::default();
        let o = Ocp::example();
        let nlp = MsNlp::new(&o, &p.vehicle, &p.tire);
        let u: Vec<Vector4<f64>> = (0..o.horizon).map(|i| Vector4::repeat(-0.01 * i as f64)).collect();
        let z = nlp.point(&u);
        let mut c = vec![1.0; nlp.constraints_len()];
        nlp.constraints(&z, &mut c);
        assert!(c.iter().all(|v| v.abs() < 1e-12), "{c:?}");
        let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
        let j = evaluate(&o, &p.vehicle, &p.tire, &u, None, &mut xs);
        assert!((nlp.cost(&z) - j).abs() <= 1e-12 * j.abs(), "{} vs {j}", nlp.cost(&z));
    }

    #[test]
    fn gradient_and_jacobian_match_central_differences() {
        let p = Params::default();
        let o = instance();
        let nlp = MsNlp::new(&o, &p.vehicle, &p.tire);
        let z = point(&nlp);
        let mut g = vec![0.0; nlp.vars()];
        nlp.gradient(&z, &mut g);
        let s = nlp.jacobian_structure();
        let mut jv = vec![0.0; s.len()];
        nlp.jacobian(&z, &mut jv);
        let jac = dense(&s, &jv, nlp.constraints_len(), nlp.vars());
        let h = 1e-6;
        let gscale = g.iter().fold(1e-9_f64, |m, v| m.max(v.abs()));
        for k in 0..nlp.vars() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[k] += h;
            zm[k] -= h;
            let fd = (nlp.cost(&zp) - nlp.cost(&zm)) / (2.0 * h);
            assert!((fd - g[k]).abs() < 1e-6 * gscale, "dJ/dz[{k}]: {} vs {fd}", g[k]);
            let (mut cp, mut cm) = (vec![0.0; nlp.constraints_len()], vec![0.0; nlp.constraints_len()]);
            nlp.constraints(&zp, &mut cp);
            nlp.constraints(&zm, &mut cm);
            for r in 0..nlp.constraints_len() {
                let fd = (cp[r] - cm[r]) / (2.0 * h);
                assert!(
                    (fd - jac[r][k]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "dc[{r}]/dz[{k}]: {} vs {fd}",
                    jac[r][k]
                );
            }
        }
    }

    #[test]
    fn lagrangian_hessian_matches_central_differences_of_its_gradient() {
        let p = Params::default();
        let o = instance();
        let nlp = MsNlp::new(&o, &p.vehicle, &p.tire);
        let z = point(&nlp);
        let (sigma, m) = (0.7, nlp.constraints_len());
        let lambda: Vec<f64> = (0..m).map(|r| 30.0 * ((r as f64) * 1.3).cos()).collect();
        let s = nlp.jacobian_structure();
        // ∇L = σ ∇J + Jcᵀ λ, from the analytic first derivatives.
        let grad_l = |z: &[f64]| -> Vec<f64> {
            let mut g = vec![0.0; nlp.vars()];
            nlp.gradient(z, &mut g);
            g.iter_mut().for_each(|v| *v *= sigma);
            let mut jv = vec![0.0; s.len()];
            nlp.jacobian(z, &mut jv);
            for (&(r, c), v) in s.iter().zip(&jv) {
                g[c] += v * lambda[r];
            }
            g
        };
        let hs = nlp.hessian_structure();
        assert!(hs.iter().all(|&(r, c)| r >= c), "lower triangle only");
        let mut sorted = hs.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), hs.len(), "no entry twice");
        let mut hv = vec![0.0; hs.len()];
        nlp.hessian(&z, sigma, &lambda, &mut hv);
        let hess = dense(&hs, &hv, nlp.vars(), nlp.vars());
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 1e-9;
        let mut numeric = vec![vec![0.0; nlp.vars()]; nlp.vars()];
        for k in 0..nlp.vars() {
            let (mut zp, mut zm) = (z.clone(), z.clone());
            zp[k] += h;
            zm[k] -= h;
            let (gp, gm) = (grad_l(&zp), grad_l(&zm));
            for r in 0..nlp.vars() {
                numeric[r][k] = (gp[r] - gm[r]) / (2.0 * h);
                scale = scale.max(numeric[r][k].abs());
            }
        }
        for r in 0..nlp.vars() {
            for c in 0..=r {
                worst = worst.max((numeric[r][c] - hess[r][c]).abs());
                // Symmetry of the numeric Hessian: the structure's missing upper half is implied.
                assert!((numeric[r][c] - numeric[c][r]).abs() < 1e-5 * scale);
            }
        }
        assert!(worst < 1e-6 * scale, "largest error {worst:e} of {scale:e}");
        // The dynamics' curvature is really there (not only the quadratic cost).
        let lam = Vector3::new(1.0, 1.0, 1.0);
        let d = nlp.dynamics_hessian(&nlp.state(&z, 1), &nlp.input(&z, 1), &lam);
        assert!(d.amax() > 1.0, "{d}");
    }
}
