//! `evsc robustness`: the Monte Carlo robustness campaign (`evsc_campaign::robustness`,
//! docs/robustness.md): failure probabilities with Wilson intervals per test and controller.

use super::{new_run_dir, progress_bar, ParamsArg, Switch};
use anyhow::{Context, Result};
use evsc_campaign::batch::run_all;
use evsc_campaign::robustness::{self, Dispersions, Report};
use evsc_report::plot::{Figure, Legend, Panel, Series, PALETTE};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(clap::Args)]
pub struct Args {
    /// Dispersion file (TOML; see --show); the built-in dispersions when left out.
    #[arg(long, value_name = "FILE")]
    dispersions: Option<PathBuf>,
    /// Print the built-in dispersions (a starting point for your own file) and stop.
    #[arg(long)]
    show: bool,
    /// Runs per test and controller, replacing the file's.
    #[arg(long)]
    runs: Option<usize>,
    /// Seed of the draws, replacing the file's.
    #[arg(long)]
    seed: Option<u64>,
    /// Controllers, comma-separated; each meets the same draws.
    #[arg(long, value_delimiter = ',', default_value = "adaptive,fixed,esc")]
    controllers: Vec<String>,
    /// Threads (0: one per core; at most 256).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Write the run specifications (JSON lines, as `evsc batch` and `evsc.dist.run` read them)
    /// to this file instead of running them.
    #[arg(long, value_name = "FILE")]
    write_specs: Option<PathBuf>,
    /// Parent directory of the campaign folder (a new `robustness-NNN` every time).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Print the report's JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Finish an interrupted campaign in its folder: the runs it holds are kept, the others run
    /// (with the dispersions, controllers and parameters it was started with).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["dispersions", "show", "runs", "seed", "write_specs", "controllers", "out"])]
    resume: Option<PathBuf>,
    #[command(flatten)]
    params: ParamsArg,
}

static CANCEL: AtomicBool = AtomicBool::new(false);

pub fn run(a: Args) -> Result<()> {
    if a.show {
        print!("{}", Dispersions::show());
        return Ok(());
    }
    if let Some(dir) = &a.resume {
        return resume(&a, dir);
    }
    check_controllers(&a.controllers, "--controllers")?;
    let (mut d, origin) = match &a.dispersions {
        Some(path) => {
            let text = evsc_config::read_text(path)?;
            let origin = path.display().to_string();
            (Dispersions::parse(&text, &origin, a.controllers.len())?, origin)
        }
        None => (Dispersions::default(), "built-in dispersions".to_string()),
    };
    if let Some(r) = a.runs {
        anyhow::ensure!(
            (1..=robustness::MAX_RUNS).contains(&r),
            "--runs {r} is outside the allowed range [1, {}]",
            robustness::MAX_RUNS
        );
        d.runs = r;
    }
    if let Some(s) = a.seed {
        d.seed = s;
    }
    d.check(&origin, a.controllers.len())?;
    let params = a.params.load()?;
    super::warn_uncalibrated(&params, None);
    let name = a.params.params.as_ref().map(|p| p.display().to_string());
    // The scenarios beside the specifications, or in the campaign's folder (the runs read them
    // from its unfinished folder; the records name them where they are once it is complete).
    let run_dir = match &a.write_specs {
        Some(_) => None,
        None => Some(new_run_dir(&a.out, "robustness")?),
    };
    let scenario_dir = match (&a.write_specs, &run_dir) {
        (Some(path), _) => path.with_extension("scenarios"),
        (None, Some(r)) => r.path().join("scenarios"),
        (None, None) => unreachable!("a campaign without --write-specs has its folder"),
    };
    // The on/off switches as the keys they set, so that each run reads them as `--params` did.
    let switches = [("estimation.enabled", a.params.estimation), ("sensors.enabled", a.params.sensors)]
        .into_iter()
        .filter_map(|(k, v)| Some((k.to_string(), v? == Switch::On)))
        .collect();
    let invocation = robustness::Invocation {
        dispersions: d,
        controllers: a.controllers.clone(),
        params_name: name,
        switches,
        params,
    };
    let scenarios =
        robustness::prepare_scenarios(&invocation.dispersions, &invocation.params, &scenario_dir)?;
    let specs = plan(&invocation, &scenarios);
    if let Some(path) = &a.write_specs {
        let mut lines = Vec::new();
        for s in &specs {
            serde_json::to_writer(&mut lines, s)?;
            lines.write_all(b"\n")?;
        }
        evsc_report::atomic::write(path, &lines)?;
        println!("wrote {} run specifications to {}", specs.len(), path.display());
        return Ok(());
    }
    let Some(run_dir) = run_dir else { unreachable!("a campaign without --write-specs has its folder") };
    evsc_report::atomic::write(
        &run_dir.path().join("campaign.json"),
        serde_json::to_string_pretty(&invocation)?.as_bytes(),
    )?;
    let (from, to) = (run_dir.path().display().to_string(), run_dir.dest().display().to_string());
    let todo = specs.clone();
    let outcome = execute(&a, &invocation, run_dir.path(), &specs, Vec::new(), todo, 0.0, &|r| {
        // The records name the scenarios in the campaign's folder under its final name.
        if let Some(rest) = r.spec.scenario.strip_prefix(&from) {
            r.spec.scenario = format!("{to}{rest}");
        }
    });
    // A failure after the runs keeps what was written (results.jsonl, campaign.json).
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            let kept = run_dir.keep();
            return Err(e.context(format!("what was written is kept in {}", kept.display())));
        }
    };
    let dir = run_dir.finish()?;
    conclude(&a, outcome, &dir, specs.len())
}

