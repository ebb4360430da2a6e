//! `evsc bench`: solver benchmarks measured side by side in one run.

use anyhow::{Context, Result};
use evsc_core::control::{Controller, Measurement, Output, Status};
use evsc_core::estimation::{Estimated, Observer};
use evsc_core::lower::hinge::HingeNewton;
use evsc_core::nmpc::{Mode, Nmpc, Stage};
use evsc_core::plausibility::Plausible;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::UpperSolver;
use evsc_ipopt::{IpoptLbfgs, IpoptSolver};
use evsc_report::plot::{Figure, Legend, Panel, Series, PALETTE};
use evsc_sim::record::{self, RecordedInstance, RecordedSet};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Upper-layer OCP solvers on recorded closed-loop instances: PMP (the paper's shooting),
    /// PMP-Newton (the improved variant) and IPOPT (when built with --features ipopt): exact
    /// Hessian on the multiple-shooting form, the reference of the speed-ups, and the
    /// limited-memory single-shooting variant.
    Upper(UpperArgs),
    /// Record upper-layer instances from a closed-loop run, for `bench upper --instances`. Writes
    /// out/upper_instances.json unless --out says otherwise; regenerating the shipped set takes
    /// `--out crates/evsc-sim/data/upper_instances.json` from the repository's root.
    RecordUpper(RecordArgs),
    /// Whole controller steps in closed loop, controllers side by side: step, upper- and
    /// lower-layer times and the ratio to the first controller.
    Controller(ControllerArgs),
    /// The time of each stage of one controller's step — plausibility, estimator, then the NMPC's
    /// stages — and of the whole, on a closed-loop run's measurements replayed. On measured inputs
    /// (sensors and estimator on) unless --params, --sensors or --estimation say otherwise.
    Step(StepArgs),
}

#[derive(clap::Args)]
pub struct StepArgs {
    /// Scenario (built-in name or file).
    #[arg(default_value = "dlc-decel")]
    scenario: String,
    /// The two-layer controller: `adaptive` (A) or `fixed` (B).
    #[arg(long, default_value = "adaptive")]
    controller: String,
    /// Replays of the recorded run (the statistics pool their steps).
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Print the JSON instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    params: super::ParamsArg,
}

#[derive(clap::Args)]
pub struct ControllerArgs {
    /// Scenario (built-in name or file).
    #[arg(default_value = "dlc-decel")]
    scenario: String,
    /// Controllers, comma-separated; ratios are against the first.
    #[arg(long, value_delimiter = ',', default_value = "adaptive,adaptive-ipm,adaptive-clarabel,fixed")]
    controllers: Vec<String>,
    /// Runs of each controller (the statistics pool their steps; runs alternate controllers).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Print the JSON instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    params: super::ParamsArg,
}

#[derive(Serialize)]
struct ControllerRow {
    controller: String,
    steps: usize,
    step_us: Stats,
    upper_us: Stats,
    lower_us: Stats,
    fallbacks: u64,
    /// Median step time over the first controller's.
    ratio: f64,
}

#[derive(Serialize, Clone, Copy)]
struct Stats {
    median: f64,
    p99: f64,
    max: f64,
}

fn stats(mut v: Vec<f64>) -> Stats {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return Stats { median: f64::NAN, p99: f64::NAN, max: f64::NAN };
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Stats { median: at(0.5), p99: at(0.99), max: v[v.len() - 1] }
}

