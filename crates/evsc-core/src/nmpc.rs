//! The paper's two-layer controller on the [`Controller`] trait: yaw-rate reference, stability
//! index and adaptive strategy, upper NMPC (desired slip ratios), lower LMPC (additional torques).
//!
//! * controller **A** (`adaptive`): Γγ, Γy and the slip limits from ξ and Ax by (19)–(21);
//! * controller **B** (`fixed`): `upper.gamma_r_fixed`, `upper.gamma_y_fixed` and `adaptive.kappa_up`.
//!
//! Generic over the upper solver and the QP solver; no heap in `step` beyond what the solvers do
//! (the PMP solvers allocate nothing). The step reads like the block diagram, one named stage a
//! line over a [`Snapshot`] of the measurement computed once (loads, wheel speeds, slips, slip
//! angles, the tires' slip stiffness): handling (the car seen, declared or learnt) → reference →
//! requirements (ξ, weights, limits, [`Strategy`]) → upper layer (desired slips) → lower layer
//! (torques) → the anti-lock / anti-spin loops (`lower.slip_control`) and the low-speed fade: full
//! torque from `lower.vx_full`, fading linearly to zero at `lower.vx_active`; below it the layers
//! hand back (status inactive) and only the slip loops act, fading out as `esc`'s do. A non-finite
//! measurement gives zero torque (status invalid input). The plausibility checks and the
//! estimator are the wrappers in front ([`crate::plausibility::Plausible`],
//! [`crate::estimation::Estimated`]); `evsc bench step` times each stage.

use crate::adaptive::requirements;
use crate::control::{Confidence, Controller, Diagnostics, Measurement, Output, Status};
use crate::estimation::spin_balance_force;
use crate::inplace;
use crate::lower::{condense, LowerSettings, QpSolver, WheelProblem, MAX_LOWER_HORIZON, MAX_VARS};
use crate::math::ramp;
use crate::online::{Handling, OnlineCar};
use crate::params::Params;
use crate::reference::Bicycle;
use crate::reference::YawReference;
use crate::slip_control::{held_wheels, loop_slip_ratios, slip_fade, slip_threshold, SlipControl};
use crate::stability::stability_index;
use crate::tire::lugre_partials;
use crate::upper::{Ocp, UpperSolver};
use crate::vehicle::kinematics::{slip_angle, wheel_positions, wheel_speed_coeffs};
use crate::vehicle::loads::wheel_loads;
use crate::vehicle::three_dof::{Context, Model};
use crate::vehicle::wheel::slip_ratio;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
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
    /// How sure this step's estimated states are ([`Controller::confide`]; exact on true states).
    confidence: Confidence,
    /// Control steps that fell back (upper not converged or a QP failed).
    pub fallbacks: u64,
    /// The signals substituted this period (`Controller::step_held`): the online adaptation does
    /// not learn from such a period, and a held wheel speed's slip loop holds its correction.
    held: u16,
    /// The last step's stage times [s] and the clock at the last stage's end.
    times: [f64; Stage::ALL.len()],
    mark_at: f64,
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
        crate::inplace::by_value(|slot| {
            Nmpc::new_in(slot, p, mode, name, |s| s.write(upper), |s| s.write(qp), clock)
        })
    }

    /// [`Nmpc::new`] built where it is to live ([`crate::inplace`]), the solvers by `upper` and
    /// `qp` in their places (each must return its place: checked).
    pub fn new_in<'a>(
        slot: &'a mut MaybeUninit<Self>,
        p: &Params,
        mode: Mode,
        name: &'static str,
        upper: impl FnOnce(&mut MaybeUninit<U>) -> &mut U,
        qp: impl FnOnce(&mut MaybeUninit<Q>) -> &mut Q,
        clock: fn() -> f64,
    ) -> &'a mut Self {
        let s = slot.as_mut_ptr();
        // SAFETY: `s` points to the slot, valid for writes; the solvers are built in their
        // fields (checked) and every other field written before the slot is taken as
        // initialized.
        #[allow(unsafe_code)]
        unsafe {
            inplace::build_field(addr_of_mut!((*s).upper), upper);
            inplace::build_field(addr_of_mut!((*s).qp), qp);
            addr_of_mut!((*s).p).write(*p);
            addr_of_mut!((*s).mode).write(mode);
            addr_of_mut!((*s).name).write(name);
            addr_of_mut!((*s).reference).write(YawReference::new(p.upper.ts));
            addr_of_mut!((*s).u_prev).write([0.0; 4]);
            addr_of_mut!((*s).xs).write([[0.0; MAX_VARS]; 4]);
            addr_of_mut!((*s).clock).write(clock);
            addr_of_mut!((*s).last_torque).write([0.0; 4]);
            addr_of_mut!((*s).last_omega).write(None);
            addr_of_mut!((*s).slip).write(SlipControl::default());
            addr_of_mut!((*s).online).write(OnlineCar::new(p));
            addr_of_mut!((*s).ay_ref).write(0.0);
            addr_of_mut!((*s).confidence).write(Confidence::default());
            addr_of_mut!((*s).fallbacks).write(0);
            addr_of_mut!((*s).held).write(0);
            addr_of_mut!((*s).times).write([0.0; Stage::ALL.len()]);
            addr_of_mut!((*s).mark_at).write(0.0);
            slot.assume_init_mut()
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
            if self.held == 0 {
                self.online.update(p, m, &self.last_torque);
            }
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
        let slip = loop_slip_ratios(&p.vehicle, m, &self.confidence);
        let th = nmpc_slip_thresholds(p, [p.adaptive.kappa_up; 2], m.vx);
        let fade = slip_fade(e, m.vx);
        self.slip.apply_held(&p.vehicle, e, m, &slip, th, [0.0; 4], fade, p.upper.ts, held_wheels(self.held))
    }
}

