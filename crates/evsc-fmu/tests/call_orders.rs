//! Random FMI call orders on one or two instances, checked against a model of the FMU's state
//! machine: no call crashes, every status is an fmi2Status, a call the current state does not allow
//! is fmi2Error with a logged reason and changes nothing, and every fmi2Error of a live instance is
//! logged. Then calls on freed and null components.
//!
//! The default run is a few hundred seeded sequences; a longer one:
//! `EVSC_FUZZ_CASES=100000 cargo test --release -p evsc-fmu --test call_orders`
//! (`EVSC_FUZZ_SEED` picks another seed; a failure prints its seed, case and call sequence).
// The test logger relies on the x86-64 calling convention (as in `tests/ffi.rs`).
#![cfg(target_arch = "x86_64")]

use evsc_fmu::ffi::*;
use evsc_fmu::vars::{self, Causality, Type};
use evsc_fmu::Kind;
use std::collections::HashMap;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

mod common;

/// How many messages each instance name logged.
static LOGGED: Mutex<Option<HashMap<String, usize>>> = Mutex::new(None);

/// As in `tests/ffi.rs`: the FMU passes every message through "%s", so the sixth argument is the
/// message, and on x86-64 the first six arguments travel in registers, variadic or not.
unsafe extern "C" fn logger(
    _env: *mut c_void,
    name: *const c_char,
    status: c_int,
    _category: *const c_char,
    format: *const c_char,
    message: *const c_char,
) {
    let s = |p: *const c_char| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
    assert_eq!(s(format), "%s");
    assert!((0..=4).contains(&status));
    if s(message).contains("internal error") {
        INTERNAL.lock().unwrap().push(format!("{}: {}", s(name), s(message)));
    }
    *LOGGED.lock().unwrap().get_or_insert_with(HashMap::new).entry(s(name)).or_default() += 1;
}

/// Messages of caught panics: none is expected.
static INTERNAL: Mutex<Vec<String>> = Mutex::new(Vec::new());

fn logged(name: &str) -> usize {
    LOGGED.lock().unwrap().as_ref().and_then(|m| m.get(name).copied()).unwrap_or(0)
}

fn callbacks() -> CallbackFunctions {
    common::callbacks(logger as *const ())
}

/// SplitMix64: small, seeded, and the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn chance(&mut self, percent: usize) -> bool {
        self.below(100) < percent
    }
    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())]
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
}

/// One instance slot and what the model expects of it.
struct Slot {
    /// The component; kept after fmi2FreeInstance (then stale), null before any instantiation.
    c: *mut c_void,
    live: bool,
    kind: Kind,
    name: String,
    phase: Phase,
    time: f64,
    _cb: Option<Box<CallbackFunctions>>,
}

impl Slot {
    fn empty() -> Slot {
        Slot {
            c: null_mut(),
            live: false,
            kind: Kind::Controller,
            name: String::new(),
            phase: Phase::Instantiated,
            time: 0.0,
            _cb: None,
        }
    }
}

