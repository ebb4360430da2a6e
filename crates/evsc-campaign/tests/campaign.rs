//! A small campaign end to end: the files it writes, the scorecard's shape, the report in a
//! browser, a run that fails, and an interrupted campaign.

use evsc_campaign::spec::Campaign;
use evsc_campaign::{Options, Runs};
use evsc_report::scorecard::{Scorecard, Verdict};
use evsc_sim::params::SimParams;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("evsc-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The controllers' upper layer without its wall-clock cap, so runs don't depend on the machine.
fn params() -> SimParams {
    let mut p = SimParams::default();
    p.upper.max_time = 1.0;
    p
}

fn run(c: &Campaign, p: &SimParams, out: &Path, cancel: bool) -> evsc_campaign::Outcome {
    let opts = Options { out: out.to_path_buf(), runs: Runs::Key };
    evsc_campaign::run(c, p, &opts, &|_, _| {}, &AtomicBool::new(cancel)).unwrap()
}

#[test]
fn smoke_campaign_writes_scorecard_report_and_runs() {
    let out = tmp("smoke");
    let c = Campaign::resolve("smoke").unwrap();
    let o = run(&c, &params(), &out, false);
    assert!(o.dir.starts_with(&out) && o.dir.file_name().unwrap().to_str().unwrap().starts_with("campaign-"));
    for f in ["scorecard.json", "scorecard.png", "scorecard.svg", "report.html"] {
        assert!(o.dir.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} missing");
    }
    // The JSON on disk is the scorecard returned.
    let text = std::fs::read_to_string(o.dir.join("scorecard.json")).unwrap();
    let sc: Scorecard = serde_json::from_str(&text).unwrap();
    assert_eq!(sc, o.scorecard);
    assert!(!sc.partial);
    assert_eq!(sc.controllers, c.controllers);
    // One row per test of the smoke file (one μ, one level each), a cell per controller.
    assert_eq!(sc.tests.len(), 4, "{:?}", sc.tests.iter().map(|t| &t.id).collect::<Vec<_>>());
    for row in &sc.tests {
        assert_eq!(row.cells.len(), c.controllers.len());
        for cell in &row.cells {
            assert!(
                cell.verdict != Verdict::Error && cell.verdict != Verdict::NotRun,
                "{}: {cell:?}",
                row.id
            );
            assert!(!cell.runs.is_empty());
            // Every run has its folder with its summary and scenario; the run each cell shows
            // also its time series and pictures.
            for r in &cell.runs {
                for f in ["summary.json", "scenario.toml"] {
                    assert!(o.dir.join(r).join(f).exists(), "{r}/{f}");
                }
            }
            let full = cell.runs.iter().filter(|r| o.dir.join(r).join("timeseries.csv").exists()).count();
            assert!(full >= 1, "{}: no run with its time series", row.id);
            // The scenario written is exactly what ran: it reads back and runs again.
            let s = evsc_sim::scenario::Scenario::resolve(
                o.dir.join(&cell.runs[0]).join("scenario.toml").to_str().unwrap(),
            )
            .unwrap();
            assert_eq!(
                s.to_toml(),
                std::fs::read_to_string(o.dir.join(&cell.runs[0]).join("scenario.toml")).unwrap()
            );
            // Judged cells carry criteria with thresholds and measured values.
            if matches!(cell.verdict, Verdict::Pass | Verdict::Fail) {
                assert!(cell.criteria.iter().all(|k| k.threshold.is_finite()));
                assert_eq!(cell.verdict == Verdict::Pass, cell.criteria.iter().all(|k| k.pass));
            }
        }
    }
    let fmvss = &sc.tests[0];
    assert_eq!(fmvss.test, "fmvss126");
    assert!(fmvss.cells.iter().all(|c| c.figures.contains_key("yaw_ratio_1s_max")));
    // The uncontrolled default car passes FMVSS 126's yaw criteria at 6.5 A on the dry road?
    // Whatever it does, the verdict agrees with its figures.
    for cell in &fmvss.cells {
        let r1 = cell.figures["yaw_ratio_1s_max"];
        let c1 = cell.criteria.iter().find(|k| k.source.contains("S5.2.1")).unwrap();
        assert_eq!(c1.pass, r1 <= 0.35);
    }
    // 5 A is the first amplitude the lateral-displacement criterion covers, however A prints.
    for cell in &fmvss.cells {
        assert!(cell.criteria.iter().any(|k| k.source.contains("S5.3")), "{cell:?}");
        let at5: Vec<&String> = cell.runs.iter().filter(|r| r.ends_with("-5.00A")).collect();
        assert_eq!(at5.len(), 2, "{:?}", cell.runs);
        for r in at5 {
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(o.dir.join(r).join("summary.json")).unwrap())
                    .unwrap();
            assert!(s["maneuver"]["pass_lateral"].is_boolean(), "{r}: {}", s["maneuver"]);
        }
    }
    // Counts add up.
    for t in &sc.totals {
        assert_eq!(t.pass + t.fail + t.info + t.error + t.not_run, sc.tests.len());
    }
    // The page names every test row and every controller.
    let html = std::fs::read_to_string(o.dir.join("report.html")).unwrap();
    for row in &sc.tests {
        assert!(html.contains(&format!("id=\"{}\"", row.id)), "section {} missing", row.id);
    }
    for c in &sc.controllers {
        assert!(html.contains(c.as_str()));
    }
    chromium_renders(&o.dir.join("report.html"));
    std::fs::remove_dir_all(&out).unwrap();
}

