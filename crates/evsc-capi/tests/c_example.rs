//! The C API from C: `examples/c/replay.c` built with the system's C compiler against the shared
//! library replays a closed-loop dlc-decel recording and must give the Rust controller's torques
//! bit for bit; `tests/c/errors.c`, built against the static library, walks the error paths.
//! Every compiler and program run is bounded in time; the temporary files go with the test.

use evsc_core::control::Controller;
use evsc_sim::params::SimParams;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longest a compiler run may take.
const COMPILE_TIMEOUT: Duration = Duration::from_secs(120);
/// Longest a C program may run (a debug build's replay of 401 steps takes about a second).
const RUN_TIMEOUT: Duration = Duration::from_secs(60);

fn crate_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A temporary folder, removed when dropped (also when the test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("evsc-capi-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("a temporary folder");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The folder holding this crate's `file` (`libevsc_capi.so`, `libevsc_capi.a`) as cargo built
/// it for this test: beside the test's executable (`…/debug/deps`) or one up (`…/debug`),
/// whatever `CARGO_TARGET_DIR` is. Built with `cargo build -p evsc-capi` when missing.
fn library(file: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    let deps = exe.parent().expect("the test's folder").to_path_buf();
    let candidates = [deps.join(file), deps.parent().map(|p| p.join(file)).unwrap_or_default()];
    if let Some(found) = candidates.iter().find(|p| p.is_file()) {
        return found.clone();
    }
    // Not built with the test (cargo builds every crate type of the library for it): build it.
    let profile_dir = deps.parent().expect("the profile folder");
    let target_dir = profile_dir.parent().expect("the target folder");
    let mut cargo = Command::new(env!("CARGO"));
    cargo.args(["build", "-p", "evsc-capi", "--lib"]).env("CARGO_TARGET_DIR", target_dir);
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        cargo.arg("--release");
    }
    let status = run(&mut cargo, Duration::from_secs(600), None).0;
    assert!(status, "cargo build -p evsc-capi failed");
    candidates
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("{file} not found beside {}", exe.display()))
}

/// Runs `cmd` with a deadline, stdout into `stdout` (a file: no pipe to fill), stderr kept;
/// (succeeded, stderr).
fn run(cmd: &mut Command, timeout: Duration, stdout: Option<&Path>) -> (bool, String) {
    let err_file = tempfile_path("stderr");
    let err = std::fs::File::create(&err_file).expect("a stderr file");
    cmd.stdin(Stdio::null()).stderr(err);
    match stdout {
        Some(p) => cmd.stdout(std::fs::File::create(p).expect("a stdout file")),
        None => cmd.stdout(Stdio::null()),
    };
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            let _ = std::fs::remove_file(&err_file);
            panic!("{cmd:?} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stderr = std::fs::read_to_string(&err_file).unwrap_or_default();
    let _ = std::fs::remove_file(&err_file);
    (status.success(), stderr)
}

/// A fresh path in the system's temporary folder.
fn tempfile_path(what: &str) -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!("evsc-capi-{what}-{}-{n}", std::process::id()))
}

/// The system's C compiler: `CC`, else `cc`.
fn cc() -> Command {
    Command::new(std::env::var_os("CC").unwrap_or_else(|| "cc".into()))
}

/// Compiles `source` into `exe` with the header's folder on the include path and `link` after.
fn compile(source: &Path, exe: &Path, link: &[String]) {
    let mut c = cc();
    c.args(["-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-I"])
        .arg(crate_dir().join("include"))
        .arg(source)
        .arg("-o")
        .arg(exe)
        .args(link);
    let (ok, stderr) = run(&mut c, COMPILE_TIMEOUT, None);
    assert!(ok, "{c:?} failed:\n{stderr}");
}

/// One `step` line of `replay`: time, torques (bits) and status.
#[derive(Debug, PartialEq)]
struct Step {
    t: u64,
    torque: [u64; 4],
    status: i32,
}

