//! `evsc do-no-harm`: does a controller leave a healthy car alone? Step steers below the limit,
//! the steady yaw rate with each controller against the uncontrolled car's
//! (`evsc_campaign::harm`), optionally after the online adaptation's learning drive.

use super::ParamsArg;
use anyhow::{bail, Result};
use evsc_campaign::harm::{self, HarmRow, Learning};
use evsc_core::control::Controller;
use evsc_core::nmpc::Mode;

#[derive(clap::Args)]
pub struct Args {
    /// Controllers, comma-separated (`off` is the reference every row is divided by).
    #[arg(long, value_delimiter = ',', default_value = "fixed,adaptive,esc")]
    controllers: Vec<String>,
    /// First drive the NMPC controllers 60 s of mixed steering (a sine sweep to 0.3 g) so that
    /// their online adaptation learns the car, then run the step steers on what they learnt.
    #[arg(long)]
    learn: bool,
    #[command(flatten)]
    params: ParamsArg,
}

pub fn run(a: Args) -> Result<()> {
    let p = a.params.load()?;
    super::warn_uncalibrated(&p, None);
    let known = evsc_campaign::controllers::available();
    for c in &a.controllers {
        if !known.contains(&c.as_str()) {
            bail!("unknown controller `{c}`; known: {}", known.join(", "));
        }
    }
    let mode = |c: &str| match c {
        "fixed" => Some(Mode::Fixed),
        "adaptive" => Some(Mode::Adaptive),
        _ => None,
    };
    println!(
        "Step steers at {} km/h on μ {:.1}: steady yaw rate over the last second, against the uncontrolled car's (do-no-harm: within ±{:.0} %)",
        harm::SPEED_KMH,
        harm::MU,
        100.0 * harm::TOLERANCE
    );
    let mut columns: Vec<(String, Vec<HarmRow>)> = Vec::new();
    for c in &a.controllers {
        let learnt = match (a.learn, mode(c)) {
            (true, Some(m)) if p.online.enabled => {
                let (car, kus) = harm::learning_drive(&p, m)?;
                println!(
                    "  {c}: learning drive (60 s sine sweep 0.1–1 Hz to 0.3 g): understeer {:.6} → {kus:.6} rad/(m/s²) after {:.0} s in the linear range",
                    p.upper.understeer_at(harm::SPEED_KMH / 3.6),
                    car.excited_time()
                );
                Some(car)
            }
            (true, Some(_)) => {
                println!("  {c}: online.enabled = false: nothing to learn, the declared car");
                None
            }
            _ => None,
        };
        let rows = harm::do_no_harm(&p, &mut || -> Box<dyn Controller> {
            match (mode(c), learnt) {
                (Some(m), Some(l)) => harm::measured(&p, Learning::new(&p, m, Some(l))),
                _ => evsc_campaign::controllers::make(c, &p).expect("a known controller"),
            }
        })?;
        columns.push((c.clone(), rows));
    }
    let Some((_, first)) = columns.first() else { bail!("--controllers: none given") };
    print!("  {:<6} {:>10} {:>12}", "level", "handwheel", "off [rad/s]");
    for (c, _) in &columns {
        print!(" {c:>12}");
    }
    println!();
    let mut all = true;
    for (k, r) in first.iter().enumerate() {
        print!("  {:<6} {:>9.1}° {:>12.4}", format!("{} g", r.level_g), r.handwheel_deg, r.off);
        for (_, rows) in &columns {
            let x = &rows[k];
            all &= x.holds();
            let mark = if x.holds() { " " } else { "!" };
            print!(" {:>10.1} %{mark}", 100.0 * (x.ratio() - 1.0));
        }
        println!();
    }
    println!("{}", if all { "Every controller within the tolerance." } else { "! beyond the tolerance." });
    Ok(())
}
