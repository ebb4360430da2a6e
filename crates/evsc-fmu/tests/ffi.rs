//! The FMI functions called as an importer calls them: the life cycle, refusals, bad input,
//! several instances and reset, and the plant FMU against the simulator's plant.
// The test logger relies on the x86-64 calling convention (see `logger`).
#![cfg(target_arch = "x86_64")]

use evsc_fmu::ffi::*;
use evsc_fmu::vars::{self, CONTROLLER, PLANT};
use evsc_fmu::Kind;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::sync::Mutex;

mod common;

/// Messages the FMUs logged: (instance name, status, message).
static LOG: Mutex<Vec<(String, i32, String)>> = Mutex::new(Vec::new());

/// The logger without its variadic tail: the FMU always passes the message through "%s", so
/// the sixth argument is the message. On x86-64 the first six arguments travel in registers
/// whether the callee is variadic or not (FMPy's ctypes logger relies on the same).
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
    LOG.lock().unwrap().push((s(name), status, s(message)));
}

fn callbacks() -> CallbackFunctions {
    common::callbacks(logger as *const ())
}

/// What instance `name` logged so far.
fn logged(name: &str) -> Vec<(i32, String)> {
    LOG.lock().unwrap().iter().filter(|(n, ..)| n == name).map(|(_, s, m)| (*s, m.clone())).collect()
}

fn vr(table: &[vars::Var], name: &str) -> u32 {
    table.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("no variable {name}")).vr
}

/// One FMU instance, freed on drop.
struct Fmu {
    c: *mut c_void,
    kind: Kind,
    _cb: Box<CallbackFunctions>,
}

impl Fmu {
    fn try_new(kind: Kind, name: &str, guid: &str, fmu_type: c_int) -> Option<Fmu> {
        let cb = Box::new(callbacks());
        let (n, g) = (CString::new(name).unwrap(), CString::new(guid).unwrap());
        let c = unsafe { fmi2Instantiate(n.as_ptr(), fmu_type, g.as_ptr(), c"".as_ptr(), &*cb, 0, 0) };
        (!c.is_null()).then(|| Fmu { c, kind, _cb: cb })
    }

    fn new(kind: Kind, name: &str) -> Fmu {
        Fmu::try_new(kind, name, kind.guid(), 1).expect("instantiated")
    }

    fn table(&self) -> &'static [vars::Var] {
        vars::table(self.kind)
    }

    fn set(&self, name: &str, x: f64) -> i32 {
        let r = vr(self.table(), name);
        unsafe { fmi2SetReal(self.c, &r, 1, &x) }
    }

    fn get(&self, name: &str) -> f64 {
        let r = vr(self.table(), name);
        let mut x = f64::NAN;
        assert_eq!(unsafe { fmi2GetReal(self.c, &r, 1, &mut x) }, OK, "get {name}");
        x
    }

    fn set_int(&self, name: &str, x: i32) -> i32 {
        let r = vr(self.table(), name);
        unsafe { fmi2SetInteger(self.c, &r, 1, &x) }
    }

    fn get_int(&self, name: &str) -> i32 {
        let r = vr(self.table(), name);
        let mut x = -1;
        assert_eq!(unsafe { fmi2GetInteger(self.c, &r, 1, &mut x) }, OK, "get {name}");
        x
    }

    fn set_string(&self, name: &str, s: &str) -> i32 {
        let r = vr(self.table(), name);
        let s = CString::new(s).unwrap();
        let p = s.as_ptr();
        unsafe { fmi2SetString(self.c, &r, 1, &p) }
    }

    fn enter(&self) {
        assert_eq!(unsafe { fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 0, 0.0) }, OK);
        assert_eq!(unsafe { fmi2EnterInitializationMode(self.c) }, OK);
    }

    fn exit(&self) -> i32 {
        unsafe { fmi2ExitInitializationMode(self.c) }
    }

    fn step(&self, t: f64, h: f64) -> i32 {
        unsafe { fmi2DoStep(self.c, t, h, 1) }
    }

    fn outputs(&self) -> Vec<f64> {
        self.table()
            .iter()
            .filter(|v| v.causality == vars::Causality::Output && v.ty == vars::Type::Real)
            .filter(|v| v.name != "upper_solve_time")
            .map(|v| self.get(v.name))
            .collect()
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

/// A parameter file that lifts the upper layer's wall-clock cap, so that runs repeat exactly.
fn deterministic_config() -> String {
    // Written once: tests run in parallel, and a rewrite could be read half-done.
    static FILE: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    FILE.get_or_init(|| {
        // In cargo's scratch folder for integration tests (under target/), not the system's.
        let f = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("evsc-fmu-{}-det.toml", std::process::id()));
        std::fs::write(&f, "[upper]\nmax_time = 1.0\n").unwrap();
        f.display().to_string()
    })
    .clone()
}

