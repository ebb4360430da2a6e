//! No burst of bad samples corrupts a controller (docs/reliability.md).
//!
//! Measurement sequences are recorded on the plant (a lane change, a sine with dwell, a μ-split
//! stop; true states, and the car's sensors for the controllers on estimates) and replayed open
//! loop into each controller as `evsc_campaign::controllers::make` builds it (behind the
//! plausibility checks), undisturbed and with random bursts of 1 to 50 bad samples on one signal:
//! ±1e300, ±1e6, NaN, ±∞, ×1000 spikes, a stuck value, a sign flip, a frozen timestamp. Every
//! output must be finite and within its limits throughout; 0.5 s after the burst the torques must
//! equal the undisturbed run's within 1 N·m — asserted on true states for bursts shorter than the
//! fault time, measured and reported for the others.
//!
//! In closed loop on the plant the same bursts hit the measurements the controller receives:
//! no spin the undisturbed run does not have, and at most one extra cone.

use evsc_core::control::{additional_torque_range, Controller, Measurement, Output};
use evsc_sim::bursts::{record, Burst as Kind, Rng, KINDS};
use evsc_sim::params::SimParams;
use evsc_sim::scenario::Scenario;

/// The signals a controller reads in each mode (Vx, Vy and μ are the estimator's when measured).
fn signals(measured: bool) -> Vec<usize> {
    (1..Measurement::FIELDS).filter(|&i| !(measured && [1, 2, 12].contains(&i))).collect()
}

fn replay(c: &mut dyn Controller, ms: &[Measurement]) -> Vec<Output> {
    c.reset();
    ms.iter().map(|m| c.step(m)).collect()
}

#[test]
fn bursts_of_bad_samples_leave_every_controller_as_it_was_half_a_second_later() {
    let mut rng = Rng(0x005E_ED0F_B0A5);
    let (mut misses, mut hard) = (Vec::new(), Vec::new());
    let mut trials = 0;
    let (mut at_half, mut estimated, mut estimates_back) = (0, 0, 0);
    let mut estimate_apart = [0.0f64; 3];
    for measured in [false, true] {
        let mut p = SimParams::default();
        // The same iterations on any machine: no wall-clock cap on the upper layer.
        p.upper.max_time = 1.0;
        p.sensors.enabled = measured;
        p.estimation.enabled = measured;
        let recordings: Vec<(&str, Vec<Measurement>)> =
            ["dlc-decel", "sine-dwell", "mu-split-braking"].iter().map(|s| (*s, record(s, &p))).collect();
        for name in ["off", "esc", "fixed", "adaptive"] {
            let mut c = evsc_campaign::controllers::make(name, &p).unwrap();
            for (scenario, ms) in &recordings {
                let clean = replay(c.as_mut(), ms);
                for _ in 0..4 {
                    let kind = KINDS[rng.below(KINDS.len())];
                    let sigs = signals(measured);
                    let signal =
                        if matches!(kind, Kind::FrozenTime) { 0 } else { sigs[rng.below(sigs.len())] };
                    let len = 1 + rng.below(50);
                    let start = 50 + rng.below(ms.len() - 150);
                    let end = (start + len).min(ms.len());
                    let mut bad = ms.clone();
                    let stuck = ms[start].to_fields()[signal];
                    for m in bad.iter_mut().take(end).skip(start) {
                        let mut f = m.to_fields();
                        f[signal] = kind.sample(f[signal], stuck);
                        *m = Measurement::from_fields(&f);
                    }
                    let out = replay(c.as_mut(), &bad);
                    trials += 1;
                    let what = format!(
                        "{name} ({}) on {scenario}: {kind:?} on {} for {len} samples from t = {:.2} s",
                        if measured { "measured" } else { "states" },
                        evsc_core::plausibility::SIGNALS[signal],
                        ms[start].t
                    );
                    for (k, (o, m)) in out.iter().zip(ms).enumerate() {
                        let (lo, hi) = additional_torque_range(m.torque_driver, p.vehicle.torque_add_max);
                        for &x in &o.torque_add {
                            assert!(
                                x.is_finite() && x >= lo - 1e-9 && x <= hi + 1e-9,
                                "{what}: step {k}: {x}"
                            );
                        }
                        for v in o.diag.slip_ref.into_iter().flatten().chain(o.diag.yaw_rate_ref) {
                            assert!(v.is_finite(), "{what}: step {k}: non-finite diagnostics");
                        }
                    }
                    // 0.5 s after the burst: the undisturbed run's torques within 1 N·m, from then
                    // on (the criterion) and over the next 0.1 s (where the rest of the run differs).
                    let after = end + (0.5 / p.upper.ts).round() as usize;
                    let apart = |range: std::ops::Range<usize>| {
                        range
                            .flat_map(|k| (0..4).map(move |w| (k, w)))
                            .map(|(k, w)| (out[k].torque_add[w] - clean[k].torque_add[w]).abs())
                            .fold(0.0, f64::max)
                    };
                    let worst = apart(after..ms.len());
                    if apart(after..(after + 10).min(ms.len())) <= 1.0 {
                        at_half += 1;
                    }
                    // The estimates 0.5 s after the burst.
                    if let (Some(a), Some(b)) = (
                        clean.get(after).and_then(|o| o.diag.estimate),
                        out.get(after).and_then(|o| o.diag.estimate),
                    ) {
                        let d = [(a.vx - b.vx).abs(), (a.vy - b.vy).abs(), (a.mu - b.mu).abs()];
                        for (x, y) in estimate_apart.iter_mut().zip(d) {
                            *x = f64::max(*x, if y.is_finite() { y } else { f64::INFINITY });
                        }
                        estimated += 1;
                        if d[0] <= 0.05 && d[1] <= 0.05 && d[2] <= 0.02 {
                            estimates_back += 1;
                        }
                    }
                    if worst > 1.0 {
                        // Latched (longer than the fault time) or on estimates: measured, reported.
                        let latched = len as f64 * p.upper.ts > p.plausibility.fault_time;
                        if measured || latched {
                            misses.push(format!("{what}: {worst:.2} N·m"));
                        } else {
                            hard.push(format!("{what}: {worst:.2} N·m"));
                        }
                    }
                }
            }
        }
    }
    for m in &misses {
        eprintln!("not recovered (measured or latched): {m}");
    }
    eprintln!("{} of {trials} bursts recovered within 1 N·m after 0.5 s", trials - misses.len() - hard.len());
    eprintln!("{at_half} of {trials} within 1 N·m over 0.5–0.6 s after the burst");
    eprintln!(
        "estimates 0.5 s after the burst: {estimates_back} of {estimated} within 0.05 m/s and 0.02 of μ; \
         worst apart: Vx {:.3} m/s, Vy {:.3} m/s, μ {:.3}",
        estimate_apart[0], estimate_apart[1], estimate_apart[2]
    );
    // On true states a burst shorter than the fault time is held over and forgotten. Longer ones
    // latch the safe mode and restart the controller, and on estimates the held samples move the
    // estimator: those are measured and reported (docs/reliability.md), not yet within 1 N·m.
    assert!(hard.is_empty(), "short bursts on true states not recovered: {hard:#?}");
}

