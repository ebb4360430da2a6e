//! Runs given one by one, each a [`RunSpec`]: a scenario, a controller, the road friction, the
//! initial speed, a parameter set with overrides of single keys, a seed. What `evsc batch`, the
//! Python package's `simulate` and its distributed campaigns (`evsc.dist`) run; a run that cannot
//! be set up or fails becomes a [`Record`] with its error, and the others go on.

use crate::controllers;
use anyhow::Result;
use evsc_sim::indices::{summarize, Summary};
use evsc_sim::params::SimParams;
use evsc_sim::runner::{self, RunOutput};
use evsc_sim::scenario::Scenario;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};

/// One run. In JSON (`evsc batch`'s lines, the Python package's dicts):
/// `{"scenario": "dlc-decel", "controller": "adaptive", "mu": 0.6, "speed": 80,
///   "params": "realistic", "overrides": {"vehicle.mass": 1500}, "seed": 7}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// The run's name in the results; by default [`RunSpec::key`], a hash of everything else.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// A built-in scenario or a scenario TOML file.
    pub scenario: String,
    /// A controller of [`controllers::available`]; `adaptive` (controller A) when left out.
    #[serde(default = "default_controller")]
    pub controller: String,
    /// Road friction for the whole road, replacing the scenario's [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// Initial speed, replacing the scenario's [km/h].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// A parameter file or a built-in set (`paper`, `realistic`); the defaults when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<String>,
    /// Single keys of the parameter set, dotted (`vehicle.mass`), over `params`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub overrides: BTreeMap<String, serde_json::Value>,
    /// The sensor models' seed (`sensors.seed`), over `params` and `overrides`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// The file a scenario or parameter-set name refers to, if it is one: a built-in scenario's name
/// is the built-in one ([`Scenario::resolve`]), while a file of a built-in parameter set's name
/// wins over the set ([`evsc_sim::params::load`]).
fn named_file(name: &str, scenario: bool) -> Option<&std::path::Path> {
    if scenario && Scenario::builtin(name).is_some() {
        return None;
    }
    Some(std::path::Path::new(name)).filter(|p| p.is_file())
}

fn default_controller() -> String {
    "adaptive".to_string()
}

/// The names of the options in error messages: `--mu`/`--speed` on the command line, `mu`/`speed`
/// in a run specification.
#[derive(Clone, Copy, Debug)]
pub struct OptionNames {
    pub mu: &'static str,
    pub speed: &'static str,
}

/// The names a run specification's fields have.
pub const SPEC_NAMES: OptionNames = OptionNames { mu: "mu", speed: "speed" };

/// Checks a road friction given as an option.
pub fn check_mu(option: &str, mu: f64) -> Result<()> {
    let (lo, hi) = evsc_core::params::MU_RANGE;
    anyhow::ensure!(
        mu.is_finite() && (lo..=hi).contains(&mu),
        "{option} {mu} is outside the allowed range [{lo}, {hi}]"
    );
    Ok(())
}

/// The scenario with a whole-road friction and an initial speed replacing its own, checked
/// against `params` ([`evsc_sim::params::check_run`]) — what `evsc simulate --mu --speed` runs.
pub fn setup(
    scenario: &str,
    mu: Option<f64>,
    speed: Option<f64>,
    params: &SimParams,
    names: OptionNames,
) -> Result<Scenario> {
    setup_scenario(Scenario::resolve(scenario)?, mu, speed, params, names)
}

/// [`setup`] for a scenario already read.
pub fn setup_scenario(
    mut s: Scenario,
    mu: Option<f64>,
    speed: Option<f64>,
    params: &SimParams,
    names: OptionNames,
) -> Result<Scenario> {
    if let Some(mu) = mu {
        check_mu(names.mu, mu)?;
        s.road = s.road.with_mu(mu);
        s.description = format!("{} [--mu {mu}: uniform road]", s.description);
    }
    if let Some(v) = speed {
        anyhow::ensure!(
            v.is_finite() && (1.0..=250.0).contains(&v),
            "{} {v} is outside the allowed range [1, 250] km/h",
            names.speed
        );
        s.speed.initial_kmh = v;
        s.description = format!("{} [--speed {v} km/h]", s.description);
    }
    evsc_sim::params::check_run(&s, params)?;
    Ok(s)
}