/// A controller in `mode`, initialized, with measurements of a car at 80 km/h steering left.
fn controller(name: &str, mode: i32) -> Fmu {
    let f = Fmu::new(Kind::Controller, name);
    f.enter();
    assert_eq!(f.set_int("mode", mode), OK);
    assert_eq!(f.set_string("config_file", &deterministic_config()), OK);
    assert_eq!(f.exit(), OK, "{:?}", logged(name));
    measure(&f, 0.3);
    f
}

fn measure(f: &Fmu, yaw_rate: f64) {
    let vx = 80.0 / 3.6;
    for (n, x) in [
        ("vx", vx),
        ("vy", -0.2),
        ("yaw_rate", yaw_rate),
        ("ax", 0.0),
        ("delta_f", 0.03),
        ("torque_driver", 30.0),
        ("mu", 0.6),
    ] {
        assert_eq!(f.set(n, x), OK);
    }
    for w in vars::WHEELS {
        assert_eq!(f.set(&format!("omega_{w}"), vx / 0.325), OK);
    }
}

fn torques(f: &Fmu) -> [f64; 4] {
    vars::WHEELS.map(|w| f.get(&format!("torque_add_{w}")))
}

#[test]
fn a_wrong_guid_or_fmu_type_is_refused_with_a_message() {
    assert!(Fmu::try_new(Kind::Controller, "bad-guid", "{00000000-0000-0000-0000-000000000000}", 1).is_none());
    let m = logged("bad-guid");
    assert_eq!(m.len(), 1);
    assert_eq!(m[0].0, ERROR);
    assert!(m[0].1.contains("GUID"), "{m:?}");

    assert!(Fmu::try_new(Kind::Plant, "model-exchange", Kind::Plant.guid(), 0).is_none());
    let m = logged("model-exchange");
    assert!(m[0].1.contains("co-simulation"), "{m:?}");
    // Null pointers are refused, not dereferenced.
    assert!(unsafe {
        fmi2Instantiate(std::ptr::null(), 1, std::ptr::null(), std::ptr::null(), std::ptr::null(), 0, 0)
    }
    .is_null());
    assert_eq!(unsafe { fmi2DoStep(std::ptr::null_mut(), 0.0, 0.01, 1) }, ERROR);
}

#[test]
fn the_controller_acts_when_the_car_oversteers_and_not_when_off() {
    let a = controller("act-a", 2);
    let off = controller("act-off", 0);
    for k in 0..20 {
        assert_eq!(a.step(k as f64 * 0.01, 0.01), OK, "{:?}", logged("act-a"));
        assert_eq!(off.step(k as f64 * 0.01, 0.01), OK);
    }
    let t = torques(&a);
    assert!(t.iter().all(|x| x.is_finite()));
    // Yaw rate above what μ = 0.6 allows at this speed: a yaw moment against it (right minus left).
    let moment = (t[1] + t[3]) - (t[0] + t[2]);
    assert!(moment < -1.0, "torques {t:?}");
    assert_eq!(a.get_int("status"), 0);
    assert!(a.get("upper_solve_time") > 0.0);
    // Off: no torque, but the index and the reference still follow the measurements.
    assert_eq!(torques(&off), [0.0; 4]);
    assert!(off.get("yaw_rate_ref") > 0.0 && off.get("yaw_rate_ref") < 0.3);
    assert!(off.get("stability_index") < 1.0);
    // The reference is bounded by μg/Vx.
    assert!(a.get("yaw_rate_ref") <= 0.6 * 9.81 / (80.0 / 3.6) + 1e-9);
}

