//! The tests of the battery: how a campaign entry becomes scorecard rows, which runs a row needs,
//! and how their figures become criteria and a verdict.

use crate::spec::TestSpec;
use anyhow::{anyhow, Context, Result};
use evsc_report::scorecard::{Criterion, Relation};
use evsc_sim::indices::Summary;
use evsc_sim::params::SimParams;
use evsc_sim::scenario::Scenario;
use serde_json::Value;
use std::collections::BTreeMap;

/// Source named on the sanity criterion every test has (it is evsc's, not a standard's).
pub const SANITY: &str = "evsc: no spin, no fault";
/// Source of the relative "do no harm" criteria of the linear-range step steers.
pub const DO_NO_HARM: &str = "evsc: do no harm (against off)";
/// Step steers up to this lateral acceleration are judged against the uncontrolled car [g].
pub const DO_NO_HARM_MAX_G: f64 = 0.45;
/// Source of the wheel-slip and chatter criteria of every judged cell.
pub const QUALITY: &str = "evsc: wheels keep rolling, no chatter";
/// Longest time a wheel may run beyond |κ| = 0.2 at 15 km/h or more [s].
pub const WHEEL_SLIP_MAX_S: f64 = 0.1;
/// Largest share of the additional torques' power above 10 Hz. A period-2…4 torque oscillation
/// (25–50 Hz at 100 Hz control) whose amplitude is half the correction's holds 0.2 of the power;
/// a pure buzz holds ≈ 1 (docs/campaign.md).
pub const CHATTER_MAX: f64 = 0.2;
/// Source of the μ-split braking criteria.
pub const MU_SPLIT: &str = "evsc: μ-split braking (against esc)";
/// Largest sideslip in μ-split braking until standstill [°].
pub const MU_SPLIT_BETA_MAX_DEG: f64 = 5.0;
/// Largest μ-split stopping distance over `esc`'s [×].
pub const MU_SPLIT_DISTANCE_MAX: f64 = 1.10;

/// What a row runs.
#[derive(Clone, Debug)]
pub enum Plan {
    /// FMVSS 126 series in both directions at road friction `mu`; amplitudes as multiples of A
    /// (`None`: the standard's series); the 1.83 m criterion applies on the dry road only.
    Fmvss { mu: f64, amplitudes_a: Option<Vec<f64>>, lateral_applies: bool },
    /// ISO 3888-2 entry-speed search.
    Iso3888_2 { mu: f64, from_kmh: f64, to_kmh: f64 },
    /// One run per controller of this scenario.
    Single { scenario: Box<Scenario>, kind: Single },
}

/// How a single-run row is judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Single {
    Iso3888_1,
    StepSteer { do_no_harm: bool },
    BrakingInTurn,
    MuSplitBraking,
    MuSplitAccel,
    Scenario,
}

/// One scorecard row before it runs.
#[derive(Clone, Debug)]
pub struct Row {
    pub id: String,
    pub test: &'static str,
    pub title: String,
    pub conditions: String,
    pub mu: f64,
    /// What the key figure of each cell is.
    pub key_figure: String,
    pub plan: Plan,
}

fn fmt_mu(mu: f64) -> String {
    format!("{}", (mu * 1000.0).round() / 1000.0)
}

/// A built-in scenario with some of its TOML keys replaced (`a.b` paths; `None` removes a key),
/// read back and validated like a scenario file: what runs is exactly a file one could write.
pub fn builtin_with(name: &str, edits: &[(&str, Option<toml::Value>)]) -> Result<Scenario> {
    let text = evsc_sim::scenario::BUILTIN
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| anyhow!("the battery needs the built-in scenario `{name}`"))?;
    let mut table: toml::Table = toml::from_str(text).with_context(|| format!("built-in scenario {name}"))?;
    for (path, value) in edits {
        let mut parts: Vec<&str> = path.split('.').collect();
        let last = parts.pop().unwrap_or_default();
        let mut t = &mut table;
        for p in parts {
            t = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| anyhow!("{name}: `{p}` is not a table"))?;
        }
        match value {
            Some(v) => {
                t.insert(last.to_string(), v.clone());
            }
            None => {
                t.remove(last);
            }
        }
    }
    let text = toml::to_string(&table)?;
    Ok(evsc_config::from_toml_str::<Scenario>(&text, &format!("battery scenario from {name}"))?)
}

