//! Property-based tests of one controller step: random measurements, normal and extreme, fed to
//! the ESC baseline and to both NMPC controllers over short sequences. Whatever comes in, a
//! controller does not panic, hands back finite torques within its range, and answers a
//! non-finite measurement with zero torque and `Status::InvalidInput`.
//!
//! Bounded for CI (see `docs/reliability.md`, "Property-based tests"); `PROPTEST_CASES` runs more.

use evsc_core::control::{additional_torque_range, Controller, Measurement, Status};
use evsc_core::esc::Esc;
use evsc_core::lower::ipm::DenseIpm;
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;

/// `cases` by default, `PROPTEST_CASES` when set; never a regression file in the source tree.
fn config(cases: u32) -> ProptestConfig {
    // `Config::default()` reads `PROPTEST_CASES`; keep it when the variable is set.
    let mut c = ProptestConfig::default();
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = cases;
    }
    c.failure_persistence = None;
    c
}

/// A deterministic clock: step times are zero, and no run depends on the machine's speed.
fn clock() -> f64 {
    0.0
}

/// A value from `lo..hi`, or an extreme (±1e6, 0).
fn value(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => lo..hi,
        1 => Just(0.0),
        1 => Just(1e6),
        1 => Just(-1e6),
    ]
}

/// Number of fields of a [`Measurement`]: 9 scalars and 4 wheel speeds.
const FIELDS: usize = 13;

fn set(m: &mut Measurement, field: usize, x: f64) {
    match field {
        0 => m.t = x,
        1 => m.vx = x,
        2 => m.vy = x,
        3 => m.yaw_rate = x,
        4 => m.ax = x,
        5 => m.ay = x,
        6 => m.delta_f = x,
        7 => m.torque_driver = x,
        8 => m.mu = x,
        i => m.omega[i - 9] = x,
    }
}

/// A measurement: every field normal or extreme (speeds may be negative), and in about one of
/// six a NaN or an infinity in one random field.
fn measurement() -> impl Strategy<Value = Measurement> {
    let scalars = (
        value(0.0, 100.0),
        value(-5.0, 60.0),
        value(-5.0, 5.0),
        value(-2.0, 2.0),
        value(-12.0, 12.0),
        value(-12.0, 12.0),
        value(-0.6, 0.6),
        value(-1500.0, 1500.0),
        value(0.05, 1.5),
    );
    let omega = proptest::array::uniform4(value(-10.0, 250.0));
    let bad = proptest::option::weighted(
        1.0 / 6.0,
        (0..FIELDS, prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)]),
    );
    (scalars, omega, bad).prop_map(
        |((t, vx, vy, yaw_rate, ax, ay, delta_f, torque_driver, mu), omega, bad)| {
            let mut m = Measurement { t, vx, vy, yaw_rate, ax, ay, delta_f, omega, torque_driver, mu };
            if let Some((field, x)) = bad {
                set(&mut m, field, x);
            }
            m
        },
    )
}

/// What a controller may hand back: the additional torque's range on each wheel.
#[derive(Clone, Copy, Debug)]
enum Bound {
    /// ±`torque_add_max`, widened to cancel the driver's torque
    /// ([`additional_torque_range`]): the ESC releases a locking or spinning wheel completely.
    Widened,
    /// ±`torque_add_max`: the NMPC without its slip loops clips its torques to the limit.
    Limit,
}

fn check(c: &mut dyn Controller, bound: Bound, seq: &[Measurement], p: &Params) -> Result<(), TestCaseError> {
    let lim = p.vehicle.torque_add_max;
    for (k, m) in seq.iter().enumerate() {
        let o = c.step(m);
        let name = c.name();
        if m.first_non_finite().is_some() {
            prop_assert_eq!(o.torque_add, [0.0; 4], "{} step {}: {:?}", name, k, m);
            prop_assert_eq!(o.diag.status, Status::InvalidInput, "{} step {}: {:?}", name, k, m);
            continue;
        }
        let (lo, hi) = match bound {
            Bound::Widened => additional_torque_range(m.torque_driver, lim),
            Bound::Limit => (-lim, lim),
        };
        for (i, t) in o.torque_add.iter().enumerate() {
            prop_assert!(t.is_finite(), "{} step {} wheel {}: torque {} for {:?}", name, k, i, t, m);
            prop_assert!(
                (lo..=hi).contains(t),
                "{} step {} wheel {}: torque {} outside [{}, {}] for {:?}",
                name,
                k,
                i,
                t,
                lo,
                hi,
                m
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn esc_step_is_finite_and_bounded(seq in proptest::collection::vec(measurement(), 1..=20)) {
        let p = Params::default();
        check(&mut Esc::new(&p), Bound::Widened, &seq, &p)?;
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn nmpc_step_is_finite_and_bounded(
        seq in proptest::collection::vec(measurement(), 1..=20),
        adaptive in any::<bool>(),
        slip_control in any::<bool>(),
    ) {
        // With its slip loops (the default) the NMPC may release a wheel as far as the ESC does.
        let mut p = Params::default();
        p.lower.slip_control = slip_control;
        let bound = if slip_control { Bound::Widened } else { Bound::Limit };
        let (mode, name) = if adaptive { (Mode::Adaptive, "adaptive") } else { (Mode::Fixed, "fixed") };
        let mut c = Nmpc::new(&p, mode, name, NewtonSolver::from_params(&p), DenseIpm::default(), clock);
        check(&mut c, bound, &seq, &p)?;
    }
}