#[test]
fn mode_3_runs_the_esc_baseline_against_the_oversteer() {
    let e = controller("act-esc", 3);
    for k in 0..20 {
        assert_eq!(e.step(k as f64 * 0.01, 0.01), OK, "{:?}", logged("act-esc"));
    }
    let t = torques(&e);
    // Yaw rate far above the reference: a moment against it on the front axle, nothing at the rear.
    let moment = (t[1] + t[3]) - (t[0] + t[2]);
    assert!(moment < -1.0, "torques {t:?}");
    assert_eq!([t[2], t[3]], [0.0, 0.0]);
    assert_eq!(e.get_int("status"), 0);
    assert!(e.get("yaw_rate_ref") > 0.0 && e.get("yaw_rate_ref") <= 0.6 * 9.81 / (80.0 / 3.6) + 1e-9);
    assert!(e.get("stability_index").is_finite());
    assert_eq!(e.get("upper_solve_time"), 0.0);
    let bad = Fmu::new(Kind::Controller, "mode-4");
    assert_eq!(bad.set_int("mode", 4), ERROR);
    assert!(logged("mode-4").iter().any(|(_, s)| s.contains("3 (esc)")));
}

#[test]
fn a_non_finite_input_gives_status_2_zero_torque_and_a_warning() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let name = format!("nan-{bad}");
        let f = controller(&name, 2);
        assert_eq!(f.step(0.0, 0.01), OK);
        assert_ne!(torques(&f), [0.0; 4]);
        assert_eq!(f.set("yaw_rate", bad), OK);
        assert_eq!(f.step(0.01, 0.01), WARNING);
        assert_eq!(f.get_int("status"), 2);
        assert_eq!(torques(&f), [0.0; 4]);
        let m = logged(&name);
        // The first warning is initialization's (the controller runs uncalibrated), then the input's.
        let w: Vec<_> = m.iter().filter(|(s, _)| *s == WARNING).collect();
        assert!(w[0].1.contains("uncalibrated"), "{w:?}");
        assert!(w.len() == 2 && w[1].1.contains("yaw_rate") && w[1].1.contains("status 2"), "{w:?}");
        // Once the input is finite again the controller carries on.
        measure(&f, 0.3);
        assert_eq!(f.step(0.02, 0.01), OK);
        assert_eq!(f.get_int("status"), 0);
        assert_ne!(torques(&f), [0.0; 4]);
    }
}

#[test]
fn parameters_are_refused_after_initialization_and_calls_out_of_order() {
    let f = controller("order", 2);
    assert_eq!(f.set_int("mode", 1), ERROR);
    assert_eq!(f.set("m", 1500.0), ERROR);
    assert!(logged("order").iter().any(|(_, m)| m.contains("parameter m can only be set before")));
    // Outputs cannot be set; unknown value references are named.
    assert_eq!(f.set("torque_add_fl", 1.0), ERROR);
    let r = 9999u32;
    let mut x = 0.0;
    assert_eq!(unsafe { fmi2GetReal(f.c, &r, 1, &mut x) }, ERROR);
    assert!(logged("order").iter().any(|(_, m)| m.contains("value reference 9999")));
    // A step that does not continue from the FMU's time.
    assert_eq!(f.step(5.0, 0.01), ERROR);
    assert_eq!(f.step(0.0, -0.01), ERROR);
    assert_eq!(f.step(0.0, 0.01), OK);
    // Unsupported functions say so.
    let mut state = std::ptr::null_mut();
    assert_eq!(unsafe { fmi2GetFMUstate(f.c, &mut state) }, ERROR);
    assert_eq!(unsafe { fmi2CancelStep(f.c) }, ERROR);
    assert!(logged("order").iter().any(|(_, m)| m.contains("fmi2GetFMUstate: not supported")));
    assert_eq!(unsafe { fmi2Terminate(f.c) }, OK);
    assert_eq!(f.step(0.01, 0.01), ERROR);

    let g = Fmu::new(Kind::Controller, "early");
    assert_eq!(g.step(0.0, 0.01), ERROR, "no step before initialization");
}

