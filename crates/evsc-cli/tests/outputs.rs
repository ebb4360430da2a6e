//! Run folders: confined to `--out`, under their final name only when complete, and failures and
//! interrupts that say so.

mod common;

use common::{evsc, TmpDir};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The built-in `step-steer` scenario's TOML, with `name` and `duration` replaced.
fn scenario(name: &str, duration: f64) -> String {
    let o = evsc(&["scenarios", "--show", "step-steer"]);
    assert!(o.status.success());
    let mut doc: toml::Table = toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    doc.insert("name".into(), toml::Value::String(name.into()));
    doc.insert("duration".into(), toml::Value::Float(duration));
    toml::to_string(&doc).unwrap()
}

fn write(path: &Path, text: &str) -> String {
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// Every path under `dir`, recursively.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            all.extend(walk(&p));
        }
        all.push(p);
    }
    all
}

/// The entries of `dir`, by name.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = match std::fs::read_dir(dir) {
        Ok(rd) => rd.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    v
}

/// Asserts that every folder in `out` is a finished run folder: a visible name, no leftover
/// temporaries, and every file it should hold, none empty.
fn all_complete(out: &Path) {
    for name in names(out) {
        assert!(!name.starts_with('.'), "an unfinished folder was left: {name}");
        let d = out.join(&name);
        let files = names(&d);
        let expect: &[&str] = if name.starts_with("sweep-") {
            &["summary.json", "sweep.png", "sweep.svg"]
        } else if name.starts_with("compare-") {
            &["summary.json", "scenario.toml", "compare.png", "controllers.png", "radar.png"]
        } else {
            &["summary.json", "scenario.toml", "timeseries.csv", "run.png", "run.svg"]
        };
        for f in expect {
            let len = d.join(f).metadata().map(|m| m.len()).unwrap_or(0);
            assert!(len > 0, "{name}/{f} is missing or empty ({files:?})");
        }
        assert!(files.iter().all(|f| !f.starts_with('.')), "temporaries left in {name}: {files:?}");
    }
}

#[test]
fn hostile_scenario_names_stay_inside_out() {
    let d = TmpDir::new("evsc-outputs", "hostile");
    let out = d.join("out");
    let abs = d.join("absolute-target");
    for (k, name) in ["../escaped", abs.to_str().unwrap(), "..", "a/../../b"].iter().enumerate() {
        let f = write(&d.join(format!("s{k}.toml")), &scenario(name, 0.5));
        let o = out.to_str().unwrap();
        let mut all = vec![vec!["simulate", &f, "--out", o]];
        // Every command with the first two; the folder stem is made the same way for the others.
        if k < 2 {
            all.push(vec!["compare", &f, "--controllers", "off", "--out", o]);
            all.push(vec!["sweep", &f, "--controllers", "off", "--mu", "0.8", "--out", o]);
        }
        for args in all {
            let r = evsc(&args);
            assert!(r.status.success(), "{args:?}: {}", String::from_utf8_lossy(&r.stderr));
        }
    }
    // Nothing but the scenario files beside `out`, nothing at the absolute name.
    assert!(!abs.exists() && !d.parent().unwrap().join("escaped-off-001").exists());
    let beside: Vec<String> = names(&d).into_iter().filter(|n| n != "out").collect();
    assert!(beside.iter().all(|n| n.ends_with(".toml")), "written outside --out: {beside:?}");
    let folders = names(&out);
    assert_eq!(folders.len(), 8, "{folders:?}");
    assert!(
        folders.iter().any(|n| n == "escaped-off-001") && folders.iter().any(|n| n == "sweep-escaped-001")
    );
    for p in walk(&out) {
        assert!(p.starts_with(&out) && p.parent() != Some(out.parent().unwrap()), "{}", p.display());
    }
    all_complete(&out);
}

