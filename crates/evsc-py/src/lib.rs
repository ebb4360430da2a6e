//! `evsc._native`: the Rust half of the Python package `evsc` (python/evsc). Everything here
//! calls the library crates the CLI calls (`evsc-campaign`'s `batch`, `controllers` and `run`,
//! `evsc-sim`, `evsc-config`), so a run gives the same numbers and a refusal the same words;
//! the GIL is released while anything simulates. The Python side (`__init__.py`, `dist.py`)
//! turns the results into dicts, NumPy arrays and DataFrames.

use evsc_campaign::batch::{self, RunSpec};
use evsc_core::control::{Measurement, Status};
use evsc_sim::params::SimParams;
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

pyo3::create_exception!(
    _native,
    EvscError,
    PyValueError,
    "What evsc refuses: an unknown key, controller or scenario, a value out of range, a file that cannot be read. The message is the CLI's."
);

/// An error of the library as the CLI prints it (without its `error: `).
fn err(e: impl Into<anyhow::Error>) -> PyErr {
    EvscError::new_err(format!("{:#}", e.into()))
}

/// A Python value as TOML holds it.
fn to_toml(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract()?;
            let value = to_toml(&format!("{key}.{k}"), &x)?;
            t.insert(k, value);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items = v.try_iter()?.map(|x| to_toml(key, &x?)).collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    // NumPy scalars and other numbers.
    if let Ok(x) = v.extract::<f64>() {
        return Ok(toml::Value::Float(x));
    }
    Err(PyTypeError::new_err(format!(
        "{key}: a {} is not a parameter value (a number, bool, string, list or dict)",
        v.get_type().name()?
    )))
}

/// A TOML value as a Python one.
fn from_toml<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::Float(x) => x.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            PyList::new(py, a.iter().map(|x| from_toml(py, x)).collect::<PyResult<Vec<_>>>()?)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, from_toml(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A parameter set (`docs/parameters.md`): the built-in defaults, a built-in set (`paper`,
/// `realistic`) or a TOML file over the defaults; keys are dotted (`vehicle.mass`).
#[pyclass(module = "evsc._native", name = "Params", eq, from_py_object)]
#[derive(Clone, PartialEq)]
struct Params {
    inner: SimParams,
}

#[pymethods]
impl Params {
    /// `Params()` the defaults, `Params("paper")` a built-in set, `Params("my.toml")` a file.
    #[new]
    #[pyo3(signature = (source = None))]
    fn new(source: Option<PathBuf>) -> PyResult<Self> {
        Ok(Params { inner: evsc_sim::params::load(source.as_deref()).map_err(err)? })
    }

    /// A parameter set from TOML text over the defaults; `origin` names it in messages.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Params { inner: evsc_config::from_toml_str(text, origin).map_err(err)? })
    }

    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        match evsc_config::get_key(&self.inner, key) {
            Some(v) if !v.is_table() => from_toml(py, &v),
            _ => Err(PyKeyError::new_err(format!("no parameter `{key}`; Params.keys() lists them"))),
        }
    }

    fn __setitem__(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let edits = vec![(key.to_string(), to_toml(key, value)?)];
        self.inner = evsc_config::with_edits(&self.inner, &edits, "parameter overrides").map_err(err)?;
        Ok(())
    }

    fn __contains__(&self, key: &str) -> bool {
        evsc_config::get_key(&self.inner, key).is_some_and(|v| !v.is_table())
    }

    /// A copy with several keys set at once (checked together): `p.replace({"vehicle.mass": 1500})`.
    fn replace(&self, overrides: &Bound<'_, PyDict>) -> PyResult<Self> {
        let mut edits = Vec::new();
        for (k, v) in overrides.iter() {
            let k: String = k.extract()?;
            let value = to_toml(&k, &v)?;
            edits.push((k, value));
        }
        Ok(Params {
            inner: evsc_config::with_edits(&self.inner, &edits, "parameter overrides").map_err(err)?,
        })
    }

    /// Every dotted key, sorted.
    fn keys(&self) -> Vec<String> {
        evsc_config::keys(&self.inner)
    }

    /// `{dotted key: value}`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for k in self.keys() {
            if let Some(v) = evsc_config::get_key(&self.inner, &k) {
                d.set_item(&k, from_toml(py, &v)?)?;
            }
        }
        Ok(d)
    }

    /// The set as TOML (what `evsc params show` prints; `--params` reads it back exactly).
    fn to_toml(&self) -> String {
        evsc_config::to_toml(&self.inner)
    }

    /// Writes the TOML to `path` (atomically: a temporary name, then renamed).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        evsc_report::atomic::write(&path, self.to_toml().as_bytes()).map_err(err)?;
        Ok(())
    }

    fn copy(&self) -> Self {
        self.clone()
    }

    fn __copy__(&self) -> Self {
        self.clone()
    }

    fn __repr__(&self) -> String {
        let d = SimParams::default();
        let changed: Vec<String> = self
            .keys()
            .into_iter()
            .filter(|k| evsc_config::get_key(&self.inner, k) != evsc_config::get_key(&d, k))
            .collect();
        format!(
            "Params({} keys, {} changed from the defaults: {})",
            self.keys().len(),
            changed.len(),
            changed.join(", ")
        )
    }
}

