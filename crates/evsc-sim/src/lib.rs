//! # evsc-sim
//!
//! The test bench every controller is judged on:
//!
//! * [`params`] — the simulator's parameter file: the controller-side sets of `evsc-core` plus the
//!   plant's own `[plant]` section;
//! * [`car`] — the plant's car apart from the controllers' model (`[plant.vehicle]`, its tires);
//! * [`magic_formula`] — the plant's tires: Pacejka Magic Formula, combined slip;
//! * [`plant`] — the plant vehicle (two-track body, wheel spins, tire relaxation, lagged load
//!   transfer, motors, resistances), a deliberately different and richer model than the
//!   controller's;
//! * [`road`] — friction per wheel: uniform, μ-split, patches along the path;
//! * [`course`] — ISO 3888-1 lane-change and ISO 3888-2 obstacle-avoidance geometry, cones and
//!   cone hits;
//! * [`driver`] — the path-following driver and the speed controller;
//! * [`scenario`] — maneuvers as TOML files, the built-in ones embedded;
//! * [`runner`] — the closed loop: plant, driver and a [`evsc_core::control::Controller`], run
//!   until its maneuver is done; FMVSS 126's slowly increasing steer and steady-state searches;
//! * [`log`] and [`indices`] — what is recorded and how a run is scored;
//! * [`metrics`] — the standard maneuvers' figures as pure functions over sampled signals;
//! * [`record`] — upper-layer OCP instances from a run, for the solver benchmark.

pub mod bursts;
pub mod car;
pub mod course;
pub mod driver;
pub mod indices;
pub mod log;
pub mod magic_formula;
pub mod metrics;
pub mod params;
pub mod plant;
pub mod record;
pub mod road;
pub mod runner;
pub mod scenario;
pub mod sensors;
