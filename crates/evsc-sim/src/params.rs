//! The simulator's parameter file: the sections of `evsc-core`'s `Params` (`[vehicle]`, `[tire]`,
//! `[road]`, the controllers' sections; the controller's view of the car), plus `[plant]`, what
//! only the simulated vehicle has.

use crate::car::{Car, PlantVehicle};
use crate::magic_formula::Coefficients;
use evsc_core::params::{
    Adaptive, Esc, Estimation, Field, Lower, Online, ParamError, Params, Plausibility, Road, Stability, Tire,
    Upper, Vehicle,
};
use serde::{Deserialize, Serialize};

/// Plant-only parameters: the integration, what the controllers' models leave out (relaxation,
/// load-transfer lag and split, motor limit, air), and the plant's car ([`crate::car`]): its
/// `[plant.vehicle]` keys replace `[vehicle]`'s where set, its tires are the Magic Formula sets
/// `[plant.tire_front]` and `[plant.tire_rear]`, never `[tire]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Plant {
    /// Fixed integration step [s] (classic Runge–Kutta 4).
    pub step: f64,
    /// Longitudinal relaxation length of the tires [m].
    pub relaxation_long: f64,
    /// Lateral relaxation length of the tires [m].
    pub relaxation_lat: f64,
    /// Share of the lateral load transfer taken by the front axle (roll-stiffness distribution) [-].
    pub roll_stiffness_front: f64,
    /// Time constant of the load transfer's lag behind the accelerations (pitch and roll) [s].
    pub load_transfer_lag: f64,
    /// Peak torque of one in-wheel motor [N·m]; the total of driver demand and additional torque
    /// is clipped to it.
    pub motor_torque_max: f64,
    /// Air density [kg/m³].
    pub air_density: f64,
    /// The plant's car where it is not the declared `[vehicle]`.
    pub vehicle: PlantVehicle,
    /// Magic Formula set of the front tires.
    pub tire_front: Coefficients,
    /// Magic Formula set of the rear tires.
    pub tire_rear: Coefficients,
}

impl Default for Plant {
    fn default() -> Self {
        Plant {
            step: 0.0025,
            relaxation_long: 0.15,
            relaxation_lat: 0.6,
            roll_stiffness_front: 0.55,
            load_transfer_lag: 0.05,
            motor_torque_max: 1200.0,
            air_density: 1.204,
            vehicle: PlantVehicle::default(),
            tire_front: Coefficients::MXV8,
            tire_rear: Coefficients::MXV8,
        }
    }
}

impl Plant {
    pub fn fields(&self) -> [Field; 7] {
        [
            Field::new("plant.step", self.step, 1e-5, 0.01, "s"),
            Field::new("plant.relaxation_long", self.relaxation_long, 0.01, 2.0, "m"),
            Field::new("plant.relaxation_lat", self.relaxation_lat, 0.05, 3.0, "m"),
            Field::new("plant.roll_stiffness_front", self.roll_stiffness_front, 0.0, 1.0, "-"),
            Field::new("plant.load_transfer_lag", self.load_transfer_lag, 0.001, 1.0, "s"),
            Field::new("plant.motor_torque_max", self.motor_torque_max, 0.0, 10_000.0, "N·m"),
            Field::new("plant.air_density", self.air_density, 0.5, 2.0, "kg/m³"),
        ]
    }
}

/// Everything `evsc` commands read from `--params FILE`.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    pub vehicle: Vehicle,
    pub tire: Tire,
    pub road: Road,
    pub stability: Stability,
    pub adaptive: Adaptive,
    pub upper: Upper,
    pub lower: Lower,
    pub esc: Esc,
    pub estimation: Estimation,
    pub online: Online,
    pub plausibility: Plausibility,
    pub plant: Plant,
    /// What the car's sensors make of the plant's signals (off by default).
    pub sensors: crate::sensors::SensorParams,
}

