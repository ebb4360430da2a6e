//! The estimator on the plant, through the car's sensors (the built-in `realistic` set): each
//! estimate against the plant's truth on short runs, the lateral filter's consistency, and the
//! sensor faults — flagged, the estimate bounded, the controller passive, nothing panics.

use evsc_campaign::battery::{builtin_with, uniform};
use evsc_campaign::controllers::make;
use evsc_core::control::{Controller, Measurement, Off, Output, Status};
use evsc_core::estimation::{Estimator, Observer, Sensors};
use evsc_sim::indices::summarize;
use evsc_sim::params::{builtin, SimParams};
use evsc_sim::runner::{run, RunOutput};
use evsc_sim::scenario::Scenario;
use evsc_sim::sensors::Fault;

fn realistic() -> SimParams {
    let mut p = builtin("realistic").unwrap();
    p.upper.max_time = 1.0;
    p
}

fn step_steer(mu: f64, ay_g: f64, duration: f64) -> Scenario {
    let mut s = builtin_with(
        "step-steer",
        &[("road", uniform(mu)), ("steering.angle_deg", None), ("steering.ay_g", Some(ay_g.into()))],
    )
    .unwrap();
    s.duration = duration;
    s.max_duration = duration;
    s
}

fn simulate(s: &Scenario, controller: &str, p: &SimParams) -> RunOutput {
    let mut c = make(controller, p).unwrap();
    run(s, p, c.as_mut(), &mut |_| {})
}

#[test]
fn speed_sideslip_and_friction_follow_the_plant_in_a_low_mu_step_steer() {
    let p = realistic();
    let out = simulate(&step_steer(0.35, 0.28, 4.0), "esc", &p);
    let e = summarize(&out).estimation.expect("esc ran on estimates");
    assert!(e.vx_rms_mps < 0.1, "{e:?}");
    assert!(e.vy_rms_mps < 0.4 && e.beta_rms_deg < 1.0, "{e:?}");
    // Friction starts at the dry road's and comes down to the road's once the tires tell.
    assert_eq!(out.log[1].est_mu, p.estimation.mu_initial);
    let err = e.mu_error_1s.expect("the step uses half the friction");
    assert!(err < 0.15, "{e:?}");
    assert_eq!(e.fault_periods, 0);
}

#[test]
fn the_speed_holds_through_mu_split_braking_and_the_low_side_is_found() {
    let p = realistic();
    let mut s = Scenario::builtin("mu-split-braking").unwrap();
    s.duration = 3.0;
    s.max_duration = 3.0;
    let out = simulate(&s, "esc", &p);
    let e = summarize(&out).estimation.unwrap();
    assert!(e.vx_rms_mps < 0.3, "{e:?}");
    let last = out.log.last().unwrap();
    let low = last.mu.iter().copied().fold(f64::INFINITY, f64::min);
    assert!((last.est_mu - low).abs() < 0.1, "told {} on a {low} side", last.est_mu);
}

/// Runs the estimator beside the `off` controller and keeps the lateral filter's normalised
/// innovations ν²/S, apart for the steer (the steering moving, and 0.1 s after: the tires' lag)
/// and the rest.
struct Nis {
    obs: Observer,
    steer: Vec<f64>,
    steady: Vec<f64>,
    last_delta: f64,
    since_steer: f64,
}

impl Controller for Nis {
    fn name(&self) -> &'static str {
        "off"
    }
    fn reset(&mut self) {}
    fn step(&mut self, m: &Measurement) -> Output {
        self.obs.step(&Sensors::of(m), &[m.torque_driver; 4]);
        let l = self.obs.lateral();
        self.since_steer =
            if (m.delta_f - self.last_delta).abs() > 1e-4 { 0.0 } else { self.since_steer + 0.01 };
        self.last_delta = m.delta_f;
        if m.t > 0.5 {
            let nis = l.innovation * l.innovation / l.innovation_var;
            if self.since_steer <= 0.1 {
                self.steer.push(nis)
            } else {
                self.steady.push(nis)
            }
        }
        Off.step(m)
    }
}

