//! Campaign files: which tests, at which friction and speeds, for which controllers.
//!
//! A campaign file is TOML (`campaigns/default.toml` is the built-in default, shown by
//! `evsc campaign --show default`). Every key is checked before anything runs: an unknown test,
//! key or controller, an empty selection or an out-of-range value is an error naming the file
//! and the key.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The built-in campaigns: (name, TOML text).
pub const BUILTIN: [(&str, &str); 2] = [
    ("default", include_str!("../campaigns/default.toml")),
    ("smoke", include_str!("../campaigns/smoke.toml")),
];

/// The longest list a campaign file may give for one key (μ values, amplitudes, levels).
pub const MAX_LIST: usize = 100;

/// One entry of `[[test]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TestSpec {
    /// FMVSS 126: slowly increasing steer for A, then both sine-with-dwell series.
    Fmvss126 {
        #[serde(default = "mu_standard")]
        mu: Vec<f64>,
        /// Amplitudes as multiples of A; the standard's series (1.5 A in steps of 0.5 A up to
        /// the final amplitude) when left out.
        #[serde(default)]
        amplitudes_a: Option<Vec<f64>>,
    },
    /// ISO 3888-2 obstacle avoidance: the highest entry speed passed without a cone.
    #[serde(rename = "iso3888-2")]
    Iso3888_2 {
        #[serde(default = "mu_standard")]
        mu: Vec<f64>,
        #[serde(default = "speed_from")]
        speed_from_kmh: f64,
        #[serde(default = "speed_to")]
        speed_to_kmh: f64,
    },
    /// ISO 3888-1 double lane change at one entry speed, coasting.
    #[serde(rename = "iso3888-1")]
    Iso3888_1 {
        #[serde(default = "mu_standard")]
        mu: Vec<f64>,
        #[serde(default = "speed_80")]
        speed_kmh: f64,
    },
    /// ISO 7401 step steer to the angles giving the lateral accelerations `ay_g`.
    StepSteer {
        #[serde(default = "mu_standard")]
        mu: Vec<f64>,
        #[serde(default = "ay_levels")]
        ay_g: Vec<f64>,
        /// Also a step near the limit, at this share of the uncontrolled car's lateral limit on the
        /// road (0: none); levels at or above it are left out.
        #[serde(default = "near_limit")]
        near_limit: f64,
        #[serde(default = "speed_80")]
        speed_kmh: f64,
    },
    /// ISO 7975 braking in a turn.
    BrakingInTurn {
        #[serde(default = "mu_standard")]
        mu: Vec<f64>,
        #[serde(default = "radius")]
        radius_m: f64,
        /// Lateral acceleration of the steady circle [m/s²]; sets the speed.
        #[serde(default = "ay_turn")]
        ay_mps2: f64,
        /// Braking decelerations [m/s², positive].
        #[serde(default = "brakes")]
        brake_mps2: Vec<f64>,
    },
    /// ISO 14512 μ-split straight braking.
    MuSplitBraking {
        #[serde(default = "mu_high")]
        mu_high: f64,
        #[serde(default = "mu_low")]
        mu_low: f64,
    },
    /// μ-split acceleration with full demand.
    MuSplitAccel {
        #[serde(default = "mu_high")]
        mu_high: f64,
        #[serde(default = "mu_low")]
        mu_low: f64,
    },
    /// Any scenario (built-in name or file) as it is, scored by its own figures.
    Scenario {
        scenario: String,
        /// Friction values; the scenario's own road when left out.
        #[serde(default)]
        mu: Vec<f64>,
    },
}

fn mu_standard() -> Vec<f64> {
    vec![0.9]
}
fn speed_from() -> f64 {
    20.0
}
fn speed_to() -> f64 {
    100.0
}
fn speed_80() -> f64 {
    80.0
}
fn ay_levels() -> Vec<f64> {
    vec![0.2, 0.4, 0.6]
}
fn near_limit() -> f64 {
    0.9
}
fn radius() -> f64 {
    100.0
}
fn ay_turn() -> f64 {
    5.0
}
fn brakes() -> Vec<f64> {
    vec![3.0, 5.0]
}
fn mu_high() -> f64 {
    0.9
}
fn mu_low() -> f64 {
    0.2
}

impl TestSpec {
    /// The `kind` as written in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            TestSpec::Fmvss126 { .. } => "fmvss126",
            TestSpec::Iso3888_2 { .. } => "iso3888-2",
            TestSpec::Iso3888_1 { .. } => "iso3888-1",
            TestSpec::StepSteer { .. } => "step-steer",
            TestSpec::BrakingInTurn { .. } => "braking-in-turn",
            TestSpec::MuSplitBraking { .. } => "mu-split-braking",
            TestSpec::MuSplitAccel { .. } => "mu-split-accel",
            TestSpec::Scenario { .. } => "scenario",
        }
    }
}

