//! Input files and arguments the CLI must refuse in one line, without reading forever, panicking
//! or writing anything: devices, huge and binary files, wrong TOML values, bad recorded instances.

mod common;

use common::{evsc, TmpDir};
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn tmp_dir(name: &str) -> TmpDir {
    TmpDir::new("evsc-inputs", name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs evsc, expects it to fail with one line of error, and returns that line.
fn refused(args: &[&str]) -> String {
    let t0 = Instant::now();
    let o = evsc(args);
    assert!(t0.elapsed() < Duration::from_secs(60), "{args:?} took {:?}", t0.elapsed());
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "one line expected: {err}");
    assert!(err.starts_with("error: ") && !err.contains("internal error"), "{err}");
    err.trim_end().to_string()
}

fn shipped() -> String {
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("../evsc-sim/data/upper_instances.json");
    std::fs::read_to_string(f).unwrap()
}

#[test]
fn a_device_or_a_huge_or_binary_file_is_refused_without_reading_it_all() {
    let e = refused(&["params", "show", "--params", "/dev/zero"]);
    assert_eq!(e, "error: cannot read /dev/zero: not a regular file but a character device");
    let d = tmp_dir("special");
    let out = d.join("out");
    let e = refused(&["simulate", "/dev/zero", "--out", out.to_str().unwrap()]);
    assert!(e.contains("cannot read /dev/zero: not a regular file"), "{e}");
    assert!(!out.exists());
    let e = refused(&["bench", "upper", "--instances", "/dev/zero", "--out", out.to_str().unwrap()]);
    assert_eq!(e, "error: cannot read /dev/zero: not a regular file but a character device");
    // Sparse: 17 MiB to read, nothing on disk.
    let huge = d.join("huge.toml");
    std::fs::File::create(&huge).unwrap().set_len(17 << 20).unwrap();
    let e = refused(&["params", "show", "--params", huge.to_str().unwrap()]);
    assert_eq!(
        e,
        format!("error: cannot read {}: larger than 16 MiB (a parameter file is a few kB)", huge.display())
    );
    let bin = d.join("bin.toml");
    std::fs::write(&bin, b"\x7fELF\x02\x01\x01\x00\xff\xff").unwrap();
    let e = refused(&["params", "show", "--params", bin.to_str().unwrap()]);
    assert!(e.contains(&format!("cannot read {}: not UTF-8 text", bin.display())), "{e}");
}

#[test]
fn toml_errors_echo_values_short_and_name_a_table_for_a_number() {
    let d = tmp_dir("toml");
    let f = d.join("p.toml");
    std::fs::write(&f, format!("[vehicle]\nmass = \"{}\"\n", "m".repeat(10_000))).unwrap();
    let e = refused(&["params", "show", "--params", f.to_str().unwrap()]);
    assert!(e.len() < 200, "{} bytes: {e}", e.len());
    assert!(
        e.contains(&format!("p.toml:2:8: vehicle.mass: invalid type: string \"{}…\"", "m".repeat(40))),
        "{e}"
    );
    std::fs::write(&f, "[vehicle]\nmass = { a = 1 }\n").unwrap();
    let e = refused(&["params", "show", "--params", f.to_str().unwrap()]);
    assert!(e.ends_with("p.toml:2:8: vehicle.mass: expected a number, found a table"), "{e}");
}

#[test]
fn record_upper_refuses_bad_arguments_and_an_empty_recording_and_writes_nothing() {
    let d = tmp_dir("record");
    let out = d.join("set.json");
    let o = out.to_str().unwrap();
    assert_eq!(
        refused(&["bench", "record-upper", "--from", "nan", "--out", o]),
        "error: --from NaN is not a finite number"
    );
    let e = refused(&["bench", "record-upper", "--from=-1", "--out", o]);
    assert!(e.starts_with("error: --from -1 is outside the run of dlc-decel"), "{e}");
    // dlc-decel's uncontrolled car spins before 30 s: nothing to record.
    let e = refused(&["bench", "record-upper", "--from", "30", "--out", o]);
    assert!(
        e.starts_with("error: no instance recorded from --from 30 s: the uncontrolled car spins at"),
        "{e}"
    );
    assert!(!out.exists());
    assert_eq!(std::fs::read_dir(&*d).unwrap().count(), 0, "no temporary left");
}

#[test]
fn record_upper_writes_under_out_by_default_never_over_the_shipped_set() {
    let d = tmp_dir("record-default");
    // Run where the shipped path exists relative to the working folder, as in the repository.
    let shipped_rel = Path::new("crates/evsc-sim/data/upper_instances.json");
    std::fs::create_dir_all(d.join(shipped_rel).parent().unwrap()).unwrap();
    std::fs::write(d.join(shipped_rel), "shipped").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(["bench", "record-upper", "--from", "8"])
        .current_dir(&*d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(d.join(shipped_rel)).unwrap(), "shipped");
    let written = std::fs::read_to_string(d.join("out/upper_instances.json")).unwrap();
    let set = evsc_sim::record::parse(&written).unwrap();
    assert!(!set.instances.is_empty() && set.instances.iter().all(|i| i.t >= 8.0));
    // Named explicitly, the shipped path is written.
    let o = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(["bench", "record-upper", "--from", "8", "--out"])
        .arg(shipped_rel)
        .current_dir(&*d)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(d.join(shipped_rel)).unwrap(), written);
}

#[test]
fn bench_upper_names_the_file_instance_and_field_of_a_bad_instance() {
    let d = tmp_dir("instances");
    let f = d.join("set.json");
    let mut v: serde_json::Value = serde_json::from_str(&shipped()).unwrap();
    v["instances"].as_array_mut().unwrap().truncate(3);
    v["instances"][1]["ocp"]["u_low"][2] = 0.5.into();
    std::fs::write(&f, v.to_string()).unwrap();
    let out = d.join("out");
    let e = refused(&[
        "bench",
        "upper",
        "--instances",
        f.to_str().unwrap(),
        "--horizons",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        e.starts_with(&format!("error: {}: instance 1: ocp.u_low[2] = 0.5 is above u_up[2] = ", f.display())),
        "{e}"
    );
    v["instances"][1]["ocp"]["u_low"][2] = serde_json::Value::Null;
    std::fs::write(&f, v.to_string()).unwrap();
    let e = refused(&["bench", "upper", "--instances", f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(
        e.starts_with(&format!("error: {}: instance 1: ocp.u_low: invalid type: null", f.display())),
        "{e}"
    );
    assert!(!out.exists());
}
