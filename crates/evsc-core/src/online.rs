//! Online adaptation of the car's linear handling: the understeer gradient and the axle cornering
//! stiffnesses, estimated while driving, for a controller that starts uncalibrated or on a car
//! that changes (load, tires).
//!
//! Recursive least squares on the bicycle's equations, which hold without the lateral velocity
//! (the axles' slip angles differ by δ − Lγ/Vx whatever Vy is) and with the controller's own yaw
//! moment Mz accounted for:
//!
//! ```text
//! δ − L γ / Vx = Kus · Ay + S · (Iz γ' − Mz) / L + c   (+ relaxation, below)
//! Kus = m (lr/Cf − lf/Cr) / L        understeer gradient [rad/(m/s²)]
//! S   = 1/Cf + 1/Cr                  axle compliance sum [rad/N]
//! c                                  steering and accelerometer offsets [rad]
//! ```
//!
//! The tires' forces lag their slip angles by σ/Vx (relaxation length σ), so the slip angles are
//! (Fy + σ/Vx Fy')/C: two more regressors, Ay'/Vx and (Iz γ'' − Mz')/(L Vx), with the products
//! Kus σ and S σ as their parameters (left out, the lag biases Kus low by a third to a half on a
//! sweep to 1 Hz).
//!
//! Every signal passes the same second-order low-pass filter (`online.filter`), so the relation
//! holds for the filtered signals; the filter of γ gives γ' as well. The estimator updates only in
//! the linear range — speed from `online.speed_min`, filtered |Ay| from `online.ay_min` up to
//! `online.ay_share` μ g, |Ax| ≤ `online.ax_max` — with exponential forgetting of time constant
//! `online.memory`, and while the controller's own yaw moment is at most `online.mz_max` (the
//! regression accounts for it, but the motors' lag and the tires' response to it are not in the
//! bicycle); elsewhere (near the limit, braking, straight driving, intervening) it is frozen, forgetting
//! nothing. The stiffnesses stay within `online.stiffness_bound` of the prior's either way, the
//! understeer gradient within `upper.reference_understeer`'s range. The estimate replaces the prior
//! (the declared car) in proportion to the excited time gathered, in full after `online.settle`.
//! No heap: a few numbers and a 3 × 3 covariance (`docs/calibration.md`, "Online").

use crate::control::Measurement;
use crate::params::Params;
use crate::reference::Bicycle;
use nalgebra::{SMatrix, SVector};

/// Number of regression parameters.
const NP: usize = 5;
type Vector = SVector<f64, NP>;
type Matrix = SMatrix<f64, NP, NP>;

/// Scales of the parameters in the regression (mrad per unit, N per unit), for its conditioning.
const Y_SCALE: f64 = 1e3;
const S_SCALE: f64 = 1e-5;
const MZ_SCALE: f64 = 1e-2;
/// Prior standard deviations of the scaled parameters: Kus ± 1 mrad/(m/s²), S ± 1e-5 rad/N,
/// c ± 2 mrad, and the two relaxation products as wide.
const PRIOR_SD: [f64; NP] = [1.0, 1.0, 2.0, 1.0, 1.0];
/// Prior tire relaxation length [m] (passenger-car tires: 0.3–0.9 m); the data move it.
const PRIOR_RELAXATION: f64 = 0.5;
/// Residuals beyond this many of their running standard deviations are not learnt [-].
const GATE: f64 = 4.0;
/// Floor of the running mean-square residual in the gate [mrad²] (sensor noise at least).
const RESIDUAL_FLOOR: f64 = 0.01;
/// The understeer gradient stays within `upper.reference_understeer`'s range [rad/(m/s²)].
const KUS_RANGE: (f64, f64) = (0.0, 0.02);

/// What the adaptation says of the car now.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Handling {
    /// Understeer gradient Kus [rad/(m/s²)] for the reference: the prior blended with the estimate.
    pub understeer: f64,
    /// Axle cornering stiffnesses Cf, Cr [N/rad], blended likewise.
    pub cf: f64,
    pub cr: f64,
    /// Share of the estimate in the blend, 0 (prior only) to 1 [-].
    pub weight: f64,
    /// One standard deviation of the understeer estimate [rad/(m/s²)] (∞ before any update).
    pub understeer_sd: f64,
    /// The declared tire's bicycle at this speed, before any understeer: what the stiffnesses
    /// above are set against.
    pub own: Bicycle,
}

