//! `esc`: a production-style electronic stability control on the [`Controller`] trait, the
//! baseline the NMPC controllers are measured against (`docs/esc.md`).
//!
//! The structure follows Bosch's VDC/ESP (van Zanten et al., SAE 950759; van Zanten 2000), with the
//! wheel brakes replaced by the four in-wheel motors:
//!
//! 1. yaw-rate error against the bounded single-track reference, with a speed-dependent deadband;
//! 2. sideslip limit on β + τ β', the allowed β shrinking with μ;
//! 3. a PID yaw-moment demand (integral with leak and anti-windup, derivative on the filtered
//!    error) plus the sideslip term, limited;
//! 4. the moment as a differential torque on one axle: the front axle when the moment opposes the
//!    car's rotation (oversteer), the rear axle when it adds to it (understeer);
//! 5. anti-lock / anti-spin PI slip control on every wheel, with priority over the yaw torque;
//! 6. limits, invalid input and activation speed.
//!
//! Sign convention (ISO 8855): a longitudinal force Fx on a wheel at lateral position y makes the
//! yaw moment −y Fx, so braking a left wheel turns the car left (Mz > 0) and braking a right wheel
//! turns it right. No heap, no state beyond a few filters and integrators.

use crate::control::{Confidence, Controller, Diagnostics, Measurement, Output, Status};
use crate::params::{Esc as EscParams, Params, Tire, Vehicle};
use crate::reference::{Bicycle, YawReference, REFERENCE_VX_MIN};
use crate::slip_control::{held_wheels, loop_slip_ratios, slip_fade, slip_threshold, SlipControl, SlipLoop};

/// Which axle carries the yaw moment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axle {
    Front,
    Rear,
}

pub use crate::math::ramp;

/// The reference model: the NMPC's bicycle with the front cornering stiffness lowered so that its
/// stability factor is `Kus / L`. A production ESC's reference carries the car's own understeer;
/// the neutral model asks for yaw the car never had and would brake it in every fast corner.
pub fn reference_model(v: &Vehicle, t: &Tire, e: &EscParams, vx: f64) -> Bicycle {
    Bicycle::from_params(v, t, vx).with_understeer(e.understeer_gradient)
}

/// Yaw-rate deadband [rad/s]: a floor plus a constant lateral-acceleration error over Vx, so that
/// it is wide at low speed (where yaw-rate errors are harmless and the measurement is noisy) and
/// narrow at high speed.
pub fn deadband(e: &EscParams, vx: f64) -> f64 {
    e.deadband + e.deadband_ay / vx.abs().max(REFERENCE_VX_MIN)
}

/// Soft deadband: zero inside ±`db`, `x ∓ db` outside (continuous, so the demand grows from zero).
pub fn soft_deadband(x: f64, db: f64) -> f64 {
    if x > db {
        x - db
    } else if x < -db {
        x + db
    } else {
        0.0
    }
}

/// Allowed sideslip [rad] at friction `mu`: tan β_max scales with μ (the lateral force, hence the
/// rear slip angle the car can hold, scales with μ), never below `beta_min`.
pub fn beta_limit(e: &EscParams, mu: f64) -> f64 {
    libm::atan(mu.max(0.0) * libm::tan(e.beta_max)).max(e.beta_min)
}

/// Sideslip beyond the limit [rad], signed like β (zero inside).
pub fn beta_excess(e: &EscParams, beta: f64, beta_rate: f64, mu: f64) -> f64 {
    soft_deadband(beta + e.beta_horizon * beta_rate, beta_limit(e, mu))
}

/// Width of the band of γ + γref over which a yaw moment moves between the axles [rad/s].
pub const AXLE_BLEND: f64 = 0.05;

/// Share of a yaw-moment demand `mz` that the rear axle takes while the car yaws at `yaw_rate`
/// towards `yaw_rate_ref`: a moment against the direction of rotation (oversteer) goes to the
/// front axle, where braking the outer wheel also sheds front side force; one with it
/// (understeer) to the rear, where braking the inner wheel sheds rear side force. The direction
/// is the car's own rotation, the reference deciding while the car hardly rotates (the sign of
/// γ + γref), blended linearly over ±[`AXLE_BLEND`].
pub fn rear_share(mz: f64, yaw_rate: f64, yaw_rate_ref: f64) -> f64 {
    if mz == 0.0 {
        return 0.0;
    }
    let along = (yaw_rate + yaw_rate_ref) * mz.signum();
    (0.5 + along / (2.0 * AXLE_BLEND)).clamp(0.0, 1.0)
}

