//! # evsc-campaign
//!
//! The controller registry ([`controllers`]) and the standard ESC test battery: campaign files
//! ([`spec`]), the tests and their criteria ([`battery`]), and [`run`], which carries a campaign
//! out for every controller in parallel and writes `campaign-NNN/` with the scorecard
//! (`scorecard.json`, `scorecard.png`/`.svg`), the self-contained `report.html` and every run's own
//! folder. The CLI's `evsc campaign` and the Python package call [`run`].

pub mod batch;
pub mod battery;
pub mod cars;
pub mod controllers;
mod figures;
pub mod harm;
pub mod robustness;
pub mod spec;

use anyhow::{Context, Result};
use battery::{Plan, Row, Single};
use evsc_report::scorecard::{Cell, Criterion, Scorecard, TestRow, Verdict};
use evsc_sim::indices::{summarize, Summary};
use evsc_sim::params::SimParams;
use evsc_sim::runner::{self, RunOutput};
use evsc_sim::scenario::Scenario;
use rayon::prelude::*;
use spec::Campaign;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// What each run's folder holds. Every run gets `summary.json` and `scenario.toml` (enough to
/// run it again: `evsc simulate <folder>/scenario.toml --controller …`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Runs {
    /// The runs the report shows (one per cell) also get `timeseries.csv`: the default battery's
    /// folder stays near 150 MB instead of about 1.7 GB.
    #[default]
    Key,
    /// Every run's folder as `evsc simulate` writes it, `run.png`/`.svg` included.
    All,
}

/// How a campaign is carried out.
#[derive(Clone, Debug)]
pub struct Options {
    /// Parent folder; the campaign writes a new `campaign-NNN` in it.
    pub out: PathBuf,
    pub runs: Runs,
}

/// What a finished (or interrupted) campaign left.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub dir: PathBuf,
    pub scorecard: Scorecard,
    /// The files written at the campaign's top level.
    pub files: Vec<PathBuf>,
}

/// A run folder being written. It lives under the hidden name `<parent>/.<stem>-NNN.part` until
/// [`finish`](RunDir::finish) renames it to `<parent>/<stem>-NNN`, so a folder under its final
/// name is always complete; dropped unfinished, it is removed.
#[derive(Debug)]
pub struct RunDir {
    part: PathBuf,
    dest: PathBuf,
    done: bool,
}

impl RunDir {
    /// Where to write: the `.part` folder.
    pub fn path(&self) -> &Path {
        &self.part
    }

    /// The final name, `<parent>/<stem>-NNN`.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Gives the folder its final name; returns it.
    pub fn finish(mut self) -> Result<PathBuf> {
        std::fs::rename(&self.part, &self.dest)
            .with_context(|| format!("cannot rename {} to {}", self.part.display(), self.dest.display()))?;
        self.done = true;
        Ok(self.dest.clone())
    }

    /// Leaves the unfinished `.part` folder where it is (for what it holds); returns its path.
    pub fn keep(mut self) -> PathBuf {
        self.done = true;
        self.part.clone()
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.part);
        }
    }
}

/// A new run folder `<parent>/<stem>-NNN` (see [`RunDir`]), numbered after the existing ones:
/// runs never overwrite. `stem` goes through [`slug`], so the folder is always inside `parent`.
///
/// A number is claimed by creating `.<stem>-NNN.part` (only one process can), skipping numbers
/// whose final or `.part` name exists; the final name is checked again after the claim, in case
/// a run holding the number finished in between. An interrupted run's leftover `.part` only
/// costs its number.
pub fn new_run_dir(parent: &Path, stem: &str) -> Result<RunDir> {
    let stem = slug(stem);
    std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    let taken = |p: &Path| p.symlink_metadata().is_ok();
    for n in 1..10_000 {
        let name = format!("{stem}-{n:03}");
        let dest = parent.join(&name);
        if taken(&dest) {
            continue;
        }
        let part = parent.join(format!(".{name}.part"));
        match std::fs::create_dir(&part) {
            Ok(()) if taken(&dest) => {
                let _ = std::fs::remove_dir(&part);
            }
            Ok(()) => return Ok(RunDir { part, dest, done: false }),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", part.display())),
        }
    }
    anyhow::bail!("{} holds too many runs named {stem}-NNN", parent.display())
}

