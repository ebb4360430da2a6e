//! The host API from Rust, through its `extern "C"` functions: every name, the input sets against
//! the library's controllers, reset, the last error per thread, parameter texts.

use evsc_capi::host::*;
use evsc_capi::*;
use evsc_core::control::Measurement;
use evsc_sim::params::SimParams;
use std::ffi::{c_char, CStr, CString};
use std::ptr::null_mut;

fn last_error() -> String {
    // SAFETY: never null, NUL-terminated, valid until the next call on this thread.
    unsafe { CStr::from_ptr(evsc_last_error()) }.to_str().unwrap().to_string()
}

/// `evsc_controller_new`; Ok(handle) or Err((code, message)).
fn new(name: &str, params: Option<&str>, inputs: i32) -> Result<*mut EvscController, (i32, String)> {
    let name = CString::new(name).unwrap();
    let params = params.map(|p| CString::new(p).unwrap());
    let mut c = null_mut();
    let p = params.as_ref().map_or(std::ptr::null(), |p| p.as_ptr());
    // SAFETY: valid C strings and out pointer.
    let rc = unsafe { evsc_controller_new(name.as_ptr(), p, inputs, &mut c) };
    if rc == EVSC_OK {
        assert!(!c.is_null());
        assert_eq!(last_error(), "");
        Ok(c)
    } else {
        assert!(c.is_null());
        Err((rc, last_error()))
    }
}

fn step(c: *mut EvscController, m: &Measurement) -> EvscOutput {
    let mut out = EvscOutput::EMPTY;
    // SAFETY: a live handle, valid pointers.
    let rc = unsafe { evsc_controller_step(c, &EvscMeasurement::from_measurement(m), &mut out) };
    assert_eq!(rc, EVSC_OK, "{}", last_error());
    out
}

fn free(c: *mut EvscController) {
    // SAFETY: a live handle or null.
    unsafe { evsc_controller_free(c) }
}

/// A lane-change-like drive: steering sine at 0.7 Hz from 22 m/s, braking, on μ 0.6.
fn drive(k: usize) -> Measurement {
    let t = 0.01 * k as f64;
    let delta = 0.06 * (std::f64::consts::TAU * 0.7 * t).sin();
    let vx = 22.0 - 1.5 * t;
    Measurement {
        t,
        vx,
        vy: -2.0 * delta,
        yaw_rate: vx * delta / 2.7,
        ax: -1.5,
        ay: vx * vx * delta / 2.7,
        delta_f: delta,
        omega: [vx / 0.31 - 0.2, vx / 0.31 + 0.2, vx / 0.31 - 0.1, vx / 0.31 + 0.1],
        torque_driver: -150.0,
        mu: 0.6,
    }
}

fn bits(o: &EvscOutput) -> [u64; 4] {
    o.torque_add.map(f64::to_bits)
}

#[test]
fn every_name_of_the_registry_steps_as_the_library_does_on_either_input_set() {
    // SAFETY: a static string.
    let names = unsafe { CStr::from_ptr(evsc_controller_names()) }.to_str().unwrap().to_string();
    assert_eq!(names, evsc_campaign::controllers::available().join(", "));
    for name in evsc_campaign::controllers::available() {
        for (inputs, estimation) in [(EVSC_INPUTS_STATES, false), (EVSC_INPUTS_SENSORS, true)] {
            let c = new(name, None, inputs).unwrap();
            let mut p = SimParams::default();
            p.estimation.enabled = estimation;
            let mut rust = evsc_campaign::controllers::make(name, &p).unwrap();
            for k in 0..40 {
                let mut m = drive(k);
                let o = step(c, &m);
                let r = rust.step(&m);
                assert_eq!(bits(&o), r.torque_add.map(f64::to_bits), "{name} inputs {inputs} step {k}");
                assert_eq!(o.status, i32::from(r.diag.status.code()), "{name} inputs {inputs} step {k}");
                if estimation && name != "off" {
                    assert!(o.vx_est.is_finite() && o.mu_est.is_finite(), "{name}: {o:?}");
                    // Vx, Vy and μ are not read on sensors: NaN there changes nothing.
                    m.vx = f64::NAN;
                    m.vy = f64::NAN;
                    m.mu = f64::NAN;
                } else {
                    assert!(o.vx_est.is_nan());
                }
            }
            free(c);
        }
    }
}

