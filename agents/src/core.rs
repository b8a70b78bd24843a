//! The agent's per-tick logic with no I/O: one robot's body and mind between the bus and the
//! world.
//!
//! [`AgentCore::tick`] takes what one control tick delivers ([`TickInput`]: the sim time, the
//! robot's pose, the other robots' positions, the range scan, the coordination messages due)
//! and produces what the agent sends back ([`TickOutput`]: the velocity command, the goal, the
//! coordination messages, notes for the log). It drives the allocation strategy (messages,
//! timers, arrivals, blocked arcs) and the navigator along the patrol graph. The agent process
//! ([`crate::process`]) is a thin shell that moves these values over the bus; tests drive the
//! core tick by tick without processes.
//!
//! Steady-state ticks allocate nothing: every buffer is reused (a new goal reuses the route's
//! buffers; only the first drive of an arc plans and caches its polyline).

use std::collections::BTreeMap;
use std::fmt;
use std::time::Instant;

use allocation::graph::{CsrGraph, metres_to_cost};
use allocation::interference::{InterferenceRule, InterferenceWatch};
use allocation::message::{ArcObservation, Position};
use allocation::{Body, GoalUpdate, Message, Outbox, Strategy};
use glam::DVec2;
use scenario::time::SimTime;

use crate::gridpath::GridPlanner;
use crate::metrics::{
    AgentMetrics, ArcEvent, GoalChange, GoalLog, KindCounts, KindTally, Percentiles, TaskCounts,
};
use crate::nav::{Command, Limits, NavEvent, NavParams, Navigator, Pose, ScanView, Traffic};
use crate::router::{BLOCKED_ARC_METRES, Router};
use crate::wire_map;

/// The strategy and everything it was built from.
pub struct Brain {
    pub strategy: Box<dyn Strategy>,
    pub graph: CsrGraph,
    pub limits: Limits,
    /// Plans each leg on the static occupancy map (graph edges are not straight lines).
    pub planner: GridPlanner,
    /// The baselines' routing memory of blocked edges (None for SAUDE, which routes itself).
    pub router: Option<Router>,
}

/// What the core needs beyond its brain.
#[derive(Clone, Copy, Debug)]
pub struct CoreConfig {
    /// This agent's id (robot `agent` of the team; lower ids have right of way).
    pub agent: u32,
    /// The control period (s).
    pub dt: f64,
    pub nav: NavParams,
    /// The interference rule every method's robot follows (shared/docs/baselines.md: the
    /// reference checks it in its agent base class, whatever the algorithm).
    pub interference: InterferenceRule,
}

/// Everything one control tick delivers to the agent.
#[derive(Clone, Copy, Debug)]
pub struct TickInput<'a> {
    pub now: SimTime,
    /// Wall clock of the tick's start: timestamps protocol events for the latency metrics only
    /// (nothing the agent decides depends on it).
    pub wall: Instant,
    pub pose: Pose,
    /// The other live robots' positions, by agent id.
    pub others: &'a [(u32, DVec2)],
    pub scan: Option<ScanView<'a>>,
    /// Coordination messages due by `now`, in delivery order.
    pub messages: &'a [Message],
}

/// Everything the agent sends after one control tick. Reused across ticks: [`AgentCore::tick`]
/// clears it first and keeps the capacity.
#[derive(Clone, Debug)]
pub struct TickOutput {
    pub command: Command,
    /// The vertex the robot drives to (the goal it holds), if any.
    pub goal: Option<u32>,
    /// Interferences this agent reported so far in the run.
    pub interferences: u64,
    pub messages: Vec<Message>,
    /// What the agent's log should say about this tick.
    pub notes: Vec<Note>,
}

impl Default for TickOutput {
    fn default() -> Self {
        TickOutput {
            command: Command::default(),
            goal: None,
            interferences: 0,
            messages: Vec::with_capacity(64),
            notes: Vec::with_capacity(4),
        }
    }
}

impl TickOutput {
    fn clear(&mut self) {
        self.command = Command::default();
        self.goal = None;
        self.interferences = 0;
        self.messages.clear();
        self.notes.clear();
    }
}

/// A line for the agent's log (stderr), built only when something noteworthy happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Note {
    /// Navigation found the arc `from -> to` blocked.
    ArcBlocked { from: u32, to: u32, at: SimTime, pose: Pose },
}