/// A JSON value (an override's) as TOML holds it: integers stay integers, `null` has no TOML
/// form.
pub fn toml_value(key: &str, v: &serde_json::Value) -> Result<toml::Value> {
    use serde_json::Value as J;
    Ok(match v {
        J::Null => anyhow::bail!("{key}: null is not a value (leave the key out to keep its default)"),
        J::Bool(b) => toml::Value::Boolean(*b),
        J::Number(n) => match n.as_i64() {
            Some(i) => toml::Value::Integer(i),
            None => toml::Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        },
        J::String(s) => toml::Value::String(s.clone()),
        J::Array(a) => toml::Value::Array(a.iter().map(|x| toml_value(key, x)).collect::<Result<_>>()?),
        J::Object(o) => toml::Value::Table(
            o.iter()
                .map(|(k, x)| Ok((k.clone(), toml_value(&format!("{key}.{k}"), x)?)))
                .collect::<Result<_>>()?,
        ),
    })
}

impl RunSpec {
    /// The run's name: `id` when given, else 16 hex digits hashing the rest of the specification
    /// (FNV-1a of its JSON) and the contents of the scenario and parameter files it names, so
    /// that the same run gets the same name in every session and an edited file a new one.
    pub fn key(&self) -> String {
        if let Some(id) = &self.id {
            return id.clone();
        }
        let text = serde_json::to_string(&RunSpec { id: None, ..self.clone() }).unwrap_or_default();
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        eat(text.as_bytes());
        let files =
            [named_file(&self.scenario, true), self.params.as_deref().and_then(|p| named_file(p, false))];
        for file in files.into_iter().flatten() {
            // A regular file within the size a parameter or scenario file may have, and no more
            // read than that: anything else is refused when the run loads it (its error record).
            use std::io::Read;
            let limit = evsc_config::MAX_TEXT_BYTES;
            let regular = std::fs::metadata(file).is_ok_and(|m| m.is_file() && m.len() <= limit);
            let mut bytes = Vec::new();
            if regular {
                if let Ok(f) = std::fs::File::open(file) {
                    if f.take(limit + 1).read_to_end(&mut bytes).is_ok() && bytes.len() as u64 <= limit {
                        eat(&bytes);
                    }
                }
            }
        }
        format!("{h:016x}")
    }

    /// The same run with the files it names as absolute paths (a worker on another directory, or
    /// a Ray worker in its own, finds them), its `id` set to [`RunSpec::key`].
    pub fn normalized(&self) -> RunSpec {
        let absolute = |name: &String, scenario: bool| match named_file(name, scenario)
            .and_then(|p| std::fs::canonicalize(p).ok())
        {
            Some(p) => p.display().to_string(),
            None => name.clone(),
        };
        let mut s = RunSpec {
            scenario: absolute(&self.scenario, true),
            params: self.params.as_ref().map(|p| absolute(p, false)),
            ..self.clone()
        };
        s.id = Some(s.key());
        s
    }

    /// The parameter set: `params` (file or built-in set), then `overrides`, then `seed`.
    pub fn params(&self) -> Result<SimParams> {
        let mut p = evsc_sim::params::load(self.params.as_deref().map(std::path::Path::new))?;
        if !self.overrides.is_empty() {
            let edits = self
                .overrides
                .iter()
                .map(|(k, v)| Ok((k.clone(), toml_value(k, v)?)))
                .collect::<Result<Vec<_>>>()?;
            p = evsc_config::with_edits(&p, &edits, "parameter overrides")?;
        }
        if let Some(seed) = self.seed {
            p.sensors.seed = seed;
        }
        Ok(p)
    }

    /// Sets the run up (scenario, parameters), refusing what cannot run; an unknown controller
    /// is refused by [`Prepared::run`] before anything simulates.
    pub fn prepare(&self) -> Result<Prepared> {
        let params = self.params()?;
        let scenario = setup(&self.scenario, self.mu, self.speed, &params, SPEC_NAMES)?;
        Ok(Prepared { scenario, params, controller: self.controller.clone() })
    }
}

/// A run ready to go.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub scenario: Scenario,
    pub params: SimParams,
    pub controller: String,
}

impl Prepared {
    /// Runs it; `progress` is called with the share done, every 50 control periods.
    pub fn run(&self, progress: &mut dyn FnMut(f64)) -> Result<RunOutput> {
        let mut c = controllers::make(&self.controller, &self.params)?;
        Ok(runner::run(&self.scenario, &self.params, c.as_mut(), progress))
    }
}

/// What became of one run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    /// [`RunSpec::key`].
    pub id: String,
    pub spec: RunSpec,
    /// The run's summary (`docs/indices.md`), when it ran (also when it ended in a failure).
    pub summary: Option<Summary>,
    /// Why it could not be set up or run, or the fault that stopped it early (the simulation
    /// became non-finite); a spin or an unfinished maneuver is an outcome, in the summary.
    pub error: Option<String>,
}

