//! The simulation loop allocates nothing: a run's allocation count does not grow with its length.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use host_sim::experiment::ExperimentFile;
use host_sim::sim::simulate;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted: only the measuring thread's are, so the
    /// test harness's own threads allocating meanwhile cannot make the counts differ.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count_one() {
    if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    }
}

// SAFETY: every call is passed to the system allocator unchanged (counting touches no memory
// it hands out), so `System`'s guarantees are this allocator's.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller's layout goes to the system allocator unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` with this layout (every allocation goes there).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: as for `dealloc`; the caller's new size is passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_for(scenario: &str, duration_s: u32) -> usize {
    let mut f = ExperimentFile::paper(&[scenario.to_string()]).unwrap();
    f.duration_s = duration_s;
    let exp = f.resolve().unwrap();
    COUNTED.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let (result, _) = simulate(&exp, &exp.scenarios[0], 0).unwrap();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTED.with(|c| c.set(false));
    drop(result);
    after - before
}

#[test]
fn allocations_do_not_grow_with_simulated_time() {
    // One-time lazy initialisations (first use of the standard library's machinery in this
    // thread) must not count against the first measurement.
    allocations_for("hd25", 1);
    for scenario in ["hd25", "hd100"] {
        // Each length measured after a run of that length: a process keeps run-sized
        // buffers from one run to the next (`metrics::recycle`, and the accumulator's own),
        // and one left by a shorter run may have to grow once.
        allocations_for(scenario, 20);
        let short = allocations_for(scenario, 20);
        allocations_for(scenario, 120);
        let long = allocations_for(scenario, 120);
        assert_eq!(
            short, long,
            "{scenario}: {short} allocations for 20 s, {long} for 120 s"
        );
    }
}
