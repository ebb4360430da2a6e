//! Anti-lock / anti-spin slip control: a PI loop per wheel that takes torque off a wheel whose
//! slip runs beyond its threshold, with priority over whatever torque a stability controller asks
//! for. Used by `esc` and, with `lower.slip_control`, after the NMPC's lower layer (the duty of
//! the ABS/TCS that production ESC includes). No heap.

use crate::control::{additional_torque_range, Confidence, Measurement};
use crate::params::{Esc as EscParams, Vehicle};
use crate::reference::REFERENCE_VX_MIN;
use crate::vehicle::kinematics::wheel_speed_coeffs;
use crate::vehicle::wheel::slip_ratio;

/// Measured slip ratios from the wheel speeds and the wheel-centre speeds Vx + c_i γ.
pub fn slip_ratios(v: &Vehicle, m: &Measurement) -> [f64; 4] {
    let c = wheel_speed_coeffs(v, m.delta_f);
    core::array::from_fn(|i| slip_ratio(v.wheel_radius * m.omega[i], m.vx + c[i] * m.yaw_rate))
}

/// The slips a slip loop acts on [-]: `now`, from the readings carried forward by the torques
/// applied since (the threshold and the PI act on it), and `read`, from the readings as they are,
/// for the look-ahead's rate of rise (the carried slip steps with each torque change the loop
/// makes, and a look-ahead on that rate chattered).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopSlips {
    pub now: [f64; 4],
    pub read: [f64; 4],
}

impl LoopSlips {
    /// Slips without a lead: now as read.
    pub fn exact(slip: [f64; 4]) -> Self {
        LoopSlips { now: slip, read: slip }
    }
}

/// The slips the loops act on: from the wheel speeds as measured when an estimator confided them
/// ([`Confidence::wheel_speeds`]; its own are filtered), else from `m`'s; now with the readings'
/// lead ([`Confidence::wheel_speed_lead`]).
pub fn loop_slip_ratios(v: &Vehicle, m: &Measurement, c: &Confidence) -> LoopSlips {
    let read = c.for_slip_loops(m);
    if c.wheel_speed_lead == [0.0; 4] {
        return LoopSlips::exact(slip_ratios(v, &read));
    }
    let now = Measurement { omega: core::array::from_fn(|i| read.omega[i] + c.wheel_speed_lead[i]), ..read };
    LoopSlips { now: slip_ratios(v, &now), read: slip_ratios(v, &read) }
}

/// The wheels whose slip the plausibility checks' `held` mask leaves unknown: a held wheel speed,
/// or every wheel with a held Vx (the slips are against it).
pub fn held_wheels(held: u16) -> [bool; 4] {
    use crate::control::field::{OMEGA, VX};
    core::array::from_fn(|i| held & (1 << (OMEGA + i) | 1 << VX) != 0)
}

/// Slip threshold [-] at speed `vx` for a wheel whose nominal threshold is `target`: at least
/// `slip_speed / Vx`, so that at low speed a small absolute slip speed does not trigger it.
pub fn slip_threshold(e: &EscParams, target: f64, vx: f64) -> f64 {
    target.max(e.slip_speed / vx.abs().max(REFERENCE_VX_MIN))
}

/// One wheel's slip loop: anti-lock under braking torque, anti-spin under drive torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipLoop {
    /// In control (entered at the threshold, left once released back to zero inside the band).
    pub active: bool,
    /// Integral of the correction [N·m].
    pub integral: f64,
    /// Slip ratio as read in the previous period, for the slip rate (NaN: none yet).
    pub last_slip: f64,
}

impl Default for SlipLoop {
    fn default() -> Self {
        SlipLoop { active: false, integral: 0.0, last_slip: f64::NAN }
    }
}

