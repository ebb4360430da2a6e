//! `[online]`: the online adaptation of the car's linear handling, its defaults and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// Online adaptation of the car's linear handling (`crate::online`): the understeer gradient
/// and the axle cornering stiffnesses estimated while driving, used by the NMPC controllers in
/// the yaw-rate reference and the stability space.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Online {
    /// Adapt while driving. On by default: the declared car is a prior, not a calibration.
    /// `evsc calibrate` writes `false` beside the values it identified (and `--params paper` has
    /// it off, as the paper's constants).
    pub enabled: bool,
    /// Use the adapted axle stiffnesses in the stability space too (not only in the reference).
    pub stability_space: bool,
    /// Time constant of the exponential forgetting while excited [s].
    pub memory: f64,
    /// Cut-off of the regression's low-pass filter [Hz] (also differentiates the yaw rate).
    pub filter: f64,
    /// Linear range: updated from this speed [m/s] …
    pub speed_min: f64,
    /// … from this filtered |Ay| [m/s²] …
    pub ay_min: f64,
    /// … up to this share of μ g (frozen nearer the limit) …
    pub ay_share: f64,
    /// … with |Ax| at most this [m/s²] (braking and driving shift the loads) …
    pub ax_max: f64,
    /// … and the controller's own filtered yaw moment at most this [N·m]: learnt from the car,
    /// not from the controller.
    pub mz_max: f64,
    /// Excited time after which the estimate replaces the prior in full [s] (linearly before).
    pub settle: f64,
    /// Estimated axle stiffnesses stay within this factor of the prior's, either way [-].
    pub stiffness_bound: f64,
}

impl Default for Online {
    fn default() -> Self {
        Online {
            enabled: true,
            stability_space: false,
            memory: 30.0,
            filter: 1.5,
            speed_min: 8.0,
            ay_min: 0.6,
            ay_share: 0.45,
            ax_max: 1.5,
            mz_max: 300.0,
            settle: 8.0,
            stiffness_bound: 2.5,
        }
    }
}

impl Online {
    pub fn fields(&self) -> [Field; 9] {
        [
            Field::new("online.memory", self.memory, 1.0, 3600.0, "s"),
            Field::new("online.filter", self.filter, 0.2, 10.0, "Hz"),
            Field::new("online.speed_min", self.speed_min, 1.0, 60.0, "m/s"),
            Field::new("online.ay_min", self.ay_min, 0.05, 5.0, "m/s²"),
            Field::new("online.ay_share", self.ay_share, 0.05, 0.9, "-"),
            Field::new("online.ax_max", self.ax_max, 0.0, 10.0, "m/s²"),
            Field::new("online.mz_max", self.mz_max, 0.0, 50_000.0, "N·m"),
            Field::new("online.settle", self.settle, 0.1, 600.0, "s"),
            Field::new("online.stiffness_bound", self.stiffness_bound, 1.01, 10.0, "-"),
        ]
    }
}
