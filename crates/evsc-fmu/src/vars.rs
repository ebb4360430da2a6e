//! The variables of the two FMUs: one table per model, read by the model description and by the
//! models' getters and setters. Value references are unique across types within a model.

/// FMI base type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type {
    Real,
    Integer,
    String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    Parameter,
}

/// One scalar variable.
#[derive(Clone, Copy, Debug)]
pub struct Var {
    pub name: &'static str,
    pub vr: u32,
    pub ty: Type,
    pub causality: Causality,
    /// FMI unit name ("" for dimensionless).
    pub unit: &'static str,
    pub description: &'static str,
}

const fn v(name: &'static str, vr: u32, ty: Type, c: Causality, unit: &'static str, d: &'static str) -> Var {
    Var { name, vr, ty, causality: c, unit, description: d }
}

use Causality::{Input, Output, Parameter};
use Type::{Integer, Real, String};

/// Wheel order everywhere: front-left, front-right, rear-left, rear-right.
pub const WHEELS: [&str; 4] = ["fl", "fr", "rl", "rr"];

// Controller: inputs 0–11, outputs 100–114 and 200, parameters 300–318, 400–404, 500.
pub const C_VX: u32 = 0;
pub const C_OMEGA: u32 = 5;
pub const C_TORQUE_DRIVER: u32 = 9;
pub const C_MU: u32 = 10;
pub const C_AY: u32 = 11;
/// Number of inputs (value references 0 to `C_INPUT_COUNT - 1`).
pub const C_INPUT_COUNT: usize = 12;
/// The inputs read in states mode (`inputs` = 0): all but `ay`.
pub const C_STATE_INPUTS: [u32; 11] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10];
/// The inputs read in measured mode (`inputs` = 1), the production sensor set: all but `vx`, `vy`
/// and `mu`, which the FMU estimates.
pub const C_MEASURED_INPUTS: [u32; 9] = [2, 3, 11, 4, 5, 6, 7, 8, 9];
pub const C_TORQUE_ADD: u32 = 100;
pub const C_SLIP_REF: u32 = 104;
pub const C_XI: u32 = 108;
pub const C_YAW_REF: u32 = 109;
pub const C_UPPER_TIME: u32 = 110;
/// The estimate outputs `vx_est`, `vy_est`, `mu_est` (111–113).
pub const C_EST: u32 = 111;
/// The understeer gradient the reference uses (online-adapted or declared), `understeer` (114).
pub const C_UNDERSTEER_OUT: u32 = 114;
pub const C_STATUS: u32 = 200;
/// The FMI 3.0 independent variable `time` (both FMUs; FMI 3.0 requires one, FMI 2.0 has none):
/// fmi3GetFloat64 reads the FMU's time.
pub const TIME_VR: u32 = 999;
/// The control period `Ts`.
pub const C_TS: u32 = 300;
pub const C_MODE: u32 = 400;
pub const C_HORIZON_UPPER: u32 = 401;
pub const C_HORIZON_LOWER: u32 = 402;
pub const C_INPUTS: u32 = 403;
pub const C_ONLINE: u32 = 404;
pub const C_UNDERSTEER: u32 = 318;
pub const C_CONFIG: u32 = 500;

