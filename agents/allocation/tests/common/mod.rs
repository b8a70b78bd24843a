//! Helpers shared by the integration tests: locating the shipped maps.
#![allow(dead_code)]

use std::path::PathBuf;

use allocation::graph::CsrGraph;

/// Path of a map's `.graph` file: the project's copy under scenario/maps if present, else the
/// read-only shared copy next to the repository.
pub fn map_path(name: &str) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let file = format!("{name}/{name}.graph");
    for base in [root.join("../../scenario/maps"), root.join("../../../shared/maps")] {
        let p = base.join(&file);
        if p.exists() {
            return p;
        }
    }
    panic!("map {name} not found under scenario/maps or ../shared/maps");
}

pub fn load_map(name: &str) -> CsrGraph {
    let g = scenario::graph::load(&map_path(name)).unwrap();
    CsrGraph::from_patrol_graph(&g)
}
