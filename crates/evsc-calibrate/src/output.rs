//! The calibration as a parameter file: only the identified keys, each with its interval as a
//! comment, over a `base` (the declared car they amend), so that `--params` takes it as it is.

use crate::fit::{Calibration, Estimate, Fitted};
use crate::log::Error;
use evsc_core::params::Params;
use evsc_sim::params::SimParams;

/// A value is written flagged when its 95 % interval is wider than this share of it.
pub const LOW_CONFIDENCE: f64 = 0.25;

/// One key the calibration sets, or why it does not.
#[derive(Clone, Debug, PartialEq)]
pub struct Key {
    pub key: &'static str,
    pub unit: &'static str,
    /// The identified value, or why it is not written.
    pub value: Result<Estimate, String>,
    pub low_confidence: bool,
    /// Identified and written as a comment only, not set (see [`ADVISORY`]).
    pub advisory: bool,
    /// What was written differs from what was identified, and why (see [`NEUTRAL_AT_MOST`]).
    pub note: Option<String>,
}

/// The references' understeer gradients: a car that oversteers (a negative gradient) gets the
/// neutral reference, 0, the range's end, with the identified value noted. A stability controller
/// does not ask for the yaw of an oversteering car: the neutral car's is as much as its
/// reference ever asks.
pub const NEUTRAL_AT_MOST: [&str; 2] = ["upper.reference_understeer", "esc.understeer_gradient"];

/// Keys identified but not set: with the LuGre tire's lateral scales at the car's measured
/// stiffness the NMPC's tuning (weights, the stability space's thresholds) no longer holds — on
/// `sports` controller A passes 13 of 22 battery tests with them and 18 without, on `compact` 21
/// against 22 (docs/calibration.md). Uncomment them to use them.
pub const ADVISORY: [&str; 2] = ["tire.lateral_scale_front", "tire.lateral_scale_rear"];

/// The keys, in the order written: each checked against its parameter range.
pub fn keys(cal: &Calibration) -> Vec<Key> {
    let ranges: Vec<_> = Params::default().fields().collect();
    let mk = |key: &'static str, unit: &'static str, f: &Fitted, absolute_ci: Option<f64>| {
        let mut note = None;
        // Confidence is that of what was identified, also where the neutral reference is written.
        let relative = f.as_ref().map_or(0.0, |e| e.relative());
        let f = f.clone().map(|e| {
            if NEUTRAL_AT_MOST.contains(&key) && e.value < 0.0 {
                note = Some(format!(
                    "identified {} {unit}: the car oversteers; the reference is neutral",
                    sig(e.value)
                ));
                Estimate { value: 0.0, ..e }
            } else {
                e
            }
        });
        let value = f.and_then(|e| match ranges.iter().find(|r| r.key == key) {
            Some(r) if !(r.min..=r.max).contains(&e.value) => Err(format!(
                "identified {} {unit} is outside the parameter's range {}–{} {unit}; not written",
                sig(e.value),
                r.min,
                r.max
            )),
            _ => Ok(e),
        });
        let low_confidence = value
            .as_ref()
            .is_ok_and(|e| absolute_ci.map_or(relative > LOW_CONFIDENCE, |limit| e.ci95 > limit));
        Key { key, unit, value, low_confidence, advisory: ADVISORY.contains(&key), note }
    };
    vec![
        mk("upper.reference_understeer", "rad/(m/s²)", &cal.understeer_linear, None),
        mk("upper.reference_understeer_speed", "rad·s²/m³", &cal.understeer_speed, Some(f64::INFINITY)),
        mk("upper.reference_understeer_cubic", "rad·s⁴/m³", &cal.understeer_cubic, Some(f64::INFINITY)),
        mk("esc.understeer_gradient", "rad/(m/s²)", &cal.understeer_ref, None),
        mk("tire.lateral_scale_front", "-", &cal.lateral_scale_front, None),
        mk("tire.lateral_scale_rear", "-", &cal.lateral_scale_rear, None),
        mk("estimation.roll_gradient", "rad/(m/s²)", &cal.roll_gradient, Some(0.002)),
        mk("estimation.steering_offset", "rad", &cal.steering_offset, Some(2e-4)),
        mk("estimation.tire_cornering_stiffness", "1/rad", &cal.estimator_stiffness, None),
        mk("estimation.tire_cornering_load", "-", &cal.estimator_load, Some(0.3)),
        mk("estimation.tire_relaxation_length", "m", &cal.relaxation_length, None),
    ]
}

