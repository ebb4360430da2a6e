//! Reproduces the tire calibration of `docs/parameters.md`:
//! `cargo run --release -p evsc-core --example calibrate_tire`.
//!
//! Grid search over the Stribeck parameters (C1, C2, C3) at σ0/σ2 = 23, minimizing the larger of
//! |peak/μ − 1| at μ = 0.35 and 0.85 (60 km/h), subject to the slip at the peak at μ = 0.85 lying in
//! 10–15 % and the locked-wheel friction in 0.65–0.85 μ; then the least-squares decay ρ of (5).

use evsc_core::params::Tire;
use evsc_core::tire::{longitudinal_peak, lugre_at_slip};

fn main() {
    let base = Tire::default();
    let vx = 60.0 / 3.6;
    let mut best: Vec<(f64, Tire, f64, f64, f64)> = Vec::new();
    for c1 in (20..=90).map(|i| i as f64 * 0.05) {
        for c2 in (10..=24).map(|i| i as f64 * 0.05) {
            for c3 in [0.5, 0.7, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 6.0, 8.0, 12.0] {
                let t = Tire { stribeck_c1: c1, stribeck_c2: c2, stribeck_c3: c3, ..base };
                let (k85, f85) = longitudinal_peak(&t, 0.85, vx);
                let (_, f35) = longitudinal_peak(&t, 0.35, vx);
                let locked = -lugre_at_slip(&t, 0.85, 1.0, vx, -1.0, 0.0).fx / 0.85;
                if !(0.10..=0.15).contains(&k85) || !(0.65..=0.85).contains(&locked) {
                    continue;
                }
                let cost = (f85 / 0.85 - 1.0).abs().max((f35 / 0.35 - 1.0).abs());
                best.push((cost, t, f85 / 0.85, k85, f35 / 0.35));
            }
        }
    }
    best.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("best Stribeck sets (peak/mu at 60 km/h):");
    for (cost, t, p85, k85, p35) in best.iter().take(8) {
        println!(
            "  C1 {:.2} C2 {:.2} C3 {:<5} worst {:.3}  mu 0.85: {:.3} at kappa {:.3}  mu 0.35: {:.3}",
            t.stribeck_c1, t.stribeck_c2, t.stribeck_c3, cost, p85, k85, p35
        );
    }
    for mu in [0.35, 0.85] {
        let (mut sxx, mut sxr) = (0.0, 0.0);
        for ia in 1..=15 {
            let alpha = ia as f64 * 0.01;
            let fy0 = lugre_at_slip(&base, mu, 1.0, vx, 0.0, alpha).fy;
            for ik in -40..=40 {
                let f = lugre_at_slip(&base, mu, 1.0, vx, ik as f64 * 0.0025, alpha);
                let x = f.fx / mu;
                if x.abs() <= 0.9 {
                    sxx += x.powi(4);
                    sxr += x * x * (1.0 - f.fy / fy0);
                }
            }
        }
        println!("least-squares decay rho at mu {mu}: {:.3}", sxr / sxx);
    }
}
