//! Compact patrol graph in CSR form, with fixed-point arc costs.
//!
//! Costs are integer micrometres of path length ([`Cost`]). Integers make a full Dijkstra and an
//! incremental update produce bit-identical distances, so two agents holding the same arc costs
//! never disagree on a tie. Every undirected edge of the `.graph` file becomes two directed arcs
//! (the file may give the two directions different costs); `edge_arcs` maps an edge id to both.
//! The graph also remembers the length of one `.graph` cost unit, because the baselines weigh
//! path costs in the file's own units (docs/baselines.md, "Units").

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::graph::PatrolGraph;

/// Arc cost: path length in micrometres.
pub type Cost = u64;
/// Cost of "no path".
pub const INF: Cost = Cost::MAX;
/// Index of a directed arc in the CSR arrays.
pub type ArcId = u32;
/// Marker for "no vertex" / "no arc".
pub const NONE: u32 = u32::MAX;

/// Convert metres to the fixed-point cost unit (rounded; at least 1 so costs stay positive).
pub fn metres_to_cost(m: f64) -> Cost {
    if !m.is_finite() || m <= 0.0 {
        return 1;
    }
    ((m * 1e6).round() as Cost).max(1)
}

/// Convert a fixed-point cost back to metres.
pub fn cost_to_metres(c: Cost) -> f64 {
    c as f64 * 1e-6
}

/// A directed graph in compressed sparse row form (out-arcs and in-arcs), arc costs mutable in O(1).
#[derive(Clone, Debug)]
pub struct CsrGraph {
    out_start: Vec<u32>,
    arc_to: Vec<u32>,
    arc_from: Vec<u32>,
    cost: Vec<Cost>,
    in_start: Vec<u32>,
    in_arcs: Vec<ArcId>,
    edge_arcs: Vec<[ArcId; 2]>,
    positions: Vec<[f64; 2]>,
    /// Micrometres per `.graph` cost unit (1e6: the unit is the metre).
    unit_micros: f64,
    /// Bounds on every arc cost: exact when built, widened (never narrowed) by `set_cost`, so
    /// they stay true bounds at O(1) per change. Dijkstra picks its queue from them.
    min_cost: Cost,
    max_cost: Cost,
}

/// One undirected edge given to [`CsrGraph::from_edges`]: `a -> b` costs `cost_ab`, `b -> a` costs `cost_ba`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdgeSpec {
    pub a: u32,
    pub b: u32,
    pub cost_ab: Cost,
    pub cost_ba: Cost,
}

/// Why a graph could not be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum GraphBuildError {
    /// An edge names a vertex outside `0..n`.
    VertexOutOfRange { edge: usize, vertex: u32, vertex_count: usize },
    /// An edge joins a vertex to itself.
    SelfLoop { edge: usize, vertex: u32 },
    /// More vertices than the u32 index space allows.
    TooLarge,
}

impl std::fmt::Display for GraphBuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GraphBuildError::VertexOutOfRange { edge, vertex, vertex_count } => {
                write!(f, "edge {edge} names vertex {vertex}, but the graph has {vertex_count} vertices")
            }
            GraphBuildError::SelfLoop { edge, vertex } => {
                write!(f, "edge {edge} joins vertex {vertex} to itself")
            }
            GraphBuildError::TooLarge => write!(f, "graph too large for 32-bit vertex indices"),
        }
    }
}

impl std::error::Error for GraphBuildError {}

