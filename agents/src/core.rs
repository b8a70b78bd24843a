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
//! The body also watches itself ([`crate::watchdog`]): distance driven, idle spells and their
//! reasons, stuck spells (a warning after a minute, giving up after five).
//!
//! Steady-state ticks allocate nothing: every buffer is reused (a new goal reuses the route's
//! buffers; only the first drive of an arc plans and caches its polyline).

use std::time::Instant;

use allocation::graph::{CsrGraph, metres_to_cost};
use allocation::interference::{InterferenceRule, InterferenceWatch};
use allocation::message::{ArcObservation, Position};
use allocation::{Body, Message, Outbox, Strategy};
use glam::DVec2;
use scenario::time::SimTime;

pub use crate::brain::Brain;
use crate::metrics::{
    AgentMetrics, ArcEvent, GoalChange, GoalLog, KindCounts, KindTally, Percentiles, TaskCounts,
};
use crate::nav::{Command, NavEvent, NavParams, Navigator, Pose, ScanView, TRAFFIC_RANGE_M, Traffic};
pub use crate::notes::Note;
use crate::route::{Applied, Route, vertex_pos};
use crate::router::BLOCKED_ARC_METRES;
use crate::watchdog::{Finding, IdleReason, Observation, StuckRule, Watchdog, free_space};
use crate::wire_map;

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
    /// When the robot counts as stuck, and when it gives up.
    pub stuck: StuckRule,
    /// A robot that finds the only exit of a dead-end vertex blocked within this distance (m)
    /// of the vertex keeps recovering instead of marking it blocked (marking it leaves it no
    /// way out, and the cause is usually its own manoeuvring, not the arc). 0: mark it like any
    /// other arc.
    pub dead_end_radius_m: f64,
    /// In and out of a dead end the robot coming out has right of way (off: the lower id goes
    /// first everywhere).
    pub dead_end_right_of_way: bool,
}

impl CoreConfig {
    /// The defaults for agent `agent` with control period `dt` (s).
    pub fn new(agent: u32, dt: f64) -> Self {
        CoreConfig {
            agent,
            dt,
            nav: NavParams::default(),
            interference: InterferenceRule::default(),
            stuck: StuckRule::default(),
            dead_end_radius_m: 1.0,
            dead_end_right_of_way: true,
        }
    }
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
    /// The robot was stuck too long: the agent gives up (the last note says why).
    pub gave_up: bool,
}

