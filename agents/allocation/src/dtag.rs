//! DTAG, the greedy baseline (shared/docs/baselines.md; Farinelli et al. 2017).
//!
//! Deviations/choices: path costs and distances are metres (the reference works in map units);
//! idleness is seconds of sim time. Costs are the map's, fixed for the run.

use scenario::time::SimTime;

use crate::graph::CsrGraph;
use crate::idleness::Gii;
use crate::message::{AgentId, ArcObservation, Body, MAX_VERTICES, Message, Outbox, Position, Recipient};
use crate::paths::PairTable;
use crate::strategy::Strategy;

/// How long a baseline robot waits after reporting interference (baselines.md: 3 s).
pub const INTERFERENCE_WAIT: scenario::time::SimDuration = scenario::time::SimDuration::from_secs(3);
/// Interference distance (m) and the least time between two checks (baselines.md).
pub const INTERFERENCE_DISTANCE_M: f64 = 2.0;
pub const INTERFERENCE_CHECK: scenario::time::SimDuration = scenario::time::SimDuration::from_secs(10);

/// DTAG weights (profile "default").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DtagConfig {
    pub theta_idl: f64,
    pub theta_nav: f64,
    pub theta_odist: f64,
    pub initial_idleness_s: f64,
}

impl Default for DtagConfig {
    fn default() -> Self {
        DtagConfig { theta_idl: 1.0, theta_nav: -0.75, theta_odist: -5.0, initial_idleness_s: 100.0 }
    }
}

crate::params!(DtagConfig {
    theta_idl: "", "weight of the vertex idleness";
    theta_nav: "1/cost", "weight of the path cost";
    theta_odist: "1/m", "weight of the distance from the robot's origin";
    initial_idleness_s: "s", "idleness every vertex starts with";
});

/// The graph has more vertices than an idleness broadcast carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyVertices {
    pub vertices: usize,
}

impl std::fmt::Display for TooManyVertices {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the baselines support graphs of up to {MAX_VERTICES} vertices; this one has {}",
            self.vertices
        )
    }
}

impl std::error::Error for TooManyVertices {}

#[derive(Clone, Debug)]
pub struct Dtag {
    id: AgentId,
    cfg: DtagConfig,
    graph: CsrGraph,
    pairs: PairTable,
    gii: Gii,
    origin: u32,
    current: u32,
    goal: Option<u32>,
    at: u32,
    /// Waiting after an interference until this time (goal withheld).
    paused_until: Option<SimTime>,
}

impl Dtag {
    pub fn new(id: AgentId, graph: CsrGraph, start: u32, cfg: DtagConfig) -> Result<Self, TooManyVertices> {
        let n = graph.vertex_count();
        if n > MAX_VERTICES {
            return Err(TooManyVertices { vertices: n });
        }
        Ok(Dtag {
            id,
            cfg,
            pairs: PairTable::full(&graph),
            gii: Gii::new(n, cfg.initial_idleness_s, SimTime::ZERO),
            graph,
            origin: start,
            current: start,
            goal: None,
            at: start,
            paused_until: None,
        })
    }

    fn choose(&self, exclude: Option<u32>) -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for v in 0..self.graph.vertex_count() as u32 {
            if v == self.current || Some(v) == exclude {
                continue;
            }
            let c = self.pairs.cost(self.current, v);
            if c == crate::graph::INF {
                continue;
            }
            let u = self.cfg.theta_idl * self.gii.get(v)
                + self.cfg.theta_nav * crate::graph::cost_to_metres(c)
                + self.cfg.theta_odist * self.graph.euclid(self.origin, v);
            if best.is_none_or(|(b, _)| u > b) {
                best = Some((u, v));
            }
        }
        best.map(|(_, v)| v)
    }

    fn pick_and_broadcast(&mut self, now: SimTime, exclude: Option<u32>, out: &mut Outbox) {
        self.goal = self.choose(exclude);
        out.go(self.goal);
        if let Some(next) = self.goal {
            out.send(self.id, Recipient::All, Body::Idleness(self.gii.to_message(next)));
        }
        let _ = now;
    }
}

impl Strategy for Dtag {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        self.gii = Gii::new(self.graph.vertex_count(), self.cfg.initial_idleness_s, now);
        self.pick_and_broadcast(now, None, out);
    }

    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if msg.sender == self.id {
            return;
        }
        if let Body::Idleness(m) = &msg.body {
            self.gii.merge(now, m);
            if Some(m.next) == self.goal {
                // Someone else heads for our target: choose again.
                self.goal = self.choose(Some(m.next));
                out.go(self.goal);
            }
        }
    }

    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        if self.paused_until.is_some_and(|t| t <= now) {
            self.paused_until = None;
            out.go(self.goal);
        }
    }

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.at = vertex;
        if Some(vertex) != self.goal {
            return;
        }
        self.current = vertex;
        self.gii.advance(now);
        self.gii.set(vertex, 0.0);
        self.pick_and_broadcast(now, None, out);
    }

    fn on_arc_observed(&mut self, _arc: ArcObservation) {}

    fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
    }

    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        let failed = self.goal;
        self.current = self.at;
        self.pick_and_broadcast(now, failed, out);
    }

    fn goal(&self) -> Option<u32> {
        if self.paused_until.is_some() {
            return None;
        }
        self.goal
    }

    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        out.send(self.id, Recipient::All, Body::Interference);
        self.paused_until = Some(now + INTERFERENCE_WAIT);
        out.go(None);
    }

    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }

    fn position(&self) -> u32 {
        self.at
    }

    fn name(&self) -> &'static str {
        "dtag"
    }
}
