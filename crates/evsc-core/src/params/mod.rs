//! Typed parameter sets: vehicle, LuGre tire, road and the controllers' sections.
//!
//! Every struct deserializes with `#[serde(default, deny_unknown_fields)]`: a key left out keeps its
//! default, an unknown key is an error. The defaults are the "E70-like" set documented, value by value,
//! in `docs/parameters.md`. [`Params::validate`] checks every value against a physical range.

use serde::{Deserialize, Serialize};

mod adaptive;
mod esc;
mod estimation;
mod field;
mod lower;
mod online;
mod plausibility;
mod road;
mod stability;
mod tire;
mod upper;
mod vehicle;

pub use adaptive::Adaptive;
pub use esc::Esc;
pub use estimation::Estimation;
pub use field::{Field, ParamError, MU_RANGE};
pub use lower::Lower;
pub use online::Online;
pub use plausibility::Plausibility;
pub use road::Road;
pub use stability::Stability;
pub use tire::{Tire, RHO_RANGE};
pub use upper::Upper;
pub use vehicle::Vehicle;

/// The whole parameter set, as one TOML file: `[vehicle]`, `[tire]`, `[road]`, `[stability]`,
/// `[adaptive]`, `[upper]`, `[lower]`, `[esc]`, `[estimation]`.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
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
}

impl Params {
    /// Every numeric parameter with its range, section by section.
    pub fn fields(&self) -> impl Iterator<Item = Field> {
        self.vehicle
            .fields()
            .into_iter()
            .chain(self.tire.fields())
            .chain(self.road.fields())
            .chain(self.stability.fields())
            .chain(self.adaptive.fields())
            .chain(self.upper.fields())
            .chain(self.lower.fields())
            .chain(self.esc.fields())
            .chain(self.estimation.fields())
            .chain(self.online.fields())
            .chain(self.plausibility.fields())
    }

    /// Checks every value for finiteness and range, then the relations between values.
    pub fn validate(&self) -> Result<(), ParamError> {
        for f in self.fields() {
            f.check()?;
        }
        let v = &self.vehicle;
        if v.width < v.track {
            return Err(ParamError::Relation {
                key: "vehicle.width",
                value: v.width,
                rule: "must be at least vehicle.track",
            });
        }
        if libm::trunc(self.lower.horizon) != self.lower.horizon {
            return Err(ParamError::Relation {
                key: "lower.horizon",
                value: self.lower.horizon,
                rule: "must be a whole number",
            });
        }
        if libm::trunc(self.upper.horizon) != self.upper.horizon {
            return Err(ParamError::Relation {
                key: "upper.horizon",
                value: self.upper.horizon,
                rule: "must be a whole number",
            });
        }
        if self.lower.vx_full < self.lower.vx_active {
            return Err(ParamError::Relation {
                key: "lower.vx_full",
                value: self.lower.vx_full,
                rule: "must be at least lower.vx_active",
            });
        }
        let a = &self.adaptive;
        if a.beta_gate_high < a.beta_gate_low {
            return Err(ParamError::Relation {
                key: "adaptive.beta_gate_high",
                value: a.beta_gate_high,
                rule: "must be at least adaptive.beta_gate_low",
            });
        }
        if a.kappa_floor > a.kappa_up {
            return Err(ParamError::Relation {
                key: "adaptive.kappa_floor",
                value: a.kappa_floor,
                rule: "must not exceed adaptive.kappa_up",
            });
        }
        let lead = self.estimation.wheel_speed_lead_periods;
        if libm::trunc(lead) != lead {
            return Err(ParamError::Relation {
                key: "estimation.wheel_speed_lead_periods",
                value: lead,
                rule: "must be a whole number",
            });
        }
        let e = &self.esc;
        if e.beta_min > e.beta_max {
            return Err(ParamError::Relation {
                key: "esc.beta_min",
                value: e.beta_min,
                rule: "must not exceed esc.beta_max",
            });
        }
        if e.slip_hysteresis >= e.slip_target_front.min(e.slip_target_rear) {
            return Err(ParamError::Relation {
                key: "esc.slip_hysteresis",
                value: e.slip_hysteresis,
                rule: "must be below esc.slip_target_front and esc.slip_target_rear",
            });
        }
        for (key, value) in [("esc.vx_slip", e.vx_slip), ("esc.vx_yaw", e.vx_yaw)] {
            if value < e.vx_min {
                return Err(ParamError::Relation { key, value, rule: "must be at least esc.vx_min" });
            }
        }
        // ρ is linear in μ, so checking both ends of the μ range covers every μ a run may use.
        for mu in [MU_RANGE.0, MU_RANGE.1] {
            let rho = self.tire.decay_rho(mu);
            if !(RHO_RANGE.0..=RHO_RANGE.1).contains(&rho) {
                return Err(ParamError::Relation {
                    key: "tire.decay_c1",
                    value: self.tire.decay_c1,
                    rule: "with tire.decay_c2 must keep rho = c1*mu + c2 within [0, 2] for mu in [0.05, 1.5]",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Params::default().validate().unwrap();
    }

    #[test]
    fn every_section_is_checked() {
        let mut p = Params::default();
        p.upper.horizon = 80.0;
        assert!(matches!(p.validate(), Err(ParamError::OutOfRange { key: "upper.horizon", .. })));
        let mut p = Params::default();
        p.stability.linear_stiffness_ratio = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(ParamError::NotFinite { key: "stability.linear_stiffness_ratio", .. })
        ));
        let mut p = Params::default();
        p.adaptive.kappa_up = -1.0;
        assert!(p.validate().is_err());
        let mut p = Params::default();
        p.upper.horizon = 10.5;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "upper.horizon", .. })));
    }

    #[test]
    fn a_wheel_speed_lead_is_whole_periods_within_the_predictors() {
        assert_eq!(crate::estimation::lead::PERIODS_MAX, 8, "the field's range ends at 8");
        let mut p = Params::default();
        p.estimation.wheel_speed_lead_periods = 8.0;
        assert!(p.validate().is_ok());
        p.estimation.wheel_speed_lead_periods = 1.5;
        assert!(matches!(
            p.validate(),
            Err(ParamError::Relation { key: "estimation.wheel_speed_lead_periods", value, .. }) if value == 1.5
        ));
        p.estimation.wheel_speed_lead_periods = 9.0;
        assert!(matches!(
            p.validate(),
            Err(ParamError::OutOfRange { key: "estimation.wheel_speed_lead_periods", max, .. }) if max == 8.0
        ));
    }

    #[test]
    fn width_below_track_is_refused() {
        let mut p = Params::default();
        p.vehicle.width = p.vehicle.track - 0.1;
        assert!(matches!(p.validate(), Err(ParamError::Relation { key: "vehicle.width", .. })));
    }
}