/// Why a run gave no result.
enum RunError {
    Cancelled,
    Failed(String),
}

/// One finished run: its output (kept only where a figure needs it) and summary.
struct Done {
    out: RunOutput,
    summary: Summary,
    folder: String,
}

/// Builds a controller by name for a run: [`controllers::make`] in [`run`]; [`run_with`] takes
/// another (a controller outside the registry, e.g. an f32 build of A).
pub type MakeController =
    dyn Fn(&str, &SimParams) -> Result<Box<dyn evsc_core::control::Controller + Send>, String> + Sync;

/// The shared state of a campaign while it runs.
struct Ctx<'a> {
    params: &'a SimParams,
    make: &'a MakeController,
    dir: &'a Path,
    runs: Runs,
    cancel: &'a AtomicBool,
    done: AtomicUsize,
    total: AtomicUsize,
    progress: &'a (dyn Fn(usize, usize) + Sync),
}

impl Ctx<'_> {
    /// Runs `scenario` with `controller` into `<dir>/<folder>`; a panic, a fault or a file that
    /// cannot be written is the run's failure. A `key` run's folder gets its time series. Only
    /// runs that `keep` their log hold it in memory (the report may draw them); the others keep
    /// their summary.
    fn execute(
        &self,
        scenario: &Scenario,
        controller: &str,
        folder: &str,
        (key, keep): (bool, bool),
        started: &AtomicUsize,
    ) -> Result<Done, RunError> {
        if self.cancel.load(Ordering::Relaxed) {
            return Err(RunError::Cancelled);
        }
        started.fetch_add(1, Ordering::Relaxed);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<Done, String> {
            let mut c = (self.make)(controller, self.params)?;
            let out = runner::run(scenario, self.params, c.as_mut(), &mut |_| {});
            let summary = summarize(&out);
            let path = self.dir.join(folder);
            let all = self.runs == Runs::All;
            write_run(&out, &summary, &path, key || all, all)
                .map_err(|e| format!("cannot write {}: {e:#}", path.display()))?;
            let mut out = out;
            if !keep {
                out.log = Vec::new();
            }
            Ok(Done { out, summary, folder: folder.to_string() })
        }));
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        (self.progress)(n, self.total.load(Ordering::Relaxed));
        match result {
            Ok(Ok(d)) => match &d.out.failure {
                Some(f) => Err(RunError::Failed(format!("{folder}: {f}"))),
                None => Ok(d),
            },
            Ok(Err(e)) => Err(RunError::Failed(format!("{folder}: {e}"))),
            Err(p) => {
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into());
                Err(RunError::Failed(format!("{folder}: internal error: {msg}")))
            }
        }
    }
}

/// A run's folder: its summary and scenario, with `series` its time series, with `pictures` its
/// `run.png`/`.svg`, as `evsc simulate` writes them.
fn write_run(out: &RunOutput, summary: &Summary, dir: &Path, series: bool, pictures: bool) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    evsc_report::atomic::write(&dir.join("scenario.toml"), out.scenario.to_toml().as_bytes())?;
    if series {
        evsc_report::run::write_timeseries(out, &dir.join("timeseries.csv"))?;
    }
    if pictures {
        evsc_report::run::plot_run(out, &dir.join("run"))?;
    }
    evsc_report::run::write_json(summary, &dir.join("summary.json"))?;
    Ok(())
}

/// What a cell gives the figures besides its scorecard cell.
#[derive(Default)]
struct Kept {
    /// The run the report plots for this controller.
    shown: Option<RunOutput>,
    /// Every run's summary (FMVSS series, ISO 3888-2 search, single runs).
    summaries: Vec<Summary>,
    /// ISO 3888-2: (entry speed, passed).
    tries: Vec<(f64, bool)>,
}

fn verdict(criteria: &[Criterion]) -> Verdict {
    if criteria.iter().any(|c| !c.pass) {
        Verdict::Fail
    } else if criteria.iter().any(|c| c.source != battery::SANITY) {
        Verdict::Pass
    } else {
        Verdict::Info
    }
}

