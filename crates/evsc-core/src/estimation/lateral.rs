//! Lateral velocity Vy: an extended Kalman filter that fuses the kinematic integration of the
//! accelerometer with a tire model (the estimator's, [`super::tire`]).
//!
//! State `[Vy, b]`, `b` the lateral accelerometer's offset. Prediction is the kinematics
//! `Vy' = ay_m − b − Vx γ` (exact for a rigid body, but it drifts with any offset); the measurement
//! is the accelerometer again, against the lateral acceleration the four tires give at the
//! estimated state, `ay = Σ(Fy cos δ + Fx sin δ) / m (+ b)`. In the tires' linear range the model pins Vy down; near
//! the friction limit its slope ∂ay/∂Vy vanishes and its noise grows
//! (`estimation.ay_model_noise_limit`), so there the kinematics carry the estimate. It grows too in
//! a quick steer, whose forces the tires take up only over their relaxation length
//! (`estimation.tire_relaxation_length`; the model has no lag).

use super::tire::WheelTire;
use crate::params::{Estimation, Vehicle};
use crate::vehicle::kinematics::{slip_angle, wheel_positions};
use crate::G;

/// Below this speed slip angles say nothing: Vy relaxes to zero [m/s].
pub const VX_MIN: f64 = 3.0;
/// Initial standard deviations of Vy [m/s] and of the offset [m/s²].
const SIGMA0: [f64; 2] = [0.3, 0.3];

/// The filter's state, covariance and last innovation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lateral {
    pub vy: f64,
    pub bias: f64,
    /// Covariance of `[Vy, b]`.
    pub p: [[f64; 2]; 2],
    /// Last innovation and its variance (the normalised innovation ν²/S is χ²(1) when the filter
    /// is consistent).
    pub innovation: f64,
    pub innovation_var: f64,
    /// Steering of the last update [rad] (none yet, or a hold since), for the steering rate.
    last_delta: Option<f64>,
    /// How far the model may be off for the tires' lag, as of the last update [m/s²].
    lag_error: f64,
}

impl Default for Lateral {
    fn default() -> Self {
        Lateral {
            vy: 0.0,
            bias: 0.0,
            p: [[SIGMA0[0] * SIGMA0[0], 0.0], [0.0, SIGMA0[1] * SIGMA0[1]]],
            innovation: 0.0,
            innovation_var: 1.0,
            last_delta: None,
            lag_error: 0.0,
        }
    }
}

/// What the lateral filter needs of one period.
#[derive(Clone, Copy, Debug)]
pub struct LateralData {
    pub vx: f64,
    pub yaw_rate: f64,
    /// Lateral acceleration, roll-corrected [m/s²].
    pub ay: f64,
    pub delta: f64,
    /// Slip ratios [-] and vertical loads [N].
    pub kappa: [f64; 4],
    pub fz: [f64; 4],
    /// The estimator's tire under each wheel's load.
    pub tires: [WheelTire; 4],
    pub mu: f64,
    /// The signals are measured (false: the lateral acceleration, the yaw rate or the steering
    /// was substituted by the plausibility checks: no measurement update, the variance grown).
    pub update: bool,
    /// With `update` false: the held signals still integrated (a short hold, up to
    /// `estimation.fault_time`), else Vy held.
    pub integrate: bool,
}

impl Lateral {
    /// One period of `ts` [s].
    pub fn step(&mut self, e: &Estimation, v: &Vehicle, ts: f64, d: &LateralData) {
        if d.vx < VX_MIN {
            *self =
                Lateral { vy: self.vy * (1.0 - (ts / 0.2).min(1.0)), bias: self.bias, ..Lateral::default() };
            return;
        }
        // Prediction: F = [[1, −ts], [0, 1]].
        let p = self.p;
        let p00 = p[0][0] - ts * (p[1][0] + p[0][1]) + ts * ts * p[1][1] + e.vy_process * e.vy_process * ts;
        let p01 = p[0][1] - ts * p[1][1];
        let p11 = p[1][1] + e.ay_bias_process * e.ay_bias_process * ts;
        if !d.update {
            // The signals are held, not measured: no measurement update. A short hold integrates
            // them as a prediction would; a long one holds Vy (integrating a held ay − Vx γ for
            // long drifts by metres per second). Only the uncertainty grows.
            if d.integrate {
                self.vy += ts * (d.ay - self.bias - d.vx * d.yaw_rate);
            }
            // The steer over the hold is no rate: the next update starts it afresh.
            self.last_delta = None;
            self.p = [[p00, p01], [p01, p11]];
            return;
        }
        self.vy += ts * (d.ay - self.bias - d.vx * d.yaw_rate);
        // Measurement: the model's lateral acceleration plus the offset.
        let ay = |vy: f64| lateral_acceleration(v, &d.tires, d, vy);
        let ay_model = ay(self.vy);
        let dv = 0.01;
        let h0 = (ay(self.vy + dv) - ay_model) / dv;
        let util = (d.ay.abs() / (d.mu * G)).min(1.0);
        let limit = e.ay_model_noise_limit * util * util;
        let lag = self.lag_error(e, v, ts, d, ay_model);
        let r = e.ay_model_noise * e.ay_model_noise + limit * limit + lag * lag;
        let nu = d.ay - (ay_model + self.bias);
        // S = H P Hᵀ + R with H = [h0, 1].
        let ph0 = p00 * h0 + p01;
        let ph1 = p01 * h0 + p11;
        let s = h0 * ph0 + ph1 + r;
        let (k0, k1) = (ph0 / s, ph1 / s);
        self.vy += k0 * nu;
        self.bias += k1 * nu;
        // P − K S Kᵀ.
        self.p = [[p00 - k0 * k0 * s, p01 - k0 * k1 * s], [p01 - k0 * k1 * s, p11 - k1 * k1 * s]];
        self.innovation = nu;
        self.innovation_var = s;
    }
}

