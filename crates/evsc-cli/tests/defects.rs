//! The defects found on the new surfaces (docs/reliability.md), each with the test that failed
//! before its fix.

mod common;

use common::TmpDir;
use std::process::Command;

fn evsc_in(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_evsc")).current_dir(dir).args(args).output().expect("evsc runs")
}

fn key(out: &[u8], name: &str) -> String {
    let text = String::from_utf8_lossy(out);
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("{name} = ")))
        .map(|v| v.split_whitespace().next().unwrap_or("").to_string())
        .unwrap_or_else(|| panic!("no {name} in {text}"))
}

#[test]
fn a_folder_named_like_a_built_in_set_does_not_hide_it_but_a_file_does() {
    let d = TmpDir::new("evsc-defects", "builtin-folder");
    std::fs::create_dir(d.join("paper")).unwrap();
    let o = evsc_in(&d, &["params", "show", "--params", "paper"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(key(&o.stdout, "vy_reference"), "false", "the built-in paper set");
    // A regular file of that name is the user's: it wins.
    std::fs::remove_dir(d.join("paper")).unwrap();
    std::fs::write(d.join("paper"), "[upper]\nhorizon = 12\n").unwrap();
    let o = evsc_in(&d, &["params", "show", "--params", "paper"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(key(&o.stdout, "horizon"), "12.0");
    assert_eq!(key(&o.stdout, "vy_reference"), "true", "the file, over the defaults");
}

#[test]
fn a_closed_stdout_ends_quietly() {
    use std::process::Stdio;
    // `evsc params show | head -0`: the reader is gone before evsc writes.
    let mut child = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(["params", "show"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(!err.contains("panicked") && !err.contains("internal error"), "{err}");
    // The command itself still works when read.
    let o = common::evsc(&["params", "show"]);
    assert!(o.status.success() && !o.stdout.is_empty());
}

#[test]
fn a_huge_thread_count_is_capped_with_a_warning() {
    let d = TmpDir::new("evsc-defects", "threads");
    let specs = d.join("runs.jsonl");
    std::fs::write(&specs, "{\"scenario\": \"step-steer\", \"controller\": \"off\"}\n").unwrap();
    let o = common::evsc(&[
        "batch",
        specs.to_str().unwrap(),
        "--threads",
        "100000",
        "--out",
        d.join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("--threads 100000: capped at 256"), "{err}");
}

#[cfg(unix)]
#[test]
fn a_fifo_named_as_an_output_is_refused_and_left_alone() {
    use std::os::unix::fs::FileTypeExt;
    let d = TmpDir::new("evsc-defects", "fifo");
    let fifo = d.join("car.fmu");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let o = common::evsc(&["export-fmu", "--out", fifo.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not a regular file"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    // And through the atomic writer every other output goes through (a calibration's file).
    let toml = d.join("cal.toml");
    assert!(Command::new("mkfifo").arg(&toml).status().unwrap().success());
    let logs = d.join("logs");
    let o = common::evsc(&["calibrate", "--drive", "compact", "--out", logs.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csvs: Vec<String> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .filter(|p| p.ends_with(".csv"))
        .collect();
    let mut args = vec!["calibrate"];
    args.extend(csvs.iter().map(String::as_str));
    args.extend(["--params", "compact", "--out", toml.to_str().unwrap()]);
    let o = common::evsc(&args);
    assert!(!o.status.success());
    assert!(std::fs::symlink_metadata(&toml).unwrap().file_type().is_fifo());
}

#[test]
fn a_run_on_true_states_writes_no_estimator_columns() {
    let d = TmpDir::new("evsc-defects", "est-columns");
    let header = |extra: &[&str]| -> String {
        let out = d.join(extra.join("-"));
        let mut args = vec!["simulate", "step-steer", "--controller", "esc", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = common::evsc(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let run = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
        let text = std::fs::read_to_string(run.join("timeseries.csv")).unwrap();
        text.lines().next().unwrap().to_string()
    };
    let states = header(&[]);
    assert!(!states.contains("est_"), "{states}");
    let measured = header(&["--estimation", "on", "--sensors", "on"]);
    assert!(measured.contains("est_vx_mps") && measured.contains("est_faults"), "{measured}");
}