fn controller(a: ControllerArgs) -> Result<()> {
    let params = a.params.load()?;
    let scenario = evsc_sim::scenario::Scenario::resolve(&a.scenario)?;
    evsc_sim::params::check_run(&scenario, &params)?;
    anyhow::ensure!(!a.controllers.is_empty(), "--controllers is empty");
    anyhow::ensure!(
        (1..=100).contains(&a.repeat),
        "--repeat {} is outside the allowed range [1, 100]",
        a.repeat
    );
    for c in &a.controllers {
        anyhow::ensure!(c != "off", "`off` has no step to time; choose two-layer controllers");
        super::make_controller(c, &params)?;
    }
    let n = a.controllers.len();
    let (mut step, mut upper, mut lower) = (vec![Vec::new(); n], vec![Vec::new(); n], vec![Vec::new(); n]);
    let mut fallbacks = vec![0u64; n];
    for _ in 0..a.repeat {
        for (i, c) in a.controllers.iter().enumerate() {
            let mut ctl = super::make_controller(c, &params)?;
            let out = evsc_sim::runner::run(&scenario, &params, ctl.as_mut(), &mut |_| {});
            for l in out.log.iter().filter(|l| l.status == 0.0 || l.status == 1.0) {
                step[i].push(l.step_time * 1e6);
                upper[i].push(l.upper_time * 1e6);
                lower[i].push(l.lower_time * 1e6);
            }
            fallbacks[i] += out.log.iter().filter(|l| l.status == 1.0).count() as u64;
        }
    }
    let rows: Vec<ControllerRow> = (0..n)
        .map(|i| ControllerRow {
            controller: a.controllers[i].clone(),
            steps: step[i].len(),
            step_us: stats(step[i].clone()),
            upper_us: stats(upper[i].clone()),
            lower_us: stats(lower[i].clone()),
            fallbacks: fallbacks[i],
            ratio: 0.0,
        })
        .collect();
    let base = rows[0].step_us.median;
    let rows: Vec<ControllerRow> =
        rows.into_iter().map(|r| ControllerRow { ratio: r.step_us.median / base, ..r }).collect();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "scenario": scenario.name, "rows": rows }))?
        );
        return Ok(());
    }
    println!("{} — active controller steps, {} run(s) each, times in µs:", scenario.name, a.repeat);
    println!(
        "{:<18} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "controller", "steps", "median", "p99", "max", "upper", "lower", "fallback", "vs first"
    );
    // A controller without layers (esc) has no layer times.
    let us = |x: f64| if x.is_finite() { format!("{x:.1}") } else { "-".into() };
    for r in &rows {
        println!(
            "{:<18} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9} {:>9} {:>9} {:>8.2}×",
            r.controller,
            r.steps,
            r.step_us.median,
            r.step_us.p99,
            r.step_us.max,
            us(r.upper_us.median),
            us(r.lower_us.median),
            r.fallbacks,
            r.ratio
        );
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct UpperArgs {
    /// Horizons N to benchmark.
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,30,40,50")]
    horizons: Vec<usize>,
    /// A recorded set (JSON from `evsc bench record-upper`); the shipped dlc-decel set by default.
    #[arg(long, value_name = "FILE")]
    instances: Option<PathBuf>,
    /// Use every K-th instance only.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Output directory for the plots.
    #[arg(long, default_value = "out/bench-upper")]
    out: PathBuf,
    /// Print the JSON instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    params: super::ParamsArg,
}

#[derive(clap::Args)]
pub struct RecordArgs {
    /// Scenario to record (built-in name or file).
    #[arg(long, default_value = "dlc-decel")]
    scenario: String,
    /// Record from this time [s]: at least 0, before the car spins and the run ends.
    #[arg(long, default_value_t = 4.0)]
    from: f64,
    /// Output file (replaced atomically). The shipped set,
    /// crates/evsc-sim/data/upper_instances.json, is only written when named here.
    #[arg(long, default_value = DEFAULT_RECORD_OUT)]
    out: PathBuf,
    #[command(flatten)]
    params: super::ParamsArg,
}

/// Where `bench record-upper` writes by default: beside the other outputs, not over the shipped set.
const DEFAULT_RECORD_OUT: &str = "out/upper_instances.json";

#[derive(Serialize)]
struct Row {
    solver: String,
    horizon: usize,
    median_us: f64,
    p95_us: f64,
    max_us: f64,
    median_iters: f64,
    converged_frac: f64,
    median_cost_gap: Option<f64>,
    p95_cost_gap: Option<f64>,
    /// IPOPT's median time over this solver's, at the same horizon.
    speedup_vs_ipopt: Option<f64>,
    mean_us: f64,
}

#[derive(Serialize)]
struct Report {
    instances: usize,
    machine: String,
    source: String,
    rows: Vec<Row>,
}

/// The paper's PMP shooting with the `[upper]` iteration, tolerance and time caps.
pub fn pmp_solver(p: &evsc_core::params::Params) -> PmpSolver {
    let mut s = PmpSolver::default();
    s.settings.max_iter = p.upper.max_iter as u32;
    s.settings.tol = p.upper.tol;
    s.settings.max_time = p.upper.max_time;
    s
}

/// The Newton–Riccati PMP with the `[upper]` iteration and time caps.
pub fn newton_solver(p: &evsc_core::params::Params) -> NewtonSolver {
    NewtonSolver::from_params(p)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{cpu}, {cores} cores, one core used")
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

struct Trace {
    times_us: Vec<f64>,
    iters: Vec<f64>,
    converged: usize,
    costs: Vec<f64>,
}

fn run_solver(
    solver: &mut dyn UpperSolver,
    set: &[&RecordedInstance],
    n: usize,
    p: &evsc_core::params::Params,
) -> Trace {
    solver.reset();
    let mut tr = Trace { times_us: vec![], iters: vec![], converged: 0, costs: vec![] };
    for ri in set {
        let mut ocp = ri.ocp;
        ocp.horizon = n;
        let t0 = Instant::now();
        let st = solver.solve(&ocp, &p.vehicle, &p.tire, &|| t0.elapsed().as_secs_f64());
        let dt = t0.elapsed().as_secs_f64();
        tr.times_us.push(dt * 1e6);
        tr.iters.push(st.iterations as f64);
        tr.converged += st.converged as usize;
        tr.costs.push(st.cost);
    }
    tr
}

pub fn run(c: BenchCommand) -> Result<()> {
    match c {
        BenchCommand::Upper(a) => upper(a),
        BenchCommand::RecordUpper(a) => record_upper(a),
        BenchCommand::Controller(a) => controller(a),
        BenchCommand::Step(a) => step(a),
    }
}

fn record_upper(a: RecordArgs) -> Result<()> {
    let params = a.params.load()?;
    let scenario = evsc_sim::scenario::Scenario::resolve(&a.scenario)?;
    evsc_sim::params::check_run(&scenario, &params)?;
    anyhow::ensure!(a.from.is_finite(), "--from {} is not a finite number", a.from);
    anyhow::ensure!(
        (0.0..scenario.max_duration).contains(&a.from),
        "--from {} is outside the run of {}: choose a time in [0, {}) s",
        if a.from.abs() < 1e6 { a.from.to_string() } else { format!("{:e}", a.from) },
        scenario.name,
        scenario.max_duration
    );
    let rec = record::record(&scenario, &params, a.from);
    if rec.instances.is_empty() {
        let why = match rec.spun_at {
            Some(t) => format!("the uncontrolled car spins at {t:.2} s and recording stops there"),
            None => format!("the run ends at {:.2} s", rec.end),
        };
        anyhow::bail!(
            "no instance recorded from --from {} s: {why}; choose an earlier --from (nothing written to {})",
            a.from,
            a.out.display()
        );
    }
    let set = RecordedSet {
        source: format!(
            "{} with the uncontrolled car, every control step from {} s until it spins; weights and limits from the adaptive strategy",
            scenario.name, a.from
        ),
        instances: rec.instances.into_iter().map(|(t, ocp)| RecordedInstance { t, ocp }).collect(),
    };
    // What is written must read back: `bench upper` refuses what `parse` refuses.
    let text = serde_json::to_string(&set)? + "\n";
    record::parse(&text).with_context(|| format!("the recording of {} is not usable", scenario.name))?;
    if let Some(d) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    evsc_report::atomic::write(&a.out, text.as_bytes())?;
    println!("Wrote {} instances to {}", set.instances.len(), a.out.display());
    Ok(())
}

fn upper(a: UpperArgs) -> Result<()> {
    for &n in &a.horizons {
        anyhow::ensure!((5..=50).contains(&n), "--horizons {n} is outside the allowed range [5, 50]");
    }
    anyhow::ensure!(a.every >= 1, "--every must be at least 1");
    let text = match &a.instances {
        Some(f) => evsc_config::read_text(f)?,
        None => record::SHIPPED.to_string(),
    };
    let origin = a.instances.as_ref().map_or("the shipped set".to_string(), |f| f.display().to_string());
    let set = record::parse(&text).map_err(|e| match e {
        record::SetError::Json(_) => anyhow::anyhow!("{origin} is not a recorded instance set: {e}"),
        record::SetError::Instance { .. } => anyhow::anyhow!("{origin}: {e}"),
    })?;
    let chosen: Vec<&RecordedInstance> = set.instances.iter().step_by(a.every).collect();
    anyhow::ensure!(!chosen.is_empty(), "{origin} holds no instances");
    let p = a.params.load()?.core();

    let mut solvers: Vec<Box<dyn UpperSolver>> = vec![Box::new(pmp_solver(&p)), Box::new(newton_solver(&p))];
    if IpoptSolver::available() {
        solvers.push(Box::new(IpoptSolver::default()));
        solvers.push(Box::new(IpoptLbfgs::default()));
    }
    let bar = super::progress_bar((a.horizons.len() * solvers.len()) as u64, "solvers");
    let mut rows = Vec::new();
    let mut traces_n10: Vec<(String, Vec<f64>)> = Vec::new();
    let mut mean_vs_n: Vec<(String, Vec<(f64, f64)>)> =
        solvers.iter().map(|s| (s.name().to_string(), vec![])).collect();
    for &n in &a.horizons {
        let traces: Vec<Trace> = solvers
            .iter_mut()
            .map(|s| {
                let t = run_solver(s.as_mut(), &chosen, n, &p);
                bar.inc(1);
                t
            })
            .collect();
        let reference = solvers.iter().position(|s| s.name() == "ipopt").map(|k| &traces[k]);
        let ipopt_median = reference.map(|t| {
            let mut v = t.times_us.clone();
            v.sort_by(f64::total_cmp);
            quantile(&v, 0.5)
        });
        for (k, (s, t)) in solvers.iter().zip(&traces).enumerate() {
            let mut times = t.times_us.clone();
            times.sort_by(f64::total_cmp);
            let mut iters = t.iters.clone();
            iters.sort_by(f64::total_cmp);
            let gaps = reference.map(|r| {
                let mut g: Vec<f64> =
                    t.costs.iter().zip(&r.costs).map(|(c, rc)| (c - rc) / rc.abs().max(1e-12)).collect();
                g.sort_by(f64::total_cmp);
                g
            });
            let median = quantile(&times, 0.5);
            rows.push(Row {
                solver: s.name().to_string(),
                horizon: n,
                median_us: median,
                p95_us: quantile(&times, 0.95),
                max_us: *times.last().unwrap_or(&f64::NAN),
                median_iters: quantile(&iters, 0.5),
                converged_frac: t.converged as f64 / chosen.len() as f64,
                median_cost_gap: gaps.as_ref().map(|g| quantile(g, 0.5)),
                p95_cost_gap: gaps.as_ref().map(|g| quantile(g, 0.95)),
                speedup_vs_ipopt: ipopt_median.map(|m| m / median),
                mean_us: t.times_us.iter().sum::<f64>() / t.times_us.len() as f64,
            });
            mean_vs_n[k]
                .1
                .push((n as f64, (t.times_us.iter().sum::<f64>() / t.times_us.len() as f64).log10()));
            if n == 10 {
                traces_n10.push((s.name().to_string(), t.times_us.clone()));
            }
        }
    }
    bar.finish_and_clear();

    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let times: Vec<f64> = chosen.iter().map(|r| r.t).collect();
    let per_step = Panel {
        title: "Solve time per control step, N = 10".into(),
        x_label: "time in the run [s]".into(),
        y_label: "log10 solve time [µs]".into(),
        series: traces_n10
            .iter()
            .enumerate()
            .map(|(k, (name, v))| {
                Series::solid(
                    name.clone(),
                    PALETTE[k],
                    times.iter().zip(v).map(|(t, us)| (*t, us.log10())).collect(),
                )
            })
            .collect(),
        legend: Legend::UpperRight,
        ..Panel::default()
    };
    let vs_n = Panel {
        title: "Mean solve time against the horizon".into(),
        x_label: "horizon N".into(),
        y_label: "log10 mean solve time [µs]".into(),
        series: mean_vs_n
            .iter()
            .enumerate()
            .map(|(k, (name, pts))| Series::solid(name.clone(), PALETTE[k], pts.clone()))
            .collect(),
        legend: Legend::LowerRight,
        ..Panel::default()
    };
    let fig = Figure {
        title: format!("Upper-layer solvers on {} instances (paper Fig. 7)", chosen.len()),
        columns: 2,
        panels: vec![per_step, vs_n],
        panel_size: (720, 460),
    };
    let files = fig.save(&a.out.join("upper_bench"))?;
    let report = Report { instances: chosen.len(), machine: machine(), source: set.source.clone(), rows };
    evsc_report::run::write_json(&report, &a.out.join("upper_bench.json"))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("Upper-layer solvers on {} instances ({}); {}", report.instances, report.source, report.machine);
    println!(
        "{:<12} {:>3} {:>10} {:>10} {:>10} {:>6} {:>9} {:>11} {:>11} {:>9}",
        "solver",
        "N",
        "median µs",
        "p95 µs",
        "max µs",
        "iters",
        "converged",
        "gap median",
        "gap p95",
        "vs IPOPT"
    );
    for r in &report.rows {
        let opt = |x: Option<f64>, f: &dyn Fn(f64) -> String| x.map_or("-".to_string(), f);
        println!(
            "{:<12} {:>3} {:>10.1} {:>10.1} {:>10.1} {:>6} {:>8.1}% {:>11} {:>11} {:>9}",
            r.solver,
            r.horizon,
            r.median_us,
            r.p95_us,
            r.max_us,
            if r.solver == "ipopt-lbfgs" { "-".to_string() } else { format!("{:.1}", r.median_iters) },
            100.0 * r.converged_frac,
            opt(r.median_cost_gap, &|g| format!("{:.2e}", g)),
            opt(r.p95_cost_gap, &|g| format!("{:.2e}", g)),
            opt(r.speedup_vs_ipopt, &|s| if s >= 10.0 { format!("{s:.0}×") } else { format!("{s:.2}×") }),
        );
    }
    if !IpoptSolver::available() {
        println!("(built without IPOPT: rebuild with --features ipopt for the baseline and the cost gaps)");
    }
    println!(
        "Wrote {} and {}",
        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
        a.out.join("upper_bench.json").display()
    );
    Ok(())
}

/// Times its inner controller's step [s].
struct Timed<C> {
    inner: C,
    last: f64,
}

impl<C: Controller> Controller for Timed<C> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn step(&mut self, m: &Measurement) -> Output {
        self.step_held(m, 0)
    }
    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        let t0 = Instant::now();
        let out = self.inner.step_held(m, held);
        self.last = t0.elapsed().as_secs_f64();
        out
    }
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        self.inner.idle(m, held)
    }
    fn restart(&mut self) {
        self.inner.restart()
    }
    fn confide(&mut self, c: &evsc_core::control::Confidence) {
        self.inner.confide(c)
    }
}

