//! Running the firmware under QEMU (`mps2-an500`, instruction counting) and reading what it
//! prints over semihosting.

use anyhow::{anyhow, bail, Context as _, Result};
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
/// How long QEMU may run the firmware.
pub const QEMU_TIMEOUT: Duration = Duration::from_secs(600);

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
    /// `size_of::<ControllerA>()` on the target [bytes].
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
    /// harness only, see [`precision`](crate::precision)).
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
    run_qemu_on(elf, timeout, QEMU_ARGS[1], QEMU_ARGS[3])
}

/// [`run_qemu`] on another MPS2 board and CPU (`-M machine -cpu cpu`), e.g. `mps2-an386`,
/// `cortex-m4`: the same memory map (4 MiB code SSRAM at 0, 4 MiB data SSRAM at 0x2000_0000),
/// timers and semihosting.
pub fn run_qemu_on(elf: &Path, timeout: Duration, machine: &str, cpu: &str) -> Result<FirmwareRun> {
    let start = Instant::now();
    let mut args = QEMU_ARGS;
    (args[1], args[3]) = (machine, cpu);
    let mut child = Command::new(QEMU)
        .args(args)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{checksum, compare, HostStep};
    use evsc_core::control::Measurement;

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
}
