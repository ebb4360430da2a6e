//! Typed parameter sets: vehicle, LuGre tire, road and the controllers' sections.
//!
//! Every struct deserializes with `#[serde(default, deny_unknown_fields)]`: a key left out keeps its
//! default, an unknown key is an error. The defaults are the "E70-like" set documented, value by value,
//! in `docs/parameters.md`. [`Params::validate`] checks every value against a physical range.

use core::fmt;
use serde::{Deserialize, Serialize};

/// Vehicle body, wheels, motors and resistances.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Vehicle {
    /// Total mass m [kg].
    pub mass: f64,
    /// Yaw moment of inertia Iz [kg·m²].
    pub yaw_inertia: f64,
    /// CG to front axle Lf [m].
    pub lf: f64,
    /// CG to rear axle Lr [m].
    pub lr: f64,
    /// Track width d (same front and rear) [m].
    pub track: f64,
    /// Overall body width, for cone placement [m].
    pub width: f64,
    /// CG height above ground h [m].
    pub cg_height: f64,
    /// Effective rolling radius Re [m].
    pub wheel_radius: f64,
    /// Spin inertia of one wheel with its in-wheel motor rotor Iw [kg·m²].
    pub wheel_inertia: f64,
    /// Handwheel angle / road-wheel angle [-].
    pub steering_ratio: f64,
    /// Limit of the additional torque ΔT on each wheel [N·m].
    pub torque_add_max: f64,
    /// First-order time constant of a motor's torque response [s].
    pub motor_time_constant: f64,
    /// Frontal area A [m²].
    pub drag_area: f64,
    /// Aerodynamic drag coefficient Cd [-].
    pub drag_coefficient: f64,
    /// Rolling-resistance coefficient f_r [-] (force = f_r · Fz).
    pub rolling_resistance: f64,
}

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

/// Road surface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Road {
    /// Tire–road friction coefficient μ [-].
    pub mu: f64,
}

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

/// The ESC baseline controller `esc` (`docs/esc.md`): yaw-rate PID with deadband, sideslip limit,
/// differential motor torque on one axle, per-wheel slip control.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Esc {
    /// Understeer gradient of the controller's reference model, Kus [rad/(m/s²)] (0: the neutral
    /// reference of the NMPC).
    pub understeer_gradient: f64,
    /// Yaw-rate deadband floor [rad/s].
    pub deadband: f64,
    /// Speed-dependent part of the deadband, as a lateral-acceleration error [m/s²]: the deadband is
    /// `deadband + deadband_ay / Vx`.
    pub deadband_ay: f64,
    /// Proportional gain, yaw acceleration per yaw-rate error [1/s] (Mz = Iz · kp · e).
    pub kp: f64,
    /// Integral gain [1/s²].
    pub ki: f64,
    /// Derivative gain on the filtered error [-].
    pub kd: f64,
    /// Leak of the integral [1/s]: it forgets an old error with this rate.
    pub leak: f64,
    /// Time constant of the error and sideslip filters feeding the derivatives [s].
    pub filter: f64,
    /// Share of the demand applied when it corrects understeer [-].
    pub understeer_gain: f64,
    /// Allowed sideslip at μ = 1 [rad]; tan β_max scales with μ.
    pub beta_max: f64,
    /// Allowed sideslip never below this [rad].
    pub beta_min: f64,
    /// Sideslip is judged at β + horizon · β' [s].
    pub beta_horizon: f64,
    /// Yaw acceleration per radian of sideslip beyond the limit [1/s²].
    pub k_beta: f64,
    /// Limit of the yaw-moment demand [N·m].
    pub mz_max: f64,
    /// Only brake the wheel on the side the moment needs (no drive torque on the other wheel).
    pub brake_only: bool,
    /// Slip-ratio threshold of anti-lock and anti-spin control, front and rear wheels [-].
    pub slip_target_front: f64,
    pub slip_target_rear: f64,
    /// Under braking, release both rear wheels as much as the one that needs most (select-low).
    pub rear_select_low: bool,
    /// Smallest slip speed the slip control acts on [m/s] (the threshold is at least this / Vx).
    pub slip_speed: f64,
    /// A wheel's slip control ends once its correction is back to zero and its slip is this far
    /// inside the threshold [-].
    pub slip_hysteresis: f64,
    /// The slip loop acts on the slip predicted this far ahead from its rate of rise [s].
    pub slip_horizon: f64,
    /// Slip-loop proportional gain, per Iw Vx / Re [1/s]: the bandwidth of the slip dynamics.
    pub slip_kp: f64,
    /// Slip-loop integral gain [N·m/s per unit slip].
    pub slip_ki: f64,
    /// Below this speed the controller is inactive [m/s].
    pub vx_min: f64,
    /// Slip control reaches full strength at this speed, fading in from `vx_min` [m/s].
    pub vx_slip: f64,
    /// Yaw control reaches full strength at this speed, fading in from `vx_min` [m/s].
    pub vx_yaw: f64,
}

