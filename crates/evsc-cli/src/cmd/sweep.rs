//! `evsc sweep`: one scenario over a range of road friction, for several controllers, in parallel.

use super::{
    catch_interrupts, check_mu, finish, make_controller, new_run_dir, progress_bar, stop_if_interrupted,
    ParamsArg,
};
use anyhow::{Context, Result};
use evsc_report::plot::{Figure, Legend, Panel, Series, PALETTE};
use evsc_sim::indices::{summarize, Summary};
use evsc_sim::runner;
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario (see `evsc scenarios`) or a scenario TOML file.
    scenario: String,
    /// Friction range FROM:TO:STEP (or a comma-separated list).
    #[arg(long, default_value = "0.3:0.9:0.05")]
    mu: String,
    /// Controllers, comma-separated (by default no control, B and A).
    #[arg(long, value_delimiter = ',', default_value = "off,fixed,adaptive")]
    controllers: Vec<String>,
    /// Parent directory of the sweep folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Print `{"scenario","rows":[summary,…],"failures":[{"controller","mu","reason"},…]}` instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    params: ParamsArg,
}

/// The friction values of `FROM:TO:STEP` or `a,b,c`.
pub fn parse_mu(text: &str) -> Result<Vec<f64>> {
    let bad = || anyhow::anyhow!("--mu {text} is neither FROM:TO:STEP nor a comma-separated list of numbers");
    let values: Vec<f64> = if text.contains(':') {
        let p: Vec<f64> =
            text.split(':').map(|s| s.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
        anyhow::ensure!(p.len() == 3, bad());
        anyhow::ensure!(p[2] > 0.0 && p[2].is_finite(), "--mu {text}: STEP must be positive");
        anyhow::ensure!(p[1] >= p[0], "--mu {text}: TO must not be below FROM");
        let n = ((p[1] - p[0]) / p[2] + 1e-9).floor() as usize;
        anyhow::ensure!(n <= 1000, "--mu {text} gives more than 1000 values");
        (0..=n).map(|k| ((p[0] + k as f64 * p[2]) * 1e9).round() / 1e9).collect()
    } else {
        text.split(',').map(|s| s.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?
    };
    for &mu in &values {
        check_mu("--mu", mu)?;
    }
    Ok(values)
}

pub fn run(a: Args) -> Result<()> {
    let params = a.params.load()?;
    super::warn_uncalibrated(&params, None);
    let scenario = evsc_sim::scenario::Scenario::resolve(&a.scenario)?;
    evsc_sim::params::check_run(&scenario, &params)?;
    let mus = parse_mu(&a.mu)?;
    let mut controllers: Vec<String> = Vec::new();
    for c in &a.controllers {
        make_controller(c, &params)?;
        if !controllers.contains(c) {
            controllers.push(c.clone());
        }
    }
    let jobs: Vec<(f64, String)> =
        mus.iter().flat_map(|&mu| controllers.iter().map(move |c| (mu, c.clone()))).collect();
    catch_interrupts();
    let bar = progress_bar(jobs.len() as u64, &format!("sweep {}", scenario.name));
    // An interrupt stops the process during the runs (nothing is written before they end).
    let results: Vec<Result<Summary, String>> = jobs
        .par_iter()
        .map(|(mu, c)| {
            stop_if_interrupted(None);
            let mut s = scenario.clone();
            s.road = s.road.with_mu(*mu);
            let mut ctl = make_controller(c, &params).map_err(|e| format!("{e:#}"))?;
            let out = runner::run(&s, &params, ctl.as_mut(), &mut |_| stop_if_interrupted(None));
            bar.inc(1);
            Ok(summarize(&out))
        })
        .collect();
    bar.finish_and_clear();
    stop_if_interrupted(None);
    // Which (controller, μ) failed and why; the failed runs stay out of the figure.
    let mut failures: Vec<serde_json::Value> = Vec::new();
    let mut all: Vec<Summary> = Vec::new();
    for ((mu, c), r) in jobs.iter().zip(results) {
        let why = match r {
            Ok(s) => {
                let why = s.failure.clone();
                all.push(s);
                why
            }
            Err(e) => Some(e),
        };
        if let Some(reason) = why {
            failures.push(json!({ "controller": c, "mu": mu, "reason": reason }));
        }
    }
    let rows: Vec<&Summary> = all.iter().filter(|r| r.failure.is_none()).collect();

    // Written as `.sweep-<name>-NNN.part`, renamed when complete; an interrupt removes it.
    let run_dir = new_run_dir(&a.out, &format!("sweep-{}", evsc_campaign::slug(&scenario.name)))?;
    let part = run_dir.path();
    let doc = json!({ "scenario": scenario.name, "rows": all, "failures": failures });
    evsc_report::run::write_json(&doc, &part.join("summary.json"))?;
    stop_if_interrupted(Some(&run_dir));
    let by = |f: &dyn Fn(&Summary) -> f64| -> Vec<Series> {
        controllers
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let pts = rows.iter().filter(|r| &r.controller == c).map(|r| (r.mu, f(r))).collect();
                Series::solid(c.clone(), PALETTE[k % 10], pts)
            })
            .collect()
    };
    let panel = |title: &str, y: &str, f: &dyn Fn(&Summary) -> f64| Panel {
        title: title.into(),
        x_label: "road friction μ [-]".into(),
        y_label: y.into(),
        series: by(f),
        legend: Legend::UpperRight,
        ..Panel::default()
    };
    let outcome = |r: &Summary| {
        if r.spun {
            0.0
        } else if r.completed && r.cone_hits == 0 {
            2.0
        } else {
            1.0
        }
    };
    let mut first =
        panel("Outcome: 2 clean, 1 completed with cones or incomplete, 0 spun", "outcome", &outcome);
    first.y_range = Some((-0.2, 2.2));
    let panels = vec![
        first,
        panel("Cones hit", "cones", &|r| r.cone_hits as f64),
        panel("Pγ (yaw-rate tracking)", "RMS γ − γref [rad/s]", &|r| r.indices.p_gamma),
        panel("PVy (lateral drift)", "∫|Vy| dt [m]", &|r| r.indices.p_vy),
        panel("PT (additional-torque work)", "[J]", &|r| r.indices.p_t),
        panel("Pκ (slip beyond 0.1)", "[s]", &|r| r.indices.p_kappa),
    ];
    let fig = Figure {
        title: format!("{} over road friction", scenario.name),
        columns: 2,
        panels,
        panel_size: (700, 380),
    };
    fig.save(&part.join("sweep")).context("cannot draw the sweep")?;
    let dir = finish(run_dir)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{:<10} {:>5} {:>9} {:>6} {:>5} {:>9} {:>8}",
            "controller", "mu", "completed", "spun", "cones", "Pγ", "PVy"
        );
        for r in &all {
            if r.failure.is_some() {
                println!("{:<10} {:>5.2} {:>9}", r.controller, r.mu, "FAILED");
                continue;
            }
            println!(
                "{:<10} {:>5.2} {:>9} {:>6} {:>5} {:>9.4} {:>8.3}",
                r.controller, r.mu, r.completed, r.spun, r.cone_hits, r.indices.p_gamma, r.indices.p_vy
            );
        }
        println!("Wrote {}", dir.display());
    }
    if !failures.is_empty() {
        for f in &failures {
            eprintln!(
                "failed: {} at μ = {}: {}",
                f["controller"].as_str().unwrap_or(""),
                f["mu"],
                f["reason"].as_str().unwrap_or("")
            );
        }
        anyhow::bail!(
            "{} of {} sweep runs failed (listed above, and under \"failures\" in {}); the figure shows the {} that finished",
            failures.len(),
            jobs.len(),
            dir.join("summary.json").display(),
            rows.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_mu;

    #[test]
    fn ranges_and_lists() {
        assert_eq!(parse_mu("0.3:0.5:0.1").unwrap(), vec![0.3, 0.4, 0.5]);
        assert_eq!(parse_mu("0.4,0.8").unwrap(), vec![0.4, 0.8]);
        assert!(parse_mu("0.5:0.3:0.1").is_err());
        assert!(parse_mu("0.3:0.9").is_err());
        assert!(parse_mu("2,3").is_err());
        assert!(parse_mu("a:b:c").is_err());
    }
}
