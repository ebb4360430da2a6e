//! Recording on the host: controller A's measurements in the dlc-decel lane change, their bytes
//! for the firmware, and their replay through a fresh controller A (the expected torques).

use anyhow::{anyhow, bail, Result};
use evsc_core::control::{Controller, Measurement, Output};
use evsc_core::params::Params;
use evsc_sim::params::SimParams;
use evsc_sim::scenario::Scenario;

/// The maneuver the measurements come from.
pub const SCENARIO: &str = "dlc-decel";
/// The recorded window [s], both ends included.
pub const WINDOW: (f64, f64) = (4.0, 8.0);
/// f64 fields of one [`Measurement`] in the recording: [`Measurement::to_fields`], little-endian
/// (`firmware/src/main.rs` reads them back with [`Measurement::from_fields`]).
pub const FIELDS: usize = Measurement::FIELDS;

pub use evsc_core::ecu::{zero_clock, ControllerA};

/// A fresh controller A with the zero clock, as the firmware builds it.
pub fn controller_a() -> ControllerA {
    evsc_core::ecu::controller_a(&Params::default(), zero_clock)
}

/// A controller that keeps every measurement it is given.
struct Recorder<C> {
    inner: C,
    log: Vec<Measurement>,
}

impl<C: Controller> Controller for Recorder<C> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn reset(&mut self) {
        self.log.clear();
        self.inner.reset();
    }
    fn step(&mut self, m: &Measurement) -> Output {
        self.log.push(*m);
        self.inner.step(m)
    }
}

/// The measurements controller A saw in [`SCENARIO`] (default parameters, zero clock) from
/// `WINDOW.0` to `WINDOW.1`.
pub fn record() -> Result<Vec<Measurement>> {
    let scenario = Scenario::builtin(SCENARIO).ok_or_else(|| anyhow!("no built-in scenario {SCENARIO}"))?;
    let params = SimParams::default();
    if params.core() != Params::default() {
        bail!("the simulator's default controller parameters differ from Params::default()");
    }
    let mut rec = Recorder { inner: controller_a(), log: Vec::new() };
    let out = evsc_sim::runner::run(&scenario, &params, &mut rec, &mut |_| {});
    if let Some(f) = out.failure {
        bail!("the {SCENARIO} run failed: {f}");
    }
    let eps = 1e-9;
    let kept: Vec<Measurement> =
        rec.log.into_iter().filter(|m| m.t >= WINDOW.0 - eps && m.t <= WINDOW.1 + eps).collect();
    if kept.is_empty() {
        bail!("the {SCENARIO} run has no step between {} and {} s", WINDOW.0, WINDOW.1);
    }
    Ok(kept)
}

/// The recording's bytes: [`FIELDS`] little-endian f64 per measurement.
pub fn encode(ms: &[Measurement]) -> Vec<u8> {
    ms.iter().flat_map(Measurement::to_fields).flat_map(f64::to_le_bytes).collect()
}

/// The measurements of a recording.
pub fn decode(bytes: &[u8]) -> Result<Vec<Measurement>> {
    if !bytes.len().is_multiple_of(8 * FIELDS) {
        bail!("{} bytes is not a whole number of {FIELDS}-f64 measurements", bytes.len());
    }
    Ok(bytes
        .chunks_exact(8 * FIELDS)
        .map(|c| {
            let f = |k: usize| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap());
            Measurement::from_fields(&core::array::from_fn(f))
        })
        .collect())
}

/// One step of the host's replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HostStep {
    pub torque: [f64; 4],
    pub status: u8,
}

/// The recording through a fresh controller A on the host, as the firmware runs it.
pub fn replay(ms: &[Measurement]) -> Vec<HostStep> {
    let mut c = controller_a();
    ms.iter()
        .map(|m| {
            let o = c.step(m);
            HostStep { torque: o.torque_add, status: o.diag.status.code() }
        })
        .collect()
}

/// FNV-1a over the torques' bits, in order: the firmware's `checksum`.
pub fn checksum<'a>(torques: impl IntoIterator<Item = &'a [f64; 4]>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for t in torques {
        for x in t {
            for b in x.to_bits().to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recording_round_trips_bit_for_bit() {
        let m = Measurement {
            t: 4.01,
            vx: 22.9,
            vy: -0.3,
            yaw_rate: 0.2,
            ax: -1.5,
            ay: 3.0,
            delta_f: -0.0,
            omega: [70.1, 70.2, 69.9, f64::MIN_POSITIVE / 4.0],
            torque_driver: -120.0,
            mu: 0.6,
        };
        let bytes = encode(&[m, m]);
        assert_eq!(bytes.len(), 2 * 8 * FIELDS);
        let back = decode(&bytes).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].to_fields().map(f64::to_bits), m.to_fields().map(f64::to_bits));
        assert!(decode(&bytes[1..]).is_err());
    }
}