impl Default for Esc {
    fn default() -> Self {
        Esc {
            understeer_gradient: 0.002,
            deadband: 0.02,
            deadband_ay: 0.5,
            kp: 8.0,
            ki: 20.0,
            kd: 0.3,
            leak: 1.0,
            filter: 0.03,
            understeer_gain: 0.5,
            beta_max: 0.14,
            beta_min: 0.04,
            beta_horizon: 0.2,
            k_beta: 30.0,
            mz_max: 3000.0,
            brake_only: false,
            slip_target_front: 0.10,
            slip_target_rear: 0.08,
            rear_select_low: true,
            slip_speed: 0.3,
            slip_hysteresis: 0.03,
            slip_kp: 60.0,
            slip_ki: 50_000.0,
            slip_horizon: 0.03,
            vx_min: 0.5,
            vx_slip: 1.5,
            vx_yaw: 5.0,
        }
    }
}

impl Esc {
    pub fn fields(&self) -> [Field; 24] {
        [
            Field::new("esc.understeer_gradient", self.understeer_gradient, 0.0, 0.02, "rad/(m/s²)"),
            Field::new("esc.deadband", self.deadband, 0.0, 0.5, "rad/s"),
            Field::new("esc.deadband_ay", self.deadband_ay, 0.0, 5.0, "m/s²"),
            Field::new("esc.kp", self.kp, 0.0, 100.0, "1/s"),
            Field::new("esc.ki", self.ki, 0.0, 1000.0, "1/s²"),
            Field::new("esc.kd", self.kd, 0.0, 10.0, "-"),
            Field::new("esc.leak", self.leak, 0.0, 100.0, "1/s"),
            Field::new("esc.filter", self.filter, 0.001, 1.0, "s"),
            Field::new("esc.understeer_gain", self.understeer_gain, 0.0, 1.0, "-"),
            Field::new("esc.beta_max", self.beta_max, 0.005, 0.5, "rad"),
            Field::new("esc.beta_min", self.beta_min, 0.005, 0.5, "rad"),
            Field::new("esc.beta_horizon", self.beta_horizon, 0.0, 2.0, "s"),
            Field::new("esc.k_beta", self.k_beta, 0.0, 1000.0, "1/s²"),
            Field::new("esc.mz_max", self.mz_max, 0.0, 50_000.0, "N·m"),
            Field::new("esc.slip_target_front", self.slip_target_front, 0.02, 0.5, "-"),
            Field::new("esc.slip_target_rear", self.slip_target_rear, 0.02, 0.5, "-"),
            Field::new("esc.slip_speed", self.slip_speed, 0.0, 5.0, "m/s"),
            Field::new("esc.slip_hysteresis", self.slip_hysteresis, 0.0, 0.2, "-"),
            Field::new("esc.slip_horizon", self.slip_horizon, 0.0, 0.5, "s"),
            Field::new("esc.slip_kp", self.slip_kp, 0.0, 1000.0, "1/s"),
            Field::new("esc.slip_ki", self.slip_ki, 0.0, 1e6, "N·m/s"),
            Field::new("esc.vx_min", self.vx_min, 0.1, 30.0, "m/s"),
            Field::new("esc.vx_slip", self.vx_slip, 0.1, 30.0, "m/s"),
            Field::new("esc.vx_yaw", self.vx_yaw, 0.1, 30.0, "m/s"),
        ]
    }
}

