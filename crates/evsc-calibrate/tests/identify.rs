//! The fit recovers what the plant is: driven through the standard manoeuvres, from exact states
//! within 2 %, from the car's sensors within the calibration's targets; and it refuses what the
//! logs cannot tell.

use evsc_calibrate::{calibrate, drive, truth, Calibration, Declared, Fitted, Log};
use evsc_sim::params::{load, SimParams};

fn car(name: &str) -> SimParams {
    load(Some(std::path::Path::new(name))).unwrap()
}

fn fit(p: &SimParams, sensors: bool) -> Calibration {
    let logs: Vec<Log> = drive::drive(p, sensors).unwrap().into_iter().map(|d| d.log).collect();
    calibrate(&logs, &Declared::of(&p.core())).unwrap()
}

fn v(f: &Fitted) -> f64 {
    f.as_ref().unwrap_or_else(|why| panic!("not identified: {why}")).value
}

fn within(what: &str, got: f64, truth: f64, share: f64) {
    assert!(
        (got / truth - 1.0).abs() <= share,
        "{what}: {got} against the plant's {truth} (more than ±{share})"
    );
}

/// Kus at 80 km/h, as the calibration gives it to the reference.
fn kus_80(c: &Calibration) -> f64 {
    let s = 80.0 / 3.6;
    v(&c.understeer) + c.understeer_speed.as_ref().map_or(0.0, |e| e.value) * s * s
}

#[test]
fn exact_states_give_the_plants_understeer_and_axles_within_two_percent() {
    for name in ["compact", "sports"] {
        let p = car(name);
        let c = fit(&p, false);
        within(&format!("{name} Kus"), kus_80(&c), truth::plant_understeer(&p, 80.0, 0.4).unwrap(), 0.02);
        let (cf, cr) = truth::plant_cornering(&p);
        within(&format!("{name} Cf"), v(&c.cornering_front), cf, 0.02);
        within(&format!("{name} Cr"), v(&c.cornering_rear), cr, 0.02);
        // Exact states: no offsets, no roll in the accelerometer.
        assert!(v(&c.roll_gradient).abs() < 2e-4, "{name}: roll {}", v(&c.roll_gradient));
        assert!(v(&c.gyro_offset).abs() < 1e-4 && v(&c.steering_offset).abs() < 1e-4);
        // The fitted bicycle gives the measured yaw gain and response times.
        assert!(c.gain.len() >= 3 && c.steps.len() >= 6);
        for g in &c.gain {
            // The car's steady turns reach 0.4 g, where it is no longer quite linear.
            within(&format!("{name} gain at {:.0} m/s", g.speed), g.fitted, g.measured, 0.03);
        }
        for s in &c.steps {
            // Within three samples of the 100 Hz grid.
            assert!((s.fitted - s.measured).abs() <= 0.031, "{name} {}: {s:?}", s.log);
        }
    }
}

#[test]
fn the_cars_sensors_give_every_car_within_the_targets() {
    for name in ["compact", "suv", "van", "sports"] {
        let p = car(name);
        let c = fit(&p, true);
        within(&format!("{name} Kus"), kus_80(&c), truth::plant_understeer(&p, 80.0, 0.4).unwrap(), 0.10);
        let (cf, cr) = truth::plant_cornering(&p);
        within(&format!("{name} Cf"), v(&c.cornering_front), cf, 0.15);
        within(&format!("{name} Cr"), v(&c.cornering_rear), cr, 0.15);
        let s = &p.sensors;
        within(&format!("{name} roll"), v(&c.roll_gradient), s.roll_gradient, 0.10);
        assert!((v(&c.gyro_offset) - s.gyro_bias).abs() < 5e-4, "{name}: gyro {}", v(&c.gyro_offset));
        assert!((v(&c.ay_offset) - s.accel_bias_y).abs() < 0.02, "{name}: ay {}", v(&c.ay_offset));
        let steer = s.steering_offset / p.car().vehicle.steering_ratio;
        assert!((v(&c.steering_offset) - steer).abs() < 1e-4, "{name}: steering {}", v(&c.steering_offset));
        // Each value's interval holds the truth it is judged by, or is honest about its width.
        assert!(c.understeer.as_ref().unwrap().ci95 > 0.0);
    }
}