/// A scenario: a built-in one (`evsc scenarios`) or a TOML file.
#[pyclass(module = "evsc._native", name = "Scenario", from_py_object)]
#[derive(Clone)]
struct Scenario {
    inner: evsc_sim::scenario::Scenario,
}

#[pymethods]
impl Scenario {
    #[new]
    fn new(name_or_path: PathBuf) -> PyResult<Self> {
        let s = name_or_path.to_string_lossy().to_string();
        Ok(Scenario { inner: evsc_sim::scenario::Scenario::resolve(&s).map_err(err)? })
    }

    /// A scenario from TOML text; `origin` names it in messages.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_toml(text: &str, origin: &str) -> PyResult<Self> {
        Ok(Scenario { inner: evsc_config::from_toml_str(text, origin).map_err(err)? })
    }

    /// The names of the built-in scenarios.
    #[staticmethod]
    fn builtins() -> Vec<&'static str> {
        evsc_sim::scenario::Scenario::names()
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }

    /// Nominal duration [s].
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration
    }

    /// Initial speed [km/h].
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed.initial_kmh
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    fn save(&self, path: PathBuf) -> PyResult<()> {
        evsc_report::atomic::write(&path, self.to_toml().as_bytes()).map_err(err)?;
        Ok(())
    }

    fn __repr__(&self) -> String {
        format!("Scenario({:?}: {})", self.inner.name, self.inner.description)
    }
}

/// One run: the summary JSON, the time series' column names, its values row by row as
/// little-endian f64 bytes, and the number of rows.
#[pyfunction]
#[pyo3(signature = (scenario, controller, params = None, mu = None, speed = None))]
fn simulate(
    py: Python<'_>,
    scenario: &Scenario,
    controller: &str,
    params: Option<&Params>,
    mu: Option<f64>,
    speed: Option<f64>,
) -> PyResult<(String, Vec<String>, Py<PyBytes>, usize)> {
    let params = params.map_or_else(SimParams::default, |p| p.inner);
    let s =
        batch::setup_scenario(scenario.inner.clone(), mu, speed, &params, batch::SPEC_NAMES).map_err(err)?;
    let run = batch::Prepared { scenario: s, params, controller: controller.to_string() };
    let (summary, header, bytes, rows) = py
        .detach(|| -> anyhow::Result<_> {
            let out = run.run(&mut |_| {})?;
            let summary = serde_json::to_string(&evsc_sim::indices::summarize(&out))?;
            // The same columns as the CLI's timeseries.csv (no `est_*` without the estimator).
            let all = evsc_sim::log::Sample::header();
            let keep = evsc_sim::log::Sample::columns_in_use(&out.log);
            let header: Vec<String> = keep.iter().map(|&i| all[i].clone()).collect();
            let mut bytes = Vec::with_capacity(out.log.len() * header.len() * 8);
            let mut row = Vec::with_capacity(all.len());
            for s in &out.log {
                s.values(&mut row);
                for &i in &keep {
                    bytes.extend_from_slice(&row[i].to_le_bytes());
                }
            }
            Ok((summary, header, bytes, out.log.len()))
        })
        .map_err(err)?;
    Ok((summary, header, PyBytes::new(py, &bytes).unbind(), rows))
}

