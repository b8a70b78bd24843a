//! The shortest-path workspace allocates nothing once it has run one query on a graph: full
//! computes from every other source (bucket ring and heap) and incremental repairs, counted
//! by a global allocator. Alone in its binary, because the count is process-wide.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use allocation::graph::grid_graph;
use allocation::paths::{Queue, ShortestPaths};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the measuring test's thread counts: the test harness's own thread may allocate at any
    // moment (its bookkeeping after spawning the test), which a loaded machine moves into the
    // measured stretch. Const-initialised and without a destructor, so reading it never allocates.
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count_allocation() {
    if COUNTED.try_with(std::cell::Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Count this thread's allocations from now on.
fn count_this_thread() {
    COUNTED.with(|c| c.set(true));
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_allocation();
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_allocation();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn queries_after_the_first_allocate_nothing() {
    count_this_thread();
    for mut g in [common::load_map("cumberland"), grid_graph(40, 40, 1.0, 4)] {
        let n = g.vertex_count() as u32;
        let mut sp = ShortestPaths::new(n as usize);
        sp.compute(&g, 0);
        let arcs: Vec<u32> = (0..g.arc_count() as u32).step_by(7).collect();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for s in 1..n {
            sp.compute(&g, s);
            sp.compute_using(&g, s, Queue::Heap);
        }
        for &a in &arcs {
            let base = g.cost(a);
            let old = g.set_cost(a, base * 3);
            sp.update_arc(&g, a, old);
            let old = g.set_cost(a, base);
            sp.update_arc(&g, a, old);
        }
        let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(
            allocated,
            0,
            "{allocated} allocations in {} queries and {} repairs",
            2 * (n - 1),
            2 * arcs.len()
        );
    }
}
