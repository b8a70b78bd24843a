//! The patrol graph file format (`.graph`) of the ROS patrolling simulator.
//!
//! Format (see shared/maps/SOURCES.md): whitespace-separated tokens; a header of vertex count N,
//! image width and height (px), resolution (m/px) and optionally offset x, offset y (m); then for
//! each vertex in id order: id, x (px), y (px), neighbour count k, and k triples of neighbour id,
//! compass direction, integer edge cost (path length in pixels).
//!
//! A vertex's metric position is `px * resolution + offset`, the patrolling simulator's
//! formula (getgraph.cpp); pixel coordinates may be negative (with an offset, or a map whose
//! origin is not its lower-left corner), so whether a vertex lies on the map is decided from its
//! metric position, against the map (`spec`), not from its pixels against the header's image size.
//!
//! Parsing validates the file's structure and reports problems with the file and line; whether
//! the graph is strongly connected and which vertices coincide are asked separately
//! ([`PatrolGraph::unreachable_pair`], [`PatrolGraph::coincident_pairs`]) because the simulator
//! reads such graphs (they are judged by `scenario::check`).

use std::path::Path;

use crate::error::ScenarioError;

/// One of the eight compass directions a neighbour is listed under (informational only).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Compass {
    N,
    NE,
    E,
    SE,
    S,
    SW,
    W,
    NW,
}

impl Compass {
    fn parse(token: &str) -> Option<Self> {
        Some(match token {
            "N" => Compass::N,
            "NE" => Compass::NE,
            "E" => Compass::E,
            "SE" => Compass::SE,
            "S" => Compass::S,
            "SW" => Compass::SW,
            "W" => Compass::W,
            "NW" => Compass::NW,
            _ => return None,
        })
    }
}

/// A directed arc as listed in the file: from the vertex that lists it to `to`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ListedArc {
    pub to: u32,
    pub direction: Compass,
    /// Path length in image pixels, as written in the file.
    pub cost_px: u32,
}

/// A vertex of the patrol graph.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphVertex {
    pub id: u32,
    /// Position in image pixels as written (y from the bottom of the image).
    pub x_px: f64,
    pub y_px: f64,
    /// Position in metres in the map frame: `px * resolution + offset`. The simulator computes
    /// it in 32-bit floats; we keep 64 bits (the two differ by less than a micrometre).
    pub position_m: [f64; 2],
    pub arcs: Vec<ListedArc>,
    /// 1-based line of the vertex's id in the file (for messages about the vertex).
    pub line: usize,
}

/// A parsed and validated patrol graph.
#[derive(Clone, Debug, PartialEq)]
pub struct PatrolGraph {
    pub width_px: u32,
    pub height_px: u32,
    /// Metres per pixel.
    pub resolution: f64,
    pub offset_m: [f64; 2],
    pub vertices: Vec<GraphVertex>,
}

/// An undirected edge: the pair of arcs between two vertices, `a < b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UndirectedEdge {
    pub a: u32,
    pub b: u32,
    /// Cost of the arc a -> b, in pixels.
    pub cost_ab_px: u32,
    /// Cost of the arc b -> a, in pixels (can differ from `cost_ab_px`).
    pub cost_ba_px: u32,
}