/// A critically damped second-order low-pass filter x'' = ωc² (u − x) − 2 ωc x', with its
/// output's derivative x'.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct LowPass {
    x: f64,
    v: f64,
}

impl LowPass {
    /// The output's second derivative for input `u`.
    fn accel(&self, u: f64, wc: f64) -> f64 {
        wc * wc * (u - self.x) - 2.0 * wc * self.v
    }

    fn step(&mut self, u: f64, wc: f64, dt: f64) {
        // Semi-implicit Euler: the same linear map for every signal keeps the regression exact.
        self.v += dt * self.accel(u, wc);
        self.x += dt * self.v;
    }
}

/// The online estimator; its state is the prior until the car has been seen in the linear range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OnlineCar {
    /// Prior (declared) cornering stiffnesses [N/rad] at the reference's speed.
    prior_cf: f64,
    prior_cr: f64,
    theta: Vector,
    cov: Matrix,
    filters: [LowPass; 4],
    /// Seconds of filter history (the regression waits for the filters to settle).
    warm: f64,
    /// Excited time gathered [s].
    excited: f64,
    /// Running mean square of the residual [mrad²].
    residual: f64,
}

/// Speed at which the prior's stiffnesses are taken [m/s].
const PRIOR_SPEED: f64 = 20.0;

impl OnlineCar {
    pub fn new(p: &Params) -> Self {
        let prior = Handling::declared(p, PRIOR_SPEED);
        let mut c = OnlineCar {
            prior_cf: prior.cf,
            prior_cr: prior.cr,
            theta: Vector::zeros(),
            cov: Matrix::zeros(),
            filters: [LowPass::default(); 4],
            warm: 0.0,
            excited: 0.0,
            residual: 1.0,
        };
        c.reset(p);
        c
    }

    /// Back to the prior (of the parameters `p` it was made with).
    pub fn reset(&mut self, p: &Params) {
        let kus = p.upper.understeer_at(PRIOR_SPEED);
        let s = 1.0 / self.prior_cf + 1.0 / self.prior_cr;
        let (k, s) = (kus * Y_SCALE, s / S_SCALE);
        self.theta = Vector::from([k, s, 0.0, k * PRIOR_RELAXATION, s * PRIOR_RELAXATION]);
        self.cov = Matrix::from_diagonal(&Vector::from(PRIOR_SD.map(|s| s * s)));
        self.filters = [LowPass::default(); 4];
        self.warm = 0.0;
        self.excited = 0.0;
        self.residual = 1.0;
    }

    /// The same estimate with the filters afresh, for a new drive.
    pub fn resumed(&self) -> Self {
        OnlineCar { filters: [LowPass::default(); 4], warm: 0.0, ..*self }
    }

    /// Excited time gathered so far [s].
    pub fn excited_time(&self) -> f64 {
        self.excited
    }