/// The controllers of a campaign (`origin` names where they come from): known, none twice (their
/// records would collapse under one id).
fn check_controllers(controllers: &[String], origin: &str) -> Result<()> {
    let known = evsc_campaign::controllers::available();
    anyhow::ensure!(!controllers.is_empty(), "{origin}: no controller");
    for (i, c) in controllers.iter().enumerate() {
        anyhow::ensure!(
            known.contains(&c.as_str()),
            "{origin}: unknown controller `{c}`; known: {}",
            known.join(", ")
        );
        anyhow::ensure!(!controllers[..i].contains(c), "{origin}: controller `{c}` named twice");
    }
    Ok(())
}

/// Every run of a campaign, the tests running `scenarios` (built-in names or files).
fn plan(inv: &robustness::Invocation, scenarios: &[String]) -> Vec<evsc_campaign::batch::RunSpec> {
    let mut specs = robustness::specs(
        &inv.dispersions,
        &inv.params,
        inv.params_name.as_deref(),
        scenarios,
        &inv.controllers,
    );
    for s in &mut specs {
        for (k, v) in &inv.switches {
            s.overrides.insert(k.clone(), serde_json::json!(v));
        }
    }
    specs
}

/// `--resume DIR`: the campaign as it was started, the runs its records hold kept, the others run,
/// the folder's files rewritten in place (each atomically).
fn resume(a: &Args, dir: &std::path::Path) -> Result<()> {
    anyhow::ensure!(
        a.params.params.is_none() && a.params.estimation.is_none() && a.params.sensors.is_none(),
        "--resume runs the campaign with the parameters it was started with: leave out --params, --estimation \
         and --sensors"
    );
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).with_context(|| {
            format!("{}: cannot read (is {} a robustness campaign's folder?)", path.display(), dir.display())
        })
    };
    let origin = dir.join("campaign.json").display().to_string();
    let invocation: robustness::Invocation = serde_json::from_str(&read("campaign.json")?)
        .with_context(|| format!("{origin}: not a campaign's invocation"))?;
    let status: serde_json::Value = serde_json::from_str(&read("robustness.json")?)
        .with_context(|| format!("{}: not a campaign's results", dir.join("robustness.json").display()))?;
    anyhow::ensure!(
        status.get("partial").and_then(|p| p.as_bool()) == Some(true),
        "{}: the campaign is complete, nothing to resume",
        dir.display()
    );
    let elapsed = status.get("elapsed_s").and_then(|e| e.as_f64()).unwrap_or(0.0);
    // The parameters must be what the draws were made from.
    let now = ParamsArg {
        params: invocation.params_name.as_ref().map(PathBuf::from),
        estimation: None,
        sensors: None,
    }
    .load()?;
    let mut now = now;
    for (k, v) in &invocation.switches {
        match k.as_str() {
            "estimation.enabled" => now.estimation.enabled = *v,
            "sensors.enabled" => now.sensors.enabled = *v,
            _ => anyhow::bail!("{origin}: unknown switch `{k}`"),
        }
    }
    anyhow::ensure!(
        now == invocation.params,
        "{origin}: the parameters `{}` have changed since the campaign started; resuming would mix two cars",
        invocation.params_name.as_deref().unwrap_or("(built-in defaults)")
    );
    super::warn_uncalibrated(&now, None);
    robustness::Dispersions::check(&invocation.dispersions, &origin, invocation.controllers.len())?;
    check_controllers(&invocation.controllers, &origin)?;
    // The folder's scenario files must be what this campaign runs, byte for byte; nothing is
    // written before every check has passed.
    // (The files are read, never rewritten: the runs read them where they are.)
    let mut scenarios = Vec::new();
    for s in robustness::render_scenarios(&invocation.dispersions, &invocation.params)? {
        scenarios.push(match s {
            robustness::Scenario::Builtin(name) => name,
            robustness::Scenario::File { name, text } => {
                let path = dir.join("scenarios").join(&name);
                let held =
                    std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
                anyhow::ensure!(
                    held == text,
                    "{}: not the scenario this campaign runs now (the code or the nominal car changed since it \
                     started); resuming would mix two scenarios",
                    path.display()
                );
                path.display().to_string()
            }
        });
    }
    let specs = plan(&invocation, &scenarios);
    let results = dir.join("results.jsonl");
    let records =
        evsc_campaign::batch::read_records(&read("results.jsonl")?, &results.display().to_string())?;
    let (done, todo) = robustness::resume(&specs, records, &results.display().to_string())?;
    eprintln!(
        "resuming {}: {} of {} runs done, {} to run",
        dir.display(),
        done.len(),
        specs.len(),
        todo.len()
    );
    let outcome = execute(a, &invocation, dir, &specs, done, todo, elapsed, &|_| {})?;
    conclude(a, outcome, dir, specs.len())
}

