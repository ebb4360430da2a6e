//! # evsc-qp
//!
//! Clarabel (an interior-point conic solver) as the lower layer's [`QpSolver`]: the dense QP
//! `min ½ xᵀPx + qᵀx, Ax ≤ b` becomes `Ax + s = b, s ∈ R₊ⁿᶜ` with P's upper triangle in CSC form.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use evsc_core::lower::{DenseQp, QpError, QpSolver};

/// Clarabel with settings built once.
pub struct Clarabel {
    settings: DefaultSettings<f64>,
}

impl Default for Clarabel {
    fn default() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(50)
            .tol_gap_abs(1e-7)
            .tol_gap_rel(1e-7)
            .tol_feas(1e-7)
            // The QPs come scaled (torque normalized by its limit, slips dimensionless); 1e-7 is
            // far below what a torque command resolves.
            .equilibrate_enable(false)
            .build()
            .unwrap_or_default();
        Clarabel { settings }
    }
}

fn csc(rows: usize, cols: usize, at: impl Fn(usize, usize) -> f64, upper_only: bool) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..cols {
        for i in 0..rows {
            if upper_only && i > j {
                continue;
            }
            let v = at(i, j);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl Clarabel {
    fn run(
        &self,
        p: &CscMatrix<f64>,
        q: &[f64],
        a: &CscMatrix<f64>,
        b: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>, u32), QpError> {
        let cones = [SupportedConeT::NonnegativeConeT(b.len())];
        let mut s =
            DefaultSolver::new(p, q, a, b, &cones, self.settings.clone()).map_err(|_| QpError::Setup)?;
        s.solve();
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok((s.solution.x.clone(), s.solution.z.clone(), s.solution.iterations))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Err(QpError::Infeasible),
            _ => Err(QpError::NotConverged),
        }
    }
}

impl QpSolver for Clarabel {
    /// The four wheels as one block-diagonal problem: one factorization instead of four.
    fn solve_wheels(
        &mut self,
        qps: &[DenseQp; 4],
        x: &mut [[f64; evsc_core::lower::MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let offs: Vec<usize> = qps
            .iter()
            .scan(0, |o, qp| {
                let r = *o;
                *o += qp.nv;
                Some(r)
            })
            .collect();
        let coffs: Vec<usize> = qps
            .iter()
            .scan(0, |o, qp| {
                let r = *o;
                *o += qp.nc;
                Some(r)
            })
            .collect();
        let n: usize = qps.iter().map(|q| q.nv).sum();
        let m: usize = qps.iter().map(|q| q.nc).sum();
        let (mut pc, mut pr, mut pv) = (vec![0], Vec::new(), Vec::new());
        let (mut ac, mut ar, mut av) = (vec![0], Vec::new(), Vec::new());
        let (mut q, mut b) = (Vec::with_capacity(n), Vec::with_capacity(m));
        for (w, qp) in qps.iter().enumerate() {
            for j in 0..qp.nv {
                for i in 0..=j {
                    if qp.p[i][j] != 0.0 {
                        pr.push(offs[w] + i);
                        pv.push(qp.p[i][j]);
                    }
                }
                pc.push(pr.len());
                for i in 0..qp.nc {
                    if qp.a[i][j] != 0.0 {
                        ar.push(coffs[w] + i);
                        av.push(qp.a[i][j]);
                    }
                }
                ac.push(ar.len());
            }
            q.extend_from_slice(&qp.q[..qp.nv]);
            b.extend_from_slice(&qp.b[..qp.nc]);
        }
        let p = CscMatrix::new(n, n, pc, pr, pv);
        let a = CscMatrix::new(m, n, ac, ar, av);
        match self.run(&p, &q, &a, &b) {
            Ok((sol, _, it)) => {
                for (w, qp) in qps.iter().enumerate() {
                    x[w][..qp.nv].copy_from_slice(&sol[offs[w]..offs[w] + qp.nv]);
                }
                [Ok(it); 4]
            }
            Err(e) => [Err(e); 4],
        }
    }

    fn solve(&mut self, qp: &DenseQp, x: &mut [f64], z: &mut [f64]) -> Result<u32, QpError> {
        let (n, m) = (qp.nv, qp.nc);
        let p = csc(n, n, |i, j| qp.p[i][j], true);
        let a = csc(m, n, |i, j| qp.a[i][j], false);
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let mut s = DefaultSolver::new(&p, &qp.q[..n], &a, &qp.b[..m], &cones, self.settings.clone())
            .map_err(|_| QpError::Setup)?;
        s.solve();
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                x[..n].copy_from_slice(&s.solution.x);
                z[..m].copy_from_slice(&s.solution.z);
                Ok(s.solution.iterations)
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Err(QpError::Infeasible),
            _ => Err(QpError::NotConverged),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evsc_core::lower::{build_qp, LowerSettings, WheelProblem, MAX_CONS, MAX_LOWER_HORIZON, MAX_VARS};

    fn settings() -> LowerSettings {
        LowerSettings::from_params(&evsc_core::params::Params::default())
    }

    #[allow(clippy::needless_range_loop)]
    fn kkt(qp: &DenseQp, x: &[f64], z: &[f64]) -> (f64, f64, f64) {
        let (n, m) = (qp.nv, qp.nc);
        let mut stat: f64 = 0.0;
        for i in 0..n {
            let mut r = qp.q[i];
            for j in 0..n {
                // P is stored full (symmetric).
                r += qp.p[i][j] * x[j];
            }
            for k in 0..m {
                r += qp.a[k][i] * z[k];
            }
            stat = stat.max(r.abs());
        }
        let (mut infeas, mut comp): (f64, f64) = (0.0, 0.0);
        for k in 0..m {
            let ax: f64 = (0..n).map(|j| qp.a[k][j] * x[j]).sum();
            infeas = infeas.max(ax - qp.b[k]);
            comp = comp.max((z[k] * (qp.b[k] - ax)).abs());
            assert!(z[k] >= -1e-9);
        }
        (stat, infeas, comp)
    }

    #[test]
    fn the_solution_satisfies_kkt_and_tracks_the_slip() {
        let s = settings();
        let w = WheelProblem {
            omega: 21.0 * 0.97 / 0.31,
            vx_wheel: 21.0,
            torque_driver: -150.0,
            fx: -500.0,
            stiffness: 0.0,
            slip_ref: [-0.05; MAX_LOWER_HORIZON],
            slip_limit: 0.1,
        };
        let mut qp = DenseQp::default();
        build_qp(&s, &w, &mut qp);
        let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        Clarabel::default().solve(&qp, &mut x, &mut z).unwrap();
        let (stat, infeas, comp) = kkt(&qp, &x, &z);
        let scale = qp.p[0][0].abs().max(1.0);
        assert!(stat < 1e-6 * scale && infeas < 1e-7 && comp < 1e-6 * scale, "{stat} {infeas} {comp}");
        // The wheel is at −3 % and asked for −5 %: brake more (negative additional torque).
        assert!(x[0] < 0.0);
        assert!(x[..5].iter().all(|v| v.abs() <= 1.0 + 1e-9));
    }

    #[test]
    fn the_block_solve_equals_four_separate_solves() {
        let s = settings();
        let mut qps = [DenseQp::default(), DenseQp::default(), DenseQp::default(), DenseQp::default()];
        for (w, qp) in qps.iter_mut().enumerate() {
            let wp = WheelProblem {
                omega: 21.0 * (0.97 + 0.02 * w as f64) / 0.31,
                vx_wheel: 21.0,
                torque_driver: -100.0 + 50.0 * w as f64,
                fx: -400.0 + 300.0 * w as f64,
                stiffness: 5.0e4,
                slip_ref: [-0.04 + 0.03 * w as f64; MAX_LOWER_HORIZON],
                slip_limit: 0.08,
            };
            build_qp(&s, &wp, qp);
        }
        let mut c = Clarabel::default();
        let mut xs = [[0.0; MAX_VARS]; 4];
        let res = c.solve_wheels(&qps, &mut xs);
        for (w, qp) in qps.iter().enumerate() {
            assert!(res[w].is_ok());
            let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
            c.solve(qp, &mut x, &mut z).unwrap();
            for k in 0..qp.nv {
                assert!((x[k] - xs[w][k]).abs() < 1e-6, "wheel {w} var {k}: {} vs {}", x[k], xs[w][k]);
            }
        }
    }

    #[test]
    fn slack_keeps_an_unreachable_limit_solvable() {
        // A wheel spinning at +40 % with a 10 % limit: no torque brings it back within a step.
        let s = settings();
        let w = WheelProblem {
            omega: 21.0 * 1.4 / 0.31,
            vx_wheel: 21.0,
            torque_driver: 400.0,
            fx: 1500.0,
            stiffness: 0.0,
            slip_ref: [0.05; MAX_LOWER_HORIZON],
            slip_limit: 0.1,
        };
        let mut qp = DenseQp::default();
        build_qp(&s, &w, &mut qp);
        let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
        Clarabel::default().solve(&qp, &mut x, &mut z).unwrap();
        let (_, infeas, _) = kkt(&qp, &x, &z);
        assert!(infeas < 1e-7);
        // Full braking torque against the spin, and the slack is in use.
        assert!(x[0] < -0.99, "{}", x[0]);
        assert!(x[5] > 0.0);
    }
}
