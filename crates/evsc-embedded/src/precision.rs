//! The f32 comparison (`docs/embedded.md`, "f32 comparison"): the same code path as the f64
//! firmware, built with `f32` as its scalar, and the dense IPM at other tolerances.
//!
//! evsc-core is not changed: [`prepare`] copies it into a temporary folder and rewrites the copy
//! ([`CORE_REWRITES`]: the libm functions to their f32 versions, then every `f64` to `f32`), and
//! copies `firmware/` beside it with its `src/main.rs` patched ([`harness_patches`]: the
//! recording's f64 read as f32, the torques printed as f64 bit patterns of the f32 values, the
//! IPM's tolerance, a count of failed QP solves). The copy mirrors the repository's layout
//! (`firmware/`, `crates/evsc-core/`, the root `Cargo.toml` for the inherited fields,
//! `.cargo/config.toml` for the CPU), so the firmware's manifest and lock file are used as they
//! are. An f64 variant (another IPM tolerance) builds the patched harness against the real
//! `crates/evsc-core`, unchanged. The temporary folder is removed by its owner ([`TempDir`]); the
//! build output goes to `firmware/target/precision`, beside the f64 builds' (ignored by git).

use crate::build::cargo_build_firmware;
use crate::{
    elf_sizes, firmware_dir, stats, Capacity, ElfSizes, FirmwareRun, HostStep, Stats, Tools, NS_PER_TICK,
    QEMU_TIMEOUT,
};
use anyhow::{bail, Context as _, Result};
use evsc_core::control::Measurement;
use evsc_core::lower::ipm::IpmSettings;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scalar type of a build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scalar {
    F64,
    F32,
}

impl Scalar {
    pub fn name(self) -> &'static str {
        match self {
            Scalar::F64 => "f64",
            Scalar::F32 => "f32",
        }
    }
}

/// The CPU a comparison build is for and runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cpu {
    /// Cortex-M7 with FPv5-D16 (f64 and f32 in hardware) on `mps2-an500`, as the f64 builds.
    M7,
    /// Cortex-M4F with FPv4-SP (f32 only in hardware) on `mps2-an386`.
    M4,
}

impl Cpu {
    pub fn name(self) -> &'static str {
        match self {
            Cpu::M7 => "Cortex-M7",
            Cpu::M4 => "Cortex-M4F",
        }
    }
    /// `-C target-cpu`, QEMU's machine and CPU.
    pub fn target_cpu(self) -> &'static str {
        match self {
            Cpu::M7 => "cortex-m7",
            Cpu::M4 => "cortex-m4",
        }
    }
    pub fn machine(self) -> &'static str {
        match self {
            Cpu::M7 => "mps2-an500",
            Cpu::M4 => "mps2-an386",
        }
    }
}

/// One comparison build: its scalar, the dense IPM's tolerance (`IpmSettings::tol`) and its CPU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variant {
    pub scalar: Scalar,
    pub ipm_tol: f64,
    pub cpu: Cpu,
}

/// The capacities of every comparison build (those that meet the RAM target in f64).
pub const COMPARISON_CAPACITY: Capacity = Capacity::Small;

/// The raised IPM tolerances measured besides the default.
pub const RAISED_TOLERANCES: [f64; 2] = [1e-6, 1e-5];

/// The IPM's default tolerance (`IpmSettings::default().tol`).
pub fn default_tol() -> f64 {
    IpmSettings::default().tol
}

/// The comparison builds: f32 at the default tolerance, then f32 and f64 at each raised one, all
/// for the Cortex-M7; last f32 as the default for the Cortex-M4F.
pub fn variants() -> Vec<Variant> {
    let m7 = |scalar, ipm_tol| Variant { scalar, ipm_tol, cpu: Cpu::M7 };
    let mut v = vec![m7(Scalar::F32, default_tol())];
    for tol in RAISED_TOLERANCES {
        v.push(m7(Scalar::F32, tol));
        v.push(m7(Scalar::F64, tol));
    }
    v.push(Variant { scalar: Scalar::F32, ipm_tol: default_tol(), cpu: Cpu::M4 });
    v
}

