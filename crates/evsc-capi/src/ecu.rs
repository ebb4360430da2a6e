//! The ECU subset: `no_std`, no heap, the same in the host's library and in the Cortex-M7 static
//! library (`cargo build -p evsc-capi --target thumbv7em-none-eabihf --no-default-features
//! --features ecu`).
//!
//! Controller A exactly as `firmware/` runs it and `evsc_campaign::controllers::make("adaptive",
//! …)` builds it on true states: `Nmpc` in `Mode::Adaptive` with the Newton–Riccati upper layer
//! and the structured lower layer (`HingeNewton`), behind the plausibility checks, at
//! `Params::default()`, with a clock that always reads 0 s (the upper layer's budget is its
//! iterations; `upper.max_time` is 0 by default, so no wall-clock cap). The caller provides the
//! memory ([`evsc_ecu_size_of_controller`] bytes aligned to [`evsc_ecu_align_of_controller`]),
//! typically a static buffer; nothing is allocated.
//!
//! These functions report by return code only (no last-error text: that needs a heap) and leave
//! the host API's last error as it was.

use crate::{
    guard, EvscMeasurement, EvscOutput, EVSC_ERR_ARGUMENT, EVSC_ERR_INTERNAL, EVSC_ERR_NULL, EVSC_OK,
};
use core::ffi::c_void;
use core::mem::{align_of, size_of, MaybeUninit};
use evsc_core::control::Controller;
use evsc_core::params::Params;

pub use evsc_core::ecu::ControllerA;

/// Controller A in caller memory (opaque to C).
pub struct EvscEcuController {
    inner: ControllerA,
}

/// Builds controller A in `*c` in place (`evsc_core::ecu::controller_a_in`): it does not pass
/// through the stack.
///
/// # Safety
///
/// `c` must be valid for writes of an `EvscEcuController` and aligned, and not otherwise used
/// during the call.
unsafe fn build_in(c: *mut EvscEcuController) {
    // SAFETY: the caller's contract; `inner` is the struct's only field, so the struct is
    // initialized once it is.
    let slot = unsafe { &mut *core::ptr::addr_of_mut!((*c).inner).cast::<MaybeUninit<ControllerA>>() };
    evsc_core::ecu::controller_a_in(slot, &Params::default(), evsc_core::ecu::zero_clock);
}

/// Bytes of memory [`evsc_ecu_init`] needs.
#[no_mangle]
pub extern "C" fn evsc_ecu_size_of_controller() -> usize {
    size_of::<EvscEcuController>()
}

/// The alignment [bytes] the memory given to [`evsc_ecu_init`] must have.
#[no_mangle]
pub extern "C" fn evsc_ecu_align_of_controller() -> usize {
    align_of::<EvscEcuController>()
}

/// Builds controller A (default parameters, state inputs) in `memory`, `size` bytes at least
/// [`evsc_ecu_size_of_controller`] and aligned to [`evsc_ecu_align_of_controller`], and stores
/// the handle (the same address) in `*out`. Returns `EVSC_OK`, `EVSC_ERR_NULL` (`memory` or
/// `out` null) or `EVSC_ERR_ARGUMENT` (too small or misaligned; `*out` is then set to null).
///
/// The controller lives in `memory` until the caller reuses it; nothing needs freeing (call
/// [`evsc_ecu_init`] again on the same memory to rebuild it; there is no destructor to run). The
/// controller is built in place: the construction needs a few KiB of stack on top of the
/// caller's, not a copy of the controller.
///
/// # Safety
///
/// `memory` must be valid for writes of `size` bytes and not used otherwise while the controller
/// is; `out` must be valid for a write of a pointer.
#[no_mangle]
pub unsafe extern "C" fn evsc_ecu_init(
    memory: *mut c_void,
    size: usize,
    out: *mut *mut EvscEcuController,
) -> i32 {
    guard(
        || {
            if out.is_null() {
                return EVSC_ERR_NULL;
            }
            // SAFETY: `out` is valid for a write (the caller's contract).
            unsafe { out.write(core::ptr::null_mut()) };
            if memory.is_null() {
                return EVSC_ERR_NULL;
            }
            let c = memory.cast::<EvscEcuController>();
            if size < size_of::<EvscEcuController>() || !c.is_aligned() {
                return EVSC_ERR_ARGUMENT;
            }
            // SAFETY: `memory` holds `size` writable bytes, enough and aligned (checked above);
            // the controller, the struct's only field, is built there in place.
            unsafe {
                build_in(c);
                out.write(c);
            }
            EVSC_OK
        },
        |_| EVSC_ERR_INTERNAL,
    )
}

/// One control step of the controller in `c` on `*m` into `*out`. Returns `EVSC_OK` (the step's
/// status is `out->status`) or `EVSC_ERR_NULL`. A NaN or an implausible value in `*m` is the
/// plausibility checks' (`out->status`, as with the host API).
///
/// # Safety
///
/// `c` must come from [`evsc_ecu_init`] with its memory untouched since, `m` and `out` valid;
/// not called on one controller from two threads or interrupts at once.
#[no_mangle]
pub unsafe extern "C" fn evsc_ecu_step(
    c: *mut EvscEcuController,
    m: *const EvscMeasurement,
    out: *mut EvscOutput,
) -> i32 {
    guard(
        || {
            if c.is_null() || m.is_null() || out.is_null() {
                return EVSC_ERR_NULL;
            }
            // SAFETY: the caller's contract: valid, exclusive for the call.
            let (c, m) = unsafe { (&mut *c, &*m) };
            let o = c.inner.step(&m.to_measurement());
            // SAFETY: as above.
            unsafe { out.write(EvscOutput::from_output(&o)) };
            EVSC_OK
        },
        |_| EVSC_ERR_INTERNAL,
    )
}

/// Forgets every internal state of the controller in `c` (warm starts, filters, the
/// plausibility checks' held values and safe mode): controller A is built anew in its memory and
/// steps bit for bit as after [`evsc_ecu_init`] (and needs the same stack). `EVSC_OK` or
/// `EVSC_ERR_NULL`.
///
/// # Safety
///
/// As [`evsc_ecu_step`].
#[no_mangle]
pub unsafe extern "C" fn evsc_ecu_reset(c: *mut EvscEcuController) -> i32 {
    guard(
        || {
            if c.is_null() {
                return EVSC_ERR_NULL;
            }
            // Built anew in place, exactly as `evsc_ecu_init` builds it (and with its stack): a
            // fresh controller by construction, whatever state the old one was left in.
            // SAFETY: the caller's contract; the old controller has no destructor to run.
            unsafe { build_in(c) };
            EVSC_OK
        },
        |_| EVSC_ERR_INTERNAL,
    )
}