pub const CONTROLLER: &[Var] = &[
    v(
        "vx",
        0,
        Real,
        Input,
        "m/s",
        "longitudinal speed of the CG, body frame (ISO 8855); states mode only, not read with inputs = 1",
    ),
    v(
        "vy",
        1,
        Real,
        Input,
        "m/s",
        "lateral speed of the CG, body frame, left positive; states mode only, not read with inputs = 1",
    ),
    v("yaw_rate", 2, Real, Input, "rad/s", "yaw rate, counter-clockwise positive"),
    v("ax", 3, Real, Input, "m/s2", "longitudinal acceleration"),
    v(
        "ay",
        11,
        Real,
        Input,
        "m/s2",
        "lateral acceleration (accelerometer); with inputs = 0 read once the importer sets it (the online adaptation's regressor; unset: Vx times the yaw rate)",
    ),
    v("delta_f", 4, Real, Input, "rad", "front road-wheel steering angle"),
    v("omega_fl", 5, Real, Input, "rad/s", "wheel spin speed, front left"),
    v("omega_fr", 6, Real, Input, "rad/s", "wheel spin speed, front right"),
    v("omega_rl", 7, Real, Input, "rad/s", "wheel spin speed, rear left"),
    v("omega_rr", 8, Real, Input, "rad/s", "wheel spin speed, rear right"),
    v("torque_driver", 9, Real, Input, "N.m", "driver's torque demand on each wheel"),
    v(
        "mu",
        10,
        Real,
        Input,
        "",
        "road friction coefficient (known or estimated); states mode only, not read with inputs = 1",
    ),
    v("torque_add_fl", 100, Real, Output, "N.m", "additional motor torque, front left"),
    v("torque_add_fr", 101, Real, Output, "N.m", "additional motor torque, front right"),
    v("torque_add_rl", 102, Real, Output, "N.m", "additional motor torque, rear left"),
    v("torque_add_rr", 103, Real, Output, "N.m", "additional motor torque, rear right"),
    v("slip_ref_fl", 104, Real, Output, "", "desired slip ratio from the upper layer, front left"),
    v("slip_ref_fr", 105, Real, Output, "", "desired slip ratio, front right"),
    v("slip_ref_rl", 106, Real, Output, "", "desired slip ratio, rear left"),
    v("slip_ref_rr", 107, Real, Output, "", "desired slip ratio, rear right"),
    v(
        "stability_index",
        108,
        Real,
        Output,
        "",
        "stability index xi: 1 centre, 0 Theta_in boundary, -1 stability boundary",
    ),
    v("yaw_rate_ref", 109, Real, Output, "rad/s", "yaw-rate reference"),
    v("upper_solve_time", 110, Real, Output, "s", "wall time of the last upper-layer solve"),
    v("vx_est", 111, Real, Output, "m/s", "estimated longitudinal speed (inputs = 1); 0 in states mode"),
    v("vy_est", 112, Real, Output, "m/s", "estimated lateral speed (inputs = 1); 0 in states mode"),
    v(
        "mu_est",
        113,
        Real,
        Output,
        "",
        "estimated road friction, the lower side's (inputs = 1); 0 in states mode",
    ),
    v(
        "understeer",
        114,
        Real,
        Output,
        "rad.s2/m",
        "understeer gradient the yaw-rate reference uses: learnt online (online adaptation) or the calibration's; 0 for off and esc. What an ECU keeps from one drive to the next: set it as understeer_gradient with online = 1",
    ),
    v(
        "status",
        200,
        Integer,
        Output,
        "",
        "0 ok, 1 solver fallback, 2 invalid input, 3 inactive at low speed, 4 sensor fault (yaw control off; the anti-lock and anti-spin loops alone), 5 a signal substituted",
    ),
    v(
        "Ts",
        300,
        Real,
        Parameter,
        "s",
        "control period (the controller runs every Ts inside a communication step)",
    ),
    v("m", 301, Real, Parameter, "kg", "vehicle mass"),
    v("Iz", 302, Real, Parameter, "kg.m2", "yaw moment of inertia"),
    v("lf", 303, Real, Parameter, "m", "CG to front axle"),
    v("lr", 304, Real, Parameter, "m", "CG to rear axle"),
    v("track", 305, Real, Parameter, "m", "track width"),
    v("h_cg", 306, Real, Parameter, "m", "CG height"),
    v("r_wheel", 307, Real, Parameter, "m", "effective rolling radius"),
    v("I_wheel", 308, Real, Parameter, "kg.m2", "spin inertia of a wheel with its motor rotor"),
    v("torque_add_max", 309, Real, Parameter, "N.m", "limit of the additional torque on each wheel"),
    v("sigma0", 310, Real, Parameter, "1/m", "LuGre rubber stiffness"),
    v("sigma1", 311, Real, Parameter, "s/m", "LuGre rubber damping"),
    v("sigma2", 312, Real, Parameter, "1/m", "LuGre load-distribution term"),
    v("stribeck_c1", 313, Real, Parameter, "", "LuGre Stribeck value at zero slip velocity (times mu)"),
    v("stribeck_c2", 314, Real, Parameter, "", "LuGre Stribeck value at large slip velocity (times mu)"),
    v("stribeck_c3", 315, Real, Parameter, "m/s", "LuGre Stribeck velocity"),
    v("decay_c1", 316, Real, Parameter, "", "lateral-force decay rho = c1 mu + c2: c1"),
    v("decay_c2", 317, Real, Parameter, "", "lateral-force decay rho = c1 mu + c2: c2"),
    v(
        "understeer_gradient",
        318,
        Real,
        Parameter,
        "rad.s2/m",
        "the car's understeer gradient (evsc calibrate; upper.reference_understeer): set away from its start value it is a calibration, and online = 2 then adapts no more",
    ),
    v("mode", 400, Integer, Parameter, "", "0 off, 1 fixed (controller B), 2 adaptive (controller A), 3 esc (ESC baseline)"),
    v("horizon_upper", 401, Integer, Parameter, "", "upper-layer horizon N (5-50)"),
    v("horizon_lower", 402, Integer, Parameter, "", "lower-layer horizon n (1-10)"),
    v(
        "inputs",
        403,
        Integer,
        Parameter,
        "",
        "0 states (vx, vy, mu are inputs); 1 measured: Vx, Vy and mu estimated inside from yaw_rate, ax, ay, the wheel speeds, delta_f and torque_driver (vx, vy, mu not read). Left at 0, [estimation] enabled = true in config_file selects 1",
    ),
    v(
        "online",
        404,
        Integer,
        Parameter,
        "",
        "online adaptation of the understeer gradient and axle cornering stiffnesses: 0 off, 1 on, 2 on unless a calibration is given (config_file with [online] enabled = false, as evsc calibrate writes, or understeer_gradient set); uncalibrated, the FMU warns once through the logger",
    ),
    v(
        "config_file",
        500,
        String,
        Parameter,
        "",
        "TOML parameter file (evsc params show, or the car's calibration from evsc calibrate) over the defaults; parameters set here away from their start values override it",
    ),
];

