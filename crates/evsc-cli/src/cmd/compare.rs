//! `evsc compare`: one scenario under several controllers.

use super::simulate::{print_table, run_one};
use super::{make_controller, new_run_dir, RunArgs};
use anyhow::Result;
use evsc_sim::indices::summarize;
use serde_json::json;

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario (see `evsc scenarios`) or a scenario TOML file.
    scenario: String,
    /// Controllers to compare, comma-separated (by default the paper's three: no control, B, A).
    #[arg(long, value_delimiter = ',', default_value = "off,fixed,adaptive")]
    controllers: Vec<String>,
    #[command(flatten)]
    run: RunArgs,
}

pub fn run(a: Args) -> Result<()> {
    let (scenario, params) = a.run.resolve(&a.scenario)?;
    // Each controller once, in the order given.
    let mut controllers: Vec<String> = Vec::new();
    for c in &a.controllers {
        make_controller(c, &params)?;
        if !controllers.contains(c) {
            controllers.push(c.clone());
        }
    }
    let outs = controllers.iter().map(|c| run_one(&scenario, &params, c)).collect::<Result<Vec<_>>>()?;
    let summaries: Vec<_> = outs.iter().map(summarize).collect();
    let dir = new_run_dir(&a.run.out, &format!("compare-{}", scenario.name))?;
    for o in &outs {
        evsc_report::run::write_timeseries(o, &dir.join(format!("timeseries-{}.csv", o.controller)))?;
    }
    let doc = json!({ "scenario": scenario.name, "runs": summaries });
    evsc_report::run::write_json(&doc, &dir.join("summary.json"))?;
    evsc_report::atomic::write(&dir.join("scenario.toml"), scenario.to_toml().as_bytes())?;
    let refs: Vec<_> = outs.iter().collect();
    evsc_report::run::plot_compare(&refs, &dir.join("compare"))?;
    evsc_report::run::plot_controllers(&refs, &dir.join("controllers"))?;
    evsc_report::run::plot_radar(&summaries, &dir.join("radar"))?;
    if a.run.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("{} — {} — μ = {}", scenario.name, scenario.description, outs[0].mu);
        print_table(&summaries);
        println!("Wrote {}", dir.display());
    }
    if let Some(o) = outs.iter().find(|o| o.failure.is_some()) {
        anyhow::bail!("{} ({}) in {}", o.failure.as_deref().unwrap_or(""), o.controller, dir.display());
    }
    Ok(())
}
