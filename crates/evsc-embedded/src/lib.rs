//! # evsc-embedded
//!
//! Controller A on a microcontroller, checked and measured from the host (`docs/embedded.md`):
//!
//! 1. [`record`]: run the dlc-decel lane change in the simulator with controller A (zero clock,
//!    so the run is deterministic) and keep the measurements it saw from 4.0 to 8.0 s;
//! 2. [`replay`]: feed them to a fresh, identical controller on the host: the expected torques;
//! 3. [`build_firmware`]: build `firmware/` (bare metal, Cortex-M7) with the recording embedded;
//! 4. [`run_qemu`]: run it on QEMU's `mps2-an500` with instruction counting (`-icount shift=0`)
//!    and read what it prints over semihosting;
//! 5. [`compare`] the torques bit for bit, read the ELF's sizes ([`elf_sizes`]) and write the
//!    report ([`report`]).
//!
//! [`measure`] does all of it, with its temporary files in a folder it removes.

use anyhow::{anyhow, bail, Context as _, Result};
use evsc_core::control::{Controller, Measurement, Output};
use evsc_core::lower::ipm::DenseIpm;
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_sim::params::SimParams;
use evsc_sim::scenario::Scenario;
use std::ffi::OsString;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

pub mod precision;

/// The maneuver the measurements come from.
pub const SCENARIO: &str = "dlc-decel";
/// The recorded window [s], both ends included.
pub const WINDOW: (f64, f64) = (4.0, 8.0);
/// f64 fields of one [`Measurement`] in the recording: [`Measurement::to_fields`], little-endian
/// (`firmware/src/main.rs` reads them back with [`Measurement::from_fields`]).
pub const FIELDS: usize = Measurement::FIELDS;
/// The firmware's target.
pub const TARGET: &str = "thumbv7em-none-eabihf";
/// The environment variable that names the recording to the firmware's build script.
pub const RECORDING_ENV: &str = "EVSC_FIRMWARE_RECORDING";
/// The QEMU machine and CPU: the MPS2 board with ARM's AN500 FPGA image, a Cortex-M7 with the
/// double-precision FPU.
pub const QEMU: &str = "qemu-system-arm";
pub const QEMU_ARGS: [&str; 14] = [
    "-M",
    "mps2-an500",
    "-cpu",
    "cortex-m7",
    "-nographic",
    "-monitor",
    "none",
    "-serial",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
    // One guest instruction = 2^0 ns of virtual time; the board's timers count virtual time.
    "-icount",
    "shift=0",
    "-kernel",
];
/// Virtual nanoseconds per tick of the board's timer (25 MHz); with `-icount shift=0`, also
/// instructions per tick.
pub const NS_PER_TICK: u64 = 40;
/// Iterations of the firmware's two-instruction calibration loop.
pub const CALIBRATION_ITERATIONS: u64 = 1_000_000;
/// The clock rate the times are estimated at [Hz] (a Cortex-M7 such as an STM32H7 at 480 MHz).
pub const CLOCK_HZ: f64 = 480e6;
/// Cycles per instruction the time estimates assume.
pub const CPIS: [f64; 2] = [1.0, 2.0];
/// The control period [s].
pub const PERIOD: f64 = 0.01;
/// Targets: RAM (statics and stack), flash for the controller, step time median and worst [s].
pub const RAM_TARGET: u64 = 64 * 1024;
pub const FLASH_TARGET: u64 = 256 * 1024;
pub const MEDIAN_TARGET: f64 = 2e-3;
pub const WORST_TARGET: f64 = 5e-3;
/// Soft-float helpers of f64 arithmetic: none may be in the ELF (the FPU does f64 in hardware).
pub const SOFT_FLOAT_HELPERS: [&str; 13] = [
    "__aeabi_dadd",
    "__aeabi_dsub",
    "__aeabi_drsub",
    "__aeabi_dmul",
    "__aeabi_ddiv",
    "__adddf3",
    "__subdf3",
    "__muldf3",
    "__divdf3",
    "__aeabi_f2d",
    "__aeabi_d2f",
    "__extendsfdf2",
    "__truncdfsf2",
];
/// The name of the recording's symbol in the firmware.
pub const RECORDING_SYMBOL: &str = "EVSC_RECORDING";
/// How long QEMU may run the firmware.
pub const QEMU_TIMEOUT: Duration = Duration::from_secs(600);

/// The clock of every controller here: always 0 s, so the upper layer's time cap never cuts a
/// solve short and host and firmware do the same work.
pub fn zero_clock() -> f64 {
    0.0
}

/// Controller A as the firmware builds it: `Nmpc` in `Mode::Adaptive` with the Newton–Riccati
/// upper layer and the dense interior-point lower layer at `Params::default()`.
pub type ControllerA = Nmpc<NewtonSolver, DenseIpm>;

/// A fresh controller A with the zero clock.
pub fn controller_a() -> ControllerA {
    let p = Params::default();
    Nmpc::new(&p, Mode::Adaptive, "adaptive", NewtonSolver::from_params(&p), DenseIpm::default(), zero_clock)
}

/// A controller that keeps every measurement it is given.
struct Recorder<C> {
    inner: C,
    log: Vec<Measurement>,
}

impl<C: Controller> Controller for Recorder<C> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn reset(&mut self) {
        self.log.clear();
        self.inner.reset();
    }
    fn step(&mut self, m: &Measurement) -> Output {
        self.log.push(*m);
        self.inner.step(m)
    }
}