impl<U: UpperSolver, Q: QpSolver> Controller for Nmpc<U, Q> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn confide(&mut self, c: &Confidence) {
        self.confidence = *c;
    }

    fn reset(&mut self) {
        self.reference.reset();
        self.upper.reset();
        // The lower layer's warm start too: a reset controller steps as a fresh one.
        self.xs = [[0.0; MAX_VARS]; 4];
        self.u_prev = [0.0; 4];
        self.last_torque = [0.0; 4];
        self.last_omega = None;
        self.slip.reset();
        self.online.reset(&self.p);
        self.ay_ref = 0.0;
        self.confidence = Confidence::default();
    }

    /// The safe mode: the car seen and the reference follow the car; what depends on the
    /// controller's own torques (warm start, spin balance) starts afresh; the slip loops go on
    /// alone (a held wheel speed's loop holding its last correction).
    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        if self.refuse(m).is_some() {
            return [0.0; 4];
        }
        self.held = held;
        let handling = self.handling(m);
        self.held = 0;
        self.reference(m, &handling);
        self.upper.reset();
        self.xs = [[0.0; MAX_VARS]; 4];
        self.u_prev = [0.0; 4];
        self.last_omega = None;
        self.held = held;
        self.last_torque = self.slip_loops_alone(m);
        self.held = 0;
        self.last_torque
    }

    /// Idle kept the reference and the car seen current, and forgot the rest.
    fn restart(&mut self) {}

    /// A step on substituted signals: the online adaptation does not learn from it, and a held
    /// wheel speed's slip loop holds its last correction.
    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        self.held = held;
        let out = self.step(m);
        self.held = 0;
        out
    }

    /// The block diagram, stage by stage (the plausibility checks and the estimator are the
    /// wrappers in front: `plausibility::Plausible`, `estimation::Estimated`).
    fn step(&mut self, m: &Measurement) -> Output {
        if let Some(refused) = self.refuse(m) {
            return refused;
        }
        self.mark_start();
        let handling = self.handling(m);
        self.mark(Stage::Handling);
        let (gamma_ref, bike) = self.reference(m, &handling);
        self.mark(Stage::Reference);
        let fade = low_speed_fade(&self.p, m.vx);
        if fade <= 0.0 {
            return self.hand_back(m, gamma_ref, &handling);
        }
        let snap = Snapshot::new(&self.p, m, fade);
        self.mark(Stage::Snapshot);
        let req = self.requirements(m, &handling);
        self.mark(Stage::Requirements);
        let converged = self.upper_layer(m, &snap, &req, gamma_ref, &bike, &handling);
        self.mark(Stage::Upper);
        let (torque, solved) = self.lower_layer(m, &snap, &req);
        self.mark(Stage::Lower);
        let torque = self.slip_loops(m, &snap, &req, torque);
        self.mark(Stage::SlipLoops);
        let status = if converged && solved { Status::Ok } else { Status::Fallback };
        self.output(torque, status, gamma_ref, &req, &handling)
    }
}

