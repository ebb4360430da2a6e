//! The host API: controllers by name over a parameter file's text, on the heap, with the last
//! error as text (`docs/c-api.md`).
//!
//! A handle ([`EvscController`]) owns one controller as `evsc_campaign::controllers::make` builds
//! it (behind the plausibility checks, and with sensor inputs behind the estimator), so the C
//! API's torques are the library's bit for bit. Every entry runs inside `catch_unwind`: a panic
//! is an error code and a message, and poisons the handle until [`evsc_controller_reset`].

use crate::{
    guard, EvscMeasurement, EvscOutput, EVSC_ERR_ARGUMENT, EVSC_ERR_INTERNAL, EVSC_ERR_NULL, EVSC_ERR_PARAMS,
    EVSC_ERR_POISONED, EVSC_ERR_UNKNOWN_CONTROLLER, EVSC_ERR_UTF8, EVSC_INPUTS_PARAMS, EVSC_INPUTS_SENSORS,
    EVSC_INPUTS_STATES, EVSC_OK,
};
use evsc_core::control::Controller;
use evsc_sim::params::SimParams;
use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};

/// Makes a handle's controller afresh (for [`evsc_controller_reset`]).
type Factory = Box<dyn Fn() -> Box<dyn Controller + Send> + Send>;

/// A controller made by [`evsc_controller_new`] (opaque to C).
pub struct EvscController {
    inner: Box<dyn Controller + Send>,
    /// The same controller as new: `Controller::reset` of the NMPC keeps the lower layer's warm
    /// start (a difference of about 1e-13 N·m after a reset), a new one does not.
    fresh: Factory,
    /// A panic left the controller in an unknown state: refused until reset.
    poisoned: bool,
    /// The period it must be stepped at (`upper.ts`) [s].
    period: f64,
}

