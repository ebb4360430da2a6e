//! The interface between a vehicle (simulated, co-simulated or real) and a stability controller.
//!
//! The simulator, the FMU and an ECU integration all drive a [`Controller`] the same way: every
//! control period they hand it a [`Measurement`] and apply the additional torques of the returned
//! [`Output`] on top of the driver's demand.

/// What the controller sees each control period (SI units, ISO 8855 axes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Time [s].
    pub t: f64,
    /// Longitudinal speed Vx [m/s].
    pub vx: f64,
    /// Lateral speed Vy [m/s].
    pub vy: f64,
    /// Yaw rate γ [rad/s].
    pub yaw_rate: f64,
    /// Longitudinal acceleration Ax [m/s²].
    pub ax: f64,
    /// Lateral acceleration Ay [m/s²].
    pub ay: f64,
    /// Road-wheel steering angle δf [rad].
    pub delta_f: f64,
    /// Wheel spin speeds ω [rad/s], fl, fr, rl, rr.
    pub omega: [f64; 4],
    /// Driver torque demand Td per wheel [N·m].
    pub torque_driver: f64,
    /// Road friction coefficient the controller is told (or estimates) [-].
    pub mu: f64,
}

impl Measurement {
    /// Number of values in [`Measurement::to_fields`].
    pub const FIELDS: usize = 13;

    /// Bits of a mask over [`Measurement::to_fields`] (held or rejected signals).
    pub const fn bit(field: usize) -> u16 {
        1 << field
    }

    /// The measurement as a flat array in declaration order (t, vx, vy, yaw_rate, ax, ay, delta_f,
    /// omega fl…rr, torque_driver, mu): the layout of recordings that cross to a target.
    pub fn to_fields(&self) -> [f64; Self::FIELDS] {
        let w = self.omega;
        [
            self.t,
            self.vx,
            self.vy,
            self.yaw_rate,
            self.ax,
            self.ay,
            self.delta_f,
            w[0],
            w[1],
            w[2],
            w[3],
            self.torque_driver,
            self.mu,
        ]
    }

    /// The inverse of [`Measurement::to_fields`].
    pub fn from_fields(f: &[f64; Self::FIELDS]) -> Self {
        Measurement {
            t: f[0],
            vx: f[1],
            vy: f[2],
            yaw_rate: f[3],
            ax: f[4],
            ay: f[5],
            delta_f: f[6],
            omega: [f[7], f[8], f[9], f[10]],
            torque_driver: f[11],
            mu: f[12],
        }
    }

    /// Name of the first non-finite field, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        let scalars = [
            ("t", self.t),
            ("vx", self.vx),
            ("vy", self.vy),
            ("yaw_rate", self.yaw_rate),
            ("ax", self.ax),
            ("ay", self.ay),
            ("delta_f", self.delta_f),
            ("torque_driver", self.torque_driver),
            ("mu", self.mu),
        ];
        if let Some((n, _)) = scalars.iter().find(|(_, v)| !v.is_finite()) {
            return Some(n);
        }
        const OMEGA: [&str; 4] = ["omega_fl", "omega_fr", "omega_rl", "omega_rr"];
        self.omega.iter().position(|v| !v.is_finite()).map(|i| OMEGA[i])
    }
}

/// Why a controller's output is what it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Status {
    /// Normal operation.
    #[default]
    Ok,
    /// A solver did not converge and a fallback was applied.
    Fallback,
    /// A measurement was not finite; zero additional torque.
    InvalidInput,
    /// Below the activation speed; zero additional torque.
    Inactive,
    /// A sensor fault (the estimator's checks, or a signal implausible for longer than
    /// `plausibility.fault_time`): passive, zero additional torque.
    SensorFault,
    /// A signal was implausible this period: the controller ran on its last plausible value.
    Substituted,
}

impl Status {
    /// Numeric code for logs and the FMU (0 ok, 1 fallback, 2 invalid input, 3 inactive, 4 sensor
    /// fault, 5 a signal substituted by its last plausible value).
    pub fn code(self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::Fallback => 1,
            Status::InvalidInput => 2,
            Status::Inactive => 3,
            Status::SensorFault => 4,
            Status::Substituted => 5,
        }
    }
}

