//! `fill` and `fill_chunk` must not allocate: a counting global allocator checks it.
//!
//! Only allocations of the calling thread are counted, so the test harness's own threads do not
//! interfere.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|n| n.get())
}

#[test]
fn fill_and_fill_chunk_do_not_allocate() {
    let kinds = common::all_kinds();
    let mut row = vec![0.0; 4];
    let mut chunk = vec![0.0; 50 * 4];
    // Sanity: the counter sees allocations of this thread.
    let before = allocations();
    drop(std::hint::black_box(vec![1u8; 10]));
    assert!(allocations() > before);

    for (name, s) in &kinds {
        let before = allocations();
        for i in 0..s.len() {
            s.fill(i, &mut row);
        }
        s.fill_chunk(0, 50, &mut chunk);
        s.fill_chunk(s.len() - 50, 50, &mut chunk);
        s.fill_chunk(3, 0, &mut chunk[..0]);
        assert_eq!(allocations(), before, "{name} allocated");
    }
}