/// What a campaign's execution leaves: its report document, the records, the time.
struct Outcome {
    doc: serde_json::Value,
    report: Report,
    runs: usize,
    elapsed: f64,
    partial: bool,
}

/// Runs `todo` beside the records `done`, then writes results.jsonl, robustness.json, the
/// picture and the page into `dir` (every run of `specs` in their order; cancelled ones left out).
#[allow(clippy::too_many_arguments)]
fn execute(
    a: &Args,
    inv: &robustness::Invocation,
    dir: &std::path::Path,
    specs: &[evsc_campaign::batch::RunSpec],
    done: Vec<evsc_campaign::batch::Record>,
    todo: Vec<evsc_campaign::batch::RunSpec>,
    elapsed_before: f64,
    rename: &dyn Fn(&mut evsc_campaign::batch::Record),
) -> Result<Outcome> {
    let _ = ctrlc::set_handler(|| {
        if CANCEL.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: stopping the runs under way, then writing the finished ones");
    });
    let (threads, capped) = evsc_campaign::batch::thread_count(a.threads);
    if let Some(w) = capped {
        eprintln!("warning: {w}");
    }
    let bar = progress_bar(todo.len() as u64, "robustness");
    let start = std::time::Instant::now();
    let ran = run_all(&todo, threads, &|n| bar.set_position(n as u64), &CANCEL);
    let elapsed = elapsed_before + start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    // Interrupted: what finished is written, marked partial (the cancelled runs left out).
    let partial = CANCEL.load(Ordering::SeqCst);
    let mut by_id: std::collections::HashMap<String, evsc_campaign::batch::Record> = done
        .into_iter()
        .chain(ran.into_iter().filter(|r| r.error.as_deref() != Some("cancelled")))
        .map(|mut r| {
            rename(&mut r);
            (r.id.clone(), r)
        })
        .collect();
    let records: Vec<_> = specs.iter().filter_map(|s| by_id.remove(&s.key())).collect();
    let report = robustness::report(&inv.dispersions, &inv.controllers, &records);
    let mut lines = Vec::new();
    for r in &records {
        serde_json::to_writer(&mut lines, r)?;
        lines.write_all(b"\n")?;
    }
    evsc_report::atomic::write(&dir.join("results.jsonl"), &lines)?;
    let doc = serde_json::json!({
        "elapsed_s": elapsed, "runs": records.len(), "planned": specs.len(), "partial": partial, "report": &report,
    });
    evsc_report::atomic::write(&dir.join("robustness.json"), serde_json::to_string_pretty(&doc)?.as_bytes())?;
    figure(&report).save(&dir.join("robustness")).context("cannot draw the failure probabilities")?;
    let svg = evsc_report::html::Figure::from_file(
        "Failure probability against road friction, a panel per test (dashed: Wilson 95 %)",
        &dir.join("robustness.svg"),
    )?;
    let sensors_on = inv.params.sensors.enabled || inv.switches.get("sensors.enabled") == Some(&true);
    evsc_report::atomic::write(
        &dir.join("robustness.html"),
        page(&report, records.len(), elapsed, sensors_on, svg).as_bytes(),
    )?;
    Ok(Outcome { doc, report, runs: records.len(), elapsed, partial })
}

