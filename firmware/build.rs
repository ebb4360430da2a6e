//! Puts the linker script on the link line and the recorded measurements into `OUT_DIR`.
//!
//! The recording is not part of the repository: crates/evsc-embedded generates it (controller A's
//! measurements of the dlc-decel lane change, 13 little-endian f64 per step, `Measurement`'s
//! fields in order) and names it in `EVSC_FIRMWARE_RECORDING` when it builds this program.

use std::path::PathBuf;
use std::{env, fs};

/// f64 fields of one `evsc_core::control::Measurement` in the recording.
const FIELDS: usize = 13;

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    // cortex-m-rt's link.x includes memory.x: found in the package's root.
    let root = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    println!("cargo:rustc-link-search={}", root.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rustc-link-arg-bins=-Tlink.x");

    println!("cargo:rerun-if-env-changed=EVSC_FIRMWARE_RECORDING");
    let Some(src) = env::var_os("EVSC_FIRMWARE_RECORDING") else {
        panic!(
            "EVSC_FIRMWARE_RECORDING is not set: it names the recorded measurements to embed. \
             Build the firmware through crates/evsc-embedded \
             (cargo run --release -p evsc-embedded, or its tests), which records them first."
        );
    };
    let src = PathBuf::from(src);
    println!("cargo:rerun-if-changed={}", src.display());
    let bytes = fs::read(&src).unwrap_or_else(|e| panic!("cannot read {}: {e}", src.display()));
    assert!(
        !bytes.is_empty() && bytes.len() % (8 * FIELDS) == 0,
        "{}: {} bytes is not a whole number of {FIELDS}-f64 measurements",
        src.display(),
        bytes.len()
    );
    fs::write(out.join("recording.bin"), &bytes).expect("write recording.bin");
    fs::write(
        out.join("recording.rs"),
        format!("/// Bytes of the embedded recording.\npub const RECORDING_LEN: usize = {};\n", bytes.len()),
    )
    .expect("write recording.rs");
}
