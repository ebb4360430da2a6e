//! The FMI 2.0 C interface (co-simulation). Every function checks its instance and the calling
//! state, turns errors into fmi2Error with a message through the importer's logger, and catches
//! panics so that none crosses into the importer. Functions the FMU does not support (FMU state,
//! directional derivatives, input interpolation, asynchronous steps) return fmi2Error.
//!
//! The component handed to the importer is an opaque handle, never reused, looked up in a
//! registry of live instances at every entry: a null, stale (after fmi2FreeInstance) or foreign
//! component is fmi2Error (nothing for the void fmi2FreeInstance) and is never dereferenced.

#![allow(clippy::missing_safety_doc)]

use crate::vars::{self, Causality, Type};
use crate::{new_model, Kind, Model};
use std::collections::BTreeMap;
use std::ffi::{c_char, c_double, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Mutex, MutexGuard};

pub type Fmi2Status = c_int;
pub const OK: Fmi2Status = 0;
pub const WARNING: Fmi2Status = 1;
pub const DISCARD: Fmi2Status = 2;
pub const ERROR: Fmi2Status = 3;
/// Never returned: a failure of one instance is fmi2Error.
pub const FATAL: Fmi2Status = 4;

/// fmi2Type: fmi2ModelExchange = 0, fmi2CoSimulation = 1.
const CO_SIMULATION: c_int = 1;

/// `fmi2CallbackLogger`.
pub type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char, ...);

/// `fmi3LogMessageCallback` (FMI 3.0: no instance name, no format).
pub type Logger3 = unsafe extern "C" fn(*mut c_void, Fmi2Status, *const c_char, *const c_char);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    pub component_environment: *mut c_void,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Phase {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
    /// After an internal error: only fmi2Reset and fmi2FreeInstance.
    Broken,
}

pub(crate) struct Instance {
    pub(crate) kind: Kind,
    pub(crate) name: CString,
    pub(crate) logger: Option<Logger>,
    /// The FMI 3.0 logger, for an instance made by fmi3InstantiateCoSimulation.
    pub(crate) logger3: Option<Logger3>,
    pub(crate) env: *mut c_void,
    pub(crate) logging_on: bool,
    pub(crate) phase: Phase,
    pub(crate) model: Box<dyn Model>,
    pub(crate) start_time: f64,
    pub(crate) time: f64,
    pub(crate) last_step: Fmi2Status,
    /// Storage behind the pointers fmi2GetString hands out (valid until the next call).
    pub(crate) strings: Vec<CString>,
}

pub(crate) fn cstring(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

/// An importer's string, null read as empty.
pub(crate) unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: a NUL-terminated string from the importer.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// The log category of a status, the same in FMI 2.0 and 3.0.
fn category(status: Fmi2Status) -> &'static CStr {
    match status {
        OK => c"logAll",
        WARNING => c"logStatusWarning",
        _ => c"logStatusError",
    }
}

pub(crate) unsafe fn log_to(
    logger: Option<Logger>,
    env: *mut c_void,
    name: &CStr,
    status: Fmi2Status,
    msg: &str,
) {
    if let Some(f) = logger {
        let m = cstring(msg);
        // The message goes through "%s" so that a '%' in it is not read as a format.
        unsafe { f(env, name.as_ptr(), status, category(status).as_ptr(), c"%s".as_ptr(), m.as_ptr()) };
    }
}

/// The FMI 3.0 logger: category and message, no format.
pub(crate) unsafe fn log3_to(logger: Option<Logger3>, env: *mut c_void, status: Fmi2Status, msg: &str) {
    if let Some(f) = logger {
        let m = cstring(msg);
        unsafe { f(env, status, category(status).as_ptr(), m.as_ptr()) };
    }
}

impl Instance {
    pub(crate) fn log(&self, status: Fmi2Status, msg: &str) {
        if status != OK || self.logging_on {
            // SAFETY: the logger and environment are the importer's, given at instantiation.
            unsafe {
                if self.logger3.is_some() {
                    log3_to(self.logger3, self.env, status, msg)
                } else {
                    log_to(self.logger, self.env, &self.name, status, msg)
                }
            };
        }
    }