/// The stages of [`Nmpc`]'s step, for their times ([`Nmpc::stage_times`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// The car the controller sees: declared or learnt online.
    Handling,
    /// The bounded second-order yaw-rate reference.
    Reference,
    /// Loads, wheel kinematics, slips and the tires' slip stiffness at this measurement.
    Snapshot,
    /// ξ and the adaptive strategy's weights and slip limits.
    Requirements,
    /// The NMPC: four desired slip ratios.
    Upper,
    /// The linear MPC per wheel: four additional torques.
    Lower,
    /// Anti-lock / anti-spin loops and the low-speed fade.
    SlipLoops,
}

impl Stage {
    pub const ALL: [Stage; 7] = [
        Stage::Handling,
        Stage::Reference,
        Stage::Snapshot,
        Stage::Requirements,
        Stage::Upper,
        Stage::Lower,
        Stage::SlipLoops,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stage::Handling => "handling",
            Stage::Reference => "reference",
            Stage::Snapshot => "snapshot",
            Stage::Requirements => "requirements",
            Stage::Upper => "upper",
            Stage::Lower => "lower",
            Stage::SlipLoops => "slip loops",
        }
    }
}

/// What the stages share, computed once per period from the measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    /// Share of the NMPC's torque at this speed, the low-speed fade [-].
    pub fade: f64,
    /// Normal loads from Ax, no lateral transfer (the layers' model) [N], fl, fr, rl, rr.
    pub fz: [f64; 4],
    /// Wheel-centre speeds along the car [m/s].
    pub vx_wheel: [f64; 4],
    /// Slip angles [rad].
    pub alpha: [f64; 4],
    /// Measured slip ratios [-].
    pub kappa: [f64; 4],
    /// Slope of each tire's longitudinal force in slip, the controller's tire at the measured
    /// state [N per unit slip] (the lower layer's wheel model).
    pub stiffness: [f64; 4],
}

impl Snapshot {
    pub fn new(p: &Params, m: &Measurement, fade: f64) -> Self {
        let (v, t) = (&p.vehicle, &p.tire);
        let coeffs = wheel_speed_coeffs(v, m.delta_f);
        let vx_wheel: [f64; 4] = core::array::from_fn(|i| m.vx + coeffs[i] * m.yaw_rate);
        let kappa = core::array::from_fn(|i| slip_ratio(v.wheel_radius * m.omega[i], vx_wheel[i]));
        let fz = wheel_loads(v, m.ax, 0.0);
        let pos = wheel_positions(v);
        let alpha: [f64; 4] = core::array::from_fn(|i| {
            let (x, y) = pos[i];
            let steer = if i < 2 { m.delta_f } else { 0.0 };
            slip_angle(m.vx - y * m.yaw_rate, m.vy + x * m.yaw_rate, steer).0
        });
        let stiffness = core::array::from_fn(|i| {
            let (w, k) = (vx_wheel[i], kappa[i]);
            let (_, d) =
                lugre_partials(t, m.mu, fz[i], k * w, -w * alpha[i] * t.lateral_scale(i), w * (1.0 + k));
            w * (d.fx[0] + d.fx[2])
        });
        Snapshot { fade, fz, vx_wheel, alpha, kappa, stiffness }
    }
}

/// The requirements of this period: ξ and the weights and slip limits the strategy sets from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strategy {
    /// Stability index ξ [-] (−2 where the stability space has no answer).
    pub xi: f64,
    /// Γγ, Γy [-].
    pub gamma_r: f64,
    pub gamma_y: f64,
    /// Slip-ratio limits, front and rear [-].
    pub limits: [f64; 2],
}

/// The stages.
impl<U: UpperSolver, Q: QpSolver> Nmpc<U, Q> {
    /// Times of the last step's stages [s], in [`Stage::ALL`] order (zero for a stage not run).
    pub fn stage_times(&self) -> [f64; Stage::ALL.len()] {
        self.times
    }

    fn mark_start(&mut self) {
        self.times = [0.0; Stage::ALL.len()];
        self.mark_at = (self.clock)();
    }

    fn mark(&mut self, stage: Stage) {
        let now = (self.clock)();
        self.times[stage as usize] = now - self.mark_at;
        self.mark_at = now;
    }

