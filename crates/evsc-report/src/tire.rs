//! The tire figure (paper Fig. 1): longitudinal force against slip ratio at several speeds, and
//! lateral force against slip angle for several longitudinal accelerations, the combined-slip LuGre
//! model beside the modified model (5), one row per friction coefficient.

use crate::csv::{Cell, CsvWriter};
use crate::plot::{Figure, Legend, Panel, Series, PALETTE};
use anyhow::Result;
use evsc_core::params::Params;
use evsc_core::tire::{
    braking_peak, lateral_peak, longitudinal_peak, lugre_at_slip, modified_lateral, stiffness_per_load,
};
use evsc_core::vehicle::loads::wheel_loads;
use evsc_core::G;
use std::path::{Path, PathBuf};

/// Speeds of the longitudinal curves and of the peak table [km/h].
pub const SPEEDS_KMH: [f64; 3] = [30.0, 60.0, 83.0];
/// Speed of the lateral curves [km/h].
pub const LATERAL_SPEED_KMH: f64 = 60.0;
/// Longitudinal accelerations of the lateral curves, as fractions of μg.
pub const AX_FRACTIONS: [f64; 4] = [0.0, 0.2, 0.4, 0.6];

/// Peak figures of one (μ, speed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    pub mu: f64,
    pub vx_mps: f64,
    /// Driving peak Fx/Fz and the slip ratio at it.
    pub drive_ratio: f64,
    pub drive_kappa: f64,
    /// Braking peak −Fx/Fz and the (negative) slip ratio at it.
    pub brake_ratio: f64,
    pub brake_kappa: f64,
    /// Lateral peak |Fy|/Fz and the slip angle at it [rad].
    pub lateral_ratio: f64,
    pub lateral_alpha: f64,
    /// Locked-wheel (κ = −1) friction −Fx/Fz.
    pub locked_ratio: f64,
    /// Small-slip cornering stiffness per unit load [1/rad].
    pub stiffness: f64,
}

pub fn peaks(p: &Params, mus: &[f64]) -> Vec<Peak> {
    let t = &p.tire;
    let mut out = Vec::new();
    for &mu in mus {
        for kmh in SPEEDS_KMH {
            let vx = kmh / 3.6;
            let (dk, dr) = longitudinal_peak(t, mu, vx);
            let (bk, br) = braking_peak(t, mu, vx);
            let (la, lr) = lateral_peak(t, mu, vx);
            out.push(Peak {
                mu,
                vx_mps: vx,
                drive_ratio: dr,
                drive_kappa: dk,
                brake_ratio: br,
                brake_kappa: bk,
                lateral_ratio: lr,
                lateral_alpha: la,
                locked_ratio: -lugre_at_slip(t, mu, 1.0, vx, -1.0, 0.0).fx,
                stiffness: stiffness_per_load(t, vx),
            });
        }
    }
    out
}

