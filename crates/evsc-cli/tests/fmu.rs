//! `evsc export-fmu`: the archives it writes, and the FMUs run by FMPy against the native run.

mod common;

use common::{evsc, TmpDir};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "fmu/platforms.rs"]
mod platforms;
use platforms::all_platform_fmus;

fn tmp_dir(name: &str) -> TmpDir {
    TmpDir::new("evsc-fmu", name)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn export_fmu_refuses_a_missing_library_and_writes_nothing() {
    let d = tmp_dir("nolib");
    let out = d.join("c.fmu");
    let o = evsc(&["export-fmu", "--lib", "/nonexistent/libevsc_fmu.so", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = text(&o.stderr);
    assert!(err.starts_with("error: --lib /nonexistent/libevsc_fmu.so: no such file"), "{err}");
    assert!(!out.exists());
}

/// Exports both FMUs into `d`, runs `scenario` natively with controller A, the upper layer's
/// wall-clock cap lifted and the `native` flags, and checks the FMUs against that run with
/// `tests/fmu/fmpy_check.py` (`script` its flags): its JSON report.
fn fmpy_check(d: &Path, scenario: &str, native: &[&str], script: &[&str]) -> serde_json::Value {
    let has_fmpy =
        Command::new("python3").args(["-c", "import fmpy"]).output().is_ok_and(|o| o.status.success());
    assert!(
        has_fmpy,
        "this test needs Python 3 with FMPy: python3 -m pip install fmpy (.ci/run installs it)"
    );
    // The three-platform FMUs: FMPy here loads binaries/linux64.
    let (c, p) = all_platform_fmus();
    // The upper layer's wall-clock cap lifted, so that both runs take the same iterations.
    let cfg = d.join("cfg.toml");
    std::fs::write(&cfg, "[upper]\nmax_time = 1.0\n").unwrap();
    let out = d.join("native");
    let mut args = vec!["simulate", scenario, "--controller", "adaptive", "--params", cfg.to_str().unwrap()];
    args.extend_from_slice(native);
    args.extend(["--out", out.to_str().unwrap(), "--json"]);
    let o = evsc(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let run = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmu/fmpy_check.py");
    // FMPy's temporary directories inside `d`, which goes with the test even when it fails.
    let o = Command::new("python3")
        .env("TMPDIR", d)
        .arg(&path)
        .args(script)
        .args([c, p, &run, &cfg, &d.to_path_buf()])
        .output()
        .expect("python3 runs");
    println!("{}", text(&o.stdout));
    assert!(o.status.success(), "{}\n{}", text(&o.stdout), text(&o.stderr));
    // FMPy's logger prints the FMUs' messages (the uncalibrated controller's warning) first.
    let out = text(&o.stdout);
    let json = out.find("\n{").map_or(out.as_str(), |i| &out[i + 1..]);
    serde_json::from_str(json).unwrap()
}

/// FMPy validates both FMUs, co-simulates them against the native `evsc simulate` run and runs
/// the controller with `simulate_fmu` on an input file (`tests/fmu/fmpy_check.py`).
#[test]
fn fmpy_validates_the_fmus_and_they_reproduce_the_native_run() {
    let d = tmp_dir("fmpy");
    let report = fmpy_check(&d, "dlc-decel", &[], &[]);
    assert_eq!(report["validate"], "no problems");
    assert_eq!(report["inputs"], 0);
    assert!(report["native"]["p_vy"].as_f64().unwrap() > 0.0);
}

/// A short step steer on μ 0.6 with the controller acting: the measured-input test's scenario.
const STEP_STEER_SHORT: &str = r#"name = "fmu-step-steer"
description = "step steer at 80 km/h to 60 deg on mu 0.6, 3 s: the controller FMU on measured inputs"
duration = 3.0

[road]
kind = "uniform"
mu = 0.6

[speed]
initial_kmh = 80.0
mode = "track"

[steering]
kind = "step"
angle_deg = 60.0
rate_degps = 400.0
t_start = 0.5
"#;

/// The controller FMU with `inputs` = 1 (production sensors in, Vx, Vy and μ estimated inside):
/// FMPy validates it, and the FMPy master with both FMUs (the controller's vx, vy and mu inputs
/// NaN, as not read) reproduces `evsc simulate --estimation on` — the indices within 1 % as the
/// states-mode test demands, and the estimates step by step; so does `simulate_fmu` on the native
/// run's sensor readings. A short scenario keeps the test quick.
#[test]
fn fmpy_validates_the_measured_input_controller_and_it_reproduces_the_native_run_with_estimation() {
    let d = tmp_dir("fmpy-measured");
    let scenario = d.join("step-steer-short.toml");
    std::fs::write(&scenario, STEP_STEER_SHORT).unwrap();
    let report = fmpy_check(&d, scenario.to_str().unwrap(), &["--estimation", "on"], &["--measured"]);
    assert_eq!(report["validate"], "no problems");
    assert_eq!(report["inputs"], 1);
    // The controller acted, and the estimates were compared.
    assert!(report["native"]["p_t"].as_f64().unwrap() > 1000.0, "{report}");
    assert_eq!(report["controller_status_at_end"], 0);
    for n in ["vx_est", "vy_est", "mu_est"] {
        assert!(report["max_abs_estimate_diff"][n].is_number(), "{n}: {report}");
        assert!(report["simulate_fmu"]["max_abs_estimate_diff"][n].is_number(), "{n}: {report}");
    }
}

/// The library of this build that `evsc export-fmu` packs by default.
fn built_library() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_evsc"));
    let dir = exe.parent().unwrap();
    [dir.join("libevsc_fmu.so"), dir.join("deps/libevsc_fmu.so")]
        .into_iter()
        .find(|p| p.is_file())
        .expect("the evsc-fmu library is built beside evsc")
}

#[test]
fn export_fmu_refuses_a_library_that_is_not_an_fmu_shared_object_and_writes_nothing() {
    let d = tmp_dir("badlib");
    let text_file = d.join("notes.txt");
    std::fs::write(&text_file, "not a library\n").unwrap();
    let real = std::fs::read(built_library()).unwrap();
    let mut elf32 = real[..64].to_vec();
    elf32[4] = 1;
    let elf32_file = d.join("lib32.so");
    std::fs::write(&elf32_file, &elf32).unwrap();
    let mut object = real.clone();
    object[16] = 1; // e_type ET_REL
    let object_file = d.join("object.so");
    std::fs::write(&object_file, &object).unwrap();
    let truncated_file = d.join("truncated.so");
    std::fs::write(&truncated_file, &real[..4096]).unwrap();
    // The evsc executable is an ELF shared object too (position-independent) but exports no FMI.
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_evsc"));
    let cases: [(&Path, &str); 6] = [
        (&text_file, "not an ELF file"),
        (&elf32_file, "a 32-bit ELF file"),
        (&object_file, "a relocatable object (.o), not a shared library"),
        (&truncated_file, "damaged"),
        (&exe, "it does not export fmi2Instantiate"),
        (Path::new("/dev/zero"), "/dev/zero: not a regular file"),
    ];
    let out = d.join("c.fmu");
    for (lib, why) in cases {
        let o = evsc(&["export-fmu", "--lib", lib.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(!o.status.success(), "{}", lib.display());
        let err = text(&o.stderr);
        assert!(err.starts_with(&format!("error: {}", lib.display())), "{err}");
        assert!(err.contains(why) && err.lines().count() == 1, "{why}: {err}");
        assert!(!out.exists() && !d.join("c.fmu.part").exists(), "{err}");
        assert!(o.stdout.is_empty(), "{}", text(&o.stdout));
    }
    // The real library, named by --lib, is packed.
    let lib = built_library();
    let o = evsc(&[
        "export-fmu",
        "--platforms",
        "linux64",
        "--lib",
        lib.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(out.is_file());
}
