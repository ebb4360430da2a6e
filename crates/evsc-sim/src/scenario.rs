//! Maneuvers as TOML files. The built-in ones live in `crates/evsc-sim/scenarios/` and are embedded
//! in the binary; any file of the same form can be run instead. The types of all its sections live
//! here, `[speed]` and `[driver]` included (the driver's models re-export them from `driver`).

use crate::course::CourseSpec;
use crate::road::Road;
use evsc_core::params::{Field, ParamError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which way a sine with dwell steers first (`steering.first`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Counter-clockwise (to the left, positive handwheel) first.
    #[default]
    Left,
    /// Clockwise (to the right) first.
    Right,
}

impl Direction {
    /// +1 for left, −1 for right: the sign of the first steer.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Left => 1.0,
            Direction::Right => -1.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Direction::Left => "left",
            Direction::Right => "right",
        }
    }
}

/// Open-loop or driver steering (`[steering]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Steering {
    /// The path-following driver on the course's reference line.
    Driver,
    /// FMVSS 126 sine with dwell: `frequency` [Hz], `dwell` [s] at the second peak, starting at
    /// `t_start` [s], to the `first` side first (left by default). The amplitude is `amplitude_a`
    /// (6.5 by default) times A, capped at 270°, unless `amplitude_deg` is given. A is `a_deg`
    /// when given, else the handwheel angle giving 0.3 g in the standard's slowly increasing steer
    /// ([`crate::runner::slowly_increasing_steer`]).
    SineDwell {
        #[serde(default = "sine_frequency")]
        frequency: f64,
        #[serde(default = "sine_dwell")]
        dwell: f64,
        t_start: f64,
        #[serde(default)]
        first: Direction,
        #[serde(default)]
        amplitude_a: Option<f64>,
        #[serde(default)]
        amplitude_deg: Option<f64>,
        #[serde(default)]
        a_deg: Option<f64>,
    },
    /// Step of the handwheel at `rate_degps` from `t_start` (ISO 7401) to `angle_deg`, or to the
    /// angle that gives a steady lateral acceleration of `ay_g` [g] (positive: left) for the
    /// uncontrolled car at the scenario's speed and road. Exactly one of the two.
    Step {
        #[serde(default)]
        angle_deg: Option<f64>,
        #[serde(default)]
        ay_g: Option<f64>,
        rate_degps: f64,
        t_start: f64,
    },
    /// Steering turned in at `rate_degps` from `t_steer` and then held (ISO 7975 braking in a
    /// turn): at `angle_deg`, or at the angle giving a steady circle of `radius_m` (positive:
    /// left) at the initial speed for the uncontrolled car. Exactly one of the two.
    Hold {
        #[serde(default)]
        radius_m: Option<f64>,
        #[serde(default)]
        angle_deg: Option<f64>,
        #[serde(default = "hold_rate")]
        rate_degps: f64,
        #[serde(default)]
        t_steer: f64,
    },
    /// Sine sweep of the handwheel (ISO 7401's frequency response, ISO 13674): `amplitude_deg`
    /// from `t_start` [s], the frequency rising linearly from `f_start` to `f_end` [Hz] over
    /// `length` [s], then straight. Excites the yaw response over the band the calibration needs.
    Sweep { amplitude_deg: f64, f_start: f64, f_end: f64, length: f64, t_start: f64 },
}

fn hold_rate() -> f64 {
    50.0
}

fn sine_frequency() -> f64 {
    0.7
}

fn sine_dwell() -> f64 {
    0.5
}

/// How the driver's torque demand is set (`[speed]` in a scenario file).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpeedMode {
    /// Follow the speed profile.
    Track,
    /// Hold the initial speed until `t_start` (or until the CG reaches `release_x`), then
    /// release (Td = 0).
    Coast,
    /// Hold the initial speed until `t_start`, then ask every motor for its full torque
    /// (`plant.motor_torque_max`); the run ends at `limit_kmh`.
    Full,
}

