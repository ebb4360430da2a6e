//! Do-no-harm below the limit: in ISO 7401 step steers on a dry road, the steady yaw rate a
//! controller leaves the car against the uncontrolled car's, at the handwheel angles that give
//! the uncontrolled car 0.2, 0.4 and 0.6 g. A stability controller whose reference is not the car's
//! turns a healthy car more or less than its driver asked; this measures by how much.
//!
//! And the online adaptation's test drive: the NMPC controller started on another car's
//! parameters, driven 60 s of mixed steering, its understeer estimate against the plant's.

use anyhow::{anyhow, Result};
use evsc_core::control::{Controller, Measurement, Output};
use evsc_core::estimation::{Estimated, Observer};
use evsc_core::lower::hinge::HingeNewton;
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::online::OnlineCar;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::G;
use evsc_sim::params::SimParams;
use evsc_sim::road::Road;
use evsc_sim::runner::{run, steady_handwheel, TurnTarget};
use evsc_sim::scenario::{Scenario, Steering};

/// Speed of the step steers and of the learning drive [km/h].
pub const SPEED_KMH: f64 = 80.0;
/// The road: dry.
pub const MU: f64 = 1.0;
/// The uncontrolled car's steady lateral accelerations of the step steers [g].
pub const LEVELS_G: [f64; 3] = [0.2, 0.4, 0.6];
/// The criterion: the steady yaw rate within this share of the uncontrolled car's [-].
pub const TOLERANCE: f64 = 0.05;
/// Straight running before the steer [s], the steer held [s], the steady window at its end [s].
const LEAD: f64 = 1.0;
const HOLD: f64 = 4.0;
const WINDOW: f64 = 1.0;

/// One step steer.
#[derive(Clone, Debug, PartialEq)]
pub struct HarmRow {
    pub level_g: f64,
    pub handwheel_deg: f64,
    /// Steady yaw rate of the uncontrolled and the controlled car [rad/s].
    pub off: f64,
    pub controlled: f64,
    /// The controller's own steady yaw-rate reference [rad/s] (NaN when it has none).
    pub reference: f64,
}

impl HarmRow {
    /// Controlled over uncontrolled steady yaw rate [-].
    pub fn ratio(&self) -> f64 {
        self.controlled / self.off
    }

    pub fn holds(&self) -> bool {
        (self.ratio() - 1.0).abs() <= TOLERANCE
    }
}

fn scenario(name: &str, steering: Steering, duration: f64) -> Scenario {
    let mut s = Scenario::builtin("step-steer").expect("the built-in step steer");
    s.name = name.into();
    s.road = Road::Uniform { mu: MU };
    s.speed.initial_kmh = SPEED_KMH;
    s.steering = steering;
    s.duration = duration;
    s.max_duration = duration;
    s
}

/// The step steer to `handwheel_deg`: the car's mean yaw rate over its last second and the
/// controller's reference there [rad/s] (NaN without one).
pub fn steady_yaw_rate(
    params: &SimParams,
    controller: &mut dyn Controller,
    handwheel_deg: f64,
) -> Result<(f64, f64)> {
    let s = scenario(
        "do-no-harm",
        Steering::Step { angle_deg: Some(handwheel_deg), ay_g: None, rate_degps: 400.0, t_start: LEAD },
        LEAD + HOLD,
    );
    let out = run(&s, params, controller, &mut |_| {});
    if let Some(why) = &out.failure {
        return Err(anyhow!("step steer of {handwheel_deg:.1}°: {why}"));
    }
    let end = LEAD + HOLD;
    let tail: Vec<_> = out.log.iter().filter(|x| x.t >= end - WINDOW).collect();
    if tail.is_empty() {
        return Err(anyhow!("step steer of {handwheel_deg:.1}°: no samples"));
    }
    let n = tail.len() as f64;
    Ok((
        tail.iter().map(|x| x.yaw_rate).sum::<f64>() / n,
        tail.iter().map(|x| x.ctrl_yaw_rate_ref).sum::<f64>() / n,
    ))
}

/// The handwheel angles [deg] that give the uncontrolled car `LEVELS_G` at 80 km/h.
pub fn levels(params: &SimParams) -> Result<Vec<(f64, f64)>> {
    let road = Road::Uniform { mu: MU };
    LEVELS_G
        .iter()
        .map(|&g| {
            steady_handwheel(&road, params, 0.01, SPEED_KMH, TurnTarget::LateralAcceleration(g * G))
                .map(|s| (g, s.handwheel_deg))
                .map_err(|e| anyhow!("no steady turn at {g} g: {e}"))
        })
        .collect()
}