    pub(crate) fn var(&self, vr: u32, ty: Type) -> Result<&'static vars::Var, String> {
        vars::find(vars::table(self.kind), vr, ty).ok_or_else(|| {
            format!("no {ty:?} variable with value reference {vr} in {}", self.kind.model_identifier())
        })
    }

    /// Whether a variable may be set now.
    pub(crate) fn check_set(&self, vr: u32, ty: Type) -> Result<(), String> {
        let v = self.var(vr, ty)?;
        match (v.causality, self.phase) {
            (Causality::Output, _) => Err(format!("{} is an output and cannot be set", v.name)),
            (Causality::Parameter, Phase::Instantiated | Phase::Initialization) => Ok(()),
            (Causality::Parameter, _) => {
                Err(format!("parameter {} can only be set before fmi2ExitInitializationMode", v.name))
            }
            (Causality::Input, Phase::Instantiated | Phase::Initialization | Phase::Stepping) => Ok(()),
            (Causality::Input, _) => Err(format!("input {} cannot be set after fmi2Terminate", v.name)),
        }
    }

    pub(crate) fn expect(&self, phases: &[Phase], what: &str) -> Result<(), String> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(format!("{what} is not allowed in the {:?} state", self.phase))
        }
    }
}

/// The live instances: handle → the instance's address (from `Box::into_raw`). Handles count up
/// from 1 and are never reused, so a stale handle cannot designate a later instance either.
struct Registry {
    next: usize,
    live: BTreeMap<usize, usize>,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry { next: 1, live: BTreeMap::new() });

fn registry() -> MutexGuard<'static, Registry> {
    // Nothing panics while the lock is held; a poisoned lock still holds a consistent map.
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// The model a GUID (FMI 3.0: instantiationToken, named by `label`) designates.
pub(crate) fn kind_of(label: &str, guid: &str) -> Result<Kind, String> {
    Kind::from_guid(guid).ok_or_else(|| {
        format!(
            "{label} {guid} is neither the controller's {} nor the plant's {}: the modelDescription.xml does not belong to this binary",
            Kind::Controller.guid(),
            Kind::Plant.guid()
        )
    })
}

/// A new instance of `kind`, registered: its handle. Exactly one of the loggers is set.
pub(crate) fn instantiate(
    kind: Kind,
    name: CString,
    logger: Option<Logger>,
    logger3: Option<Logger3>,
    env: *mut c_void,
    logging_on: bool,
) -> *mut c_void {
    register(Box::new(Instance {
        kind,
        name,
        logger,
        logger3,
        env,
        logging_on,
        phase: Phase::Instantiated,
        model: new_model(kind),
        start_time: 0.0,
        time: 0.0,
        last_step: OK,
        strings: Vec::new(),
    }))
}

/// Registers a new instance and returns its handle.
fn register(inst: Box<Instance>) -> *mut c_void {
    let mut r = registry();
    let handle = r.next;
    r.next += 1;
    r.live.insert(handle, Box::into_raw(inst) as usize);
    handle as *mut c_void
}

/// The instance behind a live handle; None for null, freed or unknown handles.
fn lookup(c: *mut c_void) -> Option<*mut Instance> {
    registry().live.get(&(c as usize)).map(|&p| p as *mut Instance)
}

fn panic_text(e: &(dyn std::any::Any + Send)) -> String {
    e.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| e.downcast_ref::<String>().cloned())
        .unwrap_or_default()
}

