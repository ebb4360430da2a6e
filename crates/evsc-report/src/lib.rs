//! # evsc-report
//!
//! Writers and figures: CSV with units in the headers ([`csv`]), line plots as PNG and SVG
//! ([`plot`]), radar charts ([`radar`]), and the figures of each command ([`tire`], [`run`]).
//!
//! Column names carry their SI unit as a suffix: `_s`, `_m`, `_mps` (m/s), `_mps2` (m/s²), `_rad`,
//! `_radps` (rad/s), `_n` (N), `_nm` (N·m); a name without a suffix is dimensionless.

pub mod csv;
pub mod plot;
pub mod radar;
pub mod run;
pub mod scorecard;
pub mod stability;
pub mod tire;
