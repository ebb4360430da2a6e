//! # evsc-report
//!
//! Writers and figures: CSV with units in the headers ([`csv`]), line plots as PNG and SVG
//! ([`plot`]), radar charts ([`radar`]), the figures of each command ([`tire`], [`run`]), a
//! campaign's scorecard and its picture ([`scorecard`]) and its self-contained HTML report
//! ([`html`]). Every file is written atomically ([`atomic`]): under its own name it is complete.
//!
//! Column names carry their SI unit as a suffix: `_s`, `_m`, `_mps` (m/s), `_mps2` (m/s²), `_rad`,
//! `_radps` (rad/s), `_n` (N), `_nm` (N·m); a name without a suffix is dimensionless.

pub mod atomic;
pub mod csv;
pub mod html;
pub mod plot;
pub mod radar;
pub mod run;
pub mod scorecard;
pub mod stability;
pub mod tire;