/// The last word: exit 130 on an interrupted campaign, else the table (or the JSON).
fn conclude(a: &Args, o: Outcome, dir: &std::path::Path, planned: usize) -> Result<()> {
    if o.partial {
        eprintln!(
            "interrupted: {} holds the {} of {planned} runs that finished (partial; `evsc robustness --resume {}` \
             finishes it)",
            dir.display(),
            o.runs,
            dir.display()
        );
        std::process::exit(130);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&o.doc)?);
        return Ok(());
    }
    print_table(&o.report, o.runs, o.elapsed);
    println!("Wrote {}", dir.display());
    Ok(())
}

/// The report page: what ran, the table with the intervals, which controllers are apart, the picture.
fn page(r: &Report, runs: usize, elapsed: f64, sensors_on: bool, fig: evsc_report::html::Figure) -> String {
    let d = &r.dispersions;
    let s = &d.plant;
    let sensors = if !sensors_on {
        "the controllers on true states"
    } else if d.sensor_offsets {
        "the car's sensors, their offsets drawn within their specification"
    } else {
        "the car's sensors at their nominal offsets"
    };
    let intro = format!(
        "{runs} runs in {elapsed:.0} s, {} a test and controller, seed {}: plant-only dispersions (uniform: mass \
         ±{:.0} %, yaw inertia ±{:.0} %, CG height ±{:.0} %, CG position ±{:.0} % of the wheelbase, tire peak \
         friction ±{:.0} %, tire stiffness ±{:.0} %; road μ per run), {sensors}, the controllers on their \
         nominal calibration, every controller on the same draws (docs/robustness.md).\n\nA failure: the car \
         spun, did not finish, hit more cones than the test allows, missed FMVSS 126's criteria, or the run \
         ended in a fault. The interval is Wilson's, 95 %.\n\n{}\n\nPaired, on the same draws (the difference \
         of two controllers' failure probabilities with Newcombe's square-and-add 95 % interval, the runs \
         only one of them failed, the exact McNemar test):\n\n{}",
        d.runs,
        d.seed,
        100.0 * s.mass,
        100.0 * s.yaw_inertia,
        100.0 * s.cg_height,
        100.0 * s.cg_position,
        100.0 * s.tire_peak,
        100.0 * s.tire_stiffness,
        apart(r).join("\n\n"),
        paired_lines(r).join("\n\n"),
    );
    let rows: Vec<Vec<String>> = r
        .cells
        .iter()
        .map(|c| {
            let f = &c.failure;
            vec![
                c.test.clone(),
                c.controller.clone(),
                f.runs.to_string(),
                f.failures.to_string(),
                format!("{:.3}", f.p),
                format!("{:.3}–{:.3}", f.lo, f.hi),
                c.errors.to_string(),
            ]
        })
        .collect();
    evsc_report::html::page::render(
        "evsc robustness campaign",
        &intro,
        &["test", "controller", "runs", "failed", "p", "95 %", "errors"],
        &rows,
        &[fig],
    )
}

