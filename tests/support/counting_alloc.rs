//! A counting global allocator for "does not allocate" tests. Only allocations made by the
//! calling thread while [`count_allocations`] runs are counted (the test harness allocates on
//! its own threads concurrently). Included with `#[path]` by `tests/observer_alloc.rs` and
//! `tests/sim_alloc.rs`, each its own test binary since a global allocator is process-wide.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    if COUNTING.with(Cell::get) {
        COUNT.with(|c| c.set(c.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result with the number of allocations it made on this thread.
/// Checks first that the counter works.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, usize) {
    COUNT.with(|c| c.set(0));
    COUNTING.with(|c| c.set(true));
    let probe: Vec<u64> = std::hint::black_box(Vec::with_capacity(8));
    let probed = COUNT.with(Cell::get);
    drop(probe);
    assert!(probed >= 1, "the counting allocator is not installed");
    COUNT.with(|c| c.set(0));
    let out = f();
    let n = COUNT.with(Cell::get);
    COUNTING.with(|c| c.set(false));
    (out, n)
}
