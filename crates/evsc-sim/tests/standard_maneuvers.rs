//! The standard test battery: run-until-done, failure wording, targets found by steady-state
//! searches, and the figures of each built-in maneuver.

use evsc_core::control::Off;
use evsc_sim::indices::summarize;
use evsc_sim::params::SimParams;
use evsc_sim::runner::{
    run, slowly_increasing_steer, steady_handwheel, RunOutput, TurnTarget, VEHICLE_LENGTH,
};
use evsc_sim::scenario::{Direction, Scenario, Steering};

fn simulate(s: &Scenario) -> RunOutput {
    run(s, &SimParams::default(), &mut Off, &mut |_| {})
}

fn parse(text: &str) -> Result<Scenario, String> {
    evsc_config::from_toml_str::<Scenario>(text, "s.toml").map_err(|e| e.to_string())
}

#[test]
fn a_lane_change_goes_on_until_the_car_has_passed_the_course() {
    // dlc-decel at 60 km/h on a dry road: the nominal 11 s end the run 63 m short of the exit.
    let mut s = Scenario::builtin("dlc-decel").unwrap();
    s.road = s.road.with_mu(0.9);
    s.speed.initial_kmh = 60.0;
    let out = simulate(&s);
    let sum = summarize(&out);
    assert!(sum.completed, "{sum:?}");
    assert_eq!(sum.failure, None);
    assert!(out.sim_time > s.duration + 1.0, "{}", out.sim_time);
    let exit = out.course.exit_x().unwrap();
    let last = out.log.last().unwrap();
    assert!(last.x >= exit + VEHICLE_LENGTH && out.log[out.log.len() - 2].x < exit + VEHICLE_LENGTH);
    assert!(sum.maneuver["exit_time_s"].as_f64().unwrap() > 11.0);
    assert_eq!(sum.maneuver["course"], "iso3888-1");
}

#[test]
fn a_car_too_slow_for_the_course_says_where_it_stopped() {
    let mut s = Scenario::builtin("dlc-decel").unwrap();
    s.road = s.road.with_mu(0.9);
    s.speed = evsc_sim::driver::SpeedProfile {
        initial_kmh: 50.0,
        t_start: 1.0,
        ax: -3.0,
        limit_kmh: None,
        ..s.speed
    };
    let sum = summarize(&simulate(&s));
    let f = sum.failure.clone().unwrap();
    assert!(
        !sum.completed && f.starts_with("stopped ") && f.ends_with(" m before the end of the course"),
        "{f}"
    );
    // Time running out instead: the same car at a constant crawl with a short cap.
    s.speed = evsc_sim::driver::SpeedProfile { initial_kmh: 20.0, ax: 0.0, ..s.speed };
    s.max_duration = 12.0;
    let sum = summarize(&simulate(&s));
    let f = sum.failure.unwrap();
    assert!(f.starts_with("time ran out ") && f.ends_with(" m before the end of the course"), "{f}");
}

#[test]
fn a_spin_is_named_with_its_time() {
    let sum = summarize(&simulate(&Scenario::builtin("dlc-decel").unwrap()));
    let f = sum.failure.unwrap();
    assert!(sum.spun && f.starts_with("spun at ") && f.ends_with(" s"), "{f}");
}

#[test]
fn validation_names_key_value_and_rule() {
    let base = Scenario::builtin("step-steer").unwrap().to_toml();
    let both = base.replace("angle_deg = 40.0", "angle_deg = 40.0\nay_g = 0.4");
    assert!(parse(&both).unwrap_err().contains("exactly one of steering.angle_deg and steering.ay_g"));
    let neither = base.replace("angle_deg = 40.0", "");
    assert!(parse(&neither).unwrap_err().contains("steering.angle_deg"));
    let short = base.replace("max_duration = 60.0", "max_duration = 2.0");
    assert!(parse(&short).unwrap_err().contains("max_duration = 2"), "{}", parse(&short).unwrap_err());
    let gate =
        Scenario::builtin("iso3888-2").unwrap().to_toml().replace("mode = \"coast\"", "mode = \"track\"");
    assert!(parse(&gate).unwrap_err().contains("speed.release_x"));
    let full = Scenario::builtin("mu-split-accel")
        .unwrap()
        .to_toml()
        .replace("limit_kmh = 60.0", "limit_kmh = 10.0");
    assert!(parse(&full).unwrap_err().contains("speed.limit_kmh = 10"));
    let hold =
        Scenario::builtin("braking-in-turn").unwrap().to_toml().replace("radius_m = 100.0", "radius_m = 2.0");
    assert!(parse(&hold).unwrap_err().contains("steering.radius_m = 2"));
}