/// The measurements controller A saw in [`SCENARIO`] (default parameters, zero clock) from
/// `WINDOW.0` to `WINDOW.1`.
pub fn record() -> Result<Vec<Measurement>> {
    let scenario = Scenario::builtin(SCENARIO).ok_or_else(|| anyhow!("no built-in scenario {SCENARIO}"))?;
    let params = SimParams::default();
    if params.core() != Params::default() {
        bail!("the simulator's default controller parameters differ from Params::default()");
    }
    let mut rec = Recorder { inner: controller_a(), log: Vec::new() };
    let out = evsc_sim::runner::run(&scenario, &params, &mut rec, &mut |_| {});
    if let Some(f) = out.failure {
        bail!("the {SCENARIO} run failed: {f}");
    }
    let eps = 1e-9;
    let kept: Vec<Measurement> =
        rec.log.into_iter().filter(|m| m.t >= WINDOW.0 - eps && m.t <= WINDOW.1 + eps).collect();
    if kept.is_empty() {
        bail!("the {SCENARIO} run has no step between {} and {} s", WINDOW.0, WINDOW.1);
    }
    Ok(kept)
}

/// The recording's bytes: [`FIELDS`] little-endian f64 per measurement.
pub fn encode(ms: &[Measurement]) -> Vec<u8> {
    ms.iter().flat_map(Measurement::to_fields).flat_map(f64::to_le_bytes).collect()
}

/// The measurements of a recording.
pub fn decode(bytes: &[u8]) -> Result<Vec<Measurement>> {
    if !bytes.len().is_multiple_of(8 * FIELDS) {
        bail!("{} bytes is not a whole number of {FIELDS}-f64 measurements", bytes.len());
    }
    Ok(bytes
        .chunks_exact(8 * FIELDS)
        .map(|c| {
            let f = |k: usize| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap());
            Measurement::from_fields(&core::array::from_fn(f))
        })
        .collect())
}

/// One step of the host's replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HostStep {
    pub torque: [f64; 4],
    pub status: u8,
}

/// The recording through a fresh controller A on the host, as the firmware runs it.
pub fn replay(ms: &[Measurement]) -> Vec<HostStep> {
    let mut c = controller_a();
    ms.iter()
        .map(|m| {
            let o = c.step(m);
            HostStep { torque: o.torque_add, status: o.diag.status.code() }
        })
        .collect()
}

/// FNV-1a over the torques' bits, in order: the firmware's `checksum`.
pub fn checksum<'a>(torques: impl IntoIterator<Item = &'a [f64; 4]>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for t in torques {
        for x in t {
            for b in x.to_bits().to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    h
}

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

/// One step of the firmware's first pass (zero clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirmwareStep {
    pub t: f64,
    pub torque: [f64; 4],
    pub status: u8,
    pub ticks: u64,
}

/// One step of the firmware's profiling pass, in timer ticks: by the controller's own clock
/// readings the upper layer (with its set-up: tire slopes, OCP), the lower layer (QPs built and
/// solved, slip loops, fade) and the whole step; by the timed solvers the upper solve and the
/// four QP solves, with their iterations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileStep {
    pub upper: u64,
    pub lower: u64,
    pub total: u64,
    pub upper_solve: u64,
    pub upper_iterations: u64,
    pub qp_solve: u64,
    pub qp_iterations: u64,
}

/// What the firmware printed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FirmwareRun {
    pub steps: Vec<FirmwareStep>,
    pub profile: Vec<ProfileStep>,
    /// Timer ticks of [`CALIBRATION_ITERATIONS`] iterations of a two-instruction loop.
    pub calibration_ticks: u64,
    pub fallbacks: u64,
    /// `size_of::<Nmpc<NewtonSolver, DenseIpm>>()` on the target [bytes].
    pub nmpc_size: u64,
    pub recording_len: u64,
    pub checksum: u64,
    /// The profiling pass gave the same torques.
    pub profile_equal: bool,
    /// Stack high-water mark from reset to the end of the first pass (start-up, building
    /// controller A, its steps) [bytes].
    pub stack_high_water: u64,
    /// Stack high-water mark from reset until controller A is built [bytes].
    pub stack_high_water_build: u64,
    /// Stack high-water mark of the first pass's steps alone [bytes].
    pub stack_high_water_steps: u64,
    pub stack_size: u64,
    /// After the profiling pass too.
    pub stack_high_water_all: u64,
    /// QP solves that returned an error in the profiling pass (printed by the comparison builds'
    /// harness only, see [`precision`]).
    pub qp_failures: Option<u64>,
    /// QEMU's wall-clock time [s].
    pub wall_time: f64,
}

fn hex_f64(s: &str) -> Result<f64> {
    Ok(f64::from_bits(u64::from_str_radix(s, 16).with_context(|| format!("bad hex `{s}`"))?))
}

/// Reads the firmware's output (see `firmware/src/main.rs`).
pub fn parse_output(text: &str) -> Result<FirmwareRun> {
    let mut r = FirmwareRun::default();
    let mut done = false;
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| -> Result<u64> {
            w.get(i)
                .ok_or_else(|| anyhow!("short line `{line}`"))?
                .parse()
                .with_context(|| format!("in `{line}`"))
        };
        match w.first().copied() {
            Some("step") if w.len() == 9 => {
                if num(1)? as usize != r.steps.len() {
                    bail!("step lines out of order at `{line}`");
                }
                r.steps.push(FirmwareStep {
                    t: hex_f64(w[2])?,
                    torque: [hex_f64(w[3])?, hex_f64(w[4])?, hex_f64(w[5])?, hex_f64(w[6])?],
                    status: num(7)? as u8,
                    ticks: num(8)?,
                });
            }
            Some("prof") if w.len() == 9 => {
                r.profile.push(ProfileStep {
                    upper: num(2)?,
                    lower: num(3)?,
                    total: num(4)?,
                    upper_solve: num(5)?,
                    upper_iterations: num(6)?,
                    qp_solve: num(7)?,
                    qp_iterations: num(8)?,
                });
            }
            Some("calib") => r.calibration_ticks = num(2)?,
            Some("fallbacks") => r.fallbacks = num(1)?,
            Some("nmpc_size") => r.nmpc_size = num(1)?,
            Some("recording_len") => r.recording_len = num(1)?,
            Some("checksum") => {
                r.checksum = u64::from_str_radix(w.get(1).copied().unwrap_or(""), 16).context("checksum")?
            }
            Some("prof_equal") => r.profile_equal = num(1)? == 1,
            Some("stack_high_water") => r.stack_high_water = num(1)?,
            Some("stack_size") => r.stack_size = num(1)?,
            Some("stack_high_water_build") => r.stack_high_water_build = num(1)?,
            Some("stack_high_water_steps") => r.stack_high_water_steps = num(1)?,
            Some("stack_high_water_all") => r.stack_high_water_all = num(1)?,
            Some("qp_failures") => r.qp_failures = Some(num(1)?),
            Some("done") => done = true,
            Some("evsc-firmware") => {}
            _ => bail!("unexpected line from the firmware: `{line}`"),
        }
    }
    if !done {
        bail!("the firmware did not finish (no `done`); its output:\n{text}");
    }
    Ok(r)
}