impl PatrolGraph {
    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }

    /// Cost of one pixel of edge length, in metres.
    pub fn metres_per_cost_unit(&self) -> f64 {
        self.resolution
    }

    /// A pair `(from, to)` such that `to` cannot be reached from `from` along the listed arcs,
    /// or `None` when the graph is strongly connected. Arcs are followed in the direction they
    /// are listed, as the simulator's path search does. The pair found first is reported: a vertex
    /// that vertex 0 cannot reach (lowest id), else the lowest vertex that cannot reach 0.
    pub fn unreachable_pair(&self) -> Option<(u32, u32)> {
        let n = self.vertices.len();
        let mut backward: Vec<Vec<u32>> = vec![Vec::new(); n];
        for v in &self.vertices {
            for a in &v.arcs {
                backward[a.to as usize].push(v.id);
            }
        }
        let forward: Vec<Vec<u32>> =
            self.vertices.iter().map(|v| v.arcs.iter().map(|a| a.to).collect()).collect();
        if let Some(v) = first_unreached(&forward) {
            return Some((0, v));
        }
        first_unreached(&backward).map(|v| (v, 0))
    }

    /// Pairs `(a, b)`, `a < b`, of vertices at the same metric position (within a micrometre),
    /// sorted. The simulator accepts them (each is its own target).
    pub fn coincident_pairs(&self) -> Vec<(u32, u32)> {
        let mut order: Vec<&GraphVertex> = self.vertices.iter().collect();
        order.sort_by(|p, q| {
            p.position_m[0].total_cmp(&q.position_m[0]).then(p.position_m[1].total_cmp(&q.position_m[1]))
        });
        let mut pairs = Vec::new();
        for (i, a) in order.iter().enumerate() {
            for b in &order[i + 1..] {
                if b.position_m[0] - a.position_m[0] > COINCIDENT_M {
                    break;
                }
                if (b.position_m[1] - a.position_m[1]).abs() <= COINCIDENT_M {
                    pairs.push((a.id.min(b.id), a.id.max(b.id)));
                }
            }
        }
        pairs.sort_unstable();
        pairs
    }

    /// The distinct undirected edges, each once (duplicated listings of the same arc are merged:
    /// the first listing wins). Sorted by (a, b).
    pub fn undirected_edges(&self) -> Vec<UndirectedEdge> {
        let mut edges: Vec<UndirectedEdge> = Vec::new();
        for v in &self.vertices {
            for arc in &v.arcs {
                let (a, b) = (v.id.min(arc.to), v.id.max(arc.to));
                if edges.iter().any(|e| e.a == a && e.b == b) {
                    continue;
                }
                let forward = arc.cost_px;
                let back = self.vertices[arc.to as usize]
                    .arcs
                    .iter()
                    .find(|r| r.to == v.id)
                    .map_or(forward, |r| r.cost_px);
                let (cost_ab_px, cost_ba_px) = if v.id == a { (forward, back) } else { (back, forward) };
                edges.push(UndirectedEdge { a, b, cost_ab_px, cost_ba_px });
            }
        }
        edges.sort_by_key(|e| (e.a, e.b));
        edges
    }
}

/// Two vertices closer than this (m) are at the same position.
const COINCIDENT_M: f64 = 1e-6;

/// The lowest vertex not reachable from vertex 0 over `adjacency` (breadth first), if any.
fn first_unreached(adjacency: &[Vec<u32>]) -> Option<u32> {
    let mut seen = vec![false; adjacency.len()];
    let mut queue = std::collections::VecDeque::from([0u32]);
    seen[0] = true;
    while let Some(v) = queue.pop_front() {
        for &w in &adjacency[v as usize] {
            if !std::mem::replace(&mut seen[w as usize], true) {
                queue.push_back(w);
            }
        }
    }
    seen.iter().position(|s| !s).map(|v| v as u32)
}

/// Read and parse a `.graph` file.
pub fn load(path: &Path) -> Result<PatrolGraph, ScenarioError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ScenarioError::at(path, 0, format!("cannot read patrol graph: {e}")))?;
    parse(&text, path)
}

struct Tokens<'a> {
    items: Vec<(usize, &'a str)>,
    next: usize,
    file: &'a Path,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str, file: &'a Path) -> Self {
        let items = text
            .lines()
            .enumerate()
            .flat_map(|(i, line)| line.split_whitespace().map(move |t| (i + 1, t)))
            .collect();
        Tokens { items, next: 0, file }
    }

    fn last_line(&self) -> usize {
        self.items.last().map_or(1, |(l, _)| *l)
    }

    fn error(&self, line: usize, message: String) -> ScenarioError {
        ScenarioError::at(self.file, line, message)
    }

    fn peek_line(&self) -> usize {
        self.items.get(self.next).map_or(self.last_line(), |(l, _)| *l)
    }

    fn next_token(&mut self, what: &str) -> Result<(usize, &'a str), ScenarioError> {
        match self.items.get(self.next) {
            Some(&t) => {
                self.next += 1;
                Ok(t)
            }
            None => Err(self.error(self.last_line(), format!("file ends where {what} was expected"))),
        }
    }

    fn integer(&mut self, what: &str) -> Result<(usize, u64), ScenarioError> {
        let (line, tok) = self.next_token(what)?;
        tok.parse::<u64>()
            .map(|v| (line, v))
            .map_err(|_| self.error(line, format!("{what}: expected a non-negative integer, found '{tok}'")))
    }

    fn real(&mut self, what: &str) -> Result<(usize, f64), ScenarioError> {
        let (line, tok) = self.next_token(what)?;
        match tok.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok((line, v)),
            _ => Err(self.error(line, format!("{what}: expected a number, found '{tok}'"))),
        }
    }

    fn at_end(&self) -> bool {
        self.next >= self.items.len()
    }
}

