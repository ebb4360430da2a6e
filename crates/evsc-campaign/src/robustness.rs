//! The robustness campaign: Monte Carlo over plant-only dispersions (docs/robustness.md).
//!
//! Each run draws a plant — mass, yaw inertia, CG height and position, the tires' peak friction
//! and slip stiffness — a road friction and, on the car's sensors, the sensors' offsets within
//! their specification; the controllers keep their nominal calibration (the plant changes, the
//! model does not). Every controller meets the same draws (common random numbers, so that two
//! controllers are compared on the same cars). Per test and controller: the failure probability
//! with its Wilson 95 % interval, and the same binned by road friction. The runs are
//! [`RunSpec`]s, so `evsc batch` and the Python package's `evsc.dist` run them too, with the same
//! results for the same seed.

use crate::batch::{Record, RunSpec};
use evsc_core::params::{Field, ParamError, MU_RANGE};
use evsc_sim::indices::Summary;
use evsc_sim::params::SimParams;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Most runs a campaign may plan (each keeps a summary of a few kB).
pub const MAX_RUNS: usize = 1_000_000;
/// z of the two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The dispersions of a campaign file (`evsc robustness --dispersions FILE`); every key has a
/// default ([`Dispersions::default`]): `evsc robustness --show` prints them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dispersions {
    /// Runs per test and controller.
    pub runs: usize,
    /// Seed of the draws.
    pub seed: u64,
    pub plant: Spread,
    /// With the car's sensors on: offsets drawn uniformly within ± their specified values
    /// (`[sensors]`), and a noise seed per run.
    pub sensor_offsets: bool,
    /// Road friction bins of the per-μ figures.
    pub mu_bins: usize,
    #[serde(rename = "test")]
    pub tests: Vec<RobustTest>,
}

/// Half-widths of the uniform draws, relative to the nominal value (CG position: share of the
/// wheelbase the CG moves by).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Spread {
    pub mass: f64,
    pub yaw_inertia: f64,
    pub cg_height: f64,
    pub cg_position: f64,
    pub tire_peak: f64,
    pub tire_stiffness: f64,
}

impl Default for Spread {
    fn default() -> Self {
        Spread {
            mass: 0.15,
            yaw_inertia: 0.20,
            cg_height: 0.15,
            cg_position: 0.05,
            tire_peak: 0.15,
            tire_stiffness: 0.15,
        }
    }
}

/// One test: a built-in scenario or a scenario file, an entry speed (the scenario's when left
/// out) and the range the road friction is drawn from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustTest {
    /// Its name in the results; the scenario's when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    pub scenario: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// [lowest, highest] road friction, drawn uniformly per run.
    pub mu: [f64; 2],
    /// Most cones a run may hit (left out: cones are not judged, as in the paper's lane change,
    /// whose path-following driver touches some at any friction).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cones: Option<usize>,
    /// Keys of the scenario replaced (dotted, as in its file: `speed.ax = -1.2`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub set: BTreeMap<String, toml::Value>,
}

impl RobustTest {
    pub fn name(&self) -> String {
        self.id.clone().unwrap_or_else(|| match self.speed {
            Some(v) => format!("{}-{v}kmh", self.scenario),
            None => self.scenario.clone(),
        })
    }
}

impl Default for Dispersions {
    /// 385 runs a cell: the Wilson interval at p = 0.5 is then at most ±5 %. The limit tests: the
    /// sine with dwell at 6.5 A over road friction 0.3–1.0, the obstacle avoidance at 50 km/h
    /// over 0.5–1.0 (no cone), the paper's lane change over 0.3–0.9 (spin and finish only), and
    /// braking in a turn on μ 0.3–0.35.
    fn default() -> Self {
        let test = |scenario: &str, speed: Option<f64>, mu: [f64; 2], cones: Option<usize>| RobustTest {
            id: None,
            scenario: scenario.into(),
            speed,
            mu,
            cones,
            set: BTreeMap::new(),
        };
        // ISO 7975 on a low-μ road as the battery runs it: a 100 m circle at 1.7 m/s², braking
        // at 1.2 m/s².
        let mut braking = test("braking-in-turn", Some(46.93), [0.3, 0.35], None);
        braking.id = Some("braking-in-turn-low-mu".into());
        braking.set.insert("speed.ax".into(), toml::Value::Float(-1.2));
        Dispersions {
            runs: 385,
            seed: 1,
            plant: Spread::default(),
            sensor_offsets: true,
            mu_bins: 7,
            tests: vec![
                test("sine-dwell", None, [0.3, 1.0], None),
                test("iso3888-2", Some(50.0), [0.5, 1.0], Some(0)),
                test("dlc-decel", None, [0.3, 0.9], None),
                braking,
            ],
        }
    }
}