/// Runs the firmware under QEMU (see [`QEMU_ARGS`]), killed after `timeout`.
pub fn run_qemu(elf: &Path, timeout: Duration) -> Result<FirmwareRun> {
    let start = Instant::now();
    let mut child = Command::new(QEMU)
        .args(QEMU_ARGS)
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {QEMU}"))?;
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            bail!("{QEMU} did not finish within {} s", timeout.as_secs());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let wall_time = start.elapsed().as_secs_f64();
    let stdout = out_reader.join().unwrap_or_default();
    let stderr = err_reader.join().unwrap_or_default();
    if !status.success() {
        bail!("{QEMU} exited with {status} (a panic or fault in the firmware?):\n{stdout}\n{stderr}");
    }
    let mut r = parse_output(&stdout)?;
    r.wall_time = wall_time;
    Ok(r)
}

/// Sizes of the firmware's ELF [bytes].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ElfSizes {
    pub vector_table: u64,
    pub text: u64,
    pub rodata: u64,
    pub data: u64,
    pub bss: u64,
    pub uninit: u64,
    /// The embedded recording (part of `.rodata`).
    pub recording: u64,
    /// f64 soft-float helpers found among the symbols (must be none).
    pub soft_float: Vec<String>,
    /// Code and read-only data by where it comes from: (what, bytes), largest first.
    pub by_origin: Vec<(&'static str, u64)>,
}

impl ElfSizes {
    /// Flash: everything the image stores (vector table, code, read-only data, `.data`'s initial
    /// values).
    pub fn flash(&self) -> u64 {
        self.vector_table + self.text + self.rodata + self.data
    }
    /// Flash without the embedded recording: the controller with the firmware's harness.
    pub fn flash_controller(&self) -> u64 {
        self.flash() - self.recording
    }
    /// Statically allocated RAM.
    pub fn static_ram(&self) -> u64 {
        self.data + self.bss + self.uninit
    }
}

/// Where a symbol's code comes from, by the crate named first in its (mangled) name.
fn origin(name: &str) -> &'static str {
    const CRATES: [(&str, &str); 10] = [
        ("evsc_core", "evsc-core (with the nalgebra and libm code inlined into it)"),
        ("nalgebra", "nalgebra"),
        ("libm", "libm"),
        ("evsc_firmware", "the firmware's main and set-up (with what LTO inlined into them)"),
        ("cortex_m_semihosting", "semihosting, panic handler, start-up"),
        ("panic_semihosting", "semihosting, panic handler, start-up"),
        ("cortex_m_rt", "semihosting, panic handler, start-up"),
        ("cortex_m", "semihosting, panic handler, start-up"),
        ("compiler_builtins", "compiler-builtins (memcpy, integer and f64→int conversions)"),
        ("core", "core (formatting, panics)"),
    ];
    let b = name.as_bytes();
    let mut best: Option<(usize, &'static str)> = None;
    for (krate, what) in CRATES {
        let mut from = 0;
        while let Some(i) = name[from..].find(krate).map(|i| i + from) {
            let before_ok = i == 0 || !(b[i - 1].is_ascii_alphabetic() || b[i - 1] == b'_');
            let after = i + krate.len();
            let after_ok = after >= b.len() || !(b[after].is_ascii_alphabetic() || b[after] == b'_');
            if before_ok && after_ok {
                if best.is_none_or(|(j, _)| i < j) {
                    best = Some((i, what));
                }
                break;
            }
            from = i + 1;
        }
    }
    match best {
        Some((_, w)) => w,
        None if name.starts_with("__aeabi") || name.starts_with("__") => {
            "compiler-builtins (memcpy, integer and f64→int conversions)"
        }
        None => "semihosting, panic handler, start-up",
    }
}

/// Reads the firmware's section sizes, the recording's size and the soft-float helpers.
pub fn elf_sizes(elf: &Path) -> Result<ElfSizes> {
    use object::{Object, ObjectSection, ObjectSymbol, SectionKind};
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware's ELF")?;
    let mut s = ElfSizes::default();
    for sec in file.sections() {
        let size = sec.size();
        match sec.name().unwrap_or("") {
            ".vector_table" => s.vector_table = size,
            ".text" => s.text = size,
            ".rodata" => s.rodata = size,
            ".data" => s.data = size,
            ".bss" => s.bss = size,
            ".uninit" => s.uninit = size,
            _ => {}
        }
    }
    let mut by: std::collections::BTreeMap<&'static str, u64> = Default::default();
    for sym in file.symbols() {
        let name = sym.name().unwrap_or("");
        if name == RECORDING_SYMBOL {
            s.recording = sym.size();
        }
        if SOFT_FLOAT_HELPERS.contains(&name) {
            s.soft_float.push(name.to_string());
        }
        let Some(idx) = sym.section_index() else { continue };
        let Ok(sec) = file.section_by_index(idx) else { continue };
        let flash =
            matches!(sec.kind(), SectionKind::Text | SectionKind::ReadOnlyData | SectionKind::ReadOnlyString);
        if flash && sym.size() > 0 && name != RECORDING_SYMBOL {
            *by.entry(origin(name)).or_default() += sym.size();
        }
    }
    if s.recording == 0 {
        bail!("the firmware has no symbol {RECORDING_SYMBOL}");
    }
    s.soft_float.sort();
    s.soft_float.dedup();
    let mut by: Vec<(&'static str, u64)> = by.into_iter().collect();
    by.sort_by_key(|&(_, b)| std::cmp::Reverse(b));
    s.by_origin = by;
    Ok(s)
}

/// Host against firmware, step by step.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub steps: usize,
    /// Steps whose four torques and status are the same bits.
    pub equal: usize,
    /// Largest |host − firmware| over all torques [N·m].
    pub max_abs_diff: f64,
    /// The first step that differs: index, host, firmware.
    pub first_difference: Option<(usize, HostStep, FirmwareStep)>,
    /// The firmware read the same times as the host sent (the recording arrived intact).
    pub times_equal: bool,
    pub checksum_equal: bool,
}