fn parse_replay(text: &str) -> Vec<Step> {
    let mut steps = Vec::new();
    let mut done = None;
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first() {
            Some(&"step") => {
                assert_eq!(w.len(), 8, "{line}");
                assert_eq!(w[1].parse::<usize>().unwrap(), steps.len(), "{line}");
                let hex = |s: &str| u64::from_str_radix(s, 16).unwrap_or_else(|_| panic!("{line}"));
                steps.push(Step {
                    t: hex(w[2]),
                    torque: [hex(w[3]), hex(w[4]), hex(w[5]), hex(w[6])],
                    status: w[7].parse().unwrap(),
                });
            }
            Some(&"done") => done = Some(w[1].parse::<usize>().unwrap()),
            _ => panic!("unexpected line {line:?}"),
        }
    }
    assert_eq!(done, Some(steps.len()), "replay did not finish");
    steps
}

#[test]
fn replay_in_c_gives_the_rust_controllers_torques_bit_for_bit() {
    let tmp = TempDir::new("replay");
    // The measurements controller A saw from 4 to 8 s of a closed-loop dlc-decel run (as
    // crates/evsc-embedded records them for the firmware), in its binary format.
    let ms = evsc_embedded::recording::record().expect("the dlc-decel recording");
    let recording = tmp.0.join("dlc-decel.bin");
    std::fs::write(&recording, evsc_embedded::recording::encode(&ms)).unwrap();

    // The Rust controller, as the CLI and the Python package make it.
    let mut rust = evsc_campaign::controllers::make("adaptive", &SimParams::default()).unwrap();
    let expected: Vec<Step> = ms
        .iter()
        .map(|m| {
            let o = rust.step(m);
            Step {
                t: m.t.to_bits(),
                torque: o.torque_add.map(f64::to_bits),
                status: o.diag.status.code().into(),
            }
        })
        .collect();
    let active = expected.iter().filter(|s| s.torque.iter().any(|&b| f64::from_bits(b) != 0.0)).count();
    assert!(active > ms.len() / 2, "the recording hardly exercises the controller: {active} active steps");

    // replay.c against the shared library.
    let so = library("libevsc_capi.so");
    let lib_dir = so.parent().unwrap();
    let exe = tmp.0.join("replay");
    let link = [
        format!("-L{}", lib_dir.display()),
        "-levsc_capi".into(),
        format!("-Wl,-rpath,{}", lib_dir.display()),
    ];
    compile(&crate_dir().join("../../examples/c/replay.c"), &exe, &link);
    for args in [&[][..], &["--ecu"][..]] {
        let out = tmp.0.join("replay.out");
        // The library it was linked against: cargo's LD_LIBRARY_PATH (searched before the
        // run path) also names target/debug, where an older `cargo build` may have left one.
        let mut replay = Command::new(&exe);
        replay.env("LD_LIBRARY_PATH", lib_dir).args(args).arg(&recording);
        let (ok, stderr) = run(&mut replay, RUN_TIMEOUT, Some(&out));
        assert!(ok, "replay {args:?} failed:\n{stderr}");
        let got = parse_replay(&std::fs::read_to_string(&out).unwrap());
        assert_eq!(got.len(), expected.len(), "replay {args:?}");
        for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
            assert_eq!(g, e, "replay {args:?}: step {i} differs from the Rust controller's");
        }
        let max = got.iter().flat_map(|s| s.torque).map(|b| f64::from_bits(b).abs()).fold(0.0, f64::max);
        eprintln!(
            "replay {args:?}: {} steps ({} to {} s), torques bit-equal to the Rust controller's; {active} \
             steps with torque, max |torque| {max:.1} N·m",
            got.len(),
            ms[0].t,
            ms[ms.len() - 1].t
        );
    }
}