// The rewrites of evsc-core's copy (shared with crates/evsc-core-f32's build script, which
// makes the host's f32 copy the same way).
pub use evsc_core_f32::rewrite::{core_source_f32, CoreRewriteCounts, CORE_REWRITES};

/// One patch of the firmware's `src/main.rs` in a comparison build: (from, to, occurrences
/// expected, why).
pub type Patch = (String, String, usize, &'static str);

/// The patches of the firmware's `src/main.rs` for `v`, in the order applied. For f32 the whole
/// file first has every `f64` replaced by `f32` (as evsc-core's copy); the patches then undo it
/// where the recording and the output stay f64.
pub fn harness_patches(v: Variant) -> Vec<Patch> {
    let mut p: Vec<Patch> = Vec::new();
    if v.scalar == Scalar::F32 {
        p.push((
            "f32::from_le_bytes(b)".into(),
            "f64::from_le_bytes(b) as f32".into(),
            1,
            "the recording stays 13 f64 a step; each is rounded to f32",
        ));
        p.push((
            "m.t.to_bits()".into(),
            "(m.t as f64).to_bits()".into(),
            1,
            "printed as f64 bit patterns, as the f64 firmware prints",
        ));
        p.push((
            ".map(f32::to_bits)".into(),
            ".map(|x| (x as f64).to_bits())".into(),
            1,
            "the torques printed (and checksummed) as the f64 bits of the f32 values (exact)",
        ));
        p.push((
            "fnv1a(check, x.to_bits())".into(),
            "fnv1a(check, (x as f64).to_bits())".into(),
            1,
            "the profiling pass's checksum likewise",
        ));
    }
    if v.ipm_tol != default_tol() {
        p.push((
            "use evsc_core::lower::hinge::HingeNewton;".into(),
            "use evsc_core::lower::ipm::{DenseIpm, IpmSettings};".into(),
            1,
            "the dense interior-point alternative of the lower layer",
        ));
        p.push(("type Lower = HingeNewton;".into(), "type Lower = DenseIpm;".into(), 1, ""));
        p.push((
            "HingeNewton::default_in(s)".into(),
            format!(
                "s.write(DenseIpm::new(IpmSettings {{ tol: {:e}, ..IpmSettings::default() }}))",
                v.ipm_tol
            ),
            1,
            "at the IPM's tolerance, in both passes",
        ));
    }
    p.push((
        "static QP_ITERATIONS: AtomicU32 = AtomicU32::new(0);".into(),
        "static QP_ITERATIONS: AtomicU32 = AtomicU32::new(0);\nstatic QP_FAILURES: AtomicU32 = AtomicU32::new(0);"
            .into(),
        1,
        "a count of the QP solves that return an error (profiling pass)",
    ));
    p.push((
        "QP_ITERATIONS.fetch_add(*r.as_ref().unwrap_or(&0), Relaxed);".into(),
        "QP_ITERATIONS.fetch_add(*r.as_ref().unwrap_or(&0), Relaxed);\n        \
         QP_FAILURES.fetch_add(r.is_err() as u32, Relaxed);"
            .into(),
        1,
        "",
    ));
    p.push((
        "say!(host, \"done\");".into(),
        "say!(host, \"qp_failures {}\", QP_FAILURES.load(Relaxed));\n    say!(host, \"done\");".into(),
        1,
        "",
    ));
    p
}

/// The firmware's `src/main.rs` for `v`.
pub fn harness_source(main_rs: &str, v: Variant) -> Result<String> {
    let mut s = match v.scalar {
        Scalar::F64 => main_rs.to_string(),
        Scalar::F32 => main_rs.replace("f64", "f32"),
    };
    for (from, to, n, _) in harness_patches(v) {
        let found = s.matches(from.as_str()).count();
        if found != n {
            bail!("firmware/src/main.rs: `{from}` found {found} times, {n} expected: update the patches");
        }
        s = s.replace(from.as_str(), &to);
    }
    Ok(s)
}

fn copy_tree(from: &Path, to: &Path, edit: &mut dyn FnMut(&Path, Vec<u8>) -> Vec<u8>) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for e in std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))? {
        let e = e?;
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type()?.is_dir() {
            if e.file_name() != "target" {
                copy_tree(&src, &dst, edit)?;
            }
        } else {
            let bytes = std::fs::read(&src).with_context(|| format!("reading {}", src.display()))?;
            std::fs::write(&dst, edit(&src, bytes)).with_context(|| format!("writing {}", dst.display()))?;
        }
    }
    Ok(())
}

