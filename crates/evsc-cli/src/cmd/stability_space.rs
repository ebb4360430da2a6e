//! `evsc stability-space`.

use super::{catch_interrupts, check_mu, stop_if_interrupted, ParamsArg};
use anyhow::{Context, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Longitudinal speed [km/h].
    #[arg(long, value_name = "KMH", default_value_t = 60.0, allow_negative_numbers = true)]
    vx: f64,
    /// Friction coefficient.
    #[arg(long, default_value_t = 0.85, allow_negative_numbers = true)]
    mu: f64,
    /// Longitudinal accelerations of the slices [m/s²].
    #[arg(long, value_delimiter = ',', default_value = "-4,-2,0,2,4", allow_hyphen_values = true)]
    ax: Vec<f64>,
    /// Output directory (created if missing).
    #[arg(long, default_value = "out/stability-space")]
    out: PathBuf,
    /// Print the slices as JSON instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    params: ParamsArg,
}

pub fn run(a: Args) -> Result<()> {
    let p = a.params.load()?.core();
    check_mu("--mu", a.mu)?;
    let vmin = p.stability.vx_min * 3.6;
    anyhow::ensure!(
        a.vx.is_finite() && a.vx >= vmin && a.vx <= 250.0,
        "--vx {} is outside the allowed range [{vmin}, 250] km/h (the index is not evaluated below stability.vx_min)",
        a.vx
    );
    for &ax in &a.ax {
        anyhow::ensure!(
            ax.is_finite() && ax.abs() <= 15.0,
            "--ax {ax} is outside the allowed range [-15, 15] m/s²"
        );
    }
    // `--out` is a plain folder (not numbered) whose files are each written atomically; an
    // interrupt is honoured before and after writing them, never in the middle (no temporaries
    // left, every file from this run or none).
    catch_interrupts();
    let r = evsc_report::stability::report(&p, a.vx / 3.6, a.mu, &a.ax);
    stop_if_interrupted(None);
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let files = evsc_report::stability::write(&p, &r, &a.out)?;
    stop_if_interrupted(None);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "Stability space at {:.0} km/h, μ = {} (areas in m/s·rad/s, extents as slip angles):",
        a.vx, a.mu
    );
    println!("  Ax m/s²    area  area Θin   Vy range m/s      γ range rad/s    oversteer  understeer");
    for s in &r.slices {
        println!(
            "  {:>6.2}  {:>6.3}   {:>6.3}   {:>6.3} … {:>5.3}   {:>6.3} … {:>5.3}   {:>6.2}°    {:>6.2}°",
            s.ax_mps2,
            s.area,
            s.area_in,
            s.vy_min,
            s.vy_max,
            s.gamma_min,
            s.gamma_max,
            s.oversteer_extent_rad.to_degrees(),
            s.understeer_extent_rad.to_degrees()
        );
    }
    println!("Wrote:");
    for f in files {
        println!("  {}", f.display());
    }
    Ok(())
}