#[test]
fn the_ecu_subset_is_controller_a_of_the_library() {
    // The heap-free controller in caller memory against `make("adaptive")` and the firmware's
    // host replay (crates/evsc-embedded), on a short synthetic drive with a steering input.
    use evsc_capi::ecu::*;
    use evsc_capi::{EvscMeasurement, EvscOutput, EVSC_OK};
    let mut memory = vec![0u64; evsc_ecu_size_of_controller().div_ceil(8)];
    assert!(evsc_ecu_align_of_controller() <= 8);
    let mut c = std::ptr::null_mut();
    // SAFETY: the buffer holds the size asked for, aligned to 8.
    let rc = unsafe { evsc_ecu_init(memory.as_mut_ptr().cast(), memory.len() * 8, &mut c) };
    assert_eq!(rc, EVSC_OK);
    let mut rust = evsc_campaign::controllers::make("adaptive", &SimParams::default()).unwrap();
    let mut firmware = evsc_embedded::recording::controller_a();
    let mut torques = Vec::new();
    for k in 0..150 {
        if k == 100 {
            // Reset: as built, bit for bit.
            // SAFETY: `c` is the controller just built.
            assert_eq!(unsafe { evsc_ecu_reset(c) }, EVSC_OK);
            rust = evsc_campaign::controllers::make("adaptive", &SimParams::default()).unwrap();
            firmware = evsc_embedded::recording::controller_a();
        }
        let t = 0.01 * (k % 100) as f64;
        let delta = 0.08 * (std::f64::consts::TAU * 0.7 * t).sin();
        let m = evsc_core::control::Measurement {
            t,
            vx: 22.0,
            vy: -0.4 * delta * 10.0,
            yaw_rate: 3.0 * delta,
            ax: -1.0,
            ay: 60.0 * delta,
            delta_f: delta,
            omega: [70.5, 71.2, 70.8, 71.0],
            torque_driver: -100.0,
            mu: 0.6,
        };
        let mut out = EvscOutput::EMPTY;
        // SAFETY: `c` is the controller just built; `m` and `out` are valid.
        assert_eq!(unsafe { evsc_ecu_step(c, &EvscMeasurement::from_measurement(&m), &mut out) }, EVSC_OK);
        let (r, f) = (rust.step(&m), firmware.step(&m));
        assert_eq!(out.torque_add.map(f64::to_bits), r.torque_add.map(f64::to_bits), "step {k}");
        assert_eq!(out.torque_add.map(f64::to_bits), f.torque_add.map(f64::to_bits), "step {k}");
        assert_eq!(out.status, i32::from(r.diag.status.code()));
        torques.push(out.torque_add.map(f64::to_bits));
    }
    assert_eq!(torques[..50], torques[100..]);
    assert!(torques.iter().flatten().any(|&b| f64::from_bits(b) != 0.0));
}

#[test]
fn the_error_paths_from_c() {
    let tmp = TempDir::new("errors");
    // Against the static library: the system libraries Rust's std needs on Linux after it.
    let a = library("libevsc_capi.a");
    let exe = tmp.0.join("errors");
    // (`rustc --print native-static-libs` lists them), and IPOPT when the build has it (a
    // workspace build with `--all-features` gives the registry `adaptive-ipopt`).
    let mut link = vec![a.display().to_string()];
    if evsc_campaign::controllers::available().contains(&"adaptive-ipopt") {
        link.push("-lipopt".into());
    }
    link.extend(["-lgcc_s", "-lutil", "-lrt", "-lpthread", "-lm", "-ldl", "-lc"].map(String::from));
    compile(&crate_dir().join("tests/c/errors.c"), &exe, &link);
    let out = tmp.0.join("errors.out");
    let (ok, stderr) = run(&mut Command::new(&exe), RUN_TIMEOUT, Some(&out));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(ok, "errors.c failed:\n{text}\n{stderr}");
    assert!(text.lines().any(|l| l.starts_with("checks ") && l.ends_with(" failed 0")), "{text}");
    let msg = |what: &str| {
        let prefix = format!("msg {what} ");
        text.lines()
            .find_map(|l| l.strip_prefix(&prefix))
            .unwrap_or_else(|| panic!("no message {what} in\n{text}"))
            .to_string()
    };
    // The messages are the library's own: the CLI's reader of a parameter file, the registry's.
    let origin = Path::new(evsc_capi::host::PARAMS_ORIGIN);
    for (what, toml) in [
        ("range", "[vehicle]\nmass = -5\n"),
        ("syntax", "[vehicle\nmass = 1650\n"),
        ("unknown_key", "[vehicle]\nmas = 1650\n"),
    ] {
        let e = evsc_sim::params::load_str(toml, origin).unwrap_err().to_string();
        assert_eq!(msg(what), e, "{what}");
    }
    assert_eq!(msg("range"), "params_toml: vehicle.mass = -5 is outside the allowed range [100, 10000] kg");
    let e = evsc_campaign::controllers::make("pid", &SimParams::default()).err().unwrap().to_string();
    assert_eq!(msg("unknown"), e);
    assert!(text.contains(&format!("version {}", env!("CARGO_PKG_VERSION"))), "{text}");
    eprintln!(
        "{}",
        text.lines()
            .filter(|l| l.starts_with("checks") || l.starts_with("ecu"))
            .collect::<Vec<_>>()
            .join("\n")
    );
}
