//! The FMI 3.0 C interface (co-simulation), a thin layer over the same instances, model code and
//! checks as the FMI 2.0 one in [`crate::ffi`]: one library exports both `fmi2…` and `fmi3…`.
//!
//! FMI 3.0 types: Float64 is the FMI 2.0 Real (`f64`), Int32 the Integer (`i32`), String the
//! String; the FMUs have no Boolean variable. All variables are scalars, so `nValues` must equal
//! `nValueReferences`. No clocks, no event mode, no early return, no intermediate update: the
//! controller's sample period `Ts` is declared as `fixedInternalStepSize` and the FMU samples
//! every `Ts` inside a communication step, as the FMI 2.0 one does. Every other function of the
//! standard exists (an importer such as FMPy looks them all up) and returns fmi3Error.

#![allow(clippy::missing_safety_doc)]

use crate::ffi::{
    cstring, enter_initialization, exit_initialization, free_instance, get_values, instantiate, kind_of,
    log3_to, no_boolean, reset, set_values, step, terminate, text, unsupported, with,
    Fmi2Status as Fmi3Status, Instance, Integer, Logger3, Phase, Real, Str, Values, ERROR,
};
use crate::vars::TIME_VR;
use std::ffi::{c_char, c_double, c_int, c_uint, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};

fn same_count(nvr: usize, n_values: usize) -> Result<(), String> {
    if nvr == n_values {
        Ok(())
    } else {
        Err(format!("nValues = {n_values} for {nvr} value references: every variable is a scalar"))
    }
}

/// Float64: the FMI 2.0 Real plus the independent variable time (vr 999), which is read from
/// the instance and cannot be set.
struct Float64;

impl Values for Float64 {
    type Get = f64;
    type Set = f64;
    fn get(i: &mut Instance, vr: &[u32], out: &mut [f64]) -> Result<(), String> {
        for (r, out) in vr.iter().zip(out.iter_mut()) {
            *out = if *r == TIME_VR { i.time } else { Real::get_one(i, *r)? };
        }
        Ok(())
    }
    fn set(i: &mut Instance, vr: &[u32], values: &[f64]) -> Result<(), String> {
        for (r, x) in vr.iter().zip(values) {
            if *r == TIME_VR {
                return Err("time is the independent variable and cannot be set".into());
            }
            Real::set_one(i, *r, *x)?;
        }
        Ok(())
    }
}

/// Every fmi3Get…: the FMI 2.0 getter after checking `nValues`.
unsafe fn get3<V: Values>(
    c: *mut c_void,
    what: &str,
    vr: *const c_uint,
    nvr: usize,
    values: *mut V::Get,
    n_values: usize,
) -> Fmi3Status {
    unsafe {
        with(c, what, |i| {
            same_count(nvr, n_values)?;
            get_values::<V>(i, vr, nvr, values)
        })
    }
}

