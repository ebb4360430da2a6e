//! The closed loop: plant, driver and a controller.
//!
//! Each control period (the scenario's, 10 ms by default) the runner measures the plant, lets the
//! driver choose handwheel angle and torque demand, calls the [`Controller`], holds its additional
//! torques (zero-order hold) while the plant takes its own smaller steps, and logs a [`Sample`].
//! The runner knows nothing of the controller beyond the trait.

use crate::course::Course;
use crate::driver::{Pose, SpeedController, SteeringDriver};
use crate::log::Sample;
use crate::params::SimParams;
use crate::plant::{Input, Outputs, Plant};
use crate::scenario::{Scenario, Steering};
use evsc_core::control::{Controller, Measurement};
use evsc_core::reference::{Bicycle, YawReference};
use evsc_core::stability::stability_index;
use evsc_core::G;
use std::collections::BTreeSet;
use std::time::Instant;

/// Sideslip beyond which the car counts as spun (above [`SPIN_MIN_SPEED`]) [deg].
pub const SPIN_BETA_DEG: f64 = 20.0;
/// Below this speed sideslip says little and a spin is not detected [m/s].
pub const SPIN_MIN_SPEED: f64 = 5.0;
/// After a spin the run goes on this long, then stops: the maneuver is over [s].
pub const AFTER_SPIN: f64 = 1.0;
/// Largest sine-with-dwell amplitude the standard asks for [deg].
pub const SINE_DWELL_MAX_DEG: f64 = 270.0;

/// Everything a run produced.
#[derive(Clone, Debug)]
pub struct RunOutput {
    pub scenario: Scenario,
    pub controller: String,
    /// The scenario's nominal (lowest) road friction.
    pub mu: f64,
    pub log: Vec<Sample>,
    pub course: Course,
    /// Cones hit, by index into `course.cones`.
    pub cones_hit: BTreeSet<usize>,
    /// Handwheel amplitude of an open-loop sine with dwell and its A [deg].
    pub sine_dwell_amplitude: Option<(f64, f64)>,
    /// Simulated and wall-clock time [s].
    pub sim_time: f64,
    pub wall_time: f64,
    /// Why the run stopped early, when it did because of a fault.
    pub failure: Option<String>,
    /// When the car spun (see [`SPIN_BETA_DEG`]); the run ends [`AFTER_SPIN`] later.
    pub spun_at: Option<f64>,
}

/// Seconds since the first call: the clock handed to controllers and solvers.
pub fn wall_clock() -> f64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// Open-loop handwheel angle [rad] of the scenario at time `t`.
fn open_loop_handwheel(steering: &Steering, amplitude_deg: f64, t: f64) -> f64 {
    match *steering {
        Steering::Driver => 0.0,
        Steering::Step { angle_deg, rate_degps, t_start } => {
            let ramp = ((t - t_start).max(0.0) * rate_degps).min(angle_deg.abs());
            (ramp * angle_deg.signum()).to_radians()
        }
        Steering::SineDwell { frequency, dwell, t_start, .. } => {
            let a = amplitude_deg.to_radians();
            let tau = t - t_start;
            let quarter3 = 0.75 / frequency;
            let w = 2.0 * std::f64::consts::PI * frequency;
            if tau < 0.0 {
                0.0
            } else if tau < quarter3 {
                a * (w * tau).sin()
            } else if tau < quarter3 + dwell {
                -a
            } else if tau < 1.0 / frequency + dwell {
                a * (w * (tau - dwell)).sin()
            } else {
                0.0
            }
        }
    }
}

