//! `[stability]`: the thresholds of the stability space and index, their defaults and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// Stability space and index (paper Section II, `docs/stability.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Stability {
    /// A tire is in its linear range while its local cornering stiffness is at least this share of
    /// its small-slip, free-rolling value at the same load [-].
    pub linear_stiffness_ratio: f64,
    /// Controllable while det[Bo, Ao Bo] is at least this share of its value for the car running
    /// straight at the same speed [-].
    pub controllability_ratio: f64,
    /// Below this speed the index is not evaluated (reported as 1, region "inactive") [m/s].
    pub vx_min: f64,
}

impl Default for Stability {
    fn default() -> Self {
        Stability { linear_stiffness_ratio: 0.5, controllability_ratio: 0.05, vx_min: 3.0 }
    }
}

impl Stability {
    pub fn fields(&self) -> [Field; 3] {
        [
            Field::new("stability.linear_stiffness_ratio", self.linear_stiffness_ratio, 0.01, 0.99, "-"),
            Field::new("stability.controllability_ratio", self.controllability_ratio, 1e-6, 0.9, "-"),
            Field::new("stability.vx_min", self.vx_min, 0.1, 30.0, "m/s"),
        ]
    }
}
