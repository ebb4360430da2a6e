//! The wheel-speed readings carried forward by the torques applied since, for the slip loops.
//!
//! A reading tells the wheel's spin some time before the loop's next command acts: it is the mean
//! over the counting period (half a period old), plus any transport delay, and the command acts
//! over the coming period (its middle half a period on). Over that lead of n periods the wheel
//! turns on by ∫ (T − Re Fx) / Iw; with the tire's force and the spin acceleration held at the
//! reading's, what the reading lacks is what the applied torque's change since adds:
//!
//! Δω = ts / Iw · Σ_{j<n} (T_{k−j} − T_{k−n}),  n = `estimation.wheel_speed_lead_periods`,
//!
//! T_k the motors' torque (through their lag) at the end of the period that just ended. A Smith
//! predictor on the loop's own actuator: the loops see the effect of their last actions at once,
//! not a period later (what makes an anti-lock loop overshoot and cycle). The spin acceleration at
//! the reading's time is left out on purpose: it would need a difference of the readings, whose
//! tooth and timer noise it amplifies.

use crate::params::Vehicle;

/// Most periods of lead.
pub const PERIODS_MAX: usize = 8;

/// The applied torques of the last periods and the lead in periods.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lead {
    periods: usize,
    /// Applied torques [N·m], a ring with the newest at `newest`.
    applied: [[f64; 4]; PERIODS_MAX + 1],
    newest: usize,
}

impl Lead {
    /// A lead of `periods` (validated: a whole number, at most [`PERIODS_MAX`]).
    pub fn new(periods: f64) -> Self {
        let periods = (periods.max(0.0) as usize).min(PERIODS_MAX);
        Lead { periods, applied: [[0.0; 4]; PERIODS_MAX + 1], newest: 0 }
    }

    /// The lead in periods (0: readings taken as they are).
    pub fn periods(&self) -> usize {
        self.periods
    }

    /// Starts the history: the torques applied so far, `applied` throughout.
    pub fn start(&mut self, applied: &[f64; 4]) {
        self.applied = [*applied; PERIODS_MAX + 1];
    }

    /// The torques applied over the period that just ended.
    pub fn push(&mut self, applied: &[f64; 4]) {
        self.newest = (self.newest + 1) % (PERIODS_MAX + 1);
        self.applied[self.newest] = *applied;
    }

    /// What the readings lack over the lead [rad/s]: the spin the torques' change adds.
    pub fn added_spin(&self, v: &Vehicle, ts: f64) -> [f64; 4] {
        if self.periods == 0 {
            return [0.0; 4];
        }
        let ago = |j: usize| &self.applied[(self.newest + PERIODS_MAX + 1 - j) % (PERIODS_MAX + 1)];
        let then = ago(self.periods);
        core::array::from_fn(|i| {
            let change: f64 = (0..self.periods).map(|j| ago(j)[i] - then[i]).sum();
            ts * change / v.wheel_inertia
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A free wheel (no tire force) spun by torque steps, read `n` periods late: the carried
    /// reading is the wheel's spin now but for the torque at the reading's time held over the
    /// lead (the spin acceleration then, which the lead leaves out).
    #[test]
    fn a_free_wheel_read_late_is_carried_to_its_spin_now() {
        let v = Vehicle::default();
        let ts = 0.01;
        for n in 1..=PERIODS_MAX {
            let mut lead = Lead::new(n as f64);
            assert_eq!(lead.periods(), n);
            lead.start(&[0.0; 4]);
            let torque = |k: usize| if k >= 3 { [100.0, -50.0, 0.0, 20.0 * k as f64] } else { [0.0; 4] };
            // spin[k]: the free wheel's spin at the end of period k.
            let mut spin = [[10.0; 4]; 21];
            for k in 0..20 {
                let t = torque(k);
                spin[k + 1] = core::array::from_fn(|i| spin[k][i] + ts * t[i] / v.wheel_inertia);
                lead.push(&t);
                // The reading of n periods ago, carried.
                let k_read = (k + 1).saturating_sub(n);
                let added = lead.added_spin(&v, ts);
                let now: [f64; 4] = core::array::from_fn(|i| spin[k_read][i] + added[i]);
                if k + 1 >= n {
                    let then = torque(k_read.saturating_sub(1));
                    for i in 0..4 {
                        let expected = spin[k + 1][i] - n as f64 * ts * then[i] / v.wheel_inertia;
                        assert!(
                            (now[i] - expected).abs() < 1e-9,
                            "n {n} k {k} wheel {i}: {} vs {expected}",
                            now[i]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn no_lead_leads_nothing() {
        let v = Vehicle::default();
        let mut lead = Lead::new(0.0);
        assert_eq!(lead.periods(), 0);
        lead.push(&[500.0; 4]);
        assert_eq!(lead.added_spin(&v, 0.01), [0.0; 4]);
    }

    /// Started on a steady torque, the history holds it throughout: no lead before n pushes.
    #[test]
    fn a_steady_torque_from_the_start_needs_no_lead() {
        let v = Vehicle::default();
        let mut lead = Lead::new(5.0);
        assert_eq!(lead.periods(), 5);
        lead.start(&[-800.0; 4]);
        lead.push(&[-800.0; 4]);
        assert_eq!(lead.added_spin(&v, 0.01), [0.0; 4]);
        // Not started, the history's zeros would read as a torque step.
        let mut cold = Lead::new(5.0);
        cold.push(&[-800.0; 4]);
        assert!(cold.added_spin(&v, 0.01)[0] < -1.0);
    }
}
