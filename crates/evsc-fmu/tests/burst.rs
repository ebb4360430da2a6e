//! No burst of bad samples corrupts the controller FMU (docs/reliability.md): the library's burst
//! test (`crates/evsc-campaign/tests/burst.rs`) through the FMU's C functions.
//!
//! Measurement sequences are recorded on the plant (a lane change, a sine with dwell, a μ-split
//! stop; true states for `inputs` = 0, the car's sensors for `inputs` = 1) and replayed open loop
//! through `fmi2SetReal` and `fmi2DoStep` into the controller FMU in modes off, esc, fixed (B) and
//! adaptive (A), undisturbed and with random bursts of 1 to 50 bad samples on one input: ±1e300,
//! ±1e6, NaN, ±∞, ×1000 spikes, a stuck value, a sign flip. The FMU has no time input (it samples
//! at startTime + k·Ts by its own count), so the library's frozen timestamp has nothing to act on
//! here and is left out. Every call must return an fmi2Status that is not an error, every output
//! must be finite and the torques within their limits throughout; 0.5 s after the burst the
//! torques must equal the undisturbed run's within 1 N·m — asserted on true states for bursts
//! shorter than the plausibility fault time, measured and reported for the others, with the
//! yaw-rate reference and (measured inputs) the estimates 0.5 s after. Before the random bursts,
//! every kind once on the steering angle for off: the defect this test found (below).
// The test logger relies on the x86-64 calling convention (as in tests/ffi.rs).
#![cfg(target_arch = "x86_64")]

use evsc_core::control::{additional_torque_range, Measurement};
use evsc_fmu::ffi::*;
use evsc_fmu::vars::{self, CONTROLLER};
use evsc_fmu::Kind;
use evsc_sim::bursts::{record, Burst, Rng, KINDS as ALL_KINDS};
use evsc_sim::params::SimParams;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::sync::Mutex;

mod common;

/// Errors the FMU logged (warnings are expected for non-finite inputs and not kept).
static ERRORS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// The logger without its variadic tail: the FMU always passes the message through "%s", so the
/// sixth argument is the message (see tests/ffi.rs).
unsafe extern "C" fn logger(
    _env: *mut c_void,
    _name: *const c_char,
    status: c_int,
    _category: *const c_char,
    _format: *const c_char,
    message: *const c_char,
) {
    if status >= ERROR {
        let m = unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned();
        ERRORS.lock().unwrap().push(m);
    }
}

fn callbacks() -> CallbackFunctions {
    common::callbacks(logger as *const ())
}

fn is_status(s: i32) -> bool {
    [OK, WARNING, DISCARD, ERROR, FATAL].contains(&s)
}

/// A file written for the test, removed when dropped (also when the test fails).
struct TempFile(std::path::PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The library's kinds but the frozen timestamp: the FMU has no time input.
fn kinds() -> &'static [Burst] {
    &ALL_KINDS[..ALL_KINDS.len() - 1]
}

/// Bursts per controller, input set and scenario.
const BURSTS: usize = 2;

/// The FMU's input of each `Measurement::to_fields` entry after `t` (value references 0–11).
const INPUT_OF_FIELD: [u32; Measurement::FIELDS - 1] = [0, 1, 2, 3, 11, 4, 5, 6, 7, 8, 9, 10];

/// The fields of `vx`, `vy` and `mu`: with `inputs` = 1 the FMU does not read them (they are the
/// estimator's), and they are fed NaN, as in tests/ffi.rs.
const ESTIMATED: [usize; 3] = [1, 2, 12];

/// The fields the FMU reads in each input set.
fn signals(measured: bool) -> Vec<usize> {
    (1..Measurement::FIELDS).filter(|i| !(measured && ESTIMATED.contains(i))).collect()
}

/// The Real outputs, in table order.
fn real_outputs() -> Vec<&'static vars::Var> {
    CONTROLLER.iter().filter(|v| v.causality == vars::Causality::Output && v.ty == vars::Type::Real).collect()
}

/// One period's outputs.
#[derive(Clone, Copy, Debug)]
struct Period {
    torque: [f64; 4],
    /// `vx_est`, `vy_est`, `mu_est`.
    estimate: [f64; 3],
    yaw_rate_ref: f64,
    status: i32,
}

/// The controller FMU in `mode`, on measured inputs or not, initialized with `config`.
struct Fmu {
    c: *mut c_void,
    _cb: Box<CallbackFunctions>,
}

