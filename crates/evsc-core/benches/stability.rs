//! Cost of one stability-index evaluation, as the controllers and the simulator call it every
//! control step, at states in each subspace.

use criterion::{criterion_group, criterion_main, Criterion};
use evsc_core::params::Params;
use evsc_core::stability::stability_index;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let p = Params::default();
    let (v, t, sp) = (&p.vehicle, &p.tire, &p.stability);
    // (vy, γ) in Θin, Θmid and Θout at 60 km/h, μ = 0.85, light braking.
    let states = [(0.05, 0.15), (-0.2, 0.4), (-1.0, 0.55)];
    c.bench_function("stability_index", |b| {
        let mut k = 0;
        b.iter(|| {
            let (vy, g) = states[k % 3];
            k += 1;
            black_box(stability_index(v, t, sp, 16.7, -1.0, 0.02, 0.85, black_box(vy), black_box(g)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
