//! Plausibility in front of every controller: no single sample can corrupt it.
//!
//! A production ESC treats every signal as suspect. [`Plausible`] checks each sample of each
//! signal the controller reads against its physical range, its rate limit (the distance from the
//! last plausible value may grow by the limit times the time since) and, for the yaw rate, against
//! the two redundant references a car has (the rear wheels' speed difference and Ay/Vx: when they
//! agree with each other and not with the gyro for 0.15 s, below 0.4 g), and the steering angle
//! against the yaw response (δ = Lγ/Vx + Kus·Ay in calm, quasi-steady driving, for 0.3 s). A frozen
//! or non-finite timestamp is replaced by the last one plus a period. A rejected sample is
//! replaced by the signal's last plausible value and never reaches the controller: its filters,
//! integrators, warm starts and adaptive estimates see only plausible values (status 5 while
//! any is substituted). A signal rejected for longer than `plausibility.fault_time` is a latched
//! fault: passive, zero additional torque, status 4, the controller not stepped; once every
//! signal has been plausible for `plausibility.recovery_time` the controller starts afresh. The
//! diagnostics say which signals are being rejected (a bit per [`SIGNALS`] entry) and for how
//! long. Ranges and their sources: `docs/reliability.md`.
//!
//! With measured inputs (the estimator behind it) Vx, Vy and μ are the estimator's and are not
//! checked here. No heap: a few numbers per signal.

use crate::control::{additional_torque_range, Controller, Diagnostics, Measurement, Output, Status};
use crate::inplace;
use crate::params::{Params, Plausibility, MU_RANGE};
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

/// The signals, in [`Measurement::to_fields`] order: bit `i` of `Diagnostics::rejected` is
/// `SIGNALS[i]`.
pub const SIGNALS: [&str; Measurement::FIELDS] = [
    "t",
    "vx",
    "vy",
    "yaw_rate",
    "ax",
    "ay",
    "delta_f",
    "omega_fl",
    "omega_fr",
    "omega_rl",
    "omega_rr",
    "torque_driver",
    "mu",
];

use crate::control::field::{AX, AY, MU, OMEGA, T, VX, VY};
const YAW: usize = crate::control::field::YAW_RATE;
const DELTA: usize = crate::control::field::DELTA_F;
const TD: usize = crate::control::field::TORQUE_DRIVER;
/// The signals an estimator in front of the controller computes (not checked with measured inputs).
const ESTIMATED: [usize; 3] = [VX, VY, MU];
/// Reverse wheel speed still plausible [m/s] (a car rolling back).
const WHEEL_REVERSE: f64 = 20.0;
/// Below this speed the yaw rate's cross-check is not made [m/s].
const CROSS_SPEED: f64 = 5.0;
/// The cross-check's relative tolerance [-].
const CROSS_SHARE: f64 = 0.3;
/// The cross-check must fail this long before the yaw rate is rejected [s]: in a quick lane
/// change the sideslip rate parts Ay/Vx from γ and the controller's own torques part the rear
/// wheels, for a few periods, while a stuck or flipped gyro disagrees for good.
const CROSS_TIME: f64 = 0.15;
/// The rear wheels tell the yaw rate only while rolling within this share of Vx [-].
const CROSS_ROLLING: f64 = 0.1;
/// The cross-check is made only below this |Ay| [m/s²]: in a spin or at the limit the sideslip
/// parts both references from γ at once (a spinning car's Ay/Vx and wheels agree at half its γ).
const CROSS_AY_MAX: f64 = 4.0;