/// What a controller reports beside its torques; `None` where it has no such quantity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diagnostics {
    pub status: Status,
    /// Yaw-rate reference the controller tracks [rad/s].
    pub yaw_rate_ref: Option<f64>,
    /// Desired slip ratios from the upper layer [-].
    pub slip_ref: Option<[f64; 4]>,
    /// Slip-ratio limits, front and rear [-].
    pub slip_limit: Option<[f64; 2]>,
    /// Stability index ξ [-].
    pub stability_index: Option<f64>,
    /// Time spent in the upper and lower layers [s].
    pub upper_time: Option<f64>,
    pub lower_time: Option<f64>,
    /// What the estimator gave, when the controller runs on estimates.
    pub estimate: Option<EstimateDiag>,
    /// Understeer gradient the yaw-rate reference uses [rad/(m/s²)] (online-adapted or declared).
    pub understeer: Option<f64>,
    /// The signals the plausibility checks rejected this period, a bit each
    /// (`crate::plausibility::SIGNALS`), and how long the longest of them has been rejected [s].
    pub rejected: u16,
    pub rejected_for: f64,
}

/// The estimator's output as the logs record it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimateDiag {
    /// Estimated Vx, Vy [m/s] and μ [-].
    pub vx: f64,
    pub vy: f64,
    pub mu: f64,
    /// Sensor faults found ([`crate::estimation::Faults::code`]).
    pub faults: u8,
}

/// Indices of [`Measurement::to_fields`].
pub mod field {
    pub const T: usize = 0;
    pub const VX: usize = 1;
    pub const VY: usize = 2;
    pub const YAW_RATE: usize = 3;
    pub const AX: usize = 4;
    pub const AY: usize = 5;
    pub const DELTA_F: usize = 6;
    /// The four wheel speeds, fl, fr, rl, rr, from here.
    pub const OMEGA: usize = 7;
    pub const TORQUE_DRIVER: usize = 11;
    pub const MU: usize = 12;
}

/// Additional torques and diagnostics of one control step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Output {
    /// Additional torque ΔT per wheel [N·m], added to the driver's demand.
    pub torque_add: [f64; 4],
    pub diag: Diagnostics,
}

/// The range an additional torque may take on a wheel whose driver demand is `torque_driver`:
/// ±`limit`, widened so that it can always cancel the driver's torque (release a locking wheel's
/// brake or a spinning wheel's drive completely, as an ABS or a TCS does). [N·m]
pub fn additional_torque_range(torque_driver: f64, limit: f64) -> (f64, f64) {
    (f64::min(-limit, -torque_driver), f64::max(limit, -torque_driver))
}

/// A stability controller, called once per control period with a zero-order hold in between.
pub trait Controller {
    /// Short name used on the command line and in logs (`off`, `fixed`, `adaptive`, …).
    fn name(&self) -> &'static str;
    /// Forget all internal state (warm starts, filters).
    fn reset(&mut self);
    /// One control step.
    fn step(&mut self, m: &Measurement) -> Output;
    /// One control step in which the fields of `held` (a bit per [`Measurement::to_fields`]
    /// entry, `crate::plausibility::SIGNALS`) were not measured but substituted by the
    /// plausibility checks: an estimator does not learn from them.
    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        let _ = held;
        self.step(m)
    }
    /// A period of the safe mode (a latched sensor fault, yaw control off), with `held` the
    /// signals substituted: keep what depends only on what the car does (an estimator's
    /// estimates, a reference filter) current, forget what depends on the controller's own
    /// torques, and return what the controller can still do safely — the anti-lock and anti-spin
    /// loops on the driver's torque (a doubtful wheel holding its correction), as a production ESC
    /// keeps ABS when its gyro fails. Zero torque by default.
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        let _ = (m, held);
        [0.0; 4]
    }
    /// The first period back from the safe mode. By default the controller afresh ([`reset`]);
    /// a controller that kept itself current in [`idle`] goes on from there.
    ///
    /// [`reset`]: Controller::reset
    /// [`idle`]: Controller::idle
    fn restart(&mut self) {
        self.reset()
    }
    /// How sure the estimates in the next step's measurement are, and the wheel speeds as
    /// measured (an estimator in front of the controller tells it before each step and each
    /// safe-mode step; on true states it is never called and the measurement is exact). Ignored
    /// by default; a wrapper around a controller must forward it, or the inner controller's slip
    /// loops act on the estimate's filtered wheel speeds.
    fn confide(&mut self, _c: &Confidence) {}
}