thread_local! {
    /// The last call's error on this thread ("" after a call that succeeded).
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Sets this thread's last error to `message` (a NUL inside becomes `?`).
fn set_error(message: &str) {
    let text = CString::new(message.replace('\0', "?")).unwrap_or_default();
    // `try_with`: never a panic, also from a thread-local destructor at thread exit (the text is
    // then lost).
    let _ = LAST_ERROR.try_with(|e| *e.borrow_mut() = text);
}

fn clear_error() {
    let _ = LAST_ERROR.try_with(|e| {
        let mut e = e.borrow_mut();
        if !e.as_bytes().is_empty() {
            *e = CString::default();
        }
    });
}

/// `code` with `message` as the last error.
fn fail(code: i32, message: impl AsRef<str>) -> i32 {
    set_error(message.as_ref());
    code
}

/// Runs an entry: the last error cleared, a panic caught into [`EVSC_ERR_INTERNAL`].
fn entry(f: impl FnOnce() -> i32) -> i32 {
    clear_error();
    guard(f, |what| {
        fail(EVSC_ERR_INTERNAL, format!("internal error (a bug in evsc, please report it): {what}"))
    })
}

/// A C string argument as UTF-8; `what` names it in messages.
///
/// # Safety
///
/// `s` is null or a NUL-terminated string.
unsafe fn utf8<'a>(s: *const c_char, what: &str) -> Result<&'a str, i32> {
    if s.is_null() {
        return Err(fail(EVSC_ERR_NULL, format!("{what} is a null pointer")));
    }
    // SAFETY: the caller's contract.
    let bytes = unsafe { CStr::from_ptr(s) }.to_bytes();
    std::str::from_utf8(bytes).map_err(|e| {
        fail(EVSC_ERR_UTF8, format!("{what} is not UTF-8 (an invalid byte at offset {})", e.valid_up_to()))
    })
}

/// The name [`evsc_controller_new`]'s parameter text goes by in messages.
pub const PARAMS_ORIGIN: &str = "params_toml";

/// The parameter set of `params_toml` (`None`: the defaults) with the input set `inputs`.
pub fn params(params_toml: Option<&str>, inputs: i32) -> Result<SimParams, (i32, String)> {
    let mut p = match params_toml {
        None => SimParams::default(),
        // The CLI's reader of `--params FILE`, on text: a `base = "NAME|FILE"` line amends a
        // built-in set (or a file relative to the working directory).
        Some(text) => evsc_sim::params::load_str(text, std::path::Path::new(PARAMS_ORIGIN))
            .map_err(|e| (EVSC_ERR_PARAMS, e.to_string()))?,
    };
    match inputs {
        EVSC_INPUTS_PARAMS => {}
        EVSC_INPUTS_STATES => p.estimation.enabled = false,
        EVSC_INPUTS_SENSORS => p.estimation.enabled = true,
        _ => {
            return Err((
                EVSC_ERR_ARGUMENT,
                format!(
                    "inputs = {inputs} is outside the allowed values {EVSC_INPUTS_PARAMS} (EVSC_INPUTS_PARAMS: as \
                     [estimation] enabled says), {EVSC_INPUTS_STATES} (EVSC_INPUTS_STATES), \
                     {EVSC_INPUTS_SENSORS} (EVSC_INPUTS_SENSORS)"
                ),
            ))
        }
    }
    p.validate().map_err(|e| (EVSC_ERR_PARAMS, format!("{PARAMS_ORIGIN}: {e}")))?;
    Ok(p)
}

/// Makes controller `name` (`off`, `esc`, `fixed`, `adaptive`, … : [`evsc_controller_names`])
/// over the defaults (`params_toml` null) or over the parameter file's text `params_toml` (the
/// format `evsc params show` prints and `--params FILE` reads; keys left out keep their defaults),
/// on the input set `inputs` (`EVSC_INPUTS_PARAMS`, `EVSC_INPUTS_STATES`, `EVSC_INPUTS_SENSORS`),
/// and stores the new handle in `*out`. Returns `EVSC_OK`, or `EVSC_ERR_NULL`, `EVSC_ERR_UTF8`,
/// `EVSC_ERR_UNKNOWN_CONTROLLER`, `EVSC_ERR_PARAMS`, `EVSC_ERR_ARGUMENT` with `*out` set to null
/// and the reason in [`evsc_last_error`]. Free the handle with [`evsc_controller_free`].
///
/// # Safety
///
/// `name` must be a NUL-terminated string, `params_toml` null or one, `out` valid for a write.
#[no_mangle]
pub unsafe extern "C" fn evsc_controller_new(
    name: *const c_char,
    params_toml: *const c_char,
    inputs: i32,
    out: *mut *mut EvscController,
) -> i32 {
    entry(|| {
        if out.is_null() {
            return fail(EVSC_ERR_NULL, "out (where the handle goes) is a null pointer");
        }
        // SAFETY: `out` is valid for a write (the caller's contract).
        unsafe { out.write(std::ptr::null_mut()) };
        // SAFETY: the caller's contract.
        let name = match unsafe { utf8(name, "name") } {
            Ok(n) => n,
            Err(code) => return code,
        };
        let text = if params_toml.is_null() {
            None
        } else {
            // SAFETY: the caller's contract.
            match unsafe { utf8(params_toml, PARAMS_ORIGIN) } {
                Ok(t) => Some(t),
                Err(code) => return code,
            }
        };
        // The name first: an unknown controller is said as such whatever the parameters.
        if !evsc_campaign::controllers::available().contains(&name) {
            let e = evsc_campaign::controllers::make(name, &SimParams::default()).err();
            let message = e.map_or_else(|| format!("unknown controller `{name}`"), |e| e.to_string());
            return fail(EVSC_ERR_UNKNOWN_CONTROLLER, message);
        }
        let p = match params(text, inputs) {
            Ok(p) => p,
            Err((code, message)) => return fail(code, message),
        };
        match evsc_campaign::controllers::make(name, &p) {
            Ok(inner) => {
                let name = name.to_string();
                let fresh: Factory = Box::new(move || {
                    // The name and the parameters made one already.
                    evsc_campaign::controllers::make(&name, &p).unwrap_or_else(|e| panic!("{e}"))
                });
                let c = Box::new(EvscController { inner, fresh, poisoned: false, period: p.upper.ts });
                // SAFETY: as above.
                unsafe { out.write(Box::into_raw(c)) };
                EVSC_OK
            }
            Err(e) => fail(EVSC_ERR_UNKNOWN_CONTROLLER, e.to_string()),
        }
    })
}

/// Frees a handle of [`evsc_controller_new`]. A null handle is a no-op; a handle freed already
/// (or any other pointer) is undefined behaviour.
///
/// # Safety
///
/// `c` must be null or a live handle of [`evsc_controller_new`], not in use on another thread.
#[no_mangle]
pub unsafe extern "C" fn evsc_controller_free(c: *mut EvscController) {
    entry(|| {
        if !c.is_null() {
            // SAFETY: a live handle of `evsc_controller_new` (the caller's contract), owned here.
            drop(unsafe { Box::from_raw(c) });
        }
        EVSC_OK
    });
}

/// One control step: the controller on `*m` (taken at `m->t`, every period
/// [`evsc_controller_period`]) into `*out`, the additional torques to apply until the next step.
/// Returns `EVSC_OK` (how the controller did is `out->status`: a NaN or implausible value is
/// substituted by its last plausible one, status 5, or without one gives zero torque, status 2;
/// lasting, the safe mode, status 4), or `EVSC_ERR_NULL`, `EVSC_ERR_POISONED`,
/// `EVSC_ERR_INTERNAL`, with `*out` (if not null) zero torque and status 2.
///
/// # Safety
///
/// `c` must be a live handle, not used on another thread during the call; `m` and `out` valid.
#[no_mangle]
pub unsafe extern "C" fn evsc_controller_step(
    c: *mut EvscController,
    m: *const EvscMeasurement,
    out: *mut EvscOutput,
) -> i32 {
    entry(|| {
        if !out.is_null() {
            // SAFETY: `out` is valid for a write (the caller's contract).
            unsafe { out.write(EvscOutput::EMPTY) };
        }
        if c.is_null() || m.is_null() || out.is_null() {
            let what = if c.is_null() {
                "the controller handle"
            } else if m.is_null() {
                "the measurement"
            } else {
                "out (where the output goes)"
            };
            return fail(EVSC_ERR_NULL, format!("{what} is a null pointer"));
        }
        // SAFETY: the caller's contract: a live handle, exclusive for the call; `m` valid.
        let (c, m) = unsafe { (&mut *c, &*m) };
        if c.poisoned {
            return fail(
                EVSC_ERR_POISONED,
                "the controller had an internal error; call evsc_controller_reset before stepping it again",
            );
        }
        let measurement = m.to_measurement();
        let stepped = guard(
            || Ok(c.inner.step(&measurement)),
            |what| {
                Err(format!(
                    "internal error (a bug in evsc, please report it) in the step at t = {}: {what}",
                    m.t
                ))
            },
        );
        match stepped {
            Ok(o) => {
                // SAFETY: as above.
                unsafe { out.write(EvscOutput::from_output(&o)) };
                EVSC_OK
            }
            Err(message) => {
                c.poisoned = true;
                fail(EVSC_ERR_INTERNAL, message)
            }
        }
    })
}

/// Forgets every internal state of the controller (warm starts, filters, the estimator, the
/// plausibility checks' held values and safe mode) and clears a poisoning: the controller is
/// made anew with the same name, parameters and input set, so that it steps bit for bit as a new
/// handle would. `EVSC_OK`, `EVSC_ERR_NULL` or `EVSC_ERR_INTERNAL`.
///
/// # Safety
///
/// `c` must be null or a live handle, not used on another thread during the call.
#[no_mangle]
pub unsafe extern "C" fn evsc_controller_reset(c: *mut EvscController) -> i32 {
    entry(|| {
        if c.is_null() {
            return fail(EVSC_ERR_NULL, "the controller handle is a null pointer");
        }
        // SAFETY: the caller's contract.
        let c = unsafe { &mut *c };
        c.poisoned = true;
        c.inner = (c.fresh)();
        c.poisoned = false;
        EVSC_OK
    })
}

/// The period [s] the controller must be stepped at (`upper.ts` of its parameters, 0.01 s by
/// default), in `*period`. `EVSC_OK` or `EVSC_ERR_NULL`.
///
/// # Safety
///
/// `c` must be null or a live handle; `period` null or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn evsc_controller_period(c: *const EvscController, period: *mut f64) -> i32 {
    entry(|| {
        if c.is_null() || period.is_null() {
            let what = if c.is_null() { "the controller handle" } else { "period" };
            return fail(EVSC_ERR_NULL, format!("{what} is a null pointer"));
        }
        // SAFETY: the caller's contract.
        unsafe { period.write((*c).period) };
        EVSC_OK
    })
}

