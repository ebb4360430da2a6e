//! `[upper]`: the upper-layer NMPC and its yaw-rate reference, their defaults, field table and
//! the reference's understeer gradient.

use serde::{Deserialize, Serialize};

use super::Field;

/// Upper-layer NMPC (paper Section III-B1, IV-A).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Upper {
    /// Discretization step Ts [s].
    pub ts: f64,
    /// Horizon N (5–50).
    pub horizon: f64,
    /// Γu: slip-ratio effort weight.
    pub gamma_u: f64,
    /// Γdu: slip-ratio rate weight.
    pub gamma_du: f64,
    /// Fixed Γγ and Γy of controller B.
    pub gamma_r_fixed: f64,
    pub gamma_y_fixed: f64,
    /// Lateral-speed bound V̄y = Vx tan(atan(beta_factor μ g)) (the friction limit on sideslip).
    pub beta_factor: f64,
    /// Barrier height ν̃ as a multiple of V̄y² [-].
    pub barrier_height: f64,
    /// Barrier steepness τ̃ [-].
    pub barrier_steepness: f64,
    /// PMP: most iterations, tolerance on ‖λ(N+1)‖ relative to 1 + ‖λ(1)‖, time cap [s].
    pub max_iter: f64,
    pub tol: f64,
    pub max_time: f64,
    /// Understeer gradient of the yaw-rate reference, Kus [rad/(m/s²)]: the reference model's
    /// stability factor is Kus / L. 0 is the paper's neutral bicycle.
    pub reference_understeer: f64,
    /// Its growth with speed, Kus(Vx) = reference_understeer + this · Vx² [rad/(m/s²)/(m/s)²]
    /// (aerodynamic load and the drive force that holds speed add understeer; 0 by default,
    /// `evsc calibrate` fits it).
    pub reference_understeer_speed: f64,
    /// Its growth with lateral acceleration: the reference's steady characteristic is
    /// δ − Lγ/Vx = Kus(Vx) Ay + this · Ay³, used through the secant Kus(Vx) + this · Ay² at the
    /// reference's own lateral acceleration Vx γref [rad·s⁴/m³] (0 by default: linear; `evsc
    /// calibrate` fits it from the ramp steers: a car's understeer at 0.6 g is 1.4–2 times its
    /// linear one).
    pub reference_understeer_cubic: f64,
    /// The upper layer's prediction model steers like the reference's bicycle: each axle's
    /// lateral tire scale moved to the reference's stiffnesses (with its understeer gradient,
    /// learnt or calibrated). Off: the tire as declared (the paper's: the LuGre model is the same
    /// on both axles, a neutral car), so the NMPC predicts yaw an understeering car does not have
    /// and brakes it below the reference.
    pub model_understeer: bool,
    /// Track the reference model's steady lateral speed Vy,ref = γref (Lr − m Lf Vx² / (Cr L))
    /// instead of the paper's Vy,ref = 0.
    pub vy_reference: bool,
}

impl Default for Upper {
    fn default() -> Self {
        Upper {
            ts: 0.01,
            horizon: 10.0,
            gamma_u: 50.0,
            gamma_du: 100.0,
            gamma_r_fixed: 99.0,
            gamma_y_fixed: 1.0,
            beta_factor: 0.02,
            barrier_height: 1.0,
            barrier_steepness: 10.0,
            max_iter: 30.0,
            tol: 1e-8,
            // No wall-clock cap: the iterations are the budget, the same on any machine.
            max_time: 0.0,
            // The compact's calibration: `evsc calibrate` on its `--drive` logs, realistic sensors
            // (docs/calibration.md); the online adaptation takes it as its prior.
            reference_understeer: 0.00117,
            reference_understeer_speed: 0.0,
            reference_understeer_cubic: 0.0000104,
            model_understeer: true,
            vy_reference: true,
        }
    }
}

impl Upper {
    /// The reference's understeer gradient at speed `vx` [rad/(m/s²)], never below zero.
    pub fn understeer_at(&self, vx: f64) -> f64 {
        (self.reference_understeer + self.reference_understeer_speed * vx * vx).max(0.0)
    }

    /// The secant understeer gradient of the reference's characteristic at lateral acceleration
    /// `ay` [m/s²] over a gradient `kus` [rad/(m/s²)], never below zero.
    pub fn understeer_at_level(&self, kus: f64, ay: f64) -> f64 {
        (kus + self.reference_understeer_cubic * ay * ay).max(0.0)
    }

    pub fn fields(&self) -> [Field; 15] {
        [
            Field::new("upper.ts", self.ts, 1e-3, 0.1, "s"),
            Field::new("upper.horizon", self.horizon, 5.0, 50.0, "-"),
            Field::new("upper.gamma_u", self.gamma_u, 1e-3, 1e6, "-"),
            Field::new("upper.gamma_du", self.gamma_du, 0.0, 1e6, "-"),
            Field::new("upper.gamma_r_fixed", self.gamma_r_fixed, 0.0, 1e6, "-"),
            Field::new("upper.gamma_y_fixed", self.gamma_y_fixed, 0.0, 1e6, "-"),
            Field::new("upper.beta_factor", self.beta_factor, 1e-3, 1.0, "s²/m"),
            Field::new("upper.barrier_height", self.barrier_height, 0.0, 1e3, "-"),
            Field::new("upper.barrier_steepness", self.barrier_steepness, 0.1, 100.0, "-"),
            Field::new("upper.max_iter", self.max_iter, 1.0, 1000.0, "-"),
            Field::new("upper.tol", self.tol, 1e-14, 1e-2, "-"),
            Field::new("upper.max_time", self.max_time, 0.0, 1.0, "s"),
            Field::new("upper.reference_understeer", self.reference_understeer, 0.0, 0.02, "rad/(m/s²)"),
            Field::new(
                "upper.reference_understeer_speed",
                self.reference_understeer_speed,
                -1e-5,
                1e-5,
                "rad·s²/m³",
            ),
            Field::new(
                "upper.reference_understeer_cubic",
                self.reference_understeer_cubic,
                -1e-4,
                1e-3,
                "rad·s⁴/m³",
            ),
        ]
    }
}
