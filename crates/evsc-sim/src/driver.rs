//! The driver: a path-following steering model and a speed controller.
//!
//! **Steering** is a preview (pure-pursuit) driver with a human's delay, the kind of model used
//! for closed-loop lane-change simulation since MacAdam (1981):
//!
//! 1. the driver anticipates where the car will be when his action takes effect (after his delay
//!    and lag, at the current speed and yaw rate) and, from that predicted pose, looks at the
//!    reference line a preview distance `max(preview_min, preview_time · Vx)` ahead and computes
//!    the path curvature that would bring the car onto that point (`κ = 2 e / d²`, e the lateral
//!    offset of the point in the car's frame and d its distance);
//! 2. turns it into a road-wheel angle with an internal bicycle model, `δ = L κ + K_us Vx² κ`
//!    (`K_us` the understeer gradient the driver has learnt, rad per m/s²);
//! 3. acts after a reaction delay (0.12 s: a trained test driver who knows the course) through a
//!    first-order neuromuscular lag (0.1 s), with the handwheel's angle and rate limited.
//!
//! Why this model: it needs only the reference line, its few parameters have physical meaning
//! (how far the driver looks, how late and how smoothly the hands act), and with a delay it
//! reproduces the phase lag that makes real drivers struggle in fast lane changes.
//!
//! **Speed**: the driver demand Td, the same on all four wheels as in the paper, follows a speed
//! profile (hold, then a constant acceleration) with a feedforward from the car's mass,
//! drag and rolling resistance plus a PI correction; or coasts (Td = 0).

use crate::params::SimParams;
use evsc_core::G;
use std::collections::VecDeque;

// The models' settings are the scenario file's `[driver]` and `[speed]` sections, defined there.
pub use crate::scenario::{DriverParams, SpeedMode, SpeedProfile};

/// What the steering driver sees of the car.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub vx: f64,
    pub vy: f64,
    pub yaw_rate: f64,
}

impl Pose {
    /// Where the car will be after `tau` seconds at its current speed and yaw rate (a driver's
    /// anticipation of his own delay).
    pub fn predict(&self, tau: f64) -> Pose {
        let heading = self.psi + self.vy.atan2(self.vx.abs().max(0.1)) + 0.5 * self.yaw_rate * tau;
        let speed = self.vx.hypot(self.vy);
        Pose {
            x: self.x + speed * tau * heading.cos(),
            y: self.y + speed * tau * heading.sin(),
            psi: self.psi + self.yaw_rate * tau,
            ..*self
        }
    }
}

/// The steering driver with its delay line and lag state.
#[derive(Clone, Debug)]
pub struct SteeringDriver {
    p: DriverParams,
    wheelbase: f64,
    ratio: f64,
    period: f64,
    delay_line: VecDeque<f64>,
    handwheel: f64,
}

impl SteeringDriver {
    pub fn new(p: DriverParams, sim: &SimParams, period: f64) -> Self {
        let n = (p.delay / period).round() as usize;
        SteeringDriver {
            p,
            wheelbase: sim.car().vehicle.wheelbase(),
            ratio: sim.car().vehicle.steering_ratio,
            period,
            delay_line: VecDeque::from(vec![0.0; n]),
            handwheel: 0.0,
        }
    }

    /// The handwheel angle the driver wants now, before delay and lag [rad]: pure pursuit from
    /// the pose the car will have when the action takes effect.
    pub fn intent(&self, pose: &Pose, reference: impl Fn(f64) -> f64) -> f64 {
        let pose = &pose.predict(self.p.delay + self.p.lag);
        let d = (self.p.preview_time * pose.vx.abs()).max(self.p.preview_min);
        let (s, c) = pose.psi.sin_cos();
        // Aim point on the reference line about d ahead.
        let tx = pose.x + d * c;
        let ty = reference(tx);
        let (dx, dy) = (tx - pose.x, ty - pose.y);
        let lx = dx * c + dy * s;
        let ly = -dx * s + dy * c;
        let curvature = 2.0 * ly / (lx * lx + ly * ly);
        let delta = (self.wheelbase + self.p.understeer_gradient * pose.vx * pose.vx) * curvature;
        delta * self.ratio
    }

    /// One control period: returns the handwheel angle applied [rad].
    pub fn step(&mut self, pose: &Pose, reference: impl Fn(f64) -> f64) -> f64 {
        let want = self.intent(pose, reference);
        self.delay_line.push_back(want);
        let delayed = self.delay_line.pop_front().unwrap_or(want);
        let a = if self.p.lag > 0.0 { 1.0 - (-self.period / self.p.lag).exp() } else { 1.0 };
        let target = self.handwheel + a * (delayed - self.handwheel);
        let max_step = self.p.max_rate_degps.to_radians() * self.period;
        let max = self.p.max_angle_deg.to_radians();
        self.handwheel =
            (self.handwheel + (target - self.handwheel).clamp(-max_step, max_step)).clamp(-max, max);
        self.handwheel
    }

