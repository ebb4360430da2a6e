//! A scorecard to draw and render: every verdict, several tests, controllers with plain names.

#![allow(dead_code)]

use evsc_report::scorecard::{Cell, Criterion, Relation, Scorecard, TestRow, Verdict};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A folder under the system's temporary one, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("evsc-report-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const TESTS: [(&str, &str); 7] = [
    ("fmvss126", "FMVSS 126 sine with dwell"),
    ("iso3888-1", "ISO 3888-1 double lane change"),
    ("iso3888-2", "ISO 3888-2 obstacle avoidance"),
    ("iso7401", "ISO 7401 step steer"),
    ("iso7975", "ISO 7975 braking in a turn"),
    ("musplit-brake", "μ-split braking"),
    ("musplit-accel", "μ-split acceleration"),
];

fn cell(controller: &str, verdict: Verdict, n: usize) -> Cell {
    let v = 0.1 + 0.07 * (n % 7) as f64;
    let pass = verdict == Verdict::Pass;
    let criteria = match verdict {
        Verdict::Pass | Verdict::Fail => vec![
            Criterion::new(
                "yaw-rate ratio 1.00 s after completion of steer",
                "FMVSS 126 S5.2.1",
                Relation::AtMost,
                0.35,
                Some(if pass { v } else { 0.35 + v }),
                "-",
            ),
            Criterion::new(
                "lateral displacement",
                "FMVSS 126 S5.2.3",
                Relation::AtLeast,
                1.83,
                Some(2.1),
                "m",
            ),
        ],
        _ => Vec::new(),
    };
    let mut figures = BTreeMap::new();
    figures.insert("index_p_gamma".to_string(), v);
    figures.insert("max_abs_beta_deg".to_string(), 3.0 * v);
    Cell {
        controller: controller.to_string(),
        verdict,
        key_figure: match verdict {
            Verdict::Pass | Verdict::Fail => format!("{v:.2} / {:.2}", v / 4.0),
            Verdict::Info => format!("{:.0} km/h", 60.0 + n as f64),
            Verdict::Error | Verdict::NotRun => String::new(),
        },
        criteria,
        figures,
        error: (verdict == Verdict::Error).then(|| "non-finite state at t = 1.23 s".to_string()),
        runs: vec![format!("row{n}/{controller}")],
    }
}

/// `rows` test rows (test kinds cycle, μ differs) × the given controllers.
pub fn scorecard(rows: usize, controllers: &[&str]) -> Scorecard {
    let mus = [0.9, 0.5, 0.3];
    let tests = (0..rows)
        .map(|i| {
            let (kind, title) = TESTS[i % TESTS.len()];
            let mu = mus[(i / TESTS.len()) % mus.len()];
            let cells = controllers
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let verdict = match (i + 2 * k) % 9 {
                        0 | 3 | 5 | 8 => Verdict::Pass,
                        1 | 6 => Verdict::Fail,
                        2 => Verdict::Info,
                        4 => Verdict::Error,
                        _ => Verdict::NotRun,
                    };
                    cell(c, verdict, i)
                })
                .collect();
            TestRow {
                id: format!("{kind}-mu{mu}-{i}"),
                test: kind.to_string(),
                title: title.to_string(),
                conditions: format!("μ {mu}, 80 km/h, coasting"),
                mu,
                key_figure: "largest yaw ratio at 1 s / 1.75 s".to_string(),
                cells,
            }
        })
        .collect();
    Scorecard {
        campaign: "default".to_string(),
        partial: true,
        controllers: controllers.iter().map(|c| c.to_string()).collect(),
        tests,
        totals: Vec::new(),
        wall_time_s: 1234.5,
        version: "0.1.0".to_string(),
    }
}

/// Width and height of a PNG, from its header.
pub fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[1..4], b"PNG", "{} is no PNG", path.display());
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}
