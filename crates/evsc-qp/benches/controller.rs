//! One step of controller A (ξ, reference, upper PMP-Newton, lower LMPC with Clarabel) on states
//! of a dlc-decel run, replayed in order as in closed loop.

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_core::control::{Controller, Measurement};
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::upper::newton::NewtonSolver;
use evsc_qp::Clarabel;
use evsc_sim::params::SimParams;
use evsc_sim::runner::{run, wall_clock};
use evsc_sim::scenario::Scenario;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let p = SimParams::default();
    let core = p.core();
    let s = Scenario::builtin("dlc-decel").expect("built-in scenario");
    let mut ctl = Nmpc::new(
        &core,
        Mode::Adaptive,
        "adaptive",
        NewtonSolver::default(),
        Clarabel::default(),
        wall_clock,
    );
    let out = run(&s, &p, &mut ctl, &mut |_| {});
    // The measurements the controller saw during the lane change (4.5–8 s).
    let ms: Vec<Measurement> = out
        .log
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
        .collect();
    ctl.reset();
    let mut k = 0;
    c.bench_function("controller_step_adaptive", |b| {
        b.iter(|| {
            let m = &ms[k % ms.len()];
            k += 1;
            black_box(ctl.step(black_box(m)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