/// Debian's headless Chromium renders the report (CI installs it).
fn chromium_renders(html: &Path) {
    if std::env::var_os("EVSC_SKIP_CHROMIUM").is_some() {
        return;
    }
    let shot = html.with_file_name("report-screenshot.png");
    let o = std::process::Command::new("chromium")
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,2400"])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", html.display()))
        .output()
        .unwrap_or_else(|e| panic!("cannot run chromium ({e}); install it: apt-get install chromium"));
    assert!(o.status.success(), "chromium failed: {}", String::from_utf8_lossy(&o.stderr));
    assert!(shot.metadata().map(|m| m.len() > 10_000).unwrap_or(false), "no screenshot");
}

#[test]
fn a_failing_run_is_an_error_cell_and_the_campaign_goes_on() {
    let out = tmp("fault");
    let text = "name = \"fault\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"mu-split-braking\"\n\
                [[test]]\nkind = \"iso3888-1\"\n";
    let c = Campaign::parse(text, "fault.toml").unwrap();
    // A legal but unstable plant setting: a motor lag so short that even the plant's most
    // sub-steps leave RK4 unstable, so every run becomes non-finite.
    let mut p = params();
    p.vehicle.motor_time_constant = 1e-9;
    let o = run(&c, &p, &out, false);
    assert_eq!(o.scorecard.tests.len(), 2);
    for row in &o.scorecard.tests {
        let cell = &row.cells[0];
        assert_eq!(cell.verdict, Verdict::Error, "{cell:?}");
        assert!(cell.error.as_deref().unwrap_or("").contains("non-finite"), "{cell:?}");
    }
    assert_eq!(o.scorecard.totals[0].error, 2);
    assert!(o.dir.join("report.html").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn an_interrupted_campaign_writes_a_partial_scorecard() {
    let out = tmp("cancel");
    let c = Campaign::resolve("smoke").unwrap();
    let o = run(&c, &params(), &out, true);
    let sc = &o.scorecard;
    assert!(sc.partial);
    assert!(sc.tests.iter().flat_map(|t| &t.cells).all(|c| c.verdict == Verdict::NotRun));
    let on_disk: Scorecard =
        serde_json::from_str(&std::fs::read_to_string(o.dir.join("scorecard.json")).unwrap()).unwrap();
    assert!(on_disk.partial);
    let html = std::fs::read_to_string(o.dir.join("report.html")).unwrap();
    assert!(html.to_lowercase().contains("partial"));
    // Nothing half-written is left: no temporary files anywhere in the folder.
    fn walk(d: &Path, found: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, found);
            } else if p.file_name().unwrap().to_string_lossy().contains(".tmp") {
                found.push(p);
            }
        }
    }
    let mut tmps = Vec::new();
    walk(&o.dir, &mut tmps);
    assert!(tmps.is_empty(), "{tmps:?}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn row_ids_are_folder_names_inside_the_campaign() {
    let out = tmp("names");
    std::fs::create_dir_all(&out).unwrap();
    let mut ids = Vec::new();
    for (k, name) in ["../../escape", "/tmp/absolute", "", ".hidden"].iter().enumerate() {
        let text = evsc_sim::scenario::Scenario::builtin("step-steer")
            .unwrap()
            .to_toml()
            .replace("name = \"step-steer\"", &format!("name = {name:?}"));
        let f = out.join(format!("s{k}.toml"));
        std::fs::write(&f, text).unwrap();
        let c = Campaign::parse(
            &format!(
                "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"scenario\"\nscenario = {:?}\n",
                f.to_str().unwrap()
            ),
            "c.toml",
        )
        .unwrap();
        let rows = evsc_campaign::plan(&c, &params()).unwrap();
        ids.push(rows[0].id.clone());
    }
    for id in &ids {
        assert!(!id.is_empty() && !id.starts_with('.') && !id.contains('/'), "{id}");
        assert!(Path::new(id).components().count() == 1, "{id}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_verdict_does_not_depend_on_which_other_controllers_ran() {
    // The do-no-harm step steer is judged against the uncontrolled car and μ-split braking
    // against esc: with neither in the campaign they run for the judgement alone.
    let mut c = Campaign::resolve("smoke").unwrap();
    c.tests.retain(|t| {
        let k = format!("{t:?}");
        k.contains("StepSteer") || k.contains("MuSplit")
    });
    assert_eq!(c.tests.len(), 2, "{:?}", c.tests);
    let alone = Campaign { controllers: vec!["fixed".into()], ..c.clone() };
    let with = Campaign { controllers: vec!["off".into(), "esc".into(), "fixed".into()], ..c };
    let (out_a, out_w) = (tmp("alone"), tmp("with"));
    let a = run(&alone, &params(), &out_a, false).scorecard;
    let w = run(&with, &params(), &out_w, false).scorecard;
    assert_eq!(a.controllers, ["fixed"], "the references are not shown");
    for (ra, rw) in a.tests.iter().zip(&w.tests) {
        let (ca, cw) = (&ra.cells[0], &rw.cells[2]);
        assert_eq!(ca.controller, cw.controller);
        assert_eq!(ca.criteria, cw.criteria, "{}", ra.id);
        assert_eq!(ca.verdict, cw.verdict, "{}", ra.id);
        assert!(ca.criteria.len() > 3, "{}: judged against its reference: {:?}", ra.id, ca.criteria);
    }
    for d in [out_a, out_w] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
