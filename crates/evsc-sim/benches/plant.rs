//! Cost of one plant step (RK4, four Magic Formula tires) in a steady cornering state.

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_sim::params::SimParams;
use evsc_sim::plant::{Input, Plant};
use evsc_sim::road::Road;
use std::hint::black_box;

fn plant_step(c: &mut Criterion) {
    let p = SimParams::default();
    let mut plant = Plant::new(&p, Road::Uniform { mu: 0.8 }, 20.0);
    let u = Input { handwheel: 0.5, torque_cmd: [100.0; 4] };
    for _ in 0..2000 {
        plant.step(&u);
    }
    let start = plant.state;
    c.bench_function("plant_step", |b| {
        b.iter(|| {
            plant.step(black_box(&u));
            if plant.t > 100.0 {
                plant.state = start;
                plant.t = 0.0;
            }
        })
    });
}

criterion_group!(benches, plant_step);
criterion_main!(benches);