fn judged_cell(
    controller: &str,
    criteria: Vec<Criterion>,
    key_figure: String,
    figures: BTreeMap<String, f64>,
    runs: Vec<String>,
) -> Cell {
    let verdict = if criteria.is_empty() { Verdict::Info } else { verdict(&criteria) };
    Cell { controller: controller.to_string(), verdict, key_figure, criteria, figures, error: None, runs }
}

fn error_cell(controller: &str, verdict: Verdict, why: String, runs: Vec<String>) -> Cell {
    Cell {
        controller: controller.to_string(),
        verdict,
        key_figure: if verdict == Verdict::NotRun { "not run".into() } else { "error".into() },
        criteria: vec![],
        figures: BTreeMap::new(),
        error: Some(why),
        runs,
    }
}

/// Collects a cell's runs: the first failure makes it an error, a cancelled run makes it not-run.
fn gather(controller: &str, results: Vec<Result<Done, RunError>>) -> Result<Vec<Done>, Box<Cell>> {
    let mut done = Vec::new();
    let mut failed = Vec::new();
    let mut cancelled = false;
    for r in results {
        match r {
            Ok(d) => done.push(d),
            Err(RunError::Failed(e)) => failed.push(e),
            Err(RunError::Cancelled) => cancelled = true,
        }
    }
    let runs: Vec<String> = done.iter().map(|d| d.folder.clone()).collect();
    if !failed.is_empty() {
        let more = if failed.len() > 1 {
            format!(" (and {} more failed runs)", failed.len() - 1)
        } else {
            String::new()
        };
        return Err(Box::new(error_cell(controller, Verdict::Error, format!("{}{more}", failed[0]), runs)));
    }
    if cancelled {
        return Err(Box::new(error_cell(
            controller,
            Verdict::NotRun,
            "the campaign was interrupted".into(),
            runs,
        )));
    }
    Ok(done)
}

/// The FMVSS 126 vehicle figure A [deg]: the slowly increasing steer at 80 km/h on the dry road of
/// the built-in `sine-dwell`, uncontrolled. The same A serves the low-μ series (A is a property
/// of the vehicle, measured on the standard's surface).
pub fn fmvss_a(params: &SimParams) -> Result<f64> {
    let s = Scenario::builtin("sine-dwell").context("the built-in scenario sine-dwell is missing")?;
    let sis = runner::slowly_increasing_steer(&s, params).ok_or_else(|| {
        anyhow::anyhow!(
            "FMVSS 126: the slowly increasing steer at 80 km/h never reached 0.375 g, so A is undefined"
        )
    })?;
    Ok(sis.a_deg)
}