impl evsc_config::Validate for Dispersions {
    fn validate(&self) -> Result<(), ParamError> {
        let s = &self.plant;
        let runs = self.runs as f64;
        Field::new("runs", runs, 1.0, MAX_RUNS as f64, "").check()?;
        Field::new("mu_bins", self.mu_bins as f64, 1.0, 50.0, "").check()?;
        for (k, v, hi) in [
            ("plant.mass", s.mass, 0.5),
            ("plant.yaw_inertia", s.yaw_inertia, 0.5),
            ("plant.cg_height", s.cg_height, 0.5),
            ("plant.cg_position", s.cg_position, 0.2),
            ("plant.tire_peak", s.tire_peak, 0.5),
            ("plant.tire_stiffness", s.tire_stiffness, 0.5),
        ] {
            Field::new(k, v, 0.0, hi, "-").check()?;
        }
        for (i, t) in self.tests.iter().enumerate() {
            let (lo, hi) = MU_RANGE;
            Field::new(leak(format!("test[{i}].mu[0]")), t.mu[0], lo, hi, "-").check()?;
            Field::new(leak(format!("test[{i}].mu[1]")), t.mu[1], t.mu[0], hi, "-").check()?;
            if let Some(v) = t.speed {
                Field::new(leak(format!("test[{i}].speed")), v, 1.0, 250.0, "km/h").check()?;
            }
        }
        Ok(())
    }
}

/// A key named at run time, for [`Field`]'s `&'static str` (a handful per refused file).
fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// Why a dispersion file is refused.
#[derive(Debug, thiserror::Error)]
pub enum DispersionError {
    #[error(transparent)]
    Config(#[from] evsc_config::ConfigError),
    #[error("{0}: no [[test]]: nothing to run")]
    NoTest(String),
    #[error("{origin}: test[{index}].scenario = {name:?} is neither a built-in scenario nor a file")]
    Scenario { origin: String, index: usize, name: String },
    #[error("{origin}: test[{index}] is named {name:?} like an earlier one: give it an `id`")]
    Duplicate { origin: String, index: usize, name: String },
    #[error("{origin}: {runs} runs a cell × {cells} cells = {total} runs is more than the {MAX_RUNS} a campaign may plan")]
    TooMany { origin: String, runs: usize, cells: usize, total: usize },
}

impl Dispersions {
    /// Parses and checks a dispersion file's text (`origin` names it in messages); `controllers`
    /// is how many controllers will run each draw.
    pub fn parse(text: &str, origin: &str, controllers: usize) -> Result<Dispersions, DispersionError> {
        let d: Dispersions = evsc_config::from_toml_str(text, origin)?;
        d.check(origin, controllers)?;
        Ok(d)
    }

    /// The checks across keys, before any run starts.
    pub fn check(&self, origin: &str, controllers: usize) -> Result<(), DispersionError> {
        if self.tests.is_empty() {
            return Err(DispersionError::NoTest(origin.into()));
        }
        let mut names = std::collections::BTreeSet::new();
        for (index, t) in self.tests.iter().enumerate() {
            if !names.insert(t.name()) {
                return Err(DispersionError::Duplicate { origin: origin.into(), index, name: t.name() });
            }
            let known = evsc_sim::scenario::Scenario::builtin(&t.scenario).is_some()
                || std::path::Path::new(&t.scenario).is_file();
            if !known {
                return Err(DispersionError::Scenario {
                    origin: origin.into(),
                    index,
                    name: t.scenario.clone(),
                });
            }
        }
        let cells = self.tests.len() * controllers.max(1);
        let total = self.runs.saturating_mul(cells);
        if total > MAX_RUNS {
            return Err(DispersionError::TooMany { origin: origin.into(), runs: self.runs, cells, total });
        }
        Ok(())
    }

    /// The built-in dispersions as a file, with comments (a starting point for one's own).
    pub fn show() -> String {
        let mut s = String::from(
            "# evsc robustness: plant-only dispersions (docs/robustness.md). Half-widths of uniform\n\
             # draws, relative to the nominal value (cg_position: share of the wheelbase).\n",
        );
        s.push_str(&evsc_config::to_toml(&Dispersions::default()));
        s
    }
}

/// SplitMix64 of `x`: a draw that depends on (seed, test, run) only, the same on every machine
/// and for every controller.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Uniform draws in [−1, 1) for one run.
struct Draws(u64);

impl Draws {
    fn bits(&mut self) -> u64 {
        self.0 = mix(self.0);
        self.0
    }