/// A uniform road of friction `mu`, as a scenario file writes it.
pub fn uniform(mu: f64) -> Option<toml::Value> {
    let mut t = toml::Table::new();
    t.insert("kind".into(), "uniform".into());
    t.insert("mu".into(), mu.into());
    Some(toml::Value::Table(t))
}

fn split(high: f64, low: f64) -> Option<toml::Value> {
    let mut t = toml::Table::new();
    t.insert("kind".into(), "split".into());
    t.insert("mu_left".into(), high.into());
    t.insert("mu_right".into(), low.into());
    t.insert("y_split".into(), 0.0.into());
    Some(toml::Value::Table(t))
}

fn v(x: f64) -> Option<toml::Value> {
    Some(x.into())
}

/// The rows of one campaign entry.
pub fn rows(spec: &TestSpec, params: &SimParams) -> Result<Vec<Row>> {
    let mut out = Vec::new();
    match spec {
        TestSpec::Fmvss126 { mu, amplitudes_a } => {
            for &m in mu {
                out.push(Row {
                    id: format!("fmvss126-mu{}", fmt_mu(m)),
                    test: "fmvss126",
                    title: "FMVSS 126 sine with dwell".into(),
                    conditions: format!("μ {}, 80 km/h coasting, both directions", fmt_mu(m)),
                    mu: m,
                    key_figure:
                        "largest yaw-rate ratio at 1.00 s / 1.75 s; smallest lateral displacement (≥ 5 A)"
                            .into(),
                    plan: Plan::Fmvss {
                        mu: m,
                        amplitudes_a: amplitudes_a.clone(),
                        lateral_applies: m >= 0.85,
                    },
                });
            }
        }
        TestSpec::Iso3888_2 { mu, speed_from_kmh, speed_to_kmh } => {
            for &m in mu {
                out.push(Row {
                    id: format!("iso3888-2-mu{}", fmt_mu(m)),
                    test: "iso3888-2",
                    title: "ISO 3888-2 obstacle avoidance".into(),
                    conditions: format!(
                        "μ {}, entry {speed_from_kmh}–{speed_to_kmh} km/h, throttle released at the entry gate",
                        fmt_mu(m)
                    ),
                    mu: m,
                    key_figure: "highest entry speed passed without a cone".into(),
                    plan: Plan::Iso3888_2 { mu: m, from_kmh: *speed_from_kmh, to_kmh: *speed_to_kmh },
                });
            }
        }
        TestSpec::Iso3888_1 { mu, speed_kmh } => {
            for &m in mu {
                let s =
                    builtin_with("iso3888-1", &[("road", uniform(m)), ("speed.initial_kmh", v(*speed_kmh))])?;
                out.push(Row {
                    id: format!("iso3888-1-mu{}-{speed_kmh}kmh", fmt_mu(m)),
                    test: "iso3888-1",
                    title: "ISO 3888-1 double lane change".into(),
                    conditions: format!("μ {}, {speed_kmh} km/h coasting from the entry gate", fmt_mu(m)),
                    mu: m,
                    key_figure: "cones hit".into(),
                    plan: Plan::Single { scenario: Box::new(s), kind: Single::Iso3888_1 },
                });
            }
        }
        TestSpec::StepSteer { mu, ay_g, near_limit, speed_kmh } => {
            for &m in mu {
                // Near the limit: a share of the uncontrolled car's lateral limit on this road;
                // the levels at or above it are left out (they are beyond the car or at the limit).
                let limit_g = evsc_sim::runner::lateral_limit(
                    &evsc_sim::road::Road::Uniform { mu: m },
                    params,
                    0.01,
                    *speed_kmh,
                ) / evsc_core::G;
                let near = (near_limit * limit_g * 100.0).floor() / 100.0;
                let top = if *near_limit > 0.0 { near } else { limit_g };
                let mut levels: Vec<f64> = ay_g.iter().copied().filter(|&a| a < top - 1e-9).collect();
                if *near_limit > 0.0 && near >= 0.01 {
                    levels.push(near);
                }
                for a in levels {
                    let s = builtin_with(
                        "step-steer",
                        &[
                            ("road", uniform(m)),
                            ("speed.initial_kmh", v(*speed_kmh)),
                            ("steering.angle_deg", None),
                            ("steering.ay_g", v(a)),
                        ],
                    )?;
                    out.push(Row {
                        id: format!("step-steer-mu{}-{a}g", fmt_mu(m)),
                        test: "step-steer",
                        title: "ISO 7401 step steer".into(),
                        conditions: format!("μ {}, {speed_kmh} km/h, {a} g", fmt_mu(m)),
                        mu: m,
                        key_figure: "yaw-rate gain, steady sideslip, yaw-rate response time".into(),
                        plan: Plan::Single {
                            scenario: Box::new(s),
                            kind: Single::StepSteer { do_no_harm: a <= DO_NO_HARM_MAX_G },
                        },
                    });
                }
            }
        }
        TestSpec::BrakingInTurn { mu, radius_m, ay_mps2, brake_mps2 } => {
            let kmh = (ay_mps2 * radius_m).sqrt() * 3.6;
            for &m in mu {
                for &b in brake_mps2 {
                    let s = builtin_with(
                        "braking-in-turn",
                        &[
                            ("road", uniform(m)),
                            ("speed.initial_kmh", v((kmh * 100.0).round() / 100.0)),
                            ("speed.ax", v(-b)),
                            ("steering.radius_m", v(*radius_m)),
                        ],
                    )?;
                    out.push(Row {
                        id: format!("braking-in-turn-mu{}-{ay_mps2}-{b}mps2", fmt_mu(m)),
                        test: "braking-in-turn",
                        title: "ISO 7975 braking in a turn".into(),
                        conditions: format!(
                            "μ {}, R {radius_m} m at {ay_mps2} m/s² ({kmh:.1} km/h), braking at {b} m/s²",
                            fmt_mu(m)
                        ),
                        mu: m,
                        key_figure: "yaw-rate and sideslip change 1 s after braking starts".into(),
                        plan: Plan::Single { scenario: Box::new(s), kind: Single::BrakingInTurn },
                    });
                }
            }
        }
        TestSpec::MuSplitBraking { mu_high, mu_low } | TestSpec::MuSplitAccel { mu_high, mu_low } => {
            let braking = matches!(spec, TestSpec::MuSplitBraking { .. });
            let (test, title, what, key, kind) = if braking {
                (
                    "mu-split-braking",
                    "ISO 14512 μ-split braking",
                    "−5 m/s² from 80 km/h",
                    "stopping distance",
                    Single::MuSplitBraking,
                )
            } else {
                (
                    "mu-split-accel",
                    "μ-split acceleration",
                    "full demand from 20 to 60 km/h",
                    "time to 60 km/h",
                    Single::MuSplitAccel,
                )
            };
            let s = builtin_with(test, &[("road", split(*mu_high, *mu_low))])?;
            let (hi, lo) = (fmt_mu(*mu_high), fmt_mu(*mu_low));
            out.push(Row {
                id: format!("{test}-{hi}-{lo}"),
                test,
                title: title.into(),
                conditions: format!("μ {hi} left / {lo} right, {what}, driver steering"),
                mu: *mu_low,
                key_figure: format!("{key}, largest sideslip, time with a wheel beyond 0.2 slip"),
                plan: Plan::Single { scenario: Box::new(s), kind },
            });
        }
        TestSpec::Scenario { scenario, mu } => {
            let base = Scenario::resolve(scenario)?;
            let variants: Vec<(Scenario, Option<f64>)> = if mu.is_empty() {
                vec![(base.clone(), None)]
            } else {
                mu.iter()
                    .map(|&m| {
                        let mut s = base.clone();
                        s.road = s.road.with_mu(m);
                        (s, Some(m))
                    })
                    .collect()
            };
            for (s, m) in variants {
                let nominal = s.road.nominal();
                out.push(Row {
                    id: match m {
                        Some(m) => format!("{}-mu{}", s.name, fmt_mu(m)),
                        None => s.name.clone(),
                    },
                    test: "scenario",
                    title: s.name.clone(),
                    conditions: format!("{} (μ {})", s.description, fmt_mu(nominal)),
                    mu: nominal,
                    key_figure: "Pγ, cones hit".into(),
                    plan: Plan::Single { scenario: Box::new(s), kind: Single::Scenario },
                });
            }
        }
    }
    Ok(out)
}

