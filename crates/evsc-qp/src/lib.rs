//! # evsc-qp
//!
//! Clarabel (an interior-point conic solver) as the lower layer's [`QpSolver`]: the dense QP
//! `min ½ xᵀPx + qᵀx, Ax ≤ b` becomes `Ax + s = b, s ∈ R₊ⁿᶜ` with P's upper triangle in CSC form.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use evsc_core::lower::{to_dense, DenseQp, QpError, QpSolver, WheelQp, MAX_CONS, MAX_VARS};

/// Clarabel with settings built once, and the four-wheel solver kept between calls: its sparsity
/// pattern is fixed, so a new step only overwrites the numbers and refactors numerically.
pub struct Clarabel {
    settings: DefaultSettings<f64>,
    block: Option<Block>,
    /// The four wheels' dense QPs, solved as one problem (taken while they are solved).
    bufs: Option<Box<[DenseQp; 4]>>,
}

/// The block-diagonal problem of the four wheels: its pattern, value buffers and solver.
struct Block {
    dims: [(usize, usize); 4],
    /// Per wheel, which entries of P (upper triangle) and A the pattern holds.
    p_mask: Box<[[[bool; MAX_VARS]; MAX_VARS]; 4]>,
    a_mask: Box<[[[bool; MAX_VARS]; MAX_CONS]; 4]>,
    pv: Vec<f64>,
    av: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    solver: DefaultSolver<f64>,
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
            // Keep every structural entry so that later steps can update the data in place.
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .build()
            .unwrap_or_default();
        Clarabel { settings, block: None, bufs: Some(Box::default()) }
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

impl Block {
    /// A new solver whose pattern is every nonzero of these QPs.
    fn new(
        qps: &[DenseQp; 4],
        old: Option<Block>,
        settings: &DefaultSettings<f64>,
    ) -> Result<Block, QpError> {
        let dims = qps.clone().map(|qp| (qp.nv, qp.nc));
        let (mut p_mask, mut a_mask) = match old {
            Some(b) if b.dims == dims => (b.p_mask, b.a_mask),
            _ => (Box::new([[[false; MAX_VARS]; MAX_VARS]; 4]), Box::new([[[false; MAX_VARS]; MAX_CONS]; 4])),
        };
        for (w, qp) in qps.iter().enumerate() {
            for j in 0..qp.nv {
                for i in 0..=j {
                    p_mask[w][i][j] |= qp.p[i][j] != 0.0;
                }
                for i in 0..qp.nc {
                    a_mask[w][i][j] |= qp.a[i][j] != 0.0;
                }
            }
        }
        let (n, m) = dims.iter().fold((0, 0), |(n, m), d| (n + d.0, m + d.1));
        let (mut pc, mut pr, mut ac, mut ar) = (vec![0], Vec::new(), vec![0], Vec::new());
        let (mut vo, mut co) = (0, 0);
        for (w, &(nv, nc)) in dims.iter().enumerate() {
            for j in 0..nv {
                pr.extend((0..=j).filter(|&i| p_mask[w][i][j]).map(|i| vo + i));
                pc.push(pr.len());
                ar.extend((0..nc).filter(|&i| a_mask[w][i][j]).map(|i| co + i));
                ac.push(ar.len());
            }
            vo += nv;
            co += nc;
        }
        let mut block = Block {
            dims,
            p_mask,
            a_mask,
            pv: vec![0.0; pr.len()],
            av: vec![0.0; ar.len()],
            q: vec![0.0; n],
            b: vec![0.0; m],
            solver: DefaultSolver::new(
                &CscMatrix::new(n, n, pc.clone(), pr.clone(), vec![0.0; pr.len()]),
                &vec![0.0; n],
                &CscMatrix::new(m, n, ac.clone(), ar.clone(), vec![0.0; ar.len()]),
                &vec![0.0; m],
                &[SupportedConeT::NonnegativeConeT(m)],
                settings.clone(),
            )
            .map_err(|_| QpError::Setup)?,
        };
        block.fill(qps);
        let Block { solver, pv, av, q, b, .. } = &mut block;
        solver.update_data(pv, q, av, b).map_err(|_| QpError::Setup)?;
        Ok(block)
    }

