//! evsc's controller A on a Cortex-M7, run under QEMU (`mps2-an500`).
//!
//! Replays a recorded sequence of measurements (controller A in the dlc-decel lane change,
//! embedded at build time, see `build.rs`) through controller A as the host's default builds it:
//! `Nmpc` in `Mode::Adaptive` with the Newton–Riccati upper layer and the structured lower layer
//! (`HingeNewton`; the dense interior-point solver is the selectable alternative, `Lower`), behind
//! the plausibility checks, `Params::default()`, and a
//! clock that always reads 0 s (so the upper layer's time cap never cuts a solve short: the host
//! replay in crates/evsc-embedded does the same). It prints over semihosting, one line each:
//!
//! * `calib <iterations> <ticks>`: a two-instruction loop, to check the timer against QEMU's
//!   instruction counter (`-icount shift=0`: one instruction = 1 ns of virtual time, the timer
//!   counts at 25 MHz, so 40 instructions a tick);
//! * `step <i> <t> <fl> <fr> <rl> <rr> <status> <ticks>`: the time and the four additional
//!   torques as f64 bit patterns (hex), the status code and the timer ticks the step took;
//! * `prof <i> <upper> <lower> <ticks> <upper_solve> <upper_iterations> <qp_solve>
//!   <qp_iterations>`: a second pass, to see where the time goes, with a clock that counts timer
//!   ticks (scaled to far below the upper layer's time cap, so the solves are the same — checked:
//!   `prof_equal`) and the two solvers wrapped in timers: ticks from the controller's own clock
//!   readings (upper layer with its set-up, lower layer with the slip loops, whole step), ticks
//!   and iterations of the upper solve and of the four QP solves;
//! * `fallbacks`, `nmpc_size`, `recording_len`, `checksum` (FNV-1a over the first pass's torque
//!   bits), `prof_equal`, `stack_high_water` (from reset to the end of the first pass: start-up,
//!   the controller's construction and its steps), `stack_high_water_build` (from reset until the
//!   controller is built), `stack_high_water_steps` (the first pass's steps alone: the stack is
//!   painted again once the controller is built), `stack_size`,
//!   `stack_high_water_all` (after both passes) and `done`.
//!
//! Then it ends QEMU through semihosting's exit call. A panic or a hard fault prints its message
//! and exits with a failure status.
#![no_std]
#![no_main]

use core::fmt::Write;
use core::mem::{ManuallyDrop, MaybeUninit};
use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering::Relaxed};

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hio};
use evsc_core::control::{Controller, Measurement};
use evsc_core::lower::hinge::HingeNewton;
use evsc_core::lower::{DenseQp, QpError, QpSolver, WheelQp, MAX_VARS};
use evsc_core::nmpc::{Mode, Nmpc};
use evsc_core::params::Params;
use evsc_core::params::{Tire, Vehicle};
use evsc_core::plausibility::Plausible;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::{pmp, Ocp, UpperSolver};
use nalgebra::Vector4;
use panic_semihosting as _;

include!(concat!(env!("OUT_DIR"), "/recording.rs"));

/// The recorded measurements: 13 little-endian f64 per step, `Measurement`'s fields in order.
/// A named symbol, so that the host can tell its size from the controller's in the ELF.
#[no_mangle]
#[used]
static EVSC_RECORDING: [u8; RECORDING_LEN] = *include_bytes!(concat!(env!("OUT_DIR"), "/recording.bin"));

/// f64 fields of one measurement in the recording.
const FIELDS: usize = Measurement::FIELDS;

/// The lower layer's solver: the host's default.
type Lower = HingeNewton;

/// The lower layer's solver as built, in its place.
fn lower_in(s: &mut MaybeUninit<Lower>) -> &mut Lower {
    HingeNewton::default_in(s)
}

/// Controller A as the host builds it (crates/evsc-campaign's `adaptive`, on true states).
type ControllerA = Plausible<Nmpc<NewtonSolver, Lower>>;

/// Controller A with its solvers timed, for the profiling pass.
type ProfiledA = Plausible<Nmpc<Timed<NewtonSolver>, Timed<Lower>>>;

/// The controllers live in `.bss`, where a firmware would keep them, not on the stack: one at a
/// time, in the same place.
union Storage {
    a: ManuallyDrop<MaybeUninit<ControllerA>>,
    profiled: ManuallyDrop<MaybeUninit<ProfiledA>>,
}