    fn next(&mut self) -> f64 {
        (self.bits() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// One draw of the plant, the road and the sensors: the parameter keys it sets (dotted, over the
/// nominal set), the road friction and the sensors' seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    pub overrides: BTreeMap<String, serde_json::Value>,
    pub mu: f64,
    pub seed: u64,
}

/// Run `run` of test `test`'s draw over the nominal `params`.
pub fn draw(d: &Dispersions, params: &SimParams, test: usize, run: usize) -> Draw {
    let mut r = Draws(mix(d.seed ^ mix((test as u64) << 32 | run as u64)));
    let car = params.car();
    let (v, s) = (&car.vehicle, &d.plant);
    let mut o = BTreeMap::new();
    let mut set = |k: &str, x: f64| {
        o.insert(k.to_string(), serde_json::json!(x));
    };
    set("plant.vehicle.mass", v.mass * (1.0 + s.mass * r.next()));
    set("plant.vehicle.yaw_inertia", v.yaw_inertia * (1.0 + s.yaw_inertia * r.next()));
    set("plant.vehicle.cg_height", v.cg_height * (1.0 + s.cg_height * r.next()));
    let l = v.lf + v.lr;
    let lf = v.lf + s.cg_position * l * r.next();
    set("plant.vehicle.lf", lf);
    set("plant.vehicle.lr", l - lf);
    let (peak, stiffness) = (1.0 + s.tire_peak * r.next(), 1.0 + s.tire_stiffness * r.next());
    for (axle, t) in [("front", &car.tire_front), ("rear", &car.tire_rear)] {
        set(&format!("plant.tire_{axle}.scale_mu_x"), t.scale_mu_x * peak);
        set(&format!("plant.tire_{axle}.scale_mu_y"), t.scale_mu_y * peak);
        set(&format!("plant.tire_{axle}.scale_stiffness_x"), t.scale_stiffness_x * stiffness);
        set(&format!("plant.tire_{axle}.scale_stiffness_y"), t.scale_stiffness_y * stiffness);
    }
    let t = &d.tests[test];
    let mu = t.mu[0] + (t.mu[1] - t.mu[0]) * 0.5 * (r.next() + 1.0);
    let seed = r.bits() >> 1;
    if params.sensors.enabled && d.sensor_offsets {
        let n = &params.sensors;
        set("sensors.gyro_bias", n.gyro_bias * r.next());
        set("sensors.accel_bias_x", n.accel_bias_x * r.next());
        set("sensors.accel_bias_y", n.accel_bias_y * r.next());
        // The steering sensor's offset within its specification around what the estimator was
        // told (`estimation.steering_offset`, at the road wheels): the residual stays within ±spec.
        let told = if params.estimation.enabled {
            params.estimation.steering_offset * params.vehicle.steering_ratio
        } else {
            0.0
        };
        set("sensors.steering_offset", told + n.steering_offset * r.next());
    }
    Draw { overrides: o, mu, seed }
}

/// The scenario each test runs, a name or a file: the built-in sine with dwell, given in multiples
/// of A, gets the nominal car's A (FMVSS 126: A is the vehicle's, measured on the dry road; the
/// dispersed plants are driven with the same handwheel amplitude), written into `dir`.
pub fn prepare_scenarios(
    d: &Dispersions,
    params: &SimParams,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<String>> {
    let mut out = Vec::new();
    for s in render_scenarios(d, params)? {
        match s {
            Scenario::Builtin(name) => out.push(name),
            Scenario::File { name, text } => {
                std::fs::create_dir_all(dir)?;
                let path = dir.join(name);
                evsc_report::atomic::write(&path, text.as_bytes())?;
                out.push(path.display().to_string());
            }
        }
    }
    Ok(out)
}

/// What a test runs: a built-in scenario by name, or a scenario file's name and text.
#[derive(Clone, Debug, PartialEq)]
pub enum Scenario {
    Builtin(String),
    File { name: String, text: String },
}

/// The scenarios of [`prepare_scenarios`], not written: a resumed campaign checks that its folder
/// holds these very files (the code or the nominal car may have changed since it started).
pub fn render_scenarios(d: &Dispersions, params: &SimParams) -> anyhow::Result<Vec<Scenario>> {
    let mut a_deg = None;
    let mut out = Vec::new();
    for t in &d.tests {
        let sine = t.scenario == "sine-dwell";
        if !sine && t.set.is_empty() {
            out.push(Scenario::Builtin(t.scenario.clone()));
            continue;
        }
        let mut edits: Vec<(&str, Option<toml::Value>)> =
            t.set.iter().map(|(k, v)| (k.as_str(), Some(v.clone()))).collect();
        if sine && !t.set.contains_key("steering.a_deg") {
            let a = match a_deg {
                Some(a) => a,
                None => *a_deg.insert(crate::fmvss_a(params)?),
            };
            edits.push(("steering.a_deg", Some(a.into())));
        }
        let s = match evsc_sim::scenario::Scenario::builtin(&t.scenario) {
            Some(_) => crate::battery::builtin_with(&t.scenario, &edits)?,
            None => anyhow::bail!("test {}: `set` and the nominal A need a built-in scenario", t.name()),
        };
        out.push(Scenario::File { name: format!("{}.toml", crate::slug(&t.name())), text: s.to_toml() });
    }
    Ok(out)
}

/// Every run of the campaign, test by test, draw by draw, controller by controller; `params` is
/// the nominal set and `params_name` how the runs name it (a built-in set or a file; `None`: the
/// defaults); `scenarios` what each test runs ([`prepare_scenarios`]).
pub fn specs(
    d: &Dispersions,
    params: &SimParams,
    params_name: Option<&str>,
    scenarios: &[String],
    controllers: &[String],
) -> Vec<RunSpec> {
    let mut out = Vec::with_capacity(d.tests.len() * d.runs * controllers.len());
    for (ti, t) in d.tests.iter().enumerate() {
        for run in 0..d.runs {
            let dr = draw(d, params, ti, run);
            for c in controllers {
                out.push(RunSpec {
                    id: Some(format!("{}/{run}/{c}", t.name())),
                    scenario: scenarios.get(ti).cloned().unwrap_or_else(|| t.scenario.clone()),
                    controller: c.clone(),
                    mu: Some(dr.mu),
                    speed: t.speed,
                    params: params_name.map(str::to_string),
                    overrides: dr.overrides.clone(),
                    seed: Some(dr.seed),
                });
            }
        }
    }
    out
}

/// What a campaign was started with, kept in its folder (`campaign.json`) so that an
/// interrupted campaign resumes with the same runs: the dispersions as run (runs and seed
/// included), the controllers, how the runs name the parameters and the parameters themselves
/// (a changed file is refused on resuming).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Invocation {
    pub dispersions: Dispersions,
    pub controllers: Vec<String>,
    /// The runs' `params`: a built-in set or a file (`None`: the defaults).
    pub params_name: Option<String>,
    /// The `estimation.enabled` and `sensors.enabled` switches given over `params_name`.
    pub switches: BTreeMap<String, bool>,
    /// The nominal parameters the draws were made from.
    pub params: SimParams,
}

/// Why a partial campaign's records cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("{origin}: run `{id}` is not one of this campaign's runs")]
    Unknown { origin: String, id: String },
    #[error("{origin}: run `{id}` was run with other settings than this campaign plans (was {was}, plans {plans})")]
    Changed { origin: String, id: String, was: String, plans: String },
    #[error("{origin}: run `{id}` appears twice")]
    Twice { origin: String, id: String },
}

/// The records already done of the planned `specs`, in the specs' order, and the specs still to
/// run. A record is matched by its id and must have been run from the same specification, the
/// scenario compared by its file name (the folder may have moved); cancelled runs are run again.
pub fn resume(
    specs: &[RunSpec],
    records: Vec<Record>,
    origin: &str,
) -> Result<(Vec<Record>, Vec<RunSpec>), ResumeError> {
    let file = |s: &str| std::path::Path::new(s).file_name().map(|f| f.to_string_lossy().into_owned());
    let comparable = |s: &RunSpec| RunSpec { scenario: file(&s.scenario).unwrap_or_default(), ..s.clone() };
    let planned: BTreeMap<&str, &RunSpec> =
        specs.iter().map(|s| (s.id.as_deref().unwrap_or(""), s)).collect();
    let mut done: BTreeMap<String, Record> = BTreeMap::new();
    for r in records.into_iter().filter(|r| r.error.as_deref() != Some("cancelled")) {
        let Some(plan) = planned.get(r.id.as_str()) else {
            return Err(ResumeError::Unknown { origin: origin.into(), id: r.id });
        };
        if comparable(plan) != comparable(&r.spec) {
            let json = |s: &RunSpec| serde_json::to_string(&comparable(s)).unwrap_or_default();
            return Err(ResumeError::Changed {
                origin: origin.into(),
                id: r.id.clone(),
                was: json(&r.spec),
                plans: json(plan),
            });
        }
        let id = r.id.clone();
        if done.insert(id.clone(), Record { spec: (*plan).clone(), ..r }).is_some() {
            return Err(ResumeError::Twice { origin: origin.into(), id });
        }
    }
    let mut kept = Vec::with_capacity(done.len());
    let mut todo = Vec::new();
    for s in specs {
        match done.remove(s.id.as_deref().unwrap_or("")) {
            Some(r) => kept.push(r),
            None => todo.push(s.clone()),
        }
    }
    Ok((kept, todo))
}

/// Whether a run failed its test: it spun, did not finish, hit more than the test's cones, or (a
/// sine with dwell) missed FMVSS 126's yaw-rate ratios — and on a dry road (μ ≥ 0.8) its lateral
/// displacement.
pub fn failed(s: &Summary, cones: Option<usize>) -> bool {
    let sine = s.maneuver.get("kind").and_then(|k| k.as_str()) == Some("sine-dwell");
    let flag = |k: &str| s.maneuver.get(k).and_then(|v| v.as_bool()).unwrap_or(false);
    let fmvss =
        sine && !(flag("pass_yaw_1s") && flag("pass_yaw_1_75s") && (s.mu < 0.8 || flag("pass_lateral")));
    let coned = cones.is_some_and(|max| s.cone_hits > max);
    s.spun || !s.completed || coned || fmvss
}

/// A failure probability from `k` failures in `n` runs, with its Wilson 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Probability {
    pub runs: usize,
    pub failures: usize,
    pub p: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Probability {
    pub fn wilson(failures: usize, runs: usize) -> Probability {
        if runs == 0 {
            return Probability { runs, failures, p: f64::NAN, lo: 0.0, hi: 1.0 };
        }
        let n = runs as f64;
        let p = failures as f64 / n;
        let z2 = Z95 * Z95;
        let d = 1.0 + z2 / n;
        let centre = (p + z2 / (2.0 * n)) / d;
        let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / d;
        // The ends are exact when no run (or every run) failed.
        let lo = if failures == 0 { 0.0 } else { (centre - half).max(0.0) };
        let hi = if failures == runs { 1.0 } else { (centre + half).min(1.0) };
        Probability { runs, failures, p, lo, hi }
    }

    /// The two intervals do not overlap and this one is lower.
    pub fn clearly_below(&self, other: &Probability) -> bool {
        self.hi < other.lo
    }
}

/// One test and controller's figures.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub test: String,
    pub controller: String,
    pub failure: Probability,
    /// Runs that could not be set up or are missing from the records (not counted in `failure`;
    /// a run that ended in a fault is a failure).
    pub errors: usize,
    /// Per road-friction bin: its range and the failure probability in it.
    pub by_mu: Vec<([f64; 2], Probability)>,
}

/// The campaign's figures, cell by cell in test then controller order.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub dispersions: Dispersions,
    pub controllers: Vec<String>,
    pub cells: Vec<Cell>,
    /// Every two controllers on the same draws, test by test ([`Paired`]).
    pub pairs: Vec<Paired>,
}

