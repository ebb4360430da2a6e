//! `evsc tire-curves`.

use super::{catch_interrupts, check_mu, stop_if_interrupted, ParamsArg};
use anyhow::{Context, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Friction coefficients, one row of plots each.
    #[arg(long, value_delimiter = ',', default_value = "0.35,0.85", allow_hyphen_values = true)]
    mu: Vec<f64>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/tire-curves")]
    out: PathBuf,
    #[command(flatten)]
    params: ParamsArg,
}

pub fn run(a: Args) -> Result<()> {
    let p = a.params.load()?;
    for &mu in &a.mu {
        check_mu("--mu", mu)?;
    }
    // `--out` is a plain folder (not numbered) whose files are each written atomically; an
    // interrupt is honoured after writing them, never in the middle (no temporaries left).
    catch_interrupts();
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let p = p.core();
    let files = evsc_report::tire::write_tire_curves(&p, &a.mu, &a.out)?;
    stop_if_interrupted(None);
    println!("Peak friction of the LuGre tire, pure slip, as force over vertical load (Fx/Fz, |Fy|/Fz):");
    println!("  mu    speed    drive peak   at kappa   brake peak   at kappa   lateral peak   at alpha     locked   C_alpha/Fz");
    for r in evsc_report::tire::peaks(&p, &a.mu) {
        println!(
            "  {:<5} {:>3.0} km/h   {:>6.3}       {:>6.3}     {:>6.3}       {:>6.3}     {:>6.3}         {:>5.2} deg  {:>6.3}   {:>5.1} /rad",
            r.mu,
            r.vx_mps * 3.6,
            r.drive_ratio,
            r.drive_kappa,
            r.brake_ratio,
            r.brake_kappa,
            r.lateral_ratio,
            r.lateral_alpha.to_degrees(),
            r.locked_ratio,
            r.stiffness
        );
    }
    println!("Wrote:");
    for f in files {
        println!("  {}", f.display());
    }
    Ok(())
}
