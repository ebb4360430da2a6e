//! The upper-layer solvers allocate nothing inside `solve`, nor does a whole controller step with
//! the dense lower layer (a counting global allocator).

use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::{Ocp, UpperSolver};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread: the test harness and the other tests allocate on their own threads meanwhile.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn instance(k: usize, n: usize) -> Ocp {
    let f = k as f64 * 0.01;
    let mut o = Ocp::example();
    o.x0 = [22.0 - f, -0.3 + f, 0.25 - 0.5 * f];
    o.horizon = n;
    o
}

#[test]
fn solve_does_not_allocate() {
    let p = Params::default();
    let mut solvers: Vec<Box<dyn UpperSolver>> =
        vec![Box::new(PmpSolver::default()), Box::new(NewtonSolver::default())];
    for s in solvers.iter_mut() {
        for n in [5, 10, 50] {
            let before = allocations();
            for k in 0..20 {
                let st = s.solve(&instance(k, n), &p.vehicle, &p.tire, &|| 0.0);
                assert!(st.cost.is_finite());
            }
            let after = allocations();
            assert_eq!(after, before, "{} allocated {} times at N = {n}", s.name(), after - before);
        }
    }
}

#[test]
fn a_whole_controller_step_with_either_lower_layer_does_not_allocate() {
    use evsc_core::lower::hinge::HingeNewton;
    use evsc_core::lower::ipm::DenseIpm;
    use evsc_core::nmpc::Mode;
    for mode in [Mode::Fixed, Mode::Adaptive] {
        steps_do_not_allocate(mode, DenseIpm::default());
        steps_do_not_allocate(mode, HingeNewton::default());
    }
}

fn steps_do_not_allocate<Q: evsc_core::lower::QpSolver>(mode: evsc_core::nmpc::Mode, lower: Q) {
    use evsc_core::control::{Controller, Measurement};
    use evsc_core::nmpc::Nmpc;
    // The counter sees this thread's allocations.
    let probe = allocations();
    drop(std::hint::black_box(vec![0u8; 16]));
    assert_eq!(allocations(), probe + 1);
    let p = Params::default();
    {
        let mut c = Nmpc::new(&p, mode, "test", NewtonSolver::default(), lower, || 0.0);
        let before = allocations();
        for k in 0..50 {
            // A braking lane change: steering, yaw and sideslip growing, wheels slipping a little.
            let f = k as f64 * 0.02;
            let vx = 22.0 - f;
            let m = Measurement {
                t: k as f64 * 0.01,
                vx,
                vy: -0.4 * f,
                yaw_rate: 0.3 * f,
                ax: -1.5,
                ay: 5.0 * f,
                delta_f: 0.04 * f,
                omega: [vx * 0.99 / 0.31, vx * 0.985 / 0.31, vx * 0.99 / 0.31, vx * 0.98 / 0.31],
                torque_driver: -150.0,
                mu: 0.6,
            };
            let out = c.step(&m);
            assert!(out.torque_add.iter().all(|t| t.is_finite()));
        }
        let after = allocations();
        assert_eq!(after, before, "{mode:?}: the step allocated {} times", after - before);
    }
}

#[test]
fn an_esc_step_does_not_allocate() {
    use evsc_core::control::{Controller, Measurement};
    use evsc_core::esc::Esc;
    let probe = allocations();
    drop(std::hint::black_box(vec![0u8; 16]));
    assert_eq!(allocations(), probe + 1);
    let p = Params::default();
    let mut c = Esc::new(&p);
    let before = allocations();
    for k in 0..100 {
        // Oversteer growing in a braked turn, the right wheels locking: every block is active.
        let f = k as f64 * 0.01;
        let vx = 22.0 - f;
        let m = Measurement {
            t: k as f64 * 0.01,
            vx,
            vy: -2.0 * f,
            yaw_rate: 0.2 + 0.4 * f,
            ax: -4.0,
            ay: 6.0,
            delta_f: 0.04 - 0.06 * f,
            omega: [vx / 0.31, 0.5 * vx / 0.31, vx * 0.97 / 0.31, 0.3 * vx / 0.31],
            torque_driver: -700.0,
            mu: 0.5,
        };
        let out = c.step(&m);
        assert!(out.torque_add.iter().all(|t| t.is_finite()));
        assert!(out.torque_add.iter().any(|t| *t != 0.0));
    }
    let after = allocations();
    assert_eq!(after, before, "the esc step allocated {} times", after - before);
}
