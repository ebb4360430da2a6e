//! The controller FMU: every `Ts` inside a communication step it reads the held inputs, runs
//! controller off / B (`fixed`) / A (`adaptive`) — the two-layer NMPC with the PMP-Newton upper
//! layer and the heap-free dense lower layer — or the ESC baseline (`esc`), and holds its outputs
//! until the next sample.
//!
//! Two input sets (`inputs`): the vehicle states (0, Vx, Vy and μ among them), or the measured
//! signals of a production car (1), from which the FMU estimates Vx, Vy and μ itself: the
//! controller then runs behind [`Estimated`]`<`[`Observer`]`, _>`, as `evsc simulate
//! --estimation on` runs it.

use crate::vars::{self, Type, CONTROLLER};
use crate::{Kind, Model};
use evsc_core::control::{Controller, Measurement, Off, Output, Status};
use evsc_core::esc::Esc;
use evsc_core::estimation::{Estimated, Observer};
use evsc_core::lower::hinge::HingeNewton;
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::params::Params;
use evsc_core::plausibility::Plausible;
use evsc_core::reference::{Bicycle, YawReference};
use evsc_core::stability::stability_index;
use evsc_core::upper::newton::NewtonSolver;

/// A longer communication step is refused rather than run for minutes inside one call.
const MAX_SAMPLES_PER_STEP: f64 = 1e6;

/// What the controller hands out, held between samples.
#[derive(Clone, Copy, Debug, Default)]
struct Outputs {
    torque_add: [f64; 4],
    slip_ref: [f64; 4],
    stability_index: f64,
    yaw_rate_ref: f64,
    upper_solve_time: f64,
    /// The estimator's Vx, Vy [m/s] and μ (measured mode; 0 in states mode).
    estimate: [f64; 3],
    /// The understeer gradient the NMPC's reference uses (0 for off and esc) [rad/(m/s²)].
    understeer: f64,
    status: i32,
}

pub struct ControllerFmu {
    /// Defaults with every parameter set so far; the effective set after initialization.
    params: Params,
    /// Value references of the parameters set explicitly (they override the config file).
    set: Vec<u32>,
    mode: i32,
    /// The `inputs` parameter as set (0 states, 1 measured); after initialization the input set
    /// in effect (1 also when the config file enables `[estimation]`).
    input_set: i32,
    config_file: String,
    /// `online`: 0 off, 1 on, 2 on unless a calibration is given.
    online: i32,
    /// The importer has set the `ay` input (states mode reads it then).
    ay_set: bool,
    /// Inputs by value reference 0–11.
    inputs: [f64; vars::C_INPUT_COUNT],
    out: Outputs,
    /// Measured mode: the Vx, Vy and μ inputs are not read, the controller estimates them.
    measured: bool,
    /// The controller of the mode, behind the plausibility checks (and in measured mode the
    /// estimator); for mode 0 [`OffReference`], for the reference (and the estimates); `None`
    /// before initialization.
    controller: Option<Box<dyn Controller>>,
    start: f64,
    /// Samples taken so far; sample k is at start + k Ts.
    samples: u64,
}

impl Default for ControllerFmu {
    fn default() -> Self {
        Self::new()
    }
}

/// The parameter field behind a Real parameter's value reference.
fn real_param(p: &mut Params, vr: u32) -> Option<&mut f64> {
    let (v, t) = (&mut p.vehicle, &mut p.tire);
    Some(match vr {
        300 => &mut p.upper.ts,
        301 => &mut v.mass,
        302 => &mut v.yaw_inertia,
        303 => &mut v.lf,
        304 => &mut v.lr,
        305 => &mut v.track,
        306 => &mut v.cg_height,
        307 => &mut v.wheel_radius,
        308 => &mut v.wheel_inertia,
        309 => &mut v.torque_add_max,
        310 => &mut t.sigma0,
        311 => &mut t.sigma1,
        312 => &mut t.sigma2,
        313 => &mut t.stribeck_c1,
        314 => &mut t.stribeck_c2,
        315 => &mut t.stribeck_c3,
        316 => &mut t.decay_c1,
        317 => &mut t.decay_c2,
        318 => &mut p.upper.reference_understeer,
        _ => return None,
    })
}

