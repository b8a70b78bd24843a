//! Which patrol-graph arcs can be followed in a straight line by a disc of a given radius
//! (walking people and the scripted test driver walk the graph this way).

use scenario::graph::PatrolGraph;
use scenario::map::OccupancyMap;

/// True when a disc of `radius` can slide from `a` to `b` without touching a blocked cell
/// (checked every quarter cell).
pub fn segment_is_clear(map: &OccupancyMap, a: [f64; 2], b: [f64; 2], radius: f64) -> bool {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = (len / (map.resolution * 0.25)).ceil().max(1.0) as usize;
    (0..=steps).all(|k| {
        let t = k as f64 / steps as f64;
        map.disc_is_free(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, radius)
    })
}

/// For every vertex, its neighbours reachable along a clear straight segment, in listed order.
pub fn straight_arcs(graph: &PatrolGraph, map: &OccupancyMap, radius: f64) -> Vec<Vec<u32>> {
    graph
        .vertices
        .iter()
        .map(|v| {
            v.arcs
                .iter()
                .filter(|a| {
                    segment_is_clear(map, v.position_m, graph.vertices[a.to as usize].position_m, radius)
                })
                .map(|a| a.to)
                .collect()
        })
        .collect()
}