impl fmt::Display for Note {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Note::ArcBlocked { from, to, at, pose } => write!(
                f,
                "arc {from} -> {to} blocked at t={at} near ({:.2}, {:.2}) heading {:.2}",
                pose.position.x, pose.position.y, pose.heading
            ),
        }
    }
}

/// What the core measured over a run, for `agent-<id>.json`.
#[derive(Clone, Debug, Default)]
pub struct CoreSummary {
    pub tasks: TaskCounts,
    pub received: KindCounts,
    pub arcs_driven: Vec<ArcEvent>,
    pub arcs_blocked: Vec<ArcEvent>,
    pub arcs_raised: Vec<ArcEvent>,
    pub goals: Vec<GoalChange>,
    pub negotiation_wall: Percentiles,
    pub negotiation_sim: Percentiles,
    pub path_update: Percentiles,
}

/// One agent's per-tick logic (see the module doc).
pub struct AgentCore {
    cfg: CoreConfig,
    brain: Brain,
    nav: Navigator,
    meter: ArcMeter,
    route: Route,
    out: Outbox,
    started: bool,
    interference: InterferenceWatch,
    /// Peers whose robots were alive in the last tick's input (bit i = agent i).
    peers_alive: u64,
    metrics: AgentMetrics,
    received: KindTally,
    arcs: ArcLog,
    goals: GoalLog,
}

impl AgentCore {
    /// A core over `brain`; the strategy starts on the first tick.
    pub fn new(brain: Brain, cfg: CoreConfig) -> Self {
        let nav = Navigator::new(brain.limits, cfg.nav);
        let meter = ArcMeter { from: Some(brain.strategy.position()), ..ArcMeter::default() };
        AgentCore {
            cfg,
            brain,
            nav,
            meter,
            route: Route::new(),
            out: Outbox::new(),
            started: false,
            interference: InterferenceWatch::default(),
            peers_alive: 0,
            metrics: AgentMetrics::new(),
            received: KindTally::default(),
            arcs: ArcLog::default(),
            goals: GoalLog::default(),
        }
    }

    /// The strategy (for tests and reports).
    pub fn strategy(&self) -> &dyn Strategy {
        self.brain.strategy.as_ref()
    }

    /// The protocol counters so far.
    pub fn tasks(&self) -> &TaskCounts {
        &self.metrics.tasks
    }

    /// One control tick.
    pub fn tick(&mut self, input: &TickInput<'_>, output: &mut TickOutput) {
        output.clear();
        let now = input.now;
        if !self.started {
            self.started = true;
            self.brain.strategy.start(now, &mut self.out);
        }
        for msg in input.messages {
            self.receive(now, msg);
        }
        self.notice_departures(now, input.others);
        self.brain.strategy.on_tick(now, &mut self.out);
        if let Some(r) = self.brain.router.as_mut() {
            r.expire(now, &self.brain.graph);
        }
        self.check_interference(input);
        output.command = self.navigate(input, &mut output.notes);
        self.goals.note(now, self.route.goal);
        output.goal = self.route.goal;
        output.interferences = self.metrics.tasks.interferences;
        for e in &self.out.events {
            self.metrics.record(e, input.wall, now);
        }
        // Hand the messages over without copying; the output's cleared buffer comes back.
        std::mem::swap(&mut output.messages, &mut self.out.messages);
        self.out.clear();
    }

    fn receive(&mut self, now: SimTime, msg: &Message) {
        self.received.add(msg.body.kind());
        let t0 = Instant::now();
        let carries_costs = wire_map::carries_costs(msg);
        if let Body::TaskComplete(tc) = &msg.body {
            let g = &self.brain.graph;
            for u in tc.arcs() {
                if (u.arc as usize) < g.arc_count() && u.phi > 2 * g.cost(u.arc) {
                    let (from, to) = (g.arc_from(u.arc), g.arc_to(u.arc));
                    self.arcs.raise(ArcEvent { from, to, at_s: now.as_secs_f64() });
                }
            }
        }
        self.brain.strategy.on_message(now, msg, &mut self.out);
        if carries_costs {
            self.metrics.record_path_update(t0.elapsed().as_micros() as u64);
        }
    }

