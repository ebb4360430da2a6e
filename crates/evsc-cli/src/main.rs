//! `evsc`: the command-line front end. Each subcommand lives in its own module of `cmd`.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "evsc",
    version,
    about = "Electric-vehicle stability control: models, simulation and reports"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parameter sets: show the effective one.
    #[command(subcommand)]
    Params(cmd::params::ParamsCommand),
    /// Tire curves of the paper's Fig. 1 (PNG, SVG and CSV) and the peak-friction table.
    TireCurves(cmd::tire_curves::Args),
    /// Run one scenario with one controller: time series, summary and plots.
    Simulate(cmd::simulate::Args),
    /// Run one scenario under several controllers: overlaid plots, radar chart, table.
    Compare(cmd::compare::Args),
    /// List the built-in scenarios.
    Scenarios(cmd::scenarios::Args),
    /// One scenario over a range of road friction, for several controllers, in parallel.
    Sweep(cmd::sweep::Args),
    /// A list of run specifications (JSON lines) in parallel: one result line per run.
    Batch(cmd::batch::Args),
    /// Monte Carlo over plant-only dispersions (mass, inertia, CG, tires, road μ, sensor offsets): each controller's failure probability per test with its Wilson 95 % interval, and against road friction
    Robustness(cmd::robustness::Args),
    /// The stability space of the paper's Fig. 2: slices, 3-D view, CSV and JSON.
    StabilitySpace(cmd::stability_space::Args),
    /// The standard ESC test battery for several controllers: scorecard, its picture, HTML report.
    Campaign(cmd::campaign::Args),
    /// Write the FMI 2.0 co-simulation FMU of the controller (or of the plant, with --plant), with the
    /// binaries of x86-64 Linux, x86-64 Windows and 64-bit ARM Linux.
    ExportFmu(cmd::export_fmu::Args),
    /// What an FMU is and the platforms it carries a binary for.
    FmuInfo(cmd::fmu_info::Args),
    /// Fit the controllers and the estimator to a car from manoeuvre logs (or drive a car through
    /// the manoeuvres the fit needs, with --drive).
    Calibrate(cmd::calibrate::Args),
    /// Do the controllers leave a healthy car alone? Step steers to 0.2, 0.4 and 0.6 g, the steady
    /// yaw rate against the uncontrolled car's (with --learn, after the online adaptation's drive).
    DoNoHarm(cmd::harm::Args),
    /// Benchmarks measured side by side in one run.
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
}

fn main() -> ExitCode {
    // A bug must still end in one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        // A closed stdout (`evsc … | head -1`): stop quietly as Unix tools do; whatever was
        // written to files is complete (every output is written atomically).
        let text = info.to_string();
        if text.contains("failed printing to stdout") && text.contains("Broken pipe") {
            std::process::exit(0);
        }
        eprintln!("error: internal error: {info} (please report this)");
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Params(c) => cmd::params::run(c),
        Command::TireCurves(a) => cmd::tire_curves::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Scenarios(a) => cmd::scenarios::run(a),
        Command::Sweep(a) => cmd::sweep::run(a),
        Command::Batch(a) => cmd::batch::run(a),
        Command::Robustness(a) => cmd::robustness::run(a),
        Command::StabilitySpace(a) => cmd::stability_space::run(a),
        Command::Campaign(a) => cmd::campaign::run(a),
        Command::ExportFmu(a) => cmd::export_fmu::run(a),
        Command::FmuInfo(a) => cmd::fmu_info::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::DoNoHarm(a) => cmd::harm::run(a),
        Command::Bench(c) => cmd::bench::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
