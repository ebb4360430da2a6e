//! Controller A in single precision on the host (`docs/embedded.md`, "f32 comparison"): evsc-core
//! rewritten to `f32` (crates/evsc-core-f32, the same rewrite as the firmware's f32 build) behind
//! an adapter on the f64 [`Controller`] trait — the measurement rounded to f32 on the way in, the
//! torques and diagnostics widened on the way out — so that it can be replayed against the f64
//! controller stage by stage ([`trace`]) and drive the f64 plant through the test battery
//! ([`battery`]).

use anyhow::{Context as _, Result};
use evsc_core::control::{Controller, Diagnostics, Measurement, Output, Status};
use evsc_core::params::Params;
use evsc_core_f32 as c32;

/// The measurement rounded to f32.
pub fn measurement_f32(m: &Measurement) -> c32::control::Measurement {
    c32::control::Measurement::from_fields(&m.to_fields().map(|x| x as f32))
}

fn status(s: c32::control::Status) -> Status {
    use c32::control::Status as S;
    match s {
        S::Ok => Status::Ok,
        S::Fallback => Status::Fallback,
        S::InvalidInput => Status::InvalidInput,
        S::Inactive => Status::Inactive,
        S::SensorFault => Status::SensorFault,
        S::Substituted => Status::Substituted,
    }
}

/// The f32 output widened to f64 (exact).
pub fn output_f64(o: &c32::control::Output) -> Output {
    let d = &o.diag;
    let w = |x: f32| x as f64;
    Output {
        torque_add: o.torque_add.map(w),
        diag: Diagnostics {
            status: status(d.status),
            yaw_rate_ref: d.yaw_rate_ref.map(w),
            slip_ref: d.slip_ref.map(|s| s.map(w)),
            slip_limit: d.slip_limit.map(|s| s.map(w)),
            stability_index: d.stability_index.map(w),
            upper_time: d.upper_time.map(w),
            lower_time: d.lower_time.map(w),
            estimate: d.estimate.map(|e| evsc_core::control::EstimateDiag {
                vx: w(e.vx),
                vy: w(e.vy),
                mu: w(e.mu),
                faults: e.faults,
            }),
            understeer: d.understeer.map(w),
            rejected: d.rejected,
            rejected_for: w(d.rejected_for),
        },
    }
}

/// The parameter set in f32 (through its serde form: every value rounded to f32).
pub fn params_f32(p: &Params) -> Result<c32::params::Params> {
    let v = serde_json::to_value(p).context("the parameters as JSON")?;
    serde_json::from_value(v).context("the parameters in f32")
}

/// An f32 controller on the f64 [`Controller`] trait.
pub struct F32<C>(pub C);

impl<C: c32::control::Controller> Controller for F32<C> {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn step(&mut self, m: &Measurement) -> Output {
        output_f64(&self.0.step(&measurement_f32(m)))
    }
    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        output_f64(&self.0.step_held(&measurement_f32(m), held))
    }
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        self.0.idle(&measurement_f32(m), held).map(|x| x as f64)
    }
    fn restart(&mut self) {
        self.0.restart()
    }
}

/// Controller A in f32 as an ECU runs it ([`evsc_core::ecu::controller_a`] rewritten), zero clock.
pub type ControllerA32 = F32<c32::ecu::ControllerA>;

/// A fresh f32 controller A on `p`.
pub fn controller_a_f32(p: &Params) -> Result<ControllerA32> {
    Ok(F32(c32::ecu::controller_a(&params_f32(p)?, c32::ecu::zero_clock)))
}

/// One step of the f32 controller against the f64 one on the same measurement: the differences
/// (f32 − f64) of what each stage hands on, as the diagnostics show it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceStep {
    pub t: f64,
    /// Requirements: stability index ξ, slip limits front/rear.
    pub xi: f64,
    pub limits: [f64; 2],
    /// Handling and reference: understeer gradient, yaw-rate reference.
    pub understeer: f64,
    pub yaw_rate_ref: f64,
    /// Upper layer: the first desired slip of each wheel.
    pub slip_ref: [f64; 4],
    /// Lower layer and slip loops: the torques [N·m].
    pub torque: [f64; 4],
    /// Status codes, f64 and f32.
    pub status: (u8, u8),
}

/// The recording through the f64 and the f32 controller A side by side.
pub fn trace(ms: &[Measurement]) -> Result<Vec<TraceStep>> {
    let mut a = crate::controller_a();
    let mut b = controller_a_f32(&Params::default())?;
    let d = |x: Option<f64>, y: Option<f64>| y.unwrap_or(f64::NAN) - x.unwrap_or(f64::NAN);
    Ok(ms
        .iter()
        .map(|m| {
            let (x, y) = (a.step(m), b.step(m));
            let (p, q) = (&x.diag, &y.diag);
            let arr4 = |u: Option<[f64; 4]>, v: Option<[f64; 4]>| {
                core::array::from_fn(|i| d(u.map(|u| u[i]), v.map(|v| v[i])))
            };
            TraceStep {
                t: m.t,
                xi: d(p.stability_index, q.stability_index),
                limits: core::array::from_fn(|i| d(p.slip_limit.map(|u| u[i]), q.slip_limit.map(|v| v[i]))),
                understeer: d(p.understeer, q.understeer),
                yaw_rate_ref: d(p.yaw_rate_ref, q.yaw_rate_ref),
                slip_ref: arr4(p.slip_ref, q.slip_ref),
                torque: core::array::from_fn(|i| y.torque_add[i] - x.torque_add[i]),
                status: (p.status.code(), q.status.code()),
            }
        })
        .collect())
}