static mut CONTROLLER: Storage = Storage { a: ManuallyDrop::new(MaybeUninit::uninit()) };

/// CMSDK APB timer 0 of the MPS2 board: 32 bits, counting down at 25 MHz of virtual time.
const TIMER0_CTRL: *mut u32 = 0x4000_0000 as *mut u32;
const TIMER0_VALUE: *mut u32 = 0x4000_0004 as *mut u32;
const TIMER0_RELOAD: *mut u32 = 0x4000_0008 as *mut u32;

fn timer_start() {
    // SAFETY: the MPS2 board's timer registers, used by this program alone.
    unsafe {
        write_volatile(TIMER0_CTRL, 0);
        write_volatile(TIMER0_RELOAD, u32::MAX);
        write_volatile(TIMER0_VALUE, u32::MAX);
        write_volatile(TIMER0_CTRL, 1);
    }
}

/// Timer ticks since `timer_start` (wraps after 2³² ticks, 172 s of virtual time).
#[inline(always)]
fn ticks() -> u32 {
    // SAFETY: as above; a read has no side effect.
    u32::MAX - unsafe { read_volatile(TIMER0_VALUE) }
}

/// The controller's clock in the first pass: always 0 s.
fn zero_clock() -> f64 {
    0.0
}

/// Seconds per tick of the profiling clock: 10⁻¹⁵, so that a step of 10⁹ ticks reads 1 µs, far
/// below the upper layer's time cap; the differences come back as whole ticks.
const PROF_SCALE: f64 = 1e-15;

/// The controller's clock in the profiling pass.
fn tick_clock() -> f64 {
    ticks() as f64 * PROF_SCALE
}

/// Controller A built in the static storage, in place (evsc-core's `new_in`): it never passes
/// through the stack.
#[inline(never)]
fn new_controller() -> &'static mut ControllerA {
    let p = Params::default();
    // SAFETY: single-threaded, no interrupts, called once, before `new_profiled`.
    let slot = unsafe { &mut *CONTROLLER.a };
    Plausible::new_in(
        slot,
        &p,
        |s| {
            let mode = Mode::Adaptive;
            Nmpc::new_in(
                s,
                &p,
                mode,
                "adaptive",
                |s| NewtonSolver::from_params_in(s, &p),
                lower_in,
                zero_clock,
            )
        },
        false,
    )
}

/// Controller A with timed solvers and the counting clock, in the same storage, in place.
#[inline(never)]
fn new_profiled() -> &'static mut ProfiledA {
    let p = Params::default();
    // SAFETY: as above; the first controller is no longer used.
    let slot = unsafe { &mut *CONTROLLER.profiled };
    Plausible::new_in(
        slot,
        &p,
        |s| {
            let (mode, lower, clock) = (Mode::Adaptive, timed_lower_in, tick_clock);
            Nmpc::new_in(
                s,
                &p,
                mode,
                "adaptive",
                |s| timed_in(s, |s| NewtonSolver::from_params_in(s, &p)),
                lower,
                clock,
            )
        },
        false,
    )
}

/// The timed lower-layer solver, in its place.
fn timed_lower_in(s: &mut MaybeUninit<Timed<Lower>>) -> &mut Timed<Lower> {
    timed_in(s, lower_in)
}

/// A timed solver built in place by `build`, the solver's own in-place constructor.
fn timed_in<S>(
    slot: &mut MaybeUninit<Timed<S>>,
    build: impl FnOnce(&mut MaybeUninit<S>) -> &mut S,
) -> &mut Timed<S> {
    let inner = slot.as_mut_ptr().cast::<S>();
    // SAFETY: `Timed` is `repr(transparent)` over `S`: its slot is a slot of `S`.
    let built = build(unsafe { &mut *inner.cast::<MaybeUninit<S>>() });
    assert!(core::ptr::eq(built, inner), "built elsewhere than in its slot");
    // SAFETY: the `S` in the slot is initialized (built there), and with it the `Timed<S>`.
    unsafe { slot.assume_init_mut() }
}

/// Ticks and iterations of the last upper solve and of the QP solves since the last reset.
static UPPER_TICKS: AtomicU32 = AtomicU32::new(0);
static UPPER_ITERATIONS: AtomicU32 = AtomicU32::new(0);
static QP_TICKS: AtomicU32 = AtomicU32::new(0);
static QP_ITERATIONS: AtomicU32 = AtomicU32::new(0);

