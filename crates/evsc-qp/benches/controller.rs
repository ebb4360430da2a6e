//! One step of controller A (ξ, reference, upper PMP-Newton, lower LMPC) on states of a dlc-decel
//! run, replayed in order as in closed loop, with the structured lower layer (`HingeNewton`, the
//! default), the dense interior-point solver and Clarabel side by side; and the four wheels' QPs of
//! one step alone with each backend (cold-started), and with the wheel model's condensing.

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_core::control::{Controller, Measurement};
use evsc_core::lower::hinge::HingeNewton;
use evsc_core::lower::ipm::DenseIpm;
use evsc_core::lower::{build_qp, condense, DenseQp, LowerSettings, QpSolver, WheelProblem, MAX_VARS};
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::upper::newton::NewtonSolver;
use evsc_qp::Clarabel;
use evsc_sim::params::SimParams;
use evsc_sim::runner::{run, wall_clock};
use evsc_sim::scenario::Scenario;
use std::hint::black_box;

fn lane_change_measurements(p: &SimParams) -> Vec<Measurement> {
    let s = Scenario::builtin("dlc-decel").expect("built-in scenario");
    let mut ctl = Nmpc::new(
        &p.core(),
        Mode::Adaptive,
        "adaptive",
        NewtonSolver::default(),
        DenseIpm::default(),
        wall_clock,
    );
    let out = run(&s, p, &mut ctl, &mut |_| {});
    // The measurements the controller saw during the lane change (4.5–8 s).
    out.log
        .iter()
        .filter(|l| l.t >= 4.5 && l.t <= 8.0)
        .map(|l| Measurement {
            t: l.t,
            vx: l.vx,
            vy: l.vy,
            yaw_rate: l.yaw_rate,
            ax: l.ax,
            ay: l.ay,
            delta_f: l.delta_f,
            omega: l.omega,
            torque_driver: l.torque_driver,
            mu: l.mu.iter().copied().fold(f64::INFINITY, f64::min),
        })
        .collect()
}

fn step<Q: QpSolver>(c: &mut Criterion, name: &str, p: &SimParams, ms: &[Measurement], qp: Q) {
    let mut ctl = Nmpc::new(&p.core(), Mode::Adaptive, "adaptive", NewtonSolver::default(), qp, wall_clock);
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            let m = &ms[k % ms.len()];
            k += 1;
            black_box(ctl.step(black_box(m)))
        })
    });
}

fn bench(c: &mut Criterion) {
    let p = SimParams::default();
    let ms = lane_change_measurements(&p);
    step(c, "controller_step_adaptive_hinge", &p, &ms, HingeNewton::default());
    step(c, "controller_step_adaptive_dense_ipm", &p, &ms, DenseIpm::default());
    step(c, "controller_step_adaptive_clarabel", &p, &ms, Clarabel::default());

    // One step's four wheel QPs (braking wheels tracking different slips).
    let s = LowerSettings::from_params(&p.core());
    let mut qps = [DenseQp::default(), DenseQp::default(), DenseQp::default(), DenseQp::default()];
    for (wp, qp) in WheelProblem::examples().iter().zip(qps.iter_mut()) {
        build_qp(&s, wp, qp);
    }
    let mut xs = [[0.0; MAX_VARS]; 4];
    let wheels = WheelProblem::examples().map(|w| condense(&s, &w));
    let mut hinge = HingeNewton::default();
    c.bench_function("lower_qps_hinge", |b| {
        b.iter(|| {
            xs = [[0.0; MAX_VARS]; 4];
            black_box(hinge.solve_wheel_qps(black_box(&wheels), &mut xs))
        })
    });
    c.bench_function("lower_condense_and_qps_hinge", |b| {
        b.iter(|| {
            xs = [[0.0; MAX_VARS]; 4];
            let w = WheelProblem::examples().map(|w| condense(&s, black_box(&w)));
            black_box(hinge.solve_wheel_qps(&w, &mut xs))
        })
    });
    for (wp, qp) in WheelProblem::examples().iter().zip(qps.iter_mut()) {
        build_qp(&s, wp, qp);
    }
    let mut dense = DenseIpm::default();
    c.bench_function("lower_qps_dense_ipm", |b| {
        b.iter(|| black_box(dense.solve_wheels(black_box(&qps), &mut xs)))
    });
    let mut clarabel = Clarabel::default();
    c.bench_function("lower_qps_clarabel", |b| {
        b.iter(|| black_box(clarabel.solve_wheels(black_box(&qps), &mut xs)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
