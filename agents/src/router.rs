//! Routing of the baselines' robots around arcs found blocked: the robot body's costmap memory.
//!
//! DTAG, DTAP and DTAS allocate with the map's fixed costs, as in the reference implementation;
//! there the robots' navigation (ROS move_base) routes around what its costmap has seen. This is
//! our costmap memory: an edge found blocked costs `BLOCKED_ARC_METRES` for routing (both
//! directions) for `BLOCKED_MEMORY` of sim time, then is tried again. SAUDE routes with its own
//! uncertain costs instead, which learn the same thing through the paper's mechanism.

use allocation::graph::{ArcId, CsrGraph, metres_to_cost};
use allocation::paths::PairTable;
use scenario::time::{SimDuration, SimTime};

/// Cost reported for an arc found blocked: long enough that any detour wins.
pub const BLOCKED_ARC_METRES: f64 = 1_000.0;

/// How long a baseline robot's navigation remembers a blocked edge (sim time).
pub const BLOCKED_MEMORY: SimDuration = SimDuration::from_secs(180);

/// The routing graph of one baseline robot: the map's costs, with edges found blocked raised.
pub struct Router {
    graph: CsrGraph,
    pairs: PairTable,
    /// (edge's arcs, blocked until)
    blocked: Vec<([ArcId; 2], SimTime)>,
}

impl Router {
    pub fn new(graph: &CsrGraph) -> Self {
        Router { graph: graph.clone(), pairs: PairTable::full(graph), blocked: Vec::new() }
    }

    /// The edge between `from` and `to` was found blocked at `now`.
    pub fn block(&mut self, from: u32, to: u32, now: SimTime) {
        let (Some(a), Some(b)) = (self.graph.arc_between(from, to), self.graph.arc_between(to, from)) else {
            return;
        };
        for arc in [a, b] {
            self.graph.set_cost(arc, metres_to_cost(BLOCKED_ARC_METRES));
        }
        self.blocked.retain(|(arcs, _)| *arcs != [a, b]);
        self.blocked.push(([a, b], now + BLOCKED_MEMORY));
        self.pairs = PairTable::full(&self.graph);
    }

    /// Forget blocks older than the memory, restoring the map's costs.
    pub fn expire(&mut self, now: SimTime, map: &CsrGraph) {
        let before = self.blocked.len();
        self.blocked.retain(|&(arcs, until)| {
            if until <= now {
                for arc in arcs {
                    self.graph.set_cost(arc, map.cost(arc));
                }
                false
            } else {
                true
            }
        });
        if self.blocked.len() != before {
            self.pairs = PairTable::full(&self.graph);
        }
    }

    /// The next vertex on the way from `from` to `goal` by the routing costs.
    pub fn next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }
}