/// FMVSS 126's amplitudes [deg] for a given A: 1.5 A in steps of 0.5 A up to the final amplitude,
/// the greater of 6.5 A and 270°, or 300° where 6.5 A exceeds 300°.
pub fn fmvss_amplitudes(a_deg: f64) -> Vec<f64> {
    let six = 6.5 * a_deg;
    let last = if six > 300.0 { 300.0 } else { six.max(270.0) };
    let mut v = Vec::new();
    let mut k = 3.0; // multiples of 0.5 A
    while k * 0.5 * a_deg < last - 1e-9 && v.len() < 200 {
        v.push(k * 0.5 * a_deg);
        k += 1.0;
    }
    v.push(last);
    v
}

/// A maneuver figure of a summary.
pub fn fig(s: &Summary, key: &str) -> Option<f64> {
    s.maneuver.get(key).and_then(Value::as_f64).filter(|v| v.is_finite())
}

/// The figures every cell records: the paper's indices and the oscillation index, `index_`-prefixed.
pub fn index_figures(s: &Summary, out: &mut BTreeMap<String, f64>) {
    out.insert("index_p_gamma_radps".into(), s.indices.p_gamma);
    out.insert("index_p_vy_m".into(), s.indices.p_vy);
    out.insert("index_p_t_j".into(), s.indices.p_t);
    out.insert("index_p_kappa_s".into(), s.indices.p_kappa);
    if let Ok(Value::Object(o)) = serde_json::to_value(s.torque_oscillation) {
        for (k, v) in o {
            if let Some(x) = v.as_f64() {
                out.insert(format!("index_torque_{k}"), x);
            }
        }
    }
}

