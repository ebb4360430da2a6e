//! `[lower]`: the lower-layer LMPC, its defaults and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// Lower-layer LMPC (paper Section III-B2, IV-B).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Lower {
    /// Horizon n (1–10).
    pub horizon: f64,
    /// Γκ: slip-ratio tracking.
    pub gamma_kappa: f64,
    /// ΓT: additional torque, per (ΔT / ΔTmax)².
    pub gamma_t: f64,
    /// Γρ: slack.
    pub gamma_rho: f64,
    /// Slack bound ρmax [-] (widened when the current slip needs more).
    pub slack_max: f64,
    /// Below this speed the NMPC controllers hand back zero additional torque [m/s].
    pub vx_active: f64,
    /// From this speed up their torque is applied in full; between the two it fades linearly
    /// (equal to `vx_active`: the paper's step) [m/s].
    pub vx_full: f64,
    /// Anti-lock / anti-spin slip loops (those of `esc`) on the lower layer's torques.
    pub slip_control: bool,
    /// Longitudinal relaxation length of the tire in the wheel model [m] (0: instant force).
    pub relaxation_length: f64,
}

impl Default for Lower {
    fn default() -> Self {
        Lower {
            horizon: 5.0,
            gamma_kappa: 1e4,
            gamma_t: 10.0,
            gamma_rho: 1e6,
            slack_max: 0.05,
            vx_active: 1.0,
            vx_full: 3.0,
            slip_control: true,
            relaxation_length: 0.15,
        }
    }
}

impl Lower {
    pub fn fields(&self) -> [Field; 8] {
        [
            Field::new("lower.horizon", self.horizon, 1.0, 10.0, "-"),
            Field::new("lower.gamma_kappa", self.gamma_kappa, 0.0, 1e9, "-"),
            Field::new("lower.gamma_t", self.gamma_t, 1e-6, 1e9, "-"),
            Field::new("lower.gamma_rho", self.gamma_rho, 1e-6, 1e12, "-"),
            Field::new("lower.slack_max", self.slack_max, 0.0, 1.0, "-"),
            Field::new("lower.vx_active", self.vx_active, 0.1, 30.0, "m/s"),
            Field::new("lower.vx_full", self.vx_full, 0.1, 30.0, "m/s"),
            Field::new("lower.relaxation_length", self.relaxation_length, 0.0, 2.0, "m"),
        ]
    }
}