    /// A non-finite measurement or no friction: zero torque, the slip loops afresh when the input
    /// is usable again.
    fn refuse(&mut self, m: &Measurement) -> Option<Output> {
        if m.first_non_finite().is_none() && m.mu > 0.0 {
            return None;
        }
        self.slip.reset();
        Some(Output {
            torque_add: [0.0; 4],
            diag: Diagnostics { status: Status::InvalidInput, ..Diagnostics::default() },
        })
    }

    /// The yaw-rate reference on the bicycle of the car seen; the reference's own lateral
    /// acceleration sets next period's secant understeer.
    fn reference(&mut self, m: &Measurement, handling: &Handling) -> (f64, Bicycle) {
        let bike = handling.bicycle(&self.p, self.ay_ref);
        let gamma_ref = self.reference.step(&bike, m.vx, m.mu, m.delta_f);
        self.ay_ref = (m.vx * gamma_ref).clamp(-m.mu * crate::G, m.mu * crate::G);
        (gamma_ref, bike)
    }

    /// Below `lower.vx_active` the layers hand back; the slip loops alone go on down to `esc`'s
    /// speed.
    fn hand_back(&mut self, m: &Measurement, gamma_ref: f64, handling: &Handling) -> Output {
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
        Output { torque_add: torque, diag }
    }

    /// ξ from the stability space, then the weights and limits: from ξ, Ax, μ and β by
    /// (19)–(21) for A, the fixed ones for B.
    fn requirements(&self, m: &Measurement, handling: &Handling) -> Strategy {
        let p = &self.p;
        let space_tire = if p.online.enabled && p.online.stability_space { handling.tire(p) } else { p.tire };
        let xi = stability_index(
            &p.vehicle,
            &space_tire,
            &p.stability,
            m.vx,
            m.ax,
            m.delta_f,
            m.mu,
            m.vy,
            m.yaw_rate,
        )
        .map_or(-2.0, |i| i.xi);
        match self.mode {
            Mode::Adaptive => {
                // The sideslip gate on the sideslip the estimate is sure of: |β| less its standard
                // deviation (an uncertain β opened and closed the gate, and the weights swung).
                let beta = libm::atan2(m.vy, m.vx);
                let sure = (libm::fabs(beta) - self.confidence.vy_std / libm::fabs(m.vx).max(1.0)).max(0.0);
                let r = requirements(&p.adaptive, xi, m.ax, m.mu, sure);
                Strategy { xi, gamma_r: r.gamma_r, gamma_y: r.gamma_y, limits: [r.kappa_front, r.kappa_rear] }
            }
            Mode::Fixed => Strategy {
                xi,
                gamma_r: p.upper.gamma_r_fixed,
                gamma_y: p.upper.gamma_y_fixed,
                limits: [p.adaptive.kappa_up; 2],
            },
        }
    }

    /// The upper layer: the OCP at this measurement, solved from last period's solution; whether
    /// it converged. The slips it asks for are relative to the driver's (what the driver's torque
    /// alone would hold), so that asking for them asks the lower layer for no torque.
    fn upper_layer(
        &mut self,
        m: &Measurement,
        snap: &Snapshot,
        w: &Strategy,
        gamma_ref: f64,
        bike: &Bicycle,
        handling: &Handling,
    ) -> bool {
        let p = &self.p;
        let nominal = match self.last_omega {
            Some((_, td0)) => {
                measured_driver_slip(p, m, &snap.kappa, &snap.stiffness, &self.last_torque, td0)
            }
            None => driver_slip(p, m),
        };
        let mut ocp = Ocp::from_measurement(
            m,
            &p.upper,
            gamma_ref,
            w.gamma_r,
            w.gamma_y,
            w.limits,
            self.u_prev,
            nominal,
        );
        if p.upper.vy_reference {
            ocp.vy_ref = bike.steady_lateral_speed(gamma_ref, m.vx);
        }
        // The prediction model steers like the car the reference carries (its axle stiffnesses
        // moved to the reference bicycle's), so that it does not predict yaw the car does not have.
        let model_tire =
            if p.upper.model_understeer { handling.tire_for(p, bike.cf, bike.cr) } else { p.tire };
        self.upper.solve(&ocp, &p.vehicle, &model_tire, &self.clock).converged
    }