/// The sanity criterion: the car did not spin.
pub fn no_spin(summaries: &[&Summary]) -> Criterion {
    let spins = summaries.iter().filter(|s| s.spun).count();
    Criterion::new("runs in which the car spun", SANITY, Relation::AtMost, 0.0, Some(spins as f64), "")
}

/// The wheel-slip and chatter criteria over a cell's runs (the worst run counts).
pub fn quality(summaries: &[&Summary]) -> Vec<Criterion> {
    let worst = |f: fn(&Summary) -> f64| {
        summaries.iter().map(|s| f(s)).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    };
    vec![
        Criterion::new(
            "longest time with a wheel beyond |κ| = 0.2 at ≥ 15 km/h",
            QUALITY,
            Relation::AtMost,
            WHEEL_SLIP_MAX_S,
            worst(|s| s.longest_wheel_slip_s),
            "s",
        ),
        Criterion::new(
            "share of the additional torques' power above 10 Hz",
            QUALITY,
            Relation::AtMost,
            CHATTER_MAX,
            worst(|s| s.torque_oscillation.hf_share),
            "",
        ),
    ]
}

/// The μ-split braking criteria against `esc`'s run of the same test.
pub fn against_esc(s: &Summary, esc: &Summary) -> Vec<Criterion> {
    let d = fig(s, "stopping_distance_m").zip(fig(esc, "stopping_distance_m")).map(|(d, d0)| d / d0);
    vec![Criterion::new(
        "stopping distance over esc's",
        MU_SPLIT,
        Relation::AtMost,
        MU_SPLIT_DISTANCE_MAX,
        d,
        "×",
    )]
}