/// The axle that takes most of `mz` (see [`rear_share`]).
pub fn axle_for(mz: f64, yaw_rate: f64, yaw_rate_ref: f64) -> Axle {
    if rear_share(mz, yaw_rate, yaw_rate_ref) > 0.5 {
        Axle::Rear
    } else {
        Axle::Front
    }
}

/// Per-wheel torques [N·m] (fl, fr, rl, rr) that make the yaw moment `mz` [N·m] on `axle`.
///
/// Differential: −ΔT on one wheel and +ΔT on the other, ΔT = Mz Re / d (the longitudinal force is
/// unchanged). Brake only: the wheel whose braking makes the moment gets −2 |Mz| Re / d (left for
/// Mz > 0). Each torque is clipped to ±`torque_add_max`.
pub fn distribute(v: &Vehicle, brake_only: bool, mz: f64, axle: Axle) -> [f64; 4] {
    let lim = v.torque_add_max;
    let per_wheel = mz * v.wheel_radius / v.track;
    let (left, right) = if brake_only {
        let t = -2.0 * per_wheel.abs();
        if mz > 0.0 {
            (t, 0.0)
        } else {
            (0.0, t)
        }
    } else {
        (-per_wheel, per_wheel)
    };
    let (left, right) = (left.clamp(-lim, lim), right.clamp(-lim, lim));
    match axle {
        Axle::Front => [left, right, 0.0, 0.0],
        Axle::Rear => [0.0, 0.0, left, right],
    }
}

/// The ESC controller.
#[derive(Clone, Copy, Debug)]
pub struct Esc {
    p: Params,
    reference: YawReference,
    /// Integral of the deadbanded yaw-rate error [rad].
    integral: f64,
    /// Filtered deadbanded yaw-rate error [rad/s] and filtered sideslip [rad].
    err_filtered: f64,
    beta_filtered: f64,
    /// False until the filters have their first value (no derivative kick after a reset).
    primed: bool,
    slip: SlipControl,
    /// The signals substituted this period ([`Controller::step_held`]).
    held: u16,
    /// The estimator's word on this period ([`Controller::confide`]): the slip loops act on
    /// its measured wheel speeds.
    confidence: Confidence,
}

impl Esc {
    pub fn new(p: &Params) -> Self {
        Esc {
            p: *p,
            reference: YawReference::new(p.upper.ts),
            integral: 0.0,
            err_filtered: 0.0,
            beta_filtered: 0.0,
            primed: false,
            slip: SlipControl::default(),
            held: 0,
            confidence: Confidence::default(),
        }
    }

    /// The slip-loop states (for tests and logs).
    pub fn slip_loops(&self) -> &[SlipLoop; 4] {
        self.slip.loops()
    }

    fn hold(&mut self) {
        self.integral = 0.0;
        self.primed = false;
        self.slip.reset();
    }
}