    /// Whether these QPs have the block's sizes and no nonzero outside its pattern.
    fn fits(&self, qps: &[DenseQp; 4]) -> bool {
        qps.iter().enumerate().all(|(w, qp)| {
            (qp.nv, qp.nc) == self.dims[w]
                && (0..qp.nv).all(|j| {
                    (0..=j).all(|i| self.p_mask[w][i][j] || qp.p[i][j] == 0.0)
                        && (0..qp.nc).all(|i| self.a_mask[w][i][j] || qp.a[i][j] == 0.0)
                })
        })
    }

    /// Copies the QPs' numbers into the value buffers, in the pattern's (CSC) order.
    fn fill(&mut self, qps: &[DenseQp; 4]) {
        let (mut kp, mut ka, mut kq, mut kb) = (0, 0, 0, 0);
        for (w, qp) in qps.iter().enumerate() {
            for j in 0..qp.nv {
                for i in (0..=j).filter(|&i| self.p_mask[w][i][j]) {
                    self.pv[kp] = qp.p[i][j];
                    kp += 1;
                }
                for i in (0..qp.nc).filter(|&i| self.a_mask[w][i][j]) {
                    self.av[ka] = qp.a[i][j];
                    ka += 1;
                }
            }
            self.q[kq..kq + qp.nv].copy_from_slice(&qp.q[..qp.nv]);
            self.b[kb..kb + qp.nc].copy_from_slice(&qp.b[..qp.nc]);
            kq += qp.nv;
            kb += qp.nc;
        }
    }