/// The maneuver figures of a summary, as numbers.
pub fn maneuver_figures(s: &Summary, out: &mut BTreeMap<String, f64>) {
    for (k, v) in &s.maneuver {
        if let Some(x) = v.as_f64().filter(|x| x.is_finite()) {
            out.insert(k.clone(), x);
        } else if let Some(b) = v.as_bool() {
            out.insert(k.clone(), if b { 1.0 } else { 0.0 });
        }
    }
    out.insert("cone_hits".into(), s.cone_hits as f64);
    out.insert("max_abs_beta_deg".into(), s.max_abs_beta_deg);
    out.insert("max_abs_slip".into(), s.max_abs_slip);
    out.insert("completed".into(), if s.completed { 1.0 } else { 0.0 });
    out.insert("longest_wheel_slip_s".into(), s.longest_wheel_slip_s);
    out.insert("mean_abs_torque_add_nm".into(), s.mean_abs_torque_add_nm);
}

fn f2(x: Option<f64>, decimals: usize) -> String {
    x.map_or("–".into(), |v| format!("{v:.decimals$}"))
}

/// Criteria and key figure of a single-run cell.
pub fn judge_single(kind: Single, s: &Summary) -> (Vec<Criterion>, String) {
    let mut c = vec![no_spin(&[s])];
    c.extend(quality(&[s]));
    if kind == Single::MuSplitBraking {
        c.push(Criterion::new(
            "largest sideslip until standstill",
            MU_SPLIT,
            Relation::AtMost,
            MU_SPLIT_BETA_MAX_DEG,
            Some(s.max_abs_beta_deg),
            "°",
        ));
    }
    let key = match kind {
        Single::Iso3888_1 => {
            c.push(Criterion::new(
                "cones hit",
                "ISO 3888-1 (a valid run displaces no cone)",
                Relation::AtMost,
                0.0,
                Some(s.cone_hits as f64),
                "",
            ));
            c.push(Criterion::new(
                "course completed",
                "ISO 3888-1",
                Relation::AtLeast,
                1.0,
                Some(if s.completed { 1.0 } else { 0.0 }),
                "",
            ));
            if s.spun {
                "spun".into()
            } else {
                format!("{} cones{}", s.cone_hits, if s.completed { "" } else { ", not completed" })
            }
        }
        Single::StepSteer { .. } => format!(
            "{}/s β{}° {}s",
            f2(fig(s, "yaw_rate_gain_1ps"), 3),
            f2(fig(s, "steady_beta_deg"), 1),
            f2(fig(s, "response_time_s"), 2)
        ),
        Single::BrakingInTurn => {
            format!("Δγ {} Δβ {}°", f2(fig(s, "yaw_rate_dev_1s_radps"), 3), f2(fig(s, "beta_dev_1s_deg"), 1))
        }
        Single::MuSplitBraking => format!(
            "{}m β{}° κ {}s",
            f2(fig(s, "stopping_distance_m"), 1),
            f2(fig(s, "max_abs_beta_deg"), 1),
            f2(Some(s.longest_wheel_slip_s), 2)
        ),
        Single::MuSplitAccel => format!(
            "{}s β{}° κ {}s",
            f2(fig(s, "time_to_target_s"), 2),
            f2(fig(s, "max_abs_beta_deg"), 1),
            f2(Some(s.longest_wheel_slip_s), 2)
        ),
        Single::Scenario => {
            format!("Pγ {:.4} {} cones{}", s.indices.p_gamma, s.cone_hits, if s.spun { " spun" } else { "" })
        }
    };
    if s.spun && !matches!(kind, Single::Iso3888_1 | Single::Scenario) {
        return (c, format!("spun {key}"));
    }
    (c, key)
}