/// Runs `f` on the instance behind `c`: errors are logged and returned as fmi2Error. A panic is
/// an error of this instance only (fmi2Error, not fmi2Fatal, which would end every instance in the
/// process): it is logged and leaves the instance broken, where only getters, fmi2Reset and
/// fmi2FreeInstance are allowed.
pub(crate) unsafe fn with(
    c: *mut c_void,
    what: &str,
    f: impl FnOnce(&mut Instance) -> Result<Fmi2Status, String>,
) -> Fmi2Status {
    // Null, freed or foreign: there is no instance, and so no logger, to tell.
    let Some(p) = lookup(c) else {
        return ERROR;
    };
    // SAFETY: a live instance made by fmi2Instantiate; FMI 2.0 forbids concurrent calls on one
    // instance, and fmi2FreeInstance removes it from the registry before dropping it.
    let inst = unsafe { &mut *p };
    let allowed_when_broken = matches!(what, "fmi2Reset" | "fmi3Reset")
        || what.starts_with("fmi2Get")
        || what.starts_with("fmi3Get");
    if inst.phase == Phase::Broken && !allowed_when_broken {
        inst.log(
            ERROR,
            &format!("{what}: the instance failed earlier; only getters, fmi2Reset and fmi2FreeInstance are allowed"),
        );
        return ERROR;
    }
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(Ok(status)) => status,
        Ok(Err(msg)) => {
            inst.log(ERROR, &format!("{what}: {msg}"));
            ERROR
        }
        Err(e) => {
            inst.phase = Phase::Broken;
            inst.log(ERROR, &format!("{what}: internal error: {}", panic_text(e.as_ref())));
            ERROR
        }
    }
}

pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err("a null array was passed".into());
    }
    // SAFETY: the importer passes arrays of n elements.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err("a null array was passed".into());
    }
    // SAFETY: as above.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    _resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the importer passes NUL-terminated strings and its callback struct, or null.
        let name = if instance_name.is_null() {
            c"".into()
        } else {
            unsafe { CStr::from_ptr(instance_name) }.to_owned()
        };
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            unsafe { ((*functions).logger, (*functions).component_environment) }
        };
        let refuse = |msg: String| {
            // SAFETY: the importer's logger.
            unsafe { log_to(logger, env, &name, ERROR, &format!("fmi2Instantiate: {msg}")) };
            std::ptr::null_mut()
        };
        let kind = match kind_of("GUID", &unsafe { text(guid) }) {
            Ok(kind) => kind,
            Err(msg) => return refuse(msg),
        };
        if fmu_type != CO_SIMULATION {
            return refuse(format!(
                "fmuType {fmu_type}: {} is a co-simulation FMU only (fmi2CoSimulation = 1)",
                kind.model_identifier()
            ));
        }
        instantiate(kind, name, logger, None, env, logging_on != 0)
    }));
    made.unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    unsafe { free_instance(c) }
}

