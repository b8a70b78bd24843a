//! `world --validate FILE`: check a scenario (.toml), patrol graph (.graph), map (.yaml, or a
//! bare .pgm image) or robot description (.urdf) without running anything.

use std::path::Path;

use scenario::{graph, map, robot, spec};

/// Validate `path` by its extension; `Ok` carries a one-line summary, `Err` the error message
/// (which names the file and the line or field).
pub fn validate(path: &Path) -> Result<String, String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "toml" => spec::load(path).map_err(|e| e.to_string()).map(|s| {
            format!(
                "{}: scenario '{}' is valid: {} robots, {} targets, {} moving walls, {} people, {}",
                path.display(),
                s.name,
                s.robots.len(),
                s.graph.vertex_count(),
                s.walls.len(),
                s.people.count,
                s.duration
            )
        }),
        "graph" => graph::load(path).map_err(|e| e.to_string()).map(|g| {
            format!(
                "{}: patrol graph is valid: {} vertices, {} undirected edges",
                path.display(),
                g.vertex_count(),
                g.undirected_edges().len()
            )
        }),
        "yaml" | "yml" => map::load(path).map_err(|e| e.to_string()).map(|m| {
            format!(
                "{}: map is valid: {} x {} cells at {} m",
                path.display(),
                m.width,
                m.height,
                m.resolution
            )
        }),
        "pgm" => map::load_pgm(path).map_err(|e| e.to_string()).map(|i| {
            format!(
                "{}: image is valid: {} x {} px, max grey {}",
                path.display(),
                i.width,
                i.height,
                i.maxval
            )
        }),
        "urdf" => robot::load(path).map_err(|e| e.to_string()).map(|r| {
            format!(
                "{}: robot '{}' is valid: mass {} kg, footprint radius {} m",
                path.display(),
                r.name,
                r.mass_kg,
                r.radius_m
            )
        }),
        _ => Err(format!(
            "{}: cannot tell what this file is from its extension (expected .toml, .graph, .yaml, .pgm or .urdf)",
            path.display()
        )),
    }
}
