//! # evsc-config
//!
//! Reads evsc's TOML files into the typed structs of `evsc-core`, with errors that say where and
//! what: the file, the key, the value and the allowed range. A key left out of a file keeps its
//! built-in default; an unknown key, a syntax error, a non-finite or out-of-range value is refused.

use evsc_core::params::{ParamError, Params};
use serde::{de::DeserializeOwned, Serialize};
use std::path::{Path, PathBuf};

/// Why a configuration file could not be used. Every variant displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // Not a `source`: the message already carries it, and a chain would print it twice.
    #[error("cannot read {}: {reason}", path.display())]
    Io { path: PathBuf, reason: std::io::Error },
    #[error("{origin}:{line}:{column}: {message}")]
    Syntax { origin: String, line: usize, column: usize, message: String },
    #[error("{origin}: {error}")]
    Invalid { origin: String, error: ParamError },
}

/// A parameter struct that can check its own values.
pub trait Validate {
    fn validate(&self) -> Result<(), ParamError>;
}

impl Validate for Params {
    fn validate(&self) -> Result<(), ParamError> {
        Params::validate(self)
    }
}

/// Parses `text` (named `origin` in messages) over the defaults of `T`, then validates it.
pub fn from_toml_str<T: DeserializeOwned + Validate>(text: &str, origin: &str) -> Result<T, ConfigError> {
    let value: T = toml::from_str(text).map_err(|e| {
        let start = e.span().map_or(0, |s| s.start);
        let (line, column) = line_col(text, start);
        let mut message = one_line(e.message());
        // A wrong value's message names only the type: say whose value it is.
        if let Some(key) =
            key_at(text, start).filter(|k| !message.contains(k.rsplit('.').next().unwrap_or(k)))
        {
            message = format!("{key}: {message}");
        }
        ConfigError::Syntax { origin: origin.to_string(), line, column, message }
    })?;
    value.validate().map_err(|error| ConfigError::Invalid { origin: origin.to_string(), error })?;
    Ok(value)
}

/// Loads `T` from a TOML file over its defaults.
pub fn from_toml_file<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|reason| ConfigError::Io { path: path.to_path_buf(), reason })?;
    from_toml_str(&text, &path.display().to_string())
}

/// The parameter set: the built-in defaults, overridden by `path` when given.
pub fn load_params(path: Option<&Path>) -> Result<Params, ConfigError> {
    match path {
        Some(p) => from_toml_file(p),
        None => Ok(Params::default()),
    }
}

/// TOML text that [`from_toml_str`] reads back to the same value.
pub fn to_toml<T: Serialize>(value: &T) -> String {
    // Serializing plain structs of numbers cannot fail.
    toml::to_string(value).unwrap_or_default()
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The dotted key (`section.key`) of the `key = value` line holding `offset`, if it is one.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?;
    let key = line.split_once('=')?.0.trim().trim_matches('"');
    let bare = |k: &str| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
    if !bare(key) {
        return None;
    }
    let section = before[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && l.ends_with(']'))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match section {
        Some(s) if bare(&s) => format!("{s}.{key}"),
        _ => key.to_string(),
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_exactly() {
        let p = Params::default();
        let text = to_toml(&p);
        let back: Params = from_toml_str(&text, "roundtrip").unwrap();
        assert_eq!(back, p);
        assert_eq!(to_toml(&back), text);
    }

    #[test]
    fn awkward_values_round_trip_exactly() {
        let mut p = Params::default();
        p.vehicle.mass = 1_234.567_890_123_456_7;
        p.tire.sigma1 = 1e-7;
        p.road.mu = 0.1 + 0.2; // not exactly 0.3
        let back: Params = from_toml_str(&to_toml(&p), "roundtrip").unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn missing_keys_keep_defaults() {
        let p: Params = from_toml_str("[vehicle]\nmass = 1800.0\n", "t.toml").unwrap();
        let d = Params::default();
        assert_eq!(p.vehicle.mass, 1800.0);
        assert_eq!(p.vehicle.lf, d.vehicle.lf);
        assert_eq!(p.tire, d.tire);
        assert_eq!(p.road, d.road);
        let empty: Params = from_toml_str("", "empty.toml").unwrap();
        assert_eq!(empty, d);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let e = from_toml_str::<Params>("[vehicle]\nmass = 1800.0\nmas = 3\n", "p.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("p.toml:3:"), "{msg}");
        assert!(msg.contains("mas"), "{msg}");
        let e = from_toml_str::<Params>("[wheels]\nx = 1\n", "p.toml").unwrap_err().to_string();
        assert!(e.contains("wheels"), "{e}");
    }

    #[test]
    fn syntax_error_is_one_line_with_position() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = = 3\n", "p.toml").unwrap_err().to_string();
        assert!(msg.starts_with("p.toml:2:"), "{msg}");
        assert!(!msg.contains('\n'));
    }

    #[test]
    fn bad_values_name_key_value_and_range() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = -5.0\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml: vehicle.mass = -5 is outside the allowed range [100, 10000] kg");
        let msg = from_toml_str::<Params>("[road]\nmu = nan\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml: road.mu = NaN is not a finite number");
        let msg = from_toml_str::<Params>("[tire]\nsigma0 = inf\n", "p.toml").unwrap_err().to_string();
        assert!(msg.contains("tire.sigma0 = inf is not a finite number"), "{msg}");
    }

    #[test]
    fn wrong_type_is_refused() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = \"heavy\"\n", "p.toml").unwrap_err().to_string();
        assert!(msg.starts_with("p.toml:2:8: vehicle.mass: invalid type"), "{msg}");
        let msg = from_toml_str::<Params>("[road]\nmu = 1\n[upper]\nhorizon = [1]\n", "p.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("p.toml:4:") && msg.contains("upper.horizon: "), "{msg}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = load_params(Some(Path::new("/nonexistent/params.toml"))).unwrap_err().to_string();
        assert!(e.starts_with("cannot read /nonexistent/params.toml:"), "{e}");
        assert_eq!(e.matches("No such file").count(), 1, "{e}");
    }

    #[test]
    fn every_key_is_documented() {
        let doc = include_str!("../../../docs/parameters.md");
        let p = Params::default();
        for f in p.fields() {
            let key = f.key.split_once('.').unwrap().1;
            assert!(doc.contains(&format!("| `{key}` |")), "docs/parameters.md lacks {}", f.key);
        }
    }

    #[test]
    fn every_field_key_is_a_toml_key() {
        // The ranges in `fields()` must name real keys, or error messages would point nowhere.
        let text = to_toml(&Params::default());
        let table: toml::Table = toml::from_str(&text).unwrap();
        let p = Params::default();
        let keys = p.fields();
        let mut n = 0;
        for f in keys {
            let (sec, key) = f.key.split_once('.').unwrap();
            assert!(table[sec].get(key).is_some(), "{} is not in the TOML", f.key);
            n += 1;
        }
        // Switches (`esc.brake_only`, …) have no range; every number needs one.
        let total: usize =
            table.values().map(|s| s.as_table().unwrap().values().filter(|v| !v.is_bool()).count()).sum();
        assert_eq!(n, total, "every numeric TOML key needs a range");
    }
}