/// Frees the instance behind a live handle; anything else is ignored.
pub(crate) unsafe fn free_instance(c: *mut c_void) {
    // A null, stale or foreign component is ignored: the instance is freed once, by its handle.
    let Some(p) = registry().live.remove(&(c as usize)) else {
        return;
    };
    // SAFETY: made by Box::into_raw in fmi2Instantiate and just removed from the registry, so no
    // later call reaches it.
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(p as *mut Instance) })));
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: c_int,
    n: usize,
    categories: *const *const c_char,
) -> Fmi2Status {
    unsafe {
        with(c, "fmi2SetDebugLogging", |i| {
            // Warnings and errors always reach the logger; the informational messages (logAll)
            // only when asked for, by no category list or by one that names logAll.
            let mut all = n == 0;
            for &p in slice(categories, n)? {
                match text(p).as_str() {
                    "logAll" => all = true,
                    "logStatusWarning" | "logStatusError" => {}
                    other => return Err(format!("unknown log category `{other}`; the FMU has logStatusWarning, logStatusError, logAll")),
                }
            }
            i.logging_on = logging_on != 0 && all;
            Ok(OK)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: c_int,
    _tolerance: c_double,
    start_time: c_double,
    _stop_time_defined: c_int,
    _stop_time: c_double,
) -> Fmi2Status {
    unsafe {
        with(c, "fmi2SetupExperiment", |i| {
            i.expect(&[Phase::Instantiated], "fmi2SetupExperiment")?;
            set_start_time(i, start_time)?;
            Ok(OK)
        })
    }
}

// The bodies of the calls FMI 2.0 and 3.0 have in common; `what` names the caller in messages.

/// FMI 3.0 passes the start time to fmi3EnterInitializationMode, FMI 2.0 to fmi2SetupExperiment.
fn set_start_time(i: &mut Instance, start_time: f64) -> Result<(), String> {
    if !start_time.is_finite() {
        return Err(format!("startTime = {start_time} is not finite"));
    }
    i.start_time = start_time;
    i.time = start_time;
    Ok(())
}

/// `start_time`: FMI 3.0's, checked after the state as FMI 2.0's in fmi2SetupExperiment.
pub(crate) fn enter_initialization(
    i: &mut Instance,
    what: &str,
    start_time: Option<f64>,
) -> Result<Fmi2Status, String> {
    i.expect(&[Phase::Instantiated], what)?;
    if let Some(t) = start_time {
        set_start_time(i, t)?;
    }
    i.phase = Phase::Initialization;
    Ok(OK)
}

pub(crate) fn exit_initialization(i: &mut Instance, what: &str) -> Result<Fmi2Status, String> {
    i.expect(&[Phase::Initialization], what)?;
    if let Some(w) = i.model.initialize(i.start_time)? {
        i.log(WARNING, &w);
    }
    // Straight into step mode (FMI 3.0: no event mode).
    i.phase = Phase::Stepping;
    i.log(OK, &format!("{} initialized at t = {}", i.kind.model_identifier(), i.start_time));
    Ok(OK)
}

pub(crate) fn terminate(i: &mut Instance, what: &str) -> Result<Fmi2Status, String> {
    i.expect(&[Phase::Initialization, Phase::Stepping], what)?;
    i.phase = Phase::Terminated;
    Ok(OK)
}

pub(crate) fn reset(i: &mut Instance) -> Result<Fmi2Status, String> {
    // As if just instantiated: parameters and inputs back to their start values.
    i.model = new_model(i.kind);
    i.phase = Phase::Instantiated;
    i.start_time = 0.0;
    i.time = 0.0;
    i.last_step = OK;
    Ok(OK)
}

/// One communication step from `t` (the state already checked): the status, or the error.
pub(crate) fn step(i: &mut Instance, what: &str, t: f64, h: f64) -> Result<Fmi2Status, String> {
    // No rollback and no skipping: each step starts where the last one ended.
    if (t - i.time).abs() > 1e-9 * t.abs().max(1.0) {
        return Err(format!(
            "currentCommunicationPoint = {t} does not continue from the FMU's time {}",
            i.time
        ));
    }
    let status = match i.model.do_step(t, h) {
        Ok(None) => OK,
        Ok(Some(w)) => {
            i.log(WARNING, &format!("{what} at t = {t}: {w}"));
            WARNING
        }
        Err(e) => {
            i.last_step = ERROR;
            return Err(format!("at t = {t}: {e}"));
        }
    };
    i.time = t + h;
    i.last_step = status;
    Ok(status)
}

/// A variable type, read and written an array at a time by both interfaces' getters and setters;
/// `Get` and `Set` are the elements of the importer's arrays.
pub(crate) trait Values {
    type Get;
    type Set;
    fn get(i: &mut Instance, vr: &[u32], out: &mut [Self::Get]) -> Result<(), String>;
    fn set(i: &mut Instance, vr: &[u32], values: &[Self::Set]) -> Result<(), String>;
}

/// FMI 2.0 Real, FMI 3.0 Float64 (`f64`).
pub(crate) struct Real;
/// FMI 2.0 Integer, FMI 3.0 Int32 (`i32`).
pub(crate) struct Integer;
/// String in both (the getters hand out pointers into `Instance::strings`).
pub(crate) struct Str;

impl Real {
    pub(crate) fn get_one(i: &Instance, vr: u32) -> Result<f64, String> {
        i.var(vr, Type::Real)?;
        i.model.get_real(vr)
    }

    pub(crate) fn set_one(i: &mut Instance, vr: u32, x: f64) -> Result<(), String> {
        i.check_set(vr, Type::Real)?;
        i.model.set_real(vr, x)
    }
}

impl Values for Real {
    type Get = f64;
    type Set = f64;
    fn get(i: &mut Instance, vr: &[u32], out: &mut [f64]) -> Result<(), String> {
        for (r, out) in vr.iter().zip(out.iter_mut()) {
            *out = Real::get_one(i, *r)?;
        }
        Ok(())
    }
    fn set(i: &mut Instance, vr: &[u32], values: &[f64]) -> Result<(), String> {
        for (r, x) in vr.iter().zip(values) {
            Real::set_one(i, *r, *x)?;
        }
        Ok(())
    }
}

impl Values for Integer {
    type Get = c_int;
    type Set = c_int;
    fn get(i: &mut Instance, vr: &[u32], out: &mut [c_int]) -> Result<(), String> {
        for (r, out) in vr.iter().zip(out.iter_mut()) {
            i.var(*r, Type::Integer)?;
            *out = i.model.get_integer(*r)?;
        }
        Ok(())
    }
    fn set(i: &mut Instance, vr: &[u32], values: &[c_int]) -> Result<(), String> {
        for (r, x) in vr.iter().zip(values) {
            i.check_set(*r, Type::Integer)?;
            i.model.set_integer(*r, *x)?;
        }
        Ok(())
    }
}

impl Values for Str {
    type Get = *const c_char;
    type Set = *const c_char;
    fn get(i: &mut Instance, vr: &[u32], out: &mut [*const c_char]) -> Result<(), String> {
        i.strings.clear();
        for r in vr {
            i.var(*r, Type::String)?;
            let s = i.model.get_string(*r)?;
            i.strings.push(cstring(&s));
        }
        // The pointers only once every string is read, so that an error leaves `out` untouched.
        for (out, s) in out.iter_mut().zip(&i.strings) {
            *out = s.as_ptr();
        }
        Ok(())
    }
    fn set(i: &mut Instance, vr: &[u32], values: &[*const c_char]) -> Result<(), String> {
        for (r, p) in vr.iter().zip(values) {
            i.check_set(*r, Type::String)?;
            // SAFETY: NUL-terminated strings from the importer; null is read as empty.
            i.model.set_string(*r, &unsafe { text(*p) })?;
        }
        Ok(())
    }
}

/// The getter of `V` on the importer's arrays of `n` elements.
pub(crate) unsafe fn get_values<V: Values>(
    i: &mut Instance,
    vr: *const c_uint,
    n: usize,
    value: *mut V::Get,
) -> Result<Fmi2Status, String> {
    let (vr, value) = unsafe { (slice(vr, n)?, slice_mut(value, n)?) };
    V::get(i, vr, value)?;
    Ok(OK)
}

/// The setter of `V` on the importer's arrays of `n` elements.
pub(crate) unsafe fn set_values<V: Values>(
    i: &mut Instance,
    vr: *const c_uint,
    n: usize,
    value: *const V::Set,
) -> Result<Fmi2Status, String> {
    let (vr, value) = unsafe { (slice(vr, n)?, slice(value, n)?) };
    V::set(i, vr, value)?;
    Ok(OK)
}

/// No Boolean variables: an empty call is fine, any value reference is an error.
pub(crate) unsafe fn no_boolean(c: *mut c_void, what: &str, vr: *const c_uint, n: usize) -> Fmi2Status {
    unsafe {
        with(c, what, |_| match slice(vr, n)?.first() {
            None => Ok(OK),
            Some(r) => Err(format!("no Boolean variable with value reference {r}")),
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, "fmi2EnterInitializationMode", |i| {
            enter_initialization(i, "fmi2EnterInitializationMode", None)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2ExitInitializationMode", |i| exit_initialization(i, "fmi2ExitInitializationMode")) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2Terminate", |i| terminate(i, "fmi2Terminate")) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Fmi2Status {
    unsafe { with(c, "fmi2Reset", reset) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut c_double,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetReal", |i| get_values::<Real>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut c_int,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetInteger", |i| get_values::<Integer>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    _value: *mut c_int,
) -> Fmi2Status {
    unsafe { no_boolean(c, "fmi2GetBoolean", vr, n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut *const c_char,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetString", |i| get_values::<Str>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *const c_double,
) -> Fmi2Status {
    unsafe { with(c, "fmi2SetReal", |i| set_values::<Real>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *const c_int,
) -> Fmi2Status {
    unsafe { with(c, "fmi2SetInteger", |i| set_values::<Integer>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    _value: *const c_int,
) -> Fmi2Status {
    unsafe { no_boolean(c, "fmi2SetBoolean", vr, n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *const *const c_char,
) -> Fmi2Status {
    unsafe { with(c, "fmi2SetString", |i| set_values::<Str>(i, vr, n, value)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: *mut c_void,
    t: c_double,
    h: c_double,
    _no_set_prior: c_int,
) -> Fmi2Status {
    unsafe {
        with(c, "fmi2DoStep", |i| {
            i.expect(&[Phase::Stepping], "fmi2DoStep")?;
            step(i, "fmi2DoStep", t, h)
        })
    }
}

pub(crate) unsafe fn unsupported(c: *mut c_void, what: &str, why: &str) -> Fmi2Status {
    unsafe { with(c, what, |_| Err(format!("not supported ({why})"))) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2CancelStep", "steps are not asynchronous") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _value: *const c_double,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const c_uint,
    _n: usize,
    _order: *const c_int,
    _value: *mut c_double,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder = 0") }
}

/// fmi2StatusKind values.
const DO_STEP_STATUS: c_int = 0;
const LAST_SUCCESSFUL_TIME: c_int = 2;
const TERMINATED: c_int = 3;

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, kind: c_int, value: *mut Fmi2Status) -> Fmi2Status {
    unsafe {
        with(c, "fmi2GetStatus", |i| match (kind, value.is_null()) {
            (DO_STEP_STATUS, false) => {
                *value = i.last_step;
                Ok(OK)
            }
            _ => Ok(DISCARD),
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, value: *mut c_double) -> Fmi2Status {
    unsafe {
        with(c, "fmi2GetRealStatus", |i| match (kind, value.is_null()) {
            (LAST_SUCCESSFUL_TIME, false) => {
                *value = i.time;
                Ok(OK)
            }
            _ => Ok(DISCARD),
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut c_int,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetIntegerStatus", |_| Ok(DISCARD)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: *mut c_void, kind: c_int, value: *mut c_int) -> Fmi2Status {
    unsafe {
        with(c, "fmi2GetBooleanStatus", |_| match (kind, value.is_null()) {
            (TERMINATED, false) => {
                *value = 0;
                Ok(OK)
            }
            _ => Ok(DISCARD),
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Fmi2Status {
    unsafe { with(c, "fmi2GetStringStatus", |_| Ok(DISCARD)) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, _state: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetFMUstate", "canGetAndSetFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, _state: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetFMUstate", "canGetAndSetFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, _state: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2FreeFMUstate", "canGetAndSetFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: *mut c_void,
    _state: *mut c_void,
    _size: *mut usize,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializedFMUstateSize", "canSerializeFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    _state: *mut c_void,
    _bytes: *mut c_char,
    _size: usize,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializeFMUstate", "canSerializeFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _bytes: *const c_char,
    _size: usize,
    _state: *mut *mut c_void,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2DeSerializeFMUstate", "canSerializeFMUstate = false") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _unknown: *const c_uint,
    _n_unknown: usize,
    _known: *const c_uint,
    _n_known: usize,
    _dv_known: *const c_double,
    _dv_unknown: *mut c_double,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative = false") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_inside_a_call_is_caught_and_only_reset_recovers() {
        let guid = cstring(Kind::Controller.guid());
        let c = unsafe {
            fmi2Instantiate(c"p".as_ptr(), CO_SIMULATION, guid.as_ptr(), c"".as_ptr(), std::ptr::null(), 0, 0)
        };
        assert!(!c.is_null());
        let status = unsafe { with(c, "fmi2DoStep", |_| panic!("boom")) };
        assert_eq!(status, ERROR, "an error of this instance, not fmi2Fatal");
        assert_eq!(unsafe { fmi2EnterInitializationMode(c) }, ERROR, "broken until reset");
        let (vr, mut x) = (crate::vars::C_MU, 0.0);
        assert_eq!(unsafe { fmi2GetReal(c, &vr, 1, &mut x) }, OK, "getters still answer");
        assert_eq!(unsafe { fmi2Reset(c) }, OK);
        assert_eq!(unsafe { fmi2EnterInitializationMode(c) }, OK);
        assert_eq!(unsafe { fmi2ExitInitializationMode(c) }, OK);
        assert_eq!(unsafe { fmi2DoStep(c, 0.0, 0.01, 1) }, OK);
        unsafe { fmi2FreeInstance(c) };
    }
}