impl Comparison {
    pub fn bit_for_bit(&self) -> bool {
        self.steps > 0 && self.equal == self.steps && self.times_equal && self.checksum_equal
    }
}

pub fn compare(ms: &[Measurement], host: &[HostStep], fw: &FirmwareRun) -> Comparison {
    let steps = host.len().max(fw.steps.len());
    let mut equal = 0;
    let mut max_abs_diff: f64 = if host.len() == fw.steps.len() { 0.0 } else { f64::INFINITY };
    let mut first_difference = None;
    for (i, (h, f)) in host.iter().zip(&fw.steps).enumerate() {
        let same =
            h.status == f.status && h.torque.iter().zip(&f.torque).all(|(a, b)| a.to_bits() == b.to_bits());
        if same {
            equal += 1;
        } else if first_difference.is_none() {
            first_difference = Some((i, *h, *f));
        }
        for (a, b) in h.torque.iter().zip(&f.torque) {
            let d = (a - b).abs();
            max_abs_diff = if d.is_nan() { f64::INFINITY } else { max_abs_diff.max(d) };
        }
    }
    let times_equal =
        ms.len() == fw.steps.len() && ms.iter().zip(&fw.steps).all(|(m, f)| m.t.to_bits() == f.t.to_bits());
    let checksum_equal = checksum(host.iter().map(|h| &h.torque)) == fw.checksum;
    Comparison { steps, equal, max_abs_diff, first_difference, times_equal, checksum_equal }
}

/// Median, maximum (with its step) and mean of `xs`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub median: f64,
    pub max: f64,
    pub argmax: usize,
    pub mean: f64,
    pub p95: f64,
}

pub fn stats(xs: &[f64]) -> Stats {
    if xs.is_empty() {
        return Stats::default();
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    let argmax = xs.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(i, _)| i);
    let p95 = v[((0.95 * (n - 1) as f64).round() as usize).min(n - 1)];
    Stats { median, max: v[n - 1], argmax, mean: v.iter().sum::<f64>() / n as f64, p95 }
}