/// One cell; `started` counts the runs it set going (for the progress total).
fn cell_for(
    ctx: &Ctx,
    row: &Row,
    controller: &str,
    a_deg: &Result<f64, String>,
    started: &AtomicUsize,
) -> (Cell, Kept) {
    let base = format!("{}/{}", row.id, controller);
    match &row.plan {
        Plan::Fmvss { mu, amplitudes_a, lateral_applies } => {
            let a = match a_deg {
                Ok(a) => *a,
                Err(e) => {
                    return (error_cell(controller, Verdict::Error, e.clone(), vec![]), Kept::default())
                }
            };
            let amps: Vec<f64> = match amplitudes_a {
                Some(k) => k.iter().map(|k| k * a).collect(),
                None => battery::fmvss_amplitudes(a),
            };
            let last = amps.iter().copied().fold(0.0, f64::max);
            let jobs: Vec<(&str, usize, f64)> = ["left", "right"]
                .iter()
                .flat_map(|d| amps.iter().enumerate().map(move |(k, &x)| (*d, k, x)))
                .collect();
            let results: Vec<_> = jobs
                .par_iter()
                .map(|&(dir, k, amp)| {
                    let s = battery::builtin_with(
                        "sine-dwell",
                        &[
                            ("road", battery::uniform(*mu)),
                            ("steering.first", Some(dir.into())),
                            ("steering.a_deg", Some(a.into())),
                            ("steering.amplitude_a", None),
                            ("steering.amplitude_deg", Some(amp.into())),
                        ],
                    )
                    .map_err(|e| RunError::Failed(format!("{e:#}")))?;
                    // Numbered: two amplitudes that print alike never share a folder.
                    let folder = format!("{base}/{dir}-{k:02}-{:.2}A", amp / a);
                    let key = dir == "left" && amp == last;
                    ctx.execute(&s, controller, &folder, (key, key), started)
                })
                .collect();
            let done = match gather(controller, results) {
                Ok(d) => d,
                Err(c) => return (*c, Kept::default()),
            };
            let sums: Vec<&Summary> = done.iter().map(|d| &d.summary).collect();
            let (criteria, mut figures, key) = battery::judge_fmvss(&sums, *lateral_applies);
            figures.insert("final_amplitude_deg".into(), last);
            let mut kept =
                Kept { summaries: done.iter().map(|d| d.summary.clone()).collect(), ..Kept::default() };
            if let Some(d) = done.iter().find(|d| {
                d.folder.contains("/left-")
                    && d.out.sine_dwell_amplitude.is_some_and(|x| (x.0 - last).abs() < 1e-3)
            }) {
                battery::index_figures(&d.summary, &mut figures);
                kept.shown = Some(d.out.clone());
            }
            let runs = done.iter().map(|d| d.folder.clone()).collect();
            (judged_cell(controller, criteria, key, figures, runs), kept)
        }
        Plan::Iso3888_2 { mu, from_kmh, to_kmh } => {
            // Every search run keeps its log until the search knows which one the report shows.
            let run_at = |kmh: f64| -> Result<Done, RunError> {
                let s = battery::builtin_with(
                    "iso3888-2",
                    &[("road", battery::uniform(*mu)), ("speed.initial_kmh", Some(kmh.into()))],
                )
                .map_err(|e| RunError::Failed(format!("{e:#}")))?;
                ctx.execute(&s, controller, &format!("{base}/{kmh}kmh"), (false, true), started)
            };
            let mut grid: Vec<f64> = Vec::new();
            let mut v = *from_kmh;
            while v < *to_kmh - 1e-9 {
                grid.push(v);
                v += 5.0;
            }
            grid.push(*to_kmh);
            let coarse: Vec<_> = grid.par_iter().map(|&v| run_at(v)).collect();
            let mut done = match gather(controller, coarse) {
                Ok(d) => d,
                Err(c) => return (*c, Kept::default()),
            };
            let speed = |d: &Done| d.out.scenario.speed.initial_kmh;
            let tries = |done: &[Done]| -> Vec<(f64, bool)> {
                done.iter().map(|d| (speed(d), battery::lane_change_passed(&d.summary))).collect()
            };
            if let Some(b) = battery::best_speed(&tries(&done)) {
                let fine: Vec<f64> = (1..5).map(|k| b + k as f64).filter(|&v| v < *to_kmh - 1e-9).collect();
                let more: Vec<_> = fine.par_iter().map(|&v| run_at(v)).collect();
                match gather(controller, more) {
                    Ok(d) => done.extend(d),
                    Err(c) => return (*c, Kept::default()),
                }
            }
            done.sort_by(|a, b| speed(a).total_cmp(&speed(b)));
            let t = tries(&done);
            let best = battery::best_speed(&t);
            // The run the report shows: the fastest passed, else the slowest tried.
            let shown = match best {
                Some(b) => done.iter().position(|d| speed(d) == b),
                None => Some(0),
            }
            .and_then(|i| done.get(i));
            let mut figures = BTreeMap::new();
            if let Some(b) = best {
                figures.insert("max_speed_passed_kmh".into(), b);
            }
            figures.insert("speeds_tried".into(), t.len() as f64);
            if let Some(d) = shown {
                battery::index_figures(&d.summary, &mut figures);
                // Its full folder: the runs were written before the search knew which it would show.
                let path = ctx.dir.join(&d.folder);
                if let Err(e) = write_run(&d.out, &d.summary, &path, true, ctx.runs == Runs::All) {
                    let why = format!("cannot write {}: {e:#}", path.display());
                    return (error_cell(controller, Verdict::Error, why, vec![]), Kept::default());
                }
            }
            let key = best.map_or(format!("< {from_kmh:.0} km/h"), |b| format!("{b:.0} km/h"));
            let cell = judged_cell(
                controller,
                vec![],
                key,
                figures,
                done.iter().map(|d| d.folder.clone()).collect(),
            );
            let kept = Kept {
                shown: shown.map(|d| d.out.clone()),
                summaries: done.iter().map(|d| d.summary.clone()).collect(),
                tries: t,
            };
            (cell, kept)
        }
        Plan::Single { scenario, kind } => {
            let r = ctx.execute(scenario, controller, &base, (true, true), started);
            let done = match gather(controller, vec![r]) {
                Ok(mut d) => d.remove(0),
                Err(c) => return (*c, Kept::default()),
            };
            let (criteria, key) = battery::judge_single(*kind, &done.summary);
            let mut figures = BTreeMap::new();
            battery::maneuver_figures(&done.summary, &mut figures);
            battery::index_figures(&done.summary, &mut figures);
            let cell = judged_cell(controller, criteria, key, figures, vec![done.folder.clone()]);
            (cell, Kept { summaries: vec![done.summary.clone()], shown: Some(done.out), tries: vec![] })
        }
    }
}

