//! The ESC baseline in closed loop on the bench's standard maneuvers: it must stabilize what the
//! uncontrolled car cannot, keep the wheels' slip bounded where its torque authority allows, and
//! leave a car that needs no help alone.

use evsc_campaign::controllers::make;
use evsc_sim::indices::summarize;
use evsc_sim::params::SimParams;
use evsc_sim::runner::{run, RunOutput};
use evsc_sim::scenario::Scenario;

fn simulate(scenario: &str, controller: &str, p: &SimParams) -> RunOutput {
    let s = Scenario::builtin(scenario).unwrap();
    let mut c = make(controller, p).unwrap();
    run(&s, p, c.as_mut(), &mut |_| {})
}

fn max_abs(out: &RunOutput, f: impl Fn(&evsc_sim::log::Sample) -> f64) -> f64 {
    out.log.iter().map(|s| f(s).abs()).fold(0.0, f64::max)
}

/// Longest stretch [s] a wheel spends beyond |κ| = `limit` above `vx_min`.
fn longest_slip_beyond(out: &RunOutput, wheel: usize, limit: f64, vx_min: f64) -> f64 {
    let dt = out.scenario.control_period;
    let (mut best, mut cur) = (0.0f64, 0.0);
    for s in &out.log {
        if s.vx > vx_min && s.slip[wheel].abs() > limit {
            cur += dt;
            best = best.max(cur);
        } else {
            cur = 0.0;
        }
    }
    best
}

#[test]
fn mu_split_braking_esc_keeps_the_car_straight_where_off_spins() {
    let p = SimParams::default();
    let off = simulate("mu-split-braking", "off", &p);
    let esc = simulate("mu-split-braking", "esc", &p);
    let (so, se) = (summarize(&off), summarize(&esc));
    assert!(so.spun, "{so:?}");
    assert!(!se.spun && se.completed, "{se:?}");
    let heading = |o: &RunOutput| max_abs(o, |s| s.psi).to_degrees();
    assert!(
        heading(&esc) < 8.0 && heading(&esc) < 0.5 * heading(&off),
        "{} vs {}",
        heading(&esc),
        heading(&off)
    );
    assert!(max_abs(&esc, |s| s.beta).to_degrees() < 5.0);
    // The high-μ (left) wheels keep rolling; the low-μ ones are released by all the authority
    // there is: once the driver's demand exceeds their grip plus torque_add_max they lock anyway.
    for w in [0, 2] {
        assert!(max_abs(&esc, |s| s.slip[w]) < 0.1, "wheel {w}");
    }
    let tmax = p.vehicle.torque_add_max;
    for s in esc.log.iter().filter(|s| s.vx > 5.0 && s.slip[3] < -0.5) {
        assert!(
            s.torque_add[3] > 0.95 * tmax,
            "t {}: rr locked with only {} N·m released",
            s.t,
            s.torque_add[3]
        );
    }
}

#[test]
fn with_the_authority_to_release_them_no_wheel_stays_locked_in_mu_split_braking() {
    // Additional torque up to the motors' peak: the slip loops can cancel any driver demand.
    let mut p = SimParams::default();
    p.vehicle.torque_add_max = p.plant.motor_torque_max;
    let esc = simulate("mu-split-braking", "esc", &p);
    assert!(summarize(&esc).completed);
    for w in 0..4 {
        let t = longest_slip_beyond(&esc, w, 0.2, 0.0);
        assert!(t <= 0.1 + 1e-9, "wheel {w}: {t} s beyond |κ| 0.2");
    }
    assert!(max_abs(&esc, |s| s.psi).to_degrees() < 3.0);
}

#[test]
fn mu_split_acceleration_spin_is_held_where_the_authority_allows() {
    let mut s = Scenario::builtin("mu-split-braking").unwrap();
    s.name = "mu-split-accel".into();
    s.speed.initial_kmh = 20.0;
    s.speed.t_start = 0.5;
    s.speed.ax = 6.0; // more than the road gives: the speed loop asks for the motors' peak
    s.duration = 3.0;
    s.stop_kmh = 0.0;
    let mut p = SimParams::default();
    p.vehicle.torque_add_max = p.plant.motor_torque_max;
    let mut c = make("esc", &p).unwrap();
    let esc = run(&s, &p, c.as_mut(), &mut |_| {});
    let mut off = make("off", &p).unwrap();
    let off = run(&s, &p, off.as_mut(), &mut |_| {});
    assert!(max_abs(&off, |s| s.slip[1]) > 1.0, "the low-μ wheels of the uncontrolled car spin");
    for w in 0..4 {
        let t = longest_slip_beyond(&esc, w, 0.2, 0.0);
        assert!(t <= 0.1 + 1e-9, "wheel {w}: {t} s beyond |κ| 0.2");
    }
    assert!(esc.log.last().unwrap().vx > 10.0, "and the car still accelerates");
}

#[test]
fn sine_with_dwell_esc_passes_the_yaw_criterion() {
    let p = SimParams::default();
    let out = simulate("sine-dwell", "esc", &p);
    let s = summarize(&out);
    assert!(!s.spun, "{s:?}");
    let r1 = s.maneuver["yaw_ratio_1s"].as_f64().unwrap();
    assert!(r1 <= 0.35, "yaw ratio at 1 s {r1}");
    let r175 = s.maneuver["yaw_ratio_1_75s"].as_f64().unwrap();
    assert!(r175 <= 0.20, "yaw ratio at 1.75 s {r175}");
    // FMVSS 126's responsiveness criterion: the car still moves sideways.
    assert!(s.maneuver["lateral_displacement_m"].as_f64().unwrap() >= 1.83);
}

#[test]
fn step_steer_esc_does_no_harm() {
    let p = SimParams::default();
    let off = summarize(&simulate("step-steer", "off", &p));
    let esc = summarize(&simulate("step-steer", "esc", &p));
    let steady = |s: &evsc_sim::indices::Summary| s.maneuver["steady_yaw_rate_radps"].as_f64().unwrap();
    let (o, e) = (steady(&off), steady(&esc));
    assert!(o > 0.1);
    assert!((e - o).abs() <= 0.1 * o, "steady yaw rate {e} vs {o}");
}