    /// Peers whose robot the world stopped (crashed, or cut off behind a dead bridge): the
    /// strategy forgets their claims at once instead of waiting for them to go stale.
    fn notice_departures(&mut self, now: SimTime, others: &[(u32, DVec2)]) {
        let alive_now = others.iter().fold(0u64, |m, (i, _)| m | bus::wire::agent_bit(*i));
        let mut gone = self.peers_alive & !alive_now;
        self.peers_alive = alive_now;
        while gone != 0 {
            let peer = gone.trailing_zeros();
            gone &= gone - 1;
            self.brain.strategy.on_peer_gone(now, peer, &mut self.out);
        }
    }

    /// The interference rule: a lower-id robot close by makes the robot report it (the
    /// strategy decides what the report means for its goal) and stand still for the pause.
    fn check_interference(&mut self, input: &TickInput<'_>) {
        let at = [input.pose.position.x, input.pose.position.y];
        let others = input.others.iter().map(|&(id, p)| (id, [p.x, p.y]));
        if self.interference.check(&self.cfg.interference, input.now, self.cfg.agent, at, others) {
            self.metrics.tasks.interferences += 1;
            self.brain.strategy.on_interference(input.now, &mut self.out);
        }
    }

    /// Follow the goal: route changes, one navigator step, and what it found.
    fn navigate(&mut self, input: &TickInput<'_>, notes: &mut Vec<Note>) -> Command {
        let pose = input.pose;
        self.meter.advance(pose.position);
        self.apply_goal(pose.position);
        let (command, event) = if self.interference.paused(input.now) {
            // Stopped after an interference: brake at the robot's own limit and keep the route
            // (the reference robot stops for the pause and then resumes; a strategy that cancels
            // its goal on interference says so with its own goal update).
            (self.nav.hold(self.cfg.dt), NavEvent::None)
        } else {
            let traffic = nearest_traffic(input.others, self.cfg.agent, pose);
            self.nav.step_in_traffic(pose, input.scan, traffic, self.cfg.dt)
        };
        let mut at_vertex = false;
        match event {
            NavEvent::Reached(i) => at_vertex = self.on_reached(input.now, i),
            NavEvent::Blocked(i) => self.on_blocked(input.now, i, pose, notes),
            NavEvent::None => {}
        }
        self.apply_goal(pose.position);
        if !at_vertex {
            self.report_driving(pose.position);
        }
        command
    }

    /// While the robot drives toward a vertex, tell the strategy where it is: the last vertex
    /// reached, the vertex ahead, and the length of the planned route left to it.
    fn report_driving(&mut self, position: DVec2) {
        let Some(i) = self.nav.next_waypoint() else { return };
        let Some((j, ahead)) = self.route.next_vertex_from(i) else { return };
        let left = self.nav.length_to(j, position);
        let last = self.meter.from.unwrap_or_else(|| self.brain.strategy.position());
        self.brain.strategy.on_position(Position { last, toward: Some((ahead, metres_to_cost(left))) });
    }

    fn apply_goal(&mut self, position: DVec2) {
        let start_hint = if self.route.came_back_from_block { self.meter.from } else { None };
        if self.route.apply(&mut self.out, &mut self.brain, &mut self.nav, position, start_hint) {
            self.route.came_back_from_block = false;
        }
    }

    /// A waypoint was reached; true when it is a patrol-graph vertex.
    fn on_reached(&mut self, now: SimTime, waypoint: usize) -> bool {
        let Some(v) = self.route.vertex_at(waypoint) else { return false };
        let strategy = &mut self.brain.strategy;
        if let Some(obs) = self.meter.arrive(v, &self.brain.graph) {
            self.arcs.driven.push(ArcEvent { from: obs.from, to: obs.to, at_s: now.as_secs_f64() });
            strategy.on_arc_observed(obs);
        }
        strategy.on_position(Position::at(v));
        if Some(v) == self.route.goal && self.nav.is_idle() {
            self.metrics.tasks.targets_reached += 1;
            self.route.goal = None;
            strategy.on_arrived(now, v, &mut self.out);
        } else if self.nav.is_idle() && self.route.goal.is_some() {
            // the route ended short of the goal (no path in the agent's graph)
            self.route.goal = None;
            strategy.on_interrupted(now, &mut self.out);
        }
        true
    }