/// What a slip loop needs of one wheel in one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipInput {
    /// Slip ratio now [-] (the reading carried forward by the torques since).
    pub slip: f64,
    /// Slip ratio as read [-], for its rate of rise.
    pub read: f64,
    /// Slip threshold [-].
    pub threshold: f64,
    /// Torque the wheel would get without slip control: driver demand plus yaw torque [N·m].
    pub torque: f64,
    /// Largest correction the torque limits allow [N·m].
    pub max_correction: f64,
    /// Proportional gain scale Iw Vx / Re [N·m·s per unit slip].
    pub scale: f64,
    pub ts: f64,
}

impl SlipLoop {
    /// The correction [N·m], ≥ 0, that takes torque off the wheel in the direction it is applied
    /// (the caller adds `−sgn(torque) · correction`). PI on the slip beyond the threshold:
    /// release while the wheel slips beyond it, reapply (the integral winds down) once it is
    /// back; never more than the applied torque, so the wheel's torque never reverses sign.
    pub fn step(&mut self, e: &EscParams, w: &SlipInput) -> f64 {
        let dir = if w.torque < 0.0 { -1.0 } else { 1.0 };
        // Slip rate over the last period: a wheel running away is caught before it crosses the
        // threshold (the wheel-acceleration threshold of ABS/TCS), over the actuator's delay.
        let rate = if self.last_slip.is_finite() { (w.read - self.last_slip) / w.ts } else { 0.0 };
        self.last_slip = w.read;
        // Slip beyond the threshold in the direction the torque drives it, now and predicted.
        let excess = dir * w.slip - w.threshold;
        let predicted = excess + e.slip_horizon * (dir * rate).max(0.0);
        let cap = w.torque.abs().min(w.max_correction).max(0.0);
        if !self.active {
            if predicted <= 0.0 {
                return 0.0;
            }
            self.active = true;
            self.integral = 0.0;
        }
        // The integral finds the torque the tire can take, which does not scale with speed; the
        // proportional part damps the slip dynamics, whose gain falls as 1/Vx.
        self.integral = (self.integral + w.ts * e.slip_ki * excess).clamp(0.0, cap);
        let c = (e.slip_kp * w.scale * predicted + self.integral).clamp(0.0, cap);
        if self.integral <= 0.0 && excess < -e.slip_hysteresis {
            // Fully reapplied and well inside the band: hand the wheel back.
            self.active = false;
        }
        c
    }
}

/// Share [0, 1] of the slip loops' corrections applied at speed `vx` [m/s]: none below
/// `esc.vx_min`, all from `esc.vx_slip`, linear between.
pub fn slip_fade(e: &EscParams, vx: f64) -> f64 {
    crate::math::ramp(vx, e.vx_min, e.vx_slip)
}

/// The four wheels' slip loops and the rear axle's select-low.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlipControl {
    loops: [SlipLoop; 4],
    /// Each wheel's last correction [N·m], held while its wheel speed is.
    last: [f64; 4],
}

impl SlipControl {
    pub fn reset(&mut self) {
        self.loops = [SlipLoop::default(); 4];
        self.last = [0.0; 4];
    }

    /// The loop states (for tests and logs).
    pub fn loops(&self) -> &[SlipLoop; 4] {
        &self.loops
    }