/// A campaign file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Campaign {
    pub name: String,
    pub controllers: Vec<String>,
    #[serde(rename = "test")]
    pub tests: Vec<TestSpec>,
}

/// Why a campaign file was refused.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error(transparent)]
    Config(#[from] evsc_config::ConfigError),
    #[error("{origin}: {key}: {message}")]
    Invalid { origin: String, key: String, message: String },
    #[error("unknown campaign `{0}`; built-in campaigns: {names}, or give a path to a .toml file", names = BUILTIN.map(|b| b.0).join(", "))]
    Unknown(String),
}

// Syntax and unknown keys are checked by `evsc_config`; the values by [`Campaign::check`], which
// needs the file name and indices that `ParamError` cannot carry.
impl evsc_config::Validate for Campaign {
    fn validate(&self) -> Result<(), evsc_core::params::ParamError> {
        Ok(())
    }
}

impl Campaign {
    /// A built-in campaign by name, or a campaign file.
    pub fn resolve(name_or_path: &str) -> Result<Campaign, SpecError> {
        if let Some((n, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Campaign::parse(text, &format!("built-in campaign {n}"));
        }
        let path = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || path.exists() {
            let c: Campaign = evsc_config::from_toml_file(path)?;
            c.check(&path.display().to_string())?;
            return Ok(c);
        }
        Err(SpecError::Unknown(name_or_path.to_string()))
    }

    /// The TOML text of a built-in campaign.
    pub fn builtin_text(name: &str) -> Option<&'static str> {
        BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// Parses and checks a campaign file's text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Campaign, SpecError> {
        let c: Campaign = evsc_config::from_toml_str(text, origin)?;
        c.check(origin)?;
        Ok(c)
    }

    /// Checks every value; `origin` names the file in the error.
    pub fn check(&self, origin: &str) -> Result<(), SpecError> {
        let bad =
            |key: String, message: String| SpecError::Invalid { origin: origin.to_string(), key, message };
        if self.controllers.is_empty() {
            return Err(bad("controllers".into(), "the list is empty; name at least one controller".into()));
        }
        let known = crate::controllers::available();
        for (i, c) in self.controllers.iter().enumerate() {
            if !known.contains(&c.as_str()) {
                let why = crate::controllers::make(c, &Default::default()).err().map(|e| e.to_string());
                return Err(bad(
                    format!("controllers[{i}]"),
                    why.unwrap_or_else(|| format!("`{c}` is not known")),
                ));
            }
            if self.controllers[..i].contains(c) {
                return Err(bad(format!("controllers[{i}]"), format!("`{c}` is named twice")));
            }
        }
        if self.tests.is_empty() {
            return Err(bad("test".into(), "no [[test]] entry: the campaign would run nothing".into()));
        }
        let (lo, hi) = evsc_core::params::MU_RANGE;
        for (i, t) in self.tests.iter().enumerate() {
            let key = |k: &str| format!("test[{i}] ({}).{k}", t.kind());
            let num = |k: &str, v: f64, min: f64, max: f64, unit: &str| -> Result<(), SpecError> {
                if v.is_finite() && (min..=max).contains(&v) {
                    Ok(())
                } else {
                    Err(bad(key(k), format!("{v} is outside the allowed range [{min}, {max}] {unit}")))
                }
            };
            let list = |k: &str, v: &[f64]| -> Result<(), SpecError> {
                if v.len() > MAX_LIST {
                    return Err(bad(key(k), format!("{} values; at most {MAX_LIST}", v.len())));
                }
                Ok(())
            };
            let mus = |k: &str, v: &[f64], may_be_empty: bool| -> Result<(), SpecError> {
                if v.is_empty() && !may_be_empty {
                    return Err(bad(key(k), "the list is empty".into()));
                }
                list(k, v)?;
                v.iter().try_for_each(|&m| num(k, m, lo, hi, "-"))
            };
            match t {
                TestSpec::Fmvss126 { mu, amplitudes_a } => {
                    mus("mu", mu, false)?;
                    if let Some(a) = amplitudes_a {
                        if a.is_empty() {
                            return Err(bad(key("amplitudes_a"), "the list is empty".into()));
                        }
                        list("amplitudes_a", a)?;
                        a.iter().try_for_each(|&x| num("amplitudes_a", x, 0.1, 20.0, "× A"))?;
                    }
                }
                TestSpec::Iso3888_2 { mu, speed_from_kmh, speed_to_kmh } => {
                    mus("mu", mu, false)?;
                    num("speed_from_kmh", *speed_from_kmh, 10.0, 200.0, "km/h")?;
                    num("speed_to_kmh", *speed_to_kmh, *speed_from_kmh, 200.0, "km/h")?;
                }
                TestSpec::Iso3888_1 { mu, speed_kmh } => {
                    mus("mu", mu, false)?;
                    num("speed_kmh", *speed_kmh, 10.0, 200.0, "km/h")?;
                }
                TestSpec::StepSteer { mu, ay_g, near_limit, speed_kmh } => {
                    mus("mu", mu, false)?;
                    list("ay_g", ay_g)?;
                    ay_g.iter().try_for_each(|&a| num("ay_g", a, 0.01, 1.5, "g"))?;
                    if *near_limit != 0.0 {
                        num("near_limit", *near_limit, 0.05, 1.0, "× the lateral limit (or 0: none)")?;
                    }
                    if ay_g.is_empty() && *near_limit == 0.0 {
                        return Err(bad(
                            key("ay_g"),
                            "the list is empty and near_limit is 0: no step to run".into(),
                        ));
                    }
                    num("speed_kmh", *speed_kmh, 10.0, 200.0, "km/h")?;
                }
                TestSpec::BrakingInTurn { mu, radius_m, ay_mps2, brake_mps2 } => {
                    mus("mu", mu, false)?;
                    num("radius_m", *radius_m, 10.0, 1000.0, "m")?;
                    num("ay_mps2", *ay_mps2, 0.5, 12.0, "m/s²")?;
                    if brake_mps2.is_empty() {
                        return Err(bad(key("brake_mps2"), "the list is empty".into()));
                    }
                    list("brake_mps2", brake_mps2)?;
                    brake_mps2.iter().try_for_each(|&b| num("brake_mps2", b, 0.1, 12.0, "m/s²"))?;
                }
                TestSpec::MuSplitBraking { mu_high, mu_low } | TestSpec::MuSplitAccel { mu_high, mu_low } => {
                    num("mu_high", *mu_high, lo, hi, "-")?;
                    num("mu_low", *mu_low, lo, hi, "-")?;
                }
                TestSpec::Scenario { scenario, mu } => {
                    mus("mu", mu, true)?;
                    evsc_sim::scenario::Scenario::resolve(scenario)
                        .map_err(|e| bad(key("scenario"), e.to_string()))?;
                }
            }
        }
        Ok(())
    }

