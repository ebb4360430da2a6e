//! Bursts of bad samples for the robustness tests of the controllers (docs/reliability.md): the
//! kinds, a seeded generator that gives the same bursts on every machine, and the measurement
//! sequence a scenario's run hands a controller, recorded to be replayed.

use crate::params::SimParams;
use crate::scenario::Scenario;
use evsc_core::control::{Controller, Measurement, Output};

/// What a burst does to a signal's samples.
#[derive(Clone, Copy, Debug)]
pub enum Burst {
    /// A fixed value (±1e300, ±1e6, NaN, ±∞).
    Value(f64),
    /// The sample × 1000.
    Spike,
    /// The burst's first sample, held.
    Stuck,
    /// The sample's sign flipped.
    Flip,
    /// The timestamp stuck at the burst's start.
    FrozenTime,
}

/// Every kind; the frozen timestamp last (`&KINDS[..KINDS.len() - 1]` where time is not an input).
pub const KINDS: [Burst; 11] = [
    Burst::Value(1e300),
    Burst::Value(-1e300),
    Burst::Value(1e6),
    Burst::Value(-1e6),
    Burst::Value(f64::NAN),
    Burst::Value(f64::INFINITY),
    Burst::Value(f64::NEG_INFINITY),
    Burst::Spike,
    Burst::Stuck,
    Burst::Flip,
    Burst::FrozenTime,
];

impl Burst {
    /// The bad sample for `x`; `first` is the signal's value at the burst's start.
    pub fn sample(self, x: f64, first: f64) -> f64 {
        match self {
            Burst::Value(v) => v,
            Burst::Spike => x * 1000.0,
            Burst::Stuck | Burst::FrozenTime => first,
            Burst::Flip => -x,
        }
    }
}

/// xorshift64*: the same draws on every machine.
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        ((self.uniform() * n as f64) as usize).min(n - 1)
    }
}

/// Rides along as the uncontrolled car and keeps the measurements.
struct Tap(Vec<Measurement>);

impl Controller for Tap {
    fn name(&self) -> &'static str {
        "off"
    }
    fn reset(&mut self) {
        self.0.clear();
    }
    fn step(&mut self, m: &Measurement) -> Output {
        self.0.push(*m);
        Output::default()
    }
}

/// The measurements the built-in `scenario` hands a controller on `p`'s car (its sensors when
/// `sensors.enabled`), driven uncontrolled.
pub fn record(scenario: &str, p: &SimParams) -> Vec<Measurement> {
    let s = Scenario::builtin(scenario).unwrap_or_else(|| panic!("no built-in scenario {scenario}"));
    let mut tap = Tap(Vec::new());
    let _ = crate::runner::run(&s, p, &mut tap, &mut |_| {});
    tap.0
}