/// The repository's root.
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Writes the sources of `v`'s build under `root` (see the module's documentation); returns the
/// firmware's folder and, for f32, what the rewrites of evsc-core changed.
pub fn prepare(root: &Path, v: Variant) -> Result<(PathBuf, Option<CoreRewriteCounts>)> {
    let repo = repo_root().canonicalize().context("the repository's root")?;
    let fw = root.join("firmware");
    let src_fw = firmware_dir().canonicalize().context("firmware/ not found")?;
    std::fs::create_dir_all(fw.join("src"))?;
    for f in ["Cargo.toml", "Cargo.lock", "build.rs", "memory.x", ".cargo/config.toml"] {
        let to = fw.join(f);
        std::fs::create_dir_all(to.parent().unwrap())?;
        std::fs::copy(src_fw.join(f), &to).with_context(|| format!("copying firmware/{f}"))?;
    }
    let main_rs = std::fs::read_to_string(src_fw.join("src/main.rs")).context("firmware/src/main.rs")?;
    std::fs::write(fw.join("src/main.rs"), harness_source(&main_rs, v)?)?;
    // The repository's config (the CPU: `target-cpu=cortex-m7`), found by cargo above the firmware.
    std::fs::create_dir_all(root.join(".cargo"))?;
    let config = std::fs::read_to_string(repo.join(".cargo/config.toml")).context(".cargo/config.toml")?;
    let cpu_flag = "\"target-cpu=cortex-m7\"";
    if config.matches(cpu_flag).count() != 1 {
        bail!(".cargo/config.toml: no single `{cpu_flag}`: update the precision study");
    }
    let config = config.replace(cpu_flag, &format!("\"target-cpu={}\"", v.cpu.target_cpu()));
    std::fs::write(root.join(".cargo/config.toml"), config)?;
    match v.scalar {
        Scalar::F64 => {
            // The real evsc-core, unchanged.
            let manifest = std::fs::read_to_string(fw.join("Cargo.toml"))?;
            let from = "evsc-core = { path = \"../crates/evsc-core\" }";
            if manifest.matches(from).count() != 1 {
                bail!("firmware/Cargo.toml: no `{from}`");
            }
            let core = repo.join("crates/evsc-core");
            let to = format!("evsc-core = {{ path = {:?} }}", core.display().to_string());
            std::fs::write(fw.join("Cargo.toml"), manifest.replace(from, &to))?;
            Ok((fw, None))
        }
        Scalar::F32 => {
            // The root manifest: evsc-core's `workspace = true` fields resolve against it.
            std::fs::copy(repo.join("Cargo.toml"), root.join("Cargo.toml")).context("Cargo.toml")?;
            let core_src = repo.join("crates/evsc-core");
            let mut counts = CoreRewriteCounts::default();
            copy_tree(&core_src, &root.join("crates/evsc-core"), &mut |p, bytes| {
                let in_src = p.strip_prefix(&core_src).is_ok_and(|r| r.starts_with("src"));
                if in_src && p.extension().is_some_and(|e| e == "rs") {
                    counts.files += 1;
                    core_source_f32(&String::from_utf8_lossy(&bytes), &mut counts).into_bytes()
                } else {
                    bytes
                }
            })?;
            Ok((fw, Some(counts)))
        }
    }
}

/// One comparison build, run and compared with the f64 host.
#[derive(Clone, Debug)]
pub struct VariantRun {
    pub variant: Variant,
    pub firmware: FirmwareRun,
    pub sizes: ElfSizes,
    pub row: Row,
    pub rewrites: Option<CoreRewriteCounts>,
    /// Wall-clock time of the build [s].
    pub build_time: f64,
}