// Plant: inputs 0–5, outputs 100–121, parameters 300–312, 500.
pub const P_TORQUE_ADD: u32 = 0;
pub const P_TORQUE_DRIVER: u32 = 4;
pub const P_HANDWHEEL: u32 = 5;
/// The plant's integration step `step`.
pub const P_STEP: u32 = 312;
pub const P_CONFIG: u32 = 500;

pub const PLANT: &[Var] = &[
    v("torque_add_fl", 0, Real, Input, "N.m", "additional motor torque, front left"),
    v("torque_add_fr", 1, Real, Input, "N.m", "additional motor torque, front right"),
    v("torque_add_rl", 2, Real, Input, "N.m", "additional motor torque, rear left"),
    v("torque_add_rr", 3, Real, Input, "N.m", "additional motor torque, rear right"),
    v("torque_driver", 4, Real, Input, "N.m", "driver's torque demand on each wheel"),
    v("handwheel", 5, Real, Input, "rad", "handwheel angle (road-wheel angle times the steering ratio)"),
    v("vx", 100, Real, Output, "m/s", "longitudinal speed of the CG, body frame (ISO 8855)"),
    v("vy", 101, Real, Output, "m/s", "lateral speed of the CG, body frame, left positive"),
    v("yaw_rate", 102, Real, Output, "rad/s", "yaw rate, counter-clockwise positive"),
    v("ax", 103, Real, Output, "m/s2", "longitudinal acceleration"),
    v("ay", 104, Real, Output, "m/s2", "lateral acceleration"),
    v("delta_f", 105, Real, Output, "rad", "front road-wheel steering angle"),
    v("omega_fl", 106, Real, Output, "rad/s", "wheel spin speed, front left"),
    v("omega_fr", 107, Real, Output, "rad/s", "wheel spin speed, front right"),
    v("omega_rl", 108, Real, Output, "rad/s", "wheel spin speed, rear left"),
    v("omega_rr", 109, Real, Output, "rad/s", "wheel spin speed, rear right"),
    v("mu", 110, Real, Output, "", "road friction under the wheels (the lowest)"),
    v("x", 111, Real, Output, "m", "ground position X of the CG"),
    v("y", 112, Real, Output, "m", "ground position Y of the CG"),
    v("psi", 113, Real, Output, "rad", "heading"),
    v("beta", 114, Real, Output, "rad", "sideslip angle atan(vy/vx)"),
    v("slip_fl", 115, Real, Output, "", "kinematic slip ratio, front left"),
    v("slip_fr", 116, Real, Output, "", "kinematic slip ratio, front right"),
    v("slip_rl", 117, Real, Output, "", "kinematic slip ratio, rear left"),
    v("slip_rr", 118, Real, Output, "", "kinematic slip ratio, rear right"),
    v("vx0", 300, Real, Parameter, "m/s", "initial speed (driving straight along +X)"),
    v("mu_road", 301, Real, Parameter, "", "road friction coefficient, the whole road"),
    v("m", 302, Real, Parameter, "kg", "vehicle mass"),
    v("Iz", 303, Real, Parameter, "kg.m2", "yaw moment of inertia"),
    v("lf", 304, Real, Parameter, "m", "CG to front axle"),
    v("lr", 305, Real, Parameter, "m", "CG to rear axle"),
    v("track", 306, Real, Parameter, "m", "track width"),
    v("h_cg", 307, Real, Parameter, "m", "CG height"),
    v("r_wheel", 308, Real, Parameter, "m", "effective rolling radius"),
    v("I_wheel", 309, Real, Parameter, "kg.m2", "spin inertia of a wheel with its motor rotor"),
    v("torque_add_max", 310, Real, Parameter, "N.m", "limit of the additional torque on each wheel"),
    v("steering_ratio", 311, Real, Parameter, "", "handwheel angle over road-wheel angle"),
    v("step", 312, Real, Parameter, "s", "integration step (RK4); a communication step is cut into equal steps no longer than this"),
    v("config_file", 500, String, Parameter, "", "TOML parameter file (evsc params show, with [plant]) over the defaults; parameters set here away from their start values override it"),
];