/// The error of this thread's last call of [`evsc_controller_new`], `_free`, `_step`, `_reset`
/// or `_period`, as NUL-terminated UTF-8: "" when that call succeeded. Never null. Owned by the
/// library and valid until the next of these calls on this thread (copy it to keep it).
#[no_mangle]
pub extern "C" fn evsc_last_error() -> *const c_char {
    guard(
        || LAST_ERROR.try_with(|e| e.borrow().as_ptr()).unwrap_or(c"".as_ptr()),
        |_| c"internal error while reading the last error".as_ptr(),
    )
}

/// The library's version (`0.1.0`), a static NUL-terminated string.
#[no_mangle]
pub extern "C" fn evsc_version() -> *const c_char {
    const VERSION: &CStr =
        match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
            Ok(v) => v,
            Err(_) => c"?",
        };
    VERSION.as_ptr()
}

/// The controller names [`evsc_controller_new`] accepts, comma-separated (`off, fixed, adaptive,
/// esc, …`), a static NUL-terminated string.
#[no_mangle]
pub extern "C" fn evsc_controller_names() -> *const c_char {
    static NAMES: std::sync::OnceLock<CString> = std::sync::OnceLock::new();
    guard(
        || {
            NAMES
                .get_or_init(|| {
                    CString::new(evsc_campaign::controllers::available().join(", ")).unwrap_or_default()
                })
                .as_ptr()
        },
        |_| c"".as_ptr(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use evsc_core::control::{Measurement, Output};

    /// Panics on its second step, until reset.
    struct Panicky(u32);

    impl Controller for Panicky {
        fn name(&self) -> &'static str {
            "panicky"
        }
        fn reset(&mut self) {
            self.0 = 0;
        }
        fn step(&mut self, _: &Measurement) -> Output {
            self.0 += 1;
            assert!(self.0 != 2, "the second step");
            Output::default()
        }
    }

    #[test]
    fn a_panic_is_an_internal_error_and_poisons_the_handle_until_reset() {
        let c = Box::into_raw(Box::new(EvscController {
            inner: Box::new(Panicky(0)),
            fresh: Box::new(|| Box::new(Panicky(0))),
            poisoned: false,
            period: 0.01,
        }));
        let m = EvscMeasurement::default();
        let mut out = EvscOutput::EMPTY;
        let last = || unsafe { CStr::from_ptr(evsc_last_error()) }.to_str().unwrap().to_string();
        // SAFETY (each call): a live handle, valid pointers.
        unsafe {
            assert_eq!(evsc_controller_step(c, &m, &mut out), EVSC_OK);
            assert_eq!(evsc_controller_step(c, &m, &mut out), EVSC_ERR_INTERNAL);
            assert!(last().contains("internal error") && last().contains("the second step"), "{}", last());
            assert_eq!(out.torque_add, [0.0; 4]);
            assert_eq!(evsc_controller_step(c, &m, &mut out), EVSC_ERR_POISONED);
            assert!(last().contains("evsc_controller_reset"), "{}", last());
            assert_eq!(evsc_controller_reset(c), EVSC_OK);
            assert_eq!(evsc_controller_step(c, &m, &mut out), EVSC_OK);
            evsc_controller_free(c);
        }
    }

    #[test]
    fn a_message_with_a_nul_is_kept() {
        set_error("a\0b");
        // SAFETY: never null, NUL-terminated.
        assert_eq!(unsafe { CStr::from_ptr(evsc_last_error()) }.to_str().unwrap(), "a?b");
        clear_error();
    }
}