#[test]
fn bad_parameters_fail_initialization_with_the_key_and_range() {
    let f = Fmu::new(Kind::Controller, "bad-m");
    f.enter();
    assert_eq!(f.set("m", -5.0), OK);
    assert_eq!(f.exit(), ERROR);
    let m = logged("bad-m");
    assert!(m.iter().any(|(_, s)| s.contains("vehicle.mass = -5") && s.contains("allowed range")), "{m:?}");

    let g = Fmu::new(Kind::Controller, "bad-file");
    g.enter();
    assert_eq!(g.set_string("config_file", "/nonexistent/evsc.toml"), OK);
    assert_eq!(g.exit(), ERROR);
    assert!(logged("bad-file").iter().any(|(_, s)| s.contains("/nonexistent/evsc.toml")));

    let h = Fmu::new(Kind::Controller, "bad-mode");
    assert_eq!(h.set_int("mode", 7), ERROR);
    assert!(logged("bad-mode").iter().any(|(_, s)| s.contains("mode = 7")));
    assert_eq!(h.set("Ts", f64::NAN), ERROR);
}

#[test]
fn instances_are_independent_and_reset_starts_over() {
    // b runs alone; a2 runs the same steps while another instance is stepped with other inputs.
    let b = controller("ind-b", 2);
    let a2 = controller("ind-a2", 2);
    let other = controller("ind-other", 1);
    measure(&other, -0.5);
    let mut t = 0.0;
    for _ in 0..30 {
        assert_eq!(b.step(t, 0.01), OK);
        assert_eq!(other.step(t, 0.01), OK);
        assert_eq!(a2.step(t, 0.01), OK);
        t += 0.01;
    }
    assert_eq!(b.outputs(), a2.outputs());
    assert_ne!(b.outputs(), other.outputs());

    // Reset: back to the start values, then the same run again gives the same outputs.
    assert_eq!(unsafe { fmi2Reset(a2.c) }, OK);
    assert_eq!(a2.get_int("mode"), 2);
    assert_eq!(a2.get("vx"), 0.0);
    assert_eq!(torques(&a2), [0.0; 4]);
    a2.enter();
    assert_eq!(a2.set_string("config_file", &deterministic_config()), OK);
    assert_eq!(a2.exit(), OK);
    measure(&a2, 0.3);
    let mut t = 0.0;
    for _ in 0..30 {
        assert_eq!(a2.step(t, 0.01), OK);
        t += 0.01;
    }
    assert_eq!(b.outputs(), a2.outputs());
}

#[test]
fn a_long_communication_step_runs_the_controller_every_ts() {
    // One step of 50 ms = five controller samples with the inputs held.
    let long = controller("long", 2);
    let short = controller("short", 2);
    assert_eq!(long.step(0.0, 0.05), OK);
    for k in 0..5 {
        assert_eq!(short.step(k as f64 * 0.01, 0.01), OK);
    }
    assert_eq!(long.outputs(), short.outputs());
    // Half-period steps: a sample in every other one, outputs held in between.
    let half = controller("half", 2);
    assert_eq!(half.step(0.0, 0.005), OK);
    let first = half.outputs();
    assert_eq!(half.step(0.005, 0.005), OK);
    assert_eq!(half.outputs(), first);
    measure(&half, 0.1);
    assert_eq!(half.step(0.01, 0.005), OK);
    assert_ne!(half.outputs(), first);
}