/// Speed profile: hold `initial_kmh`, then from `t_start` change speed at `ax` until `limit_kmh`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedProfile {
    pub initial_kmh: f64,
    #[serde(default = "track")]
    pub mode: SpeedMode,
    #[serde(default)]
    pub t_start: f64,
    /// Acceleration after `t_start` [m/s²].
    #[serde(default)]
    pub ax: f64,
    /// Speed at which the acceleration phase ends (a floor when braking, a ceiling when
    /// accelerating) [km/h].
    #[serde(default)]
    pub limit_kmh: Option<f64>,
    /// Coasting only: the pedal is released when the CG reaches this X [m] (a course's entry
    /// gate), in place of `t_start`.
    #[serde(default)]
    pub release_x: Option<f64>,
}

fn track() -> SpeedMode {
    SpeedMode::Track
}

impl SpeedProfile {
    /// Reference speed [m/s] and acceleration [m/s²] at time t.
    pub fn reference(&self, t: f64) -> (f64, f64) {
        let v0 = self.initial_kmh / 3.6;
        if t < self.t_start || self.ax == 0.0 {
            return (v0, 0.0);
        }
        let v = v0 + self.ax * (t - self.t_start);
        match self.limit_kmh.map(|k| k / 3.6) {
            Some(lim) if (self.ax < 0.0 && v <= lim) || (self.ax > 0.0 && v >= lim) => (lim, 0.0),
            _ if v <= 0.0 => (0.0, 0.0),
            _ => (v, self.ax),
        }
    }
}

/// Steering-driver parameters (`[driver]` in a scenario file).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriverParams {
    /// Preview time [s].
    pub preview_time: f64,
    /// Shortest preview distance [m].
    pub preview_min: f64,
    /// Reaction delay [s].
    pub delay: f64,
    /// Neuromuscular time constant [s].
    pub lag: f64,
    /// Understeer gradient of the driver's internal model [rad/(m/s²)].
    pub understeer_gradient: f64,
    /// Handwheel angle limit [deg].
    pub max_angle_deg: f64,
    /// Handwheel rate limit [deg/s].
    pub max_rate_degps: f64,
}

impl Default for DriverParams {
    fn default() -> Self {
        DriverParams {
            preview_time: 0.5,
            preview_min: 6.0,
            delay: 0.12,
            lag: 0.1,
            understeer_gradient: 0.002,
            max_angle_deg: 540.0,
            max_rate_degps: 1000.0,
        }
    }
}

impl DriverParams {
    pub fn fields(&self) -> [evsc_core::params::Field; 7] {
        use evsc_core::params::Field;
        [
            Field::new("driver.preview_time", self.preview_time, 0.1, 5.0, "s"),
            Field::new("driver.preview_min", self.preview_min, 0.5, 50.0, "m"),
            Field::new("driver.delay", self.delay, 0.0, 1.0, "s"),
            Field::new("driver.lag", self.lag, 0.0, 1.0, "s"),
            Field::new("driver.understeer_gradient", self.understeer_gradient, -0.05, 0.05, "rad/(m/s²)"),
            Field::new("driver.max_angle_deg", self.max_angle_deg, 1.0, 1080.0, "deg"),
            Field::new("driver.max_rate_degps", self.max_rate_degps, 1.0, 5000.0, "deg/s"),
        ]
    }
}

/// A maneuver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Nominal simulated time [s]. A maneuver not done by then goes on (lane change: until the
    /// car has passed the course; braking without a floor: until standstill; acceleration to a
    /// speed: until it is reached), up to `max_duration`.
    pub duration: f64,
    /// Longest simulated time [s] (default 60 s, at least `duration`).
    #[serde(default = "max_duration")]
    pub max_duration: f64,
    /// Control period of the controller and the driver [s].
    #[serde(default = "control_period")]
    pub control_period: f64,
    /// The run ends early below this speed [km/h].
    #[serde(default = "stop_kmh")]
    pub stop_kmh: f64,
    pub road: Road,
    pub speed: SpeedProfile,
    pub steering: Steering,
    #[serde(default = "straight")]
    pub course: CourseSpec,
    #[serde(default)]
    pub driver: DriverParams,
}

fn max_duration() -> f64 {
    60.0
}

fn control_period() -> f64 {
    0.01
}

fn stop_kmh() -> f64 {
    3.0
}

fn straight() -> CourseSpec {
    CourseSpec::Straight
}

/// Most control periods a scenario may last, `max_duration / control_period`: a run logs one
/// sample (about 0.5 kB) per period and keeps the log in memory, so this bounds a run's log near
/// 0.5 GB. At the default 10 ms period it allows 10 000 s, more than `max_duration` ever can be.
pub const MAX_SAMPLES: usize = 1_000_000;