#[test]
fn a_slowly_increasing_steer_needs_0_375_g() {
    let mut s = Scenario::builtin("sine-dwell").unwrap();
    let sis = slowly_increasing_steer(&s, &SimParams::default()).unwrap();
    assert!(sis.max_ay_g >= 0.375 && sis.slope_g_per_deg > 0.0);
    // The car is symmetric: both directions agree.
    assert!((sis.a_left_deg - sis.a_right_deg).abs() < 0.01 * sis.a_deg, "{sis:?}");
    s.road = s.road.with_mu(0.3);
    assert_eq!(slowly_increasing_steer(&s, &SimParams::default()), None);
    // A sine with dwell that needs A cannot run there, and says why.
    let f = summarize(&simulate(&s)).failure.unwrap();
    assert!(f.contains("never reaches 0.375 g"), "{f}");
}

#[test]
fn sine_dwell_to_the_right_mirrors_the_left() {
    let mut s = Scenario::builtin("sine-dwell").unwrap();
    let gentle = |first| Steering::SineDwell {
        frequency: 0.7,
        dwell: 0.5,
        t_start: 1.0,
        first,
        amplitude_a: Some(1.5),
        amplitude_deg: None,
        a_deg: Some(20.0),
    };
    s.steering = gentle(Direction::Left);
    let left = summarize(&simulate(&s)).maneuver;
    s.steering = gentle(Direction::Right);
    let right = summarize(&simulate(&s)).maneuver;
    assert_eq!((left["direction"].as_str(), right["direction"].as_str()), (Some("left"), Some("right")));
    assert!((left["amplitude_deg"].as_f64().unwrap() - 30.0).abs() < 1e-9);
    assert!((left["amplitude_over_a"].as_f64().unwrap() - 1.5).abs() < 1e-9);
    for key in ["yaw_rate_peak_radps", "yaw_ratio_1s", "yaw_ratio_1_75s", "lateral_displacement_m"] {
        let (l, r) = (left[key].as_f64().unwrap(), right[key].as_f64().unwrap());
        assert!((l - r).abs() < 1e-6 * l.abs().max(1e-3), "{key}: {l} vs {r}");
    }
    // Displacement is towards the first steer, and 1.5 A is gentle enough to pass the yaw ratios.
    assert!(left["lateral_displacement_m"].as_f64().unwrap() > 0.0);
    assert_eq!(left["pass_lateral"], serde_json::Value::Null);
    assert_eq!(left["pass"], true);
}

#[test]
fn a_step_steer_to_a_lateral_acceleration() {
    let mut s = Scenario::builtin("step-steer").unwrap();
    s.steering = Steering::Step { angle_deg: None, ay_g: Some(0.4), rate_degps: 400.0, t_start: 1.0 };
    let out = simulate(&s);
    let m = summarize(&out).maneuver;
    let ay = m["steady_ay_mps2"].as_f64().unwrap();
    assert!((ay / (0.4 * evsc_core::G) - 1.0).abs() < 0.02, "{m:?}");
    assert_eq!(m["target_ay_g"], 0.4);
    assert!(m["angle_deg"].as_f64().unwrap() > 0.0);
    assert!(m["yaw_rate_gain_1ps"].as_f64().unwrap() > 0.0 && m["response_time_s"].as_f64().unwrap() > 0.0);
    // Out of reach: a clear failure before anything runs.
    s.steering = Steering::Step { angle_deg: None, ay_g: Some(1.4), rate_degps: 400.0, t_start: 1.0 };
    let sum = summarize(&simulate(&s));
    let f = sum.failure.unwrap();
    assert!(
        !sum.completed && f.starts_with("1.40 g is out of reach on this road (the car reaches 0."),
        "{f}"
    );
}

#[test]
fn the_steady_state_search_finds_a_circle() {
    let p = SimParams::default();
    let road = evsc_sim::road::Road::Uniform { mu: 0.9 };
    let ss = steady_handwheel(&road, &p, 0.01, 60.0, TurnTarget::Radius(-80.0)).unwrap();
    assert!((ss.radius_m + 80.0).abs() < 0.5, "{ss:?}");
    assert!(ss.handwheel_deg < 0.0);
}

#[test]
fn braking_in_a_turn_reports_the_deviations() {
    let out = simulate(&Scenario::builtin("braking-in-turn").unwrap());
    let sum = summarize(&out);
    let m = &sum.maneuver;
    assert_eq!(m["kind"], "braking-in-turn");
    let r = m["steady_radius_m"].as_f64().unwrap();
    assert!((r - 100.0).abs() < 1.0, "{m:?}");
    // 5 m/s² lateral on the circle.
    let g = m["steady_yaw_rate_radps"].as_f64().unwrap();
    assert!((g * g * r - 5.0).abs() < 0.15, "{m:?}");
    for key in ["yaw_rate_dev_1s_radps", "beta_dev_1s_deg", "path_deviation_1s_m", "path_deviation_end_m"] {
        assert!(m[key].as_f64().is_some(), "{key}: {m:?}");
    }
    assert_eq!(m["spun"], sum.spun);
}