#[test]
fn the_plant_fmu_is_the_simulators_plant() {
    use evsc_sim::params::SimParams;
    use evsc_sim::plant::{Input, Plant};
    use evsc_sim::road::Road;
    let f = Fmu::new(Kind::Plant, "plant");
    f.enter();
    assert_eq!(f.set("vx0", 25.0), OK);
    assert_eq!(f.set("mu_road", 0.8), OK);
    assert_eq!(f.set("torque_driver", 40.0), OK);
    assert_eq!(f.exit(), OK);
    let p = SimParams::default();
    let mut plant = Plant::new(&p, Road::Uniform { mu: 0.8 }, 25.0);
    plant.state.torque = [40.0; 4];
    let mut t = 0.0;
    for k in 0..200 {
        let hw = 1.5 * (k as f64 * 0.02).sin();
        let add = [20.0, -20.0, 10.0, -10.0];
        for (w, a) in vars::WHEELS.iter().zip(add) {
            assert_eq!(f.set(&format!("torque_add_{w}"), a), OK);
        }
        assert_eq!(f.set("handwheel", hw), OK);
        assert_eq!(f.step(t, 0.01), OK);
        t += 0.01;
        let u = Input { handwheel: hw, torque_cmd: add.map(|a| 40.0 + a) };
        for _ in 0..4 {
            plant.step(&u);
        }
    }
    let s = plant.state;
    for (name, x) in
        [("vx", s.vx), ("vy", s.vy), ("yaw_rate", s.yaw_rate), ("x", s.x), ("y", s.y), ("psi", s.psi)]
    {
        assert!((f.get(name) - x).abs() <= 1e-9 * x.abs().max(1.0), "{name}: {} vs {x}", f.get(name));
    }
    assert!((f.get("beta") - (s.vy / s.vx).atan()).abs() < 1e-12);
    assert_eq!(f.get("mu"), 0.8);
    // A non-finite input is an error and the step is not taken.
    let before = f.get("x");
    assert_eq!(f.set("handwheel", f64::NAN), OK);
    assert_eq!(f.step(t, 0.01), ERROR);
    assert_eq!(f.get("x"), before);
    assert!(logged("plant").iter().any(|(_, m)| m.contains("handwheel") && m.contains("not finite")));
}

#[test]
fn every_variable_of_the_tables_is_reachable_and_value_references_are_unique() {
    for table in [CONTROLLER, PLANT] {
        for (i, v) in table.iter().enumerate() {
            assert!(table[i + 1..].iter().all(|w| w.vr != v.vr && w.name != v.name), "{} twice", v.name);
        }
    }
    let c = Fmu::new(Kind::Controller, "all");
    for v in CONTROLLER.iter().filter(|v| v.ty == vars::Type::Real) {
        assert!(c.get(v.name).is_finite(), "{}", v.name);
    }
    let x = evsc_fmu::xml::model_description(Kind::Controller);
    for v in CONTROLLER {
        assert!(x.contains(&format!("name=\"{}\" valueReference=\"{}\"", v.name, v.vr)), "{}", v.name);
    }
}

#[test]
fn plant_outputs_are_the_start_state_already_in_initialization_mode() {
    let f = Fmu::new(Kind::Plant, "plant-init");
    f.enter();
    assert_eq!(f.set("vx0", 25.0), OK);
    assert_eq!(f.set("mu_road", 0.7), OK);
    let r_wheel = f.get("r_wheel");
    // Read before fmi2ExitInitializationMode, as a master passing values on would.
    let (vx, mu, omega) = (f.get("vx"), f.get("mu"), f.get("omega_fl"));
    assert_eq!((vx, mu), (25.0, 0.7));
    assert!((omega - 25.0 / r_wheel).abs() < 1e-12);
    assert_eq!(f.exit(), OK);
    assert_eq!((f.get("vx"), f.get("mu"), f.get("omega_fl")), (vx, mu, omega));
}

#[test]
fn parameters_left_at_their_start_values_do_not_override_the_config_file() {
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("evsc-fmu-{}-heavy.toml", std::process::id()));
    std::fs::write(&file, "[vehicle]\nmass = 2000.0\nyaw_inertia = 3500.0\n[upper]\nhorizon = 20.0\n")
        .unwrap();
    let f = Fmu::new(Kind::Controller, "cfg-override");
    f.enter();
    // A tool that sets every parameter: all at their start values but Iz.
    for v in CONTROLLER.iter().filter(|v| v.causality == vars::Causality::Parameter) {
        let status = match v.ty {
            vars::Type::Real => f.set(v.name, f.get(v.name)),
            vars::Type::Integer => f.set_int(v.name, f.get_int(v.name)),
            vars::Type::String => f.set_string(v.name, file.to_str().unwrap()),
        };
        assert_eq!(status, OK, "{}", v.name);
    }
    assert_eq!(f.set("Iz", 3000.0), OK);
    assert_eq!(f.exit(), OK, "{:?}", logged("cfg-override"));
    assert_eq!(f.get("m"), 2000.0, "from the file");
    assert_eq!(f.get_int("horizon_upper"), 20, "from the file");
    assert_eq!(f.get("Iz"), 3000.0, "set on the FMU, over the file");
}