/// The figures of the records of [`specs`] (in any order; matched by their ids).
pub fn report(d: &Dispersions, controllers: &[String], records: &[Record]) -> Report {
    let by_id: BTreeMap<&str, &Record> = records.iter().map(|r| (r.id.as_str(), r)).collect();
    let mut cells = Vec::new();
    for t in &d.tests {
        let bins = d.mu_bins.max(1);
        let width = (t.mu[1] - t.mu[0]) / bins as f64;
        for c in controllers {
            let (mut k, mut n, mut errors) = (0, 0, 0);
            let mut bin = vec![(0usize, 0usize); bins];
            for run in 0..d.runs {
                let Some(r) = by_id.get(format!("{}/{run}/{c}", t.name()).as_str()) else {
                    errors += 1;
                    continue;
                };
                match outcome(r, t.cones) {
                    Some(f) => {
                        n += 1;
                        k += f as usize;
                        let mu = r.spec.mu.unwrap_or(t.mu[0]);
                        let b =
                            if width > 0.0 { (((mu - t.mu[0]) / width) as usize).min(bins - 1) } else { 0 };
                        bin[b].0 += f as usize;
                        bin[b].1 += 1;
                    }
                    None => errors += 1,
                }
            }
            let by_mu = bin
                .iter()
                .enumerate()
                .map(|(i, &(f, m))| {
                    let lo = t.mu[0] + i as f64 * width;
                    ([lo, lo + width], Probability::wilson(f, m))
                })
                .collect();
            cells.push(Cell {
                test: t.name(),
                controller: c.clone(),
                failure: Probability::wilson(k, n),
                errors,
                by_mu,
            });
        }
    }
    let mut pairs = Vec::new();
    for t in &d.tests {
        for (i, a) in controllers.iter().enumerate() {
            for b in &controllers[i + 1..] {
                let (mut fail_a, mut fail_b) = (Vec::new(), Vec::new());
                for run in 0..d.runs {
                    let get = |c: &str| by_id.get(format!("{}/{run}/{c}", t.name()).as_str()).copied();
                    let (Some(ra), Some(rb)) = (get(a), get(b)) else { continue };
                    if let (Some(x), Some(y)) = (outcome(ra, t.cones), outcome(rb, t.cones)) {
                        fail_a.push(x);
                        fail_b.push(y);
                    }
                }
                pairs.push(Paired::of(t.name(), a, b, &fail_a, &fail_b));
            }
        }
    }
    Report { dispersions: d.clone(), controllers: controllers.to_vec(), cells, pairs }
}