impl CsrGraph {
    /// Build from vertex positions (metres) and undirected edges. Arcs are ordered by (from, to),
    /// so arc ids do not depend on the order edges are given in.
    pub fn from_edges(positions: Vec<[f64; 2]>, edges: &[EdgeSpec]) -> Result<Self, GraphBuildError> {
        let n = positions.len();
        if n >= NONE as usize || edges.len() * 2 >= NONE as usize {
            return Err(GraphBuildError::TooLarge);
        }
        let mut arcs: Vec<(u32, u32, Cost, u32)> = Vec::with_capacity(edges.len() * 2);
        for (i, e) in edges.iter().enumerate() {
            for v in [e.a, e.b] {
                if v as usize >= n {
                    return Err(GraphBuildError::VertexOutOfRange { edge: i, vertex: v, vertex_count: n });
                }
            }
            if e.a == e.b {
                return Err(GraphBuildError::SelfLoop { edge: i, vertex: e.a });
            }
            arcs.push((e.a, e.b, e.cost_ab.max(1), i as u32));
            arcs.push((e.b, e.a, e.cost_ba.max(1), i as u32));
        }
        arcs.sort_by_key(|&(f, t, _, e)| (f, t, e));
        let mut out_start = vec![0u32; n + 1];
        for &(f, ..) in &arcs {
            out_start[f as usize + 1] += 1;
        }
        for i in 0..n {
            out_start[i + 1] += out_start[i];
        }
        let mut edge_arcs = vec![[NONE; 2]; edges.len()];
        let mut arc_to = Vec::with_capacity(arcs.len());
        let mut arc_from = Vec::with_capacity(arcs.len());
        let mut cost = Vec::with_capacity(arcs.len());
        for (id, &(f, t, c, e)) in arcs.iter().enumerate() {
            arc_from.push(f);
            arc_to.push(t);
            cost.push(c);
            let slot = if f == edges[e as usize].a { 0 } else { 1 };
            edge_arcs[e as usize][slot] = id as ArcId;
        }
        let mut in_start = vec![0u32; n + 1];
        for &t in &arc_to {
            in_start[t as usize + 1] += 1;
        }
        for i in 0..n {
            in_start[i + 1] += in_start[i];
        }
        let mut fill = in_start.clone();
        let mut in_arcs = vec![0; arc_to.len()];
        for (id, &t) in arc_to.iter().enumerate() {
            in_arcs[fill[t as usize] as usize] = id as ArcId;
            fill[t as usize] += 1;
        }
        let (min_cost, max_cost) = cost_bounds(&cost);
        Ok(CsrGraph {
            out_start,
            arc_to,
            arc_from,
            cost,
            in_start,
            in_arcs,
            edge_arcs,
            positions,
            unit_micros: 1e6,
            min_cost,
            max_cost,
        })
    }

    /// The same graph with its costs declared to be `metres` per `.graph` cost unit (the costs
    /// themselves stay micrometres). [`CsrGraph::from_patrol_graph`] sets the file's resolution;
    /// graphs built from edges count in metres unless told otherwise.
    pub fn with_metres_per_cost_unit(mut self, metres: f64) -> Self {
        if metres.is_finite() && metres > 0.0 {
            self.unit_micros = metres * 1e6;
        }
        self
    }

    /// Metres per `.graph` cost unit.
    pub fn metres_per_cost_unit(&self) -> f64 {
        self.unit_micros * 1e-6
    }

    /// A path cost in `.graph` cost units (INF stays infinite). When the unit is a whole number
    /// of micrometres (0.075 m, 0.05 m, ...) this gives back the file's integer sums exactly:
    /// each arc holds its integer times the unit's micrometres.
    pub fn in_file_units(&self, c: Cost) -> f64 {
        if c == INF { f64::INFINITY } else { c as f64 / self.unit_micros }
    }

    /// The reversed graph (every arc flipped, same costs) and, per arc of `self`, the id of its
    /// flipped copy. A shortest-path tree of the reversed graph rooted at a goal gives every
    /// vertex its next hop toward that goal.
    pub fn reversed(&self) -> (CsrGraph, Vec<ArcId>) {
        let n = self.vertex_count();
        let mut order: Vec<ArcId> = (0..self.arc_count() as ArcId).collect();
        order.sort_by_key(|&a| (self.arc_to(a), self.arc_from(a), a));
        let mut out_start = vec![0u32; n + 1];
        for &a in &order {
            out_start[self.arc_to(a) as usize + 1] += 1;
        }
        for i in 0..n {
            out_start[i + 1] += out_start[i];
        }
        let mut map = vec![0; self.arc_count()];
        let mut arc_to = Vec::with_capacity(order.len());
        let mut arc_from = Vec::with_capacity(order.len());
        let mut cost = Vec::with_capacity(order.len());
        for (id, &a) in order.iter().enumerate() {
            map[a as usize] = id as ArcId;
            arc_from.push(self.arc_to(a));
            arc_to.push(self.arc_from(a));
            cost.push(self.cost(a));
        }
        let mut in_start = vec![0u32; n + 1];
        for &t in &arc_to {
            in_start[t as usize + 1] += 1;
        }
        for i in 0..n {
            in_start[i + 1] += in_start[i];
        }
        let mut fill = in_start.clone();
        let mut in_arcs = vec![0; arc_to.len()];
        for (id, &t) in arc_to.iter().enumerate() {
            in_arcs[fill[t as usize] as usize] = id as ArcId;
            fill[t as usize] += 1;
        }
        let edge_arcs = self.edge_arcs.iter().map(|[x, y]| [map[*x as usize], map[*y as usize]]).collect();
        let g = CsrGraph {
            out_start,
            arc_to,
            arc_from,
            cost,
            in_start,
            in_arcs,
            edge_arcs,
            positions: self.positions.clone(),
            unit_micros: self.unit_micros,
            min_cost: self.min_cost,
            max_cost: self.max_cost,
        };
        (g, map)
    }