/// One firmware build, run and compared.
#[derive(Clone, Debug)]
pub struct Build {
    pub capacity: Capacity,
    pub firmware: FirmwareRun,
    pub sizes: ElfSizes,
    pub comparison: Comparison,
    /// Instructions per step (first pass).
    pub instructions: Stats,
    /// Instructions per step by part, from the profiling pass: (what, stats).
    pub breakdown: Vec<(&'static str, Stats)>,
    /// Iterations per step of the upper solve and of the four QPs together.
    pub upper_iterations: Stats,
    pub qp_iterations: Stats,
    /// Instructions per QP iteration over the run.
    pub instructions_per_qp_iteration: f64,
    /// Instructions per tick found by the calibration loop.
    pub instructions_per_tick: f64,
    /// Wall-clock time of the firmware's build [s].
    pub build_time: f64,
}

impl Build {
    /// RAM: statics and the stack's high-water mark (from reset: building the controller too).
    pub fn ram(&self) -> u64 {
        self.sizes.static_ram() + self.firmware.stack_high_water
    }
    /// RAM the control steps need once the controller is built: statics and the steps' stack.
    pub fn ram_steps(&self) -> u64 {
        self.sizes.static_ram() + self.firmware.stack_high_water_steps
    }
    /// The step time of `instructions` at [`CLOCK_HZ`] and `cpi` [s].
    pub fn time(instructions: f64, cpi: f64) -> f64 {
        instructions * cpi / CLOCK_HZ
    }
}

/// Everything [`measure`] found.
#[derive(Clone, Debug)]
pub struct Measured {
    pub tools: Tools,
    pub measurements: Vec<Measurement>,
    pub host: Vec<HostStep>,
    /// One per capacity measured, in the order asked for.
    pub builds: Vec<Build>,
    /// Host size of the controller [bytes].
    pub host_nmpc_size: u64,
    /// Wall-clock time of recording and host replay [s].
    pub record_time: f64,
    /// The comparison builds (f32, other IPM tolerances), in the order asked for.
    pub comparisons: Vec<precision::VariantRun>,
}

/// A folder under the system's temporary directory, removed when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(stem: &str) -> Result<TempDir> {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let p = std::env::temp_dir().join(format!("{stem}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(TempDir(p))
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Records, replays on the host, builds and runs the firmware with each of `capacities`,
/// compares and measures.
pub fn measure(capacities: &[Capacity]) -> Result<Measured> {
    measure_with(capacities, &[])
}

/// [`measure`], then the comparison builds `variants` (see [`precision`]) on the same recording.
pub fn measure_with(capacities: &[Capacity], variants: &[precision::Variant]) -> Result<Measured> {
    let tools = check_tools()?;
    let t0 = Instant::now();
    let measurements = record()?;
    let host = replay(&measurements);
    let record_time = t0.elapsed().as_secs_f64();
    let tmp = TempDir::new("evsc-embedded")?;
    let rec = tmp.path().join("dlc-decel.bin");
    let bytes = encode(&measurements);
    std::fs::write(&rec, &bytes).with_context(|| format!("writing {}", rec.display()))?;
    let mut builds = Vec::new();
    for &capacity in capacities {
        let t1 = Instant::now();
        let elf = build_firmware(&tools, &rec, capacity)?;
        let build_time = t1.elapsed().as_secs_f64();
        let sizes = elf_sizes(&elf)?;
        let firmware =
            run_qemu(&elf, QEMU_TIMEOUT).with_context(|| format!("the firmware with {}", capacity.name()))?;
        if firmware.recording_len != bytes.len() as u64 {
            bail!("the firmware embeds {} bytes, the recording has {}", firmware.recording_len, bytes.len());
        }
        builds.push(analyse(capacity, &measurements, &host, firmware, sizes, build_time));
    }
    let mut comparisons = Vec::new();
    for &v in variants {
        comparisons.push(precision::measure_variant(&tools, tmp.path(), &rec, &measurements, &host, v)?);
    }
    drop(tmp);
    Ok(Measured {
        tools,
        measurements,
        host,
        builds,
        host_nmpc_size: core::mem::size_of::<ControllerA>() as u64,
        record_time,
        comparisons,
    })
}

/// The comparison and the statistics of one run.
fn analyse(
    capacity: Capacity,
    ms: &[Measurement],
    host: &[HostStep],
    firmware: FirmwareRun,
    sizes: ElfSizes,
    build_time: f64,
) -> Build {
    let comparison = compare(ms, host, &firmware);
    let tick = NS_PER_TICK as f64;
    let instr: Vec<f64> = firmware.steps.iter().map(|s| s.ticks as f64 * tick).collect();
    let part = |f: &dyn Fn(&ProfileStep) -> u64| -> Stats {
        stats(&firmware.profile.iter().map(|p| f(p) as f64 * tick).collect::<Vec<_>>())
    };
    let breakdown = vec![
        ("upper layer: the Newton–Riccati solve", part(&|p| p.upper_solve)),
        (
            "upper layer: set-up (tire slopes, driver slips, OCP)",
            part(&|p| p.upper.saturating_sub(p.upper_solve)),
        ),
        ("lower layer: the four QP solves (DenseIpm)", part(&|p| p.qp_solve)),
        ("lower layer: QPs built, slip loops, fade", part(&|p| p.lower.saturating_sub(p.qp_solve))),
        (
            "the rest: yaw reference, stability index ξ, requirements, wheel slips",
            part(&|p| p.total.saturating_sub(p.upper + p.lower)),
        ),
        ("whole step (profiling pass)", part(&|p| p.total)),
    ];
    let iters = |f: &dyn Fn(&ProfileStep) -> u64| -> Stats {
        stats(&firmware.profile.iter().map(|p| f(p) as f64).collect::<Vec<_>>())
    };
    let qp_total: u64 = firmware.profile.iter().map(|p| p.qp_solve).sum();
    let qp_its: u64 = firmware.profile.iter().map(|p| p.qp_iterations).sum();
    let instructions_per_tick =
        2.0 * CALIBRATION_ITERATIONS as f64 / firmware.calibration_ticks.max(1) as f64;
    Build {
        capacity,
        sizes,
        comparison,
        instructions: stats(&instr),
        breakdown,
        upper_iterations: iters(&|p| p.upper_iterations),
        qp_iterations: iters(&|p| p.qp_iterations),
        instructions_per_qp_iteration: qp_total as f64 * tick / qp_its.max(1) as f64,
        instructions_per_tick,
        firmware,
        build_time,
    }
}

fn kib(b: u64) -> String {
    format!("{:.1} KiB", b as f64 / 1024.0)
}

pub(crate) fn mark(ok: bool) -> &'static str {
    if ok {
        "**met**"
    } else {
        "**missed**"
    }
}

fn ms(s: f64) -> String {
    format!("{:.2} ms", s * 1e3)
}

fn minstr(x: f64) -> String {
    format!("{:.3} M", x / 1e6)
}

/// The command that writes `docs/embedded.md`.
pub const COMMAND: &str = "cargo run --release -p evsc-embedded -- --write docs/embedded.md";

