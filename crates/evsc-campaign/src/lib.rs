//! # evsc-campaign
//!
//! The controller registry ([`controllers`]) and the standard ESC test battery.

pub mod controllers;