impl SimParams {
    /// What this set runs uncalibrated that its results depend on: today the estimator that
    /// corrects no body roll (`estimation.roll_gradient` 0) on accelerometers that roll with the
    /// body (`sensors.roll_gradient` > 0), which reads every turn's lateral acceleration high by
    /// g·kφ (9 % at 0.0089 rad/(m/s²)), likewise no pitch (`pitch_gradient`; `evsc calibrate`
    /// does not fit it: the car's data), and the steering taken as read from a sensor with an
    /// offset (`steering_offset`; 0.5° at the handwheel is 2.7 % of a 0.3 g turn's steering at 80
    /// km/h). Empty when estimation or sensors are off. The commands
    /// that simulate print it (`evsc simulate`, `compare`, `sweep`, `campaign`, `robustness`,
    /// `do-no-harm`).
    pub fn calibration_warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.estimation.enabled && self.sensors.enabled {
            // `evsc calibrate` fits the roll gradient; the pitch gradient is the car's data.
            for (what, est, body, source) in [
                (
                    "roll",
                    self.estimation.roll_gradient,
                    self.sensors.roll_gradient,
                    "the car's calibration (evsc calibrate)",
                ),
                (
                    "pitch",
                    self.estimation.pitch_gradient,
                    self.sensors.pitch_gradient,
                    "the car's pitch gradient",
                ),
            ] {
                if est == 0.0 && body > 0.0 {
                    w.push(format!(
                        "the estimator corrects no body {what} (estimation.{what}_gradient = 0) while the car's \
                         accelerometers {what} with the body (sensors.{what}_gradient = {body} rad/(m/s²)): \
                         give estimation.{what}_gradient {source}, or run --params realistic"
                    ));
                }
            }
            if self.estimation.steering_offset == 0.0 && self.sensors.steering_offset != 0.0 {
                w.push(format!(
                    "the estimator takes the steering as read (estimation.steering_offset = 0) while the car's \
                     steering sensor is off by {} rad at the road wheels (sensors.steering_offset / \
                     vehicle.steering_ratio): give estimation.steering_offset the car's calibration (evsc \
                     calibrate), or run --params realistic",
                    self.sensors.steering_offset / self.vehicle.steering_ratio
                ));
            }
        }
        w
    }

    /// The controller-side part.
    pub fn core(&self) -> Params {
        Params {
            vehicle: self.vehicle,
            tire: self.tire,
            road: self.road,
            stability: self.stability,
            adaptive: self.adaptive,
            upper: self.upper,
            lower: self.lower,
            esc: self.esc,
            estimation: self.estimation,
            online: self.online,
            plausibility: self.plausibility,
        }
    }

    /// The car the plant simulates: `[plant.vehicle]` over `[vehicle]`, with the plant's tires.
    pub fn car(&self) -> Car {
        Car::resolve(&self.vehicle, &self.plant.vehicle, self.plant.tire_front, self.plant.tire_rear)
    }

    /// This set with the plant's car as its `[vehicle]` (`[plant.vehicle]` folded in, a rear track
    /// of its own kept): the view of a plant on its own, whose car parameters are the plant's.
    pub fn plant_view(&self) -> SimParams {
        let mut p = *self;
        p.vehicle = self.car().vehicle;
        p.plant.vehicle =
            PlantVehicle { track_rear: self.plant.vehicle.track_rear, ..PlantVehicle::default() };
        p
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.core().validate()?;
        for f in self.plant.fields() {
            f.check()?;
        }
        crate::car::validate(
            &self.vehicle,
            &self.plant.vehicle,
            &self.plant.tire_front,
            &self.plant.tire_rear,
        )?;
        self.sensors.validate()
    }
}

impl evsc_config::Validate for SimParams {
    fn validate(&self) -> Result<(), ParamError> {
        SimParams::validate(self)
    }
}

/// Why a scenario cannot be run with a parameter set.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum RunCheckError {
    /// A value of the scenario or of the parameter set is refused on its own.
    #[error("{0}")]
    Param(ParamError),
    /// The controllers run (predict, filter the yaw reference, integrate) at `upper.ts`, while the
    /// runner calls them every `control_period`: the two must be the same.
    #[error(
        "scenario control_period = {control_period} s differs from the parameter set's upper.ts = \
         {upper_ts} s; the controller runs at upper.ts"
    )]
    Period { control_period: f64, upper_ts: f64 },
}

/// Checks that `scenario` can be run with `params`: each valid on its own, and the scenario's
/// control period equal to the controllers' `upper.ts` (to 1e-9 relative). Every entry point that
/// runs a scenario with a parameter set calls it before anything runs.
pub fn check_run(scenario: &crate::scenario::Scenario, params: &SimParams) -> Result<(), RunCheckError> {
    scenario.validate().map_err(RunCheckError::Param)?;
    params.validate().map_err(RunCheckError::Param)?;
    let (control_period, upper_ts) = (scenario.control_period, params.upper.ts);
    if (control_period - upper_ts).abs() > 1e-9 * upper_ts {
        return Err(RunCheckError::Period { control_period, upper_ts });
    }
    Ok(())
}