/// The table of a model.
pub fn table(kind: crate::Kind) -> &'static [Var] {
    match kind {
        crate::Kind::Controller => CONTROLLER,
        crate::Kind::Plant => PLANT,
    }
}

/// The variable with this value reference and type.
pub fn find(table: &[Var], vr: u32, ty: Type) -> Option<&Var> {
    table.iter().find(|v| v.vr == vr && v.ty == ty)
}

/// The allowed range of a parameter, where the model description states one (`min`, `max`); the
/// others are checked against the parameter set's ranges at initialization.
pub fn range(kind: crate::Kind, name: &str) -> Option<(f64, f64)> {
    let (mu_lo, mu_hi) = evsc_core::params::MU_RANGE;
    match (kind, name) {
        (crate::Kind::Controller, "mode") => Some((0.0, 3.0)),
        (crate::Kind::Controller, "inputs") => Some((0.0, 1.0)),
        (crate::Kind::Controller, "online") => Some((0.0, 2.0)),
        (crate::Kind::Controller, "horizon_upper") => Some((5.0, 50.0)),
        (crate::Kind::Controller, "horizon_lower") => Some((1.0, 10.0)),
        (crate::Kind::Controller, "Ts") => Some((1e-3, 0.1)),
        (crate::Kind::Plant, "vx0") => Some((0.0, 100.0)),
        (crate::Kind::Plant, "mu_road") => Some((mu_lo, mu_hi)),
        (crate::Kind::Plant, "step") => Some((1e-5, 0.01)),
        _ => None,
    }
}