fn name(vr: u32, ty: Type) -> &'static str {
    vars::find(CONTROLLER, vr, ty).map_or("?", |v| v.name)
}

impl ControllerFmu {
    pub fn new() -> Self {
        let params = Params::default();
        let mut inputs = [0.0; vars::C_INPUT_COUNT];
        // A dry road until the importer connects mu: a start value of 0 would be invalid input.
        inputs[vars::C_MU as usize] = 1.0;
        ControllerFmu {
            params,
            set: Vec::new(),
            mode: 2,
            input_set: 0,
            online: 2,
            ay_set: false,
            config_file: String::new(),
            inputs,
            out: Outputs::default(),
            measured: false,
            controller: None,
            start: 0.0,
            samples: 0,
        }
    }

    fn measurement(&self, t: f64) -> Measurement {
        let i = &self.inputs;
        if self.measured {
            // Vx, Vy and μ are the estimator's: the inputs are not read (NaN would show any use).
            return Measurement {
                t,
                vx: f64::NAN,
                vy: f64::NAN,
                yaw_rate: i[2],
                ax: i[3],
                ay: i[vars::C_AY as usize],
                delta_f: i[4],
                omega: [i[5], i[6], i[7], i[8]],
                torque_driver: i[9],
                mu: f64::NAN,
            };
        }
        Measurement {
            t,
            vx: i[0],
            vy: i[1],
            yaw_rate: i[2],
            ax: i[3],
            // The online adaptation reads it: the input once the importer has set it, else the
            // steady-state Vx γ.
            ay: if self.ay_set { i[vars::C_AY as usize] } else { i[0] * i[2] },
            delta_f: i[4],
            omega: [i[5], i[6], i[7], i[8]],
            torque_driver: i[9],
            mu: i[10],
        }
    }

    /// One controller sample at time `t`; a warning when the inputs are not usable.
    fn sample(&mut self, t: f64) -> Option<String> {
        if self.measured {
            return self.sample_measured(t);
        }
        let m = self.measurement(t);
        let ay = self.ay_set.then_some(vars::C_AY);
        let bad = vars::C_STATE_INPUTS.into_iter().chain(ay).find(|&k| !self.inputs[k as usize].is_finite());
        let warning = match bad {
            Some(k) => Some(format!(
                "input {} = {} is not finite: status 2, zero additional torque",
                name(k, Type::Real),
                self.inputs[k as usize]
            )),
            None if m.mu <= 0.0 => {
                Some(format!("input mu = {} must be positive: status 2, zero additional torque", m.mu))
            }
            None => None,
        };
        let p = &self.params;
        let xi = |m: &Measurement| {
            stability_index(&p.vehicle, &p.tire, &p.stability, m.vx, m.ax, m.delta_f, m.mu, m.vy, m.yaw_rate)
                .map_or(-2.0, |i| i.xi)
        };
        self.out = match (self.controller.as_deref_mut(), warning.is_some()) {
            // None: not reached, initialization makes a controller for every mode.
            (_, true) | (None, _) => {
                Outputs { status: Status::InvalidInput.code() as i32, ..Outputs::default() }
            }
            (Some(c), false) => {
                let o = c.step(&m);
                let d = o.diag;
                Outputs {
                    torque_add: o.torque_add,
                    slip_ref: d.slip_ref.unwrap_or([0.0; 4]),
                    stability_index: d.stability_index.unwrap_or_else(|| xi(&m)),
                    yaw_rate_ref: d.yaw_rate_ref.unwrap_or(0.0),
                    upper_solve_time: d.upper_time.unwrap_or(0.0),
                    estimate: [0.0; 3],
                    understeer: d.understeer.unwrap_or(0.0),
                    status: d.status.code() as i32,
                }
            }
        };
        warning
    }