#[test]
fn sensor_inputs_ignore_vx_vy_and_mu() {
    let (a, b) = (
        new("adaptive", None, EVSC_INPUTS_SENSORS).unwrap(),
        new("adaptive", None, EVSC_INPUTS_SENSORS).unwrap(),
    );
    for k in 0..60 {
        let m = drive(k);
        let blind = Measurement { vx: f64::NAN, vy: 1e300, mu: -3.0, ..m };
        let (oa, ob) = (step(a, &m), step(b, &blind));
        assert_eq!(bits(&oa), bits(&ob), "step {k}");
        assert_eq!(oa.status, ob.status);
        assert_eq!(oa.vx_est.to_bits(), ob.vx_est.to_bits());
    }
    free(a);
    free(b);
}

#[test]
fn the_input_set_of_the_parameters_or_of_the_flag() {
    // `[estimation] enabled = true` with EVSC_INPUTS_PARAMS is sensors; the flag overrides it.
    let text = "[estimation]\nenabled = true\n";
    let on_params = new("fixed", Some(text), EVSC_INPUTS_PARAMS).unwrap();
    let on_states = new("fixed", Some(text), EVSC_INPUTS_STATES).unwrap();
    let o = step(on_params, &drive(0));
    assert!(o.vx_est.is_finite());
    let o = step(on_states, &drive(0));
    assert!(o.vx_est.is_nan());
    free(on_params);
    free(on_states);
    let (code, message) = new("fixed", None, 3).unwrap_err();
    assert_eq!(code, EVSC_ERR_ARGUMENT);
    assert!(message.contains("inputs = 3"), "{message}");
    assert_eq!(new("fixed", None, -1).unwrap_err().0, EVSC_ERR_ARGUMENT);
}

#[test]
fn parameter_texts_as_the_cli_reads_them() {
    // A key over the defaults changes the controller as it changes the library's.
    let text = "[vehicle]\nmass = 1800\n[upper]\nhorizon = 8\n";
    let c = new("adaptive", Some(text), EVSC_INPUTS_PARAMS).unwrap();
    let p = evsc_sim::params::load_str(text, std::path::Path::new("x")).unwrap();
    let mut rust = evsc_campaign::controllers::make("adaptive", &p).unwrap();
    for k in 0..30 {
        assert_eq!(bits(&step(c, &drive(k))), rust.step(&drive(k)).torque_add.map(f64::to_bits));
    }
    free(c);
    // A built-in set as `base`: `realistic` runs on the sensors.
    let c = new("adaptive", Some("base = \"realistic\"\n"), EVSC_INPUTS_PARAMS).unwrap();
    assert!(step(c, &drive(0)).vx_est.is_finite());
    let mut period = 0.0;
    // SAFETY: a live handle, a valid pointer.
    assert_eq!(unsafe { evsc_controller_period(c, &mut period) }, EVSC_OK);
    assert_eq!(period, 0.01);
    free(c);
    // Empty text: the defaults.
    let c = new("adaptive", Some(""), EVSC_INPUTS_PARAMS).unwrap();
    free(c);
    // Refusals name the key, the value and the range, as the CLI's.
    for (text, wants) in [
        (
            "[vehicle]\nmass = -5\n",
            "params_toml: vehicle.mass = -5 is outside the allowed range [100, 10000] kg",
        ),
        ("[upper]\nts = nan\n", "upper.ts"),
        ("[vehicle]\nmass = \"heavy\"\n", "params_toml:2:"),
        ("[vehicle]\nmass = 1650\nmass = 1700\n", "params_toml:3:"),
        ("[nonsense]\n", "nonsense"),
        ("base = \"no-such-set\"\n", "no-such-set"),
        ("[vehicle", "params_toml:1:"),
    ] {
        let (code, message) = new("adaptive", Some(text), EVSC_INPUTS_PARAMS).unwrap_err();
        assert_eq!(code, EVSC_ERR_PARAMS, "{text:?}: {message}");
        assert!(message.contains(wants), "{text:?}: {message}");
    }
}

#[test]
fn reset_gives_a_fresh_controller() {
    // Bit for bit, also where `Controller::reset` keeps the lower layer's warm start (fixed,
    // adaptive).
    for name in evsc_campaign::controllers::available() {
        for inputs in [EVSC_INPUTS_STATES, EVSC_INPUTS_SENSORS] {
            let c = new(name, None, inputs).unwrap();
            let first: Vec<[u64; 4]> = (0..30).map(|k| bits(&step(c, &drive(k)))).collect();
            // SAFETY: a live handle.
            assert_eq!(unsafe { evsc_controller_reset(c) }, EVSC_OK);
            let again: Vec<[u64; 4]> = (0..30).map(|k| bits(&step(c, &drive(k)))).collect();
            assert_eq!(first, again, "{name} inputs {inputs}");
            free(c);
        }
    }
}