    /// Build from a parsed `.graph` file: positions in metres, costs = the file's pixel path
    /// lengths times the resolution.
    pub fn from_patrol_graph(g: &PatrolGraph) -> Self {
        let positions = g.vertices.iter().map(|v| v.position_m).collect();
        let res = g.metres_per_cost_unit();
        let edges: Vec<EdgeSpec> = g
            .undirected_edges()
            .iter()
            .map(|e| EdgeSpec {
                a: e.a,
                b: e.b,
                cost_ab: metres_to_cost(e.cost_ab_px as f64 * res),
                cost_ba: metres_to_cost(e.cost_ba_px as f64 * res),
            })
            .collect();
        // The parser validated vertex ids and self loops, so this cannot fail.
        Self::from_edges(positions, &edges).expect("validated patrol graph").with_metres_per_cost_unit(res)
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
    pub fn arc_count(&self) -> usize {
        self.arc_to.len()
    }
    pub fn edge_count(&self) -> usize {
        self.edge_arcs.len()
    }
    /// Out-arc ids of `v` (a contiguous range).
    #[inline]
    pub fn out_arcs(&self, v: u32) -> std::ops::Range<u32> {
        self.out_start[v as usize]..self.out_start[v as usize + 1]
    }
    /// Heads and costs of `v`'s out-arcs, in arc order: two slices of the same length, so a
    /// loop over them zipped needs no bounds checks.
    #[inline]
    pub fn out_heads_costs(&self, v: u32) -> (&[u32], &[Cost]) {
        let r = self.out_start[v as usize] as usize..self.out_start[v as usize + 1] as usize;
        (&self.arc_to[r.clone()], &self.cost[r])
    }
    /// In-arc ids of `v`.
    #[inline]
    pub fn in_arcs(&self, v: u32) -> &[ArcId] {
        &self.in_arcs[self.in_start[v as usize] as usize..self.in_start[v as usize + 1] as usize]
    }
    #[inline]
    pub fn arc_to(&self, a: ArcId) -> u32 {
        self.arc_to[a as usize]
    }
    #[inline]
    pub fn arc_from(&self, a: ArcId) -> u32 {
        self.arc_from[a as usize]
    }
    #[inline]
    pub fn cost(&self, a: ArcId) -> Cost {
        self.cost[a as usize]
    }
    /// Change one arc's cost in O(1); returns the old cost. Costs are kept positive (>= 1).
    #[inline]
    pub fn set_cost(&mut self, a: ArcId, c: Cost) -> Cost {
        let c = c.max(1);
        self.min_cost = self.min_cost.min(c);
        self.max_cost = self.max_cost.max(c);
        std::mem::replace(&mut self.cost[a as usize], c)
    }
    /// A lower and an upper bound on every arc cost (`(1, 1)` without arcs). Exact for a new
    /// graph; after `set_cost` they may be looser than the costs now held, never wrong.
    #[inline]
    pub fn cost_bounds(&self) -> (Cost, Cost) {
        (self.min_cost, self.max_cost)
    }
    /// The two arcs of undirected edge `e`: `[a -> b, b -> a]` with `a < b` as given.
    pub fn edge_arcs(&self, e: usize) -> [ArcId; 2] {
        self.edge_arcs[e]
    }
    /// The arc `from -> to`, if any (linear in the out-degree, which is at most 8 in patrol graphs).
    pub fn arc_between(&self, from: u32, to: u32) -> Option<ArcId> {
        if from as usize >= self.vertex_count() {
            return None;
        }
        self.out_arcs(from).find(|&a| self.arc_to(a) == to)
    }
    pub fn position(&self, v: u32) -> [f64; 2] {
        self.positions[v as usize]
    }
    /// Euclidean distance between two vertices, metres.
    pub fn euclid(&self, u: u32, v: u32) -> f64 {
        let (p, q) = (self.position(u), self.position(v));
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
    }
    /// The vertex nearest to a point (ties toward the lowest index).
    pub fn nearest_vertex(&self, p: [f64; 2]) -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for (i, q) in self.positions.iter().enumerate() {
            let d = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i as u32));
            }
        }
        best.map(|(_, i)| i)
    }
    /// All arc costs (for cloning a cost state or comparing).
    pub fn costs(&self) -> &[Cost] {
        &self.cost
    }
}