/// Rides along a controller in closed loop and keeps what it was given.
struct Tap<'a>(&'a mut dyn Controller, Vec<Measurement>);

impl Controller for Tap<'_> {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn reset(&mut self) {
        self.1.clear();
        self.0.reset()
    }
    fn step(&mut self, m: &Measurement) -> Output {
        self.1.push(*m);
        self.0.step(m)
    }
    fn confide(&mut self, c: &evsc_core::control::Confidence) {
        self.0.confide(c)
    }
}

type Layers = Nmpc<NewtonSolver, HingeNewton>;
/// Plausibility → estimator → NMPC, the estimator and the NMPC each timed.
type MeasuredChain = Plausible<Timed<Estimated<Observer, Timed<Layers>>>>;

/// The controller as `evsc_campaign::controllers::make` builds it, with a clock around the
/// estimator and the NMPC.
enum Staged {
    States(Box<Plausible<Timed<Layers>>>),
    Measured(Box<MeasuredChain>),
}

impl Staged {
    /// One step: its status and the times [s] of plausibility, estimator, the NMPC's stages and
    /// the whole.
    fn step(&mut self, m: &Measurement) -> (Status, [f64; 2 + 7 + 1]) {
        let t0 = Instant::now();
        let (out, outer, estimated, layers) = match self {
            Staged::States(c) => {
                let out = c.step(m);
                (out, c.inner.last, None, &c.inner.inner)
            }
            Staged::Measured(c) => {
                let out = c.step(m);
                let est = &c.inner.inner;
                (out, c.inner.last, Some(est.inner.last), &est.inner.inner)
            }
        };
        let whole = t0.elapsed().as_secs_f64();
        let mut t = [f64::NAN; 10];
        t[0] = whole - outer;
        t[1] = estimated.map_or(f64::NAN, |nmpc| outer - nmpc);
        t[2..9].copy_from_slice(&layers.stage_times());
        t[9] = whole;
        (out.diag.status, t)
    }
}