/// The do-no-harm criteria of a step steer against the uncontrolled car's run.
pub fn do_no_harm(s: &Summary, off: &Summary) -> Vec<Criterion> {
    let gain = fig(s, "yaw_rate_gain_1ps");
    let gain_off = fig(off, "yaw_rate_gain_1ps");
    let dev = gain.zip(gain_off).map(|(g, g0)| 100.0 * (g / g0 - 1.0).abs());
    let beta = fig(s, "steady_beta_deg").zip(fig(off, "steady_beta_deg")).map(|(b, b0)| b.abs() - b0.abs());
    let rt = fig(s, "response_time_s").zip(fig(off, "response_time_s")).map(|(t, t0)| t / t0);
    vec![
        Criterion::new(
            "steady yaw-rate gain, deviation from the uncontrolled car's",
            DO_NO_HARM,
            Relation::AtMost,
            10.0,
            dev,
            "%",
        ),
        Criterion::new(
            "steady sideslip beyond the uncontrolled car's",
            DO_NO_HARM,
            Relation::AtMost,
            0.5,
            beta,
            "°",
        ),
        Criterion::new(
            "yaw-rate response time over the uncontrolled car's",
            DO_NO_HARM,
            Relation::AtMost,
            1.10,
            rt,
            "×",
        ),
    ]
}

/// Criteria, figures and key figure of an FMVSS 126 cell from its runs' summaries.
pub fn judge_fmvss(
    runs: &[&Summary],
    lateral_applies: bool,
) -> (Vec<Criterion>, BTreeMap<String, f64>, String) {
    let max_of = |k: &str| {
        runs.iter().filter_map(|s| fig(s, k)).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    };
    // A run whose ratio could not be measured counts as the worst.
    let missing = |k: &str| runs.iter().any(|s| fig(s, k).is_none());
    let r1 = if missing("yaw_ratio_1s") { None } else { max_of("yaw_ratio_1s") };
    let r175 = if missing("yaw_ratio_1_75s") { None } else { max_of("yaw_ratio_1_75s") };
    let five: Vec<&&Summary> =
        runs.iter().filter(|s| fig(s, "amplitude_over_a").is_some_and(|k| k >= 5.0 * (1.0 - 1e-6))).collect();
    let lat = if five.iter().any(|s| fig(s, "lateral_displacement_m").is_none()) {
        None
    } else {
        five.iter()
            .filter_map(|s| fig(s, "lateral_displacement_m"))
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))))
    };
    let mut c = vec![
        Criterion::new(
            "largest yaw-rate ratio 1.00 s after completion of steer",
            "FMVSS 126 S5.2.1",
            Relation::AtMost,
            0.35,
            r1,
            "",
        ),
        Criterion::new(
            "largest yaw-rate ratio 1.75 s after completion of steer",
            "FMVSS 126 S5.2.2",
            Relation::AtMost,
            0.20,
            r175,
            "",
        ),
    ];
    if lateral_applies && !five.is_empty() {
        c.push(Criterion::new(
            "smallest lateral displacement 1.07 s after the beginning of steer (runs ≥ 5 A)",
            "FMVSS 126 S5.3",
            Relation::AtLeast,
            1.83,
            lat,
            "m",
        ));
    }
    c.push(no_spin(runs));
    c.extend(quality(runs));
    let mut f = BTreeMap::new();
    let passed =
        runs.iter().filter(|s| s.maneuver.get("pass").and_then(Value::as_bool) == Some(true)).count();
    f.insert("runs".into(), runs.len() as f64);
    f.insert("runs_passed".into(), passed as f64);
    if let Some(x) = r1 {
        f.insert("yaw_ratio_1s_max".into(), x);
    }
    if let Some(x) = r175 {
        f.insert("yaw_ratio_1_75s_max".into(), x);
    }
    if let Some(x) = lat {
        f.insert("lateral_displacement_min_m".into(), x);
    }
    if let Some(a) = runs.first().and_then(|s| fig(s, "a_deg")) {
        f.insert("a_deg".into(), a);
    }
    let spun = if runs.iter().any(|s| s.spun) { "spun " } else { "" };
    let key = format!(
        "{spun}{} / {}{}",
        f2(r1, 2),
        f2(r175, 2),
        if lateral_applies { format!(" {} m", f2(lat, 2)) } else { String::new() }
    );
    (c, f, key)
}

