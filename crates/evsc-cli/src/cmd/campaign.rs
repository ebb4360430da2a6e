//! `evsc campaign`: the standard ESC test battery for several controllers, with a scorecard.

use super::{progress_bar, ParamsArg};
use anyhow::Result;
use evsc_campaign::spec::{Campaign, BUILTIN};
use evsc_report::scorecard::{Scorecard, Verdict};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in campaign (`default`, `smoke`) or a campaign TOML file.
    #[arg(default_value = "default")]
    campaign: String,
    /// Controllers, comma-separated, replacing the campaign's.
    #[arg(long, value_delimiter = ',')]
    controllers: Option<Vec<String>>,
    #[command(flatten)]
    params: ParamsArg,
    /// Run the battery on each of these cars: built-in cars (compact, suv, van, sports) or
    /// parameter files, comma-separated; the plant on each car, the controllers calibrated to it
    /// (`evsc calibrate` on its standard manoeuvres, realistic sensors; see --declared). Writes `campaign-cars-NNN` with a folder per car and the car × controller summary.
    /// Takes the place of --params (--sensors and --estimation apply to every car).
    #[arg(long, value_delimiter = ',', value_name = "CAR,…", conflicts_with = "params")]
    cars: Option<Vec<String>>,
    /// With --cars: run the controllers on each file's own calibration instead of calibrating them
    /// to each car first (`evsc calibrate` on the car's standard manoeuvres, its sensors realistic).
    #[arg(long, requires = "cars")]
    declared: bool,
    /// Parent directory of the campaign folder (a new `campaign-NNN` every time).
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Print the scorecard JSON to stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Besides every run's summary and scenario: `key` writes the time series of the runs the
    /// report shows, `all` every run's folder as `evsc simulate` writes it.
    #[arg(long, default_value = "key", value_parser = ["key", "all"])]
    runs: String,
    /// Print a built-in campaign's TOML (a starting point for your own file) and stop.
    #[arg(long, value_name = "NAME")]
    show: Option<String>,
}

static CANCEL: AtomicBool = AtomicBool::new(false);

pub fn run(a: Args) -> Result<()> {
    if let Some(name) = a.show {
        let text = Campaign::builtin_text(&name).ok_or_else(|| {
            anyhow::anyhow!(
                "unknown campaign `{name}`; built-in campaigns: {}",
                BUILTIN.map(|b| b.0).join(", ")
            )
        })?;
        print!("{text}");
        return Ok(());
    }
    // Everything is checked before anything runs.
    let params = a.params.load()?;
    let cars = match &a.cars {
        None => None,
        Some(names) => Some(
            names
                .iter()
                .map(|n| {
                    let arg = ParamsArg { params: Some(PathBuf::from(n)), ..a.params.clone() };
                    let params = arg.load().map_err(|e| anyhow::anyhow!("--cars {n}: {e:#}"))?;
                    let name = std::path::Path::new(n)
                        .file_stem()
                        .map_or(n.clone(), |s| s.to_string_lossy().into_owned());
                    if a.declared {
                        Ok(evsc_campaign::cars::Car { name, params })
                    } else {
                        evsc_campaign::cars::Car::calibrated(name, &params)
                    }
                })
                .collect::<Result<Vec<_>>>()?,
        ),
    };
    // What runs: each car as calibrated, or the one set.
    match &cars {
        Some(cars) => cars.iter().for_each(|c| super::warn_uncalibrated(&c.params, Some(&c.name))),
        None => super::warn_uncalibrated(&params, None),
    }
    let mut campaign = Campaign::resolve(&a.campaign)?;
    if let Some(c) = a.controllers {
        campaign = campaign.with_controllers(c, "--controllers")?;
    }
    // First Ctrl-C (or SIGTERM): finish the runs under way, write the partial scorecard; a second
    // one quits, leaving the unfinished folder under its hidden `.campaign-NNN.part` name.
    let _ = ctrlc::set_handler(|| {
        if CANCEL.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupted again: stopping now");
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing the runs under way, then writing the partial scorecard");
    });
    let bar = progress_bar(1, &format!("campaign {}", campaign.name));
    let progress = |done: usize, total: usize| {
        bar.set_length(total.max(done) as u64);
        bar.set_position(done as u64);
    };
    let opts = evsc_campaign::Options {
        out: a.out,
        runs: if a.runs == "all" { evsc_campaign::Runs::All } else { evsc_campaign::Runs::Key },
    };
    if let Some(names) = &cars {
        let outcome = evsc_campaign::cars::run_cars(&campaign, names, &opts, &progress, &CANCEL)?;
        bar.finish_and_clear();
        let sc = &outcome.scorecard;
        if a.json {
            println!("{}", serde_json::to_string_pretty(sc)?);
        } else {
            print_scorecard(&sc.summary);
            println!(
                "Wrote {} (a folder per car, scorecard.json, summary.png/.svg, report.html)",
                outcome.dir.display()
            );
        }
        if sc.partial {
            eprintln!("interrupted: {} holds the partial scorecard", outcome.dir.display());
            std::process::exit(130);
        }
        let errors: usize =
            sc.summary.tests.iter().flat_map(|r| &r.cells).map(|c| c.figures["errors"] as usize).sum();
        if errors > 0 {
            anyhow::bail!(
                "{errors} cells could not be run; the scorecards in {} say why",
                outcome.dir.display()
            );
        }
        return Ok(());
    }
    let outcome = evsc_campaign::run(&campaign, &params, &opts, &progress, &CANCEL)?;
    bar.finish_and_clear();
    let sc = &outcome.scorecard;
    if a.json {
        println!("{}", serde_json::to_string_pretty(sc)?);
    } else {
        print_scorecard(sc);
        println!("Wrote {} (scorecard.json, scorecard.png/.svg, report.html)", outcome.dir.display());
    }
    if sc.partial {
        // Interrupted, like `simulate`, `compare` and `sweep`: one line, exit 130. The folder
        // got its final name once its (partial) scorecard was written.
        eprintln!("interrupted: {} holds the partial scorecard", outcome.dir.display());
        std::process::exit(130);
    }
    let errors: usize = sc.totals.iter().map(|t| t.error).sum();
    if errors > 0 {
        anyhow::bail!("{errors} cells could not be run; the scorecard in {} says why", outcome.dir.display());
    }
    Ok(())
}

fn mark(v: Verdict) -> &'static str {
    match v {
        Verdict::Pass => "PASS",
        Verdict::Fail => "FAIL",
        Verdict::Info => "    ",
        Verdict::Error => "ERR ",
        Verdict::NotRun => "--  ",
    }
}

/// The scorecard as a table: one line per test row, a column per controller.
pub fn print_scorecard(sc: &Scorecard) {
    const W: usize = 30;
    print!("{:<34}", format!("campaign {}{}", sc.campaign, if sc.partial { " (partial)" } else { "" }));
    for c in &sc.controllers {
        print!(" {c:<W$}");
    }
    println!();
    for row in &sc.tests {
        let mut id = row.id.clone();
        id.truncate(33);
        print!("{id:<34}");
        for cell in &row.cells {
            let mut k = cell.key_figure.clone();
            if k.chars().count() > W - 5 {
                k = k.chars().take(W - 6).collect::<String>() + "…";
            }
            print!(" {} {k:<w$}", mark(cell.verdict), w = W - 5);
        }
        println!();
    }
    print!("{:<34}", "passed (of judged)");
    for t in &sc.totals {
        print!(" {:<W$}", t.passed_text());
    }
    println!();
}