/// FMVSS 126's A: the handwheel angle [deg] giving 0.3 g in a slowly increasing steer (13.5 °/s)
/// at the scenario's initial speed, speed held, on its road.
pub fn slowly_increasing_steer_a(scenario: &Scenario, params: &SimParams) -> f64 {
    let mut p = *params;
    let period = scenario.control_period;
    p.plant.step = period / (period / p.plant.step).round().max(1.0);
    let v0 = scenario.speed.initial_kmh / 3.6;
    let mut plant = Plant::new(&p, scenario.road.clone(), v0);
    let profile =
        crate::driver::SpeedProfile { mode: crate::driver::SpeedMode::Track, ax: 0.0, ..scenario.speed };
    let mut speed = SpeedController::new(profile, &p, period);
    let n = (period / p.plant.step).round() as usize;
    let mut prev = (0.0, 0.0);
    for k in 0..3000 {
        let t = k as f64 * period;
        let hw = 13.5 * t;
        let td = speed.step(t, plant.state.vx);
        let u = Input { handwheel: hw.to_radians(), torque_cmd: [td; 4] };
        for _ in 0..n {
            plant.step(&u);
        }
        let ay = plant.outputs(&u).ay.abs();
        if ay >= 0.3 * G {
            // Interpolate to 0.3 g between the last two samples.
            let (hw0, ay0) = prev;
            return hw0 + (hw - hw0) * (0.3 * G - ay0) / (ay - ay0);
        }
        prev = (hw, ay);
    }
    prev.0
}

