//! The shared machinery of the parameter sections: [`Field`], one numeric key with its range and
//! unit (validation and docs), [`ParamError`], why a set was refused, and [`MU_RANGE`].

use core::fmt;

/// Ranges for the friction coefficient μ wherever it is given (road, command line, sweeps).
pub const MU_RANGE: (f64, f64) = (0.05, 1.5);

/// One numeric parameter with its allowed closed range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    /// Dotted TOML key, e.g. `vehicle.mass`.
    pub key: &'static str,
    pub value: f64,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

impl Field {
    pub const fn new(key: &'static str, value: f64, min: f64, max: f64, unit: &'static str) -> Self {
        Field { key, value, min, max, unit }
    }

    /// Finite and within [min, max].
    pub fn check(&self) -> Result<(), ParamError> {
        if !self.value.is_finite() {
            return Err(ParamError::NotFinite { key: self.key, value: self.value });
        }
        if self.value < self.min || self.value > self.max {
            return Err(ParamError::OutOfRange {
                key: self.key,
                value: self.value,
                min: self.min,
                max: self.max,
                unit: self.unit,
            });
        }
        Ok(())
    }
}

/// Why a parameter set was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    NotFinite { key: &'static str, value: f64 },
    OutOfRange { key: &'static str, value: f64, min: f64, max: f64, unit: &'static str },
    Relation { key: &'static str, value: f64, rule: &'static str },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ParamError::NotFinite { key, value } => {
                write!(f, "{key} = {value} is not a finite number")
            }
            ParamError::OutOfRange { key, value, min, max, unit } => {
                write!(f, "{key} = {value} is outside the allowed range [{min}, {max}] {unit}")
            }
            ParamError::Relation { key, value, rule } => write!(f, "{key} = {value} {rule}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::params::{ParamError, Params};

    #[test]
    fn nan_is_refused() {
        let mut p = Params::default();
        p.tire.sigma0 = f64::NAN;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { key: "tire.sigma0", .. })));
        p.tire.sigma0 = f64::INFINITY;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite { .. })));
    }
}
