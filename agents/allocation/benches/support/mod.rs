//! The graphs the shortest-path benchmarks run on, shared by `core` and `sp_count`.

use std::path::PathBuf;

use allocation::graph::{CsrGraph, grid_graph};
use petgraph::graph::{DiGraph, NodeIndex};

pub fn cumberland() -> CsrGraph {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let p = [root.join("../../scenario/maps"), root.join("../../../shared/maps")]
        .into_iter()
        .map(|b| b.join("cumberland/cumberland.graph"))
        .find(|p| p.exists())
        .expect("cumberland.graph under scenario/maps or ../shared/maps");
    CsrGraph::from_patrol_graph(&scenario::graph::load(&p).expect("cumberland parses"))
}

pub fn graphs() -> Vec<(&'static str, CsrGraph)> {
    vec![
        ("cumberland", cumberland()),
        ("grid_1k", grid_graph(32, 32, 1.0, 1)),
        ("grid_10k", grid_graph(100, 100, 1.0, 2)),
        ("grid_100k", grid_graph(316, 316, 1.0, 3)),
    ]
}

pub fn to_petgraph(g: &CsrGraph) -> (DiGraph<(), u64>, Vec<NodeIndex>) {
    let mut pg = DiGraph::<(), u64>::with_capacity(g.vertex_count(), g.arc_count());
    let nodes: Vec<NodeIndex> = (0..g.vertex_count()).map(|_| pg.add_node(())).collect();
    for a in 0..g.arc_count() as u32 {
        pg.add_edge(nodes[g.arc_from(a) as usize], nodes[g.arc_to(a) as usize], g.cost(a));
    }
    (pg, nodes)
}
