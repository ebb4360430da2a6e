//! Controller A as an ECU runs it: what the firmware, the C API's heap-free subset and the
//! embedded comparison build (the host's `adaptive` on true states, `evsc_campaign::controllers`).

use crate::lower::hinge::HingeNewton;
use crate::nmpc::{Mode, Nmpc};
use crate::params::Params;
use crate::plausibility::Plausible;
use crate::upper::newton::NewtonSolver;
use core::mem::MaybeUninit;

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

/// [`controller_a`] built where it is to live, a static or caller memory ([`crate::inplace`]):
/// no part of it passes through the stack.
pub fn controller_a_in<'a>(
    slot: &'a mut MaybeUninit<ControllerA>,
    p: &Params,
    clock: fn() -> f64,
) -> &'a mut ControllerA {
    Plausible::new_in(
        slot,
        p,
        |s| {
            let (mode, lower) = (Mode::Adaptive, HingeNewton::default_in);
            Nmpc::new_in(s, p, mode, "adaptive", |s| NewtonSolver::from_params_in(s, p), lower, clock)
        },
        false,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Controller, Measurement};
    use std::boxed::Box;

    #[test]
    fn built_in_place_it_steps_bit_for_bit_as_built_by_value() {
        let p = Params::default();
        let mut slot: Box<MaybeUninit<ControllerA>> = Box::new(MaybeUninit::uninit());
        // A pattern in the memory first: a field `new_in` left unwritten would show in the steps.
        // SAFETY: bytes of the box's own allocation, of the slot's size.
        #[allow(unsafe_code)]
        unsafe {
            slot.as_mut_ptr().cast::<u8>().write_bytes(0xa5, core::mem::size_of::<ControllerA>())
        };
        let in_place = controller_a_in(&mut slot, &p, zero_clock);
        let mut by_value = controller_a(&p, zero_clock);
        let w = 22.0 / p.vehicle.wheel_radius;
        let mut active = 0;
        for k in 0..80 {
            let t = k as f64 * p.upper.ts;
            // A steering ramp into a turn, braking from 0.3 s.
            let m = Measurement {
                t,
                vx: 22.0,
                vy: -0.02 * t,
                yaw_rate: 0.08 * t,
                delta_f: (0.01 * k as f64).min(0.06),
                ax: if t > 0.3 { -1.5 } else { 0.0 },
                omega: [w * 0.99, w * 0.995, w * 0.98, w * 0.985],
                torque_driver: if t > 0.3 { -200.0 } else { 0.0 },
                mu: 0.6,
                ..Measurement::default()
            };
            let (a, b) = (in_place.step(&m), by_value.step(&m));
            assert_eq!(a.torque_add.map(f64::to_bits), b.torque_add.map(f64::to_bits), "t = {t}");
            assert_eq!(a.diag.status, b.diag.status, "t = {t}");
            active += a.torque_add.iter().any(|x| x.abs() > 1.0) as usize;
        }
        assert!(active > 40, "the controller acted in {active} of 80 steps only");
        assert_eq!(in_place.inner.fallbacks, by_value.inner.fallbacks);
    }
}