/// The standard ESC test battery (`evsc campaign`): the scorecard JSON and the campaign folder.
#[pyfunction]
#[pyo3(signature = (campaign, controllers = None, params = None, out = PathBuf::from("out"), runs = "key"))]
fn campaign(
    py: Python<'_>,
    campaign: &str,
    controllers: Option<Vec<String>>,
    params: Option<&Params>,
    out: PathBuf,
    runs: &str,
) -> PyResult<(String, String)> {
    let params = params.map_or_else(SimParams::default, |p| p.inner);
    let mut c = evsc_campaign::spec::Campaign::resolve(campaign).map_err(err)?;
    if let Some(list) = controllers {
        c = c.with_controllers(list, "controllers").map_err(err)?;
    }
    let runs = match runs {
        "key" => evsc_campaign::Runs::Key,
        "all" => evsc_campaign::Runs::All,
        other => return Err(EvscError::new_err(format!("runs = {other:?}: `key` or `all`"))),
    };
    let opts = evsc_campaign::Options { out, runs };
    let cancel = AtomicBool::new(false);
    let outcome = py.detach(|| evsc_campaign::run(&c, &params, &opts, &|_, _| {}, &cancel)).map_err(err)?;
    let json = serde_json::to_string(&outcome.scorecard).map_err(err)?;
    Ok((json, outcome.dir.display().to_string()))
}

/// Runs the specifications (a JSON array) on `threads` threads (0: one per core): a JSON array
/// of records `{"id", "spec", "summary", "error"}` in the same order, and whether an interrupt
/// (Ctrl-C) stopped it — then the runs under way and those not begun are records with the error
/// `cancelled`, the finished ones are complete.
#[pyfunction]
#[pyo3(signature = (specs, threads = 0))]
fn run_batch(py: Python<'_>, specs: &str, threads: usize) -> PyResult<(String, bool)> {
    let specs = batch::parse_specs(specs, "run specifications").map_err(err)?;
    let cancel = AtomicBool::new(false);
    let records = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| batch::run_all(&specs, threads, &|_| {}, &cancel));
            while !worker.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(50));
                // Python runs its signal handlers on this thread only when asked.
                if Python::attach(|py| py.check_signals()).is_err() {
                    cancel.store(true, Ordering::SeqCst);
                }
            }
            worker.join().map_err(|_| EvscError::new_err("internal error: a batch's thread panicked"))
        })
    })?;
    Ok((serde_json::to_string(&records).map_err(err)?, cancel.load(Ordering::SeqCst)))
}

/// The specification (JSON) read strictly and given back normalized, with its `id`
/// ([`RunSpec::key`]).
#[pyfunction]
fn normalize_spec(spec: &str) -> PyResult<String> {
    let s: RunSpec = serde_json::from_str(spec).map_err(|e| {
        EvscError::new_err(format!("run specification: {}", evsc_config::shorten_quoted(&e.to_string())))
    })?;
    serde_json::to_string(&s.normalized()).map_err(err)
}

/// The controllers this build offers.
#[pyfunction]
fn controllers() -> Vec<&'static str> {
    evsc_campaign::controllers::available()
}

/// The measurement's fields, in order; `omega` holds four wheel speeds (fl, fr, rl, rr).
const FIELDS: [&str; 10] =
    ["t", "vx", "vy", "yaw_rate", "ax", "ay", "delta_f", "omega", "torque_driver", "mu"];

/// A stability controller by name (`controllers()`), stepped from Python once per control
/// period (`upper.ts`, 10 ms by default) with a measurement.
#[pyclass(module = "evsc._native", name = "Controller")]
struct Controller {
    inner: Mutex<Box<dyn evsc_core::control::Controller + Send>>,
    name: String,
    period: f64,
}

