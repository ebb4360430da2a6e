//! Building the firmware: the tools it needs, `firmware/`, and its `cargo build` with the
//! recording embedded at one of evsc-core's capacities.

use crate::QEMU;
use anyhow::{anyhow, bail, Context as _, Result};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The firmware's target.
pub const TARGET: &str = "thumbv7em-none-eabihf";
/// The environment variable that names the recording to the firmware's build script.
pub const RECORDING_ENV: &str = "EVSC_FIRMWARE_RECORDING";

/// The tools the firmware needs, found.
#[derive(Clone, Debug)]
pub struct Tools {
    pub cargo: OsString,
    pub rustc_version: String,
    pub qemu_version: String,
}

fn output_of(cmd: &mut Command) -> Result<String> {
    let o = cmd.stdin(Stdio::null()).output()?;
    if !o.status.success() {
        bail!("{}", String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Checks that QEMU and the Rust target are installed, with an error that says what to install.
pub fn check_tools() -> Result<Tools> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let qemu_version = output_of(Command::new(QEMU).arg("--version")).map_err(|e| {
        anyhow!(
            "{QEMU} is needed to run the firmware and could not be run ({e}); install it: \
             apt-get install qemu-system-arm"
        )
    })?;
    let qemu_version = qemu_version.lines().next().unwrap_or_default().to_string();
    let machines = output_of(Command::new(QEMU).args(["-M", "help"]))?;
    if !machines.lines().any(|l| l.starts_with("mps2-an500 ")) {
        bail!("{qemu_version} has no machine mps2-an500 (the Cortex-M7 MPS2 board); install Debian's qemu-system-arm");
    }
    let rustc_version = output_of(Command::new(&rustc).arg("-V")).context("rustc -V")?;
    let sysroot =
        output_of(Command::new(&rustc).args(["--print", "sysroot"])).context("rustc --print sysroot")?;
    let lib = Path::new(&sysroot).join("lib/rustlib").join(TARGET).join("lib");
    if !lib.is_dir() {
        bail!(
            "the Rust target {TARGET} is not installed for {rustc_version} ({} is missing); \
             install it: rustup target add {TARGET}",
            lib.display()
        );
    }
    Ok(Tools { cargo, rustc_version, qemu_version })
}

/// `firmware/` of the repository.
pub fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../firmware")
}

/// evsc-core's fixed capacities in a firmware build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Capacity {
    /// As on the host: upper horizons up to 50, lower up to 10.
    Default,
    /// `--cfg evsc_small_capacity`: the default horizons only (upper 10, lower 5).
    Small,
}

impl Capacity {
    pub const ALL: [Capacity; 2] = [Capacity::Default, Capacity::Small];

    /// Short name for the report.
    pub fn name(self) -> &'static str {
        match self {
            Capacity::Default => "default capacities",
            Capacity::Small => "`--cfg evsc_small_capacity`",
        }
    }

    /// `MAX_HORIZON` and `MAX_LOWER_HORIZON` of the build.
    pub fn horizons(self) -> (usize, usize) {
        match self {
            Capacity::Default => (evsc_core::upper::MAX_HORIZON, evsc_core::lower::MAX_LOWER_HORIZON),
            Capacity::Small => (10, 5),
        }
    }

    /// The build's target directory under `firmware/`.
    fn target_dir(self) -> &'static str {
        match self {
            Capacity::Default => "target",
            Capacity::Small => "target/small-capacity",
        }
    }
}

/// Builds the firmware (`cargo build --release --locked` in `firmware/`, its own workspace and
/// lock file, output under `firmware/target`) with `recording` embedded; returns the ELF's path.
pub fn build_firmware(tools: &Tools, recording: &Path, capacity: Capacity) -> Result<PathBuf> {
    let dir = firmware_dir().canonicalize().context("firmware/ not found")?;
    let target_dir = dir.join(capacity.target_dir());
    cargo_build_firmware(tools, &dir, &target_dir, recording, capacity, capacity.name())
}

/// `cargo build --release --locked` of the firmware package in `dir` into `target_dir`, with
/// `recording` embedded and `capacity`'s cfg; `what` names the build in errors.
pub(crate) fn cargo_build_firmware(
    tools: &Tools,
    dir: &Path,
    target_dir: &Path,
    recording: &Path,
    capacity: Capacity,
    what: &str,
) -> Result<PathBuf> {
    let mut cmd = Command::new(&tools.cargo);
    cmd.current_dir(dir)
        .args(["build", "--release", "--locked", "--target", TARGET, "--target-dir"])
        .arg(target_dir)
        .env(RECORDING_ENV, recording)
        .stdin(Stdio::null());
    if capacity == Capacity::Small {
        // Added to the rustflags of .cargo/config.toml (cargo merges the lists).
        cmd.args(["--config", &format!("target.{TARGET}.rustflags=[\"--cfg\", \"evsc_small_capacity\"]")]);
    }
    // What a surrounding cargo or CI may have set would change the firmware's build: RUSTFLAGS
    // would replace the CPU setting of .cargo/config.toml, a target dir would mix two workspaces.
    for v in [
        "RUSTFLAGS",
        "CARGO_ENCODED_RUSTFLAGS",
        "CARGO_BUILD_RUSTFLAGS",
        "CARGO_TARGET_DIR",
        "CARGO_BUILD_TARGET",
        "CARGO_BUILD_TARGET_DIR",
    ] {
        cmd.env_remove(v);
    }
    let o = cmd.output().context("running cargo build for the firmware")?;
    if !o.status.success() {
        bail!("cargo build of the firmware ({what}) failed:\n{}", String::from_utf8_lossy(&o.stderr));
    }
    let elf = target_dir.join(TARGET).join("release/evsc-firmware");
    if !elf.is_file() {
        bail!("the firmware build left no {}", elf.display());
    }
    Ok(elf)
}