    /// The upper layer's slips over the lower horizon (its last one held beyond its own).
    fn slip_plan(&self) -> [[f64; MAX_LOWER_HORIZON]; 4] {
        let inputs = self.upper.inputs();
        let n = (self.p.upper.horizon as usize).clamp(1, crate::upper::MAX_HORIZON);
        let mut plan = [[0.0; MAX_LOWER_HORIZON]; 4];
        for k in 0..MAX_LOWER_HORIZON {
            let u = inputs.get(k.min(n.saturating_sub(1))).copied().unwrap_or_else(Vector4::zeros);
            for (w, s) in plan.iter_mut().enumerate() {
                s[k] = u[w];
            }
        }
        plan
    }

    /// Tire forces held over the lower horizon: from each wheel's spin balance over the last period
    /// (the torque applied then, less the spin acceleration seen), or the controller's tire model at
    /// the measured slip on the first step.
    fn tire_forces(&mut self, m: &Measurement, snap: &Snapshot) -> [f64; 4] {
        let (v, ts) = (&self.p.vehicle, self.p.upper.ts);
        let fx = match self.last_omega {
            Some((w0, td0)) => core::array::from_fn(|i| {
                spin_balance_force(v, td0 + self.last_torque[i], m.omega[i], w0[i], ts)
            }),
            None => {
                let ctx = Context { delta: m.delta_f, mu: m.mu, fz: snap.fz };
                let x = Vector3::new(m.vx, m.vy, m.yaw_rate);
                Model::new(v, &self.p.tire, &ctx)
                    .linearize(&x, &Vector4::from(snap.kappa))
                    .forces
                    .map(|f| f.fx)
            }
        };
        self.last_omega = Some((m.omega, m.torque_driver));
        fx
    }

    /// The lower layer: one small QP per wheel tracks the upper layer's slips; the additional
    /// torques and whether every QP was solved (a failed wheel gets zero).
    fn lower_layer(&mut self, m: &Measurement, snap: &Snapshot, w: &Strategy) -> ([f64; 4], bool) {
        let plan = self.slip_plan();
        let fx = self.tire_forces(m, snap);
        let settings = LowerSettings::from_params(&self.p);
        let wheels = core::array::from_fn(|i| {
            condense(
                &settings,
                &WheelProblem {
                    omega: m.omega[i],
                    vx_wheel: snap.vx_wheel[i],
                    torque_driver: m.torque_driver,
                    fx: fx[i],
                    stiffness: snap.stiffness[i],
                    slip_ref: plan[i],
                    slip_limit: w.limits[i / 2],
                },
            )
        });
        let max = self.p.vehicle.torque_add_max;
        let results = self.qp.solve_wheel_qps(&wheels, &mut self.xs);
        let mut torque = [0.0; 4];
        for (i, r) in results.iter().enumerate() {
            if r.is_ok() {
                torque[i] = (self.xs[i][0] * max).clamp(-max, max);
            }
        }
        (torque, results.iter().all(|r| r.is_ok()))
    }

    /// The NMPC's own torque fades out at low speed; the anti-lock / anti-spin loops on top of it
    /// keep working down to `esc`'s slip-control speed, as they do in `esc`.
    fn slip_loops(&mut self, m: &Measurement, snap: &Snapshot, w: &Strategy, torque: [f64; 4]) -> [f64; 4] {
        let p = &self.p;
        let torque = torque.map(|x| snap.fade * x);
        if !p.lower.slip_control {
            return torque;
        }
        let th = nmpc_slip_thresholds(p, w.limits, m.vx);
        let (fade, ts, held) = (slip_fade(&p.esc, m.vx), p.upper.ts, held_wheels(self.held));
        // As the NMPC's other loops and `esc`'s: the measured speeds and their lead when confided
        // (without, the snapshot's slips again: the same formula).
        let kappa = loop_slip_ratios(&p.vehicle, m, &self.confidence);
        self.slip.apply_held(&p.vehicle, &p.esc, m, &kappa, th, torque, fade, ts, held)
    }

