//! The simulation loop allocates nothing: a run's allocation count does not grow with its length.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use host_sim::experiment::ExperimentFile;
use host_sim::sim::simulate;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_for(scenario: &str, duration_s: u32) -> usize {
    let mut f = ExperimentFile::paper(&[scenario.to_string()]).unwrap();
    f.duration_s = duration_s;
    let exp = f.resolve().unwrap();
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let (result, _) = simulate(&exp, &exp.scenarios[0], 0).unwrap();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    drop(result);
    after - before
}

#[test]
fn allocations_do_not_grow_with_simulated_time() {
    for scenario in ["hd25", "hd100"] {
        let short = allocations_for(scenario, 20);
        let long = allocations_for(scenario, 120);
        assert_eq!(short, long, "{scenario}: {short} allocations for 20 s, {long} for 120 s");
    }
}
