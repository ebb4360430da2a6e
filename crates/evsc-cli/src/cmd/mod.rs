//! One module per subcommand, plus the arguments they share.

pub mod batch;
pub mod bench;
pub mod calibrate;
pub mod campaign;
pub mod compare;
pub mod export_fmu;
pub mod fmu_info;
pub mod harm;
pub mod params;
pub mod robustness;
pub mod scenarios;
pub mod simulate;
pub mod stability_space;
pub mod sweep;
pub mod tire_curves;

use anyhow::Result;
use evsc_core::control::Controller;
use evsc_sim::params::SimParams;
use evsc_sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// `--params FILE`, shared by every command that uses the parameter set.
#[derive(clap::Args, Debug, Clone)]
pub struct ParamsArg {
    /// TOML parameter file; keys left out keep their built-in defaults (see `evsc params show`).
    /// `paper` names the built-in set of the paper's controller exactly (a file of that name wins).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Run the controllers on the estimator's speed, sideslip and friction (`estimation.enabled`;
    /// on in the built-in `realistic` set).
    #[arg(long, value_name = "on|off")]
    pub estimation: Option<Switch>,
    /// Pass the plant's signals through the sensor models (`sensors.enabled`; on in `realistic`).
    #[arg(long, value_name = "on|off")]
    pub sensors: Option<Switch>,
}

/// `on` or `off`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switch {
    On,
    Off,
}

impl ParamsArg {
    pub fn load(&self) -> Result<SimParams> {
        let mut p = evsc_sim::params::load(self.params.as_deref())?;
        if let Some(s) = self.estimation {
            p.estimation.enabled = s == Switch::On;
        }
        if let Some(s) = self.sensors {
            p.sensors.enabled = s == Switch::On;
        }
        Ok(p)
    }
}

/// Says on stderr what the parameters that will run leave uncalibrated
/// ([`SimParams::calibration_warnings`]); `what` names them when a command runs several sets.
pub fn warn_uncalibrated(p: &SimParams, what: Option<&str>) {
    for w in p.calibration_warnings() {
        match what {
            Some(n) => eprintln!("warning: {n}: {w}"),
            None => eprintln!("warning: {w}"),
        }
    }
}

/// Checks a friction coefficient given on the command line.
pub fn check_mu(option: &str, mu: f64) -> Result<()> {
    evsc_campaign::batch::check_mu(option, mu)
}

/// A controller by name (see [`evsc_campaign::controllers::make`]).
pub fn make_controller(name: &str, p: &SimParams) -> Result<Box<dyn Controller + Send>> {
    Ok(evsc_campaign::controllers::make(name, p)?)
}

/// Overrides shared by `simulate` and `compare`.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Road friction for the whole road, replacing the scenario's (a split or patched road becomes uniform).
    #[arg(long, allow_negative_numbers = true)]
    pub mu: Option<f64>,
    /// Initial speed [km/h], replacing the scenario's.
    #[arg(long, value_name = "KMH", allow_negative_numbers = true)]
    pub speed: Option<f64>,
    #[command(flatten)]
    pub params: ParamsArg,
    /// Parent directory of the run folder (a new numbered folder is made in it for every run).
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,
    /// Print the summary JSON to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

impl RunArgs {
    /// The scenario with the command-line overrides applied, and the parameters.
    pub fn resolve(&self, scenario: &str) -> Result<(Scenario, SimParams)> {
        let params = self.params.load()?;
        warn_uncalibrated(&params, None);
        let names = evsc_campaign::batch::OptionNames { mu: "--mu", speed: "--speed" };
        let s = evsc_campaign::batch::setup(scenario, self.mu, self.speed, &params, names)?;
        Ok((s, params))
    }
}

pub use evsc_campaign::RunDir;

/// A new run folder `<parent>/<stem>-NNN`, numbered after the existing ones: runs never overwrite.
/// It is written as `.<stem>-NNN.part` and appears under its final name only when
/// [`finish`]ed; `stem` (user input: a scenario's name) is made a safe folder name, so the folder
/// stays inside `parent`.
pub fn new_run_dir(parent: &Path, stem: &str) -> Result<RunDir> {
    evsc_campaign::new_run_dir(parent, stem)
}

/// Set by the first SIGINT/SIGTERM (see [`catch_interrupts`]).
static CANCEL: AtomicBool = AtomicBool::new(false);

/// Ctrl-C (SIGINT, SIGTERM, SIGHUP) for `simulate`, `compare` and `sweep` (and `stability-space`,
/// `tire-curves`): the first one sets a flag that the command checks while it simulates (in the
/// progress callback, every 50 steps) and between the files it writes; it then stops, removes its
/// unfinished `.part` folder, says so in one line and exits with 130. No run folder exists while
/// runs are under way, so stopping there leaves nothing behind; a signal after the folder got its
/// final name is too late to matter and the command ends normally. A second signal exits at once
/// (which may leave a hidden `.part` folder, never a folder under a final name).
pub fn catch_interrupts() {
    let _ = ctrlc::set_handler(|| {
        if CANCEL.swap(true, Ordering::SeqCst) {
            eprintln!("\ninterrupted again: stopping now");
            std::process::exit(130);
        }
    });
}

/// Whether an interrupt arrived.
pub fn cancelled() -> bool {
    CANCEL.load(Ordering::SeqCst)
}

/// If an interrupt arrived: removes the unfinished folder `part` (if any), prints one line and
/// exits with 130. Safe to call from several threads at once: one of them exits.
pub fn stop_if_interrupted(part: Option<&RunDir>) {
    if !cancelled() {
        return;
    }
    static STOPPING: AtomicBool = AtomicBool::new(false);
    if STOPPING.swap(true, Ordering::SeqCst) {
        // Another thread is exiting the process.
        loop {
            std::thread::park();
        }
    }
    if let Some(d) = part {
        let _ = std::fs::remove_dir_all(d.path());
    }
    eprintln!("\ninterrupted: stopped; nothing unfinished was left behind (finished folders are kept)");
    std::process::exit(130);
}

/// Renames a finished run folder to its final name, unless an interrupt arrived first.
pub fn finish(dir: RunDir) -> Result<PathBuf> {
    stop_if_interrupted(Some(&dir));
    dir.finish()
}

/// A progress bar on stderr (drawn only on a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template("{msg:>18} [{bar:40}] {percent:>3}% {elapsed}")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(what.to_string());
    bar
}
