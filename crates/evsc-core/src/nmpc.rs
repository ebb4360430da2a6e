//! The paper's two-layer controller on the [`Controller`] trait: yaw-rate reference, stability
//! index and adaptive strategy, upper NMPC (desired slip ratios), lower LMPC (additional torques).
//!
//! * controller **A** (`adaptive`): Γγ, Γy and the slip limits from ξ and Ax by (19)–(21);
//! * controller **B** (`fixed`): `upper.gamma_r_fixed`, `upper.gamma_y_fixed` and `adaptive.kappa_up`.
//!
//! Generic over the upper solver and the QP solver; no heap in `step` beyond what the solvers do
//! (the PMP solvers allocate nothing). The step reads like the block diagram: reference and
//! requirements (ξ, weights, limits), upper layer (desired slips), lower layer (torques), then the
//! anti-lock / anti-spin loops (`lower.slip_control`) and the low-speed fade: full torque from
//! `lower.vx_full`, fading linearly to zero at `lower.vx_active`; below it the layers are
//! inactive (status inactive) and only the slip loops act, fading out as `esc`'s do. A non-finite
//! measurement gives zero torque (status invalid input).

use crate::adaptive::requirements;
use crate::control::{Controller, Diagnostics, Measurement, Output, Status};
use crate::esc::ramp;
use crate::estimation::spin_balance_force;
use crate::lower::{condense, DenseQp, LowerSettings, QpSolver, WheelProblem, MAX_LOWER_HORIZON, MAX_VARS};
use crate::online::{Handling, OnlineCar};
use crate::params::Params;
use crate::reference::YawReference;
use crate::slip_control::{slip_fade, slip_threshold, SlipControl};
use crate::stability::stability_index;
use crate::upper::{Ocp, UpperSolver};
use crate::vehicle::kinematics::wheel_speed_coeffs;
use crate::vehicle::loads::wheel_loads;
use crate::vehicle::three_dof::{Context, Model};
use nalgebra::{Vector3, Vector4};

/// The slip ratios the driver's torque alone would hold on each wheel: Fx = Td / Re against the
/// tire's small-slip stiffness at the current loads (`σ0/σ2 Fz` per unit slip).
pub fn driver_slip(p: &Params, m: &Measurement) -> [f64; 4] {
    let fz = wheel_loads(&p.vehicle, m.ax, 0.0);
    let k = p.tire.sigma0 / p.tire.sigma2;
    core::array::from_fn(|i| {
        let s = m.torque_driver / p.vehicle.wheel_radius / (k * fz[i].max(1.0));
        s.clamp(-0.5, 0.5)
    })
}

/// The driver's slip ratios as the car shows them: the measured slip, moved by what the change
/// from last period's wheel torque (driver demand plus addition) to the driver's demand alone would
/// do through the tire's slip stiffness `stiffness` [N per unit slip] — the same stiffness the
/// lower layer's wheel model uses, so that asking for this slip asks the lower layer for no
/// additional torque. Where the stiffness is too small to tell, the model estimate [`driver_slip`].
pub fn measured_driver_slip(
    p: &Params,
    m: &Measurement,
    measured: &[f64; 4],
    stiffness: &[f64; 4],
    last: &[f64; 4],
    last_driver: f64,
) -> [f64; 4] {
    let model = driver_slip(p, m);
    core::array::from_fn(|i| {
        let cs = stiffness[i];
        if cs > 1.0 && measured[i].is_finite() {
            let change = m.torque_driver - (last_driver + last[i]);
            (measured[i] + change / (p.vehicle.wheel_radius * cs)).clamp(-0.3, 0.3)
        } else {
            model[i]
        }
    })
}

/// Which weights and limits the controller uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Fixed,
    Adaptive,
}

/// The two-layer NMPC controller.
pub struct Nmpc<U: UpperSolver, Q: QpSolver> {
    p: Params,
    mode: Mode,
    name: &'static str,
    upper: U,
    qp: Q,
    reference: YawReference,
    u_prev: [f64; 4],
    bufs: [DenseQp; 4],
    xs: [[f64; MAX_VARS]; 4],
    clock: fn() -> f64,
    /// Additional torques of the previous step [N·m].
    last_torque: [f64; 4],
    /// Wheel speeds and driver torque of the previous step, for the tire-force observer.
    last_omega: Option<([f64; 4], f64)>,
    /// Anti-lock / anti-spin loops on the lower layer's torques.
    slip: SlipControl,
    /// The car's understeer and axle stiffnesses learnt while driving (`online.enabled`).
    online: OnlineCar,
    /// Lateral acceleration of the last reference, Vx γref [m/s²].
    ay_ref: f64,
    /// Control steps that fell back (upper not converged or a QP failed).
    pub fallbacks: u64,
}