#[test]
fn the_last_error_belongs_to_the_thread_and_the_last_call() {
    let (code, message) = new("pid", None, EVSC_INPUTS_PARAMS).unwrap_err();
    assert_eq!(code, EVSC_ERR_UNKNOWN_CONTROLLER);
    assert!(message.contains("pid") && message.contains("adaptive"), "{message}");
    // Another thread has its own (empty), and its errors are not seen here.
    std::thread::spawn(|| {
        assert_eq!(last_error(), "");
        assert_eq!(new("", None, EVSC_INPUTS_PARAMS).unwrap_err().0, EVSC_ERR_UNKNOWN_CONTROLLER);
    })
    .join()
    .unwrap();
    assert_eq!(last_error(), message);
    // The next call clears it.
    let c = new("off", None, EVSC_INPUTS_PARAMS).unwrap();
    assert_eq!(last_error(), "");
    free(c);
    // `adaptive-ipopt` without the ipopt feature says how to get it.
    if !evsc_campaign::controllers::available().contains(&"adaptive-ipopt") {
        let (code, message) = new("adaptive-ipopt", None, EVSC_INPUTS_PARAMS).unwrap_err();
        assert_eq!(code, EVSC_ERR_UNKNOWN_CONTROLLER);
        assert!(message.contains("IPOPT"), "{message}");
    }
}

#[test]
fn null_pointers_and_bad_strings_are_refused_with_a_message() {
    let mut c = null_mut();
    let name = c"adaptive";
    // SAFETY (each call): null or valid pointers; the functions check for null.
    unsafe {
        assert_eq!(evsc_controller_new(std::ptr::null(), std::ptr::null(), 0, &mut c), EVSC_ERR_NULL);
        assert!(last_error().contains("name"));
        assert_eq!(
            evsc_controller_new(name.as_ptr(), std::ptr::null(), 0, std::ptr::null_mut()),
            EVSC_ERR_NULL
        );
        let bad = [0x61u8, 0xff, 0];
        assert_eq!(
            evsc_controller_new(bad.as_ptr() as *const c_char, std::ptr::null(), 0, &mut c),
            EVSC_ERR_UTF8
        );
        assert!(last_error().contains("name is not UTF-8"), "{}", last_error());
        assert_eq!(
            evsc_controller_new(name.as_ptr(), bad.as_ptr() as *const c_char, 0, &mut c),
            EVSC_ERR_UTF8
        );
        assert!(last_error().contains("params_toml is not UTF-8"), "{}", last_error());
        assert!(c.is_null());
        let mut out = EvscOutput { status: 99, ..EvscOutput::EMPTY };
        let m = EvscMeasurement::default();
        assert_eq!(evsc_controller_step(null_mut(), &m, &mut out), EVSC_ERR_NULL);
        assert_eq!(out.status, EVSC_STATUS_INVALID_INPUT);
        assert_eq!(evsc_controller_reset(null_mut()), EVSC_ERR_NULL);
        assert_eq!(evsc_controller_period(std::ptr::null(), null_mut()), EVSC_ERR_NULL);
        evsc_controller_free(null_mut());
        evsc_controller_free(null_mut());
        assert_eq!(CStr::from_ptr(evsc_version()).to_str().unwrap(), env!("CARGO_PKG_VERSION"));
    }
}

#[test]
fn nan_measurements_are_the_plausibility_checks() {
    for name in ["off", "esc", "fixed", "adaptive"] {
        let c = new(name, None, EVSC_INPUTS_STATES).unwrap();
        // The first sample has nothing plausible to hold: zero torque, status 2.
        let o = step(c, &Measurement { vx: f64::NAN, ..drive(0) });
        assert_eq!((o.torque_add, o.status), ([0.0; 4], EVSC_STATUS_INVALID_INPUT), "{name}");
        for k in 1..20 {
            step(c, &drive(k));
        }
        // Later, one is substituted by its last plausible value.
        let o = step(c, &Measurement { omega: [f64::NAN; 4], ..drive(20) });
        assert_eq!(o.status, EVSC_STATUS_SUBSTITUTED, "{name}");
        assert_eq!(o.rejected, 0b1111 << 7, "{name}");
        assert!(o.torque_add.iter().all(|x| x.is_finite()));
        // Lasting, the safe mode.
        let mut last = o;
        for k in 21..60 {
            last = step(c, &Measurement { yaw_rate: f64::INFINITY, ..drive(k) });
            assert!(last.torque_add.iter().all(|x| x.is_finite()));
        }
        assert_eq!(last.status, EVSC_STATUS_SENSOR_FAULT, "{name}");
        free(c);
    }
}
