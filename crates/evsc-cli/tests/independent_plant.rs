//! The controller FMU on a vehicle model that is not evsc's: CommonRoad's multi-body BMW 320i,
//! driven through FMPy by `examples/independent_plant/run.py --quick` (docs/independent-plant.md).
//! Needs Python 3 with `commonroad-vehicle-models` and `fmpy` (`.ci/run` installs them); without
//! them the test fails and says so.

mod common;

use common::{evsc, TmpDir};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

/// Python never writes `__pycache__` into the repository, and its temporary files go into the
/// test's own folder.
fn python(tmp: &Path) -> Command {
    let mut c = Command::new("python3");
    c.env("PYTHONDONTWRITEBYTECODE", "1").env("TMPDIR", tmp);
    c
}

/// Fails, naming the pip line, unless Python 3 has FMPy and CommonRoad's vehicle models.
fn require_python_packages(d: &Path) {
    let probe = python(d).args(["-c", "import fmpy, vehiclemodels.vehicle_dynamics_mb"]).output();
    let why = match &probe {
        Ok(o) if o.status.success() => String::new(),
        Ok(o) => text(&o.stderr),
        Err(e) => format!("python3 does not run: {e}"),
    };
    assert!(
        why.is_empty(),
        "this test needs Python 3 with FMPy and CommonRoad's vehicle models: python3 -m pip install \
         'commonroad-vehicle-models==3.0.2' 'fmpy==0.3.32' (.ci/run installs them)\n{why}"
    );
}