/// Four significant digits.
pub fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// The parameter file's text. `base` is what `--params` named when the car was declared (a
/// built-in name or a file path); `logs` the logs' names, for the header.
pub fn to_toml(cal: &Calibration, base: &str, logs: &[String], report: &str) -> String {
    let mut out = String::new();
    out.push_str(
        "# evsc calibrate: the identified keys of a car, over the declared car they amend (`base`).\n",
    );
    out.push_str(&format!("# Logs: {}.\n", logs.join(", ")));
    out.push_str(&format!(
        "# Each value with its 95 % interval; the fit and its figures: {report} beside this file.\n"
    ));
    out.push_str(&format!("base = {}\n", toml::Value::String(base.to_string())));
    let keys = keys(cal);
    let mut section = "";
    let mut refused = Vec::new();
    for k in &keys {
        let (sec, name) = k.key.split_once('.').unwrap_or(("", k.key));
        match &k.value {
            Ok(e) => {
                if sec != section {
                    out.push_str(&format!("\n[{sec}]\n"));
                    section = sec;
                }
                let flag = match (&k.note, k.low_confidence) {
                    (Some(n), true) => format!("  LOW CONFIDENCE; {n}"),
                    (Some(n), false) => format!("; {n}"),
                    (None, true) => "  LOW CONFIDENCE".to_string(),
                    (None, false) => String::new(),
                };
                let flag = flag.as_str();
                let (lead, flag) = if k.advisory {
                    ("# ", format!("{flag}; identified, not set: the NMPC's tuning does not hold with it (docs/calibration.md)"))
                } else {
                    ("", flag.to_string())
                };
                out.push_str(&format!(
                    "{lead}{name} = {}  # ± {} {} (95 %), {} independent samples{flag}\n",
                    sig(e.value),
                    sig(e.ci95),
                    k.unit,
                    e.samples
                ));
            }
            Err(why) => refused.push(format!("# {}: {why}", k.key)),
        }
    }
    if understeer_identified(&keys) {
        out.push_str(
            "\n[online]\n# Calibrated: the controllers no longer adapt the car's handling while driving. Set true to\n\
             # follow load and tire changes from this calibration on.\nenabled = false\n",
        );
    }
    if !refused.is_empty() {
        out.push_str("\n# Not identified from these logs (the declared values hold):\n");
        for r in refused {
            out.push_str(&r);
            out.push('\n');
        }
    }
    out
}

/// A calibration that identified the understeer gradient switches the online adaptation off (it
/// is on by default, for cars without one).
fn understeer_identified(keys: &[Key]) -> bool {
    keys.iter().any(|k| k.key == "upper.reference_understeer" && k.value.is_ok() && !k.advisory)
}

/// `params` with the identified keys set: the controllers on this calibration, the plant as it
/// was. Refused keys keep their value.
pub fn apply(cal: &Calibration, params: &SimParams) -> Result<SimParams, Error> {
    let keys = keys(cal);
    let calibrated = understeer_identified(&keys);
    let edits: Vec<(String, toml::Value)> = keys
        .into_iter()
        .filter(|k| !k.advisory)
        .filter_map(|k| k.value.ok().map(|e| (k.key.to_string(), toml::Value::Float(e.value))))
        .chain(calibrated.then(|| ("online.enabled".to_string(), toml::Value::Boolean(false))))
        .collect();
    evsc_config::with_edits(params, &edits, "the calibration").map_err(|e| Error(e.to_string()))
}