/// The controllers of the f32 battery: `off` and `esc` (the do-no-harm and μ-split tests are
/// judged against them), f64 A from the registry and [`F32_A`].
pub const BATTERY_CONTROLLERS: [&str; 4] = ["off", "esc", "adaptive", F32_A];
/// The f32 controller A's name in the battery.
pub const F32_A: &str = "adaptive-f32";

/// The default test battery on true states (default parameters) with [`BATTERY_CONTROLLERS`],
/// written under `out`: the f32 controller A (its own plausibility checks in f32, zero clock)
/// drives the f64 plant as the f64 one does.
pub fn battery(out: &std::path::Path) -> Result<evsc_report::scorecard::Scorecard> {
    use evsc_campaign::spec::Campaign;
    use evsc_sim::params::SimParams;
    let mut campaign = Campaign::resolve("default")?;
    campaign.controllers = BATTERY_CONTROLLERS.iter().map(|s| s.to_string()).collect();
    let params = SimParams::default();
    if params.estimation.enabled {
        anyhow::bail!("the f32 battery runs on true states; the default parameters enable the estimator");
    }
    let make = |name: &str, p: &SimParams| -> Result<Box<dyn Controller + Send>, String> {
        if name == F32_A {
            let c = controller_a_f32(&p.core()).map_err(|e| format!("{e:#}"))?;
            return Ok(Box::new(c));
        }
        evsc_campaign::registry(name, p)
    };
    let opts = evsc_campaign::Options { out: out.to_path_buf(), runs: evsc_campaign::Runs::Key };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let outcome = evsc_campaign::run_with(&campaign, &params, &opts, &|_, _| {}, &cancel, &make)?;
    Ok(outcome.scorecard)
}

/// [`battery`] in a temporary folder, in words ([`battery_text`]).
pub fn battery_report() -> Result<String> {
    let tmp = crate::TempDir::new("evsc-f32-battery")?;
    Ok(battery_text(&battery(tmp.path())?))
}

/// The battery's figures in words (Markdown): each controller's judged tests, then every test
/// A's f64 and f32 builds judge differently, and the largest relative difference of a figure.
pub fn battery_text(sc: &evsc_report::scorecard::Scorecard) -> String {
    use evsc_report::scorecard::Verdict;
    use std::fmt::Write;
    let mut w = String::new();
    let _ = writeln!(w, "| controller | judged tests passed | failed | errors |\n|---|---:|---:|---:|");
    for t in &sc.totals {
        let _ = writeln!(
            w,
            "| {} | {} of {} | {} | {} |",
            t.controller,
            t.pass,
            t.pass + t.fail + t.error,
            t.fail,
            t.error
        );
    }
    let find = |name: &str| sc.controllers.iter().position(|c| c == name);
    let (Some(a), Some(b)) = (find("adaptive"), find(F32_A)) else {
        return w;
    };
    let mut differ = Vec::new();
    let mut judged = 0;
    let mut worst: (f64, String) = (0.0, String::new());
    for row in &sc.tests {
        let (Some(x), Some(y)) = (sc.cell(row, a), sc.cell(row, b)) else { continue };
        if matches!(x.verdict, Verdict::Pass | Verdict::Fail) {
            judged += 1;
        }
        if x.verdict != y.verdict {
            differ.push(format!(
                "{} ({}): f64 {:?} `{}`, f32 {:?} `{}`",
                row.id, row.conditions, x.verdict, x.key_figure, y.verdict, y.key_figure
            ));
        }
        for (k, &fx) in &x.figures {
            if let Some(&fy) = y.figures.get(k) {
                let d = (fy - fx).abs() / fx.abs().max(1e-3);
                if d.is_finite() && d > worst.0 {
                    worst = (d, format!("{} `{k}`: {fx:.6} (f64) vs {fy:.6} (f32)", row.id));
                }
            }
        }
    }
    let _ = writeln!(w);
    if differ.is_empty() {
        let _ =
            writeln!(w, "f32 A and f64 A have the same verdict in every test ({judged} judged for f64 A).");
    } else {
        let _ = writeln!(w, "Tests judged differently ({} of {judged}):", differ.len());
        for d in differ {
            let _ = writeln!(w, "* {d}");
        }
    }
    if !worst.1.is_empty() {
        let _ = writeln!(
            w,
            "\nLargest relative difference of a cell's figure between f32 A and f64 A: {:.2e} ({}).",
            worst.0, worst.1
        );
    }
    w
}