/// The state estimator (`crate::estimation`): vehicle speed, lateral velocity and road friction
/// from the sensors a production car has (`docs/estimation.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Estimation {
    /// The controllers run on the estimator's Vx, Vy and μ instead of the measurement's own
    /// (off by default: the paper assumes them known).
    pub enabled: bool,
    /// Gain of the speed estimate's correction toward the reliable wheels [1/s].
    pub speed_gain: f64,
    /// Gain of the longitudinal accelerometer's bias estimate [1/s²].
    pub ax_bias_gain: f64,
    /// A wheel whose circumferential acceleration differs from Ax by more is spinning up or
    /// locking and is left out of the speed estimate [m/s²].
    pub wheel_accel_outlier: f64,
    /// Process noise of Vy in the lateral filter [m/s^1.5] (accelerometer noise and unmodelled
    /// dynamics of the kinematic integration).
    pub vy_process: f64,
    /// Random walk of the lateral accelerometer's offset [m/s^2.5].
    pub ay_bias_process: f64,
    /// Standard deviation of the tire model's lateral acceleration in the linear range [m/s²].
    pub ay_model_noise: f64,
    /// Its growth at the friction limit [m/s²] (× utilisation²): the model is poorest there.
    pub ay_model_noise_limit: f64,
    /// Friction assumed until the tires have been used enough to tell [-].
    pub mu_initial: f64,
    /// Random walk of each wheel's friction estimate [1/√s].
    pub mu_process: f64,
    /// Standard deviation of a wheel's measured force utilisation |F|/Fz [-].
    pub mu_noise: f64,
    /// Body roll per lateral acceleration that the accelerometers see [rad/(m/s²)] (0 by default:
    /// the exact states have no roll in them; the `realistic` set gives the car's).
    pub roll_gradient: f64,
    /// Body pitch per longitudinal acceleration [rad/(m/s²)].
    pub pitch_gradient: f64,
    /// Time constant of the gyro's offset learning against the rear wheels' yaw rate [s].
    pub gyro_bias_tau: f64,
    /// Gyro and wheel yaw rate disagreeing by more in calm driving is a gyro fault [rad/s].
    pub gyro_fault: f64,
    /// How long a symptom must last to be a fault [s].
    pub fault_time: f64,
    /// The estimator's tire (`estimation::tire`), fitted to the car's tire at 4 kN: cornering
    /// stiffness per load [1/rad] and its relative change per relative load change [-].
    pub tire_cornering_stiffness: f64,
    pub tire_cornering_load: f64,
    /// Longitudinal slip stiffness per load [-] and its load sensitivity [-].
    pub tire_slip_stiffness: f64,
    pub tire_slip_load: f64,
    /// Peaks per μ Fz, lateral and longitudinal [-], and their load sensitivity [-].
    pub tire_peak_lateral: f64,
    pub tire_peak_longitudinal: f64,
    pub tire_peak_load: f64,
    /// Magic Formula shape C and curvature E, lateral and longitudinal [-].
    pub tire_shape_lateral: f64,
    pub tire_curvature_lateral: f64,
    /// Change of the lateral curvature E per relative load change [-].
    pub tire_curvature_load: f64,
    pub tire_shape_longitudinal: f64,
    pub tire_curvature_longitudinal: f64,
}