impl Controller for Esc {
    fn name(&self) -> &'static str {
        "esc"
    }

    fn reset(&mut self) {
        self.reference.reset();
        self.hold();
        self.confidence = Confidence::default();
    }

    fn confide(&mut self, c: &Confidence) {
        self.confidence = *c;
    }

    /// The safe mode: the reference follows the steering, the yaw loop starts afresh, the slip
    /// loops go on alone on the driver's torque (a held wheel speed's loop holding its last
    /// correction).
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        self.integral = 0.0;
        self.primed = false;
        let (v, e) = (&self.p.vehicle, &self.p.esc);
        if m.first_non_finite().is_some() || m.mu <= 0.0 {
            self.slip.reset();
            return [0.0; 4];
        }
        let bike = reference_model(v, &self.p.tire, e, m.vx);
        self.reference.step(&bike, m.vx, m.mu, m.delta_f);
        if m.vx < e.vx_min {
            self.slip.reset();
            return [0.0; 4];
        }
        let thresholds = [e.slip_target_front, e.slip_target_rear].map(|k| slip_threshold(e, k, m.vx));
        let slip = loop_slip_ratios(v, m, &self.confidence);
        let (fade, ts) = (slip_fade(e, m.vx), self.p.upper.ts);
        self.slip.apply_held(v, e, m, &slip, thresholds, [0.0; 4], fade, ts, held_wheels(held))
    }

    fn restart(&mut self) {}

    /// A step on substituted signals: a held wheel speed's slip loop holds its last correction.
    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        self.held = held;
        let out = self.step(m);
        self.held = 0;
        out
    }

    fn step(&mut self, m: &Measurement) -> Output {
        let p = self.p;
        let (v, e, ts) = (&p.vehicle, &p.esc, p.upper.ts);
        if m.first_non_finite().is_some() || m.mu <= 0.0 {
            self.hold();
            return Output {
                torque_add: [0.0; 4],
                diag: Diagnostics { status: Status::InvalidInput, ..Diagnostics::default() },
            };
        }
        let bike = reference_model(v, &p.tire, e, m.vx);
        let gamma_ref = self.reference.step(&bike, m.vx, m.mu, m.delta_f);
        let targets = [e.slip_target_front, e.slip_target_rear];
        let thresholds = targets.map(|k| slip_threshold(e, k, m.vx));
        let mut diag = Diagnostics {
            status: Status::Ok,
            yaw_rate_ref: Some(gamma_ref),
            slip_limit: Some(thresholds),
            ..Diagnostics::default()
        };
        if m.vx < e.vx_min {
            self.hold();
            diag.status = Status::Inactive;
            return Output { torque_add: [0.0; 4], diag };
        }

        // 1. Yaw-rate error beyond the deadband.
        let err = soft_deadband(m.yaw_rate - gamma_ref, deadband(e, m.vx));
        // 2. Sideslip and its rate, from first-order filtered values (α = Ts / (T + Ts)).
        let beta = libm::atan2(m.vy, m.vx);
        let a = ts / (e.filter + ts);
        let (err_f, beta_f) = if self.primed {
            (
                self.err_filtered + a * (err - self.err_filtered),
                self.beta_filtered + a * (beta - self.beta_filtered),
            )
        } else {
            (err, beta)
        };
        let (err_rate, beta_rate) = if self.primed {
            ((err_f - self.err_filtered) / ts, (beta_f - self.beta_filtered) / ts)
        } else {
            (0.0, 0.0)
        };
        self.err_filtered = err_f;
        self.beta_filtered = beta_f;
        self.primed = true;
        let excess = beta_excess(e, beta, beta_rate, m.mu);

        // 3. PID moment (too much yaw, e > 0, needs Mz < 0) and the sideslip moment (β beyond −β_max
        //    in a left turn needs Mz < 0 too, so it has β's sign).
        let iz = v.yaw_inertia;
        let pd = -iz * (e.kp * err + e.kd * err_rate);
        let beta_mz = iz * e.k_beta * excess;
        let unclamped = pd - iz * e.ki * self.integral + beta_mz;
        // Anti-windup: integrate only while the demand is within its limit or the error unwinds it.
        if unclamped.abs() < e.mz_max || unclamped * err > 0.0 {
            self.integral += ts * (err - e.leak * self.integral);
        } else {
            self.integral -= ts * e.leak * self.integral;
        }
        if e.ki > 0.0 {
            let i_max = e.mz_max / (iz * e.ki);
            self.integral = self.integral.clamp(-i_max, i_max);
        }
        let pid = pd - iz * e.ki * self.integral;
        // The limit scales both parts alike.
        let total = pid + beta_mz;
        let k = if total.abs() > e.mz_max { e.mz_max / total.abs() } else { 1.0 };
        let fade_yaw = ramp(m.vx, e.vx_min, e.vx_yaw);
        let (pid, beta_mz) = (k * fade_yaw * pid, k * fade_yaw * beta_mz);

        // 4. Axles: sideslip beyond its limit is oversteer, front axle; the PID moment goes front
        //    when it opposes the rotation, rear (with the understeer gain) when it adds to it,
        //    blended over a narrow band so that the torques stay continuous when γ + γref changes
        //    sign under a large demand.
        let rear = rear_share(pid, m.yaw_rate, gamma_ref);
        let front_mz = beta_mz + (1.0 - rear) * pid;
        let rear_mz = rear * e.understeer_gain * pid;
        let f = distribute(v, e.brake_only, front_mz, Axle::Front);
        let r = distribute(v, e.brake_only, rear_mz, Axle::Rear);
        let yaw_torque = [f[0], f[1], r[2], r[3]];

        // 5. Slip control on every wheel, on top of (and overriding) the yaw torque; 6. limits.
        let slip = loop_slip_ratios(v, m, &self.confidence);
        let fade = slip_fade(e, m.vx);
        let held = held_wheels(self.held);
        let torque = self.slip.apply_held(v, e, m, &slip, thresholds, yaw_torque, fade, ts, held);
        Output { torque_add: torque, diag }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slip_control::SlipInput;
    use crate::vehicle::kinematics::wheel_speed_coeffs;

    const VX: f64 = 22.0;

    fn params() -> Params {
        Params::default()
    }

    /// A car at `VX` steered `delta_f`, wheels rolling freely, driver torque `td`.
    fn rolling(p: &Params, delta_f: f64, yaw_rate: f64, vy: f64, td: f64) -> Measurement {
        let v = &p.vehicle;
        let c = wheel_speed_coeffs(v, delta_f);
        Measurement {
            vx: VX,
            vy,
            yaw_rate,
            ay: VX * yaw_rate,
            delta_f,
            omega: core::array::from_fn(|i| (VX + c[i] * yaw_rate) / v.wheel_radius),
            torque_driver: td,
            mu: 0.9,
            ..Measurement::default()
        }
    }

    /// Braking straight: a wheel the estimate shows rolling but the wheel-speed sensor shows
    /// locking gets its torque released once the estimator confides the measured speeds.
    #[test]
    fn the_slip_loops_act_on_the_confided_wheel_speeds() {
        let p = params();
        let m = rolling(&p, 0.0, 0.0, 0.0, -800.0);
        let mut locking = m.omega;
        locking[1] *= 0.6;
        let mut blind = Esc::new(&p);
        let mut told = Esc::new(&p);
        let c = Confidence { wheel_speeds: Some(locking), ..Confidence::default() };
        let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
        for _ in 0..3 {
            a = blind.step(&m).torque_add;
            told.confide(&c);
            b = told.step(&m).torque_add;
        }
        assert!(a.iter().all(|t| t.abs() < 1e-9), "{a:?}");
        assert!(b[1] > 100.0, "the locking wheel is released: {b:?}");
        assert!(b[0].abs() < 1e-9 && b[2].abs() < 1e-9, "{b:?}");
        // Reset forgets what it was told.
        told.reset();
        assert!(told.step(&m).torque_add.iter().all(|t| t.abs() < 1e-9));
    }

    /// Steady reference for `delta_f` (the filter started in steady state).
    fn settled(p: &Params, delta_f: f64) -> (Esc, f64) {
        let mut c = Esc::new(p);
        let bike = reference_model(&p.vehicle, &p.tire, &p.esc, VX);
        c.reference.settle(&bike, VX, delta_f);
        let mut r = c.reference;
        let gref = r.step(&bike, VX, 0.9, delta_f);
        (c, gref)
    }

    /// Yaw moment of a set of additional torques: −y Fx summed, Fx = ΔT / Re.
    fn yaw_moment(p: &Params, t: &[f64; 4]) -> f64 {
        let pos = crate::vehicle::kinematics::wheel_positions(&p.vehicle);
        (0..4).map(|i| -pos[i].1 * t[i] / p.vehicle.wheel_radius).sum()
    }

    #[test]
    fn oversteer_in_a_left_turn_brakes_the_outer_front_wheel() {
        let p = params();
        let delta = 0.03;
        let (mut c, gref) = settled(&p, delta);
        assert!(gref > 0.0);
        // Yaw rate well above the reference, rear sliding out (β < 0).
        let m = rolling(&p, delta, gref + 0.15, -0.03 * VX, 0.0);
        let o = c.step(&m);
        let mz = yaw_moment(&p, &o.torque_add);
        assert!(mz < -500.0, "Mz {mz}");
        assert!(o.torque_add[1] < -100.0, "fr not braked: {:?}", o.torque_add);
        assert!(o.torque_add[0] > 0.0, "fl not driven: {:?}", o.torque_add);
        assert_eq!(&o.torque_add[2..], &[0.0, 0.0]);
        assert_eq!(o.diag.status, Status::Ok);
        assert_eq!(o.diag.yaw_rate_ref, Some(gref));
    }

    #[test]
    fn understeer_in_a_left_turn_brakes_the_inner_rear_wheel() {
        let p = params();
        let delta = 0.03;
        let (mut c, gref) = settled(&p, delta);
        let m = rolling(&p, delta, 0.4 * gref, 0.0, 0.0);
        let o = c.step(&m);
        let mz = yaw_moment(&p, &o.torque_add);
        assert!(mz > 100.0, "Mz {mz}");
        assert!(o.torque_add[2] < -50.0 && o.torque_add[3] > 0.0, "{:?}", o.torque_add);
        assert_eq!(&o.torque_add[..2], &[0.0, 0.0]);
    }

    #[test]
    fn brake_only_brakes_one_wheel_with_the_same_moment() {
        let mut p = params();
        let delta = 0.03;
        let (mut diff, gref) = settled(&p, delta);
        let m = rolling(&p, delta, gref + 0.1, 0.0, 0.0);
        let a = diff.step(&m).torque_add;
        p.esc.brake_only = true;
        let (mut brake, _) = settled(&p, delta);
        let b = brake.step(&m).torque_add;
        assert_eq!(b[0], 0.0);
        assert!(b[1] < 0.0);
        assert!((yaw_moment(&p, &a) - yaw_moment(&p, &b)).abs() < 1e-6 * yaw_moment(&p, &a).abs());
    }

    #[test]
    fn mirrored_measurements_give_mirrored_torques() {
        let p = params();
        let cases = [(0.03, 0.15, -0.6), (0.03, -0.1, 0.0), (0.05, 0.3, -1.5), (-0.02, 0.05, 0.3)];
        for (delta, dgamma, vy) in cases {
            let (mut left, gref) = settled(&p, delta);
            let (mut right, gref_r) = settled(&p, -delta);
            assert!((gref + gref_r).abs() < 1e-12);
            let mut m = rolling(&p, delta, gref + dgamma, vy, -200.0);
            let mut mm = rolling(&p, -delta, -(gref + dgamma), -vy, -200.0);
            for k in 0..20 {
                // A few periods with a wheel of each side slipping, to exercise the slip loops.
                m.omega[1] *= 0.98;
                mm.omega[0] *= 0.98;
                m.t = k as f64 * 0.01;
                mm.t = m.t;
                let a = left.step(&m).torque_add;
                let b = right.step(&mm).torque_add;
                let mirrored = [b[1], b[0], b[3], b[2]];
                for i in 0..4 {
                    assert!((a[i] - mirrored[i]).abs() < 1e-9, "step {k}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn inside_the_deadband_with_small_sideslip_there_is_no_torque() {
        let p = params();
        let delta = 0.02;
        let (mut c, gref) = settled(&p, delta);
        let db = deadband(&p.esc, VX);
        assert!(db > 0.02 && db < 0.06, "{db}");
        for k in 0..50 {
            let wobble = 0.8 * db * libm::sin(k as f64 * 0.3);
            let m = rolling(&p, delta, gref + wobble, -0.01 * VX, 150.0);
            let o = c.step(&m);
            assert_eq!(o.torque_add, [0.0; 4], "step {k}");
        }
        // The deadband narrows with speed.
        assert!(deadband(&p.esc, 10.0) > deadband(&p.esc, 30.0));
    }

    #[test]
    fn sideslip_beyond_its_limit_demands_a_moment_with_its_sign_even_on_track() {
        let p = params();
        let (mut c, gref) = settled(&p, 0.02);
        // Yaw rate on the reference, but the car drifts at β = −8° on a slippery road.
        let mut m = rolling(&p, 0.02, gref, libm::tan(-0.14) * VX, 0.0);
        m.mu = 0.3;
        let o = c.step(&m);
        assert!(yaw_moment(&p, &o.torque_add) < -100.0, "{:?}", o.torque_add);
        assert!(o.torque_add[1] < 0.0);
        // The limit is tighter on low friction.
        assert!(beta_limit(&p.esc, 0.2) < beta_limit(&p.esc, 1.0));
        assert!(beta_limit(&p.esc, 0.2) >= p.esc.beta_min);
    }

    #[test]
    fn anti_lock_reduces_braking_and_anti_spin_reduces_drive() {
        let p = params();
        let v = &p.vehicle;
        // Straight, no yaw error; one wheel locking under braking.
        let mut c = Esc::new(&p);
        let mut m = rolling(&p, 0.0, 0.0, 0.0, -500.0);
        m.omega[1] = 0.6 * VX / v.wheel_radius; // κ = −0.4
        let o = c.step(&m);
        assert!(o.torque_add[1] > 100.0, "{:?}", o.torque_add);
        assert!(m.torque_driver + o.torque_add[1] <= 0.0, "braking turned into drive");
        assert_eq!([o.torque_add[0], o.torque_add[2], o.torque_add[3]], [0.0; 3]);
        // One wheel spinning under drive.
        let mut c = Esc::new(&p);
        let mut m = rolling(&p, 0.0, 0.0, 0.0, 500.0);
        m.omega[2] = 1.4 * VX / v.wheel_radius; // κ = +0.4
        let o = c.step(&m);
        assert!(o.torque_add[2] < -100.0, "{:?}", o.torque_add);
        assert!(m.torque_driver + o.torque_add[2] >= 0.0, "drive turned into braking");
        assert_eq!([o.torque_add[0], o.torque_add[1], o.torque_add[3]], [0.0; 3]);
        assert!(o.torque_add.iter().all(|t| t.abs() <= v.torque_add_max));
        // A brake harder than the addition's limit can still be released completely.
        let mut c = Esc::new(&p);
        let mut m = rolling(&p, 0.0, 0.0, 0.0, -1.5 * v.torque_add_max);
        m.omega[1] = 0.2 * VX / v.wheel_radius; // κ = −0.8
        let mut t = 0.0;
        for _ in 0..30 {
            t = c.step(&m).torque_add[1];
        }
        assert!(t > v.torque_add_max, "released only {t} N·m");
        assert!(m.torque_driver + t <= 1e-9, "braking turned into drive");
    }

    #[test]
    fn a_slip_loop_releases_reapplies_and_hands_back() {
        let p = params();
        let e = &p.esc;
        let mut l = SlipLoop::default();
        let w = |slip| SlipInput {
            slip,
            read: slip,
            threshold: 0.1,
            torque: -800.0,
            max_correction: 600.0,
            scale: 10.0,
            ts: 0.01,
        };
        let mut rolling = SlipLoop::default();
        assert_eq!(rolling.step(e, &w(-0.05)), 0.0);
        assert!(!rolling.active);
        // A slip rising fast is caught before it crosses the threshold.
        assert!(rolling.step(e, &w(-0.095)) > 0.0 && rolling.active);
        let c1 = l.step(e, &w(-0.3));
        assert!(l.active && c1 > 0.0);
        assert!(l.step(e, &w(-0.3)) > c1, "the release grows while the wheel stays beyond");
        // Hard cap: the torque limit.
        for _ in 0..200 {
            assert!(l.step(e, &w(-0.9)) <= 600.0);
        }
        // Wheel recovers: the correction winds down (reapply) and the loop hands back.
        let mut last = f64::INFINITY;
        let mut steps = 0;
        while l.active && steps < 1000 {
            let c = l.step(e, &w(-0.02));
            assert!(c <= last + 1e-9);
            last = c;
            steps += 1;
        }
        assert!(!l.active && last == 0.0, "{steps} steps");
    }

    #[test]
    fn bad_input_and_low_speed_give_zero_torque_with_their_status() {
        let p = params();
        let mut c = Esc::new(&p);
        let mut m = rolling(&p, 0.05, 0.5, -2.0, -900.0);
        m.omega[0] = 0.0;
        m.yaw_rate = f64::NAN;
        let o = c.step(&m);
        assert_eq!(o.torque_add, [0.0; 4]);
        assert_eq!(o.diag.status, Status::InvalidInput);
        let mut m = rolling(&p, 0.05, 0.5, -2.0, -900.0);
        m.mu = 0.0;
        assert_eq!(c.step(&m).diag.status, Status::InvalidInput);
        let mut m = rolling(&p, 0.05, 0.5, -0.2, -900.0);
        m.vx = 0.3;
        m.omega = [0.0; 4];
        let o = c.step(&m);
        assert_eq!(o.torque_add, [0.0; 4]);
        assert_eq!(o.diag.status, Status::Inactive);
        assert!(o.diag.yaw_rate_ref.is_some());
    }

    #[test]
    fn the_reference_model_carries_the_understeer_gradient() {
        let p = params();
        let b = reference_model(&p.vehicle, &p.tire, &p.esc, VX);
        let l = p.vehicle.wheelbase();
        assert!((b.stability_factor() * l - p.esc.understeer_gradient).abs() < 1e-12);
        let mut e = p.esc;
        e.understeer_gradient = 0.0;
        let neutral = reference_model(&p.vehicle, &p.tire, &e, VX);
        assert_eq!(neutral.cr, Bicycle::from_params(&p.vehicle, &p.tire, VX).cr);
        assert!(neutral.stability_factor().abs() < 1e-12);
    }
}