fn cost_bounds(cost: &[Cost]) -> (Cost, Cost) {
    match (cost.iter().min(), cost.iter().max()) {
        (Some(&lo), Some(&hi)) => (lo, hi),
        _ => (1, 1),
    }
}

/// A `width x height` 4-neighbour grid (for benchmarks and tests): vertex `y * width + x` at
/// `(x, y) * spacing_m`; each direction of each edge gets a cost of `spacing_m` times a seeded
/// random factor in [1, 2), so shortest paths are unique-ish and not trivially Manhattan.
pub fn grid_graph(width: u32, height: u32, spacing_m: f64, seed: u64) -> CsrGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut positions = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            positions.push([x as f64 * spacing_m, y as f64 * spacing_m]);
        }
    }
    let mut edges = Vec::with_capacity((2 * width * height) as usize);
    let c = |rng: &mut ChaCha8Rng| metres_to_cost(spacing_m * (1.0 + rng.random::<f64>()));
    for y in 0..height {
        for x in 0..width {
            let v = y * width + x;
            if x + 1 < width {
                edges.push(EdgeSpec { a: v, b: v + 1, cost_ab: c(&mut rng), cost_ba: c(&mut rng) });
            }
            if y + 1 < height {
                edges.push(EdgeSpec { a: v, b: v + width, cost_ab: c(&mut rng), cost_ba: c(&mut rng) });
            }
        }
    }
    CsrGraph::from_edges(positions, &edges).expect("grid edges are valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csr_holds_both_directions_and_edge_map() {
        let g = CsrGraph::from_edges(
            vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            &[
                EdgeSpec { a: 0, b: 1, cost_ab: 5, cost_ba: 7 },
                EdgeSpec { a: 1, b: 2, cost_ab: 3, cost_ba: 3 },
            ],
        )
        .unwrap();
        assert_eq!(g.arc_count(), 4);
        let [ab, ba] = g.edge_arcs(0);
        assert_eq!((g.arc_from(ab), g.arc_to(ab), g.cost(ab)), (0, 1, 5));
        assert_eq!((g.arc_from(ba), g.arc_to(ba), g.cost(ba)), (1, 0, 7));
        assert_eq!(g.arc_between(1, 2).map(|a| g.cost(a)), Some(3));
        assert_eq!(g.in_arcs(1).len(), 2);
        let mut g2 = g.clone();
        assert_eq!(g2.set_cost(ab, 9), 5);
        assert_eq!(g2.cost(ab), 9);
        assert_eq!(g.euclid(0, 2), 2f64.sqrt());
        assert_eq!(g.nearest_vertex([0.9, 0.8]), Some(2));
        assert_eq!(g.in_file_units(5_000_000), 5.0);
        let g = g.with_metres_per_cost_unit(0.075);
        // 177 px at 0.075 m/px, as from_patrol_graph stores it: exactly 177 file units back.
        assert_eq!(g.in_file_units(metres_to_cost(177.0 * 0.075)), 177.0);
        let (r, map) = g.reversed();
        assert_eq!(r.metres_per_cost_unit(), g.metres_per_cost_unit());
        for a in 0..g.arc_count() as u32 {
            let ra = map[a as usize];
            assert_eq!((r.arc_from(ra), r.arc_to(ra), r.cost(ra)), (g.arc_to(a), g.arc_from(a), g.cost(a)));
        }
    }

    #[test]
    fn bad_edges_are_typed_errors() {
        let e = CsrGraph::from_edges(vec![[0.0; 2]; 2], &[EdgeSpec { a: 0, b: 5, cost_ab: 1, cost_ba: 1 }]);
        assert!(matches!(e, Err(GraphBuildError::VertexOutOfRange { vertex: 5, .. })));
        let e = CsrGraph::from_edges(vec![[0.0; 2]; 2], &[EdgeSpec { a: 1, b: 1, cost_ab: 1, cost_ba: 1 }]);
        assert!(matches!(e, Err(GraphBuildError::SelfLoop { .. })));
    }

    #[test]
    fn grid_has_expected_size() {
        let g = grid_graph(10, 10, 1.0, 1);
        assert_eq!(g.vertex_count(), 100);
        assert_eq!(g.edge_count(), 2 * 10 * 9);
    }
}