/// Criteria of one run judged against another controller's run of the same test.
type Judge = fn(&Summary, &Summary) -> Vec<Criterion>;

/// Adds to every judged cell of a row but the `o`th the criteria `judge` draws from its run and
/// that of the `o`th controller.
fn judge_against(cells: &mut [(Cell, Kept)], o: usize, judge: Judge) {
    let Some(other) = cells[o].1.summaries.first().cloned() else { return };
    for (k, (cell, kept)) in cells.iter_mut().enumerate() {
        if k == o || !matches!(cell.verdict, Verdict::Pass | Verdict::Fail | Verdict::Info) {
            continue;
        }
        if let Some(s) = kept.summaries.first() {
            cell.criteria.extend(judge(s, &other));
            cell.verdict = verdict(&cell.criteria);
        }
    }
}

/// How many runs a row plans per controller (the ISO 3888-2 refinement counted at its largest).
fn planned_runs(row: &Row, a_deg: Option<f64>) -> usize {
    match &row.plan {
        Plan::Fmvss { amplitudes_a, .. } => {
            2 * match (amplitudes_a, a_deg) {
                (Some(k), _) => k.len(),
                (None, Some(a)) => battery::fmvss_amplitudes(a).len(),
                (None, None) => 0,
            }
        }
        Plan::Iso3888_2 { from_kmh, to_kmh, .. } => {
            ((to_kmh - from_kmh) / 5.0 - 1e-9).ceil() as usize + 1 + 4
        }
        Plan::Single { .. } => 1,
    }
}

/// A row id as a folder name: letters, digits, `.`, `_` and `-` only, never empty, never starting
/// with a dot (a scenario file's `name` could otherwise lead outside the campaign's folder).
pub fn slug(id: &str) -> String {
    let s: String =
        id.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '-' }).collect();
    let s = s.trim_start_matches(['.', '-']).to_string();
    if s.is_empty() {
        "test".into()
    } else {
        s
    }
}

/// The names of the files a campaign writes into its folder (and their stems): no run folder takes
/// one of them, whatever the tests are called.
const CAMPAIGN_FILES: [&str; 8] = [
    "scorecard",
    "scorecard.json",
    "scorecard.png",
    "scorecard.svg",
    "report",
    "report.html",
    "summary.png",
    "summary.svg",
];