    /// One control period: the measurement (Vx may be estimated; Ay, γ and δf are the sensors')
    /// and the additional torques applied over the last period [N·m], fl, fr, rl, rr.
    pub fn update(&mut self, p: &Params, m: &Measurement, torque_add: &[f64; 4]) {
        let (v, o, dt) = (&p.vehicle, &p.online, p.upper.ts);
        let l = v.lf + v.lr;
        let vx = m.vx.max(1.0);
        let y = (m.delta_f - l * m.yaw_rate / vx) * Y_SCALE;
        // Right-hand force forward turns the car left (ISO 8855): Mz = (b/2)(Fx,right − Fx,left).
        let mz = v.track / 2.0 / v.wheel_radius
            * ((torque_add[1] - torque_add[0]) + (torque_add[3] - torque_add[2]));
        let wc = 2.0 * core::f64::consts::PI * o.filter;
        let inputs = [y, m.ay, m.yaw_rate, mz];
        for (f, u) in self.filters.iter_mut().zip(inputs) {
            f.step(u, wc, dt);
        }
        self.warm += dt;
        let [fy, fay, fgamma, fmz] = self.filters;
        let (ay, ax) = (fay.x, m.ax);
        // The friction that bounds the linear range: the road's when the controller is told it;
        // an estimate is no lower bound in the linear range (it tells little of μ there), so on
        // estimates the estimator's prior at least, and the residual gate below catches the limit.
        let mu = if p.estimation.enabled { m.mu.max(p.estimation.mu_initial) } else { m.mu };
        let ay_limit = o.ay_share * mu.max(0.05) * crate::G;
        let linear = m.vx >= o.speed_min
            && libm::fabs(ay) >= o.ay_min
            && libm::fabs(m.ay) <= ay_limit
            && libm::fabs(ay) <= ay_limit
            && libm::fabs(ax) <= o.ax_max
            && libm::fabs(fmz.x) <= o.mz_max
            && self.warm >= 5.0 / o.filter;
        if !linear {
            return;
        }
        // Relaxation: each axle's force lags its slip angle by σ/Vx, α = (Fy + σ/Vx Fy')/C.
        let a = (v.yaw_inertia * fgamma.v - fmz.x) / l * MZ_SCALE;
        let da = (v.yaw_inertia * fgamma.accel(m.yaw_rate, wc) - fmz.v) / l * MZ_SCALE;
        let phi = Vector::from([ay, a, 1.0, fay.v / vx, da / vx]);
        let lambda = libm::exp(-dt / o.memory);
        let e = fy.x - phi.dot(&self.theta);
        // A residual far beyond what the model has shown is the limit, a transient the bicycle
        // does not hold, or a bad sample: not learnt (once the model has settled).
        if self.excited >= o.settle && e * e > GATE * GATE * self.residual.max(RESIDUAL_FLOOR) {
            return;
        }
        let pphi = self.cov * phi;
        let denom = lambda + phi.dot(&pphi);
        let gain = pphi / denom;
        self.theta += gain * e;
        self.cov = (self.cov - gain * pphi.transpose()) / lambda;
        // No windup: the covariance never grows beyond the prior's.
        for (i, sd) in PRIOR_SD.iter().enumerate() {
            let cap = sd * sd;
            if self.cov[(i, i)] > cap {
                let k = libm::sqrt(cap / self.cov[(i, i)]);
                for j in 0..NP {
                    self.cov[(i, j)] *= k;
                    self.cov[(j, i)] *= k;
                }
            }
        }
        self.residual = lambda * self.residual + (1.0 - lambda) * e * e;
        self.excited += dt;
    }

    /// The car as the controller should see it at speed `vx` [m/s].
    pub fn handling(&self, p: &Params, vx: f64) -> Handling {
        let v = &p.vehicle;
        let l = v.lf + v.lr;
        let declared = Handling::declared(p, vx);
        let (own, prior) = (declared.own, Bicycle { cf: declared.cf, ..declared.own });
        let w = (self.excited / p.online.settle).clamp(0.0, 1.0);
        let kus_hat = (self.theta[0] / Y_SCALE).clamp(KUS_RANGE.0, KUS_RANGE.1);
        let s_hat = self.theta[1] * S_SCALE;
        // 1/Cf = (D + lf S)/L, 1/Cr = (lr S − D)/L with D = Kus L / m.
        let d = kus_hat * l / v.mass;
        let b = p.online.stiffness_bound;
        let bounded = |inv: f64, prior: f64| {
            if inv > 0.0 {
                (1.0 / inv).clamp(prior / b, prior * b)
            } else {
                prior * b
            }
        };
        let cr_hat = bounded((v.lr * s_hat - d) / l, self.prior_cr);
        // The estimate is a speed-independent ratio to the prior's stiffness at PRIOR_SPEED; Cf
        // follows from Cr and the understeer gradient (the identity that defines Kus).
        let cr = prior.cr * (1.0 - w + w * cr_hat / self.prior_cr);
        let understeer = (1.0 - w) * declared.understeer + w * kus_hat;
        let mut bike = prior;
        bike.cr = cr;
        let cf = bike.with_understeer(understeer).cf.clamp(prior.cf / b, prior.cf * b);
        let understeer_sd = if self.excited > 0.0 {
            libm::sqrt(self.cov[(0, 0)] * self.residual) / Y_SCALE
        } else {
            f64::INFINITY
        };
        Handling { understeer, cf, cr, weight: w, understeer_sd, own }
    }
}