const REALS: &[f64] = &[0.0, 0.5, 25.0, -5.0, 1e300, -1e-300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
const INTS: &[i32] = &[0, 1, 2, 3, 4, -1, 7, i32::MAX, i32::MIN];

/// Runs one sequence; `Err` holds the reason, the trace is in `trace`.
fn run_sequence(rng: &mut Rng, case: u64, trace: &mut Vec<String>) -> Result<(), String> {
    let mut slots = [Slot::empty(), Slot::empty()];
    let n_calls = 1 + rng.below(40);
    let mut made = 0;
    let result = (|| {
        for _ in 0..n_calls {
            let k = rng.below(2);
            // Mostly calls on a live slot, now and then on an empty or freed one.
            if !slots[k].live && rng.chance(70) {
                let kind = rng.pick(&[Kind::Controller, Kind::Plant]);
                instantiate(rng, &mut slots[k], kind, case, &mut made, trace)?;
                continue;
            }
            call(rng, &mut slots[k], trace)?;
        }
        Ok(())
    })();
    for s in &mut slots {
        if s.live {
            trace.push(format!("fmi2FreeInstance({})", s.name));
            unsafe { fmi2FreeInstance(s.c) };
            s.live = false;
        }
    }
    result
}

fn instantiate(
    rng: &mut Rng,
    s: &mut Slot,
    kind: Kind,
    case: u64,
    made: &mut usize,
    trace: &mut Vec<String>,
) -> Result<(), String> {
    let name = format!("fuzz-{case}-{made}");
    *made += 1;
    let valid = rng.chance(85);
    let guid = if valid { kind.guid().to_string() } else { "{00000000-0000-0000-0000-000000000000}".into() };
    let fmu_type = if rng.chance(95) { 1 } else { 0 };
    let cb = Box::new(callbacks());
    let (n, g) = (CString::new(name.clone()).unwrap(), CString::new(guid).unwrap());
    trace.push(format!("fmi2Instantiate({name}, {kind:?}, valid GUID {valid}, fmuType {fmu_type})"));
    let before = logged(&name);
    let c = unsafe {
        fmi2Instantiate(n.as_ptr(), fmu_type, g.as_ptr(), c"".as_ptr(), &*cb, 0, rng.below(2) as c_int)
    };
    if !valid || fmu_type != 1 {
        if !c.is_null() {
            unsafe { fmi2FreeInstance(c) };
            return Err("a wrong GUID or fmuType was instantiated".into());
        }
        if logged(&name) <= before {
            return Err("a refused instantiation logged no reason".into());
        }
        return Ok(());
    }
    if c.is_null() {
        return Err("a valid instantiation returned null".into());
    }
    *s = Slot { c, live: true, kind, name, phase: Phase::Instantiated, time: 0.0, _cb: Some(cb) };
    Ok(())
}

fn status_ok(st: i32) -> Result<i32, String> {
    if (0..=4).contains(&st) {
        Ok(st)
    } else {
        Err(format!("status {st} is no fmi2Status"))
    }
}

/// A value reference of `ty`: mostly one of the model's variables (of any causality), sometimes
/// one of another type or none at all.
fn pick_var(rng: &mut Rng, kind: Kind, ty: Type) -> (u32, Option<&'static vars::Var>) {
    let table = vars::table(kind);
    let vr = if rng.chance(80) {
        let of_type: Vec<_> = table.iter().filter(|v| v.ty == ty).collect();
        if of_type.is_empty() {
            rng.pick(&[0, 1, 9999])
        } else {
            of_type[rng.below(of_type.len())].vr
        }
    } else if rng.chance(50) {
        table[rng.below(table.len())].vr
    } else {
        rng.pick(&[9999, u32::MAX, 0x7fff_ffff])
    };
    (vr, table.iter().find(|v| v.vr == vr && v.ty == ty))
}

/// Whether setting `v` is allowed in `phase` (the FMU may still refuse the value).
fn may_set(v: &vars::Var, phase: Phase) -> bool {
    match v.causality {
        Causality::Output => false,
        Causality::Parameter => matches!(phase, Phase::Instantiated | Phase::Initialization),
        Causality::Input => phase != Phase::Terminated,
    }
}

fn call(rng: &mut Rng, s: &mut Slot, trace: &mut Vec<String>) -> Result<(), String> {
    let c = s.c;
    let before = if s.live { logged(&s.name) } else { 0 };
    let who = if s.live {
        s.name.clone()
    } else if c.is_null() {
        "null".into()
    } else {
        "freed".into()
    };
    // (status, allowed by the state machine, what the status may be when allowed)
    // Half of the calls follow the life cycle, so that sequences get to stepping and beyond.
    let op = if s.live && rng.chance(50) {
        match s.phase {
            Phase::Instantiated => 1,
            Phase::Initialization => rng.pick(&[3, 5, 7]),
            Phase::Stepping => rng.pick(&[12, 12, 12, 5, 6]),
            Phase::Terminated => rng.pick(&[16, 6, 21]),
        }
    } else {
        rng.below(22)
    };
    let (desc, st, allowed, ok_set): (String, i32, bool, &[i32]) = match op {
        0 => {
            let start = rng.pick(&[0.0, 1.5, -3.0, 1e6, 1e300, -1e300, f64::NAN, f64::INFINITY]);
            let st = unsafe { fmi2SetupExperiment(c, rng.below(2) as c_int, 1e-4, start, 0, 0.0) };
            let allowed = s.phase == Phase::Instantiated && start.is_finite();
            if s.live && st == OK {
                s.time = start;
            }
            (format!("fmi2SetupExperiment(start {start})"), st, allowed, &[OK])
        }
        1 | 2 => {
            let st = unsafe { fmi2EnterInitializationMode(c) };
            let allowed = s.phase == Phase::Instantiated;
            if s.live && allowed && st == OK {
                s.phase = Phase::Initialization;
            }
            ("fmi2EnterInitializationMode".into(), st, allowed, &[OK])
        }
        3 | 4 => {
            let st = unsafe { fmi2ExitInitializationMode(c) };
            let allowed = s.phase == Phase::Initialization;
            if s.live && allowed && st == OK {
                s.phase = Phase::Stepping;
            }
            ("fmi2ExitInitializationMode".into(), st, allowed, &[OK, ERROR])
        }
        5 => {
            let (vr, v) = pick_var(rng, s.kind, Type::Real);
            // Often near the current value (legal corners of the parameter ranges), else anything.
            let mut x = rng.pick(REALS);
            let mut now = f64::NAN;
            if rng.chance(50) && unsafe { fmi2GetReal(c, &vr, 1, &mut now) } == OK {
                x = now * rng.pick(&[0.1, 0.5, 0.9, 1.0, 1.1, 2.0, 10.0, -1.0]);
            }
            let st = unsafe { fmi2SetReal(c, &vr, 1, &x) };
            let allowed = v.is_some_and(|v| may_set(v, s.phase));
            (format!("fmi2SetReal(vr {vr} = {x})"), st, allowed, &[OK, ERROR])
        }
        6 => {
            let (vr, v) = pick_var(rng, s.kind, Type::Real);
            let (vrs, mut out) = ([vr, vr], [f64::NAN; 2]);
            let n = rng.below(3);
            // Now and then a null array: refused unless it is empty.
            let null_array = rng.chance(10);
            let p = if null_array { null_mut() } else { out.as_mut_ptr() };
            let st = unsafe { fmi2GetReal(c, vrs.as_ptr(), n, p) };
            let allowed = n == 0 || (v.is_some() && !null_array);
            (format!("fmi2GetReal(vr {vr} ×{n}, null {null_array})"), st, allowed, &[OK])
        }
        7 => {
            let (vr, v) = pick_var(rng, s.kind, Type::Integer);
            let x = if rng.chance(50) { rng.below(60) as i32 } else { rng.pick(INTS) };
            let st = unsafe { fmi2SetInteger(c, &vr, 1, &x) };
            let allowed = v.is_some_and(|v| may_set(v, s.phase));
            (format!("fmi2SetInteger(vr {vr} = {x})"), st, allowed, &[OK, ERROR])
        }
        8 => {
            let (vr, v) = pick_var(rng, s.kind, Type::Integer);
            let mut out = -7;
            let st = unsafe { fmi2GetInteger(c, &vr, 1, &mut out) };
            (format!("fmi2GetInteger(vr {vr})"), st, v.is_some(), &[OK])
        }
        9 => {
            let (vr, v) = pick_var(rng, s.kind, Type::String);
            let text = rng.pick(&["", "/nonexistent/evsc.toml", "%s%n%p", "/dev/zero", "."]);
            let t = CString::new(text).unwrap();
            let p = if rng.chance(90) { t.as_ptr() } else { null() };
            let st = unsafe { fmi2SetString(c, &vr, 1, &p) };
            let allowed = v.is_some_and(|v| may_set(v, s.phase));
            (format!("fmi2SetString(vr {vr} = {text:?})"), st, allowed, &[OK, ERROR])
        }
        10 => {
            let (vr, v) = pick_var(rng, s.kind, Type::String);
            let mut out: *const c_char = null();
            let st = unsafe { fmi2GetString(c, &vr, 1, &mut out) };
            if s.live && st == OK {
                if out.is_null() {
                    return Err(format!("fmi2GetString(vr {vr}) gave OK and a null string"));
                }
                let _ = unsafe { CStr::from_ptr(out) }.to_bytes().len();
            }
            (format!("fmi2GetString(vr {vr})"), st, v.is_some(), &[OK])
        }
        11 => {
            let n = rng.below(2);
            let (vr, mut b) = (rng.pick(&[0u32, 1, 9999]), 1);
            let st = if rng.chance(50) {
                unsafe { fmi2SetBoolean(c, &vr, n, &b) }
            } else {
                unsafe { fmi2GetBoolean(c, &vr, n, &mut b) }
            };
            (format!("fmi2Set/GetBoolean(vr {vr} ×{n})"), st, n == 0, &[OK])
        }
        12..=15 => {
            let t = if rng.chance(80) {
                s.time
            } else {
                rng.pick(&[s.time + 0.01, s.time - 0.01, f64::NAN, f64::INFINITY, 1e300, 0.0])
            };
            let h = if rng.chance(75) {
                rng.pick(&[0.01, 0.005, 0.02])
            } else {
                rng.pick(&[0.0, -0.01, f64::NAN, f64::INFINITY, 1e9, 1e300, 1e-12, f64::MIN_POSITIVE])
            };
            let st = unsafe { fmi2DoStep(c, t, h, 1) };
            let continues = (t - s.time).abs() <= 1e-9 * t.abs().max(1.0);
            let allowed =
                s.phase == Phase::Stepping && continues && h.is_finite() && h > 0.0 && t.is_finite();
            if s.live && allowed && (st == OK || st == WARNING) {
                s.time = t + h;
            }
            (format!("fmi2DoStep(t {t}, h {h})"), st, allowed, &[OK, WARNING, ERROR])
        }
        16 => {
            let st = unsafe { fmi2Reset(c) };
            if s.live && st == OK {
                (s.phase, s.time) = (Phase::Instantiated, 0.0);
            }
            ("fmi2Reset".into(), st, true, &[OK])
        }
        17 => {
            let st = unsafe { fmi2Terminate(c) };
            let allowed = matches!(s.phase, Phase::Initialization | Phase::Stepping);
            if s.live && allowed && st == OK {
                s.phase = Phase::Terminated;
            }
            ("fmi2Terminate".into(), st, allowed, &[OK])
        }
        18 => {
            // FMU state and serialization are not supported: fmi2Error, outputs left alone.
            let mut state: *mut c_void = null_mut();
            let mut size = 12345usize;
            let bytes: Vec<c_char> = (0..rng.below(64)).map(|_| rng.next() as c_char).collect();
            let which = rng.below(8);
            let st = unsafe {
                match which {
                    0 => fmi2GetFMUstate(c, &mut state),
                    1 => fmi2SetFMUstate(c, rng.next() as usize as *mut c_void),
                    2 => fmi2FreeFMUstate(c, &mut state),
                    3 => fmi2SerializedFMUstateSize(c, state, &mut size),
                    4 => fmi2SerializeFMUstate(c, state, null_mut(), 0),
                    5 => fmi2DeSerializeFMUstate(c, bytes.as_ptr(), bytes.len(), &mut state),
                    6 => fmi2CancelStep(c),
                    _ => fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut()),
                }
            };
            if !state.is_null() || size != 12345 {
                return Err(format!("unsupported call {which} wrote an output"));
            }
            (format!("unsupported call {which} (FMU state, cancel, derivatives)"), st, false, &[])
        }
        19 => {
            let kind = rng.below(5) as c_int;
            let (mut st_out, mut x, mut i) = (-1, f64::NAN, -1);
            let st = unsafe {
                match rng.below(3) {
                    0 => fmi2GetStatus(c, kind, &mut st_out),
                    1 => fmi2GetRealStatus(c, kind, &mut x),
                    _ => fmi2GetBooleanStatus(c, kind, &mut i),
                }
            };
            if s.live && st == OK && !((0..=4).contains(&st_out) || st_out == -1) {
                return Err(format!("fmi2GetStatus gave status {st_out}"));
            }
            (format!("fmi2Get*Status(kind {kind})"), st, true, &[OK, DISCARD])
        }
        20 => {
            let cats = [c"logAll".as_ptr(), c"logStatusError".as_ptr(), c"nonsense".as_ptr(), null()];
            let n = rng.below(3);
            let first = rng.below(2);
            let st = unsafe { fmi2SetDebugLogging(c, rng.below(2) as c_int, n, cats[first..].as_ptr()) };
            // "nonsense" is the third category, so with logAll first it is only named when n > 2.
            (format!("fmi2SetDebugLogging(×{n} from {first})"), st, true, &[OK, ERROR])
        }
        _ => {
            trace.push(format!("fmi2FreeInstance({who})"));
            unsafe { fmi2FreeInstance(c) };
            s.live = false;
            return Ok(());
        }
    };
    trace.push(format!("{desc} on {who} [{:?}] -> {st}", s.phase));
    status_ok(st)?;
    if let Some(m) = INTERNAL.lock().unwrap().pop() {
        return Err(format!("a panic was caught: {m}"));
    }
    if st == FATAL {
        return Err("fmi2Fatal: the FMU never gives it".into());
    }
    if !s.live {
        return if st == ERROR { Ok(()) } else { Err(format!("a {who} component answered {st}")) };
    }
    if !allowed && st != ERROR {
        return Err(format!("{desc} is not allowed in {:?} but returned {st}", s.phase));
    }
    if allowed && !ok_set.contains(&st) {
        return Err(format!("{desc} returned {st}, expected one of {ok_set:?}"));
    }
    if st == ERROR && logged(&s.name) <= before {
        return Err(format!("{desc} returned fmi2Error without logging a reason"));
    }
    check_time(s)
}

