//! The shortest-path workspace allocates nothing once it has run one query on a graph: full
//! computes from every other source (bucket ring and heap) and incremental repairs, counted
//! by a global allocator. Alone in its binary, because the count is process-wide.

mod common;

use allocation::graph::grid_graph;
use allocation::paths::{Queue, ShortestPaths};
use test_support::{CountingAllocator, allocations, count_this_thread};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn queries_after_the_first_allocate_nothing() {
    count_this_thread();
    for mut g in [common::load_map("cumberland"), grid_graph(40, 40, 1.0, 4)] {
        let n = g.vertex_count() as u32;
        let mut sp = ShortestPaths::new(n as usize);
        sp.compute(&g, 0);
        let arcs: Vec<u32> = (0..g.arc_count() as u32).step_by(7).collect();
        let before = allocations();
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
        let allocated = allocations() - before;
        assert_eq!(
            allocated,
            0,
            "{allocated} allocations in {} queries and {} repairs",
            2 * (n - 1),
            2 * arcs.len()
        );
    }
}