impl Fmu {
    fn new(mode: i32, measured: bool, config: &str) -> Fmu {
        let cb = Box::new(callbacks());
        let guid = CString::new(Kind::Controller.guid()).unwrap();
        let c = unsafe { fmi2Instantiate(c"burst".as_ptr(), 1, guid.as_ptr(), c"".as_ptr(), &*cb, 0, 0) };
        assert!(!c.is_null(), "instantiated: {:?}", ERRORS.lock().unwrap());
        let f = Fmu { c, _cb: cb };
        let config = CString::new(config).unwrap();
        let p = config.as_ptr();
        let (mode_vr, inputs_vr, config_vr) = (vars::C_MODE, vars::C_INPUTS, vars::C_CONFIG);
        unsafe {
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), OK);
            assert_eq!(fmi2EnterInitializationMode(c), OK);
            assert_eq!(fmi2SetInteger(c, &mode_vr, 1, &mode), OK);
            assert_eq!(fmi2SetInteger(c, &inputs_vr, 1, &(measured as i32)), OK);
            assert_eq!(fmi2SetString(c, &config_vr, 1, &p), OK);
            let s = fmi2ExitInitializationMode(c);
            assert!(s == OK || s == WARNING, "{s}: {:?}", ERRORS.lock().unwrap());
        }
        f
    }

    fn get_real(&self, vr: u32) -> f64 {
        let mut x = f64::NAN;
        assert_eq!(unsafe { fmi2GetReal(self.c, &vr, 1, &mut x) }, OK);
        x
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

/// The FMU's limits and period, read from an instance.
struct Limits {
    ts: f64,
    torque_add_max: f64,
}

/// Replays `ms` through a new instance, checking every call and output on every period: the
/// outputs, and the first violation found (`what`, the period and the check).
fn replay(
    mode: i32,
    measured: bool,
    config: &str,
    lim: &Limits,
    ms: &[Measurement],
    what: &str,
) -> (Vec<Period>, Option<String>) {
    let f = Fmu::new(mode, measured, config);
    let outs = real_outputs();
    let out_vrs: Vec<u32> = outs.iter().map(|v| v.vr).collect();
    let at = |name: &str| outs.iter().position(|v| v.name == name).unwrap();
    let torque_at = vars::WHEELS.map(|w| at(&format!("torque_add_{w}")));
    let est_at = ["vx_est", "vy_est", "mu_est"].map(at);
    let ref_at = at("yaw_rate_ref");
    let mut values = vec![f64::NAN; out_vrs.len()];
    let mut periods = Vec::with_capacity(ms.len());
    let mut first = None;
    for (k, m) in ms.iter().enumerate() {
        let mut fail = |why: String| {
            first.get_or_insert_with(|| format!("{what}: period {k} (t = {:.2} s): {why}", m.t));
        };
        let fields = m.to_fields();
        let inputs: Vec<f64> = (1..Measurement::FIELDS)
            .map(|i| if measured && ESTIMATED.contains(&i) { f64::NAN } else { fields[i] })
            .collect();
        let t = k as f64 * lim.ts;
        let mut status = -1;
        let calls = unsafe {
            [
                (
                    "fmi2SetReal",
                    fmi2SetReal(f.c, INPUT_OF_FIELD.as_ptr(), INPUT_OF_FIELD.len(), inputs.as_ptr()),
                ),
                ("fmi2DoStep", fmi2DoStep(f.c, t, lim.ts, 1)),
                ("fmi2GetReal", fmi2GetReal(f.c, out_vrs.as_ptr(), out_vrs.len(), values.as_mut_ptr())),
                ("fmi2GetInteger", fmi2GetInteger(f.c, &vars::C_STATUS, 1, &mut status)),
            ]
        };
        for (call, s) in calls {
            if !is_status(s) {
                fail(format!("{call} returned {s}, not an fmi2Status"));
            } else if s != OK && s != WARNING {
                // Inputs may be anything: a bad one is a warning at most, never an error.
                fail(format!("{call} returned {s}: {:?}", ERRORS.lock().unwrap().last()));
            }
        }
        if !(0..=5).contains(&status) {
            fail(format!("status {status}"));
        }
        for (v, x) in outs.iter().zip(&values) {
            if !x.is_finite() {
                fail(format!("{} = {x}", v.name));
            }
        }
        let (lo, hi) = additional_torque_range(m.torque_driver, lim.torque_add_max);
        let torque = torque_at.map(|i| values[i]);
        for x in torque {
            if !(x >= lo - 1e-9 && x <= hi + 1e-9) {
                fail(format!("torque {x} outside [{lo}, {hi}]"));
            }
        }
        periods.push(Period {
            torque,
            estimate: est_at.map(|i| values[i]),
            yaw_rate_ref: values[ref_at],
            status,
        });
    }
    (periods, first)
}

/// Signal `signal` (a `Measurement::to_fields` index) of `ms` replaced by `kind` over
/// `start..end`.
fn burst(ms: &[Measurement], kind: Burst, signal: usize, start: usize, end: usize) -> Vec<Measurement> {
    let mut bad = ms.to_vec();
    let stuck = ms[start].to_fields()[signal];
    for m in bad.iter_mut().take(end).skip(start) {
        let mut f = m.to_fields();
        f[signal] = kind.sample(f[signal], stuck);
        *m = Measurement::from_fields(&f);
    }
    bad
}

/// The largest difference of `f` between two runs over `range`.
fn apart(a: &[Period], b: &[Period], range: std::ops::Range<usize>, f: impl Fn(&Period) -> f64) -> f64 {
    range.map(|k| (f(&a[k]) - f(&b[k])).abs()).fold(0.0, f64::max)
}

fn torque_apart(a: &[Period], b: &[Period], range: std::ops::Range<usize>) -> f64 {
    (0..4).map(|w| apart(a, b, range.clone(), |p| p.torque[w])).fold(0.0, f64::max)
}

/// The name of the FMU input behind field `signal`.
fn input_name(signal: usize) -> &'static str {
    CONTROLLER.iter().find(|v| v.vr == INPUT_OF_FIELD[signal - 1]).unwrap().name
}