/// The figures of one build in the comparison table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Instructions per step (first pass).
    pub instructions: Stats,
    /// Instructions per step in the four QP solves (profiling pass).
    pub qp_solve: Stats,
    /// Iterations the four QP solves report per step (an error reports none).
    pub qp_iterations: Stats,
    /// Steps with status fallback (first pass; an upper solve that did not converge or a QP
    /// error).
    pub fallbacks: u64,
    /// QP solves that returned an error (profiling pass), where the firmware counts them.
    pub qp_failures: Option<u64>,
    /// Largest |torque − the f64 host's| over all steps and wheels [N·m], and its step.
    pub worst_deviation: f64,
    pub worst_step: usize,
    /// Median and 95th percentile over the steps of the step's largest deviation [N·m].
    pub median_deviation: f64,
    pub p95_deviation: f64,
    /// `size_of::<ControllerA>()` on the target [bytes].
    pub nmpc_size: u64,
    /// The profiling pass gave the first pass's torques.
    pub profile_equal: bool,
}

/// The comparison row of a firmware run against the f64 host torques.
pub fn row(fw: &FirmwareRun, host: &[HostStep]) -> Row {
    let tick = NS_PER_TICK as f64;
    let instr: Vec<f64> = fw.steps.iter().map(|s| s.ticks as f64 * tick).collect();
    let qp: Vec<f64> = fw.profile.iter().map(|p| p.qp_solve as f64 * tick).collect();
    let qpi: Vec<f64> = fw.profile.iter().map(|p| p.qp_iterations as f64).collect();
    let per_step: Vec<f64> = host
        .iter()
        .zip(&fw.steps)
        .map(|(h, f)| {
            h.torque.iter().zip(&f.torque).fold(0.0f64, |m, (a, b)| {
                let d = (a - b).abs();
                if d.is_nan() {
                    f64::INFINITY
                } else {
                    m.max(d)
                }
            })
        })
        .collect();
    let dev = stats(&per_step);
    let worst = if host.len() == fw.steps.len() { dev.max } else { f64::INFINITY };
    Row {
        instructions: stats(&instr),
        qp_solve: stats(&qp),
        qp_iterations: stats(&qpi),
        fallbacks: fw.steps.iter().filter(|s| s.status == 1).count() as u64,
        qp_failures: fw.qp_failures,
        worst_deviation: worst,
        worst_step: dev.argmax,
        median_deviation: dev.median,
        p95_deviation: dev.p95,
        nmpc_size: fw.nmpc_size,
        profile_equal: fw.profile_equal,
    }
}

/// Builds `v` (sources under `tmp`), runs it on the recording `recording` and compares it with
/// the f64 host's torques `host`.
pub fn measure_variant(
    tools: &Tools,
    tmp: &Path,
    recording: &Path,
    ms: &[Measurement],
    host: &[HostStep],
    v: Variant,
) -> Result<VariantRun> {
    let root = tmp.join(format!("{}-tol{:e}-{}", v.scalar.name(), v.ipm_tol, v.cpu.target_cpu()));
    let (fw_dir, rewrites) = prepare(&root, v)?;
    let target_dir = firmware_dir().canonicalize()?.join(match v.cpu {
        Cpu::M7 => "target/precision",
        Cpu::M4 => "target/precision-m4",
    });
    let what = format!("{}, IPM tolerance {:e}, {}", v.scalar.name(), v.ipm_tol, v.cpu.name());
    let t0 = Instant::now();
    let elf = cargo_build_firmware(tools, &fw_dir, &target_dir, recording, COMPARISON_CAPACITY, &what)?;
    let build_time = t0.elapsed().as_secs_f64();
    // Read before the next build overwrites it.
    let sizes = elf_sizes(&elf)?;
    let firmware = crate::run_qemu_on(&elf, QEMU_TIMEOUT, v.cpu.machine(), v.cpu.target_cpu())
        .with_context(|| format!("the firmware ({what})"))?;
    if firmware.steps.len() != ms.len() {
        bail!("the firmware ({what}) ran {} steps of {}", firmware.steps.len(), ms.len());
    }
    let _ = std::fs::remove_dir_all(&root);
    Ok(VariantRun { variant: v, row: row(&firmware, host), firmware, sizes, rewrites, build_time })
}