    /// One sample in measured mode: the sensors go to the estimator, which hands the controller
    /// its Vx, Vy and μ. A non-finite sensor is the estimator's to judge (status 2 and zero torque
    /// while it lasts, a sensor fault, status 4, once it has lasted `estimation.fault_time`).
    fn sample_measured(&mut self, t: f64) -> Option<String> {
        let m = self.measurement(t);
        let bad = vars::C_MEASURED_INPUTS.into_iter().find(|&k| !self.inputs[k as usize].is_finite());
        let warning = bad.map(|k| {
            format!(
                "input {} = {} is not finite: its last plausible value is used (status 5; a sensor \
                 fault, status 4, passive, if it lasts {} s)",
                name(k, Type::Real),
                self.inputs[k as usize],
                self.params.plausibility.fault_time
            )
        });
        let Some(c) = self.controller.as_deref_mut() else {
            // Not reached: initialization makes a controller for every mode in measured mode.
            self.out = Outputs { status: Status::InvalidInput.code() as i32, ..Outputs::default() };
            return warning;
        };
        let o = c.step(&m);
        let d = o.diag;
        let e = d.estimate.unwrap_or_default();
        let estimate = [e.vx, e.vy, e.mu];
        let status = d.status.code() as i32;
        self.out = if matches!(d.status, Status::InvalidInput | Status::SensorFault) {
            // Passive, or the safe mode's slip loops alone; the estimate outputs hold the
            // estimator's last.
            Outputs { torque_add: o.torque_add, estimate, status, ..Outputs::default() }
        } else {
            let p = &self.params;
            let seen = Measurement { vx: e.vx, vy: e.vy, mu: e.mu, ..m };
            let xi = || {
                stability_index(
                    &p.vehicle,
                    &p.tire,
                    &p.stability,
                    seen.vx,
                    seen.ax,
                    seen.delta_f,
                    seen.mu,
                    seen.vy,
                    seen.yaw_rate,
                )
                .map_or(-2.0, |i| i.xi)
            };
            Outputs {
                torque_add: o.torque_add,
                slip_ref: d.slip_ref.unwrap_or([0.0; 4]),
                stability_index: d.stability_index.unwrap_or_else(xi),
                yaw_rate_ref: d.yaw_rate_ref.unwrap_or(0.0),
                upper_solve_time: d.upper_time.unwrap_or(0.0),
                estimate,
                understeer: d.understeer.unwrap_or(0.0),
                status,
            }
        };
        warning
    }
}

/// Mode 0: no torque (`Off`), and the yaw-rate reference the FMU hands out, computed behind the
/// plausibility checks (and with measured inputs the estimator) like every controller's own:
/// on the values they pass on, never on a raw input. Fed the raw `delta_f`, one sample of 1e6
/// wound its filter up so that `yaw_rate_ref` sat at its bound μg/Vx for about 2 s (1e300: for
/// the rest of the run), and one non-finite sample made it NaN for good (tests/burst.rs).
struct OffReference {
    params: Params,
    reference: YawReference,
}

impl OffReference {
    fn new(p: &Params) -> Self {
        OffReference { params: *p, reference: YawReference::new(p.upper.ts) }
    }

    fn follow(&mut self, m: &Measurement) -> f64 {
        let p = &self.params;
        let bike = Bicycle::from_params(&p.vehicle, &p.tire, m.vx);
        self.reference.step(&bike, m.vx, m.mu, m.delta_f)
    }
}

impl Controller for OffReference {
    fn name(&self) -> &'static str {
        "off"
    }

    fn reset(&mut self) {
        self.reference = YawReference::new(self.params.upper.ts);
    }

    fn step(&mut self, m: &Measurement) -> Output {
        let mut o = Off.step(m);
        o.diag.yaw_rate_ref = Some(self.follow(m));
        o
    }

    /// The safe mode: the reference follows the car, and goes on from there (`restart`).
    fn idle(&mut self, m: &Measurement, _held: u16) -> [f64; 4] {
        if m.first_non_finite().is_none() && m.mu > 0.0 {
            self.follow(m);
        }
        [0.0; 4]
    }

    fn restart(&mut self) {}
}