fn status_name(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::Fallback => "fallback",
        Status::InvalidInput => "invalid_input",
        Status::Inactive => "inactive",
        Status::SensorFault => "sensor_fault",
        Status::Substituted => "substituted",
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (name = "adaptive", params = None))]
    fn new(name: &str, params: Option<&Params>) -> PyResult<Self> {
        let p = params.map_or_else(SimParams::default, |p| p.inner);
        let c = evsc_campaign::controllers::make(name, &p).map_err(err)?;
        Ok(Controller { inner: Mutex::new(c), name: name.to_string(), period: p.upper.ts })
    }

    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// The period it expects to be called at (`upper.ts`) [s].
    #[getter]
    fn period(&self) -> f64 {
        self.period
    }

    /// The measurement's field names.
    #[staticmethod]
    fn fields() -> Vec<&'static str> {
        FIELDS.to_vec()
    }

    /// Forgets every internal state (warm starts, filters, the estimator).
    fn reset(&self) {
        self.lock().reset();
    }

    /// One control step. `measurement` maps every field of `fields()` to its value (SI units:
    /// t s, vx vy m/s, yaw_rate rad/s, ax ay m/s², delta_f rad road-wheel angle, omega four
    /// wheel speeds rad/s, torque_driver N·m per wheel, mu the road friction it is told).
    /// Returns the four additional torques [N·m] (fl, fr, rl, rr) and the diagnostics.
    fn step<'py>(
        &self,
        py: Python<'py>,
        measurement: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        let m = measurement_from(measurement)?;
        let out = py.detach(|| self.lock().step(&m));
        let torques = PyTuple::new(py, out.torque_add)?;
        let d = PyDict::new(py);
        let g = out.diag;
        d.set_item("status", status_name(g.status))?;
        d.set_item("status_code", g.status.code())?;
        d.set_item("yaw_rate_ref", g.yaw_rate_ref)?;
        d.set_item("slip_ref", g.slip_ref.map(|s| s.to_vec()))?;
        d.set_item("slip_limit", g.slip_limit.map(|s| s.to_vec()))?;
        d.set_item("stability_index", g.stability_index)?;
        d.set_item("upper_time", g.upper_time)?;
        d.set_item("lower_time", g.lower_time)?;
        match g.estimate {
            Some(e) => {
                let est = PyDict::new(py);
                est.set_item("vx", e.vx)?;
                est.set_item("vy", e.vy)?;
                est.set_item("mu", e.mu)?;
                est.set_item("faults", e.faults)?;
                d.set_item("estimate", est)?;
            }
            None => d.set_item("estimate", py.None())?,
        }
        Ok((torques, d))
    }

    fn __repr__(&self) -> String {
        format!("Controller({:?}, period = {} s)", self.name, self.period)
    }
}

impl Controller {
    fn lock(&self) -> std::sync::MutexGuard<'_, Box<dyn evsc_core::control::Controller + Send>> {
        // A panic inside a step leaves the controller usable after `reset`.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A measurement from a mapping of [`FIELDS`]: every field needed, no other.
fn measurement_from(m: &Bound<'_, PyAny>) -> PyResult<Measurement> {
    let d = m.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err(format!(
            "a measurement is a dict of {}, not a {}",
            FIELDS.join(", "),
            m.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        ))
    })?;
    for (k, _) in d.iter() {
        let k: String = k.extract()?;
        if !FIELDS.contains(&k.as_str()) {
            return Err(EvscError::new_err(format!(
                "unknown measurement field `{k}`; fields: {}",
                FIELDS.join(", ")
            )));
        }
    }
    let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
        d.get_item(k)?.ok_or_else(|| {
            EvscError::new_err(format!("the measurement lacks `{k}` (fields: {})", FIELDS.join(", ")))
        })
    };
    let num = |k: &str| -> PyResult<f64> {
        get(k)?
            .extract::<f64>()
            .map_err(|_| PyTypeError::new_err(format!("measurement `{k}` must be a number")))
    };
    // In field order, so that the first missing field is named.
    let (t, vx, vy, yaw_rate, ax, ay, delta_f) =
        (num("t")?, num("vx")?, num("vy")?, num("yaw_rate")?, num("ax")?, num("ay")?, num("delta_f")?);
    let omega: Vec<f64> = get("omega")?
        .extract()
        .map_err(|_| PyTypeError::new_err("measurement `omega` must be four numbers (fl, fr, rl, rr)"))?;
    let omega: [f64; 4] = omega.try_into().map_err(|v: Vec<f64>| {
        EvscError::new_err(format!("measurement `omega` holds {} values, not 4 (fl, fr, rl, rr)", v.len()))
    })?;
    Ok(Measurement {
        t,
        vx,
        vy,
        yaw_rate,
        ax,
        ay,
        delta_f,
        omega,
        torque_driver: num("torque_driver")?,
        mu: num("mu")?,
    })
}

#[pymodule]
#[pyo3(name = "_native")]
fn evsc_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("EvscError", m.py().get_type::<EvscError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Params>()?;
    m.add_class::<Scenario>()?;
    m.add_class::<Controller>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(campaign, m)?)?;
    m.add_function(wrap_pyfunction!(run_batch, m)?)?;
    m.add_function(wrap_pyfunction!(normalize_spec, m)?)?;
    m.add_function(wrap_pyfunction!(controllers, m)?)?;
    Ok(())
}
