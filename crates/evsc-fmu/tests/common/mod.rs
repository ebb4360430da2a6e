//! What the FMU's test files share.

use evsc_fmu::ffi::{CallbackFunctions, Logger};

/// The callbacks a host passes: `logger` (a test's logger function, as a pointer) and no others.
pub fn callbacks(logger: *const ()) -> CallbackFunctions {
    CallbackFunctions {
        // SAFETY: each test's logger has the fixed part of FMI's variadic logger signature (see
        // its comment), and the FMU passes no variadic arguments it reads.
        logger: Some(unsafe { std::mem::transmute::<*const (), Logger>(logger) }),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    }
}
