//! `[vehicle]`: the controllers' model of the car's body, wheels, motors and resistances, its
//! defaults and field table.

use serde::{Deserialize, Serialize};

use super::Field;

/// Vehicle body, wheels, motors and resistances.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Vehicle {
    /// Total mass m [kg].
    pub mass: f64,
    /// Yaw moment of inertia Iz [kg·m²].
    pub yaw_inertia: f64,
    /// CG to front axle Lf [m].
    pub lf: f64,
    /// CG to rear axle Lr [m].
    pub lr: f64,
    /// Track width d (same front and rear) [m].
    pub track: f64,
    /// Overall body width, for cone placement [m].
    pub width: f64,
    /// CG height above ground h [m].
    pub cg_height: f64,
    /// Effective rolling radius Re [m].
    pub wheel_radius: f64,
    /// Spin inertia of one wheel with its in-wheel motor rotor Iw [kg·m²].
    pub wheel_inertia: f64,
    /// Handwheel angle / road-wheel angle [-].
    pub steering_ratio: f64,
    /// Limit of the additional torque ΔT on each wheel [N·m].
    pub torque_add_max: f64,
    /// First-order time constant of a motor's torque response [s].
    pub motor_time_constant: f64,
    /// Frontal area A [m²].
    pub drag_area: f64,
    /// Aerodynamic drag coefficient Cd [-].
    pub drag_coefficient: f64,
    /// Rolling-resistance coefficient f_r [-] (force = f_r · Fz).
    pub rolling_resistance: f64,
}

impl Default for Vehicle {
    /// The E70-like compact EV (sources in `docs/parameters.md`).
    fn default() -> Self {
        Vehicle {
            mass: 1650.0,
            yaw_inertia: 2700.0,
            lf: 1.20,
            lr: 1.50,
            track: 1.50,
            width: 1.725,
            cg_height: 0.55,
            wheel_radius: 0.31,
            wheel_inertia: 1.2,
            steering_ratio: 16.0,
            torque_add_max: 600.0,
            motor_time_constant: 0.02,
            drag_area: 2.2,
            drag_coefficient: 0.30,
            rolling_resistance: 0.012,
        }
    }
}

impl Vehicle {
    /// Wheelbase L = Lf + Lr [m].
    pub fn wheelbase(&self) -> f64 {
        self.lf + self.lr
    }

    /// Every numeric field with its allowed range.
    pub fn fields(&self) -> [Field; 15] {
        [
            Field::new("vehicle.mass", self.mass, 100.0, 10_000.0, "kg"),
            Field::new("vehicle.yaw_inertia", self.yaw_inertia, 50.0, 50_000.0, "kg·m²"),
            Field::new("vehicle.lf", self.lf, 0.2, 5.0, "m"),
            Field::new("vehicle.lr", self.lr, 0.2, 5.0, "m"),
            Field::new("vehicle.track", self.track, 0.5, 3.0, "m"),
            Field::new("vehicle.width", self.width, 0.5, 3.5, "m"),
            Field::new("vehicle.cg_height", self.cg_height, 0.1, 2.0, "m"),
            Field::new("vehicle.wheel_radius", self.wheel_radius, 0.1, 1.0, "m"),
            Field::new("vehicle.wheel_inertia", self.wheel_inertia, 0.05, 20.0, "kg·m²"),
            Field::new("vehicle.steering_ratio", self.steering_ratio, 1.0, 40.0, "-"),
            Field::new("vehicle.torque_add_max", self.torque_add_max, 0.0, 5000.0, "N·m"),
            Field::new("vehicle.motor_time_constant", self.motor_time_constant, 0.0, 1.0, "s"),
            Field::new("vehicle.drag_area", self.drag_area, 0.3, 15.0, "m²"),
            Field::new("vehicle.drag_coefficient", self.drag_coefficient, 0.05, 2.0, "-"),
            Field::new("vehicle.rolling_resistance", self.rolling_resistance, 0.0, 0.1, "-"),
        ]
    }
}

#[cfg(test)]
mod tests {
    use crate::params::{ParamError, Params};

    #[test]
    fn negative_mass_is_refused_with_key_and_range() {
        let mut p = Params::default();
        p.vehicle.mass = -5.0;
        let e = p.validate().unwrap_err();
        assert!(matches!(e, ParamError::OutOfRange { key: "vehicle.mass", .. }));
    }
}