/// A solver that times its calls; it solves exactly as the solver it wraps.
#[repr(transparent)]
struct Timed<S>(S);

impl<S: UpperSolver> UpperSolver for Timed<S> {
    fn name(&self) -> &'static str {
        self.0.name()
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn solve(&mut self, ocp: &Ocp, v: &Vehicle, t: &Tire, clock: &dyn Fn() -> f64) -> pmp::Status {
        let t0 = ticks();
        let st = self.0.solve(ocp, v, t, clock);
        UPPER_TICKS.store(ticks().wrapping_sub(t0), Relaxed);
        UPPER_ITERATIONS.store(st.iterations, Relaxed);
        st
    }
    fn inputs(&self) -> &[Vector4<f64>] {
        self.0.inputs()
    }
}

impl<Q: QpSolver> QpSolver for Timed<Q> {
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64], z: &mut [f64]) -> Result<u32, QpError> {
        let t0 = ticks();
        let r = self.0.solve(qp, x, z);
        QP_TICKS.fetch_add(ticks().wrapping_sub(t0), Relaxed);
        QP_ITERATIONS.fetch_add(*r.as_ref().unwrap_or(&0), Relaxed);
        r
    }

    /// The four wheels in the solver's own way (the structured one skips the dense QPs).
    fn solve_wheel_qps(
        &mut self,
        wheels: &[WheelQp; 4],
        x: &mut [[f64; MAX_VARS]; 4],
    ) -> [Result<u32, QpError>; 4] {
        let t0 = ticks();
        let r = self.0.solve_wheel_qps(wheels, x);
        QP_TICKS.fetch_add(ticks().wrapping_sub(t0), Relaxed);
        for w in &r {
            QP_ITERATIONS.fetch_add(*w.as_ref().unwrap_or(&0), Relaxed);
        }
        r
    }
}

/// Measurement `i` of the recording.
fn measurement(rec: &[u8], i: usize) -> Measurement {
    let f = |k: usize| {
        let o = (i * FIELDS + k) * 8;
        let mut b = [0u8; 8];
        b.copy_from_slice(&rec[o..o + 8]);
        f64::from_le_bytes(b)
    };
    Measurement::from_fields(&core::array::from_fn(f))
}

/// One line of output, written to the host in one semihosting call.
struct Line {
    buf: [u8; 192],
    len: usize,
}