/// A record's verdict: failed or not; `None` for a run that could not be set up (an error, not a
/// failure). A run that ran and ended in a fault (the simulation became non-finite, a panic)
/// failed.
fn outcome(r: &Record, cones: Option<usize>) -> Option<bool> {
    match (&r.summary, &r.error) {
        (Some(s), Some(_)) if s.duration_s > 0.0 => Some(true),
        (Some(s), None) => Some(failed(s, cones)),
        _ => None,
    }
}

/// Two controllers on the same draws of one test: the runs both have a verdict for, how many
/// failed with both, with only the one or only the other, the difference of their failure
/// probabilities `p_a − p_b` with its 95 % interval (Newcombe's square-and-add interval for paired
/// proportions, 1998: it uses that the two ran on the same cars and roads, so it is much narrower
/// than two separate intervals when they fail on the same draws), and the exact McNemar test's
/// two-sided p-value (the discordant runs against an even split).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Paired {
    pub test: String,
    pub a: String,
    pub b: String,
    pub runs: usize,
    pub both: usize,
    pub only_a: usize,
    pub only_b: usize,
    pub diff: f64,
    pub lo: f64,
    pub hi: f64,
    pub mcnemar_p: f64,
}

impl Paired {
    pub fn of(test: String, a: &str, b: &str, fail_a: &[bool], fail_b: &[bool]) -> Paired {
        let runs = fail_a.len().min(fail_b.len());
        let count = |f: &dyn Fn(bool, bool) -> bool| (0..runs).filter(|&i| f(fail_a[i], fail_b[i])).count();
        let (both, only_a, only_b) = (count(&|x, y| x && y), count(&|x, y| x && !y), count(&|x, y| !x && y));
        let neither = runs - both - only_a - only_b;
        let (lo, hi, diff) = newcombe_paired(both, only_a, only_b, neither);
        Paired {
            test,
            a: a.into(),
            b: b.into(),
            runs,
            both,
            only_a,
            only_b,
            diff,
            lo,
            hi,
            mcnemar_p: mcnemar_exact(only_a, only_b),
        }
    }