/// Runs `scenario` with `controller`; `progress` receives the fraction done.
pub fn run(
    scenario: &Scenario,
    params: &SimParams,
    controller: &mut dyn Controller,
    progress: &mut dyn FnMut(f64),
) -> RunOutput {
    let period = scenario.control_period;
    // The plant step divides the control period exactly.
    let substeps = (period / params.plant.step).round().max(1.0) as usize;
    let mut p = *params;
    p.plant.step = period / substeps as f64;
    let v = p.vehicle;
    let core = p.core();

    let v0 = scenario.speed.initial_kmh / 3.6;
    let mut plant = Plant::new(&p, scenario.road.clone(), v0);
    let course = Course::build(&scenario.course, v.width);
    let mut driver = SteeringDriver::new(scenario.driver, &p, period);
    let mut speed = SpeedController::new(scenario.speed, &p, period);
    let mut reference = YawReference::new(period);
    let vehicle_length = 4.70;

    let sine_dwell_amplitude = match scenario.steering {
        Steering::SineDwell { amplitude_deg: Some(a), .. } => Some((a, f64::NAN)),
        Steering::SineDwell { amplitude_a, .. } => {
            let a = slowly_increasing_steer_a(scenario, &p);
            Some(((amplitude_a.unwrap_or(6.5) * a).min(SINE_DWELL_MAX_DEG), a))
        }
        _ => None,
    };
    let amplitude = sine_dwell_amplitude.map_or(0.0, |x| x.0);

    controller.reset();
    let td0 = speed.feedforward(v0, 0.0);
    plant.state.torque = [td0; 4];
    let mut input = Input { handwheel: 0.0, torque_cmd: [td0; 4] };
    let mut log = Vec::with_capacity((scenario.duration / period) as usize + 2);
    let mut cones_hit = BTreeSet::new();
    let mut failure = None;
    let mut spun_at: Option<f64> = None;
    let mut last_diag = Default::default();

    let start = Instant::now();
    let steps = (scenario.duration / period).round() as usize;
    // The bench's stability index at the plant's state, for every controller alike.
    let index = |plant: &Plant, o: &Outputs| {
        let s = &plant.state;
        let mu = o.mu.iter().copied().fold(f64::INFINITY, f64::min);
        stability_index(
            &core.vehicle,
            &core.tire,
            &core.stability,
            s.vx,
            o.ax,
            o.delta_f,
            mu,
            s.vy,
            s.yaw_rate,
        )
        .map_or((f64::NAN, f64::NAN), |i| (i.xi, i.region.code() as f64))
    };
    let sample = |plant: &Plant,
                  o: &Outputs,
                  input: &Input,
                  yaw_ref: f64,
                  add: [f64; 4],
                  diag: &evsc_core::control::Diagnostics,
                  hits: usize| {
        let (xi, region) = index(plant, o);
        let s = &plant.state;
        let opt = |x: Option<f64>| x.unwrap_or(f64::NAN);
        Sample {
            t: plant.t,
            x: s.x,
            y: s.y,
            psi: s.psi,
            vx: s.vx,
            vy: s.vy,
            yaw_rate: s.yaw_rate,
            yaw_rate_ref: yaw_ref,
            beta: o.beta,
            ax: o.ax,
            ay: o.ay,
            handwheel: input.handwheel,
            delta_f: o.delta_f,
            torque_driver: input.torque_cmd[0] - add[0],
            omega: s.omega,
            slip: o.slip,
            slip_angle: o.slip_angle,
            fz: o.fz,
            fx: o.fx,
            fy: o.fy,
            mu: o.mu,
            torque_add: add,
            torque: s.torque,
            status: diag.status.code() as f64,
            ctrl_yaw_rate_ref: opt(diag.yaw_rate_ref),
            slip_ref: diag.slip_ref.unwrap_or([f64::NAN; 4]),
            slip_limit_front: diag.slip_limit.map_or(f64::NAN, |l| l[0]),
            slip_limit_rear: diag.slip_limit.map_or(f64::NAN, |l| l[1]),
            stability_index: xi,
            subspace: region,
            upper_time: opt(diag.upper_time),
            lower_time: opt(diag.lower_time),
            step_time: f64::NAN,
            y_ref: course.reference(s.x).0,
            cone_hits: hits as f64,
        }
    };
    let mut o = plant.outputs(&input);
    log.push(sample(&plant, &o, &input, 0.0, [0.0; 4], &last_diag, 0));

    for k in 0..steps {
        // Time from the period count, so that events fall on the same period for any plant step.
        let t = k as f64 * period;
        let s = plant.state;
        let handwheel = match scenario.steering {
            Steering::Driver => {
                let pose = Pose { x: s.x, y: s.y, psi: s.psi, vx: s.vx, vy: s.vy, yaw_rate: s.yaw_rate };
                driver.step(&pose, |x| course.reference(x).0)
            }
            ref open => open_loop_handwheel(open, amplitude, t),
        };
        let td = speed.step(t, s.vx);
        let mu = o.mu.iter().copied().fold(f64::INFINITY, f64::min);
        let meas = Measurement {
            t,
            vx: s.vx,
            vy: s.vy,
            yaw_rate: s.yaw_rate,
            ax: o.ax,
            ay: o.ay,
            delta_f: handwheel / v.steering_ratio,
            omega: s.omega,
            torque_driver: td,
            mu,
        };
        let t_step = Instant::now();
        let out = controller.step(&meas);
        let step_time = t_step.elapsed().as_secs_f64();
        let add = out.torque_add.map(|t| {
            if t.is_finite() {
                t.clamp(-v.torque_add_max, v.torque_add_max)
            } else {
                0.0
            }
        });
        last_diag = out.diag;
        input = Input { handwheel, torque_cmd: add.map(|a| td + a) };

        for _ in 0..substeps {
            plant.step(&input);
        }
        plant.t = (k + 1) as f64 * period;
        let bike = Bicycle::from_params(&core.vehicle, &core.tire, s.vx);
        let yaw_ref = reference.step(&bike, s.vx, mu, handwheel / v.steering_ratio);

        let s = plant.state;
        if !s.is_finite() {
            failure = Some(format!(
                "the simulation became non-finite at t = {:.3} s; the log up to then was kept",
                plant.t
            ));
            break;
        }
        cones_hit.extend(course.cones_hit(s.x, s.y, s.psi, vehicle_length, v.width));
        // Outputs at the new state, logged now and measured at the start of the next period.
        o = plant.outputs(&input);
        let mut smp = sample(&plant, &o, &input, yaw_ref, add, &last_diag, cones_hit.len());
        smp.step_time = step_time;
        log.push(smp);
        if k % 50 == 0 {
            progress(plant.t / scenario.duration);
        }
        if spun_at.is_none() && s.vx > SPIN_MIN_SPEED && o.beta.abs().to_degrees() > SPIN_BETA_DEG {
            spun_at = Some(plant.t);
        }
        if s.vx < scenario.stop_kmh / 3.6 || spun_at.is_some_and(|t0| plant.t >= t0 + AFTER_SPIN) {
            break;
        }
    }
    let wall_time = start.elapsed().as_secs_f64();
    progress(1.0);
    RunOutput {
        scenario: scenario.clone(),
        controller: controller.name().to_string(),
        mu: scenario.road.nominal(),
        sim_time: plant.t,
        log,
        course,
        cones_hit,
        sine_dwell_amplitude,
        wall_time,
        failure,
        spun_at,
    }
}
