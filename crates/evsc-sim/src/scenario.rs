//! Maneuvers as TOML files. The built-in ones live in `crates/evsc-sim/scenarios/` and are embedded
//! in the binary; any file of the same form can be run instead.

use crate::course::CourseSpec;
use crate::driver::{DriverParams, SpeedMode, SpeedProfile};
use crate::road::Road;
use evsc_core::params::{Field, ParamError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Open-loop or driver steering (`[steering]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Steering {
    /// The path-following driver on the course's reference line.
    Driver,
    /// FMVSS 126 sine with dwell: `frequency` [Hz], `dwell` [s] at the second peak, starting at
    /// `t_start` [s], first to the left. The amplitude is `amplitude_a` times A, the handwheel angle
    /// giving 0.3 g in a slowly increasing steer at the scenario's speed (capped at 270°), unless
    /// `amplitude_deg` is given.
    SineDwell {
        #[serde(default = "sine_frequency")]
        frequency: f64,
        #[serde(default = "sine_dwell")]
        dwell: f64,
        t_start: f64,
        #[serde(default)]
        amplitude_a: Option<f64>,
        #[serde(default)]
        amplitude_deg: Option<f64>,
    },
    /// Step of the handwheel to `angle_deg` at `rate_degps` from `t_start` (ISO 7401).
    Step { angle_deg: f64, rate_degps: f64, t_start: f64 },
}

fn sine_frequency() -> f64 {
    0.7
}

fn sine_dwell() -> f64 {
    0.5
}

/// A maneuver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Simulated time [s].
    pub duration: f64,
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

fn control_period() -> f64 {
    0.01
}

fn stop_kmh() -> f64 {
    3.0
}

fn straight() -> CourseSpec {
    CourseSpec::Straight
}

/// The built-in scenarios: (name, TOML text).
pub const BUILTIN: [(&str, &str); 5] = [
    ("dlc-decel", include_str!("../scenarios/dlc-decel.toml")),
    ("dlc-accel", include_str!("../scenarios/dlc-accel.toml")),
    ("sine-dwell", include_str!("../scenarios/sine-dwell.toml")),
    ("step-steer", include_str!("../scenarios/step-steer.toml")),
    ("mu-split-braking", include_str!("../scenarios/mu-split-braking.toml")),
];

impl Scenario {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let mut fields = vec![
            Field::new("duration", self.duration, 0.1, 600.0, "s"),
            Field::new("control_period", self.control_period, 1e-4, 0.1, "s"),
            Field::new("stop_kmh", self.stop_kmh, 0.0, 100.0, "km/h"),
            Field::new("speed.initial_kmh", self.speed.initial_kmh, 1.0, 250.0, "km/h"),
            Field::new("speed.t_start", self.speed.t_start, 0.0, 600.0, "s"),
            Field::new("speed.ax", self.speed.ax, -12.0, 12.0, "m/s²"),
        ];
        if let Some(l) = self.speed.limit_kmh {
            fields.push(Field::new("speed.limit_kmh", l, 0.0, 250.0, "km/h"));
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
        match self.steering {
            Steering::Driver => {}
            Steering::SineDwell { frequency, dwell, t_start, amplitude_a, amplitude_deg } => {
                fields.push(Field::new("steering.frequency", frequency, 0.05, 5.0, "Hz"));
                fields.push(Field::new("steering.dwell", dwell, 0.0, 5.0, "s"));
                fields.push(Field::new("steering.t_start", t_start, 0.0, 600.0, "s"));
                if let Some(a) = amplitude_a {
                    fields.push(Field::new("steering.amplitude_a", a, 0.1, 20.0, "-"));
                }
                if let Some(a) = amplitude_deg {
                    fields.push(Field::new("steering.amplitude_deg", a, 1.0, 1080.0, "deg"));
                }
            }
            Steering::Step { angle_deg, rate_degps, t_start } => {
                fields.push(Field::new("steering.angle_deg", angle_deg, -1080.0, 1080.0, "deg"));
                fields.push(Field::new("steering.rate_degps", rate_degps, 1.0, 5000.0, "deg/s"));
                fields.push(Field::new("steering.t_start", t_start, 0.0, 600.0, "s"));
            }
        }
        if let CourseSpec::Iso3888_1 { start_x, offset, lead } = self.course {
            fields.push(Field::new("course.start_x", start_x, 0.0, 1e5, "m"));
            fields.push(Field::new("course.offset", offset, -20.0, 20.0, "m"));
            fields.push(Field::new("course.lead", lead, 0.0, 12.0, "m"));
        }
        fields.extend(self.driver.fields());
        for f in &fields {
            f.check()?;
        }
        if self.speed.mode == SpeedMode::Coast && self.speed.ax != 0.0 {
            return Err(ParamError::Relation {
                key: "speed.ax",
                value: self.speed.ax,
                rule: "must be 0 when speed.mode is \"coast\"",
            });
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
    fn bad_values_are_named() {
        let text = BUILTIN[0].1.replace("initial_kmh = 83.0", "initial_kmh = -3.0");
        let e = evsc_config::from_toml_str::<Scenario>(&text, "s.toml").unwrap_err().to_string();
        assert!(e.contains("speed.initial_kmh = -3"), "{e}");
        let text = format!("{}\nbogus = 1\n", BUILTIN[0].1);
        assert!(evsc_config::from_toml_str::<Scenario>(&text, "s.toml").is_err());
    }
}
