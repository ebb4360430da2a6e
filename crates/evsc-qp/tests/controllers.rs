//! The two-layer controllers on the bench: what they must always do, whatever the tuning.

use evsc_core::control::{Controller, Measurement, Status};
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::upper::newton::NewtonSolver;
use evsc_qp::Clarabel;
use evsc_sim::params::SimParams;
use evsc_sim::runner::run;
use evsc_sim::scenario::Scenario;

/// A controller on a clock that stands still: the upper layer's wall-clock cap never cuts a solve
/// short, so what the tests see does not depend on the machine (or on a debug build's speed).
fn controller(mode: Mode) -> Nmpc<NewtonSolver, Clarabel> {
    let p = SimParams::default().core();
    Nmpc::new(&p, mode, "test", NewtonSolver::default(), Clarabel::default(), || 0.0)
}

fn cruise(vx: f64) -> Measurement {
    let p = SimParams::default();
    Measurement {
        vx,
        omega: [vx / p.vehicle.wheel_radius; 4],
        torque_driver: 30.0,
        mu: 0.8,
        ..Measurement::default()
    }
}

#[test]
fn slow_or_invalid_input_gives_zero_torque_with_its_status() {
    for mode in [Mode::Fixed, Mode::Adaptive] {
        let mut c = controller(mode);
        // Below the speed where the low-speed fade reaches zero.
        let o = c.step(&cruise(0.5 * SimParams::default().lower.vx_active));
        assert_eq!((o.torque_add, o.diag.status), ([0.0; 4], Status::Inactive));
        let mut m = cruise(20.0);
        m.yaw_rate = f64::NAN;
        let o = c.step(&m);
        assert_eq!((o.torque_add, o.diag.status), ([0.0; 4], Status::InvalidInput));
    }
}

#[test]
fn straight_cruising_needs_almost_no_additional_torque() {
    let mut c = controller(Mode::Adaptive);
    let mut last = [0.0; 4];
    for _ in 0..20 {
        last = c.step(&cruise(20.0)).torque_add;
    }
    for t in last {
        assert!(t.abs() < 0.1 * SimParams::default().vehicle.torque_add_max, "{last:?}");
    }
}

#[test]
fn in_a_lane_change_torques_stay_within_the_limit_and_the_log_holds_the_internals() {
    let mut s = Scenario::builtin("dlc-decel").unwrap();
    s.duration = 7.0;
    let p = SimParams::default();
    let mut c = controller(Mode::Adaptive);
    let out = run(&s, &p, &mut c, &mut |_| {});
    assert!(out.failure.is_none());
    let lim = p.vehicle.torque_add_max;
    assert!(out.log.iter().all(|l| l.torque_add.iter().all(|t| t.abs() <= lim + 1e-9)));
    let active: Vec<_> = out.log.iter().skip(1).filter(|l| l.status == 0.0).collect();
    assert!(active.len() > out.log.len() / 2);
    assert!(active.iter().all(|l| l.slip_limit_front.is_finite() && l.ctrl_yaw_rate_ref.is_finite()));
    // The controller acts during the lane change.
    assert!(out.log.iter().any(|l| l.torque_add.iter().any(|t| t.abs() > 50.0)));
}

#[test]
fn the_dense_and_the_clarabel_lower_layers_drive_the_same_closed_loop() {
    use evsc_core::lower::ipm::DenseIpm;
    let mut s = Scenario::builtin("dlc-decel").unwrap();
    s.duration = 7.0;
    let p = SimParams::default();
    let core = p.core();
    // A clock that stands still: the upper layer's time cap never cuts a solve short, so the runs
    // are deterministic (a debug build is far slower than the cap assumes).
    let still = || 0.0;
    let mut a = Nmpc::new(&core, Mode::Adaptive, "test", NewtonSolver::default(), Clarabel::default(), still);
    let mut b = Nmpc::new(&core, Mode::Adaptive, "test", NewtonSolver::default(), DenseIpm::default(), still);
    let (ra, rb) = (run(&s, &p, &mut a, &mut |_| {}), run(&s, &p, &mut b, &mut |_| {}));
    assert_eq!(ra.log.len(), rb.log.len());
    let worst = ra
        .log
        .iter()
        .zip(&rb.log)
        .flat_map(|(x, y)| x.torque_add.iter().zip(&y.torque_add).map(|(u, v)| (u - v).abs()))
        .fold(0.0f64, f64::max);
    // Both solve the same QPs to 1e-7; over 7 s of closed loop the torques stay within 1 N·m.
    assert!(worst < 1.0, "largest torque difference {worst} N·m");
}

/// Two controllers stepped with the same measurements; the first one's torques drive the car.
struct Both<A, B> {
    a: A,
    b: B,
    worst: f64,
    compared: usize,
}

impl<A: Controller, B: Controller> Controller for Both<A, B> {
    fn name(&self) -> &'static str {
        self.a.name()
    }
    fn reset(&mut self) {
        self.a.reset();
        self.b.reset();
    }
    fn step(&mut self, m: &evsc_core::control::Measurement) -> evsc_core::control::Output {
        let (oa, ob) = (self.a.step(m), self.b.step(m));
        use evsc_core::control::Status;
        if oa.diag.status == Status::Ok && ob.diag.status == Status::Ok {
            for (x, y) in oa.torque_add.iter().zip(&ob.torque_add) {
                self.worst = self.worst.max((x - y).abs());
            }
            self.compared += 1;
        }
        oa
    }
}

#[test]
fn the_structured_lower_layer_gives_the_dense_qps_torques_step_by_step() {
    use evsc_core::lower::hinge::HingeNewton;
    use evsc_core::lower::ipm::{DenseIpm, IpmSettings};
    for name in ["dlc-decel", "mu-split-braking"] {
        let s = Scenario::builtin(name).unwrap();
        let p = SimParams::default();
        let core = p.core();
        let still = || 0.0;
        let tight = DenseIpm::new(IpmSettings { max_iter: 100, tol: 1e-12 });
        let mut both = Both {
            a: Nmpc::new(
                &core,
                Mode::Adaptive,
                "hinge",
                NewtonSolver::default(),
                HingeNewton::default(),
                still,
            ),
            b: Nmpc::new(&core, Mode::Adaptive, "ipm", NewtonSolver::default(), tight, still),
            worst: 0.0,
            compared: 0,
        };
        let out = run(&s, &p, &mut both, &mut |_| {});
        assert!(out.failure.is_none() && out.spun_at.is_none(), "{name}");
        assert!(both.compared > 300, "{name}: {} steps compared", both.compared);
        eprintln!("{name}: {} steps compared, torques within {:.1e} N·m", both.compared, both.worst);
        assert!(both.worst < 1e-6, "{name}: torques differ by up to {} N·m", both.worst);
    }
}
