//! The simulator allocates only before its loop: the number of heap allocations of a run
//! does not grow with the number of steps (the log's columns are reserved up front).
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const SCENARIO: &str = include_str!("data/thesis-quarter-turn.json");

fn allocations_of_run(duration_s: f64) -> usize {
    let mut scn: windward_core::sim::Scenario = serde_json::from_str(SCENARIO).unwrap();
    scn.duration_s = duration_s;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let log = windward_core::sim::run(&scn).unwrap();
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(!log.is_empty());
    after - before
}

#[test]
fn allocations_do_not_grow_with_the_number_of_steps() {
    let short = allocations_of_run(20.0);
    let long = allocations_of_run(200.0);
    assert_eq!(
        short, long,
        "a run of 10x the steps made {long} allocations against {short}"
    );
}