#[test]
fn outputs_have_no_direct_feedthrough_and_ranges_are_declared() {
    for kind in [Kind::Controller, Kind::Plant] {
        let x = evsc_fmu::xml::model_description(kind);
        let outputs = &x[x.find("<Outputs>").unwrap()..x.find("</Outputs>").unwrap()];
        let n = vars::table(kind).iter().filter(|v| v.causality == vars::Causality::Output).count();
        assert_eq!(outputs.matches(r#"dependencies="""#).count(), n);
    }
    let x = evsc_fmu::xml::model_description(Kind::Controller);
    assert!(x.contains(r#"name="mode""#) && x.contains(r#"<Integer start="2" min="0" max="3"/>"#));
}

#[test]
fn an_absurd_communication_step_is_refused_not_run() {
    let f = controller("huge-step", 2);
    assert_eq!(f.step(0.0, 1e9), ERROR);
    assert!(logged("huge-step").iter().any(|(_, m)| m.contains("more than")));
    assert_eq!(f.step(0.0, 0.01), OK);
}

#[test]
fn debug_logging_follows_the_categories_asked_for() {
    let cats = |f: &Fmu, on: c_int, names: &[&CStr]| {
        let p: Vec<*const c_char> = names.iter().map(|c| c.as_ptr()).collect();
        unsafe { fmi2SetDebugLogging(f.c, on, p.len(), p.as_ptr()) }
    };
    let infos = |name: &str| logged(name).iter().filter(|(s, _)| *s == OK).count();
    let quiet = Fmu::new(Kind::Plant, "log-errors-only");
    assert_eq!(cats(&quiet, 1, &[c"logStatusError"]), OK);
    quiet.enter();
    assert_eq!(quiet.exit(), OK);
    assert_eq!(infos("log-errors-only"), 0);
    assert_eq!(quiet.step(0.0, -1.0), ERROR);
    assert_eq!(logged("log-errors-only").len(), 1, "errors are logged all the same");

    let all = Fmu::new(Kind::Plant, "log-all");
    assert_eq!(cats(&all, 1, &[c"logAll"]), OK);
    all.enter();
    assert_eq!(all.exit(), OK);
    assert_eq!(infos("log-all"), 1, "{:?}", logged("log-all"));

    assert_eq!(cats(&all, 1, &[c"logEverything"]), ERROR);
    assert!(logged("log-all").iter().any(|(_, m)| m.contains("unknown log category `logEverything`")));
}

/// A controller in `mode` on measured inputs (`inputs` = 1), with `config` as its file.
fn measured_controller(name: &str, mode: i32, config: &str) -> Fmu {
    let f = Fmu::new(Kind::Controller, name);
    f.enter();
    assert_eq!(f.set_int("mode", mode), OK);
    assert_eq!(f.set_int("inputs", 1), OK);
    assert_eq!(f.set_string("config_file", config), OK);
    assert_eq!(f.exit(), OK, "{:?}", logged(name));
    f
}

/// The sensors of `measure`'s car (its lateral acceleration the steady-state one), and NaN on
/// the inputs that measured mode does not read.
fn sense(f: &Fmu, yaw_rate: f64) {
    measure(f, yaw_rate);
    assert_eq!(f.set("ay", 80.0 / 3.6 * yaw_rate), OK);
    for n in ["vx", "vy", "mu"] {
        assert_eq!(f.set(n, f64::NAN), OK);
    }
}

#[test]
fn measured_inputs_run_the_controller_behind_the_estimator_and_leave_vx_vy_mu_unread() {
    use evsc_core::control::{Controller, Measurement};
    use evsc_core::estimation::{Estimated, Observer};
    let f = measured_controller("measured", 2, &deterministic_config());
    assert_eq!(f.get_int("inputs"), 1);
    // The same controller in-process: A behind the observer, as `controllers::make` builds it.
    let mut p = evsc_sim::params::load(Some(std::path::Path::new(&deterministic_config()))).unwrap().core();
    p.estimation.enabled = true;
    let upper = evsc_core::upper::newton::NewtonSolver::from_params(&p);
    let nmpc = evsc_core::nmpc::Nmpc::new(
        &p,
        evsc_core::nmpc::Mode::Adaptive,
        "adaptive",
        upper,
        evsc_core::lower::hinge::HingeNewton::default(),
        evsc_sim::runner::wall_clock,
    );
    let mut native = Estimated::new(&p, Observer::new(&p), nmpc);
    native.reset();
    let vx = 80.0 / 3.6;
    for k in 0..40 {
        let yaw_rate = if k < 10 { 0.0 } else { 0.3 };
        sense(&f, yaw_rate);
        // NaN inputs that are not read give no warning.
        assert_eq!(f.step(k as f64 * 0.01, 0.01), OK, "{:?}", logged("measured"));
        let m = Measurement {
            t: k as f64 * 0.01,
            vx: f64::NAN,
            vy: f64::NAN,
            yaw_rate,
            ax: 0.0,
            ay: vx * yaw_rate,
            delta_f: 0.03,
            omega: [vx / 0.325; 4],
            torque_driver: 30.0,
            mu: f64::NAN,
        };
        let o = native.step(&m);
        let e = o.diag.estimate.unwrap();
        assert_eq!(torques(&f), o.torque_add, "step {k}");
        assert_eq!([f.get("vx_est"), f.get("vy_est"), f.get("mu_est")], [e.vx, e.vy, e.mu], "step {k}");
        assert_eq!(f.get_int("status"), o.diag.status.code() as i32);
    }
    // The wheels' speed (all four read vx / 0.325 at the FMU's rolling radius).
    let wheels = f.get("r_wheel") * vx / 0.325;
    assert!((f.get("vx_est") - wheels).abs() < 0.05 * wheels, "{} vs {wheels}", f.get("vx_est"));
    assert!(f.get("mu_est") > 0.0 && f.get("stability_index").is_finite());
    // States mode: the estimate outputs are 0.
    let s = controller("states-est", 2);
    assert_eq!(s.step(0.0, 0.01), OK);
    assert_eq!([s.get("vx_est"), s.get("vy_est"), s.get("mu_est")], [0.0; 3]);
    assert_eq!(s.get_int("inputs"), 0);
    // Off on measured inputs: no torque, but the estimates, the index and the reference.
    let off = measured_controller("measured-off", 0, &deterministic_config());
    for k in 0..20 {
        sense(&off, 0.2);
        assert_eq!(off.step(k as f64 * 0.01, 0.01), OK, "{:?}", logged("measured-off"));
    }
    assert_eq!(torques(&off), [0.0; 4]);
    assert!(off.get("vx_est") > 20.0 && off.get("yaw_rate_ref") > 0.0);
    assert!(off.get("stability_index").is_finite() && off.get_int("status") == 0);
}

#[test]
fn inputs_is_range_checked_and_the_config_file_can_select_measured_inputs() {
    for bad in [-1, 2, 7] {
        let name = format!("inputs-{bad}");
        let f = Fmu::new(Kind::Controller, &name);
        assert_eq!(f.set_int("inputs", bad), ERROR);
        let m = logged(&name);
        assert!(
            m.iter().any(|(s, t)| *s == ERROR
                && t.contains(&format!("inputs = {bad}"))
                && t.contains("1 (measured")),
            "{m:?}"
        );
        assert_eq!(f.get_int("inputs"), 0, "left as it was");
    }
    let x = evsc_fmu::xml::model_description(Kind::Controller);
    let at = x.find(r#"name="inputs""#).unwrap();
    assert!(x[at..].starts_with(r#"name="inputs" valueReference="403""#), "{}", &x[at..at + 80]);
    assert!(x[at..x[at..].find("</ScalarVariable>").unwrap() + at]
        .contains(r#"<Integer start="0" min="0" max="1"/>"#));

    // `[estimation] enabled = true` in the file selects measured inputs; `inputs` left at its
    // start value (as a tool that sets every parameter leaves it) does not undo it.
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("evsc-fmu-{}-estimation.toml", std::process::id()));
    std::fs::write(&file, "[upper]\nmax_time = 1.0\n[estimation]\nenabled = true\n").unwrap();
    let f = Fmu::new(Kind::Controller, "inputs-file");
    f.enter();
    assert_eq!(f.set_int("inputs", 0), OK);
    assert_eq!(f.set_string("config_file", file.to_str().unwrap()), OK);
    assert_eq!(f.exit(), OK, "{:?}", logged("inputs-file"));
    assert_eq!(f.get_int("inputs"), 1, "measured, from the file");
    sense(&f, 0.1);
    assert_eq!(f.step(0.0, 0.01), OK, "vx, vy and mu are not read: {:?}", logged("inputs-file"));
    assert!(f.get("vx_est") > 20.0);
    // And `inputs` = 1 selects them over a file that leaves the estimator off.
    let g = measured_controller("inputs-param", 2, &deterministic_config());
    assert_eq!(g.get_int("inputs"), 1);
    // Reset returns to the start value.
    assert_eq!(unsafe { fmi2Reset(g.c) }, OK);
    assert_eq!(g.get_int("inputs"), 0);
}

#[test]
fn a_lasting_non_finite_sensor_is_a_sensor_fault_status_4() {
    let f = measured_controller("sensor-fault", 2, &deterministic_config());
    let mut t = 0.0;
    for _ in 0..10 {
        sense(&f, 0.3);
        assert_eq!(f.step(t, 0.01), OK);
        t += 0.01;
    }
    assert_ne!(torques(&f), [0.0; 4]);
    let vx_est = f.get("vx_est");
    // A NaN gyro: a warning naming it, the controller on its last plausible value (status 5) ...
    assert_eq!(f.set("yaw_rate", f64::NAN), OK);
    assert_eq!(f.step(t, 0.01), WARNING);
    t += 0.01;
    assert_eq!(f.get_int("status"), 5);
    assert_ne!(torques(&f), [0.0; 4]);
    assert!((f.get("vx_est") - vx_est).abs() < 0.1, "the estimate goes on");
    let m = logged("sensor-fault");
    assert!(
        m.iter().any(|(s, w)| *s == WARNING && w.contains("yaw_rate") && w.contains("status 4")),
        "{m:?}"
    );
    // ... and once it has lasted `plausibility.fault_time` (0.2 s), a sensor fault: passive, latched.
    for _ in 0..40 {
        assert_eq!(f.step(t, 0.01), WARNING);
        t += 0.01;
    }
    assert_eq!((f.get_int("status"), torques(&f)), (4, [0.0; 4]));
    sense(&f, 0.3);
    assert_eq!(f.step(t, 0.01), OK);
    t += 0.01;
    assert_eq!((f.get_int("status"), torques(&f)), (4, [0.0; 4]));
    // Plausible again: normal operation within 0.5 s.
    let mut back = 0;
    while f.get_int("status") != 0 {
        sense(&f, 0.3);
        assert_eq!(f.step(t, 0.01), OK);
        t += 0.01;
        back += 1;
        assert!(back < 50, "no recovery within 0.5 s");
    }
    assert_ne!(torques(&f), [0.0; 4]);
}

#[test]
fn one_absurd_sample_does_not_corrupt_the_measured_controller() {
    // The defect: one yaw_rate = 1e6 sent the speed estimate to −3516 m/s and left the
    // controller inactive for good. Now the sample is replaced by the last plausible one.
    for (name, signal, value) in [("absurd-gyro", "yaw_rate", 1e6), ("absurd-ay", "ay", 1000.0)] {
        let f = measured_controller(name, 2, &deterministic_config());
        let mut t = 0.0;
        for _ in 0..30 {
            sense(&f, 0.3);
            assert_eq!(f.step(t, 0.01), OK);
            t += 0.01;
        }
        let (vx_est, clean) = (f.get("vx_est"), torques(&f));
        sense(&f, 0.3);
        assert_eq!(f.set(signal, value), OK);
        assert_eq!(f.step(t, 0.01), OK);
        t += 0.01;
        assert_eq!(f.get_int("status"), 5, "{name}: substituted");
        for _ in 0..30 {
            sense(&f, 0.3);
            assert_eq!(f.step(t, 0.01), OK);
            t += 0.01;
        }
        assert_eq!(f.get_int("status"), 0, "{name}");
        assert!((f.get("vx_est") - vx_est).abs() < 0.5, "{name}: {} against {vx_est}", f.get("vx_est"));
        let now = torques(&f);
        for w in 0..4 {
            assert!(
                now[w].is_finite() && (now[w] - clean[w]).abs() < 50.0,
                "{name}: {now:?} against {clean:?}"
            );
        }
    }
}