/// The steering's cross-check against the yaw response is made only up to this |Ay| [m/s²]: far
/// below any dry or wet road's limit, where the car goes where it is steered (at the limit it
/// plows or is countersteered, and the check stands back).
const STEER_AY_MAX: f64 = 2.0;
/// With μ unknown (measured inputs) more steering than the yaw asks for is judged only up to this
/// |Ay| [m/s²]: a car plowing on wet ice is at its limit near 0.5 m/s².
const STEER_AY_ANY_ROAD: f64 = 0.4;
/// ... and up to this |Ax| [m/s²]: braking or driving on a μ-split road (and any yaw moment of
/// the wheels' forces) asks for steering the yaw does not show.
const STEER_AX_MAX: f64 = 1.0;
/// ... and from this speed [m/s] (the wheels' mean speed: the check needs no estimate).
const STEER_SPEED: f64 = 10.0;
/// Tolerance of the road-wheel angle against the one the yaw response asks for [rad] plus a
/// share of it [-] (the driver's steering leads the yaw by about 0.1 s).
const STEER_TOLERANCE: f64 = 0.015;
const STEER_SHARE: f64 = 0.3;
/// The yaw rate must agree with Ay/Vx this well for the car to be quasi-steady [rad/s].
const STEER_STEADY: f64 = 0.03;
/// The disagreement must last this long before the steering angle is rejected [s].
const STEER_TIME: f64 = 0.3;

/// One cross-check's clock `since` (NaN: not running) on this period's verdict (`Some(true)`:
/// the signal disagrees, `Some(false)`: it agrees, `None`: the check cannot tell): whether the
/// signal is accepted, and whether it is pending (accepted, but disagreeing for less than `time`).
/// A disagreement starts the clock and an agreement stops it; where the check cannot tell, a
/// pending disagreement is dropped (a transient) but a signal already rejected stays rejected
/// until the check sees it agree again.
fn judge(since: &mut f64, verdict: Option<bool>, t: f64, ts: f64, time: f64) -> (bool, bool) {
    let rejected = |s: f64| s.is_finite() && t - s + ts >= time;
    match verdict {
        Some(true) if since.is_nan() => *since = t,
        Some(false) => *since = f64::NAN,
        None if !rejected(*since) => *since = f64::NAN,
        _ => {}
    }
    if since.is_nan() {
        (true, false)
    } else {
        let accepted = !rejected(*since);
        (accepted, accepted)
    }
}

/// A controller behind the plausibility checks.
pub struct Plausible<C: Controller> {
    pub inner: C,
    cfg: Plausibility,
    ts: f64,
    steering_ratio: f64,
    wheel_radius: f64,
    track: f64,
    torque_add_max: f64,
    /// Vx, Vy and μ are the estimator's (not checked).
    measured: bool,
    /// Each signal's last plausible value and when it was taken [s] (NaN: none yet).
    held: [f64; Measurement::FIELDS],
    held_t: [f64; Measurement::FIELDS],
    /// Since when each signal has been rejected [s] (NaN: it is not).
    rejected_since: [f64; Measurement::FIELDS],
    last_t: f64,
    /// Since when the yaw rate's cross-check has failed [s] (NaN: it has not).
    cross_since: f64,
    /// Since when the steering angle has disagreed with the yaw response [s] (NaN: it has not).
    steer_since: f64,
    wheelbase: f64,
    understeer: f64,
    latched: bool,
    /// Since when every signal has been plausible while latched [s].
    plausible_since: f64,
}

impl<C: Controller> Plausible<C> {
    /// `measured`: the inner controller estimates Vx, Vy and μ itself.
    pub fn new(p: &Params, inner: C, measured: bool) -> Self {
        crate::inplace::by_value(|slot| Plausible::new_in(slot, p, |s| s.write(inner), measured))
    }

