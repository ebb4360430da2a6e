//! The report as a browser shows it: headless Chromium opens the page from disk (no network) and
//! takes a screenshot. Needs Debian's `chromium` (`apt-get install chromium`); set
//! `EVSC_SKIP_CHROMIUM=1` to skip where it cannot be installed.

mod common;

use common::{png_size, scorecard, TempDir};
use evsc_report::html::{self, Figure, Section};
use evsc_report::plot::{self, Panel, Series, PALETTE};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn chromium() -> Option<String> {
    ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()))
        .map(String::from)
}

fn line_figure(dir: &Path, name: &str, title: &str) -> Figure {
    let pts = |f: f64| (0..200).map(|i| (i as f64 * 0.02, (i as f64 * 0.02 * f).sin())).collect::<Vec<_>>();
    let fig = plot::Figure {
        title: title.into(),
        columns: 2,
        panels: vec![
            Panel {
                title: "Yaw rate".into(),
                x_label: "time [s]".into(),
                y_label: "γ [rad/s]".into(),
                series: vec![
                    Series::solid("off", PALETTE[0], pts(3.0)),
                    Series::solid("esc", PALETTE[1], pts(2.0)),
                ],
                hlines: vec![(0.5, "limit".into())],
                ..Panel::default()
            },
            Panel {
                title: "Sideslip".into(),
                x_label: "time [s]".into(),
                y_label: "β [deg]".into(),
                series: vec![Series::dashed("β", PALETTE[2], pts(1.0))],
                ..Panel::default()
            },
        ],
        panel_size: (560, 320),
    };
    let files = fig.save(&dir.join(name)).unwrap();
    Figure::from_file(title, &files[1]).unwrap()
}

#[test]
fn chromium_renders_the_report() {
    if std::env::var("EVSC_SKIP_CHROMIUM").is_ok_and(|v| v == "1") {
        eprintln!("EVSC_SKIP_CHROMIUM=1: the Chromium test is skipped");
        return;
    }
    let browser = chromium().unwrap_or_else(|| {
        panic!("this test needs Chromium: apt-get install chromium (or set EVSC_SKIP_CHROMIUM=1)")
    });
    let d = TempDir::new("chromium");
    let sc = scorecard(6, &["off", "fixed", "adaptive", "esc"]);
    let sections = vec![
        Section {
            id: "fmvss126".into(),
            title: "FMVSS 126 sine with dwell".into(),
            intro: "Sine with dwell at 0.8 Hz, steering amplitude up to 6.5 times the 0.3 g angle.".into(),
            figures: vec![line_figure(d.path(), "fmvss126", "FMVSS 126 — yaw rate and sideslip")],
        },
        Section {
            id: sc.tests[1].id.clone(),
            title: String::new(),
            intro: "Double lane change through the ISO 3888-1 cones.".into(),
            figures: vec![line_figure(d.path(), "iso3888", "ISO 3888-1 — all controllers")],
        },
    ];
    let page = d.path().join("report.html");
    html::write(&page, &sc, &sections).unwrap();
    let shot = d.path().join("screenshot.png");
    let mut child = Command::new(&browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run"])
        .arg(format!("--user-data-dir={}", d.path().join("profile").display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=1280,2400")
        .arg(format!("file://{}", page.display()))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("chromium starts");
    // A browser that hangs must not hang the test suite.
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(180) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium took longer than 180 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    assert!(status.success(), "chromium failed ({status}):\n{err}");
    let len = std::fs::metadata(&shot).map(|m| m.len()).unwrap_or(0);
    assert!(len > 10_000, "the screenshot is {len} bytes:\n{err}");
    assert_eq!(png_size(&shot), (1280, 2400));
    // Kept for looking at by hand.
    if let Ok(out) = std::env::var("EVSC_CHROMIUM_PNG") {
        std::fs::copy(&shot, &out).unwrap();
        std::fs::copy(&page, Path::new(&out).with_extension("html")).unwrap();
    }
}
