//! # evsc-core
//!
//! What an ECU would run: parameters, tire models, the paper's vehicle models and their Jacobians.
//! `#![no_std]`, `libm` for the maths, no heap anywhere.
//!
//! Units are SI throughout (m, s, kg, N, rad); axes follow ISO 8855 (x forward, y left, z up, yaw
//! positive counter-clockwise). Wheels are indexed `0 = front-left, 1 = front-right, 2 = rear-left,
//! 3 = rear-right` (the paper's 1–4).
#![no_std]
// Denied everywhere but in the in-place constructors (`new_in`, [`inplace`]), which allow it
// item by item: they build the controller where it lives, a static say, without it passing
// through the stack.
#![deny(unsafe_code)]

#[cfg(test)]
extern crate std;

pub mod adaptive;
pub mod control;
pub mod ecu;
pub mod esc;
pub mod estimation;
pub mod inplace;
pub mod lower;
pub mod math;
pub mod nmpc;
pub mod online;
pub mod params;
pub mod plausibility;
pub mod reference;
pub mod slip_control;
pub mod stability;
pub mod tire;
pub mod upper;
pub mod vehicle;

/// Standard gravity [m/s²].
pub const G: f64 = 9.81;

/// Wheel names in index order, for logs and headers.
pub const WHEEL_NAMES: [&str; 4] = ["fl", "fr", "rl", "rr"];
