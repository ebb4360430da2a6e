//! `evsc scenarios`.

use anyhow::Result;
use evsc_sim::scenario::Scenario;

#[derive(clap::Args)]
pub struct Args {
    /// Print this scenario's TOML (a starting point for your own file).
    #[arg(long, value_name = "NAME")]
    show: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    if let Some(name) = a.show {
        let s = Scenario::resolve(&name)?;
        print!("{}", s.to_toml());
        return Ok(());
    }
    for name in Scenario::names() {
        if let Some(s) = Scenario::builtin(name) {
            println!("{name:<18} {}", s.description);
        }
    }
    Ok(())
}
