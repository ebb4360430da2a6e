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
    #[command(flatten)]
    params: ParamsArg,
}

static CANCEL: AtomicBool = AtomicBool::new(false);

pub fn run(a: Args) -> Result<()> {
    if a.show {
        print!("{}", Dispersions::show());
        return Ok(());
    }
    let known = evsc_campaign::controllers::available();
    anyhow::ensure!(!a.controllers.is_empty(), "--controllers is empty");
    for c in &a.controllers {
        anyhow::ensure!(known.contains(&c.as_str()), "unknown controller `{c}`; known: {}", known.join(", "));
    }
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
    let scenarios = robustness::prepare_scenarios(&d, &params, &scenario_dir)?;
    let mut specs = robustness::specs(&d, &params, name.as_deref(), &scenarios, &a.controllers);
    // The on/off switches as the keys they set, so that each run reads them as `--params` did.
    let switches = [("estimation.enabled", a.params.estimation), ("sensors.enabled", a.params.sensors)];
    for s in &mut specs {
        for (k, v) in switches {
            if let Some(v) = v {
                s.overrides.insert(k.into(), serde_json::json!(v == Switch::On));
            }
        }
    }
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
    let bar = progress_bar(specs.len() as u64, "robustness");
    let start = std::time::Instant::now();
    let records = run_all(&specs, threads, &|n| bar.set_position(n as u64), &CANCEL);
    let elapsed = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    // Interrupted: what finished is written, marked partial (the cancelled runs left out).
    let partial = CANCEL.load(Ordering::SeqCst);
    let records: Vec<_> = records.into_iter().filter(|r| r.error.as_deref() != Some("cancelled")).collect();
    let report = robustness::report(&d, &a.controllers, &records);
    let Some(run_dir) = run_dir else { unreachable!("a campaign without --write-specs has its folder") };
    let part = run_dir.path().to_path_buf();
    let (from, to) = (part.display().to_string(), run_dir.dest().display().to_string());
    let records: Vec<_> = records
        .into_iter()
        .map(|mut r| {
            if let Some(rest) = r.spec.scenario.strip_prefix(&from) {
                r.spec.scenario = format!("{to}{rest}");
            }
            r
        })
        .collect();
    let mut lines = Vec::new();
    for r in &records {
        serde_json::to_writer(&mut lines, r)?;
        lines.write_all(b"\n")?;
    }
    evsc_report::atomic::write(&part.join("results.jsonl"), &lines)?;
    let doc = serde_json::json!({
        "elapsed_s": elapsed, "runs": records.len(), "planned": specs.len(), "partial": partial, "report": &report,
    });
    evsc_report::atomic::write(
        &part.join("robustness.json"),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    figure(&report).save(&part.join("robustness")).context("cannot draw the failure probabilities")?;
    let svg = evsc_report::html::Figure::from_file(
        "Failure probability against road friction, a panel per test (dashed: Wilson 95 %)",
        &part.join("robustness.svg"),
    )?;
    evsc_report::atomic::write(
        &part.join("robustness.html"),
        page(
            &report,
            records.len(),
            elapsed,
            params.sensors.enabled || a.params.sensors == Some(Switch::On),
            svg,
        )
        .as_bytes(),
    )?;
    let dir = run_dir.finish()?;
    if partial {
        eprintln!(
            "interrupted: {} holds the {} of {} runs that finished (partial)",
            dir.display(),
            records.len(),
            specs.len()
        );
        std::process::exit(130);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    print_table(&report, records.len(), elapsed);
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
         ended in a fault. The interval is Wilson's, 95 %.\n\n{}",
        d.runs,
        d.seed,
        100.0 * s.mass,
        100.0 * s.yaw_inertia,
        100.0 * s.cg_height,
        100.0 * s.cg_position,
        100.0 * s.tire_peak,
        100.0 * s.tire_stiffness,
        apart(r).join("\n\n"),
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