/// Exports the FMU of the build under test into `d` and runs `run.py --quick` with `extra`
/// arguments; returns its JSON.
fn quick_run(d: &Path, extra: &[&str]) -> Value {
    require_python_packages(d);
    let fmu = d.join("evsc_controller.fmu");
    let o = evsc(&["export-fmu", "--platforms", "linux64", "--out", fmu.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let json = d.join("results.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/independent_plant/run.py");
    let o = python(d)
        .arg(&script)
        .args(["--quick", "--fmu", fmu.to_str().unwrap(), "--out", json.to_str().unwrap()])
        .args(["--evsc", env!("CARGO_BIN_EXE_evsc")])
        .args(extra)
        .output()
        .expect("python3 runs");
    println!("{}", text(&o.stdout));
    assert!(o.status.success(), "run.py failed:\n{}\n{}", text(&o.stdout), text(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

#[test]
fn the_controller_fmu_runs_commonroads_multibody_car_through_fmpy() {
    let d = TmpDir::new("evsc-independent-plant", "quick");
    let r = quick_run(&d, &[]);

    // The controller was calibrated from the car's own manoeuvres, not told: evsc calibrate's file
    // is the FMU's config_file. The BMW is neutral: a small-Ay gradient near 0, and its ISO 4138
    // secant slightly negative, which esc gets as the neutral reference (noted).
    let cal = &r["calibration"];
    assert_eq!(cal["mode"], "calibrated", "{cal}");
    let file = cal["file"].as_str().unwrap();
    let k0: f64 = file
        .lines()
        .find_map(|l| l.strip_prefix("reference_understeer = "))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no reference_understeer in {file}"));
    assert!(k0.abs() < 2e-4, "the neutral car's understeer {k0} in {file}");
    assert!(file.contains("understeer_gradient = 0  #") && file.contains("oversteers"), "{file}");
    assert!(file.contains("[online]\n") && file.contains("enabled = false"), "{file}");
    assert_eq!(r["config"]["config_file"], cal["file"]);
    assert_eq!(cal["logs"].as_array().unwrap().len(), 9, "{cal}");

    // Plumbing: every run of every controller ended as a run (no plant or FMU error), the FMU's
    // torques stayed finite and it never saw an invalid input (status 2: NaN or μ ≤ 0).
    let mut runs: Vec<&Value> = r["fmvss126"]["runs"].as_array().unwrap().iter().collect();
    for l in r["step_steer"]["levels"].as_array().unwrap() {
        runs.extend(l["runs"].as_object().unwrap().values());
    }
    runs.extend(r["mu_split_braking"]["runs"].as_object().unwrap().values());
    runs.extend(r["mu_split_accel"]["runs"].as_object().unwrap().values());
    assert_eq!(runs.len(), 3 * 4 + 4 + 4 + 4, "{}", r["config"]);
    for run in &runs {
        let who = format!("{} {}", run["controller"], run.get("amplitude_deg").unwrap_or(&Value::Null));
        assert!(run["failure"].is_null(), "{who}: {}", run["failure"]);
        assert_eq!(run["finite_torques"], true, "{who}");
        assert!(run["status_counts"].get("2").is_none(), "{who}: invalid inputs {}", run["status_counts"]);
        // Within ±torque_add_max (600 N·m), or as much as cancels the driver's torque (ABS).
        assert_eq!(run["periods_beyond_torque_range"], 0, "{who}: {}", run["max_abs_fmu_torque_nm"]);
        if run["controller"] == "off" {
            assert_eq!(num(&run["max_abs_fmu_torque_nm"], "off's torque"), 0.0, "{who}");
        }
    }
    // The controllers act: the FMU's torque reaches the wheels.
    for c in ["fixed", "adaptive", "esc"] {
        let t = num(&r["mu_split_braking"]["runs"][c]["max_abs_torque_add_nm"], "ΔT");
        assert!(t > 100.0, "{c}: at most {t} N·m in μ-split braking");
    }
    let by = |test: &str, c: &str| r[test]["runs"][c].clone();
    let step = &r["step_steer"]["levels"][0]["runs"];

    // Physics of the plant: off's steady yaw gain at 0.2 g is the linear bicycle's of CommonRoad's
    // parameters within 15 % (axes, steering ratio and tire stiffness put together right).
    let gain = num(&step["off"]["yaw_gain_per_s"], "off gain");
    let bike = num(&r["plant"]["bicycle"]["yaw_gain_80kmh_per_s"], "bicycle gain");
    assert!((gain / bike - 1.0).abs() <= 0.15, "off {gain}/s against the bicycle's {bike}/s");
    assert!((num(&step["off"]["steady_ay_g"], "ay") - 0.2).abs() < 0.002, "{}", step["off"]);
    // The controller reads the car in its own axes: its yaw-rate reference in the steady turn has
    // the car's sign and size (within 25 %: the reference model is not this car).
    let yr = num(&step["adaptive"]["steady_yaw_rate_ref_radps"], "yaw_rate_ref");
    let y = num(&step["adaptive"]["steady_yaw_rate_radps"], "yaw rate");
    assert!(y > 0.0 && (yr / y - 1.0).abs() < 0.25, "reference {yr} rad/s, car {y} rad/s");
    // Off and adaptive finish: the step steer settles, adaptive brakes to standstill and
    // accelerates to the target without a spin, and keeps the car in the lane.
    for c in ["off", "adaptive"] {
        assert_eq!(step[c]["completed"], true, "{c}: {}", step[c]);
        assert_eq!(step[c]["settled"], true, "{c}: {}", step[c]);
    }
    // Do no harm at 0.2 g: the calibrated controllers keep the yaw gain within ±5 % of off's.
    for c in ["fixed", "adaptive", "esc"] {
        assert_eq!(step[c]["do_no_harm"]["gain_ok"], true, "{c}: {}", step[c]);
    }
    for test in ["mu_split_braking", "mu_split_accel"] {
        let a = by(test, "adaptive");
        assert_eq!(a["completed"], true, "{test}: {a}");
        assert_eq!(a["spun"], false, "{test}: {a}");
        assert!(num(&a["max_abs_lateral_deviation_m"], "deviation") < 0.5, "{test}: {a}");
    }
    // FMVSS 126: adaptive does not spin where the uncontrolled car does (6.5 A).
    let fm = r["fmvss126"]["runs"].as_array().unwrap();
    let spun = |c: &str| -> Vec<bool> {
        fm.iter().filter(|x| x["controller"] == c).map(|x| x["spun"] == true).collect()
    };
    assert!(spun("off").contains(&true), "the uncontrolled car did not spin: {}", r["fmvss126"]["summary"]);
    assert!(!spun("adaptive").contains(&true), "{}", r["fmvss126"]["summary"]["adaptive"]);

    // Wheels keep rolling: without control the μ-split braking locks the low-μ wheels (the test
    // can fail); esc keeps every wheel within 0.2 slip but for ≤ 0.1 s at ≥ 15 km/h.
    let lock = |c: &str| num(&by("mu_split_braking", c)["longest_slip_over_0_2_s"], "slip time");
    assert!(lock("off") > 0.5, "off locked for only {} s", lock("off"));
    assert!(lock("esc") <= 0.1 + 1e-9, "esc: a wheel beyond 0.2 slip for {} s", lock("esc"));
    assert_eq!(by("mu_split_braking", "esc")["completed"], true, "{}", by("mu_split_braking", "esc"));
}

/// The same car with the FMU on measured inputs (`inputs` = 1): it is given only what a car's
/// sensors give — the gyro, the accelerometers rolled with the body, the wheel speeds, the steering
/// angle — and estimates Vx, Vy and μ itself; the plant's states go in as NaN. Its estimates are
/// held against the plant's truth.
#[test]
fn on_measured_inputs_the_fmu_estimates_commonroads_car_within_bounds() {
    let d = TmpDir::new("evsc-independent-plant", "measured");
    let r = quick_run(&d, &["--inputs", "measured"]);
    assert_eq!(r["config"]["inputs"], "measured");
    let mut runs: Vec<&Value> = r["fmvss126"]["runs"].as_array().unwrap().iter().collect();
    runs.extend(r["step_steer"]["levels"][0]["runs"].as_object().unwrap().values());
    runs.extend(r["mu_split_braking"]["runs"].as_object().unwrap().values());
    runs.extend(r["mu_split_accel"]["runs"].as_object().unwrap().values());
    for run in &runs {
        let who = format!("{} {}", run["controller"], run.get("amplitude_deg").unwrap_or(&Value::Null));
        assert!(run["failure"].is_null(), "{who}: {}", run["failure"]);
        // The NaN states are not read: only normal statuses (0 ok, 1 fallback, 3 inactive) — no
        // invalid input (2), sensor fault (4) or substituted signal (5) — and finite torques. A car
        // that spun (the uncontrolled one) may rightly trip the signals' plausibility checks.
        let statuses = run["status_counts"].as_object().unwrap();
        let normal = statuses.keys().all(|k| ["0", "1", "3"].contains(&k.as_str()));
        assert!(normal || run["spun"] == true, "{who}: {statuses:?}");
        assert_eq!(run["finite_torques"], true, "{who}");
        assert!(num(&run["estimation"]["samples"], "samples") > 100.0, "{who}: {}", run["estimation"]);
    }
    // In the steady 0.2 g turn (the tires' linear range) the lateral speed is known within
    // 0.1 m/s RMS, the speed within 0.05 m/s, and μ̂ holds the dry road's.
    for (c, run) in r["step_steer"]["levels"][0]["runs"].as_object().unwrap() {
        let e = &run["estimation"];
        assert!(num(&e["vy_rms_mps"], "Vy") <= 0.10, "{c}: {e}");
        assert!(num(&e["vx_rms_mps"], "Vx") <= 0.05, "{c}: {e}");
        assert!(num(&e["mu_est_min_after_1s"], "μ̂") >= 0.8, "{c}: {e}");
    }
    // Braking on the μ-split, the controllers' μ̂ (the lower side's) finds the 0.2 side.
    for c in ["fixed", "adaptive", "esc"] {
        let e = &r["mu_split_braking"]["runs"][c]["estimation"];
        assert!((num(&e["mu_est_end"], "μ̂") - 0.2).abs() <= 0.05, "{c}: {e}");
    }
    // No μ̂ stuck low on the dry road after the limit manoeuvres, and A still does not spin.
    for c in ["fixed", "adaptive", "esc"] {
        let e = &r["estimation"][c];
        assert_eq!(e["mu_stuck_runs"], 0, "{c}: {e}");
        assert_eq!(e["spun_runs"], 0, "{c}: {e}");
    }
}