/// Parse the text of a `.graph` file; `file` names it in error messages.
pub fn parse(text: &str, file: &Path) -> Result<PatrolGraph, ScenarioError> {
    let mut t = Tokens::new(text, file);
    if t.at_end() {
        return Err(t.error(0, "empty patrol graph file".into()));
    }
    let (line, n) = t.integer("vertex count")?;
    if n == 0 {
        return Err(t.error(line, "vertex count must be at least 1".into()));
    }
    if n > u32::MAX as u64 / 2 {
        return Err(t.error(line, format!("vertex count {n} is too large")));
    }
    let (line, width) = t.integer("image width")?;
    let (_, height) = t.integer("image height")?;
    if width == 0 || height == 0 || width > u32::MAX as u64 || height > u32::MAX as u64 {
        return Err(t.error(line, format!("image size {width} x {height} px is not valid")));
    }
    let (line, resolution) = t.real("resolution")?;
    if resolution <= 0.0 {
        return Err(t.error(line, format!("resolution must be positive, found {resolution}")));
    }
    // Some older files stop the header after the resolution (offsets 0). Try the long header
    // first and fall back to the short one if the vertex records then do not parse.
    let after_resolution = t.next;
    let long = (|| {
        let (_, ox) = t.real("offset x")?;
        let (_, oy) = t.real("offset y")?;
        let vertices = parse_vertices(&mut t, n as usize)?;
        Ok::<_, ScenarioError>(([ox, oy], vertices))
    })();
    let (offset_m, vertices) = match long {
        Ok(v) if t.at_end() => v,
        Ok(_) => {
            return Err(t.error(t.peek_line(), format!("unexpected data after the {n} vertex records")));
        }
        Err(long_error) => {
            t.next = after_resolution;
            match parse_vertices(&mut t, n as usize) {
                Ok(v) if t.at_end() => ([0.0, 0.0], v),
                _ => return Err(long_error),
            }
        }
    };
    validate(&vertices, file)?;
    Ok(PatrolGraph {
        width_px: width as u32,
        height_px: height as u32,
        resolution,
        offset_m,
        vertices: vertices.into_iter().map(|r| r.into_vertex(resolution, offset_m)).collect(),
    })
}

struct VertexRecord {
    id: u32,
    x: f64,
    y: f64,
    arcs: Vec<ListedArc>,
    /// Line of the vertex id and of each arc, for validation messages.
    line: usize,
    arc_lines: Vec<usize>,
}

impl VertexRecord {
    fn into_vertex(self, resolution: f64, offset: [f64; 2]) -> GraphVertex {
        GraphVertex {
            id: self.id,
            x_px: self.x,
            y_px: self.y,
            position_m: [self.x * resolution + offset[0], self.y * resolution + offset[1]],
            arcs: self.arcs,
            line: self.line,
        }
    }
}

fn parse_vertices(t: &mut Tokens<'_>, n: usize) -> Result<Vec<VertexRecord>, ScenarioError> {
    let mut out = Vec::with_capacity(n);
    for expected in 0..n {
        let (line, id) = t.integer("vertex id")?;
        if id != expected as u64 {
            return Err(t.error(
                line,
                format!("vertex records must be in id order: expected vertex {expected}, found {id}"),
            ));
        }
        let (_, x) = t.real("vertex x")?;
        let (_, y) = t.real("vertex y")?;
        let (kline, k) = t.integer("neighbour count")?;
        // Choice: any degree. The reference simulator holds 8 neighbours a vertex (its
        // compass), so a graph made for it never lists more; one made for us may. A count above
        // the vertex count is a broken file (and would size the buffers below).
        if k > n as u64 {
            return Err(
                t.error(kline, format!("vertex {id} lists {k} neighbours, but the graph has {n} vertices"))
            );
        }
        let mut arcs = Vec::with_capacity(k as usize);
        let mut arc_lines = Vec::with_capacity(k as usize);
        for _ in 0..k {
            let (aline, to) = t.integer("neighbour id")?;
            let (dline, dir) = t.next_token("compass direction")?;
            let direction = Compass::parse(dir).ok_or_else(|| {
                t.error(
                    dline,
                    format!(
                        "vertex {id}: '{dir}' is not a compass direction (N, NE, E, SE, S, SW, W, NW); \
                         is the neighbour count {k} right?"
                    ),
                )
            })?;
            let (cline, cost) = t.integer("edge cost")?;
            if cost > u32::MAX as u64 {
                return Err(t.error(cline, format!("edge cost {cost} is too large")));
            }
            if to > u32::MAX as u64 {
                return Err(t.error(aline, format!("neighbour id {to} is too large")));
            }
            arcs.push(ListedArc { to: to as u32, direction, cost_px: cost as u32 });
            arc_lines.push(aline);
        }
        out.push(VertexRecord { id: id as u32, x, y, arcs, line, arc_lines });
    }
    Ok(out)
}