impl Lateral {
    /// How far the model's lateral acceleration may be off in a quick steer [m/s²]: the tires'
    /// forces lag their slip angles by σ/V (`estimation.tire_relaxation_length`), the model has no
    /// lag, so it runs ahead by its steering sensitivity times the steer over that time; once the
    /// steer stops, the lag dies away over the same time. At a steering reversal on μ 0.35 the
    /// model alone had dragged Vy to twice the car's in 0.1 s.
    fn lag_error(&mut self, e: &Estimation, v: &Vehicle, ts: f64, d: &LateralData, ay_model: f64) -> f64 {
        let rate = self.last_delta.map_or(0.0, |last| (d.delta - last) / ts);
        self.last_delta = Some(d.delta);
        let length = e.tire_relaxation_length;
        if length <= 0.0 {
            return 0.0;
        }
        let decayed = self.lag_error * libm::exp(-ts * d.vx / length);
        let now = if rate == 0.0 {
            0.0
        } else {
            const D_DELTA: f64 = 1e-3;
            let steered = LateralData { delta: d.delta + D_DELTA, ..*d };
            let sensitivity = (lateral_acceleration(v, &d.tires, &steered, self.vy) - ay_model) / D_DELTA;
            libm::fabs(sensitivity * rate * length / d.vx)
        };
        self.lag_error = now.max(decayed);
        self.lag_error
    }
}

/// Lateral acceleration [m/s²] the four tires (`tires`, at their loads) give at lateral speed `vy`.
pub fn lateral_acceleration(v: &Vehicle, tires: &[WheelTire; 4], d: &LateralData, vy: f64) -> f64 {
    let (s, c) = libm::sincos(d.delta);
    let mut fy = 0.0;
    for (i, &(xi, yi)) in wheel_positions(v).iter().enumerate() {
        let steer = if i < 2 { d.delta } else { 0.0 };
        let (alpha, _, _) = slip_angle(d.vx - yi * d.yaw_rate, vy + xi * d.yaw_rate, steer);
        let (fxw, fyw) = tires[i].forces(d.mu, d.kappa[i], alpha);
        fy += d.fz[i] * if i < 2 { fyw * c + fxw * s } else { fyw };
    }
    fy / v.mass
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::tire::Tire;
    use crate::params::Params;
    use crate::vehicle::loads::wheel_loads;

    const VX: f64 = 20.0;
    const TS: f64 = 0.01;

    /// A straight run's data at steering `delta`.
    fn data(p: &Params, delta: f64) -> LateralData {
        let fz = wheel_loads(&p.vehicle, 0.0, 0.0);
        let tires = Tire::new(&p.estimation).wheels(&p.estimation, &fz);
        LateralData {
            vx: VX,
            yaw_rate: 0.0,
            ay: 0.0,
            delta,
            kappa: [0.0; 4],
            fz,
            tires,
            mu: 0.9,
            update: true,
            integrate: true,
        }
    }

    /// In a quick steer the model's lateral acceleration is trusted less, by its steering
    /// sensitivity times the steer over the tires' lag σ/V; that sensitivity is the front axle's
    /// cornering stiffness over the mass (a linear tire at small angles); none without a lag.
    #[test]
    fn a_quick_steer_widens_the_models_uncertainty_by_the_tires_lag() {
        let p = Params::default();
        let e = &p.estimation;
        // A slow steer (0.3 rad/s, 3 mrad in the period): the tire is linear there, as the
        // expectation below takes it (a reversal's 1.2 rad/s puts 12 mrad on the front tires,
        // where their slope is 2.5 % below the small-angle one).
        let rate = 0.3;
        let run = |p: &Params, quick: bool| {
            let mut f = Lateral::default();
            for k in 0..20 {
                let delta = if quick && k == 19 { rate * TS } else { 0.0 };
                f.step(&p.estimation, &p.vehicle, TS, &data(p, delta));
            }
            f.innovation_var
        };
        let (steady, quick) = (run(&p, false), run(&p, true));
        let fz = wheel_loads(&p.vehicle, 0.0, 0.0);
        // The front tires' cornering stiffness [N/rad] at a small angle.
        let tires = Tire::new(e).wheels(e, &fz);
        let front: f64 = (0..2).map(|i| -tires[i].forces(0.9, 0.0, 1e-5).1 / 1e-5 * fz[i]).sum();
        let lag = front / p.vehicle.mass * rate * e.tire_relaxation_length / VX;
        let widened = quick - steady;
        assert!(
            (widened / (lag * lag) - 1.0).abs() < 0.05,
            "S widened by {widened}, (C_f/m δ' σ/V)² = {}",
            lag * lag
        );
        let mut none = p;
        none.estimation.tire_relaxation_length = 0.0;
        let without = run(&none, true) - run(&none, false);
        assert!(without.abs() < 0.01 * lag * lag, "without a lag the steer widens S by {without}");
    }
}
