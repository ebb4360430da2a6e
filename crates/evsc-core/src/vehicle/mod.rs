//! The controller's vehicle models (paper Section II-A and III-A), each a pure function of
//! (state, input, operating context, parameters):
//!
//! * [`loads`] — vertical wheel loads with quasi-static load transfer;
//! * [`kinematics`] — wheel positions, wheel-centre speeds (13), slip angles and slip ratios;
//! * [`two_dof`] — the 2-DoF lateral/yaw model (1) with the modified tire (5), used for the
//!   stability space, with ∂f/∂(Vy, γ) and ∂f/∂δf;
//! * [`three_dof`] — the 3-DoF double-track model (11) used by the upper NMPC, with ∂f/∂x, ∂f/∂u;
//! * [`wheel`] — wheel spin (12).
//!
//! All models assume forward driving (Vx > 0); they stay finite at standstill.

pub mod kinematics;
pub mod loads;
pub mod three_dof;
pub mod two_dof;
pub mod wheel;