fn validate(records: &[VertexRecord], file: &Path) -> Result<(), ScenarioError> {
    let err = |line: usize, message: String| ScenarioError::at(file, line, message);
    let n = records.len();
    for v in records {
        for (arc, &line) in v.arcs.iter().zip(&v.arc_lines) {
            if arc.to as usize >= n {
                return Err(err(
                    line,
                    format!(
                        "vertex {} lists neighbour {}, but the graph has vertices 0..{}",
                        v.id,
                        arc.to,
                        n - 1
                    ),
                ));
            }
            if arc.to == v.id {
                return Err(err(line, format!("vertex {} lists itself as a neighbour", v.id)));
            }
            if arc.cost_px == 0 {
                return Err(err(
                    line,
                    format!("edge {} -> {} has cost 0; costs must be positive", v.id, arc.to),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<PatrolGraph, ScenarioError> {
        parse(text, Path::new("t.graph"))
    }

    const TRIANGLE: &str = "3\n100\n100\n0.5\n1\n2\n\n0\n10\n10\n2\n1\nE\n20\n2\nN\n30\n\n1\n30\n10\n1\n0\nW\n20\n\n2\n10\n40\n1\n0\nS\n31\n";

    #[test]
    fn parses_a_small_graph_with_offsets() {
        let g = p(TRIANGLE).unwrap();
        assert_eq!(g.vertex_count(), 3);
        assert_eq!(g.offset_m, [1.0, 2.0]);
        assert_eq!(g.vertices[1].position_m, [16.0, 7.0]);
        assert_eq!(g.vertices[0].arcs[1], ListedArc { to: 2, direction: Compass::N, cost_px: 30 });
        let edges = g.undirected_edges();
        assert_eq!(edges.len(), 2);
        assert_eq!(edges[1], UndirectedEdge { a: 0, b: 2, cost_ab_px: 30, cost_ba_px: 31 });
    }

    #[test]
    fn short_header_without_offsets() {
        let g = p("2 10 10 1.0\n0 1 1 1 1 E 5\n1 6 1 1 0 W 5\n").unwrap();
        assert_eq!(g.offset_m, [0.0, 0.0]);
        assert_eq!(g.vertices[1].position_m, [6.0, 1.0]);
    }

    #[test]
    fn unknown_neighbour_names_the_line() {
        let e = p("2 10 10 1.0 0 0\n0 1 1 1 7 E 5\n1 6 1 1 0 W 5\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.message.contains("neighbour 7"), "{e}");
    }

    #[test]
    fn neighbour_count_mismatch_is_reported() {
        // vertex 0 claims 2 neighbours but lists one: the next vertex id is read as a neighbour
        // and its x coordinate as a direction.
        let e = p("2 10 10 1.0 0 0\n0 1 1 2 1 E 5\n1 6 1 1 0 W 5\n").unwrap_err();
        assert!(e.message.contains("compass direction"), "{e}");
        assert_eq!(e.line, 3);
    }

    #[test]
    fn a_vertex_may_have_more_neighbours_than_the_compass_has_directions() {
        // A hub joined to 11 leaves (the reference simulator holds 8 per vertex; we hold any).
        let leaves = 11;
        let mut text = format!("{} 100 100 1.0 0 0\n0 50 50 {leaves}", leaves + 1);
        for j in 1..=leaves {
            text += &format!(" {j} N 5");
        }
        for j in 1..=leaves {
            text += &format!("\n{j} {} 10 1 0 S 5", j * 5);
        }
        let g = p(&text).unwrap();
        assert_eq!(g.vertices[0].arcs.len(), leaves);
        assert_eq!(g.undirected_edges().len(), leaves);
        // A count no vertex could have is a broken file, named with its line.
        let e = p("2 10 10 1.0 0 0\n0 1 1 99999999999 1 E 5\n1 6 1 1 0 W 5\n").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.message.contains("lists 99999999999 neighbours, but the graph has 2 vertices"), "{e}");
    }

    /// The header of the simulator's move_base_arena map (215 x 210 px at 0.05 m) with vertices
    /// at negative pixel coordinates, as that map has; two of them coincide, as there.
    const NEGATIVE_PX: &str = "3\n215\n210\n0.05\n0.0\n0.0\n\n0\n-80\n80\n1\n1\nE\n60\n\n\
1\n-80\n-20\n2\n0\nW\n60\n2\nE\n100\n\n2\n-80\n80\n1\n1\nW\n100\n";

    #[test]
    fn negative_pixel_coordinates_are_positions_not_errors() {
        let g = p(NEGATIVE_PX).unwrap();
        assert_eq!(g.vertices[0].position_m, [-80.0 * 0.05, 80.0 * 0.05]);
        assert_eq!(g.vertices[1].position_m, [-4.0, -1.0]);
        assert_eq!((g.vertices[1].line, g.vertices[2].line), (16, 27));
        let shifted = p(&NEGATIVE_PX.replace("0.0\n0.0\n", "1.5\n-2.0\n")).unwrap();
        assert_eq!(shifted.vertices[1].position_m, [-80.0 * 0.05 + 1.5, -20.0 * 0.05 - 2.0]);
    }

    #[test]
    fn coincident_vertices_are_found() {
        assert_eq!(p(NEGATIVE_PX).unwrap().coincident_pairs(), vec![(0, 2)]);
        assert_eq!(p(TRIANGLE).unwrap().coincident_pairs(), vec![]);
    }

    #[test]
    fn unreachable_pairs_follow_the_listed_arcs() {
        assert_eq!(p(TRIANGLE).unwrap().unreachable_pair(), None);
        // 0 <-> 1 and 2 -> 1 only: 2 cannot be reached from 0
        let one_way = "3 100 100 1.0 0 0\n0 1 1 1 1 E 5\n1 6 1 1 0 W 5\n2 9 9 1 1 S 5\n";
        assert_eq!(p(one_way).unwrap().unreachable_pair(), Some((0, 2)));
        // 0 -> 1 -> 2 -> 1: everything is reachable from 0, but nothing leads back to 0
        let no_way_back = "3 100 100 1.0 0 0\n0 1 1 1 1 E 5\n1 6 1 1 2 E 5\n2 9 9 1 1 W 5\n";
        assert_eq!(p(no_way_back).unwrap().unreachable_pair(), Some((1, 0)));
        // two islands
        let islands = "4 100 100 1.0 0 0\n0 1 1 1 1 E 5\n1 6 1 1 0 W 5\n2 9 9 1 3 E 5\n3 19 9 1 2 W 5\n";
        assert_eq!(p(islands).unwrap().unreachable_pair(), Some((0, 2)));
    }

    #[test]
    fn truncated_file_is_reported() {
        let e = p("2 10 10 1.0 0 0\n0 1 1 1 1 E 5\n1 6").unwrap_err();
        assert!(e.message.contains("file ends"), "{e}");
        assert!(e.to_string().starts_with("t.graph:3:"), "{e}");
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for text in ["", "x", "3 a", "1 10 10 -1", "0 1 1 1", "1 10 10 1 0 0 0 1 1 9 1 N 1"] {
            assert!(p(text).is_err(), "{text:?} should fail");
        }
    }

    #[test]
    fn shipped_maps_parse() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps");
        if !root.exists() {
            return; // shared/ is optional; the copies shipped in the project are tested elsewhere
        }
        for (name, n, edges) in [("cumberland", 40, 44), ("grid", 25, 40), ("example", 29, 34)] {
            let g = load(&root.join(name).join(format!("{name}.graph"))).unwrap();
            assert_eq!(g.vertex_count(), n, "{name}");
            assert_eq!(g.undirected_edges().len(), edges, "{name}");
        }
    }
}