impl Line {
    fn new() -> Line {
        Line { buf: [0; 192], len: 0 }
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let end = self.len + s.len();
        if end > self.buf.len() {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

macro_rules! say {
    ($out:expr, $($arg:tt)*) => {{
        let mut l = Line::new();
        write!(l, $($arg)*).unwrap();
        l.write_str("\n").unwrap();
        $out.write_all(&l.buf[..l.len]).unwrap();
    }};
}

/// Ticks of `n` iterations of a two-instruction loop (`subs`, `bne`).
#[inline(never)]
fn calibrate(n: u32) -> u32 {
    let t0 = ticks();
    // SAFETY: a register-only countdown loop.
    unsafe {
        core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) n => _, options(nomem, nostack));
    }
    ticks().wrapping_sub(t0)
}

fn fnv1a(h: u64, x: u64) -> u64 {
    x.to_le_bytes().iter().fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// Bytes of stack ever used: from the top down to the lowest word no longer holding
/// cortex-m-rt's paint (`paint-stack`: every word between `_stack_end` and `_stack_start` is
/// 0xCCCCCCCC at reset).
fn stack_high_water() -> (usize, usize) {
    let top = &raw const _stack_start as usize;
    let bottom = &raw const _stack_end as usize;
    let mut a = bottom;
    // SAFETY: reads of RAM between the end of the statics and the top of the stack.
    while a < top && unsafe { read_volatile(a as *const u32) } == cortex_m_rt::STACK_PAINT_VALUE {
        a += 4;
    }
    (top - a, top - bottom)
}

/// Paints the free stack below the caller's frame again (from `_stack_end` to 256 bytes below
/// the stack pointer), so that a later [`stack_high_water`] tells what was used from here on.
#[inline(never)]
fn repaint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    let mut a = &raw const _stack_end as usize;
    while a + 4 <= sp - 256 {
        // SAFETY: free stack below this function's frame; no interrupt is enabled.
        unsafe { write_volatile(a as *mut u32, cortex_m_rt::STACK_PAINT_VALUE) };
        a += 4;
    }
}

#[entry]
fn main() -> ! {
    let mut host = hio::hstdout().unwrap();
    timer_start();
    let rec: &[u8] = core::hint::black_box(&EVSC_RECORDING);
    let n = rec.len() / (8 * FIELDS);
    say!(host, "evsc-firmware steps {n} fields {FIELDS}");
    let iters = 1_000_000;
    say!(host, "calib {iters} {}", calibrate(iters));
    let (checksum, fallbacks, stack_built, stack_steps) = pass_a(&mut host, rec);
    let stack_size = stack_high_water().1;
    let check = pass_profiled(&mut host, rec);
    say!(host, "fallbacks {fallbacks}");
    say!(host, "nmpc_size {}", core::mem::size_of::<ControllerA>());
    say!(host, "recording_len {}", RECORDING_LEN);
    say!(host, "checksum {checksum:016x}");
    say!(host, "prof_equal {}", (check == checksum) as u8);
    say!(host, "stack_high_water {}", stack_built.max(stack_steps));
    say!(host, "stack_high_water_build {stack_built}");
    say!(host, "stack_high_water_steps {stack_steps}");
    say!(host, "stack_size {stack_size}");
    say!(host, "stack_high_water_all {}", stack_high_water().0);
    say!(host, "done");
    debug::exit(debug::EXIT_SUCCESS);
    #[allow(clippy::empty_loop)]
    loop {}
}

/// Pass 1: controller A with the zero clock, as on the host; returns the torques' checksum, the
/// fallbacks and the stack high-water mark of the steps alone (the stack is painted again after
/// the controller is built). Not inlined, so that its frame is not the second pass's too.
#[inline(never)]
fn pass_a(host: &mut hio::HostStream, rec: &[u8]) -> (u64, u64, usize, usize) {
    let c = new_controller();
    let built = stack_high_water().0;
    repaint_stack();
    let mut checksum = 0xcbf2_9ce4_8422_2325_u64;
    for i in 0..rec.len() / (8 * FIELDS) {
        let m = measurement(rec, i);
        let t0 = ticks();
        let out = c.step(&m);
        let dt = ticks().wrapping_sub(t0);
        let b = out.torque_add.map(f64::to_bits);
        for x in b {
            checksum = fnv1a(checksum, x);
        }
        say!(
            host,
            "step {i} {:016x} {:016x} {:016x} {:016x} {:016x} {} {dt}",
            m.t.to_bits(),
            b[0],
            b[1],
            b[2],
            b[3],
            out.diag.status.code()
        );
    }
    (checksum, c.inner.fallbacks, built, stack_high_water().0)
}

/// Pass 2: the same steps with the counting clock and the timed solvers; returns the torques'
/// checksum.
#[inline(never)]
fn pass_profiled(host: &mut hio::HostStream, rec: &[u8]) -> u64 {
    let c = new_profiled();
    let mut check = 0xcbf2_9ce4_8422_2325_u64;
    for i in 0..rec.len() / (8 * FIELDS) {
        let m = measurement(rec, i);
        for a in [&UPPER_TICKS, &UPPER_ITERATIONS, &QP_TICKS, &QP_ITERATIONS] {
            a.store(0, Relaxed);
        }
        let t0 = ticks();
        let out = c.step(&m);
        let dt = ticks().wrapping_sub(t0);
        for x in out.torque_add {
            check = fnv1a(check, x.to_bits());
        }
        let as_ticks = |s: Option<f64>| s.map_or(0, |s| libm_round(s / PROF_SCALE));
        say!(
            host,
            "prof {i} {} {} {dt} {} {} {} {}",
            as_ticks(out.diag.upper_time),
            as_ticks(out.diag.lower_time),
            UPPER_TICKS.load(Relaxed),
            UPPER_ITERATIONS.load(Relaxed),
            QP_TICKS.load(Relaxed),
            QP_ITERATIONS.load(Relaxed)
        );
    }
    check
}

/// Nearest whole number of a non-negative tick count.
fn libm_round(x: f64) -> u64 {
    (x + 0.5) as u64
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    if let Ok(mut o) = hio::hstdout() {
        let _ = writeln!(o, "hard fault: {ef:?}");
    }
    debug::exit(debug::EXIT_FAILURE);
    #[allow(clippy::empty_loop)]
    loop {}
}