/// What the estimator tells a controller beside a step's estimated states
/// ([`Controller::confide`]): their uncertainty, and the wheel speeds as measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Confidence {
    /// Standard deviation of the lateral velocity [m/s].
    pub vy_std: f64,
    /// Confidence of the friction estimate, 1 sure, 0 as unsure as at the start [-].
    pub mu: f64,
    /// The wheel speeds as measured [rad/s] (after the plausibility checks, unfiltered), for the
    /// anti-lock / anti-spin loops; `None`: the measurement's own. The estimate's wheel speeds
    /// are filtered for the model-based layers, and that filter's lag puts a slip loop into a
    /// limit cycle (a wheel on ice locked and spun for a second at a time); an ABS acts on the
    /// wheel speeds themselves.
    pub wheel_speeds: Option<[f64; 4]>,
    /// What the torques applied since the wheel-speed readings add to them up to the loops' next
    /// action [rad/s] (`estimation::lead`; 0: none), for the slip loops.
    pub wheel_speed_lead: [f64; 4],
}

impl Default for Confidence {
    /// Exact states.
    fn default() -> Self {
        Confidence { vy_std: 0.0, mu: 1.0, wheel_speeds: None, wheel_speed_lead: [0.0; 4] }
    }
}

impl Confidence {
    /// `m` with the measured wheel speeds when they are given: what the slip loops act on.
    pub fn for_slip_loops(&self, m: &Measurement) -> Measurement {
        Measurement { omega: self.wheel_speeds.unwrap_or(m.omega), ..*m }
    }
}

/// No stability control: zero additional torque.
#[derive(Clone, Copy, Debug, Default)]
pub struct Off;

impl Controller for Off {
    fn name(&self) -> &'static str {
        "off"
    }

    fn reset(&mut self) {}

    fn step(&mut self, m: &Measurement) -> Output {
        let status = if m.first_non_finite().is_some() { Status::InvalidInput } else { Status::Ok };
        Output { torque_add: [0.0; 4], diag: Diagnostics { status, ..Diagnostics::default() } }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slip_loops_see_the_measured_wheel_speeds_where_they_are_given() {
        let m = Measurement { vx: 20.0, omega: [66.0; 4], ..Measurement::default() };
        assert_eq!(Confidence::default().for_slip_loops(&m), m);
        assert_eq!(Confidence::default(), Confidence::default());
        let c = Confidence { wheel_speeds: Some([60.0, 66.5, 0.0, 70.0]), ..Confidence::default() };
        let seen = c.for_slip_loops(&m);
        assert_eq!(seen.omega, [60.0, 66.5, 0.0, 70.0]);
        assert_eq!(Measurement { omega: m.omega, ..seen }, m);
    }

    #[test]
    fn fields_round_trip_in_declaration_order() {
        let m = Measurement {
            t: 1.0,
            vx: 2.0,
            vy: 3.0,
            yaw_rate: 4.0,
            ax: 5.0,
            ay: 6.0,
            delta_f: 7.0,
            omega: [8.0, 9.0, 10.0, 11.0],
            torque_driver: 12.0,
            mu: 13.0,
        };
        let f = m.to_fields();
        assert_eq!(f, core::array::from_fn(|i| (i + 1) as f64));
        assert_eq!(Measurement::from_fields(&f), m);
    }

    #[test]
    fn the_addition_can_always_cancel_the_driver() {
        assert_eq!(additional_torque_range(0.0, 600.0), (-600.0, 600.0));
        assert_eq!(additional_torque_range(-200.0, 600.0), (-600.0, 600.0));
        assert_eq!(additional_torque_range(-1200.0, 600.0), (-600.0, 1200.0));
        assert_eq!(additional_torque_range(900.0, 600.0), (-900.0, 600.0));
    }

    #[test]
    fn off_gives_zero_torque_and_flags_bad_input() {
        let mut c = Off;
        let mut m = Measurement { vx: 20.0, mu: 0.8, ..Measurement::default() };
        let o = c.step(&m);
        assert_eq!(o.torque_add, [0.0; 4]);
        assert_eq!(o.diag.status, Status::Ok);
        m.omega[2] = f64::NAN;
        assert_eq!(m.first_non_finite(), Some("omega_rl"));
        assert_eq!(c.step(&m).diag.status, Status::InvalidInput);
    }
}