/// Slip ratio at which the combined-slip LuGre tire carries longitudinal force `fx` at slip angle
/// `alpha`, searched on the rising side of the curve; `None` when the tire cannot carry it.
fn kappa_for_fx(p: &Params, mu: f64, fz: f64, vx: f64, alpha: f64, fx: f64) -> Option<f64> {
    let t = &p.tire;
    let f = |k: f64| lugre_at_slip(t, mu, fz, vx, k, alpha).fx;
    let (kpeak, fpeak) = evsc_core::math::maximize(f, 0.0, 1.0, 200);
    if fx > fpeak {
        return None;
    }
    let (mut lo, mut hi) = (0.0, kpeak);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < fx {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Writes `tire_curves.{png,svg}`, `tire_longitudinal.csv`, `tire_lateral.csv` and
/// `tire_peaks.csv` into `dir`; returns the files written.
pub fn write_tire_curves(p: &Params, mus: &[f64], dir: &Path) -> Result<Vec<PathBuf>> {
    let t = &p.tire;
    let v = &p.vehicle;
    let mut files = Vec::new();
    let mut panels = Vec::new();

    let mut lon =
        CsvWriter::create(&dir.join("tire_longitudinal.csv"), &["mu", "vx_mps", "kappa", "fz_n", "fx_n"])?;
    let mut lat = CsvWriter::create(
        &dir.join("tire_lateral.csv"),
        &["mu", "vx_mps", "ax_mps2", "model", "alpha_rad", "kappa", "fz_n", "fx_n", "fy_n"],
    )?;
    // Front-left wheel: static load for the longitudinal curves, with load transfer for the lateral.
    let fz0 = wheel_loads(v, 0.0, 0.0)[0];
    for &mu in mus {
        let mut lon_series = Vec::new();
        for (i, kmh) in SPEEDS_KMH.into_iter().enumerate() {
            let vx = kmh / 3.6;
            let mut pts = Vec::new();
            for j in -200..=200 {
                let kappa = j as f64 * 0.005;
                let fx = lugre_at_slip(t, mu, fz0, vx, kappa, 0.0).fx;
                lon.nums(&[mu, vx, kappa, fz0, fx])?;
                pts.push((kappa, fx));
            }
            lon_series.push(Series::solid(format!("{kmh:.0} km/h"), PALETTE[i], pts));
        }
        panels.push(Panel {
            title: format!("Longitudinal force, mu = {mu}, Fz = {fz0:.0} N"),
            x_label: "slip ratio κ [-]".into(),
            y_label: "Fx [N]".into(),
            series: lon_series,
            hlines: vec![(mu * fz0, "±μ Fz".into()), (-mu * fz0, String::new())],
            y_range: None,
            legend: Legend::LowerRight,
        });

        let vx = LATERAL_SPEED_KMH / 3.6;
        let mut lat_series = Vec::new();
        for (i, frac) in AX_FRACTIONS.into_iter().enumerate() {
            let ax = frac * mu * G;
            let fz = wheel_loads(v, ax, 0.0)[0];
            let fx = v.mass * ax / 4.0;
            let (mut lug, mut modi) = (Vec::new(), Vec::new());
            for j in 0..=150 {
                let alpha = -(j as f64) * 0.002; // leftward force, plotted as magnitudes
                let deg = -alpha.to_degrees();
                let fy_mod = modified_lateral(t, mu, fz, fx, -vx * alpha, vx);
                lat.row(&[
                    mu.into(),
                    vx.into(),
                    ax.into(),
                    "modified".into(),
                    alpha.into(),
                    Cell::Text(""),
                    fz.into(),
                    fx.into(),
                    fy_mod.into(),
                ])?;
                modi.push((deg, fy_mod));
                if let Some(kappa) = kappa_for_fx(p, mu, fz, vx, alpha, fx) {
                    let f = lugre_at_slip(t, mu, fz, vx, kappa, alpha);
                    lat.row(&[
                        mu.into(),
                        vx.into(),
                        ax.into(),
                        "lugre".into(),
                        alpha.into(),
                        kappa.into(),
                        fz.into(),
                        f.fx.into(),
                        f.fy.into(),
                    ])?;
                    lug.push((deg, f.fy));
                }
            }
            lat_series.push(Series::solid(format!("Ax = {ax:.2} m/s²"), PALETTE[i], lug));
            lat_series.push(Series::dashed("", PALETTE[i], modi));
        }
        panels.push(Panel {
            title: format!(
                "Lateral force, {LATERAL_SPEED_KMH:.0} km/h, mu = {mu}: LuGre solid, modified (5) dashed"
            ),
            x_label: "slip angle −α [deg]".into(),
            y_label: "Fy [N]".into(),
            series: lat_series,
            hlines: vec![],
            y_range: None,
            legend: Legend::LowerRight,
        });
    }
    files.push(lon.finish()?);
    files.push(lat.finish()?);

    let mut pk = CsvWriter::create(
        &dir.join("tire_peaks.csv"),
        &[
            "mu",
            "vx_mps",
            "drive_peak_ratio",
            "drive_peak_kappa",
            "brake_peak_ratio",
            "brake_peak_kappa",
            "lateral_peak_ratio",
            "lateral_peak_alpha_rad",
            "locked_ratio",
            "cornering_stiffness_per_load",
        ],
    )?;
    for r in peaks(p, mus) {
        pk.nums(&[
            r.mu,
            r.vx_mps,
            r.drive_ratio,
            r.drive_kappa,
            r.brake_ratio,
            r.brake_kappa,
            r.lateral_ratio,
            r.lateral_alpha,
            r.locked_ratio,
            r.stiffness,
        ])?;
    }
    files.push(pk.finish()?);

    let fig = Figure {
        title: "Tire forces of the LuGre and the modified models (paper Fig. 1)".into(),
        columns: 2,
        panels,
        panel_size: (720, 480),
    };
    files.extend(fig.save(&dir.join("tire_curves"))?);
    Ok(files)
}
