//! The upper-layer solvers allocate nothing inside `solve` (a counting global allocator).

use evsc_core::params::Params;
use evsc_core::upper::newton::NewtonSolver;
use evsc_core::upper::pmp::PmpSolver;
use evsc_core::upper::{Ocp, UpperSolver};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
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
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            for k in 0..20 {
                let st = s.solve(&instance(k, n), &p.vehicle, &p.tire, &|| 0.0);
                assert!(st.cost.is_finite());
            }
            let after = ALLOCATIONS.load(Ordering::SeqCst);
            assert_eq!(after, before, "{} allocated {} times at N = {n}", s.name(), after - before);
        }
    }
}
