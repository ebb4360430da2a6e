//! `[adaptive]`: the safety-requirements adaptive strategy's weights and slip limits, their
//! defaults, field table and the sideslip gate band.

use serde::{Deserialize, Serialize};

use super::Field;

/// Safety-requirements adaptive strategy, paper eqs. (19)–(21).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Adaptive {
    /// Γy = S1 ξ² + S2 for ξ ≤ 0 [-].
    pub s1: f64,
    /// Γy = S2 for ξ > 0 [-].
    pub s2: f64,
    /// Γγ = S3 − S4 Γy for ξ ≤ 0, S3 − S2 for ξ > 0 [-].
    pub s3: f64,
    /// See `s3`; Γγ is continuous at ξ = 0 only when S4 = 1 [-].
    pub s4: f64,
    /// Height ν of the slip-limit relaxation ζ [-].
    pub nu: f64,
    /// Steepness τ of the slip-limit relaxation ζ [-].
    pub tau: f64,
    /// Nominal slip-ratio limit κup [-].
    pub kappa_up: f64,
    /// No slip limit goes below this [-].
    pub kappa_floor: f64,
    /// No weight goes below this [-].
    pub weight_floor: f64,
    /// Sideslip gate on the ξ-driven rise of Γy: the rise applies in full once |β| exceeds the
    /// band's top and not at all below its bottom. The band is [`Adaptive::sideslip_gate_band`]:
    /// these two values times μ, the bottom no lower than `beta_gate_floor` [rad].
    /// 0 / 0 / 0 is the paper's strategy (no gate).
    pub beta_gate_low: f64,
    pub beta_gate_high: f64,
    pub beta_gate_floor: f64,
    /// (21) as the paper writes it: the unloaded axle's limit tightened to κup − ζ. False: the
    /// unloaded axle keeps κup, the loaded one still gets κup + ζ.
    pub tighten_unloaded: bool,
}

impl Default for Adaptive {
    fn default() -> Self {
        Adaptive {
            s1: 20.0,
            s2: 1.0,
            s3: 100.0,
            s4: 1.0,
            nu: 0.06,
            tau: 6.0,
            kappa_up: 0.10,
            kappa_floor: 0.02,
            weight_floor: 0.1,
            beta_gate_low: 0.05,
            beta_gate_high: 0.12,
            beta_gate_floor: 0.03,
            tighten_unloaded: false,
        }
    }
}

impl Adaptive {
    /// The sideslip band [rad] over which the ξ-driven rise of Γy fades in at friction `mu`.
    pub fn sideslip_gate_band(&self, mu: f64) -> (f64, f64) {
        let mu = mu.max(0.0);
        let lo = (self.beta_gate_low * mu).max(self.beta_gate_floor);
        let hi = lo + (self.beta_gate_high - self.beta_gate_low) * mu;
        (lo, hi)
    }

    pub fn fields(&self) -> [Field; 12] {
        [
            Field::new("adaptive.s1", self.s1, 0.0, 1e6, "-"),
            Field::new("adaptive.s2", self.s2, 0.0, 1e6, "-"),
            Field::new("adaptive.s3", self.s3, 0.0, 1e6, "-"),
            Field::new("adaptive.s4", self.s4, 0.0, 10.0, "-"),
            Field::new("adaptive.nu", self.nu, 0.0, 0.5, "-"),
            Field::new("adaptive.tau", self.tau, 0.0, 100.0, "-"),
            Field::new("adaptive.kappa_up", self.kappa_up, 0.005, 1.0, "-"),
            Field::new("adaptive.kappa_floor", self.kappa_floor, 0.001, 0.5, "-"),
            Field::new("adaptive.weight_floor", self.weight_floor, 0.0, 1e6, "-"),
            Field::new("adaptive.beta_gate_low", self.beta_gate_low, 0.0, 0.5, "rad"),
            Field::new("adaptive.beta_gate_high", self.beta_gate_high, 0.0, 0.5, "rad"),
            Field::new("adaptive.beta_gate_floor", self.beta_gate_floor, 0.0, 0.5, "rad"),
        ]
    }
}
