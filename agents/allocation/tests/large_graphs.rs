//! Graphs of any size in the in-process simulation: every method patrols a 2,000-vertex grid,
//! and a SAUDE task completion of more than 32 arcs reaches the other robots whole.

use std::cell::RefCell;
use std::rc::Rc;

use allocation::capability::{CapabilityModel, score};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::message::{AgentId, Body, TaskComplete};
use allocation::sim::{self, RobotSpec, SimConfig};
use allocation::{AgentSetup, ArcObservation, Message, Method, Outbox, Position, Strategy};
use scenario::time::{SimDuration, SimTime};

/// A `cols` x `rows` grid of vertices `step` metres apart, each joined to its 4 neighbours.
fn grid(cols: u32, rows: u32, step: f64) -> CsrGraph {
    let positions =
        (0..rows).flat_map(|r| (0..cols).map(move |c| [c as f64 * step, r as f64 * step])).collect();
    let cost = (step * 1e6) as u64;
    let mut edges = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let v = r * cols + c;
            if c + 1 < cols {
                edges.push(EdgeSpec { a: v, b: v + 1, cost_ab: cost, cost_ba: cost });
            }
            if r + 1 < rows {
                edges.push(EdgeSpec { a: v, b: v + cols, cost_ab: cost, cost_ba: cost });
            }
        }
    }
    CsrGraph::from_edges(positions, &edges).expect("a grid")
}

#[test]
fn every_method_patrols_a_2000_vertex_grid() {
    let g = grid(50, 40, 2.0);
    assert_eq!(g.vertex_count(), 2000);
    // Two robots: each baseline robot builds an all-pairs table (4 million pairs here).
    let starts = [0, 1999];
    for method in Method::ALL {
        let robots = starts.iter().map(|&start| RobotSpec { velocity: 1.0, mass: 0.1, start }).collect();
        let mut cfg = SimConfig::new(method, robots, 3);
        cfg.duration = SimDuration::from_secs(120);
        let r = sim::run(&g, &cfg).unwrap_or_else(|e| panic!("{method}: {e}"));
        // 120 s at 1 m/s over 2 m arcs: every robot drives, and reaches goals beyond its start.
        for (i, d) in r.distance_m.iter().enumerate() {
            assert!(*d > 60.0, "{method}: robot {i} drove only {d} m");
        }
        let visited: std::collections::BTreeSet<u32> = r.monitor.visits().iter().map(|v| v.target).collect();
        assert!(visited.len() > 30, "{method}: only {} vertices visited", visited.len());
        assert!(r.events.messages_sent > 0, "{method}: no message sent");
    }
}

/// What one robot's strategy sent and received.
#[derive(Default)]
struct Log {
    sent: Vec<(AgentId, TaskComplete)>,
    received: Vec<(AgentId, TaskComplete)>,
}

/// Forwards to SAUDE, logging the task completions it sends and receives.
struct Spy {
    inner: Box<dyn Strategy>,
    id: AgentId,
    log: Rc<RefCell<Log>>,
}

impl Spy {
    fn sent(&self, out: &Outbox, from: usize) {
        for m in &out.messages[from..] {
            if let Body::TaskComplete(tc) = &m.body {
                self.log.borrow_mut().sent.push((self.id, tc.clone()));
            }
        }
    }
}

impl Strategy for Spy {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        let k = out.messages.len();
        self.inner.start(now, out);
        self.sent(out, k);
    }
    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if let Body::TaskComplete(tc) = &msg.body {
            self.log.borrow_mut().received.push((msg.sender, tc.clone()));
        }
        let k = out.messages.len();
        self.inner.on_message(now, msg, out);
        self.sent(out, k);
    }
    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        let k = out.messages.len();
        self.inner.on_tick(now, out);
        self.sent(out, k);
    }
    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        let k = out.messages.len();
        self.inner.on_arrived(now, vertex, out);
        self.sent(out, k);
    }
    fn on_arc_observed(&mut self, arc: ArcObservation) {
        self.inner.on_arc_observed(arc)
    }
    fn on_position(&mut self, pos: Position) {
        self.inner.on_position(pos)
    }
    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        let k = out.messages.len();
        self.inner.on_interrupted(now, out);
        self.sent(out, k);
    }
    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        self.inner.on_interference(now, out)
    }
    fn on_peer_gone(&mut self, now: SimTime, peer: AgentId, out: &mut Outbox) {
        self.inner.on_peer_gone(now, peer, out)
    }
    fn goal(&self) -> Option<u32> {
        self.inner.goal()
    }
    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.inner.path_next_hop(from, goal)
    }
    fn position(&self) -> u32 {
        self.inner.position()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

#[test]
fn a_saude_completion_of_more_than_32_arcs_reaches_the_others_whole() {
    // A corridor of 120 vertices, 1 m apart, two robots at its ends: once the near targets are
    // served, the most overdue ones are far away, and a completion reports every arc driven.
    let n = 120;
    let g = grid(n, 1, 1.0);
    let starts = [0, n - 1];
    let robots: Vec<RobotSpec> =
        starts.iter().map(|&start| RobotSpec { velocity: 1.0, mass: 0.1, start }).collect();
    let mut cfg = SimConfig::new(Method::Saude, robots.clone(), 5);
    cfg.duration = SimDuration::from_secs(900);
    let log = Rc::new(RefCell::new(Log::default()));
    let agents: Vec<Box<dyn Strategy>> = robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let setup = AgentSetup {
                id: i as u32,
                n_agents: robots.len() as u32,
                graph: g.clone(),
                start: r.start,
                velocity: r.velocity,
                score: score(&cfg.task, &CapabilityModel::virtual_robot(r.velocity, r.mass)),
                params: cfg.params.clone(),
            };
            Box::new(Spy { inner: allocation::build(Method::Saude, setup), id: i as u32, log: log.clone() })
                as Box<dyn Strategy>
        })
        .collect();
    sim::run_with(&g, &cfg, agents).expect("runs");
    let log = log.borrow();
    let longest = log.sent.iter().map(|(_, tc)| tc.arcs().len()).max().unwrap_or(0);
    assert!(longest > 32, "the longest completion sent carried {longest} arcs");
    let long_received: Vec<_> = log.received.iter().filter(|(_, tc)| tc.arcs().len() > 32).collect();
    assert!(!long_received.is_empty(), "no completion of more than 32 arcs was received");
    // Every completion received is one its sender sent, arc for arc.
    for (from, tc) in &log.received {
        assert!(
            log.sent.iter().any(|(s, sent)| s == from && sent == tc),
            "a completion of task {} with {} arcs from {from} differs from every one sent",
            tc.task,
            tc.arcs().len()
        );
    }
    // The arcs are the path driven: consecutive arcs of the corridor, none repeated twice in a row.
    let (_, tc) = long_received[0];
    for w in tc.arcs().windows(2) {
        assert_ne!(w[0].arc, w[1].arc);
        assert_eq!(g.arc_to(w[0].arc), g.arc_from(w[1].arc), "arcs in driving order");
    }
}