impl Default for Estimation {
    fn default() -> Self {
        Estimation {
            enabled: false,
            speed_gain: 4.0,
            ax_bias_gain: 0.5,
            wheel_accel_outlier: 2.5,
            vy_process: 0.15,
            ay_bias_process: 0.02,
            ay_model_noise: 0.05,
            ay_model_noise_limit: 0.6,
            mu_initial: 0.9,
            mu_process: 0.3,
            mu_noise: 0.1,
            roll_gradient: 0.0,
            pitch_gradient: 0.0,
            gyro_bias_tau: 1.0,
            gyro_fault: 0.035,
            fault_time: 0.3,
            tire_cornering_stiffness: 14.7,
            tire_cornering_load: -0.70,
            tire_slip_stiffness: 32.2,
            tire_slip_load: 0.19,
            tire_peak_lateral: 0.92,
            tire_peak_longitudinal: 1.06,
            tire_peak_load: -0.09,
            tire_shape_lateral: 1.30,
            tire_curvature_lateral: -0.71,
            tire_curvature_load: -1.42,
            tire_shape_longitudinal: 1.65,
            tire_curvature_longitudinal: 0.61,
        }
    }
}

impl Estimation {
    pub fn fields(&self) -> [Field; 27] {
        [
            Field::new("estimation.speed_gain", self.speed_gain, 0.0, 100.0, "1/s"),
            Field::new("estimation.ax_bias_gain", self.ax_bias_gain, 0.0, 100.0, "1/s²"),
            Field::new("estimation.wheel_accel_outlier", self.wheel_accel_outlier, 0.1, 50.0, "m/s²"),
            Field::new("estimation.vy_process", self.vy_process, 1e-4, 10.0, "m/s^1.5"),
            Field::new("estimation.ay_bias_process", self.ay_bias_process, 0.0, 1.0, "m/s^2.5"),
            Field::new("estimation.ay_model_noise", self.ay_model_noise, 1e-3, 10.0, "m/s²"),
            Field::new("estimation.ay_model_noise_limit", self.ay_model_noise_limit, 0.0, 100.0, "m/s²"),
            Field::new("estimation.mu_initial", self.mu_initial, MU_RANGE.0, MU_RANGE.1, "-"),
            Field::new("estimation.mu_process", self.mu_process, 0.0, 10.0, "1/√s"),
            Field::new("estimation.mu_noise", self.mu_noise, 1e-3, 1.0, "-"),
            Field::new("estimation.roll_gradient", self.roll_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("estimation.pitch_gradient", self.pitch_gradient, 0.0, 0.05, "rad/(m/s²)"),
            Field::new("estimation.gyro_bias_tau", self.gyro_bias_tau, 0.1, 1000.0, "s"),
            Field::new("estimation.gyro_fault", self.gyro_fault, 1e-3, 1.0, "rad/s"),
            Field::new("estimation.fault_time", self.fault_time, 0.01, 10.0, "s"),
            Field::new(
                "estimation.tire_cornering_stiffness",
                self.tire_cornering_stiffness,
                1.0,
                100.0,
                "1/rad",
            ),
            Field::new("estimation.tire_cornering_load", self.tire_cornering_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_slip_stiffness", self.tire_slip_stiffness, 1.0, 200.0, "-"),
            Field::new("estimation.tire_slip_load", self.tire_slip_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_peak_lateral", self.tire_peak_lateral, 0.3, 2.0, "-"),
            Field::new("estimation.tire_peak_longitudinal", self.tire_peak_longitudinal, 0.3, 2.0, "-"),
            Field::new("estimation.tire_peak_load", self.tire_peak_load, -0.9, 0.9, "-"),
            Field::new("estimation.tire_shape_lateral", self.tire_shape_lateral, 1.0, 1.9, "-"),
            Field::new("estimation.tire_curvature_lateral", self.tire_curvature_lateral, -5.0, 0.95, "-"),
            Field::new("estimation.tire_curvature_load", self.tire_curvature_load, -5.0, 5.0, "-"),
            Field::new("estimation.tire_shape_longitudinal", self.tire_shape_longitudinal, 1.0, 1.9, "-"),
            Field::new(
                "estimation.tire_curvature_longitudinal",
                self.tire_curvature_longitudinal,
                -5.0,
                0.95,
                "-",
            ),
        ]
    }
}

/// The whole parameter set, as one TOML file: `[vehicle]`, `[tire]`, `[road]`, `[stability]`,
/// `[adaptive]`, `[upper]`, `[lower]`, `[esc]`, `[estimation]`.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    pub vehicle: Vehicle,
    pub tire: Tire,
    pub road: Road,
    pub stability: Stability,
    pub adaptive: Adaptive,
    pub upper: Upper,
    pub lower: Lower,
    pub esc: Esc,
    pub estimation: Estimation,
    pub online: Online,
    pub plausibility: Plausibility,
}

impl Default for Vehicle {
    /// The E70-like compact EV (sources in `docs/parameters.md`).
    fn default() -> Self {
        Vehicle {
            mass: 1650.0,
            yaw_inertia: 2700.0,
            lf: 1.20,
            lr: 1.50,
            track: 1.50,
            width: 1.725,
            cg_height: 0.55,
            wheel_radius: 0.31,
            wheel_inertia: 1.2,
            steering_ratio: 16.0,
            torque_add_max: 600.0,
            motor_time_constant: 0.02,
            drag_area: 2.2,
            drag_coefficient: 0.30,
            rolling_resistance: 0.012,
        }
    }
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

impl Default for Road {
    fn default() -> Self {
        Road { mu: 0.85 }
    }
}

impl Vehicle {
    /// Wheelbase L = Lf + Lr [m].
    pub fn wheelbase(&self) -> f64 {
        self.lf + self.lr
    }

    /// Every numeric field with its allowed range.
    pub fn fields(&self) -> [Field; 15] {
        [
            Field::new("vehicle.mass", self.mass, 100.0, 10_000.0, "kg"),
            Field::new("vehicle.yaw_inertia", self.yaw_inertia, 50.0, 50_000.0, "kg·m²"),
            Field::new("vehicle.lf", self.lf, 0.2, 5.0, "m"),
            Field::new("vehicle.lr", self.lr, 0.2, 5.0, "m"),
            Field::new("vehicle.track", self.track, 0.5, 3.0, "m"),
            Field::new("vehicle.width", self.width, 0.5, 3.5, "m"),
            Field::new("vehicle.cg_height", self.cg_height, 0.1, 2.0, "m"),
            Field::new("vehicle.wheel_radius", self.wheel_radius, 0.1, 1.0, "m"),
            Field::new("vehicle.wheel_inertia", self.wheel_inertia, 0.05, 20.0, "kg·m²"),
            Field::new("vehicle.steering_ratio", self.steering_ratio, 1.0, 40.0, "-"),
            Field::new("vehicle.torque_add_max", self.torque_add_max, 0.0, 5000.0, "N·m"),
            Field::new("vehicle.motor_time_constant", self.motor_time_constant, 0.0, 1.0, "s"),
            Field::new("vehicle.drag_area", self.drag_area, 0.3, 15.0, "m²"),
            Field::new("vehicle.drag_coefficient", self.drag_coefficient, 0.05, 2.0, "-"),
            Field::new("vehicle.rolling_resistance", self.rolling_resistance, 0.0, 0.1, "-"),
        ]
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

impl Road {
    /// Every numeric field with its allowed range.
    pub fn fields(&self) -> [Field; 1] {
        [Field::new("road.mu", self.mu, 0.05, 1.5, "-")]
    }
}

/// Ranges for the friction coefficient μ wherever it is given (road, command line, sweeps).
pub const MU_RANGE: (f64, f64) = (0.05, 1.5);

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

/// The plausibility checks in front of every controller (`crate::plausibility`): each signal's
/// physical range and rate limit, the yaw rate's cross-check, and the fault and recovery times
/// (sources in `docs/reliability.md`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Plausibility {
    /// |yaw rate| at most [rad/s] (a spinning car stays below 2.5).
    pub yaw_rate_max: f64,
    /// |Ax|, |Ay| at most [m/s²] (3 g: beyond any tire, within any accelerometer's range).
    pub accel_max: f64,
    /// Wheel circumferential speed |ω R| at most [m/s].
    pub wheel_speed_max: f64,
    /// |handwheel angle| at most [rad] (the road-wheel angle times the steering ratio).
    pub handwheel_max: f64,
    /// Vx within [vx_min, vx_max] [m/s] and |Vy| at most vy_max [m/s] (states mode).
    pub vx_min: f64,
    pub vx_max: f64,
    pub vy_max: f64,
    /// |driver torque| per wheel at most [N·m].
    pub torque_driver_max: f64,
    /// Rate limits: yaw acceleration [rad/s²], jerk of Ax, Ay [m/s³], wheel acceleration
    /// [rad/s²], handwheel rate [rad/s], Vx and Vy rates [m/s²]. A signal further from its last
    /// plausible value than the limit times the time since is implausible.
    pub yaw_accel_max: f64,
    pub jerk_max: f64,
    pub wheel_accel_max: f64,
    pub handwheel_rate_max: f64,
    pub vx_rate_max: f64,
    pub vy_rate_max: f64,
    /// The yaw rate is implausible when it differs by more than this [rad/s] (plus 30 % of
    /// itself) from both the rear wheels' speed difference and Ay/Vx while those two agree
    /// within it, for 0.15 s, above 5 m/s.
    pub yaw_cross_tolerance: f64,
    /// A signal implausible for longer than this is a latched fault: passive, status 4 [s].
    pub fault_time: f64,
    /// A latched fault ends once every signal has been plausible this long [s].
    pub recovery_time: f64,
}

impl Default for Plausibility {
    fn default() -> Self {
        Plausibility {
            yaw_rate_max: 3.0,
            accel_max: 30.0,
            wheel_speed_max: 120.0,
            handwheel_max: 15.0,
            vx_min: -20.0,
            vx_max: 120.0,
            vy_max: 40.0,
            torque_driver_max: 10_000.0,
            yaw_accel_max: 40.0,
            jerk_max: 3000.0,
            wheel_accel_max: 3000.0,
            handwheel_rate_max: 40.0,
            vx_rate_max: 40.0,
            vy_rate_max: 80.0,
            yaw_cross_tolerance: 0.15,
            fault_time: 0.2,
            recovery_time: 0.2,
        }
    }
}

impl Plausibility {
    pub fn fields(&self) -> [Field; 17] {
        [
            Field::new("plausibility.yaw_rate_max", self.yaw_rate_max, 0.1, 100.0, "rad/s"),
            Field::new("plausibility.accel_max", self.accel_max, 1.0, 1000.0, "m/s²"),
            Field::new("plausibility.wheel_speed_max", self.wheel_speed_max, 1.0, 1000.0, "m/s"),
            Field::new("plausibility.handwheel_max", self.handwheel_max, 0.1, 100.0, "rad"),
            Field::new("plausibility.vx_min", self.vx_min, -1000.0, 0.0, "m/s"),
            Field::new("plausibility.vx_max", self.vx_max, 1.0, 1000.0, "m/s"),
            Field::new("plausibility.vy_max", self.vy_max, 0.1, 1000.0, "m/s"),
            Field::new("plausibility.torque_driver_max", self.torque_driver_max, 1.0, 1e6, "N·m"),
            Field::new("plausibility.yaw_accel_max", self.yaw_accel_max, 0.1, 1e5, "rad/s²"),
            Field::new("plausibility.jerk_max", self.jerk_max, 1.0, 1e6, "m/s³"),
            Field::new("plausibility.wheel_accel_max", self.wheel_accel_max, 1.0, 1e6, "rad/s²"),
            Field::new("plausibility.handwheel_rate_max", self.handwheel_rate_max, 0.1, 1e4, "rad/s"),
            Field::new("plausibility.vx_rate_max", self.vx_rate_max, 0.1, 1e4, "m/s²"),
            Field::new("plausibility.vy_rate_max", self.vy_rate_max, 0.1, 1e4, "m/s²"),
            Field::new("plausibility.yaw_cross_tolerance", self.yaw_cross_tolerance, 0.01, 100.0, "rad/s"),
            Field::new("plausibility.fault_time", self.fault_time, 0.0, 10.0, "s"),
            Field::new("plausibility.recovery_time", self.recovery_time, 0.0, 10.0, "s"),
        ]
    }
}

/// Allowed range of the decay coefficient ρ = c1 μ + c2 over [`MU_RANGE`].
pub const RHO_RANGE: (f64, f64) = (0.0, 2.0);

impl Params {
    /// Every numeric parameter with its range, section by section.
    pub fn fields(&self) -> impl Iterator<Item = Field> {
        self.vehicle
            .fields()
            .into_iter()
            .chain(self.tire.fields())
            .chain(self.road.fields())
            .chain(self.stability.fields())
            .chain(self.adaptive.fields())
            .chain(self.upper.fields())
            .chain(self.lower.fields())
            .chain(self.esc.fields())
            .chain(self.estimation.fields())
            .chain(self.online.fields())
            .chain(self.plausibility.fields())
    }

    /// Checks every value for finiteness and range, then the relations between values.
    pub fn validate(&self) -> Result<(), ParamError> {
        for f in self.fields() {
            f.check()?;
        }
        let v = &self.vehicle;
        if v.width < v.track {
            return Err(ParamError::Relation {
                key: "vehicle.width",
                value: v.width,
                rule: "must be at least vehicle.track",
            });
        }
        if libm::trunc(self.lower.horizon) != self.lower.horizon {
            return Err(ParamError::Relation {
                key: "lower.horizon",
                value: self.lower.horizon,
                rule: "must be a whole number",
            });
        }
        if libm::trunc(self.upper.horizon) != self.upper.horizon {
            return Err(ParamError::Relation {
                key: "upper.horizon",
                value: self.upper.horizon,
                rule: "must be a whole number",
            });
        }
        if self.lower.vx_full < self.lower.vx_active {
            return Err(ParamError::Relation {
                key: "lower.vx_full",
                value: self.lower.vx_full,
                rule: "must be at least lower.vx_active",
            });
        }
        let a = &self.adaptive;
        if a.beta_gate_high < a.beta_gate_low {
            return Err(ParamError::Relation {
                key: "adaptive.beta_gate_high",
                value: a.beta_gate_high,
                rule: "must be at least adaptive.beta_gate_low",
            });
        }
        if a.kappa_floor > a.kappa_up {
            return Err(ParamError::Relation {
                key: "adaptive.kappa_floor",
                value: a.kappa_floor,
                rule: "must not exceed adaptive.kappa_up",
            });
        }
        let e = &self.esc;
        if e.beta_min > e.beta_max {
            return Err(ParamError::Relation {
                key: "esc.beta_min",
                value: e.beta_min,
                rule: "must not exceed esc.beta_max",
            });
        }
        if e.slip_hysteresis >= e.slip_target_front.min(e.slip_target_rear) {
            return Err(ParamError::Relation {
                key: "esc.slip_hysteresis",
                value: e.slip_hysteresis,
                rule: "must be below esc.slip_target_front and esc.slip_target_rear",
            });
        }
        for (key, value) in [("esc.vx_slip", e.vx_slip), ("esc.vx_yaw", e.vx_yaw)] {
            if value < e.vx_min {
                return Err(ParamError::Relation { key, value, rule: "must be at least esc.vx_min" });
            }
        }
        // ρ is linear in μ, so checking both ends of the μ range covers every μ a run may use.
        for mu in [MU_RANGE.0, MU_RANGE.1] {
            let rho = self.tire.decay_rho(mu);
            if !(RHO_RANGE.0..=RHO_RANGE.1).contains(&rho) {
                return Err(ParamError::Relation {
                    key: "tire.decay_c1",
                    value: self.tire.decay_c1,
                    rule: "with tire.decay_c2 must keep rho = c1*mu + c2 within [0, 2] for mu in [0.05, 1.5]",
                });
            }
        }
        Ok(())
    }
}

/// One numeric parameter with its allowed closed range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    /// Dotted TOML key, e.g. `vehicle.mass`.
    pub key: &'static str,
    pub value: f64,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

impl Field {
    pub const fn new(key: &'static str, value: f64, min: f64, max: f64, unit: &'static str) -> Self {
        Field { key, value, min, max, unit }
    }

    /// Finite and within [min, max].
    pub fn check(&self) -> Result<(), ParamError> {
        if !self.value.is_finite() {
            return Err(ParamError::NotFinite { key: self.key, value: self.value });
        }
        if self.value < self.min || self.value > self.max {
            return Err(ParamError::OutOfRange {
                key: self.key,
                value: self.value,
                min: self.min,
                max: self.max,
                unit: self.unit,
            });
        }
        Ok(())
    }
}

/// Why a parameter set was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    NotFinite { key: &'static str, value: f64 },
    OutOfRange { key: &'static str, value: f64, min: f64, max: f64, unit: &'static str },
    Relation { key: &'static str, value: f64, rule: &'static str },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ParamError::NotFinite { key, value } => {
                write!(f, "{key} = {value} is not a finite number")
            }
            ParamError::OutOfRange { key, value, min, max, unit } => {
                write!(f, "{key} = {value} is outside the allowed range [{min}, {max}] {unit}")
            }
            ParamError::Relation { key, value, rule } => write!(f, "{key} = {value} {rule}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Params::default().validate().unwrap();
    }

    #[test]
    fn negative_mass_is_refused_with_key_and_range() {
        let mut p = Params::default();
        p.vehicle.mass = -5.0;
        let e = p.validate().unwrap_err();
        assert!(matches!(e, ParamError::OutOfRange { key: "vehicle.mass", .. }));
    }

    #[test]
    fn nan_is_refused() {
        let mut p = Params::default();
        p.tire.sigma0 = f64::NAN;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { key: "tire.sigma0", .. })));
        p.tire.sigma0 = f64::INFINITY;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { .. })));
    }

    #[test]
    fn every_section_is_checked() {
        let mut p = Params::default();
        p.upper.horizon = 80.0;
        assert!(matches!(p.validate(), Err(ParamError::OutOfRange { key: "upper.horizon", .. })));
        let mut p = Params::default();
        p.stability.linear_stiffness_ratio = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(ParamError::NotFinite { key: "stability.linear_stiffness_ratio", .. })
        ));
        let mut p = Params::default();
        p.adaptive.kappa_up = -1.0;
        assert!(p.validate().is_err());
        let mut p = Params::default();
        p.upper.horizon = 10.5;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "upper.horizon", .. })));
    }

    #[test]
    fn esc_values_are_checked_with_their_key() {
        let mut p = Params::default();
        p.esc.kp = 500.0;
        assert!(matches!(p.validate(), Err(ParamError::OutOfRange { key: "esc.kp", .. })));
        let mut p = Params::default();
        p.esc.slip_target_front = f64::NAN;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { key: "esc.slip_target_front", .. })));
        let mut p = Params::default();
        p.esc.vx_yaw = 0.2;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "esc.vx_yaw", .. })));
        let mut p = Params::default();
        p.esc.beta_min = 0.3;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "esc.beta_min", .. })));
    }

    #[test]
    fn width_below_track_is_refused() {
        let mut p = Params::default();
        p.vehicle.width = p.vehicle.track - 0.1;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "vehicle.width", .. })));
    }
}
