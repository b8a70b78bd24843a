//! Shortest paths against petgraph's Dijkstra (the oracle) and against a plain reference
//! Dijkstra with the tree rule written out (distances and parents, both queues, ties
//! included), and incremental repair against a full recompute after thousands of random arc
//! cost changes.

mod common;

use allocation::graph::{CsrGraph, EdgeSpec, INF, grid_graph};
use allocation::paths::{Queue, ShortestPaths};
use petgraph::graph::{DiGraph, NodeIndex};
use proptest::prelude::*;

fn oracle(g: &CsrGraph, source: u32) -> Vec<u64> {
    let mut pg = DiGraph::<(), u64>::new();
    let nodes: Vec<NodeIndex> = (0..g.vertex_count()).map(|_| pg.add_node(())).collect();
    for a in 0..g.arc_count() as u32 {
        pg.add_edge(nodes[g.arc_from(a) as usize], nodes[g.arc_to(a) as usize], g.cost(a));
    }
    let d = petgraph::algo::dijkstra(&pg, nodes[source as usize], None, |e| *e.weight());
    (0..g.vertex_count()).map(|v| d.get(&nodes[v]).copied().unwrap_or(INF)).collect()
}

/// The specification, in the plainest form: O(n^2) Dijkstra for the distances, then each
/// vertex's parent is the lowest-index `u` with an arc `u -> v` and `dist[u] + cost == dist[v]`.
fn reference(g: &CsrGraph, source: u32) -> (Vec<u64>, Vec<u32>) {
    let n = g.vertex_count();
    let mut dist = vec![INF; n];
    let mut done = vec![false; n];
    dist[source as usize] = 0;
    while let Some(u) = (0..n).filter(|&v| !done[v] && dist[v] != INF).min_by_key(|&v| dist[v]) {
        done[u] = true;
        for a in g.out_arcs(u as u32) {
            let v = g.arc_to(a) as usize;
            dist[v] = dist[v].min(dist[u] + g.cost(a));
        }
    }
    let mut parent = vec![u32::MAX; n];
    for a in 0..g.arc_count() as u32 {
        let (u, v) = (g.arc_from(a), g.arc_to(a));
        let du = dist[u as usize];
        if v != source && du != INF && du + g.cost(a) == dist[v as usize] {
            parent[v as usize] = parent[v as usize].min(u);
        }
    }
    (dist, parent)
}

/// Random edges over `n` vertices with no spanning path (so some vertices may be unreachable).
fn sparse_graph(n: u32, edges: &[(u32, u32, u64, u64)]) -> CsrGraph {
    let edges: Vec<EdgeSpec> = edges
        .iter()
        .map(|&(a, b, c1, c2)| (a % n, b % n, c1, c2))
        .filter(|&(a, b, ..)| a != b)
        .map(|(a, b, cost_ab, cost_ba)| EdgeSpec { a, b, cost_ab, cost_ba })
        .collect();
    CsrGraph::from_edges(vec![[0.0; 2]; n as usize], &edges).unwrap()
}

fn random_graph(n: u32, extra: &[(u32, u32, u64, u64)]) -> CsrGraph {
    // A spanning path keeps most of it connected; extra edges add alternatives (and, when they
    // land on the same pair twice, parallel arcs).
    let mut edges: Vec<EdgeSpec> =
        (1..n).map(|v| EdgeSpec { a: v - 1, b: v, cost_ab: 7 * v as u64 % 13 + 1, cost_ba: 5 }).collect();
    for &(a, b, c1, c2) in extra {
        let (a, b) = (a % n, b % n);
        if a != b {
            edges.push(EdgeSpec { a, b, cost_ab: c1, cost_ba: c2 });
        }
    }
    CsrGraph::from_edges(vec![[0.0; 2]; n as usize], &edges).unwrap()
}

#[test]
fn agrees_with_petgraph_on_cumberland_from_every_source() {
    let g = common::load_map("cumberland");
    assert_eq!(g.vertex_count(), 40);
    let mut sp = ShortestPaths::new(g.vertex_count());
    let mut path = Vec::new();
    for s in 0..40 {
        sp.compute(&g, s);
        assert_eq!(sp.distances(), oracle(&g, s).as_slice(), "source {s}");
        for t in 0..40 {
            assert!(sp.path_to(t, &mut path));
            let len: u64 = path.windows(2).map(|w| g.cost(g.arc_between(w[0], w[1]).unwrap())).sum();
            assert_eq!(len, sp.dist(t));
            assert_eq!(sp.hops(t), Some(path.len() as u32 - 1));
            assert_eq!(sp.first_hop(t), path.get(1).copied());
        }
    }
}

#[test]
fn agrees_with_petgraph_on_a_grid_and_the_other_maps() {
    for g in [grid_graph(30, 30, 1.0, 3), common::load_map("grid"), common::load_map("example")] {
        let mut sp = ShortestPaths::new(g.vertex_count());
        for s in [0, g.vertex_count() as u32 / 2, g.vertex_count() as u32 - 1] {
            sp.compute(&g, s);
            assert_eq!(sp.distances(), oracle(&g, s).as_slice());
        }
    }
}

