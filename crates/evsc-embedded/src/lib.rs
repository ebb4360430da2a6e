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
//!    report ([`report()`]).
//!
//! [`measure`] does all of it, with its temporary files in a folder it removes.
//!
//! Modules: [`recording`] (1, 2), [`build`] (3), [`qemu`] (4), [`elf`] (ELF sizes),
//! [`report`](mod@report) (5, [`measure`]), [`precision`] (the f32 and IPM-tolerance builds).

pub mod build;
pub mod elf;
pub mod precision;
pub mod qemu;
pub mod recording;
pub mod report;
pub mod single;

pub use build::{build_firmware, check_tools, firmware_dir, Capacity, Tools, RECORDING_ENV, TARGET};
pub use elf::{elf_sizes, ElfSizes, RECORDING_SYMBOL, SOFT_FLOAT_F32_HELPERS, SOFT_FLOAT_HELPERS};
pub use qemu::{
    parse_output, run_qemu, run_qemu_on, FirmwareRun, FirmwareStep, ProfileStep, CALIBRATION_ITERATIONS,
    NS_PER_TICK, QEMU, QEMU_ARGS, QEMU_TIMEOUT,
};
pub use recording::{
    checksum, controller_a, decode, encode, record, replay, zero_clock, ControllerA, HostStep, FIELDS,
    SCENARIO, WINDOW,
};
pub use report::{
    compare, measure, measure_with, report, stats, Build, Comparison, Measured, Stats, TempDir, CLOCK_HZ,
    COMMAND, CPIS, FLASH_TARGET, MEDIAN_TARGET, PERIOD, RAM_TARGET, WORST_TARGET,
};