/// The built-in scenarios: (name, TOML text).
pub const BUILTIN: [(&str, &str); 9] = [
    ("dlc-decel", include_str!("../scenarios/dlc-decel.toml")),
    ("dlc-accel", include_str!("../scenarios/dlc-accel.toml")),
    ("sine-dwell", include_str!("../scenarios/sine-dwell.toml")),
    ("step-steer", include_str!("../scenarios/step-steer.toml")),
    ("mu-split-braking", include_str!("../scenarios/mu-split-braking.toml")),
    ("iso3888-1", include_str!("../scenarios/iso3888-1.toml")),
    ("iso3888-2", include_str!("../scenarios/iso3888-2.toml")),
    ("braking-in-turn", include_str!("../scenarios/braking-in-turn.toml")),
    ("mu-split-accel", include_str!("../scenarios/mu-split-accel.toml")),
];

impl Scenario {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let mut fields = vec![
            Field::new("duration", self.duration, 0.1, 600.0, "s"),
            Field::new("max_duration", self.max_duration, 0.1, 3600.0, "s"),
            Field::new("control_period", self.control_period, 1e-4, 0.1, "s"),
            Field::new("stop_kmh", self.stop_kmh, 0.0, 100.0, "km/h"),
            Field::new("speed.initial_kmh", self.speed.initial_kmh, 1.0, 250.0, "km/h"),
            Field::new("speed.t_start", self.speed.t_start, 0.0, 600.0, "s"),
            Field::new("speed.ax", self.speed.ax, -12.0, 12.0, "m/s²"),
        ];
        if let Some(l) = self.speed.limit_kmh {
            fields.push(Field::new("speed.limit_kmh", l, 0.0, 250.0, "km/h"));
        }
        if let Some(x) = self.speed.release_x {
            fields.push(Field::new("speed.release_x", x, -1e5, 1e5, "m"));
        }
        let (lo, hi) = evsc_core::params::MU_RANGE;
        match &self.road {
            Road::Uniform { mu } => fields.push(Field::new("road.mu", *mu, lo, hi, "-")),
            Road::Split { mu_left, mu_right, y_split } => {
                fields.push(Field::new("road.mu_left", *mu_left, lo, hi, "-"));
                fields.push(Field::new("road.mu_right", *mu_right, lo, hi, "-"));
                fields.push(Field::new("road.y_split", *y_split, -100.0, 100.0, "m"));
            }
            Road::Patches { mu, patches } => {
                fields.push(Field::new("road.mu", *mu, lo, hi, "-"));
                for p in patches {
                    fields.push(Field::new("road.patches.mu", p.mu, lo, hi, "-"));
                    fields.push(Field::new("road.patches.x_from", p.x_from, -1e6, 1e6, "m"));
                    fields.push(Field::new("road.patches.x_to", p.x_to, p.x_from, 1e6, "m"));
                }
            }
        }
        let one_of = |key: &'static str, a: Option<f64>, b: Option<f64>, rule: &'static str| match (a, b) {
            (Some(_), None) | (None, Some(_)) => Ok(()),
            _ => Err(ParamError::Relation { key, value: a.or(b).unwrap_or(f64::NAN), rule }),
        };
        match self.steering {
            Steering::Driver => {}
            Steering::SineDwell { frequency, dwell, t_start, amplitude_a, amplitude_deg, a_deg, .. } => {
                fields.push(Field::new("steering.frequency", frequency, 0.05, 5.0, "Hz"));
                fields.push(Field::new("steering.dwell", dwell, 0.0, 5.0, "s"));
                fields.push(Field::new("steering.t_start", t_start, 0.0, 600.0, "s"));
                if let Some(a) = amplitude_a {
                    fields.push(Field::new("steering.amplitude_a", a, 0.1, 20.0, "-"));
                }
                if let Some(a) = amplitude_deg {
                    fields.push(Field::new("steering.amplitude_deg", a, 1.0, 1080.0, "deg"));
                }
                if let Some(a) = a_deg {
                    fields.push(Field::new("steering.a_deg", a, 0.5, 360.0, "deg"));
                }
            }
            Steering::Step { angle_deg, ay_g, rate_degps, t_start } => {
                one_of(
                    "steering.angle_deg",
                    angle_deg,
                    ay_g,
                    "give exactly one of steering.angle_deg and steering.ay_g",
                )?;
                if let Some(a) = angle_deg {
                    fields.push(Field::new("steering.angle_deg", a, -1080.0, 1080.0, "deg"));
                }
                if let Some(a) = ay_g {
                    fields.push(Field::new("steering.ay_g", a, -1.5, 1.5, "g"));
                    if a.abs() < 0.01 {
                        return Err(ParamError::Relation {
                            key: "steering.ay_g",
                            value: a,
                            rule: "must be at least 0.01 g in magnitude",
                        });
                    }
                }
                fields.push(Field::new("steering.rate_degps", rate_degps, 1.0, 5000.0, "deg/s"));
                fields.push(Field::new("steering.t_start", t_start, 0.0, 600.0, "s"));
            }
            Steering::Hold { radius_m, angle_deg, rate_degps, t_steer } => {
                one_of(
                    "steering.radius_m",
                    radius_m,
                    angle_deg,
                    "give exactly one of steering.radius_m and steering.angle_deg",
                )?;
                if let Some(r) = radius_m {
                    fields.push(Field::new("steering.radius_m", r.abs(), 10.0, 10_000.0, "m"));
                }
                if let Some(a) = angle_deg {
                    fields.push(Field::new("steering.angle_deg", a, -1080.0, 1080.0, "deg"));
                }
                fields.push(Field::new("steering.rate_degps", rate_degps, 1.0, 5000.0, "deg/s"));
                fields.push(Field::new("steering.t_steer", t_steer, 0.0, 600.0, "s"));
            }
            Steering::Sweep { amplitude_deg, f_start, f_end, length, t_start } => {
                fields.push(Field::new("steering.amplitude_deg", amplitude_deg, 0.1, 1080.0, "deg"));
                fields.push(Field::new("steering.f_start", f_start, 0.01, 10.0, "Hz"));
                fields.push(Field::new("steering.f_end", f_end, 0.01, 10.0, "Hz"));
                fields.push(Field::new("steering.length", length, 0.1, 600.0, "s"));
                fields.push(Field::new("steering.t_start", t_start, 0.0, 600.0, "s"));
            }
        }
        match self.course {
            CourseSpec::Straight => {}
            CourseSpec::Iso3888_1 { start_x, offset, lead, .. } => {
                fields.push(Field::new("course.start_x", start_x, 0.0, 1e5, "m"));
                fields.push(Field::new("course.offset", offset, -20.0, 20.0, "m"));
                fields.push(Field::new("course.lead", lead, 0.0, 12.0, "m"));
            }
            CourseSpec::Iso3888_2 { start_x, turn_in, arrive } => {
                fields.push(Field::new("course.start_x", start_x, 0.0, 1e5, "m"));
                fields.push(Field::new("course.turn_in", turn_in, -5.0, 10.0, "m"));
                fields.push(Field::new("course.arrive", arrive, -10.0, 5.0, "m"));
            }
        }
        fields.extend(self.driver.fields());
        for f in &fields {
            f.check()?;
        }
        // A relation, not a range: the message names `duration`, which may be the value at fault.
        if self.max_duration < self.duration {
            return Err(ParamError::Relation {
                key: "max_duration",
                value: self.max_duration,
                rule: "must be at least duration",
            });
        }
        if self.max_duration / self.control_period > MAX_SAMPLES as f64 {
            return Err(ParamError::Relation {
                key: "max_duration",
                value: self.max_duration,
                rule: "is more than 1000000 periods of control_period (one logged sample each); \
                       lower max_duration or raise control_period",
            });
        }
        if self.speed.mode != SpeedMode::Track && self.speed.ax != 0.0 {
            return Err(ParamError::Relation {
                key: "speed.ax",
                value: self.speed.ax,
                rule: "must be 0 unless speed.mode is \"track\"",
            });
        }
        if let Some(x) = self.speed.release_x {
            if self.speed.mode != SpeedMode::Coast {
                return Err(ParamError::Relation {
                    key: "speed.release_x",
                    value: x,
                    rule: "is only for speed.mode = \"coast\"",
                });
            }
            if self.speed.t_start != 0.0 {
                return Err(ParamError::Relation {
                    key: "speed.t_start",
                    value: self.speed.t_start,
                    rule: "must be 0 when speed.release_x is given (the release is at X, not at a time)",
                });
            }
        }
        if self.speed.mode == SpeedMode::Full {
            match self.speed.limit_kmh {
                Some(l) if l > self.speed.initial_kmh => {}
                l => {
                    return Err(ParamError::Relation {
                        key: "speed.limit_kmh",
                        value: l.unwrap_or(f64::NAN),
                        rule: "must be given and above speed.initial_kmh when speed.mode is \"full\"",
                    })
                }
            }
        }
        Ok(())
    }

    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Scenario> {
        BUILTIN.iter().find(|(n, _)| *n == name).map(|(n, text)| {
            // The embedded files are checked by the tests; a failure here is a build defect.
            evsc_config::from_toml_str(text, &format!("built-in scenario {n}"))
                .expect("built-in scenario is valid")
        })
    }

    /// A built-in name, or a path to a TOML file.
    pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some(s) = Scenario::builtin(name_or_path) {
            return Ok(s);
        }
        if name_or_path.ends_with(".toml") || Path::new(name_or_path).exists() {
            return Ok(evsc_config::from_toml_file(Path::new(name_or_path))?);
        }
        Err(ScenarioError::Unknown(name_or_path.to_string()))
    }

    /// Names of the built-in scenarios.
    pub fn names() -> Vec<&'static str> {
        BUILTIN.iter().map(|(n, _)| *n).collect()
    }

    /// The scenario's TOML text (for `evsc scenarios --show` and run folders).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