#[test]
fn the_lateral_filters_innovations_are_consistent() {
    let p = realistic();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for (mu, g) in [(0.9, 0.4), (0.35, 0.2)] {
        let mut c = Nis {
            obs: Observer::new(&p.core()),
            steer: Vec::new(),
            steady: Vec::new(),
            last_delta: 0.0,
            since_steer: 1.0,
        };
        run(&step_steer(mu, g, 4.0), &p, &mut c, &mut |_| {});
        let (steer, steady) = (mean(&c.steer), mean(&c.steady));
        let peak = c.steer.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "μ {mu}, {g} g: NIS over the steer's {} periods mean {steer:.3}, largest {peak:.2}; {steady:.3} over {} others",
            c.steer.len(),
            c.steady.len()
        );
        assert!(c.steer.len() >= 5 && c.steady.len() > 100);
        // A consistent filter has ν²/S distributed as χ²(1): mean 1, beyond 5.02 once in forty.
        // In the steer the model is at its worst (the tires' lag, which S holds: mean 0.38 and
        // 0.22, largest 1.07 and 0.84 here; without the lag in S mean 1.9 and 1.7, largest 7.8).
        // Elsewhere the model's noise is sized for the limit, which these turns do not reach:
        // conservative, but not a filter that ignores its measurement. (The whole run's mean, 0.10
        // before the lag was in S, was the steer's overconfidence averaged with the rest's caution.)
        assert!(peak <= 5.02 && steer >= 0.1, "μ {mu}: NIS in the steer mean {steer}, largest {peak}");
        assert!((0.003..=3.0).contains(&steady), "μ {mu}: mean NIS {steady} elsewhere");
    }
}

fn with_fault(fault: Fault, at: f64, size: f64) -> SimParams {
    let mut p = realistic();
    p.sensors.fault = fault;
    p.sensors.fault_at = at;
    p.sensors.fault_wheel = 1.0;
    p.sensors.fault_size = size;
    p
}

#[test]
fn sensor_faults_are_flagged_the_estimate_stays_bounded_and_the_controller_goes_passive() {
    let lane_change = |duration: f64| {
        let mut s = Scenario::builtin("dlc-decel").unwrap();
        s.duration = duration;
        s.max_duration = duration;
        s
    };
    // A stuck sensor shows only once the car changes speed (dlc-decel brakes from 4.5 s); the gyro
    // is checked against the wheels in calm driving (the straight before the step steer's step).
    let cases = [
        (Fault::WheelDropout, lane_change(2.5), 1.0, 0.0, 2.0),
        (Fault::WheelStuck, lane_change(5.5), 1.0, 0.0, 5.2),
        (Fault::GyroOffset, step_steer(0.9, 0.2, 1.5), 0.3, 0.06, 0.9),
        (Fault::Nan, lane_change(2.5), 1.0, 0.0, 2.0),
    ];
    for (fault, s, at, size, latest) in cases {
        let p = with_fault(fault, at, size);
        for controller in ["esc", "adaptive"] {
            let out = simulate(&s, controller, &p);
            assert!(
                out.failure.is_none() && out.spun_at.is_none(),
                "{fault:?} {controller}: {:?}",
                out.failure
            );
            // Flagged by the estimator's checks, or (a non-finite signal) by the plausibility
            // checks in front of it, which hold the last value and latch after their fault time:
            // then the estimator is not stepped and has no estimate to log.
            let flagged =
                out.log.iter().find(|l| l.est_faults > 0.0 || l.status == Status::SensorFault.code() as f64);
            let first = flagged.unwrap_or_else(|| panic!("{fault:?} {controller}: never flagged")).t;
            assert!(first > at && first < latest, "{fault:?} {controller}: flagged at {first}");
            for l in out.log.iter().filter(|l| l.t > first) {
                assert_eq!(l.status, Status::SensorFault.code() as f64, "{fault:?} {controller} at {}", l.t);
                assert_eq!(l.torque_add, [0.0; 4]);
                let latched = fault == Fault::Nan && l.est_vx.is_nan();
                assert!(
                    latched || (l.est_vx.is_finite() && (l.est_vx - l.vx).abs() < 2.0),
                    "{fault:?}: {} vs {}",
                    l.est_vx,
                    l.vx
                );
            }
        }
    }
    // Healthy sensors raise nothing: in a lane change, nor with the car sliding at low speed on
    // μ 0.35 (ISO 3888-2 at 27 km/h, where ay / Vx is no yaw rate; it once raised a gyro fault).
    let mut sliding = builtin_with("iso3888-2", &[("road", uniform(0.35))]).unwrap();
    sliding.speed.initial_kmh = 27.0;
    for s in [lane_change(5.5), sliding] {
        let out = simulate(&s, "adaptive", &realistic());
        let false_alarm = out.log.iter().find(|l| l.est_faults > 0.0);
        assert!(
            false_alarm.is_none(),
            "{}: fault bits {:?}",
            s.name,
            false_alarm.map(|l| (l.t, l.est_faults))
        );
    }
}
