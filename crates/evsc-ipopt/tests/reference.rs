//! IPOPT is the reference optimum: the PMP-Newton solution's cost is close to IPOPT's on the
//! recorded closed-loop instances, and the paper's PMP is measured against it too.
#![cfg(feature = "ipopt")]

use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::{evaluate, UpperSolver, MAX_HORIZON};
use evsc_ipopt::IpoptSolver;
use nalgebra::Vector3;

fn instances() -> Vec<evsc_core::upper::Ocp> {
    let text = include_str!("../../evsc-sim/data/upper_instances.json");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    v["instances"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| serde_json::from_value(i["ocp"].clone()).unwrap())
        .collect()
}

#[test]
fn ipopt_reports_the_cost_of_its_inputs_and_respects_the_bounds() {
    let p = Params::default();
    let ocp = instances()[100];
    let mut s = IpoptSolver::default();
    let st = s.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
    assert!(st.converged);
    let mut xs = [Vector3::zeros(); MAX_HORIZON + 1];
    let j = evaluate(&ocp, &p.vehicle, &p.tire, s.inputs(), None, &mut xs);
    assert!((j - st.cost).abs() <= 1e-9 * j.abs().max(1.0));
    // IPOPT's own objective is the multiple-shooting one: equal when its dynamics constraints hold.
    assert!((s.objective - j).abs() <= 1e-6 * j.abs().max(1.0), "{} vs {j}", s.objective);
    for u in s.inputs() {
        for k in 0..4 {
            assert!(u[k] >= ocp.u_low[k] - 1e-9 && u[k] <= ocp.u_up[k] + 1e-9);
        }
    }
}

#[test]
fn pmp_newton_cost_is_close_to_ipopt() {
    let p = Params::default();
    let all = instances();
    let mut gaps = Vec::new();
    let (mut ip, mut nw) = (IpoptSolver::default(), NewtonSolver::default());
    // Every 8th instance, solved in order so that both warm-start as in closed loop.
    for ocp in all.iter().step_by(8) {
        let a = ip.solve(ocp, &p.vehicle, &p.tire, &|| 0.0);
        let b = nw.solve(ocp, &p.vehicle, &p.tire, &|| 0.0);
        assert!(a.converged);
        gaps.push((b.cost - a.cost) / a.cost.abs().max(1e-12));
    }
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    let p95 = gaps[(gaps.len() - 1) * 95 / 100];
    assert!(median <= 0.01, "median gap {median}");
    assert!(p95 <= 0.05, "p95 gap {p95}");
}

/// The OCP is not convex (tire saturation, the barrier): two solvers started alike may still end
/// in different local optima. Measured on these 18 (instance, N): 17 agree to 1e-7 of the cost; in
/// the other (instance 7 of the sample, N = 30) the two optima differ by 17 %. Asked: 1e-6 on at
/// least 16 of 18.
#[test]
fn exact_hessian_multiple_shooting_finds_the_limited_memory_single_shooting_optimum() {
    let p = Params::default();
    let all = instances();
    let (mut agree, mut total) = (0, 0);
    let mut worst_u: f64 = 0.0;
    for ocp in all.iter().step_by(60) {
        for n in [10, 30] {
            let mut ocp = *ocp;
            ocp.horizon = n;
            // Cold starts: each solver on its own from the held previous input.
            let (mut ex, mut lb) = (IpoptSolver::default(), evsc_ipopt::IpoptLbfgs::default());
            let a = ex.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
            let b = lb.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
            assert!(a.converged && b.converged, "N = {n}");
            assert!(a.iterations > 0);
            total += 1;
            if (a.cost - b.cost).abs() <= 1e-6 * b.cost.abs().max(1e-12) {
                agree += 1;
                for (ua, ub) in ex.inputs().iter().zip(lb.inputs()) {
                    worst_u = worst_u.max((ua - ub).amax());
                }
            }
        }
    }
    assert!(agree + 2 >= total, "only {agree} of {total} optima agree");
    // Where the costs agree, so do the slip ratios.
    assert!(worst_u < 1e-4, "slip ratios differ by {worst_u:e}");
}