impl Default for TickOutput {
    fn default() -> Self {
        TickOutput {
            command: Command::default(),
            goal: None,
            interferences: 0,
            messages: Vec::with_capacity(64),
            notes: Vec::with_capacity(4),
            gave_up: false,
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
        self.gave_up = false;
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
    pub distance_m: f64,
    pub idle_s: f64,
    pub stuck_s: f64,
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
    peers_alive: bus::wire::AgentSet,
    metrics: AgentMetrics,
    received: KindTally,
    arcs: ArcLog,
    goals: GoalLog,
    watchdog: Watchdog,
    /// The dead-end vertex the robot was last noted failing to leave (one note per vertex and
    /// spell).
    dead_end_noted: Option<u32>,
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
            route: Route::default(),
            out: Outbox::new(),
            started: false,
            interference: InterferenceWatch::default(),
            peers_alive: bus::wire::AgentSet::EMPTY,
            metrics: AgentMetrics::new(),
            received: KindTally::default(),
            arcs: ArcLog::default(),
            goals: GoalLog::default(),
            watchdog: Watchdog::new(cfg.stuck),
            dead_end_noted: None,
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
        let at_vertex = self.navigate(input, output);
        self.watch(input, at_vertex, output);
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
        let alive_now =
            others.iter().fold(bus::wire::AgentSet::EMPTY, |m, (i, _)| m | bus::wire::agent_bit(*i));
        let gone = self.peers_alive.without(alive_now);
        self.peers_alive = alive_now;
        for peer in gone {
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

    /// Follow the goal: route changes, one navigator step, and what it found. True when a
    /// patrol-graph vertex was reached.
    fn navigate(&mut self, input: &TickInput<'_>, output: &mut TickOutput) -> bool {
        let pose = input.pose;
        self.meter.advance(pose.position);
        self.apply_goal(input.now, pose.position);
        let (command, event) = if self.interference.paused(input.now) {
            // Stopped after an interference: brake at the robot's own limit and keep the route
            // (the reference robot stops for the pause and then resumes; a strategy that cancels
            // its goal on interference says so with its own goal update).
            (self.nav.hold(self.cfg.dt), NavEvent::None)
        } else {
            let rule = self.right_of_way();
            let radius = self.brain.limits.radius;
            let traffic = nearest_traffic(input.others, self.cfg.agent, pose, rule, input.scan, radius);
            self.nav.step_in_traffic(pose, input.scan, traffic, self.cfg.dt)
        };
        output.command = command;
        let mut at_vertex = false;
        match event {
            NavEvent::Reached(i) => at_vertex = self.on_reached(input.now, i),
            NavEvent::Blocked(i) => self.on_blocked(input.now, i, pose, &mut output.notes),
            NavEvent::Replan(i) => {
                self.route.replan(&mut self.brain, &mut self.nav, pose.position, i, false);
            }
            NavEvent::None => {}
        }
        self.apply_goal(input.now, pose.position);
        if !self.interference.paused(input.now) {
            self.route.end_pause(&mut self.nav);
        }
        if !at_vertex {
            self.report_driving(pose.position);
        }
        at_vertex
    }

    /// The body's health check of this tick (see [`crate::watchdog`]).
    fn watch(&mut self, input: &TickInput<'_>, at_vertex: bool, output: &mut TickOutput) {
        let pose = input.pose;
        let rule = self.cfg.stuck;
        let free = free_space(input.scan, self.brain.limits.radius, rule.free_space_m);
        let has_goal = self.route.goal.is_some();
        let waiting = self.interference.paused(input.now);
        let (now, goal) = (input.now, self.route.goal);
        let seen = Observation {
            position: pose.position,
            has_goal,
            waiting,
            progressed: at_vertex,
            free_space: free,
        };
        let finding = self.watchdog.observe(now, self.cfg.dt, seen);
        let note = match finding {
            Finding::Fine => return,
            Finding::Idle { since, reason } => Note::Idle { since, reason, pose },
            Finding::Stuck { since } => Note::Stuck { since, at: now, goal, pose },
            Finding::Unstuck { after_s } => Note::Unstuck { at: now, after_s },
            Finding::GiveUp { since } => {
                output.gave_up = true;
                Note::GiveUp { since, at: now, goal, pose }
            }
        };
        output.notes.push(note);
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

    fn apply_goal(&mut self, now: SimTime, position: DVec2) {
        let start_hint = if self.route.came_back_from_block { self.meter.from } else { None };
        let pausing = self.interference.paused(now);
        match self.route.apply(&mut self.out, &mut self.brain, &mut self.nav, position, start_hint, pausing) {
            Applied::NewRoute => self.route.came_back_from_block = false,
            Applied::Resumed => {}
            Applied::Stopped => {
                self.watchdog.idle_reason = if self.interference.paused(now) {
                    IdleReason::Interference
                } else {
                    IdleReason::Dropped
                };
            }
            Applied::Unchanged => {}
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
        self.dead_end_noted = None;
        if Some(v) == self.route.goal && self.nav.is_idle() {
            self.metrics.tasks.targets_reached += 1;
            self.route.goal = None;
            self.watchdog.idle_reason = IdleReason::Arrived(v);
            strategy.on_arrived(now, v, &mut self.out);
        } else if let Some(goal) = self.route.goal.filter(|_| self.nav.is_idle()) {
            // the route ended short of the goal (no path in the agent's graph)
            self.route.goal = None;
            self.watchdog.idle_reason = IdleReason::NoPath(goal);
            strategy.on_interrupted(now, &mut self.out);
        }
        true
    }

    /// The traffic rule for the arc being driven: in and out of a dead end (a vertex with one
    /// neighbour) the robot coming out goes first, whatever the ids (two robots meeting in a
    /// dead-end corridor one robot wide could otherwise wait for each other forever).
    fn right_of_way(&self) -> RightOfWay {
        let g = &self.brain.graph;
        let ahead = self.nav.next_waypoint().and_then(|i| self.route.next_vertex_from(i)).map(|(_, v)| v);
        let (Some(last), Some(ahead)) = (self.meter.from, ahead) else { return RightOfWay::ById };
        if !self.cfg.dead_end_right_of_way || last == ahead {
            RightOfWay::ById
        } else if g.out_arcs(ahead).len() == 1 {
            RightOfWay::GiveWay
        } else if g.out_arcs(last).len() == 1 {
            RightOfWay::Go
        } else {
            RightOfWay::ById
        }
    }

    /// Whether the arc `from -> to` is the only way out of `from`, and the robot (at `position`)
    /// is still at `from`: the dead-end case of [`CoreConfig::dead_end_radius_m`].
    fn leaving_dead_end(&self, from: u32, to: u32, position: DVec2) -> bool {
        let g = &self.brain.graph;
        let radius = self.cfg.dead_end_radius_m;
        radius > 0.0
            && g.out_arcs(from).len() == 1
            && g.arc_between(from, to).is_some()
            && (position - vertex_pos(g, from)).length() <= radius
    }

    fn on_blocked(&mut self, now: SimTime, waypoint: usize, pose: Pose, notes: &mut Vec<Note>) {
        let next_vertex = self.route.next_vertex_from(waypoint).map(|(_, v)| v);
        if let (Some(from), Some(to)) = (self.meter.from, next_vertex)
            && self.leaving_dead_end(from, to, pose.position)
        {
            // Keep the goal and try again from here, with a new recovery allowance; the
            // watchdog reports the robot if it never gets out.
            if self.dead_end_noted != Some(from) {
                self.dead_end_noted = Some(from);
                notes.push(Note::DeadEnd { vertex: from, toward: to, at: now, pose });
            }
            self.route.replan(&mut self.brain, &mut self.nav, pose.position, waypoint, true);
            return;
        }
        self.metrics.tasks.blocked_arcs += 1;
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
        self.route.drop_route(&mut self.nav);
        self.route.came_back_from_block = true;
        self.watchdog.idle_reason = match (self.meter.from, next_vertex) {
            (Some(from), Some(to)) => IdleReason::Blocked(from, to),
            _ => IdleReason::Dropped,
        };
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
            distance_m: self.watchdog.distance_m,
            idle_s: self.watchdog.idle_s,
            stuck_s: self.watchdog.stuck_s,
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

/// Who gives way to the robot ahead.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RightOfWay {
    /// The lower id goes first.
    ById,
    /// This robot drives into a dead end: whoever is ahead is coming out (or sits at its end),
    /// and cannot give way.
    GiveWay,
    /// This robot comes out of a dead end: it has no room to give way.
    Go,
}

/// The nearest other robot within the front half-plane's wide cone, for the traffic rules;
/// robots the scan shows to be behind a wall are not traffic (two robots on either side of a
/// closed door would otherwise wait for each other forever), nor are robots at
/// [`TRAFFIC_RANGE_M`] or farther: the rules ignore them, so their bearings are not computed.
fn nearest_traffic(
    others: &[(u32, DVec2)],
    me: u32,
    pose: Pose,
    rule: RightOfWay,
    scan: Option<ScanView<'_>>,
    radius: f64,
) -> Option<Traffic> {
    others
        .iter()
        .filter_map(|&(id, p)| {
            let rel = p - pose.position;
            let distance = rel.length();
            if distance >= TRAFFIC_RANGE_M {
                return None;
            }
            let bearing = crate::nav::wrap_angle(rel.y.atan2(rel.x) - pose.heading);
            let has_priority = match rule {
                RightOfWay::ById => id < me,
                RightOfWay::GiveWay => true,
                RightOfWay::Go => false,
            };
            let visible = scan.is_none_or(|s| !occluded(s, bearing, distance - radius));
            // coming out of a dead end, it cannot give way: this robot clears the way
            let must_clear = rule == RightOfWay::GiveWay;
            (bearing.abs() < TRAFFIC_CONE_RAD && visible).then_some(Traffic {
                distance,
                bearing,
                has_priority,
                must_clear,
            })
        })
        .min_by(|a, b| a.distance.total_cmp(&b.distance))
}

/// Whether the scan sees something clearly nearer than `near_side` (m) at `bearing` (robot
/// frame): the beams around it all end before. Unknown (outside the scan's view): false.
fn occluded(scan: ScanView<'_>, bearing: f64, near_side: f64) -> bool {
    let inc = scan.angle_increment as f64;
    if inc <= 0.0 {
        return false;
    }
    let i = ((crate::nav::wrap_angle(bearing - scan.angle_min as f64)) / inc).round() as i64;
    let n = scan.ranges.len() as i64;
    let seen = (i - 1..=i + 1).filter(|&k| (0..n).contains(&k)).map(|k| scan.ranges[k as usize]);
    let mut any = false;
    for r in seen {
        any = true;
        if !r.is_finite() || r >= scan.range_max || r as f64 >= near_side - OCCLUSION_MARGIN_M {
            return false;
        }
    }
    any
}

/// A return this much (m) before another robot's near side is something between the two.
const OCCLUSION_MARGIN_M: f64 = 0.15;

/// Half-width of the cone ahead in which another robot counts as traffic (rad, about 70 deg).
const TRAFFIC_CONE_RAD: f64 = 1.22;