/// Each two controllers on the same draws, test by test: the difference of their failure
/// probabilities with its paired interval, the discordant runs, McNemar's p, and which fails less
/// often where the interval excludes zero.
fn paired_lines(r: &Report) -> Vec<String> {
    r.pairs
        .iter()
        .map(|p| {
            let verdict = if p.a_below() {
                format!(": {} fails less often", p.a)
            } else if p.b_below() {
                format!(": {} fails less often", p.b)
            } else {
                String::new()
            };
            format!(
                "{}: {} − {} = {:+.3} ({:+.3} to {:+.3}), {} only {}, {} only {}, McNemar p {:.3}{verdict}",
                p.test, p.a, p.b, p.diff, p.lo, p.hi, p.only_a, p.a, p.only_b, p.b, p.mcnemar_p
            )
        })
        .collect()
}

/// Every pair of controllers whose intervals are apart, test by test.
fn apart(r: &Report) -> Vec<String> {
    let mut out = Vec::new();
    for t in r.dispersions.tests.iter().map(|t| t.name()) {
        let cells: Vec<_> = r.cells.iter().filter(|c| c.test == t).collect();
        for a in &cells {
            for b in &cells {
                if a.failure.clearly_below(&b.failure) {
                    out.push(format!(
                        "{t}: {} fails less often than {} (intervals apart)",
                        a.controller, b.controller
                    ));
                }
            }
        }
    }
    out
}

fn print_table(r: &Report, runs: usize, elapsed: f64) {
    println!(
        "{runs} runs in {elapsed:.0} s: failure probability per test and controller, Wilson 95 % interval \
         (spin, unfinished, a cone, FMVSS 126's criteria)"
    );
    println!(
        "{:<22} {:<10} {:>6} {:>8} {:>8} {:>17} {:>7}",
        "test", "controller", "runs", "failed", "p", "95 %", "errors"
    );
    for c in &r.cells {
        let f = &c.failure;
        println!(
            "{:<22} {:<10} {:>6} {:>8} {:>8.3} {:>8.3}–{:<8.3} {:>7}",
            c.test, c.controller, f.runs, f.failures, f.p, f.lo, f.hi, c.errors
        );
    }
    println!("paired, on the same draws: p(a) − p(b) with Newcombe's 95 % interval, runs failed by one only, McNemar");
    for line in paired_lines(r) {
        println!("  {line}");
    }
    // Which controller is clearly (non-overlapping intervals) below which, test by test.
    for t in r.dispersions.tests.iter().map(|t| t.name()) {
        let cells: Vec<_> = r.cells.iter().filter(|c| c.test == t).collect();
        for a in &cells {
            for b in &cells {
                if a.failure.clearly_below(&b.failure) {
                    println!(
                        "  {t}: {} fails less often than {} (intervals apart)",
                        a.controller, b.controller
                    );
                }
            }
        }
    }
}

/// Failure probability against road friction, a panel per test, a line per controller (the
/// Wilson interval dashed).
fn figure(r: &Report) -> Figure {
    let panels = r
        .dispersions
        .tests
        .iter()
        .map(|t| {
            let name = t.name();
            let mut series = Vec::new();
            for (k, c) in r.controllers.iter().enumerate() {
                let Some(cell) = r.cells.iter().find(|x| x.test == name && &x.controller == c) else {
                    continue;
                };
                let mid = |b: &[f64; 2]| 0.5 * (b[0] + b[1]);
                let pts = |f: &dyn Fn(&robustness::Probability) -> f64| {
                    cell.by_mu.iter().filter(|(_, p)| p.runs > 0).map(|(b, p)| (mid(b), f(p))).collect()
                };
                let color = PALETTE[k % 10];
                series.push(Series::solid(c.clone(), color, pts(&|p| p.p)));
                series.push(Series::dashed("", color, pts(&|p| p.lo)));
                series.push(Series::dashed("", color, pts(&|p| p.hi)));
            }
            Panel {
                title: format!("{name}: failure probability (dashed: Wilson 95 %)"),
                x_label: "road friction μ [-]".into(),
                y_label: "P(failure) [-]".into(),
                series,
                y_range: Some((-0.02, 1.02)),
                legend: Legend::UpperRight,
                ..Panel::default()
            }
        })
        .collect();
    Figure { title: "Robustness: plant-only dispersions".into(), columns: 2, panels, panel_size: (700, 380) }
}