/// Built-in parameter sets, by name. The cars ([`CARS`]): `compact` (the default car, today's
/// defaults), `suv`, `van`, `sports`, each declared to the controllers and simulated by the plant
/// (sources in `docs/parameters.md`, "Cars"); `paper`, the paper's controller exactly (every
/// departure of the defaults switched back); `realistic`, the car's sensors on and the controllers
/// on the estimator's states.
pub const BUILTIN: &[(&str, &str)] = &[
    ("compact", include_str!("../params/compact.toml")),
    ("suv", include_str!("../params/suv.toml")),
    ("van", include_str!("../params/van.toml")),
    ("sports", include_str!("../params/sports.toml")),
    ("paper", include_str!("../params/paper.toml")),
    ("realistic", include_str!("../params/realistic.toml")),
];

/// The built-in cars, in the order a campaign over cars runs them.
pub const CARS: &[&str] = &["compact", "suv", "van", "sports"];

/// A built-in parameter set by name.
pub fn builtin(name: &str) -> Option<SimParams> {
    let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name)?;
    Some(
        evsc_config::from_toml_str(text, &format!("built-in parameter set {name}"))
            .expect("built-in sets are valid"),
    )
}

/// The built-in sets' names, comma-separated, for messages.
pub fn builtin_names() -> String {
    BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// Loads the parameter file over the defaults, or the defaults when `path` is `None`. A path that
/// names no file but a built-in set ([`BUILTIN`]) loads that set; a file of that name wins. A bare
/// name (no folder) that is neither is refused with the built-in names.
pub fn load(path: Option<&std::path::Path>) -> Result<SimParams, evsc_config::ConfigError> {
    let Some(p) = path else { return Ok(SimParams::default()) };
    // A bare name (no folder, no extension) is a built-in set unless a regular file of that name
    // is here: a folder called `paper` does not hide the built-in.
    let bare = p.components().count() == 1 && p.extension().is_none();
    if p.is_file() || !bare {
        return load_file(p, 0);
    }
    match p.to_str().and_then(builtin) {
        Some(set) => Ok(set),
        None if !p.exists() => Err(evsc_config::ConfigError::Refused {
            path: p.to_path_buf(),
            reason: format!("no such file, and no built-in parameter set of that name ({})", builtin_names()),
        }),
        None => load_file(p, 0),
    }
}

/// Longest chain of files that name each other as `base`.
pub const MAX_BASE_DEPTH: usize = 8;

fn load_file(path: &std::path::Path, depth: usize) -> Result<SimParams, evsc_config::ConfigError> {
    let text = evsc_config::read_text(path)?;
    load_text(&text, path, depth)
}

/// A parameter file's text, read as if it were the file at `path` (its `base` is found beside it).
pub fn load_str(text: &str, path: &std::path::Path) -> Result<SimParams, evsc_config::ConfigError> {
    load_text(text, path, 0)
}

/// A file may start with `base = "NAME|FILE"`: its keys then amend that set (a built-in name, or a
/// file relative to this one) instead of the defaults. `evsc calibrate` writes such files.
fn load_text(
    text: &str,
    path: &std::path::Path,
    depth: usize,
) -> Result<SimParams, evsc_config::ConfigError> {
    use evsc_config::ConfigError;
    let origin = path.display().to_string();
    let refused = |reason: String| ConfigError::Refused { path: path.to_path_buf(), reason };
    let Some((base, own)) = split_base(text).map_err(refused)? else {
        return evsc_config::from_toml_str(text, &origin);
    };
    if depth >= MAX_BASE_DEPTH {
        return Err(refused(format!(
            "more than {MAX_BASE_DEPTH} files name each other as `base` (a cycle?)"
        )));
    }
    let beside = path.parent().unwrap_or(std::path::Path::new("")).join(&base);
    let base_set = if beside.exists() {
        load_file(&beside, depth + 1)?
    } else {
        builtin(&base).ok_or_else(|| {
            refused(format!(
                "base = \"{base}\" is neither a file beside this one nor a built-in parameter set ({})",
                builtin_names()
            ))
        })?
    };
    // The file's own keys on their own first: an unknown key or a wrong value is reported at its line.
    if let Err(e) = evsc_config::from_toml_str::<SimParams>(&own, &origin) {
        if matches!(e, ConfigError::Syntax { .. }) {
            return Err(e);
        }
    }
    let mut table = toml::Table::try_from(base_set).map_err(|e| refused(e.to_string()))?;
    let own: toml::Table = toml::from_str(&own).map_err(|e| refused(e.to_string()))?;
    merge(&mut table, own);
    let merged = toml::to_string(&table).map_err(|e| refused(e.to_string()))?;
    evsc_config::from_toml_str(&merged, &origin)
}

/// `Some((base, text with the base line blanked))` when the file names a base.
fn split_base(text: &str) -> Result<Option<(String, String)>, String> {
    let Ok(table) = toml::from_str::<toml::Table>(text) else { return Ok(None) };
    let Some(value) = table.get("base") else { return Ok(None) };
    let Some(base) = value.as_str() else {
        return Err(format!("base = {value} must be a string: a built-in set's name or a file"));
    };
    // The key sits before the first table header; blank its line so that the others keep theirs.
    let mut lines: Vec<&str> = text.lines().collect();
    let at = lines
        .iter()
        .take_while(|l| !l.trim_start().starts_with('['))
        .position(|l| l.trim_start().strip_prefix("base").is_some_and(|r| r.trim_start().starts_with('=')))
        .ok_or("base must be written on one line of its own, before the first [section]")?;
    lines[at] = "";
    Ok(Some((base.to_string(), lines.join("\n"))))
}

/// Deep merge: `over`'s values replace `into`'s, tables merge key by key.
fn merge(into: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_documented() {
        let p = SimParams::default();
        let text = evsc_config::to_toml(&p);
        let back: SimParams = evsc_config::from_toml_str(&text, "t").unwrap();
        assert_eq!(back, p);
        let doc = include_str!("../../../docs/parameters.md");
        for f in p.plant.fields() {
            let key = f.key.split_once('.').unwrap().1;
            assert!(doc.contains(&format!("| `{key}` |")), "docs/parameters.md lacks {}", f.key);
        }
        let table: toml::Table = toml::from_str(&text).unwrap();
        let plant = table["plant"].as_table().unwrap();
        assert_eq!(plant.values().filter(|v| !v.is_table()).count(), p.plant.fields().len());
        for key in [
            "| `vehicle.track_rear` |",
            "`[plant.vehicle]`",
            "`[plant.tire_front]`",
            "`[plant.tire_rear]`",
            "| `a` |",
            "| `b` |",
            "| `scale_mu_y` |",
            "| `scale_mu_x` |",
            "| `scale_stiffness_y` |",
            "| `scale_stiffness_x` |",
        ] {
            assert!(doc.contains(key), "docs/parameters.md lacks {key}");
        }
    }

    #[test]
    fn the_control_period_must_be_the_controllers_period() {
        let mut s = crate::scenario::Scenario::builtin("dlc-decel").unwrap();
        let p = SimParams::default();
        check_run(&s, &p).unwrap();
        s.control_period = 0.02;
        assert_eq!(
            check_run(&s, &p).unwrap_err().to_string(),
            "scenario control_period = 0.02 s differs from the parameter set's upper.ts = 0.01 s; the \
             controller runs at upper.ts"
        );
        s.control_period = 0.0;
        assert!(check_run(&s, &p).unwrap_err().to_string().starts_with("control_period = 0 is outside"));
    }

    #[test]
    fn the_paper_set_switches_every_departure_back() {
        let p = builtin("paper").unwrap();
        assert_eq!(load(Some(std::path::Path::new("paper"))).unwrap(), p);
        let d = SimParams::default();
        assert!(d.upper.reference_understeer > 0.0 && d.upper.vy_reference);
        assert_eq!((p.upper.reference_understeer, p.upper.vy_reference), (0.0, false));
        assert_eq!(
            (p.adaptive.beta_gate_low, p.adaptive.beta_gate_high, p.adaptive.beta_gate_floor),
            (0.0, 0.0, 0.0)
        );
        assert!(p.adaptive.tighten_unloaded && !p.lower.slip_control);
        assert_eq!((p.lower.vx_active, p.lower.vx_full, p.lower.gamma_t), (5.0, 5.0, 1.0));
        assert!(d.online.enabled && !p.online.enabled);
        // Everything else is the default.
        let mut q = p;
        q.upper = d.upper;
        q.adaptive = d.adaptive;
        q.lower = d.lower;
        q.online = d.online;
        assert_eq!(q, d);
        assert!(builtin("nonesuch").is_none());
        assert!(load(Some(std::path::Path::new("nonesuch.toml"))).is_err());
        let e = load(Some(std::path::Path::new("nonesuch"))).unwrap_err().to_string();
        assert_eq!(
            e,
            "cannot read nonesuch: no such file, and no built-in parameter set of that name (compact, suv, \
             van, sports, paper, realistic)"
        );
    }

    #[test]
    fn an_estimator_without_the_bodys_roll_on_rolling_sensors_is_warned_of() {
        let mut p = SimParams::default();
        assert!(p.calibration_warnings().is_empty(), "true states: nothing to calibrate");
        p.sensors.enabled = true;
        p.estimation.enabled = true;
        let w = p.calibration_warnings();
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w[0].contains("estimation.roll_gradient = 0") && w[0].contains("evsc calibrate"), "{w:?}");
        assert!(w[1].contains("estimation.pitch_gradient = 0"), "{w:?}");
        assert!(w[2].contains("estimation.steering_offset = 0") && w[2].contains("evsc calibrate"), "{w:?}");
        assert!(builtin("realistic").unwrap().calibration_warnings().is_empty());
        p.estimation.roll_gradient = p.sensors.roll_gradient;
        p.estimation.steering_offset = 1e-3;
        assert_eq!(p.calibration_warnings().len(), 1, "the pitch's left");
        p.estimation.pitch_gradient = p.sensors.pitch_gradient;
        assert!(p.calibration_warnings().is_empty());
        p.estimation.enabled = false;
        p.estimation.roll_gradient = 0.0;
        assert!(p.calibration_warnings().is_empty(), "no estimator, nothing to correct");
    }

    #[test]
    fn the_realistic_set_turns_sensors_and_estimation_on_and_matches_the_body() {
        let p = builtin("realistic").unwrap();
        assert!(p.sensors.enabled && p.estimation.enabled);
        // The estimator corrects for the roll and pitch the accelerometers see.
        assert_eq!(p.estimation.roll_gradient, p.sensors.roll_gradient);
        assert_eq!(p.estimation.pitch_gradient, p.sensors.pitch_gradient);
        // And the steering sensor's offset, at the road wheels.
        let offset = p.sensors.steering_offset / p.vehicle.steering_ratio;
        assert!((p.estimation.steering_offset - offset).abs() < 1e-15, "{}", p.estimation.steering_offset);
        let mut q = p;
        q.sensors = SimParams::default().sensors;
        q.estimation = SimParams::default().estimation;
        assert_eq!(q, SimParams::default(), "realistic changes only [sensors] and [estimation]");
    }

    #[test]
    fn plant_values_are_checked() {
        let e = evsc_config::from_toml_str::<SimParams>("[plant]\nstep = 0.5\n", "p.toml").unwrap_err();
        assert_eq!(e.to_string(), "p.toml: plant.step = 0.5 is outside the allowed range [0.00001, 0.01] s");
    }

    #[test]
    fn the_cars_are_what_their_sources_say() {
        assert_eq!(builtin("compact").unwrap(), SimParams::default());
        for name in CARS {
            let p = builtin(name).unwrap();
            let car = p.car();
            // Declared to the controllers: the plant is the declared car but for what [vehicle]
            // cannot hold (the SUV's two tracks).
            assert_eq!(car.vehicle.mass, p.vehicle.mass, "{name}");
            assert!((car.vehicle.track + car.track_rear - 2.0 * p.vehicle.track).abs() < 1e-12, "{name}");
            // Only the car's parts differ from the compact.
            let mut q = p;
            (q.vehicle, q.plant.vehicle, q.plant.tire_front, q.plant.tire_rear) = {
                let d = SimParams::default();
                (d.vehicle, d.plant.vehicle, d.plant.tire_front, d.plant.tire_rear)
            };
            assert_eq!(q, SimParams::default(), "{name} changes only the car");
        }
        let k = |n: &str| builtin(n).unwrap().car().understeer_gradient();
        let (compact, suv, van, sports) = (k("compact"), k("suv"), k("van"), k("sports"));
        // The van understeers most, the sports car least (but it does understeer).
        assert!(van > 2.0 * compact && van > suv, "van {van}, compact {compact}, suv {suv}");
        assert!(sports > 0.0 && sports < compact && sports < suv, "sports {sports}");
        let v = |n: &str| builtin(n).unwrap().vehicle;
        assert!(v("van").mass > 2400.0 && v("van").cg_height > 0.75 && v("van").wheelbase() > 3.4);
        assert!(v("suv").mass > v("compact").mass && (0.6..0.75).contains(&v("suv").cg_height));
        assert!(v("sports").lr < v("sports").lf, "rear-biased: the CG nearer the rear axle");
        let grip = |n: &str| builtin(n).unwrap().plant.tire_rear.scale_mu_y;
        assert!(grip("sports") > grip("compact") && grip("sports") >= grip("suv"));
    }
}
