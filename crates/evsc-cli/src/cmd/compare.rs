//! `evsc compare`: one scenario under several controllers.

use super::simulate::{print_table, run_one};
use super::{catch_interrupts, finish, make_controller, new_run_dir, stop_if_interrupted, RunArgs};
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
    catch_interrupts();
    let outs = controllers.iter().map(|c| run_one(&scenario, &params, c)).collect::<Result<Vec<_>>>()?;
    stop_if_interrupted(None);
    let summaries: Vec<_> = outs.iter().map(summarize).collect();
    // Written as `.compare-<name>-NNN.part`, renamed when complete; an interrupt removes it.
    let run_dir = new_run_dir(&a.run.out, &format!("compare-{}", evsc_campaign::slug(&scenario.name)))?;
    let part = run_dir.path();
    for o in &outs {
        evsc_report::run::write_timeseries(o, &part.join(format!("timeseries-{}.csv", o.controller)))?;
        stop_if_interrupted(Some(&run_dir));
    }
    let doc = json!({ "scenario": scenario.name, "runs": summaries });
    evsc_report::run::write_json(&doc, &part.join("summary.json"))?;
    evsc_report::atomic::write(&part.join("scenario.toml"), scenario.to_toml().as_bytes())?;
    let refs: Vec<_> = outs.iter().collect();
    stop_if_interrupted(Some(&run_dir));
    evsc_report::run::plot_compare(&refs, &part.join("compare"))?;
    stop_if_interrupted(Some(&run_dir));
    evsc_report::run::plot_controllers(&refs, &part.join("controllers"))?;
    evsc_report::run::plot_radar(&summaries, &part.join("radar"))?;
    let dir = finish(run_dir)?;
    if a.run.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("{} — {} — μ = {}", scenario.name, scenario.description, outs[0].mu);
        print_table(&summaries);
        println!("Wrote {}", dir.display());
    }
    // Every failed run, not only the first.
    let failed: Vec<String> =
        outs.iter().filter_map(|o| o.failure.as_ref().map(|f| format!("{}: {f}", o.controller))).collect();
    if !failed.is_empty() {
        anyhow::bail!(
            "{} of {} runs failed ({}); what they gave is in {}",
            failed.len(),
            outs.len(),
            failed.join("; "),
            dir.display()
        );
    }
    Ok(())
}