    /// Additional torques [N·m] after slip control: `base` (the stability controller's) less the
    /// loops' corrections scaled by `fade` ∈ [0, 1], within the additional-torque range. `slip`
    /// is the measured slip ratios ([`loop_slip_ratios`]), `thresholds` front and rear. The
    /// wheels whose speed is `held` (substituted by the plausibility checks, not measured) have
    /// their loops not stepped and keep their last correction, as an ABS holds its pressure on a
    /// doubtful reading.
    #[allow(clippy::too_many_arguments)]
    pub fn apply_held(
        &mut self,
        v: &Vehicle,
        e: &EscParams,
        m: &Measurement,
        slip: &LoopSlips,
        thresholds: [f64; 2],
        base: [f64; 4],
        fade: f64,
        ts: f64,
        held: [bool; 4],
    ) -> [f64; 4] {
        let scale = v.wheel_inertia * m.vx / v.wheel_radius;
        let (lo, hi) = additional_torque_range(m.torque_driver, v.torque_add_max);
        let mut dir = [1.0; 4];
        let mut cap = [0.0; 4];
        let mut correction = [0.0; 4];
        for i in 0..4 {
            let applied = m.torque_driver + base[i];
            dir[i] = if applied < 0.0 { -1.0 } else { 1.0 };
            // ΔT = base − dir · c within [lo, hi]: a release may cancel the driver's whole torque.
            let max_correction = if dir[i] < 0.0 { hi - base[i] } else { base[i] - lo };
            cap[i] = applied.abs().min(max_correction).max(0.0);
            let input = SlipInput {
                slip: slip.now[i],
                read: slip.read[i],
                threshold: thresholds[i / 2],
                torque: applied,
                max_correction,
                scale,
                ts,
            };
            correction[i] = if held[i] { self.last[i].min(cap[i]) } else { self.loops[i].step(e, &input) };
        }
        // Select-low on the braked rear axle (as in ABS): both rear wheels are released as much as
        // the one on the lower friction needs, so the rear keeps its side force and a μ-split adds
        // no rear yaw moment.
        if e.rear_select_low && dir[2] < 0.0 && dir[3] < 0.0 {
            let c = correction[2].max(correction[3]);
            correction[2] = c.min(cap[2]);
            correction[3] = c.min(cap[3]);
        }
        self.last = correction;
        core::array::from_fn(|i| (base[i] - dir[i] * fade * correction[i]).clamp(lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    const VX: f64 = 20.0;

    #[test]
    fn the_loops_slips_now_carry_the_lead_and_as_read_do_not() {
        let p = Params::default();
        let v = &p.vehicle;
        let w = VX / v.wheel_radius;
        let m = Measurement { vx: VX, omega: [w; 4], ..Measurement::default() };
        let measured = [w, 0.9 * w, w, 1.1 * w];
        let exact =
            loop_slip_ratios(v, &m, &Confidence { wheel_speeds: Some(measured), ..Confidence::default() });
        assert_eq!(exact.now, exact.read, "no lead: now is as read");
        assert!((exact.read[1] + 0.1).abs() < 1e-12, "{:?}", exact.read);
        let lead = [0.0, 2.0, -1.0, 0.0];
        let c = Confidence { wheel_speeds: Some(measured), wheel_speed_lead: lead, ..Confidence::default() };
        let s = loop_slip_ratios(v, &m, &c);
        assert_eq!(s.read, exact.read);
        for i in 0..4 {
            let expected = (measured[i] + lead[i]) * v.wheel_radius / VX - 1.0;
            assert!((s.now[i] - expected).abs() < 1e-12, "wheel {i}: {} vs {expected}", s.now[i]);
        }
    }

    /// The look-ahead acts on the slip's rate as read: a lead that steps (the loop's own torque
    /// change, carried forward) moves the slip now, not its rate.
    #[test]
    fn a_step_in_the_lead_is_no_rate_of_rise() {
        let e = Params::default().esc;
        let input = |slip, read| SlipInput {
            slip,
            read,
            threshold: 0.1,
            torque: -800.0,
            max_correction: 600.0,
            scale: 10.0,
            ts: 0.01,
        };
        // The slip steps from −0.05 to −0.095, short of the threshold: read so, the look-ahead on
        // its rate catches it; carried by a lead over a steady reading, nothing is predicted.
        let (mut rising, mut led) = (SlipLoop::default(), SlipLoop::default());
        assert_eq!(rising.step(&e, &input(-0.05, -0.05)), 0.0);
        assert_eq!(led.step(&e, &input(-0.05, -0.05)), 0.0);
        assert!(rising.step(&e, &input(-0.095, -0.095)) > 0.0 && rising.active);
        assert_eq!(led.step(&e, &input(-0.095, -0.05)), 0.0);
        assert!(!led.active);
        // Beyond the threshold now, the loop acts whatever the reading.
        assert!(led.step(&e, &input(-0.2, -0.05)) > 0.0 && led.active);
    }
}