    fn on_blocked(&mut self, now: SimTime, waypoint: usize, pose: Pose, notes: &mut Vec<Note>) {
        self.metrics.tasks.blocked_arcs += 1;
        let next_vertex = self.route.next_vertex_from(waypoint).map(|(_, v)| v);
        if let (Some(from), Some(to)) = (self.meter.from, next_vertex)
            && from != to
        {
            notes.push(Note::ArcBlocked { from, to, at: now, pose });
            let event = ArcEvent { from, to, at_s: now.as_secs_f64() };
            self.arcs.blocked.push(event);
            self.arcs.raise(event);
            if let Some(r) = self.brain.router.as_mut() {
                r.block(from, to, now);
            }
            self.brain.strategy.on_arc_observed(ArcObservation {
                from,
                to,
                length: metres_to_cost(BLOCKED_ARC_METRES),
            });
        }
        // The robot stays where it is, on the near side of the block: it stops (a new goal
        // starts a route back through the last vertex reached) and the strategy learns that it
        // is that far from the last vertex, before it chooses again.
        self.nav.clear_route();
        self.route.goal = None;
        self.route.came_back_from_block = true;
        if let Some(last) = self.meter.from {
            let back = self.way_back(pose.position, last);
            self.brain.strategy.on_position(Position { last, toward: Some((last, metres_to_cost(back))) });
        }
        self.brain.strategy.on_interrupted(now, &mut self.out);
    }

    /// Length of the way from `position` back to `vertex` on the static map (straight when the
    /// map has none).
    fn way_back(&mut self, position: DVec2, vertex: u32) -> f64 {
        let target = vertex_pos(&self.brain.graph, vertex);
        let leg = &mut self.route.leg;
        if !self.brain.planner.plan(position, target, leg) {
            return (target - position).length();
        }
        let mut from = position;
        let mut length = 0.0;
        for &p in leg.iter() {
            length += (p - from).length();
            from = p;
        }
        length
    }

    /// What the core measured, for the agent's report.
    pub fn summary(&self) -> CoreSummary {
        CoreSummary {
            tasks: self.metrics.tasks.clone(),
            received: self.received.counts(),
            arcs_driven: self.arcs.driven.clone(),
            arcs_blocked: self.arcs.blocked.clone(),
            arcs_raised: self.arcs.raised.clone(),
            goals: self.goals.changes.clone(),
            negotiation_wall: Percentiles::of(&self.metrics.negotiation_wall),
            negotiation_sim: Percentiles::of(&self.metrics.negotiation_sim),
            path_update: Percentiles::of(&self.metrics.path_update),
        }
    }
}

/// Tracks the arc being driven and measures its length by integrating the pose.
#[derive(Default)]
struct ArcMeter {
    /// The last vertex reached.
    from: Option<u32>,
    travelled: f64,
    last: Option<DVec2>,
}

impl ArcMeter {
    fn advance(&mut self, p: DVec2) {
        if let Some(l) = self.last {
            self.travelled += (p - l).length();
        }
        self.last = Some(p);
    }

    /// Arrived at `vertex`: the observation of the arc just driven, if it was a graph arc.
    fn arrive(&mut self, vertex: u32, graph: &CsrGraph) -> Option<ArcObservation> {
        let obs = self
            .from
            .filter(|&f| f != vertex && graph.arc_between(f, vertex).is_some())
            .map(|from| ArcObservation { from, to: vertex, length: metres_to_cost(self.travelled) });
        self.from = Some(vertex);
        self.travelled = 0.0;
        obs
    }
}

/// The arc events an agent reports.
#[derive(Default)]
struct ArcLog {
    driven: Vec<ArcEvent>,
    blocked: Vec<ArcEvent>,
    raised: Vec<ArcEvent>,
}

impl ArcLog {
    fn raise(&mut self, e: ArcEvent) {
        if !self.raised.iter().any(|r| r.from == e.from && r.to == e.to) {
            self.raised.push(e);
        }
    }
}

/// The route the navigator follows toward the goal, and the buffers that build it.
struct Route {
    /// The goal vertex being driven to.
    goal: Option<u32>,
    /// For each navigator waypoint, the patrol-graph vertex it is (None for intermediate points).
    vertex_of: Vec<Option<u32>>,
    /// After a blocked arc the next route starts back at the last vertex reached, not at the
    /// nearest one (which may lie behind the obstacle).
    came_back_from_block: bool,
    /// Planned polylines of the arcs driven so far, by (from, to) vertex.
    arc_paths: BTreeMap<(u32, u32), Vec<DVec2>>,
    hops: Vec<u32>,
    points: Vec<DVec2>,
    leg: Vec<DVec2>,
}