    /// [`Plausible::new`] built where it is to live ([`crate::inplace`]), the inner controller
    /// by `inner` in its place (it must return that place: checked).
    pub fn new_in<'a>(
        slot: &'a mut MaybeUninit<Self>,
        p: &Params,
        inner: impl FnOnce(&mut MaybeUninit<C>) -> &mut C,
        measured: bool,
    ) -> &'a mut Self {
        let s = slot.as_mut_ptr();
        // SAFETY: `s` points to the slot, valid for writes; the inner controller is built in its
        // field (checked) and every other field written before the slot is taken as initialized.
        #[allow(unsafe_code)]
        unsafe {
            inplace::build_field(addr_of_mut!((*s).inner), inner);
            addr_of_mut!((*s).cfg).write(p.plausibility);
            addr_of_mut!((*s).ts).write(p.upper.ts);
            addr_of_mut!((*s).steering_ratio).write(p.vehicle.steering_ratio);
            addr_of_mut!((*s).wheel_radius).write(p.vehicle.wheel_radius);
            addr_of_mut!((*s).track).write(p.vehicle.track);
            addr_of_mut!((*s).torque_add_max).write(p.vehicle.torque_add_max);
            addr_of_mut!((*s).measured).write(measured);
            addr_of_mut!((*s).held).write([f64::NAN; Measurement::FIELDS]);
            addr_of_mut!((*s).held_t).write([f64::NAN; Measurement::FIELDS]);
            addr_of_mut!((*s).rejected_since).write([f64::NAN; Measurement::FIELDS]);
            addr_of_mut!((*s).last_t).write(f64::NAN);
            addr_of_mut!((*s).cross_since).write(f64::NAN);
            addr_of_mut!((*s).steer_since).write(f64::NAN);
            addr_of_mut!((*s).wheelbase).write(p.vehicle.wheelbase());
            addr_of_mut!((*s).understeer).write(p.upper.reference_understeer);
            addr_of_mut!((*s).latched).write(false);
            addr_of_mut!((*s).plausible_since).write(f64::NAN);
            slot.assume_init_mut()
        }
    }

    fn clear(&mut self) {
        self.held = [f64::NAN; Measurement::FIELDS];
        self.held_t = [f64::NAN; Measurement::FIELDS];
        self.rejected_since = [f64::NAN; Measurement::FIELDS];
        self.last_t = f64::NAN;
        self.cross_since = f64::NAN;
        self.steer_since = f64::NAN;
        self.latched = false;
        self.plausible_since = f64::NAN;
    }

    fn checked(&self, i: usize) -> bool {
        !(self.measured && ESTIMATED.contains(&i))
    }

    /// Signal `i`'s range.
    fn range(&self, i: usize) -> (f64, f64) {
        let c = &self.cfg;
        let w = c.wheel_speed_max / self.wheel_radius;
        match i {
            VX => (c.vx_min, c.vx_max),
            VY => (-c.vy_max, c.vy_max),
            YAW => (-c.yaw_rate_max, c.yaw_rate_max),
            AX | AY => (-c.accel_max, c.accel_max),
            DELTA => (-c.handwheel_max / self.steering_ratio, c.handwheel_max / self.steering_ratio),
            TD => (-c.torque_driver_max, c.torque_driver_max),
            MU => MU_RANGE,
            _ if (OMEGA..OMEGA + 4).contains(&i) => (-WHEEL_REVERSE / self.wheel_radius, w),
            _ => (f64::NEG_INFINITY, f64::INFINITY),
        }
    }

    /// Signal `i`'s rate limit [unit/s] (infinite: none).
    fn rate(&self, i: usize) -> f64 {
        let c = &self.cfg;
        match i {
            VX => c.vx_rate_max,
            VY => c.vy_rate_max,
            YAW => c.yaw_accel_max,
            AX | AY => c.jerk_max,
            DELTA => c.handwheel_rate_max / self.steering_ratio,
            _ if (OMEGA..OMEGA + 4).contains(&i) => c.wheel_accel_max,
            _ => f64::INFINITY,
        }
    }

    /// Whether value `x` of signal `i` at time `t` is plausible against its range and rate.
    fn plausible(&self, i: usize, x: f64, t: f64) -> bool {
        let (lo, hi) = self.range(i);
        if !(x.is_finite() && (lo..=hi).contains(&x)) {
            return false;
        }
        let (h, ht) = (self.held[i], self.held_t[i]);
        !h.is_finite() || libm::fabs(x - h) <= self.rate(i) * (t - ht).max(self.ts)
    }

    /// The yaw rate against the rear wheels' speed difference and Ay/Vx: implausible when both,
    /// agreeing with each other, disagree with it (the wheels only while they roll); `None` where
    /// the references cannot tell.
    fn yaw_disagrees(&self, f: &[f64; Measurement::FIELDS]) -> Option<bool> {
        let (vx, gamma) = (f[VX], f[YAW]);
        if !(vx.is_finite() && vx > CROSS_SPEED && libm::fabs(f[AY]) <= CROSS_AY_MAX) {
            return None;
        }
        let (rl, rr) = (f[OMEGA + 2] * self.wheel_radius, f[OMEGA + 3] * self.wheel_radius);
        let rolling = |v: f64| libm::fabs(v - vx) <= CROSS_ROLLING * vx;
        if !(rolling(rl) && rolling(rr)) {
            return None;
        }
        let wheels = (rr - rl) / self.track;
        let lateral = f[AY] / vx;
        let tol = self.cfg.yaw_cross_tolerance + CROSS_SHARE * libm::fabs(gamma);
        // The two references must agree with each other: in a limit manoeuvre the sideslip rate
        // and the controller's braking part them from γ and from each other.
        if libm::fabs(wheels - lateral) > tol {
            return None;
        }
        Some(libm::fabs(gamma - wheels) > tol && libm::fabs(gamma - lateral) > tol)
    }

    /// The safe mode's output: status sensor fault, the slip loops' torques alone.
    fn degraded(&self, torque: [f64; 4], rejected: u16, longest: f64) -> Output {
        Output { torque_add: torque, ..self.passive(Status::SensorFault, rejected, longest) }
    }

    /// The road-wheel angle against the one the yaw response asks for, δ = Lγ/Vx + Kus·Ay, in
    /// quasi-steady driving well inside the linear range (the speed from the wheels, so with
    /// measured inputs too): a stuck, flipped or offset steering sensor; `None` outside that range.
    fn steer_disagrees(&self, f: &[f64; Measurement::FIELDS]) -> Option<bool> {
        let w: [f64; 4] = core::array::from_fn(|i| f[OMEGA + i] * self.wheel_radius);
        let vx = 0.25 * w.iter().sum::<f64>();
        let rolling = w.iter().all(|&v| libm::fabs(v - vx) <= CROSS_ROLLING * vx);
        let (gamma, ay) = (f[YAW], f[AY]);
        if !(rolling
            && vx > STEER_SPEED
            && libm::fabs(ay) <= STEER_AY_MAX
            && libm::fabs(f[AX]) <= STEER_AX_MAX)
        {
            return None;
        }
        if !self.measured && libm::fabs(ay) > 0.5 * f[MU] * crate::G {
            return None;
        }
        if libm::fabs(gamma - ay / vx) > STEER_STEADY {
            return None;
        }
        let expected = self.wheelbase * gamma / vx + self.understeer * ay;
        let delta = f[DELTA];
        if libm::fabs(delta - expected) <= STEER_TOLERANCE + STEER_SHARE * libm::fabs(expected) {
            return Some(false);
        }
        // More steering than the yaw asks for is also a car plowing at its limit: with measured
        // inputs μ is not known here, so that side is judged only where no road's limit is.
        let too_much = delta * expected >= 0.0 && libm::fabs(delta) > libm::fabs(expected);
        if too_much && self.measured && libm::fabs(ay) > STEER_AY_ANY_ROAD {
            return None;
        }
        Some(true)
    }

    fn passive(&self, status: Status, rejected: u16, longest: f64) -> Output {
        Output {
            torque_add: [0.0; 4],
            diag: Diagnostics { status, rejected, rejected_for: longest, ..Diagnostics::default() },
        }
    }
}