/// A burst on the measurements a controller receives, in closed loop.
struct Disturbed {
    inner: Box<dyn Controller + Send>,
    kind: Kind,
    signal: usize,
    /// Steps of the burst: [start, end).
    start: usize,
    end: usize,
    k: usize,
    stuck: f64,
}

impl Controller for Disturbed {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn reset(&mut self) {
        self.k = 0;
        self.inner.reset();
    }
    fn step(&mut self, m: &Measurement) -> Output {
        let mut f = m.to_fields();
        if self.k == self.start {
            self.stuck = f[self.signal];
        }
        if (self.start..self.end).contains(&self.k) {
            f[self.signal] = self.kind.sample(f[self.signal], self.stuck);
        }
        self.k += 1;
        self.inner.step(&Measurement::from_fields(&f))
    }
}

#[test]
fn bursts_in_closed_loop_neither_spin_the_car_nor_cost_more_than_a_cone() {
    let mut rng = Rng(0xC105_ED10_0B57);
    let (mut bad, mut report) = (Vec::new(), Vec::new());
    let mut trials = 0;
    for measured in [false, true] {
        let mut p = SimParams::default();
        p.sensors.enabled = measured;
        p.estimation.enabled = measured;
        for scenario in ["dlc-decel", "sine-dwell", "mu-split-braking"] {
            let s = Scenario::builtin(scenario).unwrap();
            for name in ["off", "esc", "fixed", "adaptive"] {
                let mut c = evsc_campaign::controllers::make(name, &p).unwrap();
                let clean =
                    evsc_sim::indices::summarize(&evsc_sim::runner::run(&s, &p, c.as_mut(), &mut |_| {}));
                let steps = (s.duration / s.control_period) as usize;
                for _ in 0..2 {
                    let kind = KINDS[rng.below(KINDS.len())];
                    let sigs = signals(measured);
                    let signal =
                        if matches!(kind, Kind::FrozenTime) { 0 } else { sigs[rng.below(sigs.len())] };
                    let len = 1 + rng.below(50);
                    let start = 50 + rng.below(steps.saturating_sub(150).max(1));
                    let inner = evsc_campaign::controllers::make(name, &p).unwrap();
                    let mut d =
                        Disturbed { inner, kind, signal, start, end: start + len, k: 0, stuck: f64::NAN };
                    let run =
                        evsc_sim::indices::summarize(&evsc_sim::runner::run(&s, &p, &mut d, &mut |_| {}));
                    trials += 1;
                    let what = format!(
                        "{name} ({}) on {scenario}: {kind:?} on {} for {len} samples from step {start}",
                        if measured { "measured" } else { "states" },
                        evsc_core::plausibility::SIGNALS[signal],
                    );
                    let line = format!(
                        "{what}: spun {} → {}, cones {} → {}",
                        clean.spun, run.spun, clean.cone_hits, run.cone_hits
                    );
                    if (run.spun && !clean.spun) || run.cone_hits > clean.cone_hits + 1 {
                        bad.push(line);
                    } else if run.spun != clean.spun || run.cone_hits != clean.cone_hits {
                        report.push(line);
                    }
                }
            }
        }
    }
    for r in &report {
        eprintln!("changed within the bounds: {r}");
    }
    eprintln!("{} of {trials} closed-loop bursts within the bounds", trials - bad.len());
    assert!(bad.is_empty(), "a burst spun the car or cost more than a cone: {bad:#?}");
}