/// The step steers for the controller `make` builds (afresh for each), against the uncontrolled car.
pub fn do_no_harm(params: &SimParams, make: &mut dyn FnMut() -> Box<dyn Controller>) -> Result<Vec<HarmRow>> {
    levels(params)?
        .into_iter()
        .map(|(level_g, handwheel_deg)| {
            let (off, _) = steady_yaw_rate(params, &mut evsc_core::control::Off, handwheel_deg)?;
            let (controlled, reference) = steady_yaw_rate(params, make().as_mut(), handwheel_deg)?;
            Ok(HarmRow { level_g, handwheel_deg, off, controlled, reference })
        })
        .collect()
}

/// The NMPC controller of `mode` on `params`' controller side, behind the estimator when
/// `estimation.enabled`, resuming from `learnt` at every reset when given.
pub struct Learning {
    nmpc: Nmpc<NewtonSolver, HingeNewton>,
    learnt: Option<OnlineCar>,
}

impl Learning {
    pub fn new(params: &SimParams, mode: Mode, learnt: Option<OnlineCar>) -> Self {
        let core = params.core();
        let name = if mode == Mode::Adaptive { "adaptive" } else { "fixed" };
        let nmpc = Nmpc::new(
            &core,
            mode,
            name,
            NewtonSolver::from_params(&core),
            HingeNewton::default(),
            evsc_sim::runner::wall_clock,
        );
        Learning { nmpc, learnt }
    }

    pub fn learnt(&self) -> OnlineCar {
        self.nmpc.learnt()
    }
}

impl Controller for Learning {
    fn name(&self) -> &'static str {
        self.nmpc.name()
    }

    fn reset(&mut self) {
        self.nmpc.reset();
        if let Some(l) = &self.learnt {
            self.nmpc.resume(l);
        }
    }

    fn step(&mut self, m: &Measurement) -> Output {
        self.nmpc.step(m)
    }

    fn confide(&mut self, c: &evsc_core::control::Confidence) {
        self.nmpc.confide(c)
    }

    fn step_held(&mut self, m: &Measurement, held: u16) -> Output {
        self.nmpc.step_held(m, held)
    }

    fn idle(&mut self, m: &Measurement, held: u16) -> [f64; 4] {
        self.nmpc.idle(m, held)
    }

    fn restart(&mut self) {
        self.nmpc.restart()
    }
}

/// `c` behind the estimator when `params` enable it.
pub fn measured(params: &SimParams, c: Learning) -> Box<dyn Controller> {
    if params.estimation.enabled {
        let core = params.core();
        Box::new(Estimated::new(&core, Observer::new(&core), c))
    } else {
        Box::new(c)
    }
}

/// The learning drive: 60 s of a sine sweep from 0.1 to 1 Hz at 80 km/h on a dry road, at the
/// handwheel angle that gives the car 0.3 g steady (so up to 0.3 g). Returns what the controller
/// learnt and the understeer gradient it uses at the end [rad/(m/s²)].
pub fn learning_drive(params: &SimParams, mode: Mode) -> Result<(OnlineCar, f64)> {
    let road = Road::Uniform { mu: MU };
    let deg = steady_handwheel(&road, params, 0.01, SPEED_KMH, TurnTarget::LateralAcceleration(0.3 * G))
        .map_err(|e| anyhow!("no steady turn at 0.3 g: {e}"))?
        .handwheel_deg;
    let s = scenario(
        "learning-drive",
        Steering::Sweep { amplitude_deg: deg, f_start: 0.1, f_end: 1.0, length: 60.0, t_start: LEAD },
        LEAD + 60.0,
    );
    let drive = |c: &mut dyn Controller| match run(&s, params, c, &mut |_| {}).failure {
        Some(why) => Err(anyhow!("learning drive: {why}")),
        None => Ok(()),
    };
    let c = Learning::new(params, mode, None);
    let learnt = if params.estimation.enabled {
        let core = params.core();
        let mut e = Estimated::new(&core, Observer::new(&core), c);
        drive(&mut e)?;
        e.inner.learnt()
    } else {
        let mut c = c;
        drive(&mut c)?;
        c.learnt()
    };
    let kus = learnt.handling(&params.core(), SPEED_KMH / 3.6).understeer;
    Ok((learnt, kus))
}
