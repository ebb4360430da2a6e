//! Controller A as an ECU runs it: what the firmware, the C API's heap-free subset and the
//! embedded comparison build (the host's `adaptive` on true states, `evsc_campaign::controllers`).

use crate::lower::hinge::HingeNewton;
use crate::nmpc::{Mode, Nmpc};
use crate::params::Params;
use crate::plausibility::Plausible;
use crate::upper::newton::NewtonSolver;

/// `Nmpc` in `Mode::Adaptive` with the Newton–Riccati upper layer and the structured lower layer,
/// behind the plausibility checks, on true states.
pub type ControllerA = Plausible<Nmpc<NewtonSolver, HingeNewton>>;

/// A clock that always reads 0 s: no wall-clock cap on the upper layer's solve (the iterations
/// are its budget), so that every build does the same work.
pub fn zero_clock() -> f64 {
    0.0
}

/// A fresh controller A on `p`, its solvers timed by `clock` (seconds).
pub fn controller_a(p: &Params, clock: fn() -> f64) -> ControllerA {
    let nmpc =
        Nmpc::new(p, Mode::Adaptive, "adaptive", NewtonSolver::from_params(p), HingeNewton::default(), clock);
    Plausible::new(p, nmpc, false)
}