#[test]
fn full_demand_ends_at_its_target_speed() {
    let mut s = Scenario::builtin("mu-split-accel").unwrap();
    s.road = s.road.with_mu(0.9);
    let out = simulate(&s);
    let sum = summarize(&out);
    assert!(sum.completed, "{sum:?}");
    let last = out.log.last().unwrap();
    assert!(last.vx >= 60.0 / 3.6 && out.log[out.log.len() - 2].vx < 60.0 / 3.6);
    // On a uniform road the figures are the straight ones; on the split road they are μ-split's.
    assert_eq!(sum.maneuver["kind"], "straight");
    let split = summarize(&simulate(&Scenario::builtin("mu-split-accel").unwrap()));
    assert_eq!(split.maneuver["kind"], "mu-split-accel");
    assert!(split.maneuver["time_slip_over_0_2_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_new_builtins_run_and_report_their_figures() {
    for name in ["iso3888-1", "iso3888-2"] {
        let s = Scenario::builtin(name).unwrap();
        let sum = summarize(&simulate(&s));
        let m = &sum.maneuver;
        assert_eq!(m["course"], name);
        let entry = m["entry_speed_kmh"].as_f64().unwrap();
        assert!((entry - s.speed.initial_kmh).abs() < 0.5, "{m:?}");
        // Coasting from the entry gate: slower at the exit.
        assert!(m["exit_speed_kmh"].as_f64().is_none_or(|v| v < entry), "{m:?}");
        assert_eq!(m["pass"], sum.completed && sum.cone_hits == 0 && !sum.spun);
    }
    let sum = summarize(&simulate(&Scenario::builtin("mu-split-braking").unwrap()));
    assert_eq!(sum.maneuver["kind"], "mu-split-braking");
    assert!(sum.maneuver["stopping_distance_m"].as_f64().unwrap() > 0.0);
    // No controller, no additional torque, no chatter.
    assert_eq!(sum.torque_oscillation.hf_share, 0.0);
    assert_eq!(sum.torque_oscillation.reversals_per_s, 0.0);
}

#[test]
fn the_iso_3888_2_driver_passes_at_every_speed_up_to_60_and_not_beyond_70() {
    // The uncontrolled car on μ 0.9: clean from walking pace to 60 km/h (the limit is 63 km/h),
    // spun from 70 km/h on; pass/fail is monotone in the entry speed.
    let mut s = Scenario::builtin("iso3888-2").unwrap();
    for kmh in [20.0, 30.0, 40.0, 50.0, 60.0] {
        s.speed.initial_kmh = kmh;
        let sum = summarize(&simulate(&s));
        assert!(sum.completed && sum.cone_hits == 0 && sum.maneuver["pass"] == true, "{kmh}: {sum:?}");
    }
    for kmh in [70.0, 90.0] {
        s.speed.initial_kmh = kmh;
        let sum = summarize(&simulate(&s));
        assert!(sum.spun && sum.maneuver["pass"] == false, "{kmh}: {sum:?}");
    }
    // On μ 0.6 the car still gets through at 50 km/h.
    s.road = s.road.with_mu(0.6);
    s.speed.initial_kmh = 50.0;
    let wet = summarize(&simulate(&s));
    assert!(wet.completed && wet.cone_hits == 0, "{wet:?}");
}

#[test]
fn the_iso_3888_1_driver_passes_at_80_on_a_dry_road() {
    let s = Scenario::builtin("iso3888-1").unwrap();
    assert_eq!(s.speed.initial_kmh, 80.0);
    let sum = summarize(&simulate(&s));
    assert!(sum.completed && sum.cone_hits == 0 && sum.maneuver["pass"] == true, "{sum:?}");
    // Not a course that anything passes: at 100 km/h the same driver leaves the lanes.
    let mut fast = s.clone();
    fast.speed.initial_kmh = 100.0;
    let sum = summarize(&simulate(&fast));
    assert!(sum.cone_hits > 0 && sum.maneuver["pass"] == false, "{sum:?}");
}

#[test]
fn the_example_scenarios_load_and_the_recovery_one_crosses_from_low_to_high_friction() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let s =
            Scenario::resolve(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(s.duration > 0.0, "{}", path.display());
        n += 1;
    }
    assert!(n >= 1);
    let s = Scenario::resolve(&format!("{dir}/mu-recovery.toml")).unwrap();
    assert_eq!((s.road.mu_at(0.0, 0.0), s.road.mu_at(200.0, 0.0)), (0.35, 0.9));
}