    /// Replaces the controllers (the `--controllers` option), checked like the file's.
    pub fn with_controllers(mut self, controllers: Vec<String>, origin: &str) -> Result<Campaign, SpecError> {
        self.controllers = controllers;
        self.check(origin)?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse_and_check() {
        for (n, text) in BUILTIN {
            let c = Campaign::parse(text, n).unwrap();
            assert_eq!(c.name, n);
            assert!(!c.tests.is_empty());
        }
    }

    fn err(text: &str) -> String {
        Campaign::parse(text, "c.toml").unwrap_err().to_string()
    }

    #[test]
    fn bad_files_name_the_file_and_key() {
        let e = err("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"fmvss127\"\n");
        assert!(e.starts_with("c.toml:") && e.contains("fmvss127") && e.contains("fmvss126"), "{e}");
        let e = err("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"fmvss126\"\nmuu = [0.9]\n");
        assert!(e.contains("c.toml:") && e.contains("muu"), "{e}");
        let e = err("name = \"x\"\ncontrollers = [\"off\", \"pid\"]\n[[test]]\nkind = \"fmvss126\"\n");
        assert!(e.contains("controllers[1]") && e.contains("pid") && e.contains("adaptive"), "{e}");
        let e = err("name = \"x\"\ncontrollers = []\n[[test]]\nkind = \"fmvss126\"\n");
        assert!(e.contains("controllers") && e.contains("empty"), "{e}");
        let e = err("name = \"x\"\ncontrollers = [\"off\"]\ntest = []\n");
        assert!(e.contains("test") && e.contains("nothing"), "{e}");
        let e =
            err("name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"iso3888-2\"\nmu = [0.9, 7.0]\n");
        assert!(e.contains("test[0] (iso3888-2).mu") && e.contains("7"), "{e}");
        let e = err(
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"scenario\"\nscenario = \"nope\"\n",
        );
        assert!(e.contains("test[0] (scenario).scenario") && e.contains("dlc-decel"), "{e}");
        let e = err(
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"iso3888-2\"\nspeed_from_kmh = 90.0\nspeed_to_kmh = 60.0\n",
        );
        assert!(e.contains("speed_to_kmh"), "{e}");
        let many = vec!["1.0"; MAX_LIST + 1].join(", ");
        let e = err(&format!(
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"fmvss126\"\namplitudes_a = [{many}]\n"
        ));
        assert!(e.contains("amplitudes_a") && e.contains("at most"), "{e}");
        let e = err(
            "name = \"x\"\ncontrollers = [\"off\"]\n[[test]]\nkind = \"step-steer\"\nnear_limit = 0.01\n",
        );
        assert!(e.contains("near_limit"), "{e}");
        assert!(Campaign::resolve("nonesuch").unwrap_err().to_string().contains("default"));
        assert!(Campaign::resolve("/nonexistent/c.toml")
            .unwrap_err()
            .to_string()
            .contains("/nonexistent/c.toml"));
    }
}