/// The FMU's time is the model's: a refused call did not move it.
fn check_time(s: &Slot) -> Result<(), String> {
    let mut t = f64::NAN;
    let st = unsafe { fmi2GetRealStatus(s.c, 2, &mut t) };
    if st != OK || t.to_bits() != s.time.to_bits() {
        return Err(format!("fmi2LastSuccessfulTime = {t} (status {st}); expected {}", s.time));
    }
    Ok(())
}

#[test]
fn random_call_orders_keep_the_state_machine() {
    let cases: u64 = std::env::var("EVSC_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(500);
    let seed: u64 =
        std::env::var("EVSC_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0x00e5_c0f3_2026);
    let mut rng = Rng(seed);
    let (mut calls, mut steps) = (0, 0);
    for case in 0..cases {
        let mut trace = Vec::new();
        if let Err(e) = run_sequence(&mut rng, case, &mut trace) {
            panic!("seed {seed}, case {case}: {e}\n  {}", trace.join("\n  "));
        }
        calls += trace.len();
        steps += trace.iter().filter(|c| c.starts_with("fmi2DoStep") && !c.ends_with("-> 3")).count();
    }
    eprintln!("{cases} call sequences, {calls} calls, {steps} steps taken");
    assert!(steps > cases as usize / 4, "the sequences reach fmi2DoStep too rarely");
}

#[test]
fn calls_on_a_freed_or_null_component_are_errors() {
    let cb = Box::new(callbacks());
    let guid = CString::new(Kind::Controller.guid()).unwrap();
    let make =
        |name: &CStr| unsafe { fmi2Instantiate(name.as_ptr(), 1, guid.as_ptr(), c"".as_ptr(), &*cb, 0, 0) };
    let other = make(c"stale-other");
    let c = make(c"stale");
    assert!(!c.is_null() && !other.is_null());
    unsafe { fmi2FreeInstance(c) };
    // A new instance never gets the freed handle back.
    let again = make(c"stale-again");
    assert_ne!(again, c);
    for c in [c, null_mut()] {
        let (vr, mut x, mut i, mut p) = (vars::C_MU, 0.0, 0, null());
        let mut state = null_mut();
        let mut size = 0;
        let cat = c"logAll".as_ptr();
        unsafe {
            let statuses = [
                fmi2SetDebugLogging(c, 1, 1, &cat),
                fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
                fmi2EnterInitializationMode(c),
                fmi2ExitInitializationMode(c),
                fmi2Terminate(c),
                fmi2Reset(c),
                fmi2GetReal(c, &vr, 1, &mut x),
                fmi2GetInteger(c, &vr, 1, &mut i),
                fmi2GetBoolean(c, &vr, 1, &mut i),
                fmi2GetString(c, &vr, 1, &mut p),
                fmi2SetReal(c, &vr, 1, &x),
                fmi2SetInteger(c, &vr, 1, &i),
                fmi2SetBoolean(c, &vr, 1, &i),
                fmi2SetString(c, &vr, 1, &p),
                fmi2DoStep(c, 0.0, 0.01, 1),
                fmi2CancelStep(c),
                fmi2SetRealInputDerivatives(c, &vr, 1, &i, &x),
                fmi2GetRealOutputDerivatives(c, &vr, 1, &i, &mut x),
                fmi2GetStatus(c, 0, &mut i),
                fmi2GetRealStatus(c, 2, &mut x),
                fmi2GetIntegerStatus(c, 0, &mut i),
                fmi2GetBooleanStatus(c, 3, &mut i),
                fmi2GetStringStatus(c, 0, &mut p),
                fmi2GetFMUstate(c, &mut state),
                fmi2SetFMUstate(c, state),
                fmi2FreeFMUstate(c, &mut state),
                fmi2SerializedFMUstateSize(c, state, &mut size),
                fmi2SerializeFMUstate(c, state, null_mut(), 0),
                fmi2DeSerializeFMUstate(c, null(), 0, &mut state),
                fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut()),
            ];
            assert!(statuses.iter().all(|&s| s == ERROR), "{statuses:?}");
            // Freeing again is ignored.
            fmi2FreeInstance(c);
        }
    }
    assert_eq!(logged("stale"), 0, "nothing reached the freed instance");
    // The other instances are untouched.
    for c in [other, again] {
        unsafe {
            assert_eq!(fmi2EnterInitializationMode(c), OK);
            assert_eq!(fmi2ExitInitializationMode(c), OK);
            assert_eq!(fmi2DoStep(c, 0.0, 0.01, 1), OK);
            fmi2FreeInstance(c);
        }
    }
}