impl Handling {
    /// The declared car at speed `vx` [m/s], no adaptation.
    pub fn declared(p: &Params, vx: f64) -> Handling {
        let own = Bicycle::from_params(&p.vehicle, &p.tire, vx);
        let understeer = p.upper.understeer_at(vx);
        let b = own.with_understeer(understeer);
        Handling { understeer, cf: b.cf, cr: b.cr, weight: 0.0, understeer_sd: f64::INFINITY, own }
    }

    /// The reference's bicycle for this handling at the reference's lateral acceleration `ay`
    /// [m/s²]: the declared mass, inertia and geometry with these stiffnesses, Cf set by the
    /// secant understeer gradient there (`upper.reference_understeer_cubic`).
    pub fn bicycle(&self, p: &Params, ay: f64) -> Bicycle {
        let mut b = self.own;
        b.cr = self.cr;
        b.with_understeer(p.upper.understeer_at_level(self.understeer, ay))
    }

    /// The controller's tire with each axle's lateral scale moved so that its bicycle has the
    /// axle stiffnesses `cf`, `cr` [N/rad].
    pub fn tire_for(&self, p: &Params, cf: f64, cr: f64) -> crate::params::Tire {
        let mut t = p.tire;
        t.lateral_scale_front *= cf / self.own.cf;
        t.lateral_scale_rear *= cr / self.own.cr;
        t
    }

