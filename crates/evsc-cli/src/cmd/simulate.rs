//! `evsc simulate`: one scenario, one controller.

use super::{
    catch_interrupts, finish, make_controller, new_run_dir, progress_bar, stop_if_interrupted, RunArgs,
};
use anyhow::Result;
use evsc_sim::indices::{summarize, Summary};
use evsc_sim::runner::{self, RunOutput};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario (see `evsc scenarios`) or a scenario TOML file.
    scenario: String,
    /// Stability controller.
    #[arg(long, default_value = "off")]
    controller: String,
    #[command(flatten)]
    run: RunArgs,
}

/// Runs one scenario with one controller, with a progress bar. An interrupt (see
/// [`catch_interrupts`]) stops the process during the run: nothing has been written then.
pub fn run_one(
    scenario: &evsc_sim::scenario::Scenario,
    params: &evsc_sim::params::SimParams,
    controller: &str,
) -> Result<RunOutput> {
    let mut c = make_controller(controller, params)?;
    let bar = progress_bar(1000, &format!("{} / {controller}", scenario.name));
    let out = runner::run(scenario, params, c.as_mut(), &mut |f| {
        stop_if_interrupted(None);
        bar.set_position((f * 1000.0) as u64)
    });
    bar.finish_and_clear();
    Ok(out)
}

/// One line per figure of a summary, for the terminal.
pub fn print_table(rows: &[Summary]) {
    println!(
        "{:<12} {:>9} {:>6} {:>5} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8} {:>7} {:>6}",
        "controller",
        "completed",
        "spun",
        "cones",
        "Pγ rad/s",
        "PVy m",
        "PT J",
        "Pκ s",
        "max|β| °",
        "max|Vy|",
        "max|κ|",
        "RTF"
    );
    for s in rows {
        println!(
            "{:<12} {:>9} {:>6} {:>5} {:>9.4} {:>8.3} {:>9.1} {:>8.4} {:>9.2} {:>8.3} {:>7.3} {:>6.0}",
            s.controller,
            s.completed,
            s.spun,
            s.cone_hits,
            s.indices.p_gamma,
            s.indices.p_vy,
            s.indices.p_t,
            s.indices.p_kappa,
            s.max_abs_beta_deg,
            s.max_abs_vy_mps,
            s.max_abs_slip,
            s.realtime_factor
        );
    }
    // Why a run did not complete, in words.
    for s in rows.iter().filter(|s| !s.completed) {
        if let Some(f) = &s.failure {
            println!("  {}: {f}", s.controller);
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let (scenario, params) = a.run.resolve(&a.scenario)?;
    // Refuse a bad controller name before anything is written.
    make_controller(&a.controller, &params)?;
    catch_interrupts();
    let out = run_one(&scenario, &params, &a.controller)?;
    stop_if_interrupted(None);
    let summary = summarize(&out);
    // Written as `.<stem>-NNN.part`, renamed when complete; an interrupt removes it.
    let run_dir =
        new_run_dir(&a.run.out, &format!("{}-{}", evsc_campaign::slug(&scenario.name), a.controller))?;
    let part = run_dir.path();
    let mut files = vec![evsc_report::run::write_timeseries(&out, &part.join("timeseries.csv"))?];
    stop_if_interrupted(Some(&run_dir));
    files.push(evsc_report::run::write_json(&summary, &part.join("summary.json"))?);
    files.push(evsc_report::atomic::write(&part.join("scenario.toml"), scenario.to_toml().as_bytes())?);
    stop_if_interrupted(Some(&run_dir));
    files.extend(evsc_report::run::plot_run(&out, &part.join("run"))?);
    let dir = finish(run_dir)?;
    if a.run.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{} — {} — μ = {} — {:.2} s simulated",
            scenario.name, scenario.description, out.mu, out.sim_time
        );
        print_table(std::slice::from_ref(&summary));
        println!("Wrote {} ({} files)", dir.display(), files.len());
    }
    if let Some(f) = &out.failure {
        anyhow::bail!("{f} in {}", dir.display());
    }
    Ok(())
}