/// The rows of a campaign, with unique ids that are safe folder names. Linear in the number of
/// rows. A campaign without tests, or with a test that plans no run (every level beyond the car's
/// limit, say), is refused, naming the tests: it would "pass" having run nothing.
pub fn plan(campaign: &Campaign, params: &SimParams) -> Result<Vec<Row>> {
    anyhow::ensure!(!campaign.tests.is_empty(), "the campaign has no tests: nothing to run");
    let mut rows: Vec<Row> = Vec::new();
    let mut taken: std::collections::HashSet<String> = std::collections::HashSet::new();
    let mut next: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut empty = Vec::new();
    for (i, t) in campaign.tests.iter().enumerate() {
        let made = battery::rows(t, params).with_context(|| format!("test[{i}] ({})", t.kind()))?;
        if made.is_empty() {
            empty.push(format!("test[{i}] ({})", t.kind()));
        }
        for mut r in made {
            r.id = slug(&r.id);
            if CAMPAIGN_FILES.iter().any(|f| f.eq_ignore_ascii_case(&r.id)) {
                r.id = format!("test-{}", r.id);
            }
            let base = r.id.clone();
            let n = next.entry(base.clone()).or_insert(2);
            while taken.contains(&r.id) {
                r.id = format!("{base}-{n}");
                *n += 1;
            }
            taken.insert(r.id.clone());
            rows.push(r);
        }
    }
    anyhow::ensure!(
        empty.is_empty(),
        "{} plan no run (every level beyond what the car can do, or none given): {}",
        if empty.len() == 1 { "this test would" } else { "these tests would" },
        empty.join(", ")
    );
    Ok(rows)
}