/// Every fmi3Set…: the FMI 2.0 setter after checking `nValues`.
unsafe fn set3<V: Values>(
    c: *mut c_void,
    what: &str,
    vr: *const c_uint,
    nvr: usize,
    values: *const V::Set,
    n_values: usize,
) -> Fmi3Status {
    unsafe {
        with(c, what, |i| {
            same_count(nvr, n_values)?;
            set_values::<V>(i, vr, nvr, values)
        })
    }
}

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const c_uint,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: Option<Logger3>,
    _intermediate_update: *const c_void,
) -> *mut c_void {
    let made = catch_unwind(AssertUnwindSafe(|| {
        let name = cstring(&unsafe { text(instance_name) });
        let refuse = |msg: String| {
            // SAFETY: the importer's logger.
            unsafe {
                log3_to(
                    log_message,
                    instance_environment,
                    ERROR,
                    &format!("fmi3InstantiateCoSimulation: {msg}"),
                )
            };
            std::ptr::null_mut()
        };
        let kind = match kind_of("instantiationToken", &unsafe { text(instantiation_token) }) {
            Ok(kind) => kind,
            Err(msg) => return refuse(msg),
        };
        if event_mode_used {
            return refuse(format!("{} has no event mode (hasEventMode = false)", kind.model_identifier()));
        }
        instantiate(kind, name, None, log_message, instance_environment, logging_on)
    }));
    made.unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<Logger3>,
) -> *mut c_void {
    let msg = "fmi3InstantiateModelExchange: a co-simulation FMU only";
    unsafe { log3_to(log_message, instance_environment, ERROR, msg) };
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _instantiation_token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    instance_environment: *mut c_void,
    log_message: Option<Logger3>,
    _clock_update: *const c_void,
    _lock_preemption: *const c_void,
    _unlock_preemption: *const c_void,
) -> *mut c_void {
    let msg = "fmi3InstantiateScheduledExecution: a co-simulation FMU only";
    unsafe { log3_to(log_message, instance_environment, ERROR, msg) };
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: *mut c_void) {
    unsafe { free_instance(c) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: *mut c_void,
    logging_on: bool,
    n: usize,
    categories: *const *const c_char,
) -> Fmi3Status {
    unsafe { crate::ffi::fmi2SetDebugLogging(c, logging_on as c_int, n, categories) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: *mut c_void,
    _tolerance_defined: bool,
    _tolerance: c_double,
    start_time: c_double,
    _stop_time_defined: bool,
    _stop_time: c_double,
) -> Fmi3Status {
    unsafe {
        with(c, "fmi3EnterInitializationMode", |i| {
            enter_initialization(i, "fmi3EnterInitializationMode", Some(start_time))
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: *mut c_void) -> Fmi3Status {
    unsafe { with(c, "fmi3ExitInitializationMode", |i| exit_initialization(i, "fmi3ExitInitializationMode")) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(c: *mut c_void) -> Fmi3Status {
    unsafe { with(c, "fmi3Terminate", |i| terminate(i, "fmi3Terminate")) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(c: *mut c_void) -> Fmi3Status {
    unsafe { with(c, "fmi3Reset", reset) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *mut c_double,
    n_values: usize,
) -> Fmi3Status {
    unsafe { get3::<Float64>(c, "fmi3GetFloat64", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *const c_double,
    n_values: usize,
) -> Fmi3Status {
    unsafe { set3::<Float64>(c, "fmi3SetFloat64", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt32(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *mut i32,
    n_values: usize,
) -> Fmi3Status {
    unsafe { get3::<Integer>(c, "fmi3GetInt32", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt32(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *const i32,
    n_values: usize,
) -> Fmi3Status {
    unsafe { set3::<Integer>(c, "fmi3SetInt32", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetString(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *mut *const c_char,
    n_values: usize,
) -> Fmi3Status {
    unsafe { get3::<Str>(c, "fmi3GetString", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetString(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    values: *const *const c_char,
    n_values: usize,
) -> Fmi3Status {
    unsafe { set3::<Str>(c, "fmi3SetString", vr, nvr, values, n_values) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetBoolean(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    _values: *mut bool,
    _n_values: usize,
) -> Fmi3Status {
    unsafe { no_boolean(c, "fmi3GetBoolean", vr, nvr) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetBoolean(
    c: *mut c_void,
    vr: *const c_uint,
    nvr: usize,
    _values: *const bool,
    _n_values: usize,
) -> Fmi3Status {
    unsafe { no_boolean(c, "fmi3SetBoolean", vr, nvr) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    c: *mut c_void,
    t: c_double,
    h: c_double,
    _no_set_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut c_double,
) -> Fmi3Status {
    unsafe {
        with(c, "fmi3DoStep", |i| {
            i.expect(&[Phase::Stepping], "fmi3DoStep")?;
            for p in [event_handling_needed, terminate_simulation, early_return] {
                if !p.is_null() {
                    *p = false;
                }
            }
            if !last_successful_time.is_null() {
                *last_successful_time = i.time;
            }
            let status = step(i, "fmi3DoStep", t, h)?;
            if !last_successful_time.is_null() {
                *last_successful_time = i.time;
            }
            Ok(status)
        })
    }
}

/// The functions of FMI 3.0 that these FMUs do not support: each looks its instance up like the
/// others and returns fmi3Error with a message (the arguments after the instance are not read).
macro_rules! unsupported {
    ($($name:ident($($t:ty),*) $why:literal;)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void $(, _: $t)*) -> Fmi3Status {
            unsafe { unsupported(c, stringify!($name), $why) }
        }
    )*};
}

type P = *const c_void;
type M = *mut c_void;

unsupported! {
    fmi3GetFloat32(P, usize, M, usize) "no Float32 variables";
    fmi3SetFloat32(P, usize, P, usize) "no Float32 variables";
    fmi3GetInt8(P, usize, M, usize) "no Int8 variables";
    fmi3SetInt8(P, usize, P, usize) "no Int8 variables";
    fmi3GetUInt8(P, usize, M, usize) "no UInt8 variables";
    fmi3SetUInt8(P, usize, P, usize) "no UInt8 variables";
    fmi3GetInt16(P, usize, M, usize) "no Int16 variables";
    fmi3SetInt16(P, usize, P, usize) "no Int16 variables";
    fmi3GetUInt16(P, usize, M, usize) "no UInt16 variables";
    fmi3SetUInt16(P, usize, P, usize) "no UInt16 variables";
    fmi3GetUInt32(P, usize, M, usize) "no UInt32 variables";
    fmi3SetUInt32(P, usize, P, usize) "no UInt32 variables";
    fmi3GetInt64(P, usize, M, usize) "no Int64 variables";
    fmi3SetInt64(P, usize, P, usize) "no Int64 variables";
    fmi3GetUInt64(P, usize, M, usize) "no UInt64 variables";
    fmi3SetUInt64(P, usize, P, usize) "no UInt64 variables";
    fmi3GetBinary(P, usize, M, M, usize) "no Binary variables";
    fmi3SetBinary(P, usize, P, P, usize) "no Binary variables";
    fmi3GetClock(P, usize, M) "no clocks";
    fmi3SetClock(P, usize, P) "no clocks";
    fmi3GetIntervalDecimal(P, usize, M, M) "no clocks";
    fmi3GetIntervalFraction(P, usize, M, M, M) "no clocks";
    fmi3GetShiftDecimal(P, usize, M) "no clocks";
    fmi3GetShiftFraction(P, usize, M, M) "no clocks";
    fmi3SetIntervalDecimal(P, usize, P) "no clocks";
    fmi3SetIntervalFraction(P, usize, P, P) "no clocks";
    fmi3SetShiftDecimal(P, usize, P) "no clocks";
    fmi3SetShiftFraction(P, usize, P, P) "no clocks";
    fmi3EvaluateDiscreteStates() "no event mode";
    fmi3UpdateDiscreteStates(M, M, M, M, M, M) "no event mode";
    fmi3EnterEventMode() "hasEventMode = false";
    fmi3EnterStepMode() "no event mode: step mode follows fmi3ExitInitializationMode";
    fmi3EnterConfigurationMode() "no structural parameters";
    fmi3ExitConfigurationMode() "no structural parameters";
    fmi3GetNumberOfVariableDependencies(u32, M) "dependencies are in the model description";
    fmi3GetVariableDependencies(u32, M, M, M, M, usize) "dependencies are in the model description";
    fmi3GetFMUState(M) "canGetAndSetFMUState = false";
    fmi3SetFMUState(P) "canGetAndSetFMUState = false";
    fmi3FreeFMUState(M) "canGetAndSetFMUState = false";
    fmi3SerializedFMUStateSize(P, M) "canSerializeFMUState = false";
    fmi3SerializeFMUState(P, M, usize) "canSerializeFMUState = false";
    fmi3DeserializeFMUState(P, usize, M) "canSerializeFMUState = false";
    fmi3GetDirectionalDerivative(P, usize, P, usize, P, usize, M, usize) "providesDirectionalDerivatives = false";
    fmi3GetAdjointDerivative(P, usize, P, usize, P, usize, M, usize) "providesAdjointDerivatives = false";
    fmi3GetOutputDerivatives(P, usize, P, M, usize) "maxOutputDerivativeOrder = 0";
    fmi3ActivateModelPartition(u32, c_double) "not scheduled execution";
    fmi3EnterContinuousTimeMode() "not model exchange";
    fmi3CompletedIntegratorStep(bool, M, M) "not model exchange";
    fmi3SetTime(c_double) "not model exchange";
    fmi3SetContinuousStates(P, usize) "not model exchange";
    fmi3GetContinuousStateDerivatives(M, usize) "not model exchange";
    fmi3GetEventIndicators(M, usize) "not model exchange";
    fmi3GetContinuousStates(M, usize) "not model exchange";
    fmi3GetNominalsOfContinuousStates(M, usize) "not model exchange";
    fmi3GetNumberOfEventIndicators(M) "not model exchange";
    fmi3GetNumberOfContinuousStates(M) "not model exchange";
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::{self, OK};
    use crate::vars::{self, Causality, Type};
    use crate::Kind;
    use std::ffi::CStr;

    unsafe fn instantiate3(kind: Kind) -> *mut c_void {
        let token = cstring(kind.guid());
        let n = std::ptr::null();
        unsafe {
            fmi3InstantiateCoSimulation(
                c"c3".as_ptr(),
                token.as_ptr(),
                c"".as_ptr(),
                false,
                false,
                false,
                false,
                n,
                0,
                std::ptr::null_mut(),
                None,
                std::ptr::null(),
            )
        }
    }

    #[test]
    fn fmi3_steps_the_same_model_as_fmi2_bit_for_bit() {
        let guid = cstring(Kind::Controller.guid());
        unsafe {
            let c2 =
                ffi::fmi2Instantiate(c"c2".as_ptr(), 1, guid.as_ptr(), c"".as_ptr(), std::ptr::null(), 0, 0);
            let c3 = instantiate3(Kind::Controller);
            assert!(!c2.is_null() && !c3.is_null());
            let mode = [vars::C_MODE];
            assert_eq!(ffi::fmi2SetInteger(c2, mode.as_ptr(), 1, [2].as_ptr()), OK);
            assert_eq!(fmi3SetInt32(c3, mode.as_ptr(), 1, [2].as_ptr(), 1), OK);
            assert_eq!(fmi3SetInt32(c3, mode.as_ptr(), 1, [2].as_ptr(), 2), ERROR, "nValues must match");
            assert_eq!(ffi::fmi2EnterInitializationMode(c2), OK);
            assert_eq!(fmi3EnterInitializationMode(c3, false, 0.0, 0.0, false, 0.0), OK);
            assert_eq!(ffi::fmi2ExitInitializationMode(c2), OK);
            assert_eq!(fmi3ExitInitializationMode(c3), OK);
            let outputs: Vec<u32> = vars::CONTROLLER
                .iter()
                .filter(|v| v.causality == Causality::Output && v.ty == Type::Real && v.vr != 110)
                .map(|v| v.vr)
                .collect();
            let inputs: Vec<u32> = (0..vars::C_INPUT_COUNT as u32).collect();
            let (mut y2, mut y3) = (vec![0.0; outputs.len()], vec![0.0; outputs.len()]);
            for k in 0..20 {
                let t = k as f64 * 0.01;
                let mut u = [20.0, 0.1, 0.2, 0.0, 0.05, 66.0, 66.0, 66.0, 66.0, 40.0, 0.8, 4.0];
                u[4] = 0.05 * (t * 6.0).sin();
                assert_eq!(ffi::fmi2SetReal(c2, inputs.as_ptr(), inputs.len(), u.as_ptr()), OK);
                assert_eq!(fmi3SetFloat64(c3, inputs.as_ptr(), inputs.len(), u.as_ptr(), u.len()), OK);
                assert_eq!(ffi::fmi2DoStep(c2, t, 0.01, 1), OK);
                let (mut ev, mut term, mut early, mut last) = (true, true, true, -1.0);
                let s = fmi3DoStep(c3, t, 0.01, true, &mut ev, &mut term, &mut early, &mut last);
                assert_eq!(s, OK);
                assert!(!ev && !term && !early);
                assert_eq!(last, t + 0.01);
                assert_eq!(ffi::fmi2GetReal(c2, outputs.as_ptr(), outputs.len(), y2.as_mut_ptr()), OK);
                let n = outputs.len();
                assert_eq!(fmi3GetFloat64(c3, outputs.as_ptr(), n, y3.as_mut_ptr(), n), OK);
                assert_eq!(
                    y2.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    y3.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
                );
            }
            let mut time = 0.0;
            assert_eq!(fmi3GetFloat64(c3, &vars::TIME_VR, 1, &mut time, 1), OK);
            assert!((time - 0.2).abs() < 1e-12);
            let (mut s2, mut s3) = (0, 0);
            assert_eq!(ffi::fmi2GetInteger(c2, &vars::C_STATUS, 1, &mut s2), OK);
            assert_eq!(fmi3GetInt32(c3, &vars::C_STATUS, 1, &mut s3, 1), OK);
            assert_eq!(s2, s3);
            assert_eq!(fmi3GetFloat32(c3, std::ptr::null(), 0, std::ptr::null_mut(), 0), ERROR);
            assert_eq!(fmi3Terminate(c3), OK);
            assert_eq!(fmi3Reset(c3), OK);
            assert_eq!(fmi3EnterInitializationMode(c3, false, 0.0, 1.0, false, 0.0), OK);
            fmi3FreeInstance(c3);
            assert_eq!(fmi3Terminate(c3), ERROR, "freed");
            ffi::fmi2FreeInstance(c2);
        }
    }

    #[test]
    fn fmi3_refuses_a_foreign_token_and_the_other_interface_types() {
        unsafe {
            let n = std::ptr::null();
            let c = fmi3InstantiateCoSimulation(
                c"x".as_ptr(),
                c"{00000000-0000-0000-0000-000000000000}".as_ptr(),
                c"".as_ptr(),
                false,
                false,
                false,
                false,
                n,
                0,
                std::ptr::null_mut(),
                None,
                std::ptr::null(),
            );
            assert!(c.is_null());
            let token = cstring(Kind::Plant.guid());
            let me = fmi3InstantiateModelExchange(
                c"x".as_ptr(),
                token.as_ptr(),
                c"".as_ptr(),
                false,
                false,
                std::ptr::null_mut(),
                None,
            );
            assert!(me.is_null());
            let p = instantiate3(Kind::Plant);
            assert!(!p.is_null());
            fmi3FreeInstance(p);
        }
        assert_eq!(unsafe { CStr::from_ptr(fmi3GetVersion()) }, c"3.0");
    }
}
