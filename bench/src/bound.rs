//! The reference bound shown beside the methods: the cyclic strategy (Chevaleyre 2004, "Theoretical
//! analysis of the multi-agent patrolling problem") on a short closed tour of the patrol graph's
//! metric closure. k robots evenly spaced on a cycle of length L, all moving at speed v, visit
//! every vertex every L / (k v) seconds, which is then both the mean and the worst waiting time.
//!
//! Choices (see docs/fidelity.md, "Reference bound"):
//! - Distances are shortest-path lengths in metres over the graph's arcs (arc cost in pixels times
//!   the map resolution), i.e. the metric closure; the tour is over that closure.
//! - The tour is nearest neighbour from vertex 0 (ties to the lower id) improved by 2-opt to a
//!   local optimum, fully deterministic. 2-opt uses the symmetrised distance (mean of the two
//!   directions); the reported L is the shorter of the tour's two directed traversals.
//! - A heterogeneous team uses L / sum(v_i): the aggregate speed. Robots of different speeds cannot
//!   stay evenly spaced, so this is an optimistic reference, not an achievable schedule; turning,
//!   acceleration and interference are also ignored.

use scenario::graph::PatrolGraph;
use serde::{Deserialize, Serialize};

/// Why a bound cannot be computed.
#[derive(Clone, Debug, PartialEq)]
pub enum BoundError {
    EmptyGraph,
    /// Some vertex cannot be reached from another: no closed tour exists.
    Disconnected {
        from: u32,
        to: u32,
    },
    /// No robots, or a speed that is not a positive finite number.
    BadSpeeds(Vec<f64>),
}

impl std::fmt::Display for BoundError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BoundError::EmptyGraph => write!(f, "the patrol graph has no vertices"),
            BoundError::Disconnected { from, to } => {
                write!(f, "the patrol graph is not strongly connected: no path from vertex {from} to {to}")
            }
            BoundError::BadSpeeds(v) => {
                write!(f, "the cyclic bound needs at least one robot with a positive speed, got {v:?}")
            }
        }
    }
}

impl std::error::Error for BoundError {}

/// All-pairs shortest path lengths in metres (Floyd-Warshall over the listed arcs);
/// `d[i][j]` is infinite when j is unreachable from i.
pub fn all_pairs_metres(graph: &PatrolGraph) -> Vec<Vec<f64>> {
    let n = graph.vertex_count();
    let m = graph.metres_per_cost_unit();
    let mut d = vec![vec![f64::INFINITY; n]; n];
    for (i, row) in d.iter_mut().enumerate() {
        row[i] = 0.0;
    }
    for v in &graph.vertices {
        for arc in &v.arcs {
            let (a, b) = (v.id as usize, arc.to as usize);
            let c = arc.cost_px as f64 * m;
            if c < d[a][b] {
                d[a][b] = c;
            }
        }
    }
    for k in 0..n {
        let via_k = d[k].clone();
        for row in d.iter_mut() {
            let dik = row[k];
            if dik.is_infinite() {
                continue;
            }
            for (dij, dkj) in row.iter_mut().zip(&via_k) {
                if dik + dkj < *dij {
                    *dij = dik + dkj;
                }
            }
        }
    }
    d
}

/// A closed tour visiting every vertex once (returning to the first).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tour {
    pub order: Vec<u32>,
    /// Length of the closed tour in metres (shortest paths between consecutive vertices).
    pub length_m: f64,
}

/// A short closed tour over the metric closure: nearest neighbour then 2-opt.
pub fn short_tour(graph: &PatrolGraph) -> Result<Tour, BoundError> {
    let n = graph.vertex_count();
    if n == 0 {
        return Err(BoundError::EmptyGraph);
    }
    let d = all_pairs_metres(graph);
    for (i, row) in d.iter().enumerate() {
        if let Some(j) = row.iter().position(|x| x.is_infinite()) {
            return Err(BoundError::Disconnected { from: i as u32, to: j as u32 });
        }
    }
    let sym = |a: usize, b: usize| 0.5 * (d[a][b] + d[b][a]);

    // Nearest neighbour from vertex 0; ties go to the lower id.
    let mut order = vec![0usize];
    let mut used = vec![false; n];
    used[0] = true;
    while order.len() < n {
        let last = order[order.len() - 1];
        let next = (0..n)
            .filter(|&j| !used[j])
            .min_by(|&a, &b| sym(last, a).total_cmp(&sym(last, b)).then(a.cmp(&b)))
            .unwrap_or(0);
        used[next] = true;
        order.push(next);
    }

    // 2-opt, first improvement, scanned in index order until no move improves by > 1 micrometre.
    if n >= 4 {
        let mut improved = true;
        while improved {
            improved = false;
            for i in 0..n - 1 {
                for j in i + 2..n {
                    let (a, b) = (order[i], order[i + 1]);
                    let (c, e) = (order[j], order[(j + 1) % n]);
                    if a == e {
                        continue;
                    }
                    let delta = sym(a, c) + sym(b, e) - sym(a, b) - sym(c, e);
                    if delta < -1e-6 {
                        order[i + 1..=j].reverse();
                        improved = true;
                    }
                }
            }
        }
    }

    let directed = |o: &[usize]| (0..n).map(|i| d[o[i]][o[(i + 1) % n]]).sum::<f64>();
    let forward = directed(&order);
    let mut reversed = order.clone();
    reversed[1..].reverse();
    let backward = directed(&reversed);
    let (order, length_m) = if backward < forward { (reversed, backward) } else { (order, forward) };
    Ok(Tour { order: order.into_iter().map(|v| v as u32).collect(), length_m })
}

/// The cyclic strategy's waiting time for one team on one tour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CyclicBound {
    pub agents: usize,
    pub tour_length_m: f64,
    /// Robot speeds in m/s.
    pub speeds: Vec<f64>,
    /// L / sum(v_i), seconds: the waiting time at every vertex when the team circulates evenly.
    pub worst_idleness_s: f64,
}

/// The bound `L / sum(speeds)` for a team with the given speeds (m/s).
pub fn cyclic_bound(tour: &Tour, speeds: &[f64]) -> Result<CyclicBound, BoundError> {
    if speeds.is_empty() || speeds.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(BoundError::BadSpeeds(speeds.to_vec()));
    }
    let total: f64 = speeds.iter().sum();
    Ok(CyclicBound {
        agents: speeds.len(),
        tour_length_m: tour.length_m,
        speeds: speeds.to_vec(),
        worst_idleness_s: tour.length_m / total,
    })
}
