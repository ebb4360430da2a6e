//! One upper-layer solve at N = 10 and N = 30 on the recorded dlc-decel instances, warm-started
//! as in closed loop (each iteration solves the next instance of the run).

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::UpperSolver;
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
}

criterion_group!(benches, bench);
criterion_main!(benches);