/// Runs one specification to its record; a panic inside is an error of that run only.
pub fn run_spec(spec: &RunSpec, cancel: &AtomicBool) -> Record {
    let id = spec.key();
    let outcome =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<(Summary, Option<String>)> {
            let run = spec.prepare()?;
            let out = run.run(&mut |_| {
                // Cancelling ends the process's runs at the next progress report.
                if cancel.load(Ordering::Relaxed) {
                    std::panic::resume_unwind(Box::new(Cancelled));
                }
            })?;
            Ok((summarize(&out), out.failure))
        }));
    let (summary, error) = match outcome {
        Ok(Ok((s, e))) => (Some(s), e),
        Ok(Err(e)) => (None, Some(format!("{e:#}"))),
        Err(p) if p.is::<Cancelled>() => (None, Some("cancelled".to_string())),
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            (None, Some(format!("internal error: {what} (please report this)")))
        }
    };
    Record { id, spec: spec.clone(), summary, error }
}

/// The payload of a cancelled run's unwinding.
struct Cancelled;

/// Runs every specification, in parallel on `threads` threads (0: one per core), in the given
/// order of results; `done` is called after each run with the number finished. A set `cancel`
/// stops the runs under way (their records say `cancelled`) and skips the rest.
/// Most threads a batch starts: more only queue the same cores and starve the machine (and its
/// signal handling).
pub const MAX_THREADS: usize = 256;

/// The threads a batch runs on for a request (0: one per core), and a warning when the request
/// was capped at [`MAX_THREADS`].
pub fn thread_count(requested: usize) -> (usize, Option<String>) {
    if requested > MAX_THREADS {
        (MAX_THREADS, Some(format!("--threads {requested}: capped at {MAX_THREADS}")))
    } else {
        (requested, None)
    }
}

pub fn run_all(
    specs: &[RunSpec],
    threads: usize,
    done: &(dyn Fn(usize) + Sync),
    cancel: &AtomicBool,
) -> Vec<Record> {
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let one = |s: &RunSpec| {
        let r = if cancel.load(Ordering::Relaxed) {
            Record { id: s.key(), spec: s.clone(), summary: None, error: Some("cancelled".into()) }
        } else {
            run_spec(s, cancel)
        };
        done(finished.fetch_add(1, Ordering::Relaxed) + 1);
        r
    };
    if threads == 1 {
        // A distributed task's batch: no thread pool to start.
        return specs.iter().map(one).collect();
    }
    let work = || specs.par_iter().map(one).collect();
    let (threads, _) = thread_count(threads);
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(work),
        Err(_) => work(),
    }
}

/// Reads run specifications: a JSON array of them, or one JSON object per line (blank lines and
/// lines starting with `#` skipped), each [`RunSpec::normalized`]. `origin` names the text in
/// messages.
pub fn parse_specs(text: &str, origin: &str) -> Result<Vec<RunSpec>> {
    let shorten = |e: serde_json::Error| evsc_config::shorten_quoted(&e.to_string());
    if text.trim_start().starts_with('[') {
        let specs: Vec<RunSpec> =
            serde_json::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {}", shorten(e)))?;
        return Ok(specs.iter().map(RunSpec::normalized).collect());
    }
    let mut specs = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let spec: RunSpec =
            serde_json::from_str(line).map_err(|e| anyhow::anyhow!("{origin}:{}: {}", n + 1, shorten(e)))?;
        specs.push(spec.normalized());
    }
    Ok(specs)
}