fn minstr(x: f64) -> String {
    format!("{:.3} M", x / 1e6)
}

fn newton(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x >= 0.01 && x.is_finite() {
        format!("{x:.3}")
    } else if x.is_finite() {
        format!("{x:.2e}")
    } else {
        "∞".into()
    }
}

/// The section "f32 comparison" of `docs/embedded.md`, appended to `w`.
pub fn report(w: &mut String, m: &crate::Measured) {
    use std::fmt::Write;
    let n = m.measurements.len();
    let Some(base) = m.builds.iter().find(|b| b.capacity == COMPARISON_CAPACITY) else {
        let _ = writeln!(
            w,
            "## f32 comparison\n\nNot measured: no f64 build with {}.\n",
            COMPARISON_CAPACITY.name()
        );
        return;
    };
    let base_row = row(&base.firmware, &m.host);
    let time = |instr: f64| crate::Build::time(instr, crate::CPIS[0]);
    let _ = writeln!(w, "## f32 comparison\n");
    let _ = writeln!(
        w,
        "The same code path was also built with \
         `f32` as its scalar for comparison, and with the lower layer's dense interior-point \
         alternative at a raised tolerance (`IpmSettings::tol`, default {:e}). evsc-core itself is not changed: the `--write` command copies its \
         source to a temporary folder, rewrites the copy (below) and builds the firmware against it \
         (a copy of `firmware/` beside it, its manifest and lock file as they are), with \
         {}, on the same recording: each of its f64 inputs is rounded to f32 on the target. The \
         rows at a raised tolerance build the firmware harness with `type Lower = DenseIpm` and \
         `DenseIpm::new(IpmSettings {{ tol, .. }})` instead of the structured default \
         (`HingeNewton`). Every torque is compared with the f64 host's default (`HingeNewton`), the \
         reference the f64 firmware equals bit for bit.\n",
        default_tol(),
        COMPARISON_CAPACITY.name()
    );
    let _ = writeln!(
        w,
        "| scalar | IPM tolerance | instructions per step, median | max | step time at 480 MHz, CPI 1, median | \
         four QP solves, instructions per step, median | QP iterations per step (reported), median / max | \
         fallback steps | failed QP solves | largest \\|ΔT\\| from the f64 host [N·m] (step) | steps' largest \\|ΔT\\|, median / 95 % [N·m] | \
         controller state |"
    );
    let _ = writeln!(w, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let rows = std::iter::once((Scalar::F64, default_tol(), &base_row, " (the build above)".to_string()))
        .chain(m.comparisons.iter().map(|c| {
            let note = match c.variant.cpu {
                Cpu::M7 => String::new(),
                Cpu::M4 => format!(", {} (`{}`)", c.variant.cpu.name(), c.variant.cpu.machine()),
            };
            (c.variant.scalar, c.variant.ipm_tol, &c.row, note)
        }));
    for (scalar, tol, r, note) in rows {
        let t = time(r.instructions.median);
        let failures = r.qp_failures.or((r.fallbacks == 0).then_some(0));
        let _ = writeln!(
            w,
            "| {}{note} | {tol:e} | {} | {} | {:.2} ms {} | {} | {:.0} / {:.0} | {} of {n} | {} | {} | {} / {} | {:.1} KiB |",
            scalar.name(),
            minstr(r.instructions.median),
            minstr(r.instructions.max),
            t * 1e3,
            crate::report::mark(t <= crate::MEDIAN_TARGET),
            minstr(r.qp_solve.median),
            r.qp_iterations.median,
            r.qp_iterations.max,
            r.fallbacks,
            failures.map_or("—".to_string(), |f| format!("{f} of {}", 4 * n)),
            if r.worst_deviation > 0.0 {
                format!("{} ({})", newton(r.worst_deviation), r.worst_step)
            } else {
                "0".to_string()
            },
            newton(r.median_deviation),
            newton(r.p95_deviation),
            r.nmpc_size as f64 / 1024.0
        );
    }
    let _ = writeln!(w);
    let f32_default = m.comparisons.iter().find(|c| {
        c.variant.scalar == Scalar::F32 && c.variant.ipm_tol == default_tol() && c.variant.cpu == Cpu::M7
    });
    if let Some(c) = f32_default {
        let cap = IpmSettings::default().max_iter;
        let ratio = c.row.qp_solve.median / base_row.qp_solve.median.max(1.0);
        let _ = writeln!(
            w,
            "* **f32 at the default tolerances.** The four QP solves take {ratio:.2}× the f64 build's \
             instructions (median); {} of {} QP solves return an error and {} of {n} steps fall back. \
             The structured solver's tolerance (1e-12) and the IPM's ({:e}) lie below f32's resolution \
             (machine epsilon {:.2e}); the solvers stop at `lower::TOL_FLOOR`, 32 ε of the scalar \
             ({:.2e} in f32, {:.1e} in f64, where it changes no tolerance) — without it they ran to \
             their caps ({cap} IPM iterations) and the f32 step took 4.8 M instructions.",
            c.row.qp_failures.unwrap_or(0),
            4 * n,
            c.row.fallbacks,
            default_tol(),
            f32::EPSILON,
            32.0 * f32::EPSILON,
            evsc_core::lower::TOL_FLOOR
        );
    }
    for tol in RAISED_TOLERANCES {
        let find =
            |s: Scalar| m.comparisons.iter().find(|c| c.variant.scalar == s && c.variant.ipm_tol == tol);
        if let (Some(a), Some(b)) = (find(Scalar::F32), find(Scalar::F64)) {
            let _ = writeln!(
                w,
                "* **Tolerance {tol:e}.** f32: {} per step (median), {:.2} ms at CPI 1, {} fallback steps, \
                 largest deviation {} N·m; f64: {} per step, {:.2} ms at CPI 1, {} fallback steps, largest \
                 deviation {} N·m. f32 takes {:.1} % fewer instructions than f64 at this tolerance, \
                 {:.1} % fewer than the f64 build above.",
                minstr(a.row.instructions.median),
                time(a.row.instructions.median) * 1e3,
                a.row.fallbacks,
                newton(a.row.worst_deviation),
                minstr(b.row.instructions.median),
                time(b.row.instructions.median) * 1e3,
                b.row.fallbacks,
                newton(b.row.worst_deviation),
                100.0 * (1.0 - a.row.instructions.median / b.row.instructions.median),
                100.0 * (1.0 - a.row.instructions.median / base_row.instructions.median),
            );
        }
    }
    let f32_devs: Vec<f64> = m
        .comparisons
        .iter()
        .filter(|c| c.variant.scalar == Scalar::F32 && c.variant.cpu == Cpu::M7)
        .map(|c| c.row.worst_deviation)
        .collect();
    if f32_devs.len() > 1 {
        let (lo, hi) = f32_devs.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
        if hi > 0.0 && hi.is_finite() && (hi - lo) <= 0.01 * hi {
            let _ = writeln!(
                w,
                "* **The f32 deviation does not depend on the IPM's tolerance**: its largest value is \
                 {} to {} N·m at all {} f32 tolerances (the f64 rows move by {} N·m at most), so it \
                 arises outside the QP solves' accuracy (the other f32 arithmetic and the inputs' \
                 rounding); where in the chain was not traced here. The torque limit is {} N·m a wheel.",
                newton(lo),
                newton(hi),
                f32_devs.len(),
                newton(
                    m.comparisons
                        .iter()
                        .filter(|c| c.variant.scalar == Scalar::F64)
                        .fold(0.0f64, |a, c| a.max(c.row.worst_deviation))
                ),
                evsc_core::params::Params::default().vehicle.torque_add_max
            );
        }
    }
    if let Some(c) = m.comparisons.iter().find(|c| c.variant.cpu == Cpu::M4) {
        let f32_m7 = f32_default.map(|c| &c.row);
        let _ = writeln!(
            w,
            "* **Cortex-M4F.** The f32 build for `-C target-cpu=cortex-m4` (FPv4-SP: f32 in hardware, \
             f64 in software) on QEMU's `{}` (`-cpu cortex-m4`; the board's memory map is the \
             an500's: 4 MiB code SSRAM at 0, 4 MiB data SSRAM at 0x2000_0000, so the same `memory.x`): \
             {} instructions per step median, {} max, beside the Cortex-M7's {} / {} in f64 and {} in \
             f32; largest deviation from the f64 host {} N·m. f32 soft-float helpers in its ELF ({}): \
             {}. f64 helpers: {} — the harness's deliberate f64 (the recording read as f64 and rounded, \
             the torques printed as f64 bit patterns) and, in the step, the libm crate's `sincosf` \
             and `rem_pio2f` (musl's f32 trigonometry evaluates its kernels in f64), inlined into \
             the stability space (`Space::new`, `Space::index`) and the reference (found by \
             llvm-objdump when this was written): software f64 on the Cortex-M4F, in the count.",
            c.variant.cpu.machine(),
            minstr(c.row.instructions.median),
            minstr(c.row.instructions.max),
            minstr(base_row.instructions.median),
            minstr(base_row.instructions.max),
            f32_m7.map_or("—".into(), |r| format!(
                "{} / {}",
                minstr(r.instructions.median),
                minstr(r.instructions.max)
            )),
            newton(c.row.worst_deviation),
            crate::SOFT_FLOAT_F32_HELPERS.join(", "),
            if c.sizes.soft_float_f32.is_empty() {
                "none".to_string()
            } else {
                c.sizes.soft_float_f32.join(", ")
            },
            if c.sizes.soft_float.is_empty() { "none".to_string() } else { c.sizes.soft_float.join(", ") },
        );
    }
    if let Some((trace, battery)) = &m.f32_host {
        host_f32_report(w, trace, battery);
    }
    let _ = writeln!(
        w,
        "* **What the count does not show.** QEMU counts instructions, and an f32 addition, \
         multiplication, division or square root is one instruction as its f64 version is: the \
         counts compare the work done (iterations, conversions, loads and stores), not the cycles. \
         On the Cortex-M7 the f32 divisions and square roots take fewer cycles than the f64 ones, \
         and the f32 controller's state and working arrays are half the size (less cache and \
         memory traffic); only a run on the hardware tells how much of that turns into time.\n"
    );

    let _ = writeln!(w, "How the f32 copy of evsc-core is made, applied in this order to every `.rs` file under its `src/`:\n");
    let counts = m.comparisons.iter().find_map(|c| c.rewrites.clone()).unwrap_or_default();
    for (i, (what, why)) in CORE_REWRITES.iter().enumerate() {
        let detail = if i == 0 {
            let names: Vec<String> = counts.libm.iter().map(|(k, v)| format!("{k} ×{v}")).collect();
            format!("{} calls: {}", counts.libm.values().sum::<usize>(), names.join(", "))
        } else {
            format!("{} occurrences", counts.f64_to_f32)
        };
        let _ = writeln!(w, "{}. {what}: {why}; {detail}.", i + 1);
    }
    let _ = writeln!(
        w,
        "\n{} files. Nothing else was needed for the copy to compile (the Cargo manifest is copied as \
         it is, with the root manifest beside it for its inherited fields); every constant in the \
         source lies within f32's range, though the smallest (1e-12, 1e-14, 1e-15) no longer act as \
         offsets on values near 1.\n",
        counts.files
    );
    let _ = writeln!(
        w,
        "The firmware harness's copy (`src/main.rs`), for f32 with every `f64` first made `f32`:\n"
    );
    let mut seen = std::collections::BTreeSet::new();
    for v in variants() {
        for (from, to, k, why) in harness_patches(v) {
            let to = if from.starts_with("HingeNewton::default") {
                to.replace(&format!("{:e}", v.ipm_tol), "<tol>")
            } else {
                to
            };
            if seen.insert(from.clone()) {
                let why = if why.is_empty() { String::new() } else { format!(": {why}") };
                let k = if k > 1 { format!(" (×{k})") } else { String::new() };
                let to = to.split_whitespace().collect::<Vec<_>>().join(" ");
                let _ = writeln!(w, "* `{from}` → `{to}`{k}{why}");
            }
        }
    }
    let builds: f64 = m.comparisons.iter().map(|c| c.build_time).sum();
    let qemu: f64 = m.comparisons.iter().map(|c| c.firmware.wall_time).sum();
    let _ = writeln!(
        w,
        "\nThe {} comparison builds took {builds:.0} s to build and {qemu:.0} s in QEMU. They are not part \
         of the test suite.\n",
        m.comparisons.len()
    );
}

/// The f32 controller on the host: where the torques parted and the battery in closed loop.
fn host_f32_report(w: &mut String, trace: &[crate::single::TraceStep], battery: &str) {
    use std::fmt::Write;
    let worst = |f: &dyn Fn(&crate::single::TraceStep) -> f64| {
        trace.iter().map(f).fold(0.0f64, |a, x| a.max(x.abs()))
    };
    let amax = |a: &[f64]| a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let _ = writeln!(
        w,
        "* **Where f32 and f64 parted (traced).** The same rewrite builds for the host \
         (crates/evsc-core-f32, generated from evsc-core's source at build time), so the f32 \
         controller replays the recording beside the f64 one stage by stage \
         (`cargo run --release -p evsc-embedded -- --f32-trace`: what each stage hands on). Over the \
         {} steps, f32 − f64: ξ {:.1e}, slip limits {:.1e}, understeer gradient {:.1e}, yaw-rate \
         reference {:.1e} rad/s, the upper layer's slips {:.1e}, torques {:.1e} N·m. Before the \
         fix every stage up to the upper layer agreed as closely and the torques parted by 2.914 N·m \
         from the first step: the lower layer's wheel model. Its exact discretization (the wheel \
         with tire relaxation, a 4×4 matrix exponential by scaling and squaring) had the force's \
         affine term Cs (1 + κ0) − F̃x (about 8e6 N/s, cancelling Cs a ω) in the matrix, whose norm \
         then asked for 18 squarings, each doubling the rounding error: in f32 the free slip response \
         was off by 3e-5 and the torque response by 5e-4 (relative), which the QP turned into \
         newtons. The model now runs on the deviations from now (δω, δF), the force scaled by a \
         power of two that balances the two couplings (4 squarings); in f64 this moves the torques \
         by rounding only (at most 2.3e-7 N·m in the default lane changes).",
        trace.len(),
        worst(&|s| s.xi),
        worst(&|s| amax(&s.limits)),
        worst(&|s| s.understeer),
        worst(&|s| s.yaw_rate_ref),
        worst(&|s| amax(&s.slip_ref)),
        worst(&|s| amax(&s.torque)),
    );
    let _ = writeln!(
        w,
        "* **In closed loop.** The f32 controller A (its plausibility checks in f32 too, the \
         measurement rounded to f32 on the way in, the torques widened on the way out) drives the \
         f64 plant through the default test battery on true states, beside the f64 A \
         (`cargo run --release -p evsc-embedded -- --f32-battery`; about a minute):\n"
    );
    for line in battery.lines() {
        let _ = writeln!(w, "  {line}");
    }
    let _ = writeln!(w);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_f32_rewrite_renames_libm_and_the_type() {
        let mut c = CoreRewriteCounts::default();
        let s = core_source_f32(
            "let d: f64 = libm::sqrt(x) + libm::sincos(y).0 + 0.0f64 + f64::NAN; use libm::exp;",
            &mut c,
        );
        assert_eq!(s, "let d: f32 = libm::sqrtf(x) + libm::sincosf(y).0 + 0.0f32 + f32::NAN; use libm::exp;");
        assert_eq!(c.f64_to_f32, 3);
        assert_eq!(c.libm.values().sum::<usize>(), 2);
    }

    #[test]
    fn the_harness_patches_apply_to_the_firmware() {
        let main_rs = std::fs::read_to_string(firmware_dir().join("src/main.rs")).unwrap();
        for v in variants() {
            let s = harness_source(&main_rs, v).unwrap();
            assert!(s.contains("qp_failures"));
            assert_eq!(s.contains("f64::from_le_bytes(b) as f32"), v.scalar == Scalar::F32);
        }
        assert_eq!(
            harness_source(&main_rs, Variant { scalar: Scalar::F64, ipm_tol: default_tol(), cpu: Cpu::M7 })
                .unwrap()
                .matches("HingeNewton::default_in(s)")
                .count(),
            1
        );
    }
}
