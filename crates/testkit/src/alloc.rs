//! A global allocator that counts the allocations (and reallocations) of the current thread,
//! for the tests that prove a step allocates nothing (`crates/core/tests/no_alloc.rs`,
//! `crates/rig/tests/no_alloc.rs`). A test binary installs it with
//! `#[global_allocator] static GLOBAL: Counting = Counting;`.
//!
//! Only the current thread is counted: the test harness's own threads allocate at any time
//! (output capture, timers) and must not be charged to the code under test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The counting allocator: the system allocator, counting this thread's calls.
pub struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot may be gone while a thread shuts down.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

/// Allocations and reallocations made by this thread so far.
pub fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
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