#[derive(Serialize)]
struct StageRow {
    stage: &'static str,
    us: Stats,
}

fn step(a: StepArgs) -> Result<()> {
    let mut params = a.params.load()?;
    if a.params.params.is_none() && a.params.estimation.is_none() && a.params.sensors.is_none() {
        params.sensors.enabled = true;
        params.estimation.enabled = true;
    }
    let scenario = evsc_sim::scenario::Scenario::resolve(&a.scenario)?;
    evsc_sim::params::check_run(&scenario, &params)?;
    anyhow::ensure!(
        (1..=100).contains(&a.repeat),
        "--repeat {} is outside the allowed range [1, 100]",
        a.repeat
    );
    let mode = match a.controller.as_str() {
        "adaptive" => Mode::Adaptive,
        "fixed" => Mode::Fixed,
        other => anyhow::bail!("--controller {other}: `bench step` times `adaptive` or `fixed`"),
    };
    let measured = params.estimation.enabled;
    let mut closed = super::make_controller(&a.controller, &params)?;
    let mut tap = Tap(closed.as_mut(), Vec::new());
    let _ = evsc_sim::runner::run(&scenario, &params, &mut tap, &mut |_| {});
    let recorded = tap.1;
    let core = params.core();
    let name = if mode == Mode::Adaptive { "adaptive" } else { "fixed" };
    let layers = || Timed {
        inner: Nmpc::new(
            &core,
            mode,
            name,
            NewtonSolver::from_params(&core),
            HingeNewton::default(),
            evsc_sim::runner::wall_clock,
        ),
        last: 0.0,
    };
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); 10];
    for _ in 0..a.repeat {
        let mut c = if measured {
            let est = Estimated::new(&core, Observer::new(&core), layers());
            Staged::Measured(Box::new(Plausible::new(&core, Timed { inner: est, last: 0.0 }, true)))
        } else {
            Staged::States(Box::new(Plausible::new(&core, layers(), false)))
        };
        for m in &recorded {
            let (status, t) = c.step(m);
            if matches!(status, Status::Ok | Status::Fallback | Status::Substituted) {
                for (v, x) in times.iter_mut().zip(t) {
                    v.push(x * 1e6);
                }
            }
        }
    }
    let mut names = vec!["plausibility", "estimator"];
    names.extend(Stage::ALL.iter().map(|s| s.name()));
    names.push("whole step");
    let rows: Vec<StageRow> =
        names.iter().zip(times).map(|(stage, v)| StageRow { stage, us: stats(v) }).collect();
    let inputs = if measured { "measured inputs (sensors, estimator)" } else { "true states" };
    if a.json {
        let j = serde_json::json!({
            "scenario": scenario.name, "controller": a.controller, "inputs": inputs,
            "steps": recorded.len(), "repeat": a.repeat, "machine": machine(), "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    println!(
        "{} — {} on {inputs}: {} closed-loop steps replayed {}×, active steps, µs ({})",
        scenario.name,
        a.controller,
        recorded.len(),
        a.repeat,
        machine()
    );
    println!("{:<14} {:>9} {:>9} {:>9}", "stage", "median", "p99", "max");
    for r in &rows {
        if r.us.median.is_finite() {
            println!("{:<14} {:>9.2} {:>9.2} {:>9.2}", r.stage, r.us.median, r.us.p99, r.us.max);
        } else {
            println!("{:<14} {:>9} {:>9} {:>9}", r.stage, "-", "-", "-");
        }
    }
    Ok(())
}
