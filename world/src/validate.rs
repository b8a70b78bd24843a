//! `world --validate FILE`: check a scenario (.toml), patrol graph (.graph), map (.yaml, or a
//! bare .pgm image) or robot description (.urdf) without running anything. A scenario gets the
//! checks of a run of its own team for its own duration ([`scenario::check`]); a graph on its
//! own, the graph's ([`scenario::check::check_graph`]: strong connectivity, coincident vertices).

use std::path::Path;

use bus::wire::MAX_TEAM;
use scenario::check::{self, RunPlan};
use scenario::{graph, map, robot, spec};

/// A valid file: a one-line summary, and warnings worth reading.
#[derive(Clone, Debug, PartialEq)]
pub struct Validated {
    pub summary: String,
    pub warnings: Vec<String>,
}

/// Validate `path` by its extension; `Err` carries the error message (which names the file and
/// the line or field).
pub fn validate(path: &Path) -> Result<Validated, String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let plain = |summary: String| Validated { summary, warnings: Vec::new() };
    match ext.as_str() {
        "toml" => {
            let s = spec::load(path).map_err(|e| e.to_string())?;
            let teams = [s.robots.len()];
            let plan = RunPlan {
                teams: &teams,
                teams_from: "robots",
                max_team: MAX_TEAM,
                duration: s.duration,
                duration_from: "duration",
            };
            let checked = check::check(&s, &plan).map_err(|e| e.to_string())?;
            let summary = format!(
                "{}: scenario '{}' is valid: {} robots, {} targets, {} moving walls, {} people, {}, visits counted: {}",
                path.display(),
                s.name,
                s.robots.len(),
                s.graph.vertex_count(),
                s.walls.len(),
                s.people.count,
                s.duration,
                s.monitor.visits.name()
            );
            Ok(Validated { summary, warnings: checked.warnings })
        }
        "graph" => {
            let g = graph::load(path).map_err(|e| e.to_string())?;
            let warnings = check::check_graph(&g, path).map_err(|e| e.to_string())?;
            let summary = format!(
                "{}: patrol graph is valid: {} vertices, {} undirected edges",
                path.display(),
                g.vertex_count(),
                g.undirected_edges().len()
            );
            Ok(Validated { summary, warnings })
        }
        "yaml" | "yml" => map::load(path).map_err(|e| e.to_string()).map(|m| {
            plain(format!(
                "{}: map is valid: {} x {} cells at {} m",
                path.display(),
                m.width,
                m.height,
                m.resolution
            ))
        }),
        "pgm" => map::load_pgm(path).map_err(|e| e.to_string()).map(|i| {
            plain(format!(
                "{}: image is valid: {} x {} px, max grey {}",
                path.display(),
                i.width,
                i.height,
                i.maxval
            ))
        }),
        "urdf" => robot::load(path).map_err(|e| e.to_string()).map(|r| {
            plain(format!(
                "{}: robot '{}' is valid: mass {} kg, footprint radius {} m",
                path.display(),
                r.name,
                r.mass_kg,
                r.radius_m
            ))
        }),
        _ => Err(format!(
            "{}: cannot tell what this file is from its extension (expected .toml, .graph, .yaml, .pgm or .urdf)",
            path.display()
        )),
    }
}
