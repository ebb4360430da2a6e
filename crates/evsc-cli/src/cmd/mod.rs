//! One module per subcommand, plus the arguments they share.

pub mod params;
pub mod tire_curves;

use anyhow::Result;
use evsc_core::params::Params;
use std::path::PathBuf;

/// `--params FILE`, shared by every command that uses the parameter set.
#[derive(clap::Args, Debug, Clone)]
pub struct ParamsArg {
    /// TOML parameter file; keys left out keep their built-in defaults (see `evsc params show`).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
}

impl ParamsArg {
    pub fn load(&self) -> Result<Params> {
        Ok(evsc_config::load_params(self.params.as_deref())?)
    }
}

/// Checks a friction coefficient given on the command line.
pub fn check_mu(option: &str, mu: f64) -> Result<()> {
    let (lo, hi) = evsc_core::params::MU_RANGE;
    anyhow::ensure!(
        mu.is_finite() && (lo..=hi).contains(&mu),
        "{option} {mu} is outside the allowed range [{lo}, {hi}]"
    );
    Ok(())
}
