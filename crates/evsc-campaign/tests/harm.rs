//! Online adaptation on a car the controller was not told: the van's plant, the controller on
//! the compact's tuning with the van's declared geometry (the built-in `van` set), true states.
//! The learning drive's understeer estimate against the plant's ISO 4138 figure, and do-no-harm in
//! step steers after it, against the same controller with the adaptation off.

use evsc_campaign::harm::{do_no_harm, learning_drive, measured, HarmRow, Learning, TOLERANCE};
use evsc_core::nmpc::Mode;
use evsc_core::online::OnlineCar;
use std::sync::OnceLock;

fn van() -> evsc_sim::params::SimParams {
    evsc_sim::params::builtin("van").unwrap()
}

fn learnt() -> &'static (OnlineCar, f64) {
    static L: OnceLock<(OnlineCar, f64)> = OnceLock::new();
    L.get_or_init(|| learning_drive(&van(), Mode::Adaptive).unwrap())
}

#[test]
fn online_adaptation_learns_the_understeer_of_a_car_it_was_not_told() {
    let p = van();
    let (car, kus) = learnt();
    let plant = evsc_calibrate::truth::plant_understeer(&p, 80.0, 0.3).unwrap();
    // The declared understeer is a quarter of the van's: the estimate is the data's, not the prior's.
    assert!(p.upper.reference_understeer < 0.5 * plant);
    assert!((kus / plant - 1.0).abs() <= 0.10, "learnt {kus:.6} against the plant's {plant:.6}");
    assert!(car.excited_time() > 20.0, "only {:.1} s in the linear range", car.excited_time());
    assert_eq!(car.handling(&p.core(), 22.0).weight, 1.0);
}

#[test]
fn after_learning_the_controller_leaves_a_healthy_car_alone() {
    let p = van();
    let (car, _) = learnt();
    let mut off = p;
    off.online.enabled = false;
    let rows = |q: &evsc_sim::params::SimParams, l: Option<OnlineCar>| -> Vec<HarmRow> {
        do_no_harm(q, &mut || measured(q, Learning::new(q, Mode::Adaptive, l))).unwrap()
    };
    let declared = rows(&off, None);
    let adapted = rows(&p, Some(*car));
    for (d, a) in declared.iter().zip(&adapted) {
        eprintln!(
            "{:.1} g: declared {:+.1} %, learnt {:+.1} %",
            d.level_g,
            100.0 * (d.ratio() - 1.0),
            100.0 * (a.ratio() - 1.0)
        );
    }
    // On the declared (compact's) understeer the controller turns the van >5 % more than it would.
    assert!(!declared[0].holds(), "declared: {:+.3}", declared[0].ratio() - 1.0);
    // Below 0.5 g the learnt car is left within the tolerance.
    for a in adapted.iter().filter(|a| a.level_g < 0.5) {
        assert!(a.holds(), "{} g: {:+.3} beyond ±{TOLERANCE}", a.level_g, a.ratio() - 1.0);
    }
}

/// A few numbers in [0, 1) from a seed (xorshift64*): the same cars on every machine.
fn uniforms(seed: u64, n: usize) -> Vec<f64> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}

/// A random car within the parameter ranges, declared as it is (the geometry a user measures),
/// with tires of its own: mass, yaw inertia, CG position and height, each axle's cornering
/// stiffness and its grip. The controllers keep the compact's tuning until calibrated.
fn random_car(seed: u64) -> evsc_sim::params::SimParams {
    let u = uniforms(seed, 7);
    let lerp = |k: usize, lo: f64, hi: f64| lo + (hi - lo) * u[k];
    let mut p = evsc_sim::params::builtin("compact").unwrap();
    let v = &mut p.vehicle;
    let l = v.lf + v.lr;
    v.mass *= lerp(0, 0.85, 1.35);
    v.yaw_inertia *= lerp(1, 0.8, 1.4) * v.mass / 1650.0;
    v.lf = l * lerp(2, 0.40, 0.55);
    v.lr = l - v.lf;
    v.cg_height = lerp(3, 0.45, 0.70);
    p.plant.tire_front.scale_stiffness_y = lerp(4, 0.75, 1.2);
    p.plant.tire_rear.scale_stiffness_y = lerp(5, 0.75, 1.2);
    let grip = lerp(6, 0.9, 1.1);
    p.plant.tire_front.scale_mu_y = grip;
    p.plant.tire_rear.scale_mu_y = grip;
    p.validate().expect("a car within the ranges");
    p
}

#[test]
fn random_cars_calibrated_from_their_logs_are_left_alone_below_the_limit() {
    for seed in [11, 12, 13] {
        let p = random_car(seed);
        let cal = evsc_campaign::cars::Car::calibrated(format!("random-{seed}"), &p).unwrap().params;
        // The plant is the random car's; the controllers are on what calibrate made of its logs.
        assert_eq!(cal.car(), p.car());
        assert!(!cal.online.enabled, "a calibration switches the adaptation off");
        let rows =
            do_no_harm(&cal, &mut || measured(&cal, Learning::new(&cal, Mode::Adaptive, None))).unwrap();
        for r in &rows {
            eprintln!(
                "car {seed}: {:.1} g {:+.1} % (reference {:+.1} %)",
                r.level_g,
                100.0 * (r.ratio() - 1.0),
                100.0 * (r.reference / r.off - 1.0)
            );
        }
        for r in rows.iter().filter(|r| r.level_g < 0.5) {
            assert!(r.holds(), "car {seed} at {} g: {:+.3} beyond ±{TOLERANCE}", r.level_g, r.ratio() - 1.0);
        }
    }
}
