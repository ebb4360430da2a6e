//! Host against firmware: the comparison, the statistics, [`measure`] (everything, end to end)
//! and the report that is `docs/embedded.md`.

use crate::{
    build_firmware, check_tools, checksum, elf_sizes, encode, precision, record, replay, run_qemu, Capacity,
    ControllerA, ElfSizes, FirmwareRun, FirmwareStep, HostStep, ProfileStep, Tools, CALIBRATION_ITERATIONS,
    FIELDS, NS_PER_TICK, QEMU, QEMU_ARGS, QEMU_TIMEOUT, RECORDING_ENV, SCENARIO, SOFT_FLOAT_HELPERS, TARGET,
};
use anyhow::{bail, Context as _, Result};
use evsc_core::control::Measurement;
use evsc_core::params::Params;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// The f32 controller on the host (`single`): the trace on the recording and the battery's
    /// figures in words, where they were run (`--write` runs them).
    pub f32_host: Option<(Vec<crate::single::TraceStep>, String)>,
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
        f32_host: None,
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
        ("lower layer: the four wheels' problems (HingeNewton)", part(&|p| p.qp_solve)),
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
        "Controller A (`Nmpc` in `Mode::Adaptive`, Newton–Riccati upper layer, the structured lower \
         layer `HingeNewton`, behind the plausibility checks, `Params::default()`: the host's default) built for a Cortex-M7 with its double-precision FPU \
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
         panic-semihosting). A fresh controller A, built in place in `.bss`, zero clock, steps the \
         recording and \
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
         semihosting). The controller is built in place (evsc-core's `new_in` constructors: \
         `Plausible::new_in`, `Nmpc::new_in`, `NewtonSolver::from_params_in`, \
         `HingeNewton::default_in`; `evsc_core::ecu::controller_a_in` for the host's type): each \
         field is written where the static lies, the large arrays element by element, so no part \
         of it passes through the stack and building takes only the constructors' and the \
         firmware's own frames. In the steps no solver keeps a trajectory-sized working copy on \
         the stack: the upper solve's line search keeps its nominal trajectory in the solver's \
         workspace (a rejected step is undone by rolling the nominal out again), the dense QP of \
         the lower layer's fallback is cleared in place, and that fallback (`HingeNewton::fallback`: \
         the interior-point solver's working arrays) is a frame of its own, on the stack only when \
         a wheel needs it. The marks are those of the path this recording takes."
    );
    let _ = writeln!(
        w,
        "* **Controller state**: `size_of::<Plausible<Nmpc<NewtonSolver, HingeNewton>>>()` = {} bytes on the \
         Cortex-M7 with the default capacities ({} on the host). It is sized by evsc-core's fixed \
         capacities, not by the horizons in use: the upper solver's workspace holds `MAX_HORIZON` \
         stages (its largest part: per stage the trajectory, the model's Jacobians and curvature, \
         the stage cost's varying derivatives, the Riccati gains and the line search's nominal) \
         and the lower solver keeps for its fallback one `DenseQp` of `MAX_VARS` × `MAX_CONS` = \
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
    fn stats_take_the_median_and_the_worst() {
        let s = stats(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.median, s.max, s.argmax, s.mean), (2.5, 10.0, 3, 4.0));
    }
}