/// Reads records as [`run_all`]'s callers write them, one JSON object a line (a resumed
/// campaign's `results.jsonl`); `origin` names the text in messages.
pub fn read_records(text: &str, origin: &str) -> Result<Vec<Record>> {
    let shorten = |e: serde_json::Error| evsc_config::shorten_quoted(&e.to_string());
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        out.push(
            serde_json::from_str(line).map_err(|e| anyhow::anyhow!("{origin}:{}: {}", n + 1, shorten(e)))?,
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(json: &str) -> RunSpec {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn keys_name_the_run_not_its_spelling() {
        let a = spec(r#"{"scenario":"dlc-decel","mu":0.6,"overrides":{"vehicle.mass":1500,"road.mu":0.5}}"#);
        let b = spec(
            r#"{"overrides":{"road.mu":0.5,"vehicle.mass":1500},"mu":0.6,"scenario":"dlc-decel","controller":"adaptive"}"#,
        );
        assert_eq!(a.key(), b.key());
        assert_eq!(a.key().len(), 16);
        let c = spec(
            r#"{"scenario":"dlc-decel","mu":0.6,"seed":2,"overrides":{"vehicle.mass":1500,"road.mu":0.5}}"#,
        );
        assert_ne!(a.key(), c.key());
        assert_eq!(spec(r#"{"id":"mine","scenario":"x"}"#).key(), "mine");
    }

    #[test]
    fn a_named_file_is_found_from_anywhere_and_its_edits_change_the_key() {
        let dir = std::env::temp_dir().join(format!("evsc-batch-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.toml");
        std::fs::write(&file, "[vehicle]\nmass = 1500\n").unwrap();
        let s = RunSpec { params: Some(file.display().to_string()), ..spec(r#"{"scenario":"dlc-decel"}"#) };
        let (k1, n) = (s.key(), s.normalized());
        assert!(std::path::Path::new(n.params.as_ref().unwrap()).is_absolute());
        assert_eq!(n.id.as_deref(), Some(k1.as_str()));
        std::fs::write(&file, "[vehicle]\nmass = 1600\n").unwrap();
        assert_ne!(s.key(), k1, "an edited parameter file is another run");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_beyond_the_size_limit_is_not_read_into_the_key() {
        let dir = std::env::temp_dir().join(format!("evsc-batch-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("big.toml");
        // Sparse: 17 MiB of zeros on no disk.
        std::fs::File::create(&file).unwrap().set_len(evsc_config::MAX_TEXT_BYTES + (1 << 20)).unwrap();
        let s = RunSpec { params: Some(file.display().to_string()), ..spec(r#"{"scenario":"dlc-decel"}"#) };
        let big = s.key();
        std::fs::remove_file(&file).unwrap();
        // The same key as with no file there: its contents were not hashed (nor read).
        assert_eq!(s.key(), big);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn overrides_seed_and_options_reach_the_run() {
        let s = spec(
            r#"{"scenario":"dlc-decel","controller":"off","mu":0.5,"speed":60,"seed":9,
                "overrides":{"vehicle.mass":1500,"sensors.enabled":true}}"#,
        );
        let p = s.prepare().unwrap();
        assert_eq!(p.params.vehicle.mass, 1500.0);
        assert!(p.params.sensors.enabled);
        assert_eq!(p.params.sensors.seed, 9);
        assert_eq!(p.scenario.speed.initial_kmh, 60.0);
        assert_eq!(p.scenario.road.with_mu(0.5), p.scenario.road);
    }

    #[test]
    fn a_bad_run_is_a_record_with_its_error_and_the_others_go_on() {
        let specs = parse_specs(
            r#"
            # a comment
            {"scenario":"dlc-decel","controller":"pid"}
            {"scenario":"dlc-decel","controller":"off","overrides":{"vehicle.mas":1}}
            {"scenario":"dlc-decel","controller":"off","mu":7}
            {"scenario":"nowhere"}
            {"scenario":"dlc-decel","controller":"off","overrides":{"vehicle.mass":null}}
            {"scenario":"dlc-decel","controller":"off"}
            "#,
            "t",
        )
        .unwrap();
        let never = AtomicBool::new(false);
        let r = run_all(&specs, 2, &|_| {}, &never);
        let e = |i: usize| r[i].error.clone().unwrap();
        assert!(e(0).contains("unknown controller `pid`"), "{}", e(0));
        assert!(e(1).starts_with("parameter overrides: unknown field `mas`"), "{}", e(1));
        assert!(e(2).starts_with("mu 7 is outside the allowed range"), "{}", e(2));
        assert!(e(3).contains("nowhere"), "{}", e(3));
        assert!(e(4).contains("null"), "{}", e(4));
        // The uncontrolled car spins in this lane change: a summary, no error.
        assert!(r[5].error.is_none() && r[5].summary.as_ref().unwrap().spun, "{:?}", r[5].error);
        assert!(r.iter().take(5).all(|x| x.summary.is_none()));
        assert_eq!(
            r.iter().map(|x| x.id.clone()).collect::<Vec<_>>(),
            specs.iter().map(RunSpec::key).collect::<Vec<_>>()
        );
    }

    #[test]
    fn specs_are_read_strictly() {
        assert!(parse_specs(r#"{"scenario":"a","contoller":"off"}"#, "f.jsonl")
            .unwrap_err()
            .to_string()
            .starts_with("f.jsonl:1: unknown field `contoller`"));
        assert_eq!(
            parse_specs(r#"[{"scenario":"a"},{"scenario":"b","controller":"off"}]"#, "f").unwrap().len(),
            2
        );
        assert!(parse_specs(r#"{"scenario":1}"#, "f").is_err());
    }
}