    /// `a` fails less often than `b`: the interval of `p_a − p_b` lies below zero.
    pub fn a_below(&self) -> bool {
        self.hi < 0.0
    }

    /// `b` fails less often than `a`.
    pub fn b_below(&self) -> bool {
        self.lo > 0.0
    }
}

/// Newcombe's square-and-add 95 % interval for `p1 − p2` from a paired table: `both` failed with
/// both, `only1` with the first only, `only2` with the second only, `neither`. Returns (lower,
/// upper, estimate); an empty table gives (−1, 1, NaN).
pub fn newcombe_paired(both: usize, only1: usize, only2: usize, neither: usize) -> (f64, f64, f64) {
    let n = both + only1 + only2 + neither;
    if n == 0 {
        return (-1.0, 1.0, f64::NAN);
    }
    let nf = n as f64;
    let (k1, k2) = (both + only1, both + only2);
    let (p1, p2) = (k1 as f64 / nf, k2 as f64 / nf);
    let (w1, w2) = (Probability::wilson(k1, n), Probability::wilson(k2, n));
    // The correlation of the two estimates, corrected toward zero as Newcombe does.
    let margins = [k1, n - k1, k2, n - k2];
    let psi = if margins.contains(&0) {
        0.0
    } else {
        let prod: f64 = margins.iter().map(|&m| m as f64).product();
        let a = both as f64 * neither as f64 - only1 as f64 * only2 as f64;
        if a > nf / 2.0 {
            (a - nf / 2.0) / prod.sqrt()
        } else if a >= 0.0 {
            0.0
        } else {
            a / prod.sqrt()
        }
    };
    let d = p1 - p2;
    let (dl1, du1, dl2, du2) = (p1 - w1.lo, w1.hi - p1, p2 - w2.lo, w2.hi - p2);
    let lo = d - (dl1 * dl1 + du2 * du2 - 2.0 * psi * dl1 * du2).max(0.0).sqrt();
    let hi = d + (dl2 * dl2 + du1 * du1 - 2.0 * psi * dl2 * du1).max(0.0).sqrt();
    (lo.max(-1.0), hi.min(1.0), d)
}