/// Slip thresholds [-] of the anti-lock / anti-spin loops behind the NMPC, front and rear: the
/// `esc` targets, but never inside the upper layer's own limit plus a margin (the loops must not
/// fight the lower layer's tracking of slips the upper layer asked for), at most
/// [`SLIP_THRESHOLD_MAX`].
pub fn nmpc_slip_thresholds(p: &Params, limits: [f64; 2], vx: f64) -> [f64; 2] {
    let e = &p.esc;
    let targets = [e.slip_target_front, e.slip_target_rear];
    core::array::from_fn(|i| {
        let k = targets[i].max(limits[i] + SLIP_THRESHOLD_MARGIN).min(SLIP_THRESHOLD_MAX);
        slip_threshold(e, k, vx)
    })
}

/// Margin of the slip loops' threshold over the upper layer's slip limit [-].
pub const SLIP_THRESHOLD_MARGIN: f64 = 0.03;
/// The slip loops' threshold never exceeds this [-] (beyond the peak of a tire's force curve).
pub const SLIP_THRESHOLD_MAX: f64 = 0.17;

/// Share of the NMPC's torque applied at speed `vx` [m/s]: 0 below `vx_active`, 1 from `vx_full`,
/// linear between (a step at `vx_active` when the two are equal, as in the paper).
pub fn low_speed_fade(p: &Params, vx: f64) -> f64 {
    ramp(vx, p.lower.vx_active, p.lower.vx_full)
}

impl<U: UpperSolver, Q: QpSolver> Nmpc<U, Q> {
    /// `clock` returns seconds (for the solvers' time caps and the step times).
    pub fn new(p: &Params, mode: Mode, name: &'static str, upper: U, qp: Q, clock: fn() -> f64) -> Self {
        Nmpc {
            p: *p,
            mode,
            name,
            upper,
            qp,
            reference: YawReference::new(p.upper.ts),
            u_prev: [0.0; 4],
            bufs: [DenseQp::default(), DenseQp::default(), DenseQp::default(), DenseQp::default()],
            xs: [[0.0; MAX_VARS]; 4],
            clock,
            last_torque: [0.0; 4],
            last_omega: None,
            slip: SlipControl::default(),
            online: OnlineCar::new(p),
            ay_ref: 0.0,
            fallbacks: 0,
        }
    }
}

impl<U: UpperSolver, Q: QpSolver> Nmpc<U, Q> {
    /// What the online adaptation has learnt of the car (an ECU keeps it in non-volatile memory
    /// from one drive to the next).
    pub fn learnt(&self) -> OnlineCar {
        self.online
    }

    /// Start from what an earlier drive learnt (after [`Controller::reset`], which returns to the
    /// declared car): the estimate and its covariance, the filters afresh.
    pub fn resume(&mut self, learnt: &OnlineCar) {
        self.online = learnt.resumed();
    }

    /// The car the reference and the stability space see this period: learnt online from this
    /// measurement and last period's torques (`online.enabled`), else the declared one.
    fn handling(&mut self, m: &Measurement) -> Handling {
        let p = &self.p;
        if p.online.enabled {
            self.online.update(p, m, &self.last_torque);
            self.online.handling(p, m.vx)
        } else {
            Handling::declared(p, m.vx)
        }
    }

    /// Below `lower.vx_active`: the anti-lock / anti-spin loops on the driver's torque alone, faded
    /// out as in `esc` (`esc.vx_slip` → `esc.vx_min`), so that a wheel released at speed is not
    /// braked back into lock in one period when the layers hand back. Zero without
    /// `lower.slip_control`.
    fn slip_loops_alone(&mut self, m: &Measurement) -> [f64; 4] {
        let (p, e) = (&self.p, &self.p.esc);
        if !p.lower.slip_control || m.vx < e.vx_min {
            self.slip.reset();
            return [0.0; 4];
        }
        let slip = crate::slip_control::slip_ratios(&p.vehicle, m);
        let th = nmpc_slip_thresholds(p, [p.adaptive.kappa_up; 2], m.vx);
        let fade = slip_fade(e, m.vx);
        self.slip.apply(&p.vehicle, e, m, &slip, th, [0.0; 4], fade, p.upper.ts)
    }
}

