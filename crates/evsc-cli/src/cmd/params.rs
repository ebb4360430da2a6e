//! `evsc params show`.

use super::ParamsArg;
use anyhow::Result;

#[derive(clap::Subcommand)]
pub enum ParamsCommand {
    /// Print the effective parameter set as TOML (loads back unchanged with --params).
    Show(ParamsArg),
}

pub fn run(c: ParamsCommand) -> Result<()> {
    match c {
        ParamsCommand::Show(a) => {
            let p = a.load()?;
            println!("# evsc parameter set, SI units (docs/parameters.md explains every value).");
            println!(
                "# Save it, edit it, and pass it back with --params FILE; left-out keys keep their defaults."
            );
            print!("{}", evsc_config::to_toml(&p));
            Ok(())
        }
    }
}
