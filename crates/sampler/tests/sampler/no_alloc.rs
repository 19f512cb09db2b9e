//! `fill` and `fill_chunk` must not allocate: the binary's counting global allocator
//! (`alloc_count`) checks it.
//!
//! Only allocations of the calling thread are counted, so the test harness's own threads (and
//! the other tests of this binary) do not interfere.

use crate::alloc_count::allocations;
use crate::common;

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