    /// The tire whose bicycle has these stiffnesses (the stability space's, `online.stability_space`).
    pub fn tire(&self, p: &Params) -> crate::params::Tire {
        self.tire_for(p, self.cf, self.cr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bicycle's own signals, in closed form, from a car with `cf`, `cr`: two sines in yaw
    /// rate at a slowly varying speed.
    fn drive(c: &mut OnlineCar, p: &Params, cf: f64, cr: f64, seconds: f64) {
        let v = &p.vehicle;
        let l = v.lf + v.lr;
        let kus = v.mass * (v.lr / cf - v.lf / cr) / l;
        let s = 1.0 / cf + 1.0 / cr;
        let dt = p.upper.ts;
        let n = (seconds / dt) as usize;
        // Yaw rate chosen, Ay = Vx γ in the quasi-steady limit plus the inertia term.
        for k in 0..n {
            let t = k as f64 * dt;
            let vx = 15.0 + 10.0 * libm::sin(0.05 * t);
            let gamma = 0.25 * libm::sin(2.0 * core::f64::consts::PI * 0.15 * t)
                + 0.05 * libm::sin(2.0 * core::f64::consts::PI * 0.6 * t);
            let dgamma = 0.25
                * 2.0
                * core::f64::consts::PI
                * 0.15
                * libm::cos(2.0 * core::f64::consts::PI * 0.15 * t)
                + 0.05 * 2.0 * core::f64::consts::PI * 0.6 * libm::cos(2.0 * core::f64::consts::PI * 0.6 * t);
            let ay = vx * gamma;
            let delta = l * gamma / vx + kus * ay + s * v.yaw_inertia * dgamma / l;
            let m = Measurement { vx, ay, yaw_rate: gamma, delta_f: delta, mu: 1.0, ..Default::default() };
            c.update(p, &m, &[0.0; 4]);
        }
    }

    #[test]
    fn recovers_a_bicycle_it_was_not_told() {
        let p = Params::default();
        let prior = Handling::declared(&p, PRIOR_SPEED);
        let (cf, cr) = (0.7 * prior.cf, 1.3 * prior.cr);
        let mut c = OnlineCar::new(&p);
        assert_eq!(c.handling(&p, PRIOR_SPEED).weight, 0.0);
        drive(&mut c, &p, cf, cr, 120.0);
        let h = c.handling(&p, PRIOR_SPEED);
        let v = &p.vehicle;
        let l = v.lf + v.lr;
        let kus = v.mass * (v.lr / cf - v.lf / cr) / l;
        assert_eq!(h.weight, 1.0);
        assert!((h.understeer / kus - 1.0).abs() < 0.02, "{} against {kus}", h.understeer);
        // The axles within the issue's ±15 %: the relaxation's Ay'/Vx regressor is nearly
        // collinear with the inertia's γ' at a slowly varying speed, so S (and with it Cf, Cr)
        // is only weakly told apart from the prior's relaxation product.
        assert!((h.cf / cf - 1.0).abs() < 0.15, "{} against {cf}", h.cf);
        assert!((h.cr / cr - 1.0).abs() < 0.15, "{} against {cr}", h.cr);
        assert!(h.understeer_sd < 0.1 * kus);
    }

    #[test]
    fn straight_driving_and_the_limit_leave_the_prior() {
        let p = Params::default();
        let mut c = OnlineCar::new(&p);
        let prior = c.handling(&p, 25.0);
        for k in 0..3000 {
            // Straight, then at 0.8 g: neither is the linear range.
            let ay = if k < 1500 { 0.0 } else { 0.8 * crate::G };
            let m = Measurement {
                vx: 25.0,
                ay,
                yaw_rate: ay / 25.0,
                delta_f: 0.05,
                mu: 1.0,
                ..Default::default()
            };
            c.update(&p, &m, &[0.0; 4]);
        }
        assert_eq!(c.excited_time(), 0.0);
        assert_eq!(c.handling(&p, 25.0), prior);
    }

    #[test]
    fn the_controllers_yaw_moment_is_not_mistaken_for_the_car() {
        // The same car with and without a yaw moment that the controller applied: the regression
        // takes it out.
        let p = Params::default();
        let v = p.vehicle;
        let prior = Handling::declared(&p, PRIOR_SPEED);
        let (cf, cr) = (prior.cf, 1.2 * prior.cr);
        let l = v.lf + v.lr;
        let kus = v.mass * (v.lr / cf - v.lf / cr) / l;
        let s = 1.0 / cf + 1.0 / cr;
        let mut c = OnlineCar::new(&p);
        let dt = p.upper.ts;
        for k in 0..12000 {
            let t = k as f64 * dt;
            let w = 2.0 * core::f64::consts::PI * 0.2;
            let vx = 20.0;
            let gamma = 0.2 * libm::sin(w * t);
            let dgamma = 0.2 * w * libm::cos(w * t);
            let torque = 60.0 * libm::sin(0.37 * t);
            // Two wheels a side, each ±T/Re at half the track from the centre.
            let mz = 2.0 * v.track / v.wheel_radius * torque;
            let ay = vx * gamma;
            // Iz γ' = lf Fyf − lr Fyr + Mz: the tires carry Iz γ' − Mz.
            let delta = l * gamma / vx + kus * ay + s * (v.yaw_inertia * dgamma - mz) / l;
            let m = Measurement { vx, ay, yaw_rate: gamma, delta_f: delta, mu: 1.0, ..Default::default() };
            c.update(&p, &m, &[-torque, torque, -torque, torque]);
        }
        let h = c.handling(&p, PRIOR_SPEED);
        assert!((h.understeer / kus - 1.0).abs() < 0.02, "{} against {kus}", h.understeer);
        assert!((h.cr / cr - 1.0).abs() < 0.05, "{} against {cr}", h.cr);
    }

    #[test]
    fn estimates_stay_bounded_on_nonsense() {
        let p = Params::default();
        let mut c = OnlineCar::new(&p);
        for k in 0..5000 {
            let s = if k % 7 < 3 { 1.0 } else { -1.0 };
            let m = Measurement {
                vx: 20.0,
                ay: 2.0 * s,
                yaw_rate: -0.3 * s,
                delta_f: 0.2 * s,
                mu: 1.0,
                ..Default::default()
            };
            c.update(&p, &m, &[0.0; 4]);
        }
        let h = c.handling(&p, 20.0);
        let prior = Handling::declared(&p, 20.0);
        let b = p.online.stiffness_bound;
        assert!(h.understeer >= KUS_RANGE.0 && h.understeer <= KUS_RANGE.1);
        assert!(h.cr >= prior.cr / b * 0.999 && h.cr <= prior.cr * b * 1.001);
        assert!(h.cf.is_finite() && h.cf > 0.0);
    }
}