/// Each scenario's recorded measurements.
type Recordings = Vec<(&'static str, Vec<Measurement>)>;

/// The recordings of the three scenarios for one input set, at the FMU's period.
fn recordings(measured: bool, ts: f64) -> Recordings {
    let mut p = SimParams::default();
    // The same iterations on any machine: no wall-clock cap on the upper layer.
    p.upper.max_time = 1.0;
    p.sensors.enabled = measured;
    p.estimation.enabled = measured;
    let r: Vec<_> = ["dlc-decel", "sine-dwell", "mu-split-braking"].map(|s| (s, record(s, &p))).into();
    for (_, ms) in &r {
        for (k, m) in ms.iter().enumerate() {
            assert!((m.t - k as f64 * ts).abs() < 1e-9, "recorded at the FMU's Ts");
        }
    }
    r
}

/// The defect this test found: mode 0 stepped the FMU's yaw-rate reference on the raw `delta_f`
/// input, so one sample of 1e6 left `yaw_rate_ref` at its bound for about 2 s (1e300: for the
/// rest of the run), and one non-finite sample with measured inputs made it NaN for good. Every
/// kind, one sample, on the steering angle of the lane change, both input sets: the outputs
/// finite, the reference back within 1e-3 rad/s of the undisturbed run's 0.5 s later.
fn one_steering_sample_leaves_the_reference_of_off_as_it_was(
    all: &[(bool, Recordings)],
    config: &str,
    lim: &Limits,
) -> Vec<String> {
    let mut failed = Vec::new();
    for (measured, recordings) in all {
        let ms = &recordings[0].1;
        let inputs = if *measured { "measured" } else { "states" };
        let (clean, bad) = replay(0, *measured, config, lim, ms, &format!("off ({inputs}), undisturbed"));
        failed.extend(bad);
        let at = 300;
        for &kind in kinds() {
            let what = format!("off ({inputs}) on {}: {kind:?} on delta_f for 1 sample", recordings[0].0);
            let (out, bad) = replay(0, *measured, config, lim, &burst(ms, kind, 6, at, at + 1), &what);
            failed.extend(bad);
            let after = at + 1 + (0.5 / lim.ts).round() as usize;
            let worst = apart(&out, &clean, after..ms.len(), |p| p.yaw_rate_ref);
            if worst > 1e-3 {
                failed.push(format!("{what}: yaw_rate_ref {worst:.3e} rad/s apart 0.5 s later"));
            }
        }
    }
    failed
}

#[test]
fn bursts_of_bad_samples_leave_the_controller_fmu_as_it_was_half_a_second_later() {
    let started = std::time::Instant::now();
    // The same iterations on any machine: no wall-clock cap on the upper layer. In cargo's
    // scratch folder for integration tests, removed at the end.
    let config = TempFile(
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("evsc-fmu-burst-{}.toml", std::process::id())),
    );
    std::fs::write(&config.0, "[upper]\nmax_time = 1.0\n").unwrap();
    let config_path = config.0.display().to_string();
    let lim = {
        let f = Fmu::new(2, false, &config_path);
        Limits { ts: f.get_real(300), torque_add_max: f.get_real(309) }
    };
    let fault_time = evsc_sim::params::load(Some(&config.0)).unwrap().core().plausibility.fault_time;
    let all: Vec<_> = [false, true].map(|measured| (measured, recordings(measured, lim.ts))).into();

    let mut broken = one_steering_sample_leaves_the_reference_of_off_as_it_was(&all, &config_path, &lim);
    let mut rng = Rng(0x005E_ED0F_B0A5);
    let (mut misses, mut hard) = (Vec::new(), Vec::new());
    let (mut trials, mut short, mut at_half, mut estimated, mut estimates_back, mut reference_back) =
        (0, 0, 0, 0, 0, 0);
    let (mut estimate_apart, mut reference_apart) = ([0.0f64; 3], 0.0f64);
    for (measured, recordings) in &all {
        let (measured, inputs) = (*measured, if *measured { "measured" } else { "states" });
        for (name, mode) in [("off", 0), ("esc", 3), ("fixed", 1), ("adaptive", 2)] {
            for (scenario, ms) in recordings {
                let what = format!("{name} ({inputs}) on {scenario}, undisturbed");
                let (clean, bad) = replay(mode, measured, &config_path, &lim, ms, &what);
                broken.extend(bad);
                for _ in 0..BURSTS {
                    let kind = kinds()[rng.below(kinds().len())];
                    let sigs = signals(measured);
                    let signal = sigs[rng.below(sigs.len())];
                    let len = 1 + rng.below(50);
                    let start = 50 + rng.below(ms.len() - 150);
                    let end = (start + len).min(ms.len());
                    let what = format!(
                        "{name} ({inputs}) on {scenario}: {kind:?} on {} for {len} samples from t = {:.2} s",
                        input_name(signal),
                        ms[start].t
                    );
                    let (out, bad) = replay(
                        mode,
                        measured,
                        &config_path,
                        &lim,
                        &burst(ms, kind, signal, start, end),
                        &what,
                    );
                    broken.extend(bad);
                    trials += 1;
                    // 0.5 s after the burst: the undisturbed run's torques within 1 N·m, from then
                    // on (the criterion) and over the next 0.1 s.
                    let after = end + (0.5 / lim.ts).round() as usize;
                    let worst = torque_apart(&out, &clean, after..ms.len());
                    if torque_apart(&out, &clean, after..(after + 10).min(ms.len())) <= 1.0 {
                        at_half += 1;
                    }
                    // The yaw-rate reference from then on (off's only output besides the index).
                    let r = apart(&out, &clean, after..ms.len(), |p| p.yaw_rate_ref);
                    reference_apart = reference_apart.max(r);
                    if r <= 1e-3 {
                        reference_back += 1;
                    }
                    // The estimates 0.5 s after the burst.
                    if let (true, Some(a), Some(b)) = (measured, clean.get(after), out.get(after)) {
                        let d: [f64; 3] = std::array::from_fn(|i| (a.estimate[i] - b.estimate[i]).abs());
                        for (x, y) in estimate_apart.iter_mut().zip(d) {
                            *x = x.max(y);
                        }
                        estimated += 1;
                        if d[0] <= 0.05 && d[1] <= 0.05 && d[2] <= 0.02 {
                            estimates_back += 1;
                        }
                    }
                    // Latched (longer than the fault time) or on estimates: measured, reported.
                    let latched = len as f64 * lim.ts > fault_time;
                    short += usize::from(!(measured || latched));
                    if worst > 1.0 {
                        let status = |o: &[Period]| o.get(after).map_or(-1, |p| p.status);
                        let line =
                            format!("{what}: {worst:.2} N·m (status {} vs {})", status(&out), status(&clean));
                        if measured || latched {
                            misses.push(line);
                        } else {
                            hard.push(line);
                        }
                    }
                }
            }
        }
    }
    for m in &misses {
        eprintln!("not recovered (measured or latched): {m}");
    }
    eprintln!(
        "through the FMU: {} of {trials} bursts recovered within 1 N·m after 0.5 s ({BURSTS} per controller, \
         input set and scenario)",
        trials - misses.len() - hard.len()
    );
    eprintln!(
        "on true states, shorter than the fault time ({fault_time} s): {} of {short} recovered (asserted)",
        short - hard.len()
    );
    eprintln!("{at_half} of {trials} within 1 N·m over 0.5–0.6 s after the burst");
    eprintln!(
        "yaw_rate_ref from 0.5 s after the burst on: {reference_back} of {trials} within 1e-3 rad/s; worst apart \
         {reference_apart:.3} rad/s"
    );
    eprintln!(
        "estimates 0.5 s after the burst: {estimates_back} of {estimated} within 0.05 m/s and 0.02 of μ; \
         worst apart: Vx {:.3} m/s, Vy {:.3} m/s, μ {:.3}",
        estimate_apart[0], estimate_apart[1], estimate_apart[2]
    );
    eprintln!("burst test through the FMU: {:.1} s", started.elapsed().as_secs_f64());
    // No crash, no error, every output finite and the torques within their limits, always.
    assert!(broken.is_empty(), "outputs corrupted or calls failed: {broken:#?}");
    // On true states a burst shorter than the fault time is held over and forgotten.
    assert!(hard.is_empty(), "short bursts on true states not recovered: {hard:#?}");
}