#[test]
fn logs_that_do_not_excite_the_car_refuse_what_they_cannot_tell() {
    let p = car("compact");
    let all = drive::manoeuvres(&p).unwrap();
    // Straight driving only: the offsets, nothing of the car.
    let mut straight = all[0].clone();
    straight.steering = evsc_sim::scenario::Steering::Driver;
    straight.duration = 8.0;
    straight.max_duration = 8.0;
    let log = drive::drive_one(&straight, &p, true).unwrap().log;
    let c = calibrate(&[log], &Declared::of(&p.core())).unwrap();
    assert!(c.steering_offset.is_ok() && c.gyro_offset.is_ok());
    for (what, f) in [("Kus", &c.understeer), ("Cf", &c.cornering_front), ("roll", &c.roll_gradient)] {
        let why = f.as_ref().expect_err(what);
        assert!(why.contains("steer") || why.contains("turn"), "{what}: {why}");
    }
    // Everything at 80 km/h: the car, but not how its understeer changes with speed.
    let one_speed: Vec<Log> = all
        .iter()
        .filter(|s| s.speed.initial_kmh == 80.0)
        .map(|s| drive::drive_one(s, &p, true).unwrap().log)
        .collect();
    let c = calibrate(&one_speed, &Declared::of(&p.core())).unwrap();
    assert!(c.understeer.is_ok() && c.roll_gradient.is_ok() && c.cornering_rear.is_ok());
    let keys = evsc_calibrate::output::keys(&c);
    let refused: Vec<_> = keys.iter().filter(|k| k.value.is_err()).map(|k| k.key).collect();
    assert!(refused.contains(&"upper.reference_understeer_speed"), "{refused:?}");
    let text = evsc_calibrate::output::to_toml(&c, "compact", &["a".into()], "r.md");
    assert!(text.contains("# upper.reference_understeer_speed: the logs are all at one speed"), "{text}");
    assert!(!text.contains("\nreference_understeer_speed ="), "{text}");
}

#[test]
fn the_written_file_loads_over_its_base_and_sets_only_what_was_identified() {
    let p = car("suv");
    let c = fit(&p, true);
    let text = evsc_calibrate::output::to_toml(&c, "suv", &["x.csv".into()], "r.md");
    let dir = std::env::temp_dir().join(format!("evsc-calibrate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("suv-cal.toml");
    std::fs::write(&path, &text).unwrap();
    let loaded = load(Some(&path)).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    // The base's car, plant included; the calibrated keys as identified (to the digits written).
    assert_eq!(loaded.vehicle, p.vehicle);
    assert_eq!(loaded.plant, p.plant);
    // The reference carries the handling curve: its small-Ay gradient and its cubic, which at ISO
    // 4138's range give the secant that was measured against the plant.
    assert!((loaded.upper.reference_understeer / v(&c.understeer_linear) - 1.0).abs() < 1e-3);
    assert!((loaded.upper.reference_understeer_cubic / v(&c.understeer_cubic) - 1.0).abs() < 1e-3);
    assert!(v(&c.understeer_cubic) > 0.0, "the understeer grows with Ay");
    let grid: Vec<f64> = (0..8).map(|i| (0.05 + 0.35 * i as f64 / 7.0) * evsc_core::G).collect();
    let (gm, cm) = (grid.iter().sum::<f64>() / 8.0, grid.iter().map(|a| a.powi(3)).sum::<f64>() / 8.0);
    let s = grid.iter().map(|a| (a - gm) * (a.powi(3) - cm)).sum::<f64>()
        / grid.iter().map(|a| (a - gm).powi(2)).sum::<f64>();
    let secant = loaded.upper.reference_understeer + s * loaded.upper.reference_understeer_cubic;
    assert!((secant / v(&c.understeer) - 1.0).abs() < 2e-3, "{secant} against {}", v(&c.understeer));
    // The tire's lateral scales are identified and written as comments only.
    assert!(text.contains("# lateral_scale_rear = ") && text.contains("identified, not set"), "{text}");
    assert_eq!(loaded.tire, p.tire);
    assert_eq!(loaded.lower, p.lower);
    // And `apply` gives the same controllers.
    let applied = evsc_calibrate::output::apply(&c, &p).unwrap();
    assert!((applied.estimation.roll_gradient / loaded.estimation.roll_gradient - 1.0).abs() < 1e-3);
    // The steering sensor's offset goes into the file as fitted.
    assert!((loaded.estimation.steering_offset - v(&c.steering_offset)).abs() < 1e-6);
}