#[test]
fn ties_go_to_the_lowest_vertex_index() {
    // Square 0-1-3 and 0-2-3 with equal costs: the path to 3 goes through 1.
    let e = |a, b| EdgeSpec { a, b, cost_ab: 10, cost_ba: 10 };
    let g = CsrGraph::from_edges(vec![[0.0; 2]; 4], &[e(0, 2), e(2, 3), e(0, 1), e(1, 3)]).unwrap();
    let mut sp = ShortestPaths::new(4);
    sp.compute(&g, 0);
    assert_eq!(sp.parent(3), 1);
    // After raising 1->3 the tree switches to 2; lowering it back restores 1.
    let a = g.arc_between(1, 3).unwrap();
    let mut g2 = g.clone();
    let old = g2.set_cost(a, 11);
    sp.update_arc(&g2, a, old);
    assert_eq!((sp.parent(3), sp.dist(3)), (2, 20));
    let old = g2.set_cost(a, 10);
    sp.update_arc(&g2, a, old);
    assert_eq!((sp.parent(3), sp.dist(3)), (1, 20));
}

#[test]
fn incremental_equals_full_on_a_10k_grid_after_2000_changes() {
    use rand::{RngExt, SeedableRng};
    let mut g = grid_graph(100, 100, 1.0, 5);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut inc = ShortestPaths::new(g.vertex_count());
    let mut full = ShortestPaths::new(g.vertex_count());
    inc.compute(&g, 5050);
    for i in 0..2000 {
        let arc = rng.random_range(0..g.arc_count() as u32);
        let factor = if rng.random_bool(0.5) { 0.3 } else { 3.0 };
        let cost = ((g.cost(arc) as f64 * factor) as u64).max(1);
        let old = g.set_cost(arc, cost);
        inc.update_arc(&g, arc, old);
        if i % 100 == 99 {
            full.compute(&g, 5050);
            assert_eq!(inc.distances(), full.distances(), "after {} changes", i + 1);
            assert_eq!(inc.parents(), full.parents(), "after {} changes", i + 1);
        }
    }
    assert_eq!(full.distances(), oracle(&g, 5050).as_slice());
}

/// Cost ranges: 1..4 (ties everywhere, the bucket ring), 10..40 and 1e6..2e6 (the ring, with
/// buckets narrower than the cheapest arc, as on the bench grids) and 1..10^7 (a ratio no ring
/// covers: the heap).
fn cost_range() -> impl Strategy<Value = (u64, u64)> {
    prop_oneof![Just((1u64, 4u64)), Just((10, 40)), Just((1_000_000, 2_000_000)), Just((1, 10_000_000))]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Both queues give the reference's distances and parents, also after cost changes that
    /// loosen the graph's cost bounds.
    #[test]
    fn both_queues_equal_the_reference_with_ties(
        n in 2u32..50,
        (lo, hi) in cost_range(),
        edges in prop::collection::vec((0u32..50, 0u32..50, any::<u64>(), any::<u64>()), 0..120),
        changes in prop::collection::vec((any::<u32>(), any::<u64>()), 0..8),
        source in 0u32..50,
    ) {
        let span = hi - lo + 1;
        let edges: Vec<_> = edges.iter().map(|&(a, b, x, y)| (a, b, lo + x % span, lo + y % span)).collect();
        let mut g = sparse_graph(n, &edges);
        let source = source % n;
        let mut sp = ShortestPaths::new(n as usize);
        for round in 0..=changes.len() {
            let (dist, parent) = reference(&g, source);
            for queue in [Queue::Auto, Queue::Heap] {
                sp.compute_using(&g, source, queue);
                prop_assert_eq!(sp.distances(), dist.as_slice(), "{:?}, round {}", queue, round);
                prop_assert_eq!(sp.parents(), parent.as_slice(), "{:?}, round {}", queue, round);
            }
            if let (Some(&(arc, cost)), true) = (changes.get(round), g.arc_count() > 0) {
                g.set_cost(arc % g.arc_count() as u32, lo + cost % (4 * span));
            }
        }
    }

    #[test]
    fn random_graphs_agree_with_petgraph(
        n in 2u32..40,
        extra in prop::collection::vec((0u32..40, 0u32..40, 1u64..30, 1u64..30), 0..60),
        source in 0u32..40,
    ) {
        let g = random_graph(n, &extra);
        let mut sp = ShortestPaths::new(g.vertex_count());
        sp.compute(&g, source % n);
        let expected = oracle(&g, source % n);
        prop_assert_eq!(sp.distances(), expected.as_slice());
    }

    /// Thousands of random cost changes in total (48 cases x up to 200 changes): after each, the
    /// incrementally repaired distances and tree equal a full recompute bit for bit.
    #[test]
    fn incremental_equals_full_recompute(
        n in 2u32..30,
        extra in prop::collection::vec((0u32..30, 0u32..30, 1u64..20, 1u64..20), 0..40),
        source in 0u32..30,
        changes in prop::collection::vec((any::<u32>(), 1u64..25), 50..200),
    ) {
        let mut g = random_graph(n, &extra);
        let source = source % n;
        let mut inc = ShortestPaths::new(g.vertex_count());
        let mut full = ShortestPaths::new(g.vertex_count());
        inc.compute(&g, source);
        for (arc, cost) in changes {
            let arc = arc % g.arc_count() as u32;
            let old = g.set_cost(arc, cost);
            inc.update_arc(&g, arc, old);
            full.compute(&g, source);
            prop_assert_eq!(inc.distances(), full.distances());
            prop_assert_eq!(inc.parents(), full.parents());
        }
    }
}
