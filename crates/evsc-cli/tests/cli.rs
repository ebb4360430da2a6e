//! The `evsc` binary as a user runs it: outputs, round trips and bad input.

mod common;

use common::{evsc, TmpDir};
use std::path::Path;
use std::process::Output;

fn tmp_dir(name: &str) -> TmpDir {
    TmpDir::new("evsc-cli", name)
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs with a parameter file holding `text` and checks for one clear error line.
fn bad_params(text: &str, expect: &str) {
    let d = tmp_dir("bad");
    let f = d.join("p.toml");
    std::fs::write(&f, text).unwrap();
    let o = evsc(&["params", "show", "--params", f.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "one line expected: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(expect), "{err} should contain {expect}");
    assert!(!err.contains("panicked") && !err.contains("backtrace"));
    assert!(err.contains("p.toml"), "the file is named: {err}");
}

#[test]
fn params_show_loads_back_unchanged() {
    let first = evsc(&["params", "show"]);
    assert!(first.status.success(), "{}", stderr(&first));
    let d = tmp_dir("roundtrip");
    let f = d.join("params.toml");
    std::fs::write(&f, stdout(&first)).unwrap();
    let second = evsc(&["params", "show", "--params", f.to_str().unwrap()]);
    assert!(second.status.success(), "{}", stderr(&second));
    assert_eq!(stdout(&first), stdout(&second));
    // And the file parses as the defaults.
    let p: evsc_sim::params::SimParams = toml::from_str(&stdout(&first)).unwrap();
    assert_eq!(p, evsc_sim::params::SimParams::default());
}

/// An estimator on the car's sensors without the body's roll and pitch and the steering sensor's
/// offset is said on stderr, once each, and the run goes on; the `realistic` set, which gives them, runs quietly.
#[test]
fn an_uncalibrated_estimator_on_rolling_sensors_is_warned_of() {
    let d = tmp_dir("uncalibrated");
    let out = d.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec!["simulate", "step-steer", "--controller", "off", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        evsc(&args)
    };
    let o = run(&["--sensors", "on", "--estimation", "on"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning: ")).collect();
    assert_eq!(warnings.len(), 3, "{err}");
    assert!(warnings[0].contains("estimation.roll_gradient = 0") && warnings[0].contains("evsc calibrate"));
    assert!(warnings[1].contains("estimation.pitch_gradient = 0"));
    assert!(warnings[2].contains("estimation.steering_offset = 0"));
    let o = run(&["--params", "realistic"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning: "), "{}", stderr(&o));
}

#[test]
fn a_partial_file_overrides_only_its_keys() {
    let d = tmp_dir("partial");
    let f = d.join("p.toml");
    std::fs::write(&f, "[road]\nmu = 0.4\n").unwrap();
    let o = evsc(&["params", "show", "--params", f.to_str().unwrap()]);
    assert!(o.status.success());
    let p: evsc_sim::params::SimParams = toml::from_str(&stdout(&o)).unwrap();
    assert_eq!(p.road.mu, 0.4);
    assert_eq!(p.vehicle, evsc_sim::params::SimParams::default().vehicle);
}

#[test]
fn bad_parameter_files_give_one_clear_line() {
    bad_params(
        "[vehicle]\nmass = -1650.0\n",
        "vehicle.mass = -1650 is outside the allowed range [100, 10000] kg",
    );
    bad_params("[vehicle]\nmass = nan\n", "vehicle.mass = NaN is not a finite number");
    bad_params("[vehicle]\nmasss = 1650.0\n", "masss");
    bad_params("[vehicle\nmass = 1650.0\n", "p.toml:1:");
    bad_params("[tire]\nsigma0 = \"stiff\"\n", "p.toml:2:10: tire.sigma0: invalid type");
}

#[test]
fn missing_parameter_file_is_reported() {
    let o = evsc(&["tire-curves", "--params", "/nonexistent/evsc.toml", "--out", "/tmp"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1);
    assert!(err.contains("cannot read /nonexistent/evsc.toml"), "{err}");
    assert_eq!(err.matches("os error").count(), 1, "the cause once: {err}");
}

#[test]
fn negative_numbers_are_values_and_bad_ranges_say_what_is_wrong() {
    // A list that starts with a minus sign is a value, not an option.
    let d = tmp_dir("neg");
    let o = evsc(&["stability-space", "--ax", "-4,0", "--out", d.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evsc(&["simulate", "dlc-decel", "--speed", "-50", "--out", d.to_str().unwrap()]);
    assert!(stderr(&o).contains("--speed -50 is outside the allowed range"), "{}", stderr(&o));
    for (mu, why) in [("0.9:0.3:0.1", "TO must not be below FROM"), ("0.3:0.9:0", "STEP must be positive")] {
        let o = evsc(&["sweep", "dlc-decel", "--mu", mu, "--out", d.to_str().unwrap()]);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(why), "{}", stderr(&o));
    }
}

#[test]
fn out_of_range_mu_on_the_command_line_is_refused() {
    let d = tmp_dir("mu");
    for bad in ["-0.2", "nan", "7"] {
        let o = evsc(&["tire-curves", "--mu", bad, "--out", d.to_str().unwrap()]);
        assert!(!o.status.success());
        assert!(stderr(&o).contains("--mu"), "{}", stderr(&o));
    }
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    (header, rows)
}

#[test]
fn tire_curves_writes_figures_and_the_data_behind_them() {
    let d = tmp_dir("tire");
    let o = evsc(&["tire-curves", "--mu", "0.35,0.85", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["tire_curves.png", "tire_curves.svg"] {
        let bytes = std::fs::read(d.join(f)).unwrap();
        assert!(bytes.len() > 10_000, "{f} is {} bytes", bytes.len());
    }
    assert_eq!(&std::fs::read(d.join("tire_curves.png")).unwrap()[1..4], b"PNG");
    let (h, rows) = read_csv(&d.join("tire_longitudinal.csv"));
    assert_eq!(h, ["mu", "vx_mps", "kappa", "fz_n", "fx_n"]);
    assert!(rows.len() > 1000);
    // The curve's maximum over the CSV is the peak in the table, for each mu and speed.
    let (ph, prow) = read_csv(&d.join("tire_peaks.csv"));
    assert_eq!(ph[2], "drive_peak_ratio");
    for pr in &prow {
        let (mu, vx): (f64, f64) = (pr[0].parse().unwrap(), pr[1].parse().unwrap());
        let peak: f64 = pr[2].parse().unwrap();
        let max = rows
            .iter()
            .filter(|r| r[0].parse::<f64>().unwrap() == mu && r[1].parse::<f64>().unwrap() == vx)
            .map(|r| r[4].parse::<f64>().unwrap() / r[3].parse::<f64>().unwrap())
            .fold(f64::MIN, f64::max);
        assert!(max <= peak + 1e-9 && max > peak - 0.01, "mu {mu} vx {vx}: csv max {max} vs peak {peak}");
    }
    let (lh, lrows) = read_csv(&d.join("tire_lateral.csv"));
    assert_eq!(lh[3], "model");
    assert!(lrows.iter().any(|r| r[3] == "lugre") && lrows.iter().any(|r| r[3] == "modified"));
}

const SUMMARY_KEYS: [&str; 15] = [
    "scenario",
    "controller",
    "mu",
    "duration_s",
    "completed",
    "spun",
    "indices",
    "max_abs_beta_deg",
    "max_abs_vy_mps",
    "max_abs_yaw_err_radps",
    "max_abs_slip",
    "cone_hits",
    "min_stability_index",
    "wall_time_s",
    "realtime_factor",
];

fn check_summary(v: &serde_json::Value) {
    for k in SUMMARY_KEYS {
        assert!(v.get(k).is_some(), "summary lacks {k}: {v}");
    }
    for k in ["p_gamma", "p_vy", "p_t", "p_kappa"] {
        assert!(v["indices"][k].is_number(), "indices.{k}");
    }
}

#[test]
fn simulate_json_prints_the_summary_and_writes_a_new_folder_each_run() {
    let d = tmp_dir("simulate");
    let args = ["simulate", "dlc-accel", "--json", "--out", d.to_str().unwrap()];
    let o = evsc(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    check_summary(&v);
    assert_eq!(v["scenario"], "dlc-accel");
    assert_eq!(v["controller"], "off");
    let xi = v["min_stability_index"].as_f64().unwrap();
    assert!((-2.0..=1.0).contains(&xi));
    let run = d.join("dlc-accel-off-001");
    for f in ["timeseries.csv", "summary.json", "run.png", "run.svg", "scenario.toml"] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    let header = std::fs::read_to_string(run.join("timeseries.csv")).unwrap();
    let header = header.lines().next().unwrap();
    assert!(header.starts_with("t_s,x_m,y_m,psi_rad,vx_mps"), "{header}");
    // The same command again never overwrites.
    assert!(evsc(&args).status.success());
    assert!(d.join("dlc-accel-off-002").join("summary.json").exists());
}

#[test]
fn simulate_overrides_mu_and_speed() {
    let d = tmp_dir("override");
    let o = evsc(&[
        "simulate",
        "step-steer",
        "--mu",
        "0.5",
        "--speed",
        "60",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["mu"], 0.5);
    let csv = std::fs::read_to_string(d.join("step-steer-off-001/timeseries.csv")).unwrap();
    let first = csv.lines().nth(1).unwrap();
    let vx: f64 = first.split(',').nth(4).unwrap().parse().unwrap();
    assert!((vx - 60.0 / 3.6).abs() < 1e-9);
}

#[test]
fn compare_json_lists_the_runs() {
    let d = tmp_dir("compare");
    // By default the paper's three: no control, B and A.
    let o = evsc(&["compare", "dlc-decel", "--json", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["scenario"], "dlc-decel");
    let runs = v["runs"].as_array().unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r["controller"].as_str().unwrap()).collect();
    assert_eq!(names, ["off", "fixed", "adaptive"]);
    for r in runs {
        check_summary(r);
    }
    // The uncontrolled car spins at the scenario's friction; the controllers time their steps.
    assert_eq!(runs[0]["spun"], true);
    for r in &runs[1..] {
        let s = &r["step_us"];
        let (med, p99, max) =
            (s["median"].as_f64().unwrap(), s["p99"].as_f64().unwrap(), s["max"].as_f64().unwrap());
        assert!(med > 0.0 && med <= p99 && p99 <= max, "{s}");
        assert!(r["fallbacks"].as_u64().is_some());
    }
    let dir = d.join("compare-dlc-decel-001");
    for f in [
        "compare.png",
        "controllers.png",
        "radar.png",
        "radar.svg",
        "summary.json",
        "timeseries-off.csv",
        "timeseries-fixed.csv",
        "timeseries-adaptive.csv",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
}

#[test]
fn unknown_names_list_the_valid_ones() {
    let o = evsc(&["simulate", "dlc-fast", "--out", "/tmp"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("dlc-decel") && e.contains("sine-dwell") && e.lines().count() == 1, "{e}");
    let o = evsc(&["simulate", "dlc-decel", "--controller", "esp", "--out", "/tmp"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("available: off"), "{}", stderr(&o));
}

#[test]
fn an_invalid_scenario_file_is_reported_with_its_key() {
    let d = tmp_dir("badscenario");
    let show = evsc(&["scenarios", "--show", "dlc-decel"]);
    assert!(show.status.success());
    let text = stdout(&show).replace("initial_kmh = 83.0", "initial_kmh = -83.0");
    let f = d.join("mine.toml");
    std::fs::write(&f, text).unwrap();
    let o = evsc(&["simulate", f.to_str().unwrap(), "--out", d.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("mine.toml") && e.contains("speed.initial_kmh = -83"), "{e}");
    // Nothing was written for the refused run.
    assert!(!d.join("dlc-decel-off-001").exists());
}

#[test]
fn scenarios_lists_the_built_in_ones() {
    let o = evsc(&["scenarios"]);
    assert!(o.status.success());
    let out = stdout(&o);
    for n in evsc_sim::scenario::Scenario::names() {
        assert!(out.contains(n), "{n}");
    }
    assert_eq!(out.lines().count(), evsc_sim::scenario::BUILTIN.len());
}

#[test]
fn stability_space_json_shows_the_shrinking_and_the_asymmetry() {
    let d = tmp_dir("space");
    let o = evsc(&["stability-space", "--json", "--ax=-3,0,3", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!((v["vx_mps"].as_f64().unwrap() - 60.0 / 3.6).abs() < 1e-9);
    assert_eq!(v["mu"], 0.85);
    let s = v["slices"].as_array().unwrap();
    assert_eq!(s.len(), 3);
    for sl in s {
        for k in ["ax_mps2", "area", "area_in", "vy_min", "vy_max", "gamma_min", "gamma_max"] {
            assert!(sl[k].is_number(), "{k}");
        }
        assert!(sl["area_in"].as_f64().unwrap() < sl["area"].as_f64().unwrap());
    }
    let f = |i: usize, k: &str| s[i][k].as_f64().unwrap();
    assert!(f(0, "area") < f(1, "area") && f(2, "area") < f(1, "area"));
    assert!(
        f(0, "oversteer_extent_rad") / f(1, "oversteer_extent_rad")
            < f(0, "understeer_extent_rad") / f(1, "understeer_extent_rad")
    );
    assert!(
        f(2, "understeer_extent_rad") / f(1, "understeer_extent_rad")
            < f(2, "oversteer_extent_rad") / f(1, "oversteer_extent_rad")
    );
    for file in
        ["stability_slices.png", "stability_3d.svg", "stability_boundaries.csv", "stability_slices.csv"]
    {
        assert!(d.join(file).exists(), "{file}");
    }
}

#[test]
fn stability_space_refuses_bad_input() {
    for args in [["--vx", "1"], ["--mu", "0"], ["--ax", "nan"]] {
        let o = evsc(&["stability-space", args[0], args[1], "--out", "/tmp/evsc-bad"]);
        assert!(!o.status.success());
        assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    }
}

#[test]
fn bench_upper_json_has_the_schema() {
    let d = tmp_dir("bench");
    let o = evsc(&[
        "bench",
        "upper",
        "--json",
        "--every",
        "60",
        "--horizons",
        "5,10",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["instances"].as_u64().unwrap() >= 5);
    assert!(v["machine"].is_string());
    let rows = v["rows"].as_array().unwrap();
    assert!(rows.len() >= 4);
    for r in rows {
        for k in [
            "solver",
            "horizon",
            "median_us",
            "p95_us",
            "max_us",
            "median_iters",
            "converged_frac",
            "median_cost_gap",
            "p95_cost_gap",
        ] {
            assert!(r.get(k).is_some(), "row lacks {k}");
        }
        assert!(r["median_us"].as_f64().unwrap() > 0.0);
        assert!(r["p95_us"].as_f64().unwrap() >= r["median_us"].as_f64().unwrap());
    }
    assert!(rows.iter().any(|r| r["solver"] == "pmp") && rows.iter().any(|r| r["solver"] == "pmp-newton"));
    if cfg!(feature = "ipopt") {
        // Both IPOPT rows; speed-ups and gaps are against the exact-Hessian one.
        for n in [5, 10] {
            let row = |name: &str| rows.iter().find(|r| r["solver"] == name && r["horizon"] == n).unwrap();
            assert_eq!(row("ipopt")["speedup_vs_ipopt"].as_f64(), Some(1.0));
            assert_eq!(row("ipopt")["median_cost_gap"].as_f64(), Some(0.0));
            for name in ["ipopt-lbfgs", "pmp-newton", "pmp"] {
                assert!(row(name)["speedup_vs_ipopt"].as_f64().unwrap() > 0.0);
                assert!(row(name)["median_cost_gap"].as_f64().unwrap().is_finite());
            }
        }
    }
    assert!(d.join("upper_bench.png").exists());
}

#[test]
fn sweep_json_lists_a_summary_per_friction_and_controller() {
    let d = tmp_dir("sweep");
    let o = evsc(&[
        "sweep",
        "step-steer",
        "--mu",
        "0.5:0.7:0.1",
        "--controllers",
        "off",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["scenario"], "step-steer");
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let mus: Vec<f64> = rows.iter().map(|r| r["mu"].as_f64().unwrap()).collect();
    assert_eq!(mus, vec![0.5, 0.6, 0.7]);
    assert!(d.join("sweep-step-steer-001/sweep.png").exists());
    let bad = evsc(&["sweep", "step-steer", "--mu", "0.9:0.3:0.1", "--out", d.to_str().unwrap()]);
    assert!(!bad.status.success() && stderr(&bad).contains("--mu"));
}

#[test]
fn bench_controller_times_controllers_side_by_side() {
    let o = evsc(&[
        "bench",
        "controller",
        "step-steer",
        "--controllers",
        "adaptive,fixed-clarabel",
        "--repeat",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["ratio"].as_f64(), Some(1.0));
    for r in rows {
        assert!(r["steps"].as_u64().unwrap() > 100);
        let s = &r["step_us"];
        assert!(s["median"].as_f64().unwrap() > 0.0 && s["median"].as_f64() <= s["max"].as_f64());
        // The step contains both layers.
        assert!(s["median"].as_f64().unwrap() >= r["lower_us"]["median"].as_f64().unwrap());
    }
    let bad = evsc(&["bench", "controller", "--controllers", "off"]);
    assert!(!bad.status.success() && stderr(&bad).contains("off"));
}

#[test]
fn bench_step_times_each_stage_and_the_whole() {
    let o = evsc(&["bench", "step", "step-steer", "--repeat", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["inputs"].as_str().unwrap().starts_with("measured"), "measured inputs by default");
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["stage"].as_str().unwrap()).collect();
    assert_eq!(names.first(), Some(&"plausibility"));
    assert_eq!(names.last(), Some(&"whole step"));
    assert!(names.contains(&"estimator") && names.contains(&"upper") && names.contains(&"lower"));
    let median = |r: &serde_json::Value| r["us"]["median"].as_f64().unwrap();
    let whole = median(rows.last().unwrap());
    for r in rows {
        let m = median(r);
        assert!(m >= 0.0 && m <= r["us"]["p99"].as_f64().unwrap(), "{r}");
    }
    // Every stage runs inside the step.
    assert!(rows.iter().all(|r| median(r) <= whole), "{rows:?}");
    // On true states there is no estimator stage.
    let o = evsc(&[
        "bench",
        "step",
        "step-steer",
        "--repeat",
        "1",
        "--json",
        "--estimation",
        "off",
        "--sensors",
        "off",
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["rows"][1]["us"]["median"].is_null(), "{}", v["rows"][1]);
    let bad = evsc(&["bench", "step", "--controller", "esc"]);
    assert!(!bad.status.success() && stderr(&bad).contains("adaptive"));
}

#[test]
fn campaign_show_prints_a_file_that_runs_as_it_is() {
    let o = evsc(&["campaign", "--show", "default"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = evsc_campaign::spec::Campaign::parse(&stdout(&o), "shown").unwrap();
    assert_eq!(c.controllers, ["off", "fixed", "adaptive", "esc"]);
    let o = evsc(&["campaign", "--show", "nope"]);
    assert!(!o.status.success() && stderr(&o).contains("default"), "{}", stderr(&o));
}

#[test]
fn campaign_refuses_a_bad_file_before_anything_runs() {
    let d = tmp_dir("campaign-bad");
    let f = d.join("c.toml");
    let out = d.join("out");
    let cases = [
        ("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"iso3888-3\"\n", "iso3888-3"),
        ("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"iso3888-2\"\nspeed = 50.0\n", "speed"),
        (
            "name = \"x\"\ncontrollers = [\"off\", \"pid\"]\n[[test]]\nkind = \"iso3888-2\"\n",
            "controllers[1]",
        ),
        ("name = \"x\"\ncontrollers = [\"off\"]\ntest = []\n", "test"),
        (
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"step-steer\"\nay_g = [0.2, nan]\n",
            "ay_g",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(&f, text).unwrap();
        let o = evsc(&["campaign", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(!o.status.success());
        let e = stderr(&o);
        assert!(e.starts_with("error: ") && e.contains("c.toml") && e.contains(key), "{e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let o = evsc(&["campaign", "smoke", "--controllers", "off,nope", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("nope"), "{}", stderr(&o));
    // Nothing ran, nothing was written.
    assert!(!out.exists());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn campaign_prints_its_scorecard_and_writes_its_folder() {
    let d = tmp_dir("campaign");
    let f = d.join("tiny.toml");
    std::fs::write(
        &f,
        "name = \"tiny\"\ncontrollers = [\"off\", \"esc\"]\n[[test]]\nkind = \"mu-split-braking\"\n",
    )
    .unwrap();
    let o = evsc(&["campaign", f.to_str().unwrap(), "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("mu-split-braking-0.9-0.2") && out.contains("esc"), "{out}");
    assert!(out.contains("Wrote"), "{out}");
    let dir = d.join("campaign-001");
    for name in ["scorecard.json", "scorecard.png", "scorecard.svg", "report.html"] {
        assert!(dir.join(name).exists(), "{name}");
    }
    let o = evsc(&["campaign", f.to_str().unwrap(), "--json", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["campaign"], "tiny");
    assert_eq!(v["tests"][0]["cells"].as_array().unwrap().len(), 2);
    assert!(d.join("campaign-002").join("scorecard.json").exists());
    std::fs::remove_dir_all(&d).unwrap();
}

/// The built-in `name` as a file in `d`, with `from` replaced by `to`.
fn edited_scenario(d: &Path, name: &str, from: &str, to: &str) -> std::path::PathBuf {
    let show = evsc(&["scenarios", "--show", name]);
    assert!(show.status.success());
    let text = stdout(&show);
    assert!(text.contains(from), "{from} not in {name}");
    let f = d.join(format!("{name}-edited.toml"));
    std::fs::write(&f, text.replace(from, to)).unwrap();
    f
}

/// `o` failed with one clear error line containing `expect`.
fn one_error_line(o: &Output, expect: &str) {
    assert!(!o.status.success());
    let e = stderr(o);
    assert!(e.starts_with("error: ") && e.contains(expect), "{e} should contain {expect}");
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn a_control_period_other_than_upper_ts_is_refused_before_anything_runs() {
    let d = tmp_dir("period");
    let out = d.join("out");
    let out_s = out.to_str().unwrap();
    let expect = "scenario control_period = 0.02 s differs from the parameter set's upper.ts = 0.01 s; \
                  the controller runs at upper.ts";
    let f = edited_scenario(&d, "dlc-decel", "control_period = 0.01", "control_period = 0.02");
    let fs = f.to_str().unwrap();
    one_error_line(&evsc(&["simulate", fs, "--out", out_s]), expect);
    one_error_line(&evsc(&["compare", fs, "--out", out_s]), expect);
    // The same the other way round: the parameter set's period changed.
    let p = d.join("p.toml");
    std::fs::write(&p, "[upper]\nts = 0.02\n").unwrap();
    let ps = p.to_str().unwrap();
    one_error_line(
        &evsc(&["simulate", "dlc-decel", "--params", ps, "--out", out_s]),
        "scenario control_period = 0.01 s differs from the parameter set's upper.ts = 0.02 s",
    );
    // A campaign checks every scenario it would run.
    let c = d.join("c.toml");
    std::fs::write(
        &c,
        format!("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"scenario\"\nscenario = {fs:?}\n"),
    )
    .unwrap();
    one_error_line(&evsc(&["campaign", c.to_str().unwrap(), "--out", out_s]), expect);
    one_error_line(
        &evsc(&["campaign", "smoke", "--params", ps, "--out", out_s]),
        "differs from the parameter set's upper.ts = 0.02 s",
    );
    assert!(!out.exists(), "nothing may be written for a refused run");
}

#[test]
fn a_scenario_that_would_log_too_many_samples_is_refused() {
    let d = tmp_dir("samples");
    let f = edited_scenario(
        &d,
        "dlc-decel",
        "duration = 11.0\nmax_duration = 60.0\ncontrol_period = 0.01",
        "duration = 600.0\nmax_duration = 600.0\ncontrol_period = 0.0001",
    );
    let out = d.join("out");
    let o = evsc(&["simulate", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    one_error_line(&o, "max_duration = 600 is more than 1000000 periods of control_period");
    assert!(!out.exists());
}

/// `simulate dlc-decel --json` with a parameter file holding `params`: its folder, the summary and
/// the run folder; the four indices must be finite.
fn simulate_dlc_decel_with(name: &str, params: &str) -> (TmpDir, serde_json::Value, std::path::PathBuf) {
    let d = tmp_dir(name);
    let p = d.join("p.toml");
    std::fs::write(&p, params).unwrap();
    let out = d.join("out");
    let o = evsc(&[
        "simulate",
        "dlc-decel",
        "--params",
        p.to_str().unwrap(),
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    for k in ["p_gamma", "p_vy", "p_t", "p_kappa"] {
        assert!(v["indices"][k].as_f64().is_some_and(f64::is_finite), "{k}: {}", v["indices"][k]);
    }
    (d, v, out.join("dlc-decel-off-001"))
}

#[test]
fn a_very_stiff_legal_tire_gives_a_finite_reference_and_indices() {
    let (_d, _v, run) = simulate_dlc_decel_with("stiff-tire", "[tire]\nsigma0 = 10000.0\nsigma2 = 0.001\n");
    let (h, rows) = read_csv(&run.join("timeseries.csv"));
    let col = h.iter().position(|c| c == "yaw_rate_ref_radps").unwrap();
    assert!(rows.iter().all(|r| r[col].parse::<f64>().is_ok_and(f64::is_finite)));
}

#[test]
fn a_short_legal_relaxation_length_runs_to_the_end() {
    let (_d, v, _run) = simulate_dlc_decel_with(
        "short-relaxation",
        "[plant]\nrelaxation_long = 0.01\nrelaxation_lat = 0.05\n",
    );
    let failure = v["failure"].as_str().unwrap_or("");
    assert!(!failure.contains("non-finite"), "{failure}");
}

#[test]
fn batch_runs_each_specification_and_keeps_the_failing_ones_as_lines() {
    let d = tmp_dir("batch");
    let f = d.join("runs.jsonl");
    std::fs::write(
        &f,
        concat!(
            "# step steers\n",
            r#"{"scenario": "step-steer", "controller": "off", "mu": 0.9}"#,
            "\n",
            r#"{"scenario": "step-steer", "controller": "esc", "mu": 0.9, "overrides": {"vehicle.mass": 1800}, "id": "heavy"}"#,
            "\n",
            r#"{"scenario": "step-steer", "controller": "pid"}"#,
            "\n"
        ),
    )
    .unwrap();
    let out = d.join("out");
    let o = evsc(&["batch", f.to_str().unwrap(), "--threads", "2", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stdout(&o).starts_with("3 runs in "), "{}", stdout(&o));
    assert!(stderr(&o).contains("unknown controller `pid`"), "{}", stderr(&o));
    let text = std::fs::read_to_string(out.join("batch-runs-001/results.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0]["error"].is_null() && lines[0]["summary"]["controller"] == "off");
    assert_eq!(lines[1]["id"], "heavy");
    assert_eq!(lines[1]["spec"]["overrides"]["vehicle.mass"], 1800);
    assert!(lines[1]["summary"]["completed"].as_bool().unwrap());
    assert!(lines[2]["summary"].is_null() && lines[2]["error"].as_str().unwrap().contains("pid"));
    // The same run as `evsc simulate` gives the same summary.
    let s = evsc(&["simulate", "step-steer", "--mu", "0.9", "--json", "--out", out.to_str().unwrap()]);
    let single: serde_json::Value = serde_json::from_str(&stdout(&s)).unwrap();
    assert_eq!(single["indices"], lines[0]["summary"]["indices"]);
    assert_eq!(single["maneuver"], lines[0]["summary"]["maneuver"]);

    // A malformed file is refused before anything runs, naming the file and line.
    std::fs::write(
        &f,
        "{\"scenario\": \"step-steer\"}\n{\"scenario\": \"step-steer\", \"contoller\": \"off\"}\n",
    )
    .unwrap();
    let o = evsc(&["batch", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    one_error_line(&o, "runs.jsonl:2: unknown field `contoller`");
    let o = evsc(&["batch", d.join("missing.jsonl").to_str().unwrap()]);
    one_error_line(&o, "cannot read");
    assert!(!out.join("batch-runs-002").exists());
}

/// The plant 20 % heavier on other tires than the declared car, as a user writes it.
const HEAVIER_PLANT: &str = "[plant.vehicle]\nmass = 1980.0\nyaw_inertia = 3240.0\n\
                             [plant.tire_front]\nscale_stiffness_y = 0.8\n[plant.tire_rear]\nscale_mu_y = 0.9\n";

#[test]
fn a_plant_that_is_not_the_declared_car_runs_every_command() {
    let d = tmp_dir("plant-car");
    let p = d.join("heavy.toml");
    std::fs::write(&p, HEAVIER_PLANT).unwrap();
    let (p, out) = (p.to_str().unwrap(), d.join("out"));
    let out = out.to_str().unwrap();
    let ok = |args: &[&str]| {
        let o = evsc(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        stdout(&o)
    };
    // params show: both cars, the differences marked, and it loads back.
    let shown = ok(&["params", "show", "--params", p]);
    let line = |name: &str| shown.lines().find(|l| l.starts_with(&format!("# {name} "))).unwrap().to_string();
    assert!(line("mass").contains("≠ +20.0 %") && line("yaw_inertia").contains("≠ +20.0 %"), "{shown}");
    assert!(!line("lf").contains('≠'));
    assert!(line("cornering stiffness front axle").contains('≠'));
    let back = d.join("back.toml");
    std::fs::write(&back, &shown).unwrap();
    assert_eq!(ok(&["params", "show", "--params", back.to_str().unwrap()]), shown);

    // The same maneuver on the declared car and on the heavier plant: the plant changed.
    let yaw = |params: &[&str]| {
        let mut args = vec!["simulate", "step-steer", "--json", "--out", out];
        args.extend_from_slice(params);
        let v: serde_json::Value = serde_json::from_str(&ok(&args)).unwrap();
        v["max_abs_vy_mps"].as_f64().unwrap_or(f64::NAN)
    };
    let (declared, heavy) = (yaw(&[]), yaw(&["--params", p]));
    assert!(declared.is_finite() && heavy.is_finite() && declared != heavy, "{declared} vs {heavy}");

    ok(&["compare", "step-steer", "--controllers", "off,esc", "--params", p, "--out", out]);
    ok(&["sweep", "step-steer", "--mu", "0.8:0.9:0.1", "--controllers", "off", "--params", p, "--out", out]);
    let tiny = d.join("tiny.toml");
    std::fs::write(
        &tiny,
        "name = \"tiny\"\ncontrollers = [\"off\", \"esc\"]\n[[test]]\nkind = \"mu-split-braking\"\n",
    )
    .unwrap();
    ok(&["campaign", tiny.to_str().unwrap(), "--params", p, "--out", out]);
    let runs = d.join("runs.jsonl");
    std::fs::write(
        &runs,
        format!("{{\"scenario\": \"step-steer\", \"controller\": \"esc\", \"params\": {p:?}}}\n"),
    )
    .unwrap();
    ok(&["batch", runs.to_str().unwrap(), "--threads", "1", "--out", out]);
    ok(&["stability-space", "--params", p, "--out", out]);
    ok(&["tire-curves", "--params", p, "--out", out]);
    ok(&["bench", "controller", "step-steer", "--controllers", "esc", "--repeat", "1", "--params", p]);
}

#[test]
fn campaign_over_cars_gives_a_car_axis() {
    let d = tmp_dir("campaign-cars");
    let f = d.join("tiny.toml");
    std::fs::write(
        &f,
        "name = \"tiny\"\ncontrollers = [\"off\", \"esc\"]\n[[test]]\nkind = \"mu-split-braking\"\n",
    )
    .unwrap();
    let heavy = d.join("heavy.toml");
    std::fs::write(&heavy, HEAVIER_PLANT).unwrap();
    let cars = format!("compact,van,{}", heavy.display());
    let o = evsc(&["campaign", f.to_str().unwrap(), "--cars", &cars, "--json", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let names: Vec<&str> = v["cars"].as_array().unwrap().iter().map(|c| c["car"].as_str().unwrap()).collect();
    assert_eq!(names, ["compact", "van", "heavy"]);
    // The summary: a row per car, a cell per controller, its passes of the judged tests.
    let rows = v["summary"]["tests"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for (row, car) in rows.iter().zip(v["cars"].as_array().unwrap()) {
        let totals = car["scorecard"]["totals"].as_array().unwrap();
        for (cell, t) in row["cells"].as_array().unwrap().iter().zip(totals) {
            assert_eq!(cell["figures"]["passed"].as_f64().unwrap() as u64, t["pass"].as_u64().unwrap());
        }
    }
    // The van is another car: its μ-split stop differs from the compact's.
    let fig = |k: usize| v["cars"][k]["scorecard"]["tests"][0]["cells"][1]["figures"].clone();
    assert_ne!(fig(0), fig(1));
    let dir = d.join("campaign-cars-001");
    for name in [
        "scorecard.json",
        "summary.png",
        "summary.svg",
        "report.html",
        "van/report.html",
        "heavy/scorecard.json",
    ] {
        assert!(dir.join(name).exists(), "{name}");
    }
    let page = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(page.contains("car van") && page.contains("van/report.html"));

    // An unknown car is refused with the known ones, before anything runs; --params and --cars
    // do not go together.
    let out = d.join("none");
    let o =
        evsc(&["campaign", f.to_str().unwrap(), "--cars", "compact,lorry", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("lorry") && stderr(&o).contains("compact, suv, van, sports"),
        "{}",
        stderr(&o)
    );
    let o = evsc(&["campaign", f.to_str().unwrap(), "--cars", "van", "--params", "paper"]);
    assert!(!o.status.success() && stderr(&o).contains("--params"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn robustness_runs_a_dispersion_file_and_refuses_a_bad_one_before_any_run() {
    let d = tmp_dir("robustness");
    let out = d.join("out");
    let o = evsc(&["robustness", "--show"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shown = stdout(&o);
    assert_eq!(
        evsc_campaign::robustness::Dispersions::parse(&shown, "shown", 3).unwrap(),
        evsc_campaign::robustness::Dispersions::default()
    );
    // A bad key or range: one line naming the file and the key, nothing written.
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "runs = 2\n[plant]\nmass = 2.0\n").unwrap();
    let o = evsc(&["robustness", "--dispersions", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("plant.mass"), "{e}");
    assert!(!out.exists(), "nothing written before the runs");
    std::fs::write(&bad, "runs = 2\n[[test]]\nscenario = \"step-steer\"\nmu = [0.5, 0.9]\nconez = 1\n")
        .unwrap();
    let o = evsc(&["robustness", "--dispersions", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("conez"), "{}", stderr(&o));
    let o = evsc(&["robustness", "--controllers", "off,off", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("twice"), "{}", stderr(&o));
    // A small campaign: the figures in robustness.json, the records, the picture.
    let good = d.join("d.toml");
    std::fs::write(&good, "runs = 3\n[[test]]\nscenario = \"step-steer\"\nmu = [0.5, 0.9]\n").unwrap();
    let o = evsc(&[
        "robustness",
        "--dispersions",
        good.to_str().unwrap(),
        "--controllers",
        "off,esc",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = out.join("robustness-001");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("robustness.json")).unwrap()).unwrap();
    let cells = doc["report"]["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 2);
    for c in cells {
        assert_eq!(c["failure"]["runs"], 3, "{c}");
        let (lo, p, hi) = (
            c["failure"]["lo"].as_f64().unwrap(),
            c["failure"]["p"].as_f64().unwrap(),
            c["failure"]["hi"].as_f64().unwrap(),
        );
        assert!(lo <= p && p <= hi, "{c}");
    }
    assert_eq!(std::fs::read_to_string(dir.join("results.jsonl")).unwrap().lines().count(), 6);
    assert!(dir.join("robustness.png").exists() && dir.join("robustness.svg").exists());
    let html = std::fs::read_to_string(dir.join("robustness.html")).unwrap();
    assert!(html.contains("<td>step-steer</td>") && html.contains("<svg"), "the table and the picture");
}

#[test]
fn an_interrupted_robustness_campaign_resumes_to_the_same_figures() {
    let d = tmp_dir("robustness-resume");
    let out = d.join("out");
    let spec = d.join("d.toml");
    let test = "runs = 3\n[[test]]\nscenario = \"step-steer\"\nmu = [0.5, 0.9]\n[test.set]\nduration = 3.0\n";
    std::fs::write(&spec, test).unwrap();
    let args =
        ["robustness", "--dispersions", spec.to_str().unwrap(), "--controllers", "off,esc", "--threads", "2"];
    let o = evsc(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let full = out.join("robustness-001");
    let read = |p: &std::path::Path| std::fs::read_to_string(p).unwrap();
    let json = |p: &std::path::Path| -> serde_json::Value { serde_json::from_str(&read(p)).unwrap() };
    // A complete campaign has nothing to resume.
    let o = evsc(&["robustness", "--resume", full.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("complete"), "{}", stderr(&o));
    // The folder as an interruption leaves it: two of six runs written, marked partial.
    let part = d.join("part");
    std::fs::create_dir_all(part.join("scenarios")).unwrap();
    for f in ["campaign.json", "scenarios/step-steer.toml"] {
        std::fs::copy(full.join(f), part.join(f)).unwrap();
    }
    let lines: Vec<String> = read(&full.join("results.jsonl")).lines().map(str::to_string).collect();
    assert_eq!(lines.len(), 6);
    std::fs::write(part.join("results.jsonl"), format!("{}\n{}\n", lines[3], lines[0])).unwrap();
    let mut doc = json(&full.join("robustness.json"));
    doc["partial"] = true.into();
    std::fs::write(part.join("robustness.json"), doc.to_string()).unwrap();
    // Another scenario than the campaign's (the code changed since): refused, nothing written.
    let scenario = part.join("scenarios/step-steer.toml");
    let text = read(&scenario);
    std::fs::write(&scenario, text.replace("duration = 3.0", "duration = 4.0")).unwrap();
    let o = evsc(&["robustness", "--resume", part.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("step-steer.toml") && e.contains("mix two scenarios"), "{e}");
    assert!(read(&scenario).contains("duration = 4.0"), "left as it was");
    std::fs::write(&scenario, &text).unwrap();
    // The campaign's own controllers, folder and parameters.
    let o = evsc(&["robustness", "--resume", part.to_str().unwrap(), "--controllers", "esc"]);
    assert!(!o.status.success() && stderr(&o).contains("--controllers"), "{}", stderr(&o));
    let o = evsc(&["robustness", "--resume", part.to_str().unwrap(), "--params", "realistic"]);
    assert!(!o.status.success() && stderr(&o).contains("--params"), "{}", stderr(&o));
    let o = evsc(&["robustness", "--resume", part.to_str().unwrap(), "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("2 of 6 runs done, 4 to run"), "{}", stderr(&o));
    let resumed = json(&part.join("robustness.json"));
    assert_eq!(resumed["partial"], false);
    assert_eq!(resumed["report"], json(&full.join("robustness.json"))["report"]);
    // The same records in the same order, the two kept ones as they were.
    let now: Vec<serde_json::Value> =
        read(&part.join("results.jsonl")).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let was: Vec<serde_json::Value> = lines.iter().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(now.len(), 6);
    for (a, b) in now.iter().zip(&was) {
        assert_eq!(a["id"], b["id"]);
        for k in ["spun", "completed", "cone_hits", "indices", "max_abs_beta_deg"] {
            assert_eq!(a["summary"][k], b["summary"][k], "{} {k}", a["id"]);
        }
    }
    assert_eq!(now[3]["summary"]["wall_time_s"], was[3]["summary"]["wall_time_s"], "kept, not run again");
    // Records of another campaign (another seed) are refused, naming the file and the run.
    let mut inv = json(&part.join("campaign.json"));
    inv["dispersions"]["seed"] = 99.into();
    std::fs::write(part.join("campaign.json"), inv.to_string()).unwrap();
    let mut doc = json(&part.join("robustness.json"));
    doc["partial"] = true.into();
    std::fs::write(part.join("robustness.json"), doc.to_string()).unwrap();
    let before = read(&part.join("results.jsonl"));
    let o = evsc(&["robustness", "--resume", part.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("results.jsonl") && e.contains("other settings"), "{e}");
    assert_eq!(read(&part.join("results.jsonl")), before, "nothing lost");
    let o = evsc(&["robustness", "--resume", d.join("nowhere").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("campaign.json"), "{}", stderr(&o));
    std::fs::remove_dir_all(&d).unwrap();
}