/// Carries out `campaign` for its controllers in parallel and writes `<opts.out>/campaign-NNN/`.
/// `progress(done, total)` is called after every run; when `cancel` is set, runs not yet started
/// are skipped and the scorecard of what finished is written, marked partial.
pub fn run(
    campaign: &Campaign,
    params: &SimParams,
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<Outcome> {
    run_with(campaign, params, opts, progress, cancel, &registry)
}

/// The registry's controllers ([`controllers::make`]) as a [`MakeController`].
pub fn registry(name: &str, p: &SimParams) -> Result<Box<dyn evsc_core::control::Controller + Send>, String> {
    controllers::make(name, p).map_err(|e| e.to_string())
}

/// [`run`] with the controllers built by `make` (the campaign's names are not checked against
/// the registry here: `make` refuses what it does not know).
pub fn run_with(
    campaign: &Campaign,
    params: &SimParams,
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
    make: &MakeController,
) -> Result<Outcome> {
    let started = std::time::Instant::now();
    let rows = plan(campaign, params)?;
    check_rows(&rows, params)?;
    // Written as `.campaign-NNN.part`, renamed once the scorecard is written.
    let run_dir = new_run_dir(&opts.out, "campaign")?;
    let dir = run_dir.path().to_path_buf();
    let (scorecard, files) =
        match run_in(campaign, params, &rows, &dir, opts, progress, cancel, started, make) {
            Ok(done) => done,
            // The runs may be hours of work: an incomplete folder keeps its `.part` name, not its runs' loss.
            Err(e) => {
                let part = run_dir.keep();
                return Err(e.context(format!("the runs written so far are in {}", part.display())));
            }
        };
    let final_dir = run_dir.finish()?;
    let files = files
        .iter()
        .map(|f| f.strip_prefix(&dir).map(|r| final_dir.join(r)).unwrap_or_else(|_| f.clone()))
        .collect();
    Ok(Outcome { dir: final_dir, scorecard, files })
}

/// Every scenario the campaign runs, checked against the parameter set before anything runs.
fn check_rows(rows: &[Row], params: &SimParams) -> Result<()> {
    for r in rows {
        let s = match &r.plan {
            Plan::Single { scenario, .. } => (**scenario).clone(),
            Plan::Fmvss { .. } => {
                Scenario::builtin("sine-dwell").context("the built-in sine-dwell is missing")?
            }
            Plan::Iso3888_2 { .. } => {
                Scenario::builtin("iso3888-2").context("the built-in iso3888-2 is missing")?
            }
        };
        evsc_sim::params::check_run(&s, params).with_context(|| format!("test {}", r.id))?;
    }
    Ok(())
}

/// The campaign's runs, figures, scorecard and page, written into `dir` (which exists). Returns the
/// scorecard and the files written at the top of `dir`.
#[allow(clippy::too_many_arguments)]
fn run_in(
    campaign: &Campaign,
    params: &SimParams,
    rows: &[Row],
    dir: &Path,
    opts: &Options,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
    started: std::time::Instant,
    make: &MakeController,
) -> Result<(Scorecard, Vec<PathBuf>)> {
    let needs_a = rows.iter().any(|r| matches!(r.plan, Plan::Fmvss { .. }));
    let a_deg: Result<f64, String> =
        if needs_a { fmvss_a(params).map_err(|e| format!("{e:#}")) } else { Err("not needed".into()) };
    let total: usize = rows.iter().map(|r| planned_runs(r, a_deg.as_ref().ok().copied())).sum::<usize>()
        * campaign.controllers.len();
    let ctx = Ctx {
        params,
        make,
        dir,
        runs: opts.runs,
        cancel,
        done: AtomicUsize::new(0),
        total: AtomicUsize::new(total),
        progress,
    };
    let jobs: Vec<(usize, usize)> =
        (0..rows.len()).flat_map(|r| (0..campaign.controllers.len()).map(move |c| (r, c))).collect();
    let a_ok = a_deg.as_ref().ok().copied();
    let results: Vec<(Cell, Kept)> = jobs
        .par_iter()
        .map(|&(r, c)| {
            let started = AtomicUsize::new(0);
            let res = cell_for(&ctx, &rows[r], &campaign.controllers[c], &a_deg, &started);
            // What the cell planned but did not start (a shorter search, an error, a cancel)
            // leaves the total, so that the bar ends at its end.
            let skipped = planned_runs(&rows[r], a_ok).saturating_sub(started.load(Ordering::Relaxed));
            let total = ctx.total.fetch_sub(skipped, Ordering::Relaxed).saturating_sub(skipped);
            (ctx.progress)(ctx.done.load(Ordering::Relaxed), total);
            res
        })
        .collect();

    let mut grid: Vec<Vec<(Cell, Kept)>> = (0..rows.len()).map(|_| Vec::new()).collect();
    for ((r, _), res) in jobs.iter().zip(results) {
        grid[*r].push(res);
    }
    // The linear-range step steers are judged against the uncontrolled car, μ-split braking
    // against `esc`. A reference that is not among the campaign's controllers runs for the
    // judgement alone (its cell not shown): a verdict must not depend on which others ran.
    let position = |name: &str| campaign.controllers.iter().position(|c| c == name);
    for (row, cells) in rows.iter().zip(grid.iter_mut()) {
        let (name, judge): (&str, Judge) = match &row.plan {
            Plan::Single { kind: Single::StepSteer { do_no_harm: true }, .. } => ("off", battery::do_no_harm),
            Plan::Single { kind: Single::MuSplitBraking, .. } => ("esc", battery::against_esc),
            _ => continue,
        };
        match position(name) {
            Some(o) => judge_against(cells, o, judge),
            None if cancel.load(Ordering::Relaxed) => {}
            None => {
                ctx.total.fetch_add(planned_runs(row, a_ok), Ordering::Relaxed);
                cells.push(cell_for(&ctx, row, name, &a_deg, &AtomicUsize::new(0)));
                let o = cells.len() - 1;
                judge_against(cells, o, judge);
                cells.pop();
            }
        }
    }
    let partial = cancel.load(Ordering::Relaxed);
    let tests: Vec<TestRow> = rows
        .iter()
        .zip(&grid)
        .map(|(r, cells)| TestRow {
            id: r.id.clone(),
            test: r.test.to_string(),
            title: r.title.clone(),
            conditions: r.conditions.clone(),
            mu: r.mu,
            key_figure: r.key_figure.clone(),
            cells: cells.iter().map(|c| c.0.clone()).collect(),
        })
        .collect();
    let mut scorecard = Scorecard {
        campaign: campaign.name.clone(),
        partial,
        controllers: campaign.controllers.clone(),
        tests,
        totals: vec![],
        wall_time_s: 0.0,
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    scorecard.tally();
    // The per-test figures, then the scorecard and the page (the scorecard last but one, so a
    // folder with a scorecard always has its runs).
    let sections = figures::sections(rows, &grid, dir, a_deg.as_ref().ok().copied())?;
    scorecard.wall_time_s = started.elapsed().as_secs_f64();
    let mut files = vec![evsc_report::run::write_json(&scorecard, &dir.join("scorecard.json"))?];
    files.extend(evsc_report::scorecard::save(&scorecard, &dir.join("scorecard"))?);
    files.push(evsc_report::html::write(&dir.join("report.html"), &scorecard, &sections)?);
    Ok((scorecard, files))
}