impl Route {
    fn new() -> Self {
        Route {
            goal: None,
            vertex_of: Vec::with_capacity(256),
            came_back_from_block: false,
            arc_paths: BTreeMap::new(),
            hops: Vec::with_capacity(64),
            points: Vec::with_capacity(256),
            leg: Vec::with_capacity(64),
        }
    }

    fn vertex_at(&self, waypoint: usize) -> Option<u32> {
        self.vertex_of.get(waypoint).copied().flatten()
    }

    /// The first patrol-graph vertex at or after `waypoint`, with its waypoint index.
    fn next_vertex_from(&self, waypoint: usize) -> Option<(usize, u32)> {
        let rest = self.vertex_of.get(waypoint..)?;
        rest.iter().enumerate().find_map(|(k, v)| v.map(|v| (waypoint + k, v)))
    }

    /// Turn a strategy's goal decision into a route for the navigator: the vertices of the
    /// strategy's shortest path, each leg planned on the occupancy map. `start_hint` is the
    /// vertex to start from instead of the nearest one (after a blocked arc: the last vertex
    /// reached). Returns true when it built a new route.
    fn apply(
        &mut self,
        out: &mut Outbox,
        b: &mut Brain,
        nav: &mut Navigator,
        position: DVec2,
        start_hint: Option<u32>,
    ) -> bool {
        let goal = match std::mem::take(&mut out.goal) {
            GoalUpdate::Unchanged => return false,
            GoalUpdate::Stop => {
                self.goal = None;
                self.vertex_of.clear();
                nav.set_route(std::iter::empty());
                return false;
            }
            GoalUpdate::Go(g) => g,
        };
        if self.goal == Some(goal) && !nav.is_idle() {
            return false;
        }
        // The vertex sequence, from the vertex nearest to the robot (it may be between two).
        let nearest = b.graph.nearest_vertex([position.x, position.y]).unwrap_or(b.strategy.position());
        let from = start_hint.unwrap_or(nearest);
        self.hops.clear();
        self.hops.push(from);
        let mut v = from;
        while v != goal && self.hops.len() <= b.graph.vertex_count() {
            let hop = match &b.router {
                Some(r) => r.next_hop(v, goal),
                None => b.strategy.path_next_hop(v, goal),
            };
            match hop {
                Some(n) => {
                    self.hops.push(n);
                    v = n;
                }
                None => break,
            }
        }
        self.points.clear();
        self.vertex_of.clear();
        // first leg: from where the robot is to the first vertex
        let first = vertex_pos(&b.graph, from);
        if b.planner.plan(position, first, &mut self.leg) {
            for &p in &self.leg[..self.leg.len() - 1] {
                self.points.push(p);
                self.vertex_of.push(None);
            }
        }
        self.points.push(first);
        self.vertex_of.push(Some(from));
        for i in 1..self.hops.len() {
            let (u, w) = (self.hops[i - 1], self.hops[i]);
            let (pu, pw) = (vertex_pos(&b.graph, u), vertex_pos(&b.graph, w));
            let planner = &mut b.planner;
            let path = self.arc_paths.entry((u, w)).or_insert_with(|| {
                let mut p = Vec::new();
                if !planner.plan(pu, pw, &mut p) {
                    p = vec![pw]; // no way on the static map: drive straight, the sensor decides
                }
                p
            });
            for &p in &path[..path.len() - 1] {
                self.points.push(p);
                self.vertex_of.push(None);
            }
            self.points.push(pw);
            self.vertex_of.push(Some(w));
        }
        self.goal = Some(goal);
        nav.set_route(self.points.iter().copied());
        true
    }
}

fn vertex_pos(g: &CsrGraph, v: u32) -> DVec2 {
    let p = g.position(v);
    DVec2::new(p[0], p[1])
}

/// The nearest other robot within the front half-plane's wide cone, for the traffic rules.
fn nearest_traffic(others: &[(u32, DVec2)], me: u32, pose: Pose) -> Option<Traffic> {
    others
        .iter()
        .filter_map(|&(id, p)| {
            let rel = p - pose.position;
            let bearing = crate::nav::wrap_angle(rel.y.atan2(rel.x) - pose.heading);
            (bearing.abs() < TRAFFIC_CONE_RAD).then(|| Traffic {
                distance: rel.length(),
                bearing,
                has_priority: id < me,
            })
        })
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
}

/// Half-width of the cone ahead in which another robot counts as traffic (rad, about 70 deg).
const TRAFFIC_CONE_RAD: f64 = 1.22;