impl<U: UpperSolver, Q: QpSolver> Controller for Nmpc<U, Q> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn reset(&mut self) {
        self.reference.reset();
        self.upper.reset();
        self.u_prev = [0.0; 4];
        self.last_torque = [0.0; 4];
        self.last_omega = None;
        self.slip.reset();
        self.online.reset(&self.p);
        self.ay_ref = 0.0;
    }

    fn step(&mut self, m: &Measurement) -> Output {
        let p = self.p;
        let (v, t) = (&p.vehicle, &p.tire);
        if m.first_non_finite().is_some() || m.mu <= 0.0 {
            // Zero torque: the slip loops start afresh when the input is usable again.
            self.slip.reset();
            return Output {
                torque_add: [0.0; 4],
                diag: Diagnostics { status: Status::InvalidInput, ..Diagnostics::default() },
            };
        }
        let handling = self.handling(m);
        let bike = handling.bicycle(&p, self.ay_ref);
        let gamma_ref = self.reference.step(&bike, m.vx, m.mu, m.delta_f);
        // The reference's own lateral acceleration sets next period's secant understeer.
        self.ay_ref = (m.vx * gamma_ref).clamp(-m.mu * crate::G, m.mu * crate::G);
        let fade = low_speed_fade(&p, m.vx);
        if fade <= 0.0 {
            // The layers hand back; the slip loops alone go on down to `esc`'s speed.
            self.upper.reset();
            self.u_prev = [0.0; 4];
            self.last_omega = None;
            let torque = self.slip_loops_alone(m);
            self.last_torque = torque;
            let diag = Diagnostics {
                status: Status::Inactive,
                yaw_rate_ref: Some(gamma_ref),
                understeer: Some(handling.understeer),
                ..Diagnostics::default()
            };
            return Output { torque_add: torque, diag };
        }
        let space_tire = if p.online.enabled && p.online.stability_space { handling.tire(&p) } else { *t };
        let xi = stability_index(v, &space_tire, &p.stability, m.vx, m.ax, m.delta_f, m.mu, m.vy, m.yaw_rate)
            .map_or(-2.0, |i| i.xi);
        let (gr, gy, limits) = match self.mode {
            Mode::Adaptive => {
                let beta = libm::atan2(m.vy, m.vx);
                let r = requirements(&p.adaptive, xi, m.ax, m.mu, beta);
                (r.gamma_r, r.gamma_y, [r.kappa_front, r.kappa_rear])
            }
            Mode::Fixed => (p.upper.gamma_r_fixed, p.upper.gamma_y_fixed, [p.adaptive.kappa_up; 2]),
        };
        // Wheel-centre speeds and measured slip ratios.
        let coeffs = wheel_speed_coeffs(v, m.delta_f);
        let vxw: [f64; 4] = core::array::from_fn(|i| m.vx + coeffs[i] * m.yaw_rate);
        let measured: [f64; 4] =
            core::array::from_fn(|i| crate::vehicle::wheel::slip_ratio(v.wheel_radius * m.omega[i], vxw[i]));
        let t0 = (self.clock)();
        let ctx = Context { delta: m.delta_f, mu: m.mu, fz: wheel_loads(v, m.ax, 0.0) };
        // Slope of each tire's force in slip, from the controller's tire model at the measured state.
        let pos = crate::vehicle::kinematics::wheel_positions(v);
        let stiffness: [f64; 4] = core::array::from_fn(|i| {
            let (xi, yi) = pos[i];
            let steer = if i < 2 { m.delta_f } else { 0.0 };
            let (alpha, _, _) =
                crate::vehicle::kinematics::slip_angle(m.vx - yi * m.yaw_rate, m.vy + xi * m.yaw_rate, steer);
            let k = measured[i];
            let (_, d) = crate::tire::lugre_partials(
                t,
                m.mu,
                ctx.fz[i],
                k * vxw[i],
                -vxw[i] * alpha * t.lateral_scale(i),
                vxw[i] * (1.0 + k),
            );
            vxw[i] * (d.fx[0] + d.fx[2])
        });
        let nominal = match self.last_omega {
            Some((_, td0)) => measured_driver_slip(&p, m, &measured, &stiffness, &self.last_torque, td0),
            None => driver_slip(&p, m),
        };
        let mut ocp = Ocp::from_measurement(m, &p.upper, gamma_ref, gr, gy, limits, self.u_prev, nominal);
        if p.upper.vy_reference {
            ocp.vy_ref = bike.steady_lateral_speed(gamma_ref, m.vx);
        }
        // The prediction model steers like the car the reference carries (its axle stiffnesses
        // moved to the reference bicycle's), so that it does not predict yaw the car does not have.
        let model_tire = if p.upper.model_understeer { handling.tire_for(&p, bike.cf, bike.cr) } else { *t };
        let st = self.upper.solve(&ocp, v, &model_tire, &self.clock);
        let t1 = (self.clock)();
        let n = ocp.horizon();
        let inputs = self.upper.inputs();
        let mut slip_ref = [[0.0; MAX_LOWER_HORIZON]; 4];
        for k in 0..MAX_LOWER_HORIZON {
            let u = inputs.get(k.min(n.saturating_sub(1))).copied().unwrap_or_else(Vector4::zeros);
            for (w, s) in slip_ref.iter_mut().enumerate() {
                s[k] = u[w];
            }
        }
        let x = Vector3::new(m.vx, m.vy, m.yaw_rate);
        let kappa = Vector4::from(measured);
        // Tire forces held over the lower horizon: from each wheel's spin balance over the last
        // period (the torque applied then, less the spin acceleration seen), or the controller's tire
        // model at the measured slip on the first step.
        let ts = p.upper.ts;
        let fx: [f64; 4] = match self.last_omega {
            Some((w0, td0)) => core::array::from_fn(|i| {
                spin_balance_force(v, td0 + self.last_torque[i], m.omega[i], w0[i], ts)
            }),
            None => Model::new(v, t, &ctx).linearize(&x, &kappa).forces.map(|f| f.fx),
        };
        self.last_omega = Some((m.omega, m.torque_driver));
        let settings = LowerSettings::from_params(&p);
        let mut torque = [0.0; 4];
        let mut status = if st.converged { Status::Ok } else { Status::Fallback };
        let wheels = core::array::from_fn(|i| {
            let w = WheelProblem {
                omega: m.omega[i],
                vx_wheel: vxw[i],
                torque_driver: m.torque_driver,
                fx: fx[i],
                stiffness: stiffness[i],
                slip_ref: slip_ref[i],
                slip_limit: limits[i / 2],
            };
            condense(&settings, &w)
        });
        let results = self.qp.solve_wheel_qps(&wheels, &mut self.bufs, &mut self.xs);
        for (i, r) in results.iter().enumerate() {
            match r {
                Ok(_) => {
                    torque[i] = (self.xs[i][0] * v.torque_add_max).clamp(-v.torque_add_max, v.torque_add_max)
                }
                Err(_) => status = Status::Fallback,
            }
        }
        // The NMPC's own torque fades out at low speed; the anti-lock / anti-spin loops on top of it
        // keep working down to `esc`'s slip-control speed, as they do in `esc`.
        let mut torque = torque.map(|x| fade * x);
        if p.lower.slip_control {
            let th = nmpc_slip_thresholds(&p, limits, m.vx);
            torque = self.slip.apply(v, &p.esc, m, &measured, th, torque, slip_fade(&p.esc, m.vx), ts);
        }
        let t2 = (self.clock)();
        if status == Status::Fallback {
            self.fallbacks += 1;
        }
        self.last_torque = torque;
        let first = inputs.first().copied().unwrap_or_else(Vector4::zeros);
        self.u_prev = [first[0], first[1], first[2], first[3]];
        Output {
            torque_add: torque,
            diag: Diagnostics {
                status,
                yaw_rate_ref: Some(gamma_ref),
                slip_ref: Some(self.u_prev),
                slip_limit: Some(limits),
                stability_index: Some(xi),
                upper_time: Some(t1 - t0),
                lower_time: Some(t2 - t1),
                estimate: None,
                understeer: Some(handling.understeer),
                ..Diagnostics::default()
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fade_is_continuous_and_the_papers_is_a_step() {
        let p = Params::default();
        let (lo, hi) = (p.lower.vx_active, p.lower.vx_full);
        assert!(hi > lo);
        assert_eq!(low_speed_fade(&p, lo - 1e-9), 0.0);
        assert_eq!(low_speed_fade(&p, hi), 1.0);
        let mut last = 0.0;
        for k in 0..=1000 {
            let f = low_speed_fade(&p, lo - 0.5 + k as f64 * (hi - lo + 1.0) / 1000.0);
            assert!(f >= last && f - last < 0.01, "{last} → {f}");
            last = f;
        }
        let paper = Params { lower: crate::params::Lower { vx_active: 5.0, vx_full: 5.0, ..p.lower }, ..p };
        assert_eq!(low_speed_fade(&paper, 4.999), 0.0);
        assert_eq!(low_speed_fade(&paper, 5.0), 1.0);
    }

    #[test]
    fn the_slip_loops_stay_outside_the_upper_layers_limit() {
        let p = Params::default();
        for limit in [0.02, 0.1, 0.13, 0.3] {
            let th = nmpc_slip_thresholds(&p, [limit, limit], 25.0);
            for t in th {
                assert!(t >= (limit + SLIP_THRESHOLD_MARGIN).min(SLIP_THRESHOLD_MAX) - 1e-12);
                assert!(t >= p.esc.slip_target_rear.min(p.esc.slip_target_front));
                assert!(t <= SLIP_THRESHOLD_MAX.max(p.esc.slip_speed / 25.0));
            }
        }
    }
}
