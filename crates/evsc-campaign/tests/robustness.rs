//! The robustness campaign: the same seed gives the same figures whatever runs it (one thread,
//! several, or the specifications read back as `evsc batch` and `evsc.dist` read them).

use evsc_campaign::batch::{parse_specs, run_all};
use evsc_campaign::robustness::{self, Dispersions, RobustTest};
use evsc_sim::params::SimParams;
use std::sync::atomic::AtomicBool;

fn small() -> Dispersions {
    Dispersions {
        runs: 4,
        tests: vec![
            RobustTest {
                id: None,
                scenario: "iso3888-2".into(),
                speed: Some(50.0),
                mu: [0.5, 1.0],
                cones: Some(0),
                set: Default::default(),
            },
            RobustTest {
                id: None,
                scenario: "step-steer".into(),
                speed: None,
                mu: [0.3, 0.9],
                cones: None,
                set: Default::default(),
            },
        ],
        ..Dispersions::default()
    }
}

#[test]
fn a_seed_gives_the_same_figures_on_one_thread_on_two_and_read_back_as_a_batch() {
    let d = small();
    let p = SimParams::default();
    let controllers = ["esc".to_string(), "fixed".to_string()];
    let specs = robustness::specs(&d, &p, None, &[], &controllers);
    assert_eq!(specs.len(), 4 * 2 * 2);
    let never = AtomicBool::new(false);
    let one = run_all(&specs, 1, &|_| {}, &never);
    let two = run_all(&specs, 2, &|_| {}, &never);
    let text: String = specs.iter().map(|s| serde_json::to_string(s).unwrap() + "\n").collect();
    let back = parse_specs(&text, "specs.jsonl").unwrap();
    assert_eq!(back, specs, "the specifications read back as a batch's");
    let again = run_all(&back, 2, &|_| {}, &never);
    let figures = |r: &[evsc_campaign::batch::Record]| {
        serde_json::to_value(robustness::report(&d, &controllers, r).cells).unwrap()
    };
    let a = figures(&one);
    assert_eq!(a, figures(&two));
    assert_eq!(a, figures(&again));
    // Every run was judged (none an error), and the summaries agree to the bit.
    let report = robustness::report(&d, &controllers, &one);
    assert!(report.cells.iter().all(|c| c.errors == 0 && c.failure.runs == 4), "{report:?}");
    for (x, y) in one.iter().zip(&two) {
        let s = |r: &evsc_campaign::batch::Record| {
            r.summary.as_ref().map(|s| (s.spun, s.cone_hits, s.indices.p_gamma.to_bits()))
        };
        assert_eq!(s(x), s(y), "{}", x.id);
    }
    // The plant changes, the controllers' model does not: no key outside the plant and sensors.
    assert!(specs
        .iter()
        .all(|s| s.overrides.keys().all(|k| k.starts_with("plant.") || k.starts_with("sensors."))));
}

#[test]
fn the_sine_with_dwell_runs_at_the_nominal_cars_amplitude_on_every_road() {
    let d = Dispersions {
        runs: 2,
        tests: vec![RobustTest {
            id: None,
            scenario: "sine-dwell".into(),
            speed: None,
            mu: [0.3, 0.35],
            cones: None,
            set: Default::default(),
        }],
        ..Dispersions::default()
    };
    let p = SimParams::default();
    let dir = std::env::temp_dir().join(format!("evsc-robust-{}", std::process::id()));
    let scenarios = robustness::prepare_scenarios(&d, &p, &dir).unwrap();
    let specs = robustness::specs(&d, &p, None, &scenarios, &["esc".to_string()]);
    let records = run_all(&specs, 1, &|_| {}, &AtomicBool::new(false));
    std::fs::remove_dir_all(&dir).unwrap();
    // On μ 0.35 the slowly increasing steer would not define A: the nominal car's A is given.
    for r in &records {
        assert!(r.error.is_none(), "{}: {:?}", r.id, r.error);
        let s = r.summary.as_ref().unwrap();
        let a = s.maneuver["a_deg"].as_f64().unwrap();
        assert!((a - evsc_campaign::fmvss_a(&p).unwrap()).abs() < 1e-9);
    }
}