/// The exact McNemar test's two-sided p-value: `b` and `c` discordant pairs against Binomial(b + c,
/// ½), twice the smaller tail, at most 1.
pub fn mcnemar_exact(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    // Σ_{i ≤ min(b, c)} C(n, i) / 2ⁿ, each term from the one before (in logarithms: n may be in
    // the thousands).
    let (mut ln_term, mut tail) = (-(n as f64) * core::f64::consts::LN_2, 0.0);
    for i in 0..=b.min(c) {
        if i > 0 {
            ln_term += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += ln_term.exp();
    }
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_has_its_known_values() {
        // Known values (Wilson 1927; e.g. Newcombe 1998, table I): 81 of 263 → 0.2553–0.3662.
        let w = Probability::wilson(81, 263);
        assert!((w.lo - 0.2553).abs() < 1e-4 && (w.hi - 0.3662).abs() < 1e-4, "{w:?}");
        // 0 of 10: [0, 0.2775]; 10 of 10: [0.7225, 1].
        let z = Probability::wilson(0, 10);
        assert!(z.lo == 0.0 && (z.hi - 0.2775).abs() < 1e-4, "{z:?}");
        let a = Probability::wilson(10, 10);
        assert!((a.lo - 0.7225).abs() < 1e-4 && a.hi == 1.0, "{a:?}");
        // The default run count keeps the interval within ±5 % at p = 0.5.
        let n = Dispersions::default().runs;
        let h = Probability::wilson(n / 2, n);
        assert!(h.hi - h.lo <= 0.10 + 1e-12, "{h:?}");
        // ... and not with fewer.
        let m = n - 10;
        assert!(Probability::wilson(m / 2, m).hi - Probability::wilson(m / 2, m).lo > 0.10);
    }

    #[test]
    fn resuming_keeps_the_matching_records_and_refuses_foreign_ones() {
        let d = Dispersions { runs: 2, ..Dispersions::default() };
        let p = SimParams::default();
        let names: Vec<String> = d.tests.iter().map(|t| format!("/old/place/{}.toml", t.name())).collect();
        let specs = specs(&d, &p, None, &names, &["esc".into(), "off".into()]);
        let record = |s: &RunSpec, error: Option<&str>| Record {
            id: s.key(),
            spec: RunSpec { scenario: s.scenario.replace("/old/place", "/moved"), ..s.clone() },
            summary: None,
            error: error.map(str::to_string),
        };
        let kept =
            vec![record(&specs[5], None), record(&specs[1], None), record(&specs[2], Some("cancelled"))];
        let (done, todo) = resume(&specs, kept, "r.jsonl").unwrap();
        assert_eq!(done.iter().map(|r| r.id.clone()).collect::<Vec<_>>(), [specs[1].key(), specs[5].key()]);
        assert_eq!(done[0].spec, specs[1], "named as planned, in the folder where it is now");
        assert_eq!(todo.len(), specs.len() - 2);
        assert!(todo.contains(&specs[2]), "a cancelled run runs again");
        // Another draw under the same id, an unknown id, a run twice: refused, naming the file.
        let mut other = record(&specs[0], None);
        other.spec.mu = Some(0.123);
        let e = resume(&specs, vec![other], "r.jsonl").unwrap_err().to_string();
        assert!(e.contains("r.jsonl") && e.contains("other settings"), "{e}");
        let mut stranger = record(&specs[0], None);
        stranger.id = "nothing/0/esc".into();
        assert!(matches!(resume(&specs, vec![stranger], "r"), Err(ResumeError::Unknown { .. })));
        let twice = vec![record(&specs[0], None), record(&specs[0], None)];
        assert!(matches!(resume(&specs, twice, "r"), Err(ResumeError::Twice { .. })));
    }

    #[test]
    fn the_paired_comparison_has_its_known_values_and_covers_the_truth() {
        // Exact McNemar: 12 against 2 discordant pairs, 2 (1 + 14 + 91) / 2^14.
        assert!((mcnemar_exact(12, 2) - 212.0 / 16384.0).abs() < 1e-12);
        assert!((mcnemar_exact(2, 12) - mcnemar_exact(12, 2)).abs() < 1e-15);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(5, 5), 1.0);
        assert!(mcnemar_exact(0, 40) < 1e-11);
        // The same verdicts: no difference, an interval about zero.
        let (lo, hi, d) = newcombe_paired(20, 0, 0, 365);
        assert!(d == 0.0 && lo < 0.0 && hi > 0.0 && (lo + hi).abs() < 1e-12, "{lo} {hi}");
        // Paired draws that fail together give a far narrower interval than two separate ones.
        let (lo, hi, _) = newcombe_paired(30, 12, 0, 343);
        let (wa, wb) = (Probability::wilson(42, 385), Probability::wilson(30, 385));
        assert!(lo > 0.0 && wa.lo < wb.hi, "paired apart ({lo}..{hi}), separate overlap");
        // Coverage: draws of correlated pairs with known failure probabilities.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            (z ^ (z >> 31)) as f64 / u64::MAX as f64
        };
        for (p_both, p_only1, p_only2) in [(0.05, 0.03, 0.01), (0.0, 0.02, 0.02), (0.2, 0.1, 0.05)] {
            let truth = p_only1 - p_only2;
            let trials = 2000;
            let mut covered = 0;
            for _ in 0..trials {
                let mut t = [0usize; 4];
                for _ in 0..385 {
                    let u = uniform();
                    let cell = if u < p_both {
                        0
                    } else if u < p_both + p_only1 {
                        1
                    } else if u < p_both + p_only1 + p_only2 {
                        2
                    } else {
                        3
                    };
                    t[cell] += 1;
                }
                let (lo, hi, _) = newcombe_paired(t[0], t[1], t[2], t[3]);
                covered += (lo <= truth && truth <= hi) as usize;
            }
            let coverage = covered as f64 / trials as f64;
            assert!((0.93..=0.995).contains(&coverage), "{p_both} {p_only1} {p_only2}: coverage {coverage}");
        }
    }

    #[test]
    fn draws_are_the_seeds_and_stay_within_their_spread() {
        let d = Dispersions::default();
        let p = SimParams::default();
        let car = p.car();
        for run in 0..200 {
            let a = draw(&d, &p, 0, run);
            assert_eq!(a, draw(&d, &p, 0, run), "the same draw every time");
            let m = a.overrides["plant.vehicle.mass"].as_f64().unwrap();
            assert!((m / car.vehicle.mass - 1.0).abs() <= d.plant.mass);
            let (lf, lr) = (
                a.overrides["plant.vehicle.lf"].as_f64().unwrap(),
                a.overrides["plant.vehicle.lr"].as_f64().unwrap(),
            );
            assert!((lf + lr - car.vehicle.lf - car.vehicle.lr).abs() < 1e-9, "the wheelbase stays");
            assert!((d.tests[0].mu[0]..=d.tests[0].mu[1]).contains(&a.mu));
            assert!(!a.overrides.keys().any(|k| !k.starts_with("plant.") && !k.starts_with("sensors.")));
        }
        assert_ne!(draw(&d, &p, 0, 0), draw(&d, &p, 0, 1));
        assert_ne!(draw(&d, &p, 0, 0), draw(&d, &p, 1, 0));
        // With the sensors on, their offsets are drawn within ± their specification, after the
        // plant's draws (the same plant with or without sensors), and the noise seed with them.
        let mut q = p;
        q.sensors.enabled = true;
        let b = draw(&d, &q, 0, 5);
        let a = draw(&d, &p, 0, 5);
        for (k, spec) in [
            ("sensors.gyro_bias", q.sensors.gyro_bias),
            ("sensors.steering_offset", q.sensors.steering_offset),
        ] {
            assert!(b.overrides[k].as_f64().unwrap().abs() <= spec, "{k}");
            assert!(!a.overrides.contains_key(k));
        }
        assert_eq!(a.overrides["plant.vehicle.mass"], b.overrides["plant.vehicle.mass"]);
        assert_ne!(b.seed, (b.overrides["sensors.gyro_bias"].as_f64().unwrap().to_bits()) >> 1);
        // Every controller meets the same draw.
        let c = ["adaptive".to_string(), "esc".to_string()];
        let s = specs(&Dispersions { runs: 3, ..d.clone() }, &p, None, &[], &c);
        assert_eq!(s.len(), d.tests.len() * 3 * 2);
        assert_eq!((&s[0].overrides, s[0].mu, s[0].seed), (&s[1].overrides, s[1].mu, s[1].seed));
        // The draw reaches the plant, not the controllers' model.
        let run = s[0].params().unwrap();
        let m = s[0].overrides["plant.vehicle.mass"].as_f64().unwrap();
        assert_eq!(run.car().vehicle.mass, m);
        assert_eq!(run.core(), p.core());
    }

    #[test]
    fn a_bad_dispersion_file_is_refused_naming_the_key() {
        let e = Dispersions::parse("runs = 10\n[plant]\nmass = 0.9\n", "d.toml", 3).unwrap_err().to_string();
        assert!(e.contains("d.toml") && e.contains("plant.mass") && e.contains("0.9"), "{e}");
        let e = Dispersions::parse("runs = 0\n", "d.toml", 3).unwrap_err().to_string();
        assert!(e.contains("runs"), "{e}");
        let e = Dispersions::parse("rusn = 3\n", "d.toml", 3).unwrap_err().to_string();
        assert!(e.contains("rusn"), "{e}");
        let e = Dispersions::parse("runs = 900000\n", "d.toml", 4).unwrap_err().to_string();
        assert!(e.contains("more than"), "{e}");
        let e = Dispersions::parse("[[test]]\nscenario = \"nope\"\nmu = [0.3, 0.9]\n", "d.toml", 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("test[0].scenario") && e.contains("nope"), "{e}");
        let e = Dispersions::parse("[[test]]\nscenario = \"dlc-decel\"\nmu = [0.9, 0.3]\n", "d.toml", 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("test[0].mu[1]"), "{e}");
        let twice = "[[test]]\nscenario = \"dlc-decel\"\nmu = [0.3, 0.9]\n[[test]]\nscenario = \"dlc-decel\"\nmu = [0.5, 0.9]\n";
        let e = Dispersions::parse(twice, "d.toml", 1).unwrap_err().to_string();
        assert!(e.contains("test[1]") && e.contains("id"), "{e}");
        // The shown defaults read back as themselves.
        assert_eq!(Dispersions::parse(&Dispersions::show(), "shown", 3).unwrap(), Dispersions::default());
    }
}
