//! `evsc-embedded`: builds the firmware, runs it under QEMU, compares it with the host and
//! prints (or writes) `docs/embedded.md`.

use anyhow::{bail, Context as _, Result};
use clap::Parser;
use std::path::PathBuf;

/// Controller A on a Cortex-M7 under QEMU: equality with the host, size and cost.
#[derive(Parser)]
#[command(name = "evsc-embedded", about)]
struct Args {
    /// Write the report here (e.g. docs/embedded.md) instead of printing it.
    #[arg(long, value_name = "FILE")]
    write: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let m =
        evsc_embedded::measure_with(&evsc_embedded::Capacity::ALL, &evsc_embedded::precision::variants())?;
    let text = evsc_embedded::report(&m);
    match &args.write {
        Some(path) => {
            let tmp = path.with_extension("md.part");
            std::fs::write(&tmp, &text).with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
            eprintln!("Wrote {}", path.display());
        }
        None => print!("{text}"),
    }
    for b in &m.builds {
        let c = &b.comparison;
        if !c.bit_for_bit() {
            bail!(
                "the firmware's torques ({}) differ from the host's: {} of {} steps equal",
                b.capacity.name(),
                c.equal,
                c.steps
            );
        }
        if !b.sizes.soft_float.is_empty() {
            bail!(
                "the firmware ({}) has f64 soft-float helpers: {:?}",
                b.capacity.name(),
                b.sizes.soft_float
            );
        }
    }
    Ok(())
}