    fn update(&mut self, qps: &[DenseQp; 4]) -> Result<(), QpError> {
        self.fill(qps);
        let Block { solver, pv, av, q, b, .. } = self;
        solver.update_data(pv, q, av, b).map_err(|_| QpError::Setup)
    }
}

impl QpSolver for Clarabel {
    /// The four wheels' structured problems as their dense QPs, solved as one.
    fn solve_wheel_qps(
        &mut self,
        wheels: &[WheelQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let mut bufs = self.bufs.take().unwrap_or_default();
        for (w, b) in wheels.iter().zip(bufs.iter_mut()) {
            to_dense(w, b);
        }
        let out = self.solve_wheels(&bufs, x);
        self.bufs = Some(bufs);
        out
    }

    /// The four wheels as one block-diagonal problem: one factorization instead of four.
    fn solve_wheels(
        &mut self,
        qps: &[DenseQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let fits = self.block.as_ref().is_some_and(|b| b.fits(qps));
        if !fits {
            // A rebuilt pattern keeps the old one's entries, so alternating patterns settle.
            match Block::new(qps, self.block.take(), &self.settings) {
                Ok(b) => self.block = Some(b),
                Err(e) => {
                    self.block = None;
                    return [Err(e); 4];
                }
            }
        }
        let Some(block) = self.block.as_mut() else { return [Err(QpError::Setup); 4] };
        if fits && block.update(qps).is_err() {
            self.block = None;
            return [Err(QpError::Setup); 4];
        }
        let s = &mut block.solver;
        s.solve();
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let mut off = 0;
                for (w, qp) in qps.iter().enumerate() {
                    x[w][..qp.nv].copy_from_slice(&s.solution.x[off..off + qp.nv]);
                    off += qp.nv;
                }
                [Ok(s.solution.iterations); 4]
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                [Err(QpError::Infeasible); 4]
            }
            _ => [Err(QpError::NotConverged); 4],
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
    use evsc_core::lower::{build_qp, LowerSettings, WheelProblem, MAX_LOWER_HORIZON};

    fn settings() -> LowerSettings {
        LowerSettings::from_params(&evsc_core::params::Params::default())
    }

    /// 288 wheel problems: wheel slip from locked-ish to spinning, braking to driving torque, no
    /// to high tire stiffness, slip references around zero.
    fn wheel_examples() -> Vec<WheelProblem> {
        let mut v = Vec::new();
        for &slip in &[0.9, 0.97, 1.0, 1.04, 1.2, 1.5] {
            for &td in &[-600.0, -150.0, 0.0, 300.0] {
                for &stiffness in &[0.0, 3.0e4, 1.2e5] {
                    for &reference in &[-0.1, -0.02, 0.0, 0.05] {
                        v.push(WheelProblem {
                            omega: 21.0 * slip / 0.31,
                            vx_wheel: 21.0,
                            torque_driver: td,
                            fx: td / 0.31 * 0.8,
                            stiffness,
                            slip_ref: core::array::from_fn(|k| reference * (1.0 + 0.1 * k as f64)),
                            slip_limit: 0.08,
                        });
                    }
                }
            }
        }
        v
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

    fn cost(qp: &DenseQp, x: &[f64]) -> f64 {
        let n = qp.nv;
        (0..n).map(|i| x[i] * (qp.q[i] + 0.5 * (0..n).map(|j| qp.p[i][j] * x[j]).sum::<f64>())).sum()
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
        for (wp, qp) in WheelProblem::examples().iter().zip(qps.iter_mut()) {
            build_qp(&s, wp, qp);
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
    fn the_kept_solver_follows_new_data_and_new_patterns() {
        // One solver over a sequence of steps; each answer must equal a fresh solve's.
        let s = settings();
        let mut c = Clarabel::default();
        for step in 0..6 {
            let mut qps = [DenseQp::default(), DenseQp::default(), DenseQp::default(), DenseQp::default()];
            for (w, qp) in qps.iter_mut().enumerate() {
                let f = step as f64 + 0.5 * w as f64;
                let wp = WheelProblem {
                    omega: 21.0 * (0.95 + 0.01 * f) / 0.31,
                    vx_wheel: 21.0,
                    torque_driver: -200.0 + 40.0 * f,
                    fx: -600.0 + 150.0 * f,
                    stiffness: 2.0e4 * f,
                    slip_ref: [0.03 - 0.01 * f; MAX_LOWER_HORIZON],
                    slip_limit: 0.08,
                };
                build_qp(&s, &wp, qp);
                if step == 3 && w == 1 {
                    // An entry outside the pattern so far: the solver must be rebuilt, not misread.
                    qp.p[0][4] += 1.0;
                    qp.p[4][0] += 1.0;
                }
                if step == 4 && w == 1 {
                    // An entry of the pattern that is zero this time.
                    qp.a[4][0] = 0.0;
                }
            }
            let mut xs = [[0.0; MAX_VARS]; 4];
            let res = c.solve_wheels(&qps, &mut xs);
            for (w, qp) in qps.iter().enumerate() {
                assert!(res[w].is_ok(), "step {step}");
                let (mut x, mut z) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
                Clarabel::default().solve(qp, &mut x, &mut z).unwrap();
                // The same optimum (the minimizer may be flat along a slack within tolerance).
                let (fresh, kept) = (cost(qp, &x), cost(qp, &xs[w]));
                // Clarabel stops at a duality gap of 1e-7 on the whole block.
                assert!(
                    (fresh - kept).abs() <= 1e-6 * (1.0 + fresh.abs()),
                    "step {step} wheel {w}: {fresh} vs {kept}"
                );
                assert!((x[0] - xs[w][0]).abs() < 1e-5, "step {step} wheel {w}: {} vs {}", x[0], xs[w][0]);
            }
        }
    }

    #[test]
    fn the_dense_interior_point_backend_agrees_with_clarabel() {
        use evsc_core::lower::ipm::DenseIpm;
        let s = settings();
        let mut cases = 0;
        for w in wheel_examples() {
            let mut qp = DenseQp::default();
            build_qp(&s, &w, &mut qp);
            let (mut xc, mut zc) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
            let (mut xd, mut zd) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
            Clarabel::default().solve(&qp, &mut xc, &mut zc).unwrap();
            DenseIpm::default().solve(&qp, &mut xd, &mut zd).unwrap();
            let (stat, infeas, comp) = kkt(&qp, &xd, &zd);
            let scale = qp.p[0][0].abs().max(1.0);
            assert!(stat < 1e-6 * scale && infeas < 1e-8 && comp < 1e-6 * scale, "{w:?}");
            // The same optimum: equal costs (the minimizer itself may be flat in
            // a direction within the tolerances) and nearly the same torque.
            let (jc, jd) = (cost(&qp, &xc), cost(&qp, &xd));
            assert!((jc - jd).abs() <= 1e-6 * (1.0 + jc.abs()), "{w:?}: {jc} vs {jd}");
            assert!((xc[0] - xd[0]).abs() < 1e-3, "{w:?}: {} vs {}", xc[0], xd[0]);
            cases += 1;
        }
        assert_eq!(cases, 288);
    }

    /// The structured solver against Clarabel on the 288 wheel examples. Clarabel's own accuracy
    /// bounds the comparison: its torques move by about 1e-5 N·m between tolerances 1e-11 and
    /// 1e-12, and below 1e-12 it no longer reports "solved" on half the examples. So: where
    /// Clarabel solves to 1e-12, the torques agree to 2e-5 N·m; on every example the structured
    /// solution costs no more than Clarabel's at its default tolerance, within that tolerance.
    /// Against the dense interior-point solver at 1e-12 the closed-loop torques agree to 1e-6 N·m
    /// (`tests/controllers.rs`).
    #[test]
    fn the_structured_solver_gives_clarabels_torques_on_the_wheel_examples() {
        use evsc_core::lower::condense;
        use evsc_core::lower::hinge::HingeNewton;
        let s = settings();
        let torque_max = evsc_core::params::Params::default().vehicle.torque_add_max;
        let tight = |tol: f64| Clarabel {
            settings: DefaultSettingsBuilder::default()
                .verbose(false)
                .max_iter(200)
                .tol_gap_abs(tol)
                .tol_gap_rel(tol)
                .tol_feas(tol)
                // "Almost solved" held to the same tolerance.
                .reduced_tol_gap_abs(tol)
                .reduced_tol_gap_rel(tol)
                .reduced_tol_feas(tol)
                .presolve_enable(false)
                .build()
                .unwrap(),
            block: None,
            bufs: Some(Box::default()),
        };
        let (mut sharp, mut default) = (tight(1e-12), Clarabel::default());
        let hinge = HingeNewton::default();
        let (mut compared, mut worst, mut cases) = (0, 0.0_f64, 0);
        for w in wheel_examples() {
            let mut qp = DenseQp::default();
            build_qp(&s, &w, &mut qp);
            let wq = condense(&s, &w);
            let mut v = [0.0; MAX_LOWER_HORIZON];
            assert!(hinge.minimize(&wq, &mut v).is_some(), "{w:?}");
            // The QP's primal of the structured solution: torques, then the slacks.
            let mut xs = [[0.0; MAX_VARS]; 4];
            let r = HingeNewton::default().solve_wheel_qps(&[wq; 4], &mut xs);
            assert!(r.iter().all(|r| r.is_ok()));
            assert!((0..wq.n).all(|k| (xs[0][k] - v[k]).abs() <= 1e-12), "{w:?}: the same solve");
            let (mut xc, mut zc) = ([0.0; MAX_VARS], [0.0; MAX_CONS]);
            default.solve(&qp, &mut xc, &mut zc).unwrap();
            let (jh, jc) = (cost(&qp, &xs[0]), cost(&qp, &xc));
            // Within Clarabel's relative gap tolerance (its point may sit just outside
            // the feasible set, by its feasibility tolerance).
            assert!(jh <= jc + 1e-7 * jc.abs().max(1.0), "{w:?}: {jh} above Clarabel's {jc}");
            if sharp.solve(&qp, &mut xc, &mut zc).is_ok() {
                compared += 1;
                for k in 0..wq.n {
                    worst = worst.max(torque_max * (v[k] - xc[k]).abs());
                }
            }
            cases += 1;
        }
        assert_eq!(cases, 288);
        assert!(compared >= 100, "Clarabel solved {compared} of 288 to 1e-12");
        assert!(worst < 2e-5, "torques differ by up to {worst:e} N·m");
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