impl Model for ControllerFmu {
    fn get_real(&self, vr: u32) -> Result<f64, String> {
        let o = &self.out;
        Ok(match vr {
            0..=11 => self.inputs[vr as usize],
            100..=103 => o.torque_add[(vr - 100) as usize],
            104..=107 => o.slip_ref[(vr - 104) as usize],
            108 => o.stability_index,
            109 => o.yaw_rate_ref,
            110 => o.upper_solve_time,
            111..=113 => o.estimate[(vr - vars::C_EST) as usize],
            vars::C_UNDERSTEER_OUT => o.understeer,
            _ => {
                let mut p = self.params;
                return real_param(&mut p, vr)
                    .map(|x| *x)
                    .ok_or_else(|| format!("no Real variable with value reference {vr}"));
            }
        })
    }

    fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        if (vr as usize) < vars::C_INPUT_COUNT {
            // Inputs may be anything; a non-finite one is answered with status 2 at the next sample.
            self.inputs[vr as usize] = value;
            self.ay_set |= vr == vars::C_AY;
            return Ok(());
        }
        let field = real_param(&mut self.params, vr)
            .ok_or_else(|| format!("no settable Real variable with value reference {vr}"))?;
        if !value.is_finite() {
            return Err(format!("parameter {} = {value} is not finite", name(vr, Type::Real)));
        }
        *field = value;
        self.set.push(vr);
        Ok(())
    }

    fn get_integer(&self, vr: u32) -> Result<i32, String> {
        Ok(match vr {
            vars::C_STATUS => self.out.status,
            vars::C_MODE => self.mode,
            vars::C_INPUTS => self.input_set,
            vars::C_ONLINE => self.online,
            vars::C_HORIZON_UPPER => self.params.upper.horizon as i32,
            vars::C_HORIZON_LOWER => self.params.lower.horizon as i32,
            _ => return Err(format!("no Integer variable with value reference {vr}")),
        })
    }

    fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), String> {
        let allowed = |name: &str| {
            vars::range(Kind::Controller, name).is_some_and(|(lo, hi)| (lo..=hi).contains(&(value as f64)))
        };
        match vr {
            vars::C_MODE if allowed("mode") => self.mode = value,
            vars::C_MODE => {
                return Err(format!(
                    "parameter mode = {value} is outside the allowed values 0 (off), 1 (fixed), 2 (adaptive), 3 (esc)"
                ))
            }
            vars::C_INPUTS if allowed("inputs") => self.input_set = value,
            vars::C_INPUTS => {
                return Err(format!(
                    "parameter inputs = {value} is outside the allowed values 0 (states: vx, vy and mu are inputs), 1 (measured: the FMU estimates them)"
                ))
            }
            vars::C_ONLINE if allowed("online") => self.online = value,
            vars::C_ONLINE => {
                return Err(format!(
                    "parameter online = {value} is outside the allowed values 0 (off), 1 (on), 2 (on unless a calibration is given)"
                ))
            }
            vars::C_HORIZON_UPPER => self.params.upper.horizon = value as f64,
            vars::C_HORIZON_LOWER => self.params.lower.horizon = value as f64,
            _ => return Err(format!("no settable Integer variable with value reference {vr}")),
        }
        self.set.push(vr);
        Ok(())
    }

    fn get_string(&self, vr: u32) -> Result<String, String> {
        match vr {
            vars::C_CONFIG => Ok(self.config_file.clone()),
            _ => Err(format!("no String variable with value reference {vr}")),
        }
    }

    fn set_string(&mut self, vr: u32, value: &str) -> Result<(), String> {
        match vr {
            vars::C_CONFIG => {
                self.config_file = value.to_string();
                Ok(())
            }
            _ => Err(format!("no String variable with value reference {vr}")),
        }
    }

    fn initialize(&mut self, start_time: f64) -> Result<Option<String>, String> {
        let mut p = if self.config_file.is_empty() {
            Params::default()
        } else {
            // The file format of `evsc params show` and `--params`; the sections the controller
            // does not use (road, plant) are read and validated but have no effect here.
            evsc_sim::params::load(Some(std::path::Path::new(&self.config_file)))
                .map_err(|e| format!("config_file: {e}"))?
                .core()
        };
        // The parameters set on the FMU override the file, unless left at their start values:
        // tools set every parameter, and the file must not be lost to the defaults.
        let d = Params::default();
        let (set, upper, lower) = (&self.params, self.params.upper.horizon, self.params.lower.horizon);
        for &vr in &self.set {
            match vr {
                vars::C_HORIZON_UPPER if upper != d.upper.horizon => p.upper.horizon = upper,
                vars::C_HORIZON_LOWER if lower != d.lower.horizon => p.lower.horizon = lower,
                vars::C_HORIZON_UPPER
                | vars::C_HORIZON_LOWER
                | vars::C_MODE
                | vars::C_INPUTS
                | vars::C_ONLINE => {}
                _ => {
                    let (mut from, mut start) = (*set, d);
                    if let (Some(dst), Some(src), Some(start)) =
                        (real_param(&mut p, vr), real_param(&mut from, vr), real_param(&mut start, vr))
                    {
                        if *src != *start {
                            *dst = *src;
                        }
                    }
                }
            }
        }
        // A calibration: a file that switched the adaptation off (as `evsc calibrate` writes), or
        // the understeer gradient set on the FMU.
        let calibrated = !p.online.enabled
            || (self.set.contains(&vars::C_UNDERSTEER)
                && self.params.upper.reference_understeer != d.upper.reference_understeer);
        p.online.enabled = match self.online {
            0 => false,
            1 => true,
            _ => !calibrated,
        };
        let warning = (!calibrated && self.mode != 0).then(|| {
            let source = if self.config_file.is_empty() { "the parameters" } else { "config_file" };
            let what = if self.mode == 3 {
                format!(
                    "esc's yaw-rate reference uses esc.understeer_gradient = {} rad/(m/s2), evsc's compact's, \
                     and does not adapt",
                    p.esc.understeer_gradient
                )
            } else if p.online.enabled {
                format!(
                    "the yaw-rate reference starts from understeer gradient {} rad/(m/s2), evsc's compact's, \
                     and adapts it and the axle cornering stiffnesses while driving",
                    p.upper.reference_understeer
                )
            } else {
                format!(
                    "the yaw-rate reference uses understeer gradient {} rad/(m/s2), evsc's compact's \
                     (online = 0: no adaptation)",
                    p.upper.reference_understeer
                )
            };
            format!(
                "running uncalibrated (no calibration in {source}): {what}. Give it your car's calibration \
                 (evsc calibrate LOG... --out car.toml) in config_file, or set understeer_gradient"
            )
        });
        // Measured inputs when `inputs` is set to 1 or, left at its start value 0, when the file
        // enables the estimator: `inputs` set away from its start value wins, as every parameter.
        let measured = self.input_set == 1 || p.estimation.enabled;
        p.estimation.enabled = measured;
        p.validate().map_err(|e| format!("invalid parameters: {e}"))?;
        self.params = p;
        self.measured = measured;
        self.input_set = measured as i32;
        // As `evsc_campaign::controllers::make` with `estimation.enabled`: behind the observer.
        // Behind the plausibility checks, as every controller (docs/reliability.md).
        fn on<C: Controller + 'static>(p: &Params, measured: bool, c: C) -> Box<dyn Controller> {
            if measured {
                Box::new(Plausible::new(p, Estimated::new(p, Observer::new(p), c), true))
            } else {
                Box::new(Plausible::new(p, c, false))
            }
        }
        let nmpc = |mode, name| {
            let upper = NewtonSolver::from_params(&p);
            on(
                &p,
                measured,
                Nmpc::new(&p, mode, name, upper, HingeNewton::default(), evsc_sim::runner::wall_clock),
            )
        };
        self.controller = Some(match self.mode {
            1 => nmpc(Mode::Fixed, "fixed"),
            2 => nmpc(Mode::Adaptive, "adaptive"),
            3 => on(&p, measured, Esc::new(&p)),
            _ => on(&p, measured, OffReference::new(&p)),
        });
        if let Some(c) = &mut self.controller {
            c.reset();
        }
        self.start = start_time;
        self.samples = 0;
        self.out = Outputs::default();
        Ok(warning)
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<Option<String>, String> {
        if !(h.is_finite() && h > 0.0 && t.is_finite()) {
            return Err(format!("communication step from t = {t} by h = {h}: h must be positive and finite"));
        }
        let ts = self.params.upper.ts;
        if h / ts > MAX_SAMPLES_PER_STEP {
            return Err(format!(
                "a communication step of {h} s holds more than {MAX_SAMPLES_PER_STEP} controller samples of Ts = {ts} s"
            ));
        }
        let mut warning = None;
        // Every sample time start + k Ts in [t, t + h), counted so that no drift accumulates.
        loop {
            let ts_k = self.start + self.samples as f64 * ts;
            if ts_k >= t + h - 1e-9 * ts {
                break;
            }
            if let Some(w) = self.sample(ts_k.max(t)) {
                warning = Some(w);
            }
            self.samples += 1;
        }
        Ok(warning)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;

    #[test]
    fn it_warns_once_when_uncalibrated_and_not_when_given_a_calibration() {
        // Uncalibrated: a warning, and the adaptation on.
        let mut c = ControllerFmu::new();
        let w = c.initialize(0.0).unwrap().expect("a warning");
        assert!(w.contains("uncalibrated") && w.contains("evsc calibrate"), "{w}");
        assert!(c.params.online.enabled);
        // The understeer gradient set: a calibration, adaptation off, no warning.
        let mut c = ControllerFmu::new();
        c.set_real(vars::C_UNDERSTEER, 0.003).unwrap();
        assert_eq!(c.initialize(0.0).unwrap(), None);
        assert!(!c.params.online.enabled);
        assert_eq!(c.params.upper.reference_understeer, 0.003);
        // online = 1 keeps adapting from the calibration; 0 switches it off and still warns.
        let mut c = ControllerFmu::new();
        c.set_real(vars::C_UNDERSTEER, 0.003).unwrap();
        c.set_integer(vars::C_ONLINE, 1).unwrap();
        assert_eq!(c.initialize(0.0).unwrap(), None);
        assert!(c.params.online.enabled);
        let mut c = ControllerFmu::new();
        c.set_integer(vars::C_ONLINE, 0).unwrap();
        assert!(c.initialize(0.0).unwrap().is_some_and(|w| w.contains("online = 0")));
        assert!(!c.params.online.enabled);
        // Out of range: refused with the allowed values.
        let e = ControllerFmu::new().set_integer(vars::C_ONLINE, 3).unwrap_err();
        assert!(e.contains("online = 3"), "{e}");
    }

    #[test]
    fn a_calibration_file_is_a_calibration() {
        let dir = std::env::temp_dir().join(format!("evsc-fmu-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("car.toml");
        std::fs::write(&f, "[upper]\nreference_understeer = 0.0031\n\n[online]\nenabled = false\n").unwrap();
        let mut c = ControllerFmu::new();
        c.set_string(vars::C_CONFIG, f.to_str().unwrap()).unwrap();
        let w = c.initialize(0.0);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(w.unwrap(), None);
        assert_eq!(c.params.upper.reference_understeer, 0.0031);
        assert!(!c.params.online.enabled);
    }
}