/// The figures as `docs/embedded.md`.
pub fn report(m: &Measured) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let w = &mut o;
    let n = m.measurements.len();
    let (t_first, t_last) = (m.measurements[0].t, m.measurements[n - 1].t);
    let b0 = &m.builds[0];
    let fw0 = &b0.firmware;
    // Cells of one row across the builds.
    let row = |w: &mut String, what: &str, target: &str, cell: &dyn Fn(&Build) -> String| {
        let cells: Vec<String> = m.builds.iter().map(cell).collect();
        let _ = writeln!(w, "| {what} | {target} | {} |", cells.join(" | "));
    };
    let header = |w: &mut String, first: &str, second: &str| {
        let names: Vec<&str> = m.builds.iter().map(|b| b.capacity.name()).collect();
        let _ = writeln!(w, "| {first} | {second} | {} |", names.join(" | "));
        let _ = writeln!(w, "|---|---:|{}", "---:|".repeat(m.builds.len()));
    };

    let _ = writeln!(w, "# The controller on a microcontroller\n");
    let _ = writeln!(
        w,
        "Controller A (`Nmpc` in `Mode::Adaptive`, Newton–Riccati upper layer, dense interior-point \
         lower layer, `Params::default()`) built for a Cortex-M7 with its double-precision FPU \
         (`{TARGET}`, `-C target-cpu=cortex-m7`), run under QEMU on a recorded lane change, compared \
         with the host bit for bit, and measured. Every figure below was written by\n\n```sh\n{COMMAND}\n```\n\n\
         ({}, {}). The test `crates/evsc-embedded/tests/firmware.rs` does the same builds, runs and \
         comparisons inside `cargo test --workspace --all-features`; it needs `qemu-system-arm` and \
         the Rust target `{TARGET}` and fails, saying so, without them.\n",
        m.tools.rustc_version, m.tools.qemu_version
    );
    let _ = writeln!(
        w,
        "Two builds: with evsc-core's **default capacities** (the host's, upper horizons up to {}, \
         lower up to {}), and with **`--cfg evsc_small_capacity`**, a build option of evsc-core for the \
         firmware that sizes its fixed workspaces for the default horizons only (upper {}, lower {}; \
         a longer horizon in the parameters is cut to these). The host never sets it.\n",
        Capacity::Default.horizons().0,
        Capacity::Default.horizons().1,
        Capacity::Small.horizons().0,
        Capacity::Small.horizons().1
    );

    let _ = writeln!(w, "## Summary\n");
    header(w, "quantity", "target");
    row(
        w,
        "RAM: `.data` + `.bss` + stack high-water from reset",
        &format!("≤ {}", kib(RAM_TARGET)),
        &|b| format!("{} {}", kib(b.ram()), mark(b.ram() <= RAM_TARGET)),
    );
    row(
        w,
        "RAM once the controller is built (the steps' stack)",
        &format!("≤ {}", kib(RAM_TARGET)),
        &|b| format!("{} {}", kib(b.ram_steps()), mark(b.ram_steps() <= RAM_TARGET)),
    );
    row(
        w,
        "flash without the recording (controller and harness)",
        &format!("≤ {}", kib(FLASH_TARGET)),
        &|b| {
            let f = b.sizes.flash_controller();
            format!("{} {}", kib(f), mark(f <= FLASH_TARGET))
        },
    );
    row(w, "controller state `size_of::<Nmpc<…>>()`", "", &|b| kib(b.firmware.nmpc_size));
    row(w, "instructions per step, median", "", &|b| minstr(b.instructions.median));
    row(w, "instructions per step, max", "", &|b| minstr(b.instructions.max));
    for cpi in CPIS {
        row(
            w,
            &format!("step time at 480 MHz, CPI {cpi}, median"),
            &format!("≤ {}", ms(MEDIAN_TARGET)),
            &|b| {
                let t = Build::time(b.instructions.median, cpi);
                format!("{} {}", ms(t), mark(t <= MEDIAN_TARGET))
            },
        );
        row(
            w,
            &format!("step time at 480 MHz, CPI {cpi}, worst"),
            &format!("≤ {}", ms(WORST_TARGET)),
            &|b| {
                let t = Build::time(b.instructions.max, cpi);
                format!("{} {}", ms(t), mark(t <= WORST_TARGET))
            },
        );
    }
    row(w, "torques equal to the host's", "all steps", &|b| {
        let c = &b.comparison;
        format!("{} of {} bit for bit {}", c.equal, c.steps, mark(c.bit_for_bit()))
    });
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "CPI is cycles per instruction, an assumption (see below): QEMU counts instructions, not \
         cycles. The step-time targets are met only if the real CPI is below {:.2} (median) and {:.2} \
         (worst) with the default capacities.\n",
        MEDIAN_TARGET * CLOCK_HZ / b0.instructions.median,
        WORST_TARGET * CLOCK_HZ / b0.instructions.max
    );

    let _ = writeln!(w, "## What runs\n");
    let _ = writeln!(
        w,
        "* **Recording.** `evsc_sim::runner::run` on `Scenario::builtin(\"{SCENARIO}\")` with \
         `SimParams::default()` (whose controller part is `Params::default()`) and controller A with \
         a clock that always reads 0 s, wrapped in a recorder; the {n} measurements from {t_first:.2} \
         to {t_last:.2} s (the braking lane change) are written as {FIELDS} little-endian f64 each \
         ({} bytes) to a temporary file, which the firmware's build script embeds \
         (`{RECORDING_ENV}`, `include_bytes!` from `OUT_DIR`) and which is removed afterwards: \
         nothing recorded is committed.",
        fw0.recording_len
    );
    let _ = writeln!(
        w,
        "* **Host replay.** A fresh controller A, zero clock, on the same measurements: the expected \
         torques. (The upper layer's budget is its iterations, `upper.max_iter` = {}: no wall-clock \
         cap cuts a solve short, on the host or on the target.)",
        Params::default().upper.max_iter
    );
    let _ = writeln!(
        w,
        "* **Firmware** (`firmware/`, its own cargo workspace: cortex-m-rt, cortex-m-semihosting, \
         panic-semihosting). A fresh controller A in `.bss`, zero clock, steps the recording and \
         prints each step's four torques as f64 bit patterns, its status and its timer ticks. Then a \
         second pass splits the steps into their parts: a clock that counts timer ticks (scaled to \
         10⁻¹⁵ s a tick, far below the time cap, so the solves are the same: the torques' checksum \
         equals the first pass's) and both solvers wrapped in timers. Release profile: \
         `opt-level = 3`, `lto = \"fat\"`, `codegen-units = 1`."
    );
    let _ = writeln!(
        w,
        "* **QEMU**: `{QEMU} {} <elf>` ({:.1} s of wall-clock time for both passes of the first \
         build).\n",
        QEMU_ARGS.join(" "),
        fw0.wall_time
    );

    let _ = writeln!(w, "## Equality with the host\n");
    for b in &m.builds {
        let c = &b.comparison;
        if c.bit_for_bit() {
            let _ = writeln!(
                w,
                "* {}: all {n} steps' four torques and status are the same bits on the Cortex-M7 as \
                 on the host (x86-64); checksum `{:016x}` on both; upper-layer fallbacks: {}.",
                b.capacity.name(),
                b.firmware.checksum,
                b.firmware.fallbacks
            );
        } else {
            let _ = writeln!(
                w,
                "* {}: **not equal**: {} of {} steps equal, largest difference {:e} N·m, first \
                 difference {:?}.",
                b.capacity.name(),
                c.equal,
                c.steps,
                c.max_abs_diff,
                c.first_difference
            );
        }
    }
    let _ = writeln!(
        w,
        "\nWhy the bits can agree: both do IEEE 754 binary64 arithmetic with round-to-nearest; Rust \
         contracts no `a * b + c` into a fused multiply-add on its own; the maths functions are the \
         `libm` crate's on both sides (the same Rust code, not the platforms' C libraries; the two \
         lock files hold the same libm, nalgebra and simba); the Cortex-M7's FPU runs with \
         flush-to-zero and default-NaN off (their reset state), as x86-64's SSE does. The smaller \
         capacities change only the size of arrays whose unused tails the computation at the default \
         horizons never reads, and the run shows it: the same bits.\n"
    );

    let _ = writeln!(w, "## Flash and RAM\n");
    header(w, "section", "holds");
    let sec = |w: &mut String, name: &str, holds: &str, f: &dyn Fn(&Build) -> u64| {
        row(w, name, holds, &|b| f(b).to_string());
    };
    sec(w, "`.vector_table`", "flash", &|b| b.sizes.vector_table);
    sec(w, "`.text`", "flash", &|b| b.sizes.text);
    sec(w, "`.rodata`", "flash", &|b| b.sizes.rodata);
    sec(w, "… of it the recording", "flash", &|b| b.sizes.recording);
    sec(w, "`.data`", "RAM (initial values in flash)", &|b| b.sizes.data);
    sec(w, "`.bss`", "RAM", &|b| b.sizes.bss);
    sec(w, "… of it the controller", "RAM", &|b| b.firmware.nmpc_size);
    sec(w, "`.uninit`", "RAM", &|b| b.sizes.uninit);
    sec(w, "stack high-water from reset", "RAM", &|b| b.firmware.stack_high_water);
    sec(w, "… while building the controller", "RAM", &|b| b.firmware.stack_high_water_build);
    sec(w, "… in the steps", "RAM", &|b| b.firmware.stack_high_water_steps);
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "* **Flash** without the recording is the controller *with* the firmware around it \
         (start-up, semihosting, formatting of the output, panic messages, and the profiling pass's \
         second instance of the controller's generic code), so the controller alone is less. By \
         symbol, with the default capacities (LTO inlines across crates, so code counts where it \
         ended up):\n"
    );
    let _ = writeln!(w, "  | from | bytes |\n  |---|---:|");
    for (what, b) in &b0.sizes.by_origin {
        let _ = writeln!(w, "  | {what} | {b} |");
    }
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "* **RAM** is `.data` + `.bss` + the stack's high-water mark. The stack is painted with \
         0xCCCCCCCC at reset (cortex-m-rt's `paint-stack`) and scanned for the lowest overwritten \
         word once the controller is built; then painted again below the stack pointer and scanned \
         after the first pass. The marks include the firmware's own frames (output formatting, \
         semihosting). With the default capacities, building the controller takes the most stack: \
         `NewtonSolver::from_params` and `Nmpc::new` return the upper solver's fixed-capacity \
         workspace by value, so it passes through the stack (twice, in two frames) before it lands \
         in `.bss`; evsc-core's API has no way to build it in place. The steps' mark is set by the \
         upper solve's and the QP build's working copies of fixed-capacity arrays, which shrink \
         with the capacities too."
    );
    let _ = writeln!(
        w,
        "* **Controller state**: `size_of::<Nmpc<NewtonSolver, DenseIpm>>()` = {} bytes on the \
         Cortex-M7 with the default capacities ({} on the host). It is sized by evsc-core's fixed \
         capacities, not by the horizons in use: the upper solver's workspace holds `MAX_HORIZON` \
         stages and each of the four wheels' `DenseQp` holds `MAX_VARS` × `MAX_CONS` = \
         2·`MAX_LOWER_HORIZON` × 6·`MAX_LOWER_HORIZON`.\n",
        fw0.nmpc_size, m.host_nmpc_size
    );

    let _ = writeln!(w, "## Instructions and time per step\n");
    let _ = writeln!(
        w,
        "QEMU counts instructions exactly with `-icount shift=0`: each guest instruction advances the \
         virtual clock by 2⁰ = 1 ns, and a device register read inside a translation block is done \
         with the count up to that instruction. The board's CMSDK timer 0 counts that virtual time \
         at 25 MHz, so one tick is {NS_PER_TICK} instructions; the firmware reads it before and after \
         each `step` (a resolution of {NS_PER_TICK} instructions, against steps of about a million). \
         A calibration loop of {CALIBRATION_ITERATIONS} two-instruction iterations read {} ticks: \
         {:.4} instructions a tick. Neither SysTick nor the DWT cycle counter gives cycles under \
         QEMU: QEMU models no pipeline and no caches, its DWT has no cycle counter, and without \
         `-icount` every timer follows the host's clock. Debian's QEMU ships no TCG plugins \
         (`libinsn.so`), so the board's timer under icount is the way to count.\n",
        fw0.calibration_ticks, b0.instructions_per_tick
    );
    for b in &m.builds {
        let i = &b.instructions;
        let _ = writeln!(w, "### {}\n", b.capacity.name());
        let _ =
            writeln!(w, "| instructions per step | median | 95 % | max | mean |\n|---|---:|---:|---:|---:|");
        let rows =
            std::iter::once(("**whole step**", i)).chain(b.breakdown.iter().map(|(what, st)| (*what, st)));
        for (what, st) in rows {
            let _ = writeln!(
                w,
                "| {what} | {} | {} | {} | {} |",
                minstr(st.median),
                minstr(st.p95),
                minstr(st.max),
                minstr(st.mean)
            );
        }
        let _ = writeln!(w);
        let _ = writeln!(
            w,
            "Iterations per step: upper solve median {:.0}, max {:.0}; the four QPs together median \
             {:.0}, max {:.0}, at {:.0} instructions per QP iteration. The worst step is step {} \
             (t = {:.2} s).\n",
            b.upper_iterations.median,
            b.upper_iterations.max,
            b.qp_iterations.median,
            b.qp_iterations.max,
            b.instructions_per_qp_iteration,
            i.argmax,
            m.measurements[i.argmax.min(n - 1)].t
        );
        let _ = writeln!(
            w,
            "| CPI | median at 480 MHz | worst at 480 MHz | worst share of the {} ms period |",
            PERIOD * 1e3
        );
        let _ = writeln!(w, "|---:|---:|---:|---:|");
        for cpi in CPIS {
            let _ = writeln!(
                w,
                "| {cpi} | {} | {} | {:.0} % |",
                ms(Build::time(i.median, cpi)),
                ms(Build::time(i.max, cpi)),
                100.0 * Build::time(i.max, cpi) / PERIOD
            );
        }
        let _ = writeln!(w);
    }
    let _ = writeln!(
        w,
        "The parts come from the second pass (the controller's own clock readings, and the solvers \
         wrapped in timers); they add up to its whole step, which costs a little more than the first \
         pass's (the clock and timer reads). The four QP solves of the lower layer take the largest \
         share, then the upper layer's Newton–Riccati solve; building the four QPs comes third.\n"
    );
    let _ = writeln!(
        w,
        "The CPI is an assumption, not a measurement: the Cortex-M7 issues up to two instructions a \
         cycle, but f64 divisions and square roots take many cycles, and code or data outside the \
         tightly coupled memories waits on the caches and flash. CPI 1 is the optimistic end, 2 a \
         cautious one for FPU-heavy code running from TCM or cache. Only a run on the hardware \
         (DWT cycle counter) gives the real figure.\n"
    );

    let _ = writeln!(w, "## f64 in hardware\n");
    let found: Vec<String> = m
        .builds
        .iter()
        .filter(|b| !b.sizes.soft_float.is_empty())
        .map(|b| format!("{}: **{:?}**", b.capacity.name(), b.sizes.soft_float))
        .collect();
    let _ = writeln!(
        w,
        "`.cargo/config.toml` builds `{TARGET}` with `-C target-cpu=cortex-m7`, which enables the \
         Cortex-M7's FPv5 double-precision unit; the target's own baseline is the Cortex-M4F's \
         single-precision FPU, on which every f64 operation would be a call into the soft-float \
         library. The ELFs hold none of the f64 arithmetic helpers ({}): {}. What remains of the \
         soft-float library comes with the precompiled `core` (built for the baseline): f64 \
         comparisons in `core::fmt`'s float formatting, and the f64→u64 conversion (no ARMv7-M \
         instruction does it), which the firmware's own tick arithmetic uses.\n",
        SOFT_FLOAT_HELPERS.join(", "),
        if found.is_empty() { "none found".to_string() } else { found.join("; ") }
    );
    if !m.comparisons.is_empty() {
        precision::report(w, m);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recording_round_trips_bit_for_bit() {
        let m = Measurement {
            t: 4.01,
            vx: 22.9,
            vy: -0.3,
            yaw_rate: 0.2,
            ax: -1.5,
            ay: 3.0,
            delta_f: -0.0,
            omega: [70.1, 70.2, 69.9, f64::MIN_POSITIVE / 4.0],
            torque_driver: -120.0,
            mu: 0.6,
        };
        let bytes = encode(&[m, m]);
        assert_eq!(bytes.len(), 2 * 8 * FIELDS);
        let back = decode(&bytes).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].to_fields().map(f64::to_bits), m.to_fields().map(f64::to_bits));
        assert!(decode(&bytes[1..]).is_err());
    }

    #[test]
    fn the_firmwares_output_is_read_and_a_cut_run_is_an_error() {
        let t = [1.5f64, -2.0, 0.0, 7.25];
        let text = format!(
            "evsc-firmware steps 1 fields 13\ncalib 1000000 50000\n\
             step 0 {:016x} {:016x} {:016x} {:016x} {:016x} 0 25000\n\
             prof 0 10 20 30 5 2 15 6\nfallbacks 0\nnmpc_size 89544\nrecording_len 104\n\
             checksum {:016x}\nprof_equal 1\nstack_high_water 900\nstack_high_water_build 900\n\
             stack_high_water_steps 800\nstack_size 4096\nstack_high_water_all 950\n",
            4.0f64.to_bits(),
            t[0].to_bits(),
            t[1].to_bits(),
            t[2].to_bits(),
            t[3].to_bits(),
            checksum([&t])
        );
        assert!(parse_output(&text).is_err(), "no `done`");
        let r = parse_output(&format!("{text}done\n")).unwrap();
        assert_eq!(r.steps.len(), 1);
        assert_eq!(r.steps[0].torque, t);
        assert_eq!(r.steps[0].ticks, 25000);
        assert_eq!(
            r.profile[0],
            ProfileStep {
                upper: 10,
                lower: 20,
                total: 30,
                upper_solve: 5,
                upper_iterations: 2,
                qp_solve: 15,
                qp_iterations: 6
            }
        );
        assert_eq!((r.stack_high_water_steps, r.stack_size, r.calibration_ticks), (800, 4096, 50000));
        let host = [HostStep { torque: t, status: 0 }];
        let ms = [Measurement { t: 4.0, ..Measurement::default() }];
        assert!(compare(&ms, &host, &r).bit_for_bit());
        let other = [HostStep { torque: [1.5, -2.0, 0.0, 7.25 + 1e-12], status: 0 }];
        let c = compare(&ms, &other, &r);
        assert!(!c.bit_for_bit() && c.max_abs_diff > 0.0 && c.first_difference.is_some());
    }

    #[test]
    fn symbols_are_told_apart_by_crate() {
        assert_eq!(
            origin("_ZN9evsc_core5lower8build_qp17ha522230b45ded6b2E"),
            origin("_ZN9evsc_core3nmpc4stepE")
        );
        assert!(origin("_ZN9evsc_core5lower8build_qp17ha522230b45ded6b2E").starts_with("evsc-core"));
        assert!(origin("_RNvNtNtNtNtCs7ldSeZOOJos_4core3num7flt2dec8strategy5grisu19format_shortest_opt")
            .starts_with("core"));
        assert!(origin("_ZN4libm4math8rem_pio28rem_pio217h7a133b2416da2064E").starts_with("libm"));
        assert!(origin("__aeabi_memcpy4").starts_with("compiler-builtins"));
        assert!(origin("_ZN13evsc_firmware14new_controller17haa126414ed47c4c3E").starts_with("the firmware"));
    }

    #[test]
    fn stats_take_the_median_and_the_worst() {
        let s = stats(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.median, s.max, s.argmax, s.mean), (2.5, 10.0, 3, 4.0));
    }
}
