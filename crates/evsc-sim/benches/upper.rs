//! One upper-layer solve at N = 10 and N = 30 on the recorded dlc-decel instances, warm-started
//! as in closed loop (each iteration solves the next instance of the run), and the pieces of a
//! Newton iteration's lower bound timed alone: one model-and-tire linearization (plain and with
//! the slip curvature) and one Riccati sweep of N stages.

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::UpperSolver;
use evsc_core::vehicle::three_dof::Model;
use nalgebra::Vector3;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let set = evsc_sim::record::parse(evsc_sim::record::SHIPPED).expect("shipped set parses");
    let p = Params::default();
    for n in [10usize, 30] {
        for (name, mut solver) in [
            ("pmp", Box::new(PmpSolver::default()) as Box<dyn UpperSolver>),
            ("pmp-newton", Box::new(NewtonSolver::default()) as Box<dyn UpperSolver>),
        ] {
            let mut k = 0;
            c.bench_function(&format!("upper_{name}_n{n}"), |b| {
                b.iter(|| {
                    let mut ocp = set.instances[k % set.instances.len()].ocp;
                    ocp.horizon = n;
                    k += 1;
                    black_box(solver.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0))
                })
            });
        }
    }
    // The bound's pieces, on an instance from the middle of the run (the car braking in the lane
    // change) and the solution pmp-newton finds for it.
    let ocp = set.instances[set.instances.len() / 2].ocp;
    let model = Model::new(&p.vehicle, &p.tire, &ocp.context(&p.vehicle));
    let mut solver = NewtonSolver::default();
    solver.solve(&ocp, &p.vehicle, &p.tire, &|| 0.0);
    let (x, u) = (Vector3::from(ocp.x0), solver.inputs(ocp.horizon)[0]);
    c.bench_function("bound_linearize", |b| {
        b.iter(|| black_box(model.linearize(black_box(&x), black_box(&u))))
    });
    c.bench_function("bound_linearize_slip2", |b| {
        b.iter(|| black_box(model.linearize_with_slip_curvature(black_box(&x), black_box(&u))))
    });
    for n in [10usize, 30] {
        let mut o = ocp;
        o.horizon = n;
        let mut s = NewtonSolver::default();
        s.solve(&o, &p.vehicle, &p.tire, &|| 0.0);
        c.bench_function(&format!("bound_riccati_sweep_n{n}"), |b| b.iter(|| s.sweep(black_box(&o))));
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
