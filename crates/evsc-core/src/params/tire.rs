//! `[tire]`: the controllers' steady-state LuGre tire, its defaults, field table and helpers
//! (per-wheel lateral scale, the decay coefficient ρ and its range).

use serde::{Deserialize, Serialize};

use super::Field;

/// Steady-state combined-slip LuGre tire, paper eqs. (2)–(5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Tire {
    /// Rubber longitudinal/lateral stiffness σ0 [1/m].
    pub sigma0: f64,
    /// Viscous (rubber damping) term σ1 [s/m].
    pub sigma1: f64,
    /// Load-distribution term σ2 [1/m]; small-slip stiffness per unit load ≈ σ0/σ2.
    pub sigma2: f64,
    /// Stribeck curve value at zero slip velocity, C1 [-] (multiplies μ).
    pub stribeck_c1: f64,
    /// Stribeck curve value at large slip velocity, C2 [-] (multiplies μ).
    pub stribeck_c2: f64,
    /// Stribeck velocity C3 [m/s].
    pub stribeck_c3: f64,
    /// Lateral-force decay with longitudinal force, ρ = c1 μ + c2: the c1 [-].
    pub decay_c1: f64,
    /// Lateral-force decay with longitudinal force, ρ = c1 μ + c2: the c2 [-].
    pub decay_c2: f64,
    /// Each axle's lateral stiffness as a multiple of σ0 (anisotropic LuGre: the lateral slip
    /// velocity counts this many times in the slip norm), front and rear [-]. 1: both axles on the
    /// same isotropic tire; `evsc calibrate` fits them to the car's axles. The peak is unchanged.
    pub lateral_scale_front: f64,
    pub lateral_scale_rear: f64,
}

impl Default for Tire {
    /// Calibrated set (see `docs/parameters.md`, "Tire calibration").
    fn default() -> Self {
        Tire {
            sigma0: 46.0,
            sigma1: 0.0018,
            sigma2: 2.0,
            stribeck_c1: 2.75,
            stribeck_c2: 0.60,
            stribeck_c3: 1.5,
            decay_c1: 0.36,
            decay_c2: 0.34,
            lateral_scale_front: 1.0,
            lateral_scale_rear: 1.0,
        }
    }
}

impl Tire {
    /// Every numeric field with its allowed range.
    pub fn fields(&self) -> [Field; 10] {
        [
            Field::new("tire.sigma0", self.sigma0, 1.0, 10_000.0, "1/m"),
            Field::new("tire.sigma1", self.sigma1, 0.0, 1.0, "s/m"),
            Field::new("tire.sigma2", self.sigma2, 1e-3, 1000.0, "1/m"),
            Field::new("tire.stribeck_c1", self.stribeck_c1, 0.1, 3.0, "-"),
            Field::new("tire.stribeck_c2", self.stribeck_c2, 0.1, 3.0, "-"),
            Field::new("tire.stribeck_c3", self.stribeck_c3, 1e-3, 100.0, "m/s"),
            Field::new("tire.decay_c1", self.decay_c1, -5.0, 5.0, "-"),
            Field::new("tire.decay_c2", self.decay_c2, -5.0, 5.0, "-"),
            Field::new("tire.lateral_scale_front", self.lateral_scale_front, 0.2, 5.0, "-"),
            Field::new("tire.lateral_scale_rear", self.lateral_scale_rear, 0.2, 5.0, "-"),
        ]
    }

    /// Lateral stiffness scale of wheel `i` (fl, fr, rl, rr): the front's for 0 and 1.
    pub fn lateral_scale(&self, i: usize) -> f64 {
        if i < 2 {
            self.lateral_scale_front
        } else {
            self.lateral_scale_rear
        }
    }

    /// Attenuation coefficient of the modified tire, ρ = c1 μ + c2 (paper eq. (5)).
    pub fn decay_rho(&self, mu: f64) -> f64 {
        self.decay_c1 * mu + self.decay_c2
    }
}

/// Allowed range of the decay coefficient ρ = c1 μ + c2 over [`MU_RANGE`](super::MU_RANGE).
pub const RHO_RANGE: (f64, f64) = (0.0, 2.0);
