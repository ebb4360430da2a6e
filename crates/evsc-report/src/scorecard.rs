//! The scorecard of a campaign: per test (at one set of conditions) and controller, each criterion
//! with its threshold, the measured value and the verdict. `evsc-campaign` fills it; this module
//! holds its types (written as `scorecard.json`) and draws it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How a measured value is held against its threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Relation {
    /// Passes when value ≤ threshold.
    #[serde(rename = "<=")]
    AtMost,
    /// Passes when value ≥ threshold.
    #[serde(rename = ">=")]
    AtLeast,
}

impl Relation {
    pub fn symbol(self) -> &'static str {
        match self {
            Relation::AtMost => "≤",
            Relation::AtLeast => "≥",
        }
    }

    pub fn holds(self, value: f64, threshold: f64) -> bool {
        match self {
            Relation::AtMost => value <= threshold,
            Relation::AtLeast => value >= threshold,
        }
    }
}

/// One criterion of a standard (or of evsc, where `source` says so).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Criterion {
    /// What is measured, e.g. "yaw-rate ratio 1.00 s after completion of steer".
    pub name: String,
    /// Where the criterion comes from, e.g. "FMVSS 126 S5.2.1".
    pub source: String,
    pub relation: Relation,
    pub threshold: f64,
    /// The measured value; `None` when it could not be measured (then the criterion fails).
    pub value: Option<f64>,
    pub unit: String,
    pub pass: bool,
}

impl Criterion {
    /// A criterion judged on its value (a missing or non-finite value fails).
    pub fn new(
        name: impl Into<String>,
        source: impl Into<String>,
        relation: Relation,
        threshold: f64,
        value: Option<f64>,
        unit: impl Into<String>,
    ) -> Criterion {
        let value = value.filter(|v| v.is_finite());
        let pass = value.is_some_and(|v| relation.holds(v, threshold));
        Criterion {
            name: name.into(),
            source: source.into(),
            relation,
            threshold,
            value,
            unit: unit.into(),
            pass,
        }
    }
}

/// The verdict of a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every criterion holds.
    Pass,
    /// At least one criterion fails.
    Fail,
    /// The test has no pass/fail criterion: the figures are information.
    Info,
    /// The run could not be carried out or scored (panic, non-finite state, solver failure).
    Error,
    /// Not run: the campaign was interrupted first.
    NotRun,
}

/// One test at one set of conditions, for one controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub controller: String,
    pub verdict: Verdict,
    /// The figure shown in the scorecard's cell, e.g. "0.12 / 0.03" or "74 km/h".
    pub key_figure: String,
    pub criteria: Vec<Criterion>,
    /// Every figure measured (names with units as in `summary.json`'s `maneuver`).
    pub figures: BTreeMap<String, f64>,
    /// Why the cell is an error, or what else went wrong.
    pub error: Option<String>,
    /// The run folders of this cell, relative to the campaign folder.
    pub runs: Vec<String>,
}

/// One row of the scorecard: a test at one set of conditions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestRow {
    /// Unique id, e.g. `fmvss126-mu0.9`; also the folder of its runs.
    pub id: String,
    /// The test's kind, e.g. `fmvss126`, `iso3888-2`.
    pub test: String,
    /// Human title, e.g. "FMVSS 126 sine with dwell".
    pub title: String,
    /// Conditions in words, e.g. "μ 0.9, 80 km/h, coasting".
    pub conditions: String,
    pub mu: f64,
    /// What the key figure of each cell is, e.g. "largest yaw ratio at 1 s / 1.75 s".
    pub key_figure: String,
    /// One cell per controller, in the scorecard's controller order.
    pub cells: Vec<Cell>,
}

/// Per controller: the counts of verdicts and the paper's indices per test row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    pub controller: String,
    pub pass: usize,
    pub fail: usize,
    pub info: usize,
    pub error: usize,
    pub not_run: usize,
    /// Test row id → index name → value (Pγ, PVy, PT, Pκ, torque oscillation …).
    pub indices: BTreeMap<String, BTreeMap<String, f64>>,
}

/// The whole scorecard (`scorecard.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scorecard {
    /// Campaign name (`default`, or the campaign file's stem).
    pub campaign: String,
    /// True when the campaign was interrupted: some cells are `not-run`.
    pub partial: bool,
    pub controllers: Vec<String>,
    pub tests: Vec<TestRow>,
    pub totals: Vec<Totals>,
    /// Wall time of the campaign [s].
    pub wall_time_s: f64,
    /// evsc version that ran it.
    pub version: String,
}

impl Scorecard {
    /// Recomputes `totals` from the cells.
    pub fn tally(&mut self) {
        self.totals = self
            .controllers
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let mut t = Totals {
                    controller: c.clone(),
                    pass: 0,
                    fail: 0,
                    info: 0,
                    error: 0,
                    not_run: 0,
                    indices: BTreeMap::new(),
                };
                for row in &self.tests {
                    let Some(cell) = row.cells.get(k) else { continue };
                    match cell.verdict {
                        Verdict::Pass => t.pass += 1,
                        Verdict::Fail => t.fail += 1,
                        Verdict::Info => t.info += 1,
                        Verdict::Error => t.error += 1,
                        Verdict::NotRun => t.not_run += 1,
                    }
                    let ix: BTreeMap<String, f64> = cell
                        .figures
                        .iter()
                        .filter(|(n, _)| n.starts_with("index_"))
                        .map(|(n, v)| (n.clone(), *v))
                        .collect();
                    if !ix.is_empty() {
                        t.indices.insert(row.id.clone(), ix);
                    }
                }
                t
            })
            .collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_judge_their_values() {
        let c = Criterion::new("ratio", "FMVSS 126", Relation::AtMost, 0.35, Some(0.2), "-");
        assert!(c.pass);
        assert!(!Criterion::new("ratio", "FMVSS 126", Relation::AtMost, 0.35, Some(0.36), "-").pass);
        assert!(Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, Some(1.83), "m").pass);
        assert!(!Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, None, "m").pass);
        assert!(!Criterion::new("lat", "FMVSS 126", Relation::AtLeast, 1.83, Some(f64::NAN), "m").pass);
    }
}
