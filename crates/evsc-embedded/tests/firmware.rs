//! Controller A on the Cortex-M7 under QEMU equals the host bit for bit.
//!
//! Records the dlc-decel lane change (4.0–8.0 s), replays it on the host, builds `firmware/` for
//! thumbv7em-none-eabihf with the recording embedded — with evsc-core's default capacities and with
//! `--cfg evsc_small_capacity` — runs both on QEMU's mps2-an500 and compares. Needs
//! `qemu-system-arm` (Debian: qemu-system-arm) and the Rust target
//! (`rustup target add thumbv7em-none-eabihf`): without them it fails and says so — CI installs
//! both. The recording is written to a temporary folder that is removed; the firmware's build
//! output stays in `firmware/target` (ignored by git), like cargo's own.

use evsc_embedded::{measure, Capacity, Measured, CALIBRATION_ITERATIONS, NS_PER_TICK};
use std::sync::OnceLock;

/// One recording, build and run for both tests (the second waits for the first's).
fn measured() -> &'static Measured {
    static M: OnceLock<Result<Measured, String>> = OnceLock::new();
    match M.get_or_init(|| measure(&Capacity::ALL).map_err(|e| format!("{e:#}"))) {
        Ok(m) => m,
        Err(e) => panic!("the firmware could not be built or run: {e}"),
    }
}

#[test]
fn the_cortex_m7_firmware_gives_the_hosts_torques_bit_for_bit() {
    let m = measured();
    assert!(m.measurements.len() >= 300, "only {} steps recorded", m.measurements.len());
    // The controller acts in this window: the comparison is not one of zeros.
    let active = m.host.iter().filter(|h| h.torque.iter().any(|t| t.abs() > 1.0)).count();
    assert!(active > m.host.len() / 2, "only {active} of {} steps with torque", m.host.len());
    assert_eq!(m.builds.len(), Capacity::ALL.len());
    for b in &m.builds {
        let c = &b.comparison;
        let name = b.capacity.name();
        assert!(c.times_equal, "{name}: the firmware read other measurements than the host recorded");
        assert!(
            c.bit_for_bit(),
            "{name}: {} of {} steps equal, largest difference {:e} N·m, first difference {:?}",
            c.equal,
            c.steps,
            c.max_abs_diff,
            c.first_difference
        );
        // The profiling pass (a counting clock, timed solvers) solved the same problems.
        assert!(b.firmware.profile_equal, "{name}: the profiling pass gave other torques");
        assert_eq!(b.firmware.profile.len(), m.measurements.len());
    }
}

#[test]
fn the_firmware_does_f64_in_hardware_and_its_counts_are_sound() {
    let m = measured();
    for b in &m.builds {
        let (s, fw, name) = (&b.sizes, &b.firmware, b.capacity.name());
        assert!(
            s.soft_float.is_empty(),
            "{name}: f64 soft-float helpers in the firmware: {:?}",
            s.soft_float
        );
        // The calibration loop: 2 instructions an iteration, NS_PER_TICK instructions a tick.
        let expected = 2 * CALIBRATION_ITERATIONS / NS_PER_TICK;
        assert!(
            fw.calibration_ticks.abs_diff(expected) <= 1,
            "{name}: {} ticks for {} instructions: is QEMU counting instructions (-icount shift=0)?",
            fw.calibration_ticks,
            2 * CALIBRATION_ITERATIONS
        );
        assert!(b.instructions.median > 1e4 && b.instructions.max >= b.instructions.median, "{name}");
        assert!(fw.stack_high_water_steps > 1024 && fw.stack_high_water < fw.stack_size, "{name}");
        assert!(fw.nmpc_size > 0 && s.bss >= fw.nmpc_size, "{name}");
        assert_eq!(s.recording, fw.recording_len, "{name}");
        assert!(s.text > 0 && s.flash_controller() < s.flash(), "{name}");
    }
    // The small capacities hold the controller in less RAM.
    let [d, small] = [&m.builds[0], &m.builds[1]];
    assert!(small.firmware.nmpc_size < d.firmware.nmpc_size);
}

/// `name → version` of a Cargo.lock (registry packages; a name locked twice keeps both).
fn locked(path: &std::path::Path) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    let mut name = None;
    for line in text.lines() {
        if let Some(n) = line.strip_prefix("name = ") {
            name = Some(n.trim_matches('"').to_string());
        } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name.take()) {
            out.push((n, v.trim_matches('"').to_string()));
        }
    }
    out
}

#[test]
fn the_firmware_locks_the_maths_crates_the_host_locks() {
    // The bits agree because both sides run the same Rust maths: firmware/Cargo.lock must hold
    // the root lock's versions of the crates evsc-core computes with.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let host = locked(&root.join("Cargo.lock"));
    let firmware = locked(&root.join("firmware/Cargo.lock"));
    for krate in ["libm", "nalgebra", "simba", "num-traits", "num-complex", "approx"] {
        let versions = |l: &[(String, String)]| -> Vec<String> {
            l.iter().filter(|(n, _)| n == krate).map(|(_, v)| v.clone()).collect()
        };
        let (h, f) = (versions(&host), versions(&firmware));
        assert!(!f.is_empty(), "{krate} is not in firmware/Cargo.lock");
        assert!(
            f.iter().all(|v| h.contains(v)),
            "firmware/Cargo.lock has {krate} {f:?}, the root Cargo.lock {h:?}: \
             run `cargo update -p {krate} --precise <version>` in firmware/"
        );
    }
}