    /// The torques out, what is kept for the next period, and the diagnostics.
    fn output(
        &mut self,
        torque: [f64; 4],
        status: Status,
        gamma_ref: f64,
        w: &Strategy,
        handling: &Handling,
    ) -> Output {
        if status == Status::Fallback {
            self.fallbacks += 1;
        }
        self.last_torque = torque;
        let first = self.upper.inputs().first().copied().unwrap_or_else(Vector4::zeros);
        self.u_prev = [first[0], first[1], first[2], first[3]];
        let t = &self.times;
        Output {
            torque_add: torque,
            diag: Diagnostics {
                status,
                yaw_rate_ref: Some(gamma_ref),
                slip_ref: Some(self.u_prev),
                slip_limit: Some(w.limits),
                stability_index: Some(w.xi),
                upper_time: Some(t[Stage::Upper as usize]),
                lower_time: Some(t[Stage::Lower as usize] + t[Stage::SlipLoops as usize]),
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
    use crate::lower::hinge::HingeNewton;
    use crate::upper::pmp;

    /// An upper layer that asks for the same slips over its whole horizon.
    struct Asks([Vector4<f64>; 10]);

    impl UpperSolver for Asks {
        fn name(&self) -> &'static str {
            "asks"
        }
        fn reset(&mut self) {}
        fn solve(
            &mut self,
            _: &Ocp,
            _: &crate::params::Vehicle,
            _: &crate::params::Tire,
            _: &dyn Fn() -> f64,
        ) -> pmp::Status {
            pmp::Status { converged: true, ..pmp::Status::default() }
        }
        fn inputs(&self) -> &[Vector4<f64>] {
            &self.0
        }
    }

    fn zero() -> f64 {
        0.0
    }

    fn nmpc(p: &Params, mode: Mode, slip: f64) -> Nmpc<Asks, HingeNewton> {
        let upper = Asks([Vector4::repeat(slip); 10]);
        Nmpc::new(p, mode, "test", upper, HingeNewton::default(), zero)
    }

    /// Straight running at 20 m/s, the wheels rolling free, no driver torque.
    fn rolling(p: &Params) -> Measurement {
        let w = 20.0 / p.vehicle.wheel_radius;
        Measurement { vx: 20.0, omega: [w; 4], mu: 0.9, ..Measurement::default() }
    }

    #[test]
    fn the_snapshot_holds_the_wheels_kinematics_and_the_tires_slope() {
        let p = Params::default();
        let mut m = rolling(&p);
        let s = Snapshot::new(&p, &m, 1.0);
        assert_eq!(s.kappa, [0.0; 4]);
        assert_eq!(s.alpha, [0.0; 4]);
        assert_eq!(s.vx_wheel, [20.0; 4]);
        let total: f64 = s.fz.iter().sum();
        assert!((total - p.vehicle.mass * crate::G).abs() < 1e-6 * total, "loads carry the car");
        // Sideslip alone: every wheel's slip angle is the body's (|Vx| slightly smoothed).
        m.vy = 0.5;
        let s = Snapshot::new(&p, &m, 1.0);
        for a in s.alpha {
            assert!((a - libm::atan2(0.5, 20.0)).abs() < 1e-4 * a, "{a}");
        }
        // The slope is the tire's dFx/dκ: against a central difference of the LuGre force.
        let t = &p.tire;
        for k in [-0.05, 0.0, 0.02, 0.1] {
            m.vy = 0.3;
            m.omega = [(1.0 + k) * 20.0 / p.vehicle.wheel_radius; 4];
            let s = Snapshot::new(&p, &m, 1.0);
            for i in 0..4 {
                let (w, a) = (s.vx_wheel[i], s.alpha[i]);
                let fx = |k: f64| {
                    crate::tire::lugre(t, m.mu, s.fz[i], k * w, -w * a * t.lateral_scale(i), w * (1.0 + k)).fx
                };
                let h = 1e-6;
                let fd = (fx(s.kappa[i] + h) - fx(s.kappa[i] - h)) / (2.0 * h);
                assert!(
                    (s.stiffness[i] - fd).abs() <= 1e-5 * fd.abs().max(1.0),
                    "κ {k}: {} vs {fd}",
                    s.stiffness[i]
                );
            }
        }
    }

    #[test]
    fn the_reference_stage_settles_on_the_bicycles_steady_gain() {
        let p = Params::default();
        let mut c = nmpc(&p, Mode::Adaptive, 0.0);
        let m = Measurement { delta_f: 0.005, ..rolling(&p) };
        let h = Handling::declared(&p, m.vx);
        let mut last = (0.0, h.bicycle(&p, 0.0));
        for _ in 0..(5.0 / p.upper.ts) as usize {
            last = c.reference(&m, &h);
        }
        let (gamma, bike) = last;
        let l = bike.lf + bike.lr;
        let steady = m.vx * m.delta_f / (l * (1.0 + bike.stability_factor() * m.vx * m.vx));
        assert!((gamma - steady).abs() < 1e-3 * steady, "{gamma} vs {steady}");
        assert!((c.ay_ref - m.vx * gamma).abs() < 1e-12, "the secant's acceleration is the reference's");
    }

    #[test]
    fn the_requirements_weigh_sideslip_more_once_the_car_leaves_the_stable_region() {
        let p = Params::default();
        let m = Measurement { delta_f: 0.02, yaw_rate: 0.15, ..rolling(&p) };
        let h = Handling::declared(&p, m.vx);
        let fixed = nmpc(&p, Mode::Fixed, 0.0).requirements(&m, &h);
        assert_eq!((fixed.gamma_r, fixed.gamma_y), (p.upper.gamma_r_fixed, p.upper.gamma_y_fixed));
        assert_eq!(fixed.limits, [p.adaptive.kappa_up; 2]);
        let a = nmpc(&p, Mode::Adaptive, 0.0);
        let calm = a.requirements(&m, &h);
        let sliding = a.requirements(&Measurement { vy: 3.0, yaw_rate: 0.6, ..m }, &h);
        assert!(calm.xi > 0.0 && sliding.xi < calm.xi, "ξ {} → {}", calm.xi, sliding.xi);
        assert!(sliding.gamma_y >= calm.gamma_y, "Γy {} → {}", calm.gamma_y, sliding.gamma_y);
        assert_eq!(fixed.xi, calm.xi, "ξ does not depend on the mode");
    }

    #[test]
    fn an_uncertain_sideslip_does_not_open_the_gate_a_sure_one_does() {
        let p = Params::default();
        let m = Measurement { delta_f: 0.02, yaw_rate: 0.6, vy: 3.0, ..rolling(&p) };
        let h = Handling::declared(&p, m.vx);
        let mut a = nmpc(&p, Mode::Adaptive, 0.0);
        let sure = a.requirements(&m, &h);
        assert!(sure.xi < 0.0 && sure.gamma_y > p.adaptive.s2, "sliding: Γy {} raised", sure.gamma_y);
        // The same estimate, told it is ±|Vy| uncertain: β's lower bound is a healthy turn's.
        a.confide(&Confidence { vy_std: m.vy.abs(), ..Confidence::default() });
        let unsure = a.requirements(&m, &h);
        assert_eq!(unsure.xi, sure.xi, "ξ is the estimate's");
        assert_eq!(unsure.gamma_y, p.adaptive.s2.max(p.adaptive.weight_floor), "Γy not raised");
        // Reset forgets it: exact states again.
        a.reset();
        assert_eq!(a.requirements(&m, &h), sure);
    }

    #[test]
    fn the_lower_stage_turns_more_slip_into_drive_and_less_into_braking() {
        let p = Params::default();
        let m = rolling(&p);
        let snap = Snapshot::new(&p, &m, 1.0);
        for (slip, sign) in [(0.03, 1.0), (-0.03, -1.0), (0.0, 0.0)] {
            let mut c = nmpc(&p, Mode::Fixed, slip);
            let w = c.requirements(&m, &Handling::declared(&p, m.vx));
            let (torque, solved) = c.lower_layer(&m, &snap, &w);
            assert!(solved);
            for x in torque {
                assert!(x.abs() <= p.vehicle.torque_add_max);
                if sign == 0.0 {
                    assert!(x.abs() < 1.0, "free rolling asked to stay: {x}");
                } else {
                    assert!(x * sign > 10.0, "slip {slip}: {x}");
                }
            }
            assert!(c.last_omega.is_some(), "the spin balance has its first period");
        }
    }

    #[test]
    fn the_slip_loop_stage_fades_the_torque_and_leaves_it_alone_without_loops() {
        let mut p = Params::default();
        p.lower.slip_control = false;
        let m = rolling(&p);
        let mut c = nmpc(&p, Mode::Fixed, 0.0);
        let w = c.requirements(&m, &Handling::declared(&p, m.vx));
        let snap = Snapshot { fade: 0.25, ..Snapshot::new(&p, &m, 1.0) };
        assert_eq!(c.slip_loops(&m, &snap, &w, [100.0, -100.0, 40.0, 0.0]), [25.0, -25.0, 10.0, 0.0]);
        // With the loops, a wheel rolling free is not touched either.
        p.lower.slip_control = true;
        let mut c = nmpc(&p, Mode::Fixed, 0.0);
        assert_eq!(c.slip_loops(&m, &snap, &w, [100.0, -100.0, 40.0, 0.0]), [25.0, -25.0, 10.0, 0.0]);
    }

    /// Braking straight: the loops release a wheel that the confided (measured) speeds show
    /// locking, while the measurement's own (the estimate's, filtered) still shows it rolling; in
    /// the safe mode too; a reset forgets the speeds.
    #[test]
    fn the_slip_loops_act_on_the_confided_wheel_speeds() {
        let p = Params::default();
        let m = Measurement { torque_driver: -800.0, ..rolling(&p) };
        let mut locking = m.omega;
        locking[1] *= 0.6;
        let told = Confidence { wheel_speeds: Some(locking), ..Confidence::default() };
        let mut c = nmpc(&p, Mode::Fixed, 0.0);
        let w = c.requirements(&m, &Handling::declared(&p, m.vx));
        let snap = Snapshot::new(&p, &m, 1.0);
        let base = [0.0; 4];
        assert_eq!(c.slip_loops(&m, &snap, &w, base), base, "rolling as the estimate has it");
        c.confide(&told);
        let released = c.slip_loops(&m, &snap, &w, base);
        assert!(released[1] > 100.0, "{released:?}");
        assert_eq!([released[0], released[2], released[3]], [0.0; 3], "{released:?}");
        let mut idle = nmpc(&p, Mode::Adaptive, 0.0);
        idle.confide(&told);
        assert!(idle.idle(&m, 0)[1] > 100.0, "the safe mode's loops");
        c.reset();
        assert_eq!(c.confidence, Confidence::default());
    }

    #[test]
    fn the_safe_mode_keeps_the_reference_on_the_car_and_comes_back_without_a_jump() {
        let p = Params::default();
        let m = |k: usize| Measurement { t: k as f64 * p.upper.ts, delta_f: 0.002 * k as f64, ..rolling(&p) };
        let (mut a, mut b) = (nmpc(&p, Mode::Adaptive, 0.0), nmpc(&p, Mode::Adaptive, 0.0));
        let mut last = (0.0, 0.0);
        for k in 0..40 {
            let ra = a.step(&m(k)).diag.yaw_rate_ref.unwrap();
            let rb = if (10..30).contains(&k) {
                b.idle(&m(k), 0);
                f64::NAN
            } else {
                if k == 30 {
                    b.restart();
                }
                b.step(&m(k)).diag.yaw_rate_ref.unwrap()
            };
            last = (ra, rb);
        }
        assert_eq!(last.0, last.1, "the reference went on through the safe mode");
    }

    #[test]
    fn a_reset_controller_steps_as_a_fresh_one() {
        let p = Params::default();
        let ms: std::vec::Vec<Measurement> = (0..30)
            .map(|k| Measurement { t: k as f64 * p.upper.ts, delta_f: 0.003 * k as f64, ..rolling(&p) })
            .collect();
        let mut used = crate::ecu::controller_a(&p, zero).inner;
        for m in &ms {
            used.step(m);
        }
        used.reset();
        let mut fresh = crate::ecu::controller_a(&p, zero).inner;
        for m in &ms {
            assert_eq!(used.step(m).torque_add, fresh.step(m).torque_add, "t = {}", m.t);
        }
    }

    #[test]
    fn the_step_refuses_bad_input_and_hands_back_below_its_speed() {
        let p = Params::default();
        let mut c = nmpc(&p, Mode::Adaptive, 0.05);
        let bad = Measurement { vy: f64::NAN, ..rolling(&p) };
        let o = c.step(&bad);
        assert_eq!((o.diag.status, o.torque_add), (Status::InvalidInput, [0.0; 4]));
        let vx = 0.5 * p.lower.vx_active;
        let slow = Measurement { vx, omega: [vx / p.vehicle.wheel_radius; 4], ..rolling(&p) };
        let o = c.step(&slow);
        assert_eq!((o.diag.status, o.torque_add), (Status::Inactive, [0.0; 4]));
        // At speed, the stages run: the asked slip becomes drive torque on every wheel.
        let o = c.step(&rolling(&p));
        assert_eq!(o.diag.status, Status::Ok);
        assert!(o.torque_add.iter().all(|&x| x > 10.0), "{:?}", o.torque_add);
        assert_eq!(o.diag.slip_ref, Some([0.05; 4]));
    }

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