    /// Starts with the handwheel at `angle` and the delay line full of it.
    pub fn settle(&mut self, angle: f64) {
        self.handwheel = angle;
        for v in self.delay_line.iter_mut() {
            *v = angle;
        }
    }
}

/// PI speed controller with feedforward; output Td per wheel [N·m].
#[derive(Clone, Debug)]
pub struct SpeedController {
    profile: SpeedProfile,
    sim: SimParams,
    /// The car driven (the plant's): the driver knows its mass, wheels and drag.
    car: evsc_core::params::Vehicle,
    integral: f64,
    period: f64,
    /// The pedal has been released at `release_x` (latched).
    released: bool,
}

/// Proportional and integral gains of the speed loop [1/s], [1/s²].
const SPEED_KP: f64 = 2.0;
const SPEED_KI: f64 = 0.5;

impl SpeedController {
    pub fn new(profile: SpeedProfile, sim: &SimParams, period: f64) -> Self {
        SpeedController { profile, sim: *sim, car: sim.car().vehicle, integral: 0.0, period, released: false }
    }

    /// Torque per wheel that holds speed `vx` against drag and rolling resistance, plus `ax`.
    pub fn feedforward(&self, vx: f64, ax: f64) -> f64 {
        let v = &self.car;
        let m_eff = v.mass + 4.0 * v.wheel_inertia / (v.wheel_radius * v.wheel_radius);
        let drag = 0.5 * self.sim.plant.air_density * v.drag_coefficient * v.drag_area * vx * vx.abs();
        (m_eff * ax + drag + v.rolling_resistance * v.mass * G) * v.wheel_radius / 4.0
    }

    /// One control period at time `t`, CG position `x` and speed `vx`: Td per wheel [N·m].
    pub fn step(&mut self, t: f64, x: f64, vx: f64) -> f64 {
        let limit = self.sim.plant.motor_torque_max;
        match (self.profile.mode, self.profile.release_x) {
            (SpeedMode::Coast, Some(rx)) => {
                self.released |= x >= rx;
                if self.released {
                    return 0.0;
                }
            }
            (SpeedMode::Coast, None) if t >= self.profile.t_start => return 0.0,
            (SpeedMode::Full, _) if t >= self.profile.t_start => return limit,
            _ => {}
        }
        let (vref, aref) = self.profile.reference(t);
        let v = &self.car;
        let err = vref - vx;
        let k = v.mass * v.wheel_radius / 4.0;
        let ff = self.feedforward(vref, aref);
        let unclamped = ff + k * (SPEED_KP * err + SPEED_KI * self.integral);
        // Integrate only while the demand is within the motor limit (anti-windup).
        if unclamped.abs() < limit {
            self.integral += err * self.period;
        }
        unclamped.clamp(-limit, limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coasting_from_a_gate_and_full_demand() {
        let sim = SimParams::default();
        let coast = SpeedProfile {
            initial_kmh: 72.0,
            mode: SpeedMode::Coast,
            t_start: 0.0,
            ax: 0.0,
            limit_kmh: None,
            release_x: Some(50.0),
        };
        let mut c = SpeedController::new(coast, &sim, 0.01);
        assert!(c.step(0.0, 10.0, 20.0) > 0.0);
        assert_eq!(c.step(1.0, 50.0, 20.0), 0.0);
        // Released once, released for good.
        assert_eq!(c.step(1.1, 49.0, 20.0), 0.0);
        let full = SpeedProfile {
            mode: SpeedMode::Full,
            t_start: 1.0,
            release_x: None,
            limit_kmh: Some(90.0),
            ..coast
        };
        let mut f = SpeedController::new(full, &sim, 0.01);
        assert!(f.step(0.5, 0.0, 20.0) < sim.plant.motor_torque_max);
        assert_eq!(f.step(1.0, 0.0, 20.0), sim.plant.motor_torque_max);
    }

    #[test]
    fn driver_steers_towards_the_line_and_respects_limits() {
        let sim = SimParams::default();
        let mut d = SteeringDriver::new(DriverParams::default(), &sim, 0.01);
        let pose = Pose { x: 0.0, y: 0.0, psi: 0.0, vx: 20.0, vy: 0.0, yaw_rate: 0.0 };
        assert!(d.intent(&pose, |_| 1.0) > 0.0);
        assert!(d.intent(&pose, |_| -1.0) < 0.0);
        // Nothing happens before the reaction delay has passed.
        let n = (DriverParams::default().delay / 0.01).round() as usize;
        for _ in 0..n {
            assert_eq!(d.step(&pose, |_| 1.0), 0.0);
        }
        let mut last = 0.0;
        for _ in 0..300 {
            let a = d.step(&pose, |_| 100.0);
            assert!(a - last <= 1000f64.to_radians() * 0.01 + 1e-12);
            last = a;
        }
        assert!(last <= 540f64.to_radians() + 1e-12);
    }
}
