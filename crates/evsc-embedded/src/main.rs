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
    /// Print the f32 controller's differences from the f64 one on the recording, step by step
    /// (CSV), and stop.
    #[arg(long)]
    f32_trace: bool,
    /// Run the test battery (default, true states) with the f32 controller A beside the f64 one,
    /// print the judged tests of each, and stop.
    #[arg(long)]
    f32_battery: bool,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if args.f32_trace {
        let ms = evsc_embedded::record()?;
        println!("step,t_s,dxi,dlimit_f,dlimit_r,dundersteer,dyaw_rate_ref,dslip_fl,dslip_fr,dslip_rl,dslip_rr,dt_fl,dt_fr,dt_rl,dt_rr,status64,status32");
        for (i, s) in evsc_embedded::single::trace(&ms)?.iter().enumerate() {
            let f = |x: f64| format!("{x:.3e}");
            println!(
                "{i},{:.2},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                s.t,
                f(s.xi),
                f(s.limits[0]),
                f(s.limits[1]),
                f(s.understeer),
                f(s.yaw_rate_ref),
                f(s.slip_ref[0]),
                f(s.slip_ref[1]),
                f(s.slip_ref[2]),
                f(s.slip_ref[3]),
                f(s.torque[0]),
                f(s.torque[1]),
                f(s.torque[2]),
                f(s.torque[3]),
                s.status.0,
                s.status.1
            );
        }
        return Ok(());
    }
    if args.f32_battery {
        print!("{}", evsc_embedded::single::battery_report()?);
        return Ok(());
    }
    let mut m =
        evsc_embedded::measure_with(&evsc_embedded::Capacity::ALL, &evsc_embedded::precision::variants())?;
    if args.write.is_some() {
        let trace = evsc_embedded::single::trace(&m.measurements)?;
        m.f32_host = Some((trace, evsc_embedded::single::battery_report()?));
    }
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