#[test]
fn concurrent_runs_get_distinct_numbers() {
    let d = TmpDir::new("evsc-outputs", "concurrent");
    let f = write(&d.join("s.toml"), &scenario("race", 0.5));
    let out = d.join("out");
    let kids: Vec<_> = (0..3)
        .map(|_| {
            Command::new(env!("CARGO_BIN_EXE_evsc"))
                .args(["simulate", &f, "--out", out.to_str().unwrap()])
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut k in kids {
        assert!(k.wait().unwrap().success());
    }
    assert_eq!(names(&out), ["race-off-001", "race-off-002", "race-off-003"]);
    all_complete(&out);
}

/// Starts `args`, sends SIGINT after `after`, and returns the exit code and stderr.
fn interrupt(args: &[&str], after: Duration) -> (Option<i32>, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(killed.success(), "kill -INT");
    let o = child.wait_with_output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn an_interrupted_run_leaves_no_folder() {
    let d = TmpDir::new("evsc-outputs", "interrupt");
    // Long runs (about a second each even in release), so that the signal comes while they run.
    let f = write(&d.join("long.toml"), &scenario("long", 60.0));
    let out = d.join("out");
    let o = out.to_str().unwrap();
    for args in [
        vec!["sweep", &f, "--controllers", "off", "--mu", "0.3:0.9:0.05", "--out", o],
        vec!["simulate", &f, "--out", o],
        vec!["compare", &f, "--controllers", "off,fixed", "--out", o],
    ] {
        let (code, err) = interrupt(&args, Duration::from_millis(400));
        assert_eq!(code, Some(130), "{args:?}: {err}");
        assert!(err.contains("interrupted"), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(names(&out).is_empty(), "{args:?} left {:?}", names(&out));
    }
}

#[test]
fn interrupts_at_any_moment_leave_only_complete_folders() {
    let d = TmpDir::new("evsc-outputs", "any-moment");
    let out = d.join("out");
    let o = out.to_str().unwrap();
    // Short runs: the signal lands while running, while writing or after the end.
    for (k, ms) in [100u64, 400, 700, 1000].iter().enumerate() {
        let args: Vec<&str> = if k % 2 == 0 {
            vec!["compare", "step-steer", "--controllers", "off", "--out", o]
        } else {
            vec!["sweep", "step-steer", "--controllers", "off", "--mu", "0.5,0.7", "--out", o]
        };
        let child = Command::new(env!("CARGO_BIN_EXE_evsc"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(*ms));
        // The run may have ended already; then `kill` finds no process.
        let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).stderr(Stdio::null()).status();
        let o = child.wait_with_output().unwrap();
        assert!(matches!(o.status.code(), Some(0) | Some(130)), "{args:?}: {:?}", o.status);
        all_complete(&out);
    }
}

#[test]
fn a_sweep_whose_runs_fail_says_which_and_fails() {
    let d = TmpDir::new("evsc-outputs", "failing");
    let p = write(&d.join("p.toml"), "[vehicle]\nmotor_time_constant = 1e-9\n");
    let out = d.join("out");
    let o = out.to_str().unwrap();
    let r =
        evsc(&["sweep", "step-steer", "--controllers", "off", "--mu", "0.4,0.8", "--params", &p, "--out", o]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains("off at μ = 0.4: ") && err.contains("off at μ = 0.8: "), "{err}");
    assert!(err.contains("non-finite") && err.contains("2 of 2 sweep runs failed"), "{err}");
    // What it has is written, the failures named in the summary too.
    let dir = out.join("sweep-step-steer-001");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let failures = doc["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 2);
    assert_eq!(failures[0]["controller"], "off");
    assert_eq!(failures[1]["mu"], 0.8);
    all_complete(&out);

    // `compare` names every failed run, not only the first.
    let r = evsc(&["compare", "step-steer", "--controllers", "off,fixed", "--params", &p, "--out", o]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains("2 of 2 runs failed") && err.contains("off: ") && err.contains("fixed: "), "{err}");
    all_complete(&out);
}

#[test]
fn an_interrupted_campaign_ends_complete_with_its_partial_scorecard() {
    let d = TmpDir::new("evsc-outputs", "campaign");
    let out = d.join("out");
    let args = ["campaign", "default", "--controllers", "off", "--out", out.to_str().unwrap()];
    let (code, err) = interrupt(&args, Duration::from_millis(700));
    assert_eq!(code, Some(130), "{err}");
    assert_eq!(names(&out), ["campaign-001"], "only the finished folder");
    let dir = out.join("campaign-001");
    let sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("scorecard.json")).unwrap()).unwrap();
    assert_eq!(sc["partial"], true);
    for f in ["scorecard.png", "scorecard.svg", "report.html"] {
        assert!(dir.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f}");
    }
}

#[test]
fn an_interrupted_robustness_campaign_writes_what_finished_marked_partial() {
    let d = TmpDir::new("evsc-outputs", "robust-interrupt");
    let out = d.join("out");
    let o = out.to_str().unwrap();
    // The built-in campaign (thousands of runs) on one thread: the signal comes while it runs.
    let (code, err) = interrupt(&["robustness", "--threads", "1", "--out", o], Duration::from_millis(3000));
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("partial"), "{err}");
    let entries: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries, ["robustness-001"], "one complete folder, no unfinished one");
    let doc: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("robustness-001").join("robustness.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(doc["partial"], true);
    let (runs, planned) = (doc["runs"].as_u64().unwrap(), doc["planned"].as_u64().unwrap());
    assert!(runs > 0 && runs < planned, "{runs} of {planned}");
    let lines =
        std::fs::read_to_string(out.join("robustness-001").join("results.jsonl")).unwrap().lines().count();
    assert_eq!(lines as u64, runs, "every finished run kept, no cancelled one");
}