impl<C: Controller> Controller for Plausible<C> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn confide(&mut self, c: &crate::control::Confidence) {
        self.inner.confide(c)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.clear();
    }

    fn step(&mut self, m: &Measurement) -> Output {
        let mut f = m.to_fields();
        let mut rejected: u16 = 0;
        // Time: finite and increasing, else the last plus a period.
        let t = if f[T].is_finite() && (self.last_t.is_nan() || f[T] > self.last_t) {
            f[T]
        } else {
            rejected |= 1 << T;
            if self.last_t.is_finite() {
                self.last_t + self.ts
            } else {
                0.0
            }
        };
        f[T] = t;
        let mut ok = [true; Measurement::FIELDS];
        for (i, k) in ok.iter_mut().enumerate().skip(1) {
            *k = !self.checked(i) || self.plausible(i, f[i], t);
        }
        // The cross-check on values that passed their own checks (the speed and wheels held ones).
        let mut suspect = false;
        if ok[YAW] && self.checked(VX) {
            let mut g = f;
            for i in [VX, AY, OMEGA + 2, OMEGA + 3] {
                if !ok[i] {
                    g[i] = self.held[i];
                }
            }
            let verdict = self.yaw_disagrees(&g);
            let (accepted, pending) = judge(&mut self.cross_since, verdict, t, self.ts, CROSS_TIME);
            ok[YAW] = accepted;
            // Suspect: passed on, but not held (the held value stays the last consistent one).
            suspect = pending;
        }
        // The steering against the yaw response, on signals that passed their own checks.
        let consistent = [YAW, AX, AY, DELTA, OMEGA, OMEGA + 1, OMEGA + 2, OMEGA + 3].iter().all(|&i| ok[i]);
        let judged =
            if consistent && !suspect && (self.measured || ok[MU]) { self.steer_disagrees(&f) } else { None };
        let (accepted, steer_suspect) = judge(&mut self.steer_since, judged, t, self.ts, STEER_TIME);
        ok[DELTA] &= accepted;
        let mut missing = false;
        for i in 0..Measurement::FIELDS {
            if i == T || !self.checked(i) {
                continue;
            }
            if ok[i] {
                let suspect_now = (i == YAW && suspect) || (i == DELTA && steer_suspect);
                if !suspect_now {
                    self.held[i] = f[i];
                    self.held_t[i] = t;
                }
                self.rejected_since[i] = f64::NAN;
            } else {
                rejected |= 1 << i;
                if self.rejected_since[i].is_nan() {
                    self.rejected_since[i] = t;
                }
                missing |= self.held[i].is_nan();
                f[i] = self.held[i];
            }
        }
        if rejected & (1 << T) != 0 {
            self.rejected_since[T] = if self.rejected_since[T].is_nan() { t } else { self.rejected_since[T] };
        } else {
            self.rejected_since[T] = f64::NAN;
        }
        self.last_t = t;
        let longest =
            self.rejected_since.iter().filter(|s| s.is_finite()).map(|s| t - s + self.ts).fold(0.0, f64::max);
        if longest > self.cfg.fault_time {
            self.latched = true;
        }
        let seen = Measurement::from_fields(&f);
        if self.latched {
            if rejected != 0 {
                self.plausible_since = f64::NAN;
            } else if self.plausible_since.is_nan() {
                self.plausible_since = t;
            }
            let back = rejected == 0 && t - self.plausible_since + self.ts >= self.cfg.recovery_time;
            if !back {
                // The safe mode: yaw control off; the controller keeps what follows the car
                // current and its slip loops on.
                let torque = if missing { [0.0; 4] } else { self.inner.idle(&seen, rejected) };
                let (lo, hi) = additional_torque_range(seen.torque_driver, self.torque_add_max);
                let torque = torque.map(|x| if x.is_finite() { x.clamp(lo, hi) } else { 0.0 });
                return self.degraded(torque, rejected, longest);
            }
            // Recovered: the controller goes on from plausible values (this period is its step,
            // not an idle one as well).
            self.latched = false;
            self.plausible_since = f64::NAN;
            self.inner.restart();
        }
        if missing {
            // A signal that has never been plausible has nothing to hold.
            return self.passive(Status::InvalidInput, rejected, longest);
        }
        let mut out = self.inner.step_held(&seen, rejected);
        if rejected != 0 && out.diag.status == Status::Ok {
            out.diag.status = Status::Substituted;
        }
        out.diag.rejected = rejected;
        out.diag.rejected_for = longest;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Off;

    /// Counts its steps and keeps the last measurement it saw.
    #[derive(Default)]
    struct Probe {
        seen: Option<Measurement>,
        steps: usize,
        resets: usize,
        idles: usize,
        held: u16,
    }

    impl Controller for Probe {
        fn name(&self) -> &'static str {
            "probe"
        }
        fn reset(&mut self) {
            self.resets += 1;
        }
        fn step(&mut self, m: &Measurement) -> Output {
            self.seen = Some(*m);
            self.steps += 1;
            Output { torque_add: [10.0; 4], diag: Diagnostics::default() }
        }
        fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
            self.held = held;
            self.step(m)
        }
        fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
            self.seen = Some(*m);
            self.held = held;
            self.idles += 1;
            [0.0; 4]
        }
    }

    fn cruise(t: f64) -> Measurement {
        let p = Params::default();
        let w = 20.0 / p.vehicle.wheel_radius;
        Measurement {
            t,
            vx: 20.0,
            vy: 0.1,
            yaw_rate: 0.2,
            ax: 0.0,
            ay: 4.0,
            delta_f: 0.02,
            omega: [w - 0.4, w + 0.4, w - 0.5, w + 0.5],
            torque_driver: 50.0,
            mu: 0.9,
        }
    }

    #[test]
    fn an_absurd_sample_is_replaced_by_the_held_value_and_never_reaches_the_controller() {
        let p = Params::default();
        let mut c = Plausible::new(&p, Probe::default(), false);
        assert_eq!(c.step(&cruise(0.0)).diag.status, Status::Ok);
        for (k, bad) in [1e300, -1e300, 1e6, f64::NAN, f64::INFINITY, 200.0].into_iter().enumerate() {
            let mut m = cruise(0.01 * (k + 1) as f64);
            m.yaw_rate = bad;
            let o = c.step(&m);
            assert_eq!(o.diag.status, Status::Substituted, "{bad}");
            assert_eq!(o.diag.rejected, 1 << YAW, "{bad}");
            assert_eq!(c.inner.seen.unwrap().yaw_rate, 0.2, "{bad}: the controller saw the held value");
            assert_eq!(c.inner.held, 1 << YAW, "{bad}: and was told it is held");
        }
    }

    #[test]
    fn a_sign_flip_and_a_stuck_gyro_fail_the_rate_limit_and_the_cross_check() {
        let p = Params::default();
        let mut c = Plausible::new(&p, Probe::default(), false);
        c.step(&cruise(0.0));
        let mut m = cruise(0.01);
        m.yaw_rate = -0.25;
        assert_eq!(c.step(&m).diag.rejected, 1 << YAW, "beyond the yaw acceleration's limit");
        // A flip the rate limit lets through (0.4 rad/s in 10 ms) fails the cross-check once it lasts.
        let mut c = Plausible::new(&p, Probe::default(), false);
        c.step(&cruise(0.0));
        let flips: std::vec::Vec<u16> = (1..30)
            .map(|k| {
                let mut m = cruise(0.01 * k as f64);
                m.yaw_rate = -0.2;
                c.step(&m).diag.rejected
            })
            .collect();
        let n = (CROSS_TIME / p.upper.ts).round() as usize;
        assert!(
            flips[..n - 1].iter().all(|&r| r == 0) && flips[n + 1..].iter().all(|&r| r == 1 << YAW),
            "{flips:?}"
        );
        assert_eq!(c.inner.seen.unwrap().yaw_rate, 0.2, "the last consistent value is held");
        // A gyro stuck at 0 in the turn: plausible by range and rate once it got there slowly, but
        // the wheels and Ay/Vx both say 0.2 rad/s.
        let mut c = Plausible::new(&p, Probe::default(), false);
        for k in 0..70 {
            let mut m = cruise(0.01 * k as f64);
            m.yaw_rate = (0.2 - 0.004 * k as f64).max(0.0);
            let o = c.step(&m);
            if k > 40 + (CROSS_TIME / p.upper.ts) as usize {
                assert_ne!(o.diag.rejected & (1 << YAW), 0, "{k}: {}", m.yaw_rate);
            }
        }
    }

    #[test]
    fn a_lasting_fault_latches_passive_and_recovers_once_plausible() {
        let p = Params::default();
        let mut c = Plausible::new(&p, Probe::default(), false);
        let dt = p.upper.ts;
        c.step(&cruise(0.0));
        let mut k = 1;
        let mut status = Status::Ok;
        while k as f64 * dt < 0.5 {
            let mut m = cruise(k as f64 * dt);
            m.ay = 1e300;
            let o = c.step(&m);
            status = o.diag.status;
            assert!(o.diag.rejected_for <= k as f64 * dt + 1e-9);
            if k as f64 * dt > p.plausibility.fault_time + dt {
                assert_eq!(status, Status::SensorFault, "{k}");
                assert_eq!(o.torque_add, [0.0; 4]);
            }
            k += 1;
        }
        assert_eq!(status, Status::SensorFault);
        assert!(c.inner.idles > 20, "the safe mode keeps the controller current: {}", c.inner.idles);
        assert_eq!(c.inner.seen.unwrap().ay, 4.0, "on the held value");
        let steps = c.inner.steps;
        let resets = c.inner.resets;
        // Plausible again: passive for the recovery time, then the controller afresh, well within 0.5 s.
        let back = k;
        loop {
            let o = c.step(&cruise(k as f64 * dt));
            if o.diag.status == Status::Ok {
                break;
            }
            assert_eq!(o.diag.status, Status::SensorFault);
            k += 1;
            assert!(((k - back) as f64) * dt < 0.5, "no recovery");
        }
        assert_eq!(c.inner.resets, resets + 1);
        assert_eq!(c.inner.steps, steps + 1);
        // One period, one call into the controller: the recovering period is a step, not an
        // idle period as well (an estimator would integrate it twice).
        let mut c = Plausible::new(&p, Probe::default(), false);
        for k in 0..85 {
            let mut m = cruise(k as f64 * dt);
            if (5..45).contains(&k) {
                m.ay = 1e300;
            }
            c.step(&m);
        }
        assert_eq!(c.inner.idles + c.inner.steps, 85);
        assert!(c.inner.idles > 30 && c.inner.steps > 30, "{} idle, {} steps", c.inner.idles, c.inner.steps);
    }

    #[test]
    fn the_safe_mode_keeps_the_anti_lock_loops_and_holds_a_doubtful_wheels() {
        let p = Params::default();
        let r = p.vehicle.wheel_radius;
        // Braking hard straight ahead, the front-left wheel locking.
        let braking = |k: usize| {
            let mut m = cruise(k as f64 * p.upper.ts);
            m.yaw_rate = 0.0;
            m.ay = 0.0;
            m.delta_f = 0.0;
            m.torque_driver = -800.0;
            m.omega = [0.6 * 20.0 / r, 20.0 / r, 20.0 / r, 20.0 / r];
            m
        };
        for signal in [YAW, OMEGA] {
            let mut c = Plausible::new(&p, crate::esc::Esc::new(&p), false);
            let mut out = std::vec::Vec::new();
            for k in 0..60 {
                let mut m = braking(k);
                if k >= 10 {
                    let mut f = m.to_fields();
                    f[signal] = 1e300;
                    m = Measurement::from_fields(&f);
                }
                out.push(c.step(&m));
            }
            let last = out.last().unwrap();
            assert_eq!(last.diag.status, Status::SensorFault, "{}", SIGNALS[signal]);
            // The locking wheel released, by its loop (gyro at fault) or by its last correction
            // held (its own speed at fault: an ABS's pressure hold).
            assert!(last.torque_add[0] > 100.0, "{}: {:?}", SIGNALS[signal], last.torque_add);
            if signal == OMEGA {
                assert!(
                    out[10..].iter().all(|o| o.torque_add[0] == out[9].torque_add[0]),
                    "held from the fault on"
                );
            }
        }
    }

    #[test]
    fn the_steering_is_checked_against_the_yaw_response_in_calm_driving() {
        let p = Params::default();
        let (vx, ay) = (12.0, 1.8);
        let gamma = ay / vx;
        let steady = p.vehicle.wheelbase() * gamma / vx + p.upper.reference_understeer * ay;
        let turn = |t: f64, delta: f64, mu: f64, ax: f64| {
            let w = vx / p.vehicle.wheel_radius;
            let d = 0.5 * p.vehicle.track * gamma / p.vehicle.wheel_radius;
            Measurement {
                t,
                vx,
                vy: 0.0,
                yaw_rate: gamma,
                ax,
                ay,
                delta_f: delta,
                omega: [w - d, w + d, w - d, w + d],
                torque_driver: 0.0,
                mu,
            }
        };
        for measured in [false, true] {
            // (steering seen, μ, Ax, rejected after a second)
            let cases = [
                (steady, 0.9, 0.0, false),
                (-steady, 0.9, 0.0, true),
                (0.0, 0.9, 0.0, true),
                (steady + 0.05, 0.9, 0.0, !measured),
                // Plowing at an icy road's limit and braking: the check stands back.
                (steady + 0.05, 0.2, 0.0, false),
                (steady + 0.05, 0.9, -3.0, false),
                // Too little steering is no plowing: judged on any road once μ is not known
                // (with μ known, the check waits for a calmer car on ice).
                (0.0, 0.2, 0.0, measured),
            ];
            for (delta, mu, ax, rejected) in cases {
                let mut c = Plausible::new(&p, Probe::default(), measured);
                // Calm and consistent first, then the steering signal as the case says.
                for k in 0..20 {
                    c.step(&turn(k as f64 * p.upper.ts, steady, mu, ax));
                }
                let mut o = Output::default();
                for k in 20..120 {
                    o = c.step(&turn(k as f64 * p.upper.ts, delta, mu, ax));
                }
                let what = std::format!("δ {delta:.3} (car {steady:.3}) μ {mu} Ax {ax} measured {measured}");
                assert_eq!(o.diag.rejected & (1 << DELTA) != 0, rejected, "{what}");
                if rejected {
                    assert_eq!(o.diag.status, Status::SensorFault, "{what}: a lasting fault latches");
                    assert_eq!(
                        c.inner.seen.unwrap().delta_f,
                        steady,
                        "{what}: the last consistent angle held"
                    );
                }
            }
        }
    }

    #[test]
    fn a_frozen_timestamp_is_advanced_and_measured_mode_leaves_the_estimates_alone() {
        let p = Params::default();
        let mut c = Plausible::new(&p, Probe::default(), true);
        let mut m = cruise(1.0);
        m.vx = f64::NAN;
        m.vy = f64::NAN;
        m.mu = f64::NAN;
        assert_eq!(c.step(&m).diag.status, Status::Ok);
        let o = c.step(&m);
        assert_eq!(o.diag.rejected, 1 << T);
        assert_eq!(c.inner.seen.unwrap().t, 1.0 + p.upper.ts);
        // Never plausible from the start: nothing to hold, passive.
        let mut c = Plausible::new(&p, Off, false);
        let mut m = cruise(0.0);
        m.vx = 1e9;
        assert_eq!(c.step(&m).diag.status, Status::InvalidInput);
    }
}
