//! The batch path allocates nothing per ping beyond its outputs: counted
//! with a counting global allocator, 10x the pings may add only the
//! amortised growth of the output vectors.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use _core::echo::processor::{EchoProcessor, Mode, Params};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn pings(rows: usize) -> Vec<u8> {
    let mut data = vec![1u8; rows * 500];
    for r in 0..rows {
        let row = &mut data[r * 500..(r + 1) * 500];
        for (i, v) in row.iter_mut().enumerate().take(20) {
            *v = 40 - i as u8;
        }
        let b = 100 + (r * 7) % 200;
        row[b..b + 8].fill(127);
        row[(r * 13) % 480 + 10] = 60;
    }
    data
}

fn count(p: &EchoProcessor, data: &[u8]) -> usize {
    let before = ALLOCS.load(Ordering::Relaxed);
    let out = p.process_batch(data, 1).unwrap();
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(out.index.len(), data.len() / 500);
    after - before
}

#[test]
fn batch_allocations_do_not_grow_with_pings() {
    for mode in [Mode::Robust, Mode::Seed] {
        let p = EchoProcessor::new(Params::defaults(mode), 10.0, 500).unwrap();
        let small = count(&p, &pings(200));
        let large = count(&p, &pings(2000));
        // Output vectors grow by doubling: a handful more reallocations, not 1800.
        assert!(
            large <= small + 40,
            "{mode:?}: {small} allocations for 200 pings, {large} for 2000"
        );
    }
}
