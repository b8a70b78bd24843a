//! DTAG, the greedy baseline (docs/baselines.md; Farinelli et al. 2017).
//!
//! Units follow the reference: path costs are sums of the `.graph` file's edge costs in the
//! file's own units (`CsrGraph::in_file_units`), distances from the origin are metres, idleness
//! is seconds of sim time. Costs are the map's, fixed for the run.

use scenario::time::SimTime;

use crate::baseline::BaselineCore;
use crate::graph::{CsrGraph, INF};
use crate::idleness::Gii;
use crate::message::{AgentId, ArcObservation, Body, Message, Outbox, Position, Recipient};
use crate::strategy::Strategy;

/// DTAG weights (profile "default").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DtagConfig {
    pub theta_idl: f64,
    pub theta_nav: f64,
    pub theta_odist: f64,
    pub initial_idleness_s: f64,
    pub goal_resends: u32,
}

impl Default for DtagConfig {
    fn default() -> Self {
        DtagConfig {
            theta_idl: 1.0,
            theta_nav: -0.75,
            theta_odist: -5.0,
            initial_idleness_s: 100.0,
            goal_resends: 3,
        }
    }
}

crate::params!(DtagConfig {
    theta_idl: "1/s", "weight of the vertex idleness";
    theta_nav: "1/cost unit", "weight of the path cost, in the .graph file's edge-cost units";
    theta_odist: "1/m", "weight of the distance from the robot's origin";
    initial_idleness_s: "s", "idleness every vertex starts with";
    goal_resends: "", "times an aborted or interfered goal is sent again before a new vertex is chosen";
});

#[derive(Clone, Debug)]
pub struct Dtag {
    core: BaselineCore,
    cfg: DtagConfig,
    graph: CsrGraph,
    gii: Gii,
    /// The reference measures odist from the robot's initial pose; ours starts on a vertex.
    origin: u32,
    /// The reference's current_vertex: the last goal reached, or the vertex a collision
    /// pretended reached.
    current: u32,
    goal: Option<u32>,
}

impl Dtag {
    pub fn new(id: AgentId, graph: CsrGraph, start: u32, cfg: DtagConfig) -> Self {
        let n = graph.vertex_count();
        Dtag {
            core: BaselineCore::new(id, &graph, start, cfg.goal_resends),
            cfg,
            gii: Gii::new(n, cfg.initial_idleness_s, SimTime::ZERO),
            graph,
            origin: start,
            current: start,
            goal: None,
        }
    }

    /// U(v) from the current vertex: path cost in file units, origin distance in metres.
    pub fn utility(&self, v: u32) -> f64 {
        self.cfg.theta_idl * self.gii.get(v)
            + self.cfg.theta_nav * self.graph.in_file_units(self.core.pairs.cost(self.current, v))
            + self.cfg.theta_odist * self.graph.euclid(self.origin, v)
    }

    /// The reference's compute_next_vertex: advance GII, zero the current vertex, take the
    /// best other vertex (ties: lowest index). `avoid` is also left out (see `on_interrupted`).
    fn compute_next(&mut self, now: SimTime, avoid: Option<u32>) -> Option<u32> {
        self.gii.advance(now);
        self.gii.set(self.current, 0.0);
        let mut best: Option<(f64, u32)> = None;
        for v in 0..self.graph.vertex_count() as u32 {
            if v == self.current || Some(v) == avoid || self.core.pairs.cost(self.current, v) == INF {
                continue;
            }
            let u = self.utility(v);
            if best.is_none_or(|(b, _)| u > b) {
                best = Some((u, v));
            }
        }
        best.map(|(_, v)| v)
    }

    /// The reference's goal complete: choose, report TARGET_REACHED for the current vertex (at
    /// the start too, as the reference's first goal complete does), broadcast the idleness
    /// table with `next` (sent as 0), drive.
    fn pick_and_broadcast(&mut self, now: SimTime, out: &mut Outbox) {
        self.goal = self.compute_next(now, None);
        out.send(self.core.id, Recipient::All, Body::TargetReached { vertex: self.current });
        if let Some(next) = self.goal {
            out.send(self.core.id, Recipient::All, Body::Idleness(self.gii.to_message(Some(next), true)));
        }
        out.go(self.goal);
    }

    /// The resends are used up: choose again from the current vertex. The reference takes a
    /// random neighbour when the choice repeats the failed goal; we leave the failed goal out
    /// of the choice instead, which needs no random draw.
    fn goal_not_complete(&mut self, now: SimTime, out: &mut Outbox) {
        let failed = self.goal;
        self.goal = self.compute_next(now, failed);
        out.go(self.goal);
    }
}

impl Strategy for Dtag {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        self.gii = Gii::new(self.graph.vertex_count(), self.cfg.initial_idleness_s, now);
        self.pick_and_broadcast(now, out);
    }

    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if msg.sender == self.core.id {
            return;
        }
        if let Body::Idleness(m) = &msg.body {
            self.gii.merge(now, m);
            if Some(m.next) == self.goal {
                // Another robot heads for our goal. The reference pretends the goal reached
                // (current := it, not reported) and chooses again from there, without
                // broadcasting.
                self.current = m.next;
                self.goal = self.compute_next(now, None);
                out.go(self.goal);
            }
        }
    }

    fn on_tick(&mut self, _now: SimTime, _out: &mut Outbox) {}

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.core.at = vertex;
        if Some(vertex) != self.goal {
            return;
        }
        self.current = vertex;
        self.core.goal_reached();
        self.pick_and_broadcast(now, out);
    }

    fn on_arc_observed(&mut self, _arc: ArcObservation) {}

    fn on_position(&mut self, pos: Position) {
        self.core.on_position(pos);
    }

    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        if !self.core.resend_interrupted(self.goal, out) {
            self.goal_not_complete(now, out);
        }
    }

    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        if self.core.interfered(true, out) {
            self.goal_not_complete(now, out);
        }
    }

    fn goal(&self) -> Option<u32> {
        self.goal
    }

    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.core.next_hop(from, goal)
    }

    fn position(&self) -> u32 {
        self.core.at
    }

    fn name(&self) -> &'static str {
        "dtag"
    }
}