impl evsc_config::Validate for Scenario {
    fn validate(&self) -> Result<(), ParamError> {
        Scenario::validate(self)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown scenario `{0}`; built-in scenarios: {names}, or give a path to a .toml file", names = Scenario::names().join(", "))]
    Unknown(String),
    #[error(transparent)]
    Config(#[from] evsc_config::ConfigError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_load_and_validate() {
        for (name, text) in BUILTIN {
            let s: Scenario = evsc_config::from_toml_str(text, name).unwrap();
            assert_eq!(s.name, name);
            // Round trip through TOML.
            let back: Scenario = evsc_config::from_toml_str(&s.to_toml(), name).unwrap();
            assert_eq!(back, s);
        }
    }

    #[test]
    fn unknown_names_list_the_valid_ones() {
        let e = Scenario::resolve("dlc-fast").unwrap_err().to_string();
        assert!(e.contains("dlc-decel") && e.contains("mu-split-braking"), "{e}");
    }

    #[test]
    fn a_run_may_not_log_more_than_max_samples() {
        let mut s = Scenario::builtin("dlc-decel").unwrap();
        (s.control_period, s.duration, s.max_duration) = (1e-4, 600.0, 600.0);
        let e = s.validate().unwrap_err().to_string();
        assert_eq!(
            e,
            "max_duration = 600 is more than 1000000 periods of control_period (one logged sample each); \
             lower max_duration or raise control_period"
        );
        // The longest run at the default period, and exactly the limit, are fine.
        (s.control_period, s.max_duration) = (0.01, 3600.0);
        s.validate().unwrap();
        (s.control_period, s.duration, s.max_duration) = (1e-4, 100.0, 100.0);
        s.validate().unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let text = BUILTIN[0].1.replace("initial_kmh = 83.0", "initial_kmh = -3.0");
        let e = evsc_config::from_toml_str::<Scenario>(&text, "s.toml").unwrap_err().to_string();
        assert!(e.contains("speed.initial_kmh = -3"), "{e}");
        let text = format!("{}\nbogus = 1\n", BUILTIN[0].1);
        assert!(evsc_config::from_toml_str::<Scenario>(&text, "s.toml").is_err());
    }

    #[test]
    fn speed_profile_shapes() {
        let p = SpeedProfile {
            initial_kmh: 72.0,
            mode: SpeedMode::Track,
            t_start: 2.0,
            ax: -2.0,
            limit_kmh: Some(36.0),
            release_x: None,
        };
        assert_eq!(p.reference(1.0), (20.0, 0.0));
        assert_eq!(p.reference(3.0), (18.0, -2.0));
        assert_eq!(p.reference(100.0), (10.0, 0.0));
        let q = SpeedProfile { limit_kmh: None, ..p };
        assert_eq!(q.reference(100.0), (0.0, 0.0));
    }
}
