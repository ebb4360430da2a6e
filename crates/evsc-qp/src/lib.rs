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
            .tol_gap_abs(1e-9)
            .tol_gap_rel(1e-9)
            .tol_feas(1e-9)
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

impl QpSolver for Clarabel {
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
        LowerSettings {
            horizon: 5,
            ts: 0.01,
            wheel_radius: 0.31,
            wheel_inertia: 1.2,
            torque_max: 600.0,
            gamma_kappa: 1e4,
            gamma_t: 1.0,
            gamma_rho: 1e6,
            slack_max: 0.05,
        }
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
    fn slack_keeps_an_unreachable_limit_solvable() {
        // A wheel spinning at +40 % with a 10 % limit: no torque brings it back within a step.
        let s = settings();
        let w = WheelProblem {
            omega: 21.0 * 1.4 / 0.31,
            vx_wheel: 21.0,
            torque_driver: 400.0,
            fx: 1500.0,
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