/// The ISO 3888-2 figure of merit from (entry speed, passed) pairs.
pub fn best_speed(tries: &[(f64, bool)]) -> Option<f64> {
    tries.iter().filter(|t| t.1).map(|t| t.0).fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
}

/// Did a lane-change run pass (completed, no cone, no spin)?
pub fn lane_change_passed(s: &Summary) -> bool {
    s.completed && !s.spun && s.cone_hits == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmvss_series_follows_the_standard() {
        // A = 20°: 6.5 A = 130° < 270°, so the series runs from 30° in 10° steps to 270°.
        let v = fmvss_amplitudes(20.0);
        assert_eq!(v.first().copied(), Some(30.0));
        assert_eq!(v.last().copied(), Some(270.0));
        assert!(v.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= 10.0 + 1e-9));
        assert_eq!(v.len(), 25);
        // A = 44°: 6.5 A = 286°, the final amplitude.
        let v = fmvss_amplitudes(44.0);
        assert!((v.last().unwrap() - 286.0).abs() < 1e-9);
        assert!((v[v.len() - 2] - 6.0 * 44.0).abs() < 1e-9);
        // A = 50°: 6.5 A = 325° > 300°, capped at 300°.
        assert_eq!(fmvss_amplitudes(50.0).last().copied(), Some(300.0));
    }

    #[test]
    fn best_speed_is_the_highest_passed() {
        assert_eq!(best_speed(&[(50.0, true), (55.0, true), (60.0, false), (65.0, true)]), Some(65.0));
        assert_eq!(best_speed(&[(50.0, false)]), None);
    }

    #[test]
    fn every_default_row_builds_its_scenario() {
        let c = crate::spec::Campaign::resolve("default").unwrap();
        let mut ids = std::collections::BTreeSet::new();
        for t in &c.tests {
            for r in rows(t, &SimParams::default()).unwrap() {
                assert!(ids.insert(r.id.clone()), "duplicate row id {}", r.id);
            }
        }
        assert!(ids.len() > 15, "{ids:?}");
    }

    /// The chatter limit's meaning: a torque oscillation at period 2, 3 or 4 control steps whose
    /// RMS is half that of the slow correction it rides on holds 0.2 of the power; more fails.
    #[test]
    fn the_chatter_limit_is_an_oscillation_of_half_the_correction() {
        use evsc_sim::metrics::{hf_share, CHATTER_HZ, CHATTER_MIN_RMS};
        let dt = 0.01;
        let n = 300;
        let slow: Vec<f64> =
            (0..n).map(|k| 200.0 * (2.0 * std::f64::consts::PI * k as f64 * dt).sin()).collect();
        let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        for period in [2usize, 3, 4] {
            let osc: Vec<f64> =
                (0..n).map(|k| (2.0 * std::f64::consts::PI * k as f64 / period as f64 + 0.3).cos()).collect();
            let share = |ratio: f64| {
                let scale = ratio * rms(&slow) / rms(&osc);
                let x: Vec<f64> = slow.iter().zip(&osc).map(|(s, o)| s + scale * o).collect();
                hf_share(&[&x], dt, CHATTER_HZ, CHATTER_MIN_RMS)
            };
            assert!((share(0.5) - CHATTER_MAX).abs() < 1e-3, "period {period}: {}", share(0.5));
            assert!(share(0.6) > CHATTER_MAX && share(0.4) < CHATTER_MAX, "period {period}");
            assert!(share(100.0) > 0.99);
        }
    }
}
