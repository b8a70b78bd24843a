//! In-process multi-agent simulation for tests and fast experiments.
//!
//! Agents move along graph arcs at their own speeds (no physics, no obstacles), deciding with the
//! same [`Strategy`] code the agent process runs. Messages pass through an in-memory bus that
//! applies the bus's fault model ([`scenario::faults::FaultInjector`], one per sender, receivers
//! planned in ascending id order) and delivers one tick after sending plus any injected latency.
//! Everything is seeded: the same configuration gives the same result.
//!
//! The simulation is the robots' body: it applies the interference rule to every method
//! (`crate::interference`), tells each strategy where its robot is (`Strategy::on_position`,
//! every step while it drives an arc) and records visits of the goals reached.
//!
//! Optional dynamics stand in for the paper's moved walls: every `period`, a seeded set of
//! edges becomes `factor` times longer (the previous set is restored), so observed arc lengths
//! differ from the map's.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::faults::{Delivery, FaultCounters, FaultInjector, FaultModel};
use scenario::time::{SimDuration, SimTime};

use crate::capability::{self, CapabilityModel, TaskDescription};
use crate::graph::{Cost, CsrGraph};
use crate::interference::InterferenceWatch;
use crate::message::{
    AgentId, ArcObservation, GoalUpdate, Message, Outbox, Outcome, Position, ProtocolEvent, Recipient,
};
use crate::method::{AgentSetup, Method, build};
use crate::method_params::MethodParams;
use crate::monitor::Monitor;
use crate::strategy::Strategy;

/// One simulated robot.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// m/s
    pub velocity: f64,
    /// The mass capability (paper's Table 2 units).
    pub mass: f64,
    pub start: u32,
}

/// Moving-wall stand-in: see the module doc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dynamics {
    pub period: SimDuration,
    pub edges: usize,
    pub factor: f64,
}

#[derive(Clone, Debug)]
pub struct SimConfig {
    pub method: Method,
    pub robots: Vec<RobotSpec>,
    pub duration: SimDuration,
    /// Control period: strategies are ticked and robots moved once per tick.
    pub tick: SimDuration,
    pub seed: u64,
    pub faults: FaultModel,
    pub task: TaskDescription,
    /// Every method's parameters and the body's interference rule (applied to every method).
    pub params: MethodParams,
    pub dynamics: Option<Dynamics>,
    /// A visit counts as an unresolved duplicate if another robot still heads for the same target,
    /// with a goal set before the visit, this long after it.
    pub duplicate_grace: SimDuration,
}

impl SimConfig {
    /// Defaults: 100 ms ticks, no faults, the shipped patrolling task, 30 simulated minutes.
    pub fn new(method: Method, robots: Vec<RobotSpec>, seed: u64) -> Self {
        let task =
            crate::ontology::parse_task(crate::ontology::PATROLLING_OWL, "patrolling.owl", "Patrolling")
                .expect("shipped ontology parses");
        SimConfig {
            method,
            robots,
            duration: SimDuration::from_secs(1800),
            tick: SimDuration::from_millis(100),
            seed,
            faults: FaultModel::none(),
            task,
            params: MethodParams::default(),
            dynamics: None,
            duplicate_grace: SimDuration::from_secs(5),
        }
    }
}

/// Why a simulation could not start.
#[derive(Clone, Debug, PartialEq)]
pub enum SimError {
    NoRobots,
    /// The paper's virtual experiment has teams of 2, 4 or 6 robots.
    UnsupportedTeam(usize),
    BadStart {
        robot: usize,
        vertex: u32,
    },
    BadVelocity {
        robot: usize,
        velocity: f64,
    },
    /// `run_with` needs one strategy per robot.
    StrategyCount {
        robots: usize,
        strategies: usize,
    },
}

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimError::NoRobots => write!(f, "no robots to simulate"),
            SimError::UnsupportedTeam(n) => {
                write!(f, "the paper's virtual teams have 2, 4 or 6 robots, not {n}")
            }
            SimError::BadStart { robot, vertex } => {
                write!(f, "robot {robot}: start vertex {vertex} is not in the graph")
            }
            SimError::BadVelocity { robot, velocity } => {
                write!(f, "robot {robot}: velocity {velocity} m/s must be positive")
            }
            SimError::StrategyCount { robots, strategies } => {
                write!(f, "{robots} robots need {robots} strategies, not {strategies}")
            }
        }
    }
}

impl std::error::Error for SimError {}

/// Counts of protocol events over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EventCounts {
    pub negotiations: u64,
    pub self_allocated: u64,
    pub awarded: u64,
    pub lost_ack_self_allocations: u64,
    pub takeovers: u64,
    pub retransmissions: u64,
    pub duplicates_detected: u64,
    pub interruptions: u64,
    /// Interferences (the body's rule, every method).
    pub interferences: u64,
    pub messages_sent: u64,
}

#[derive(Clone, Debug)]
pub struct SimResult {
    pub method: Method,
    pub monitor: Monitor,
    pub events: EventCounts,
    pub faults: FaultCounters,
    /// Visits after which another robot kept heading for the same target (see `duplicate_grace`).
    pub unresolved_duplicates: usize,
    /// Per robot: fraction of ticks it had no goal.
    pub idle_fraction: Vec<f64>,
    /// Per robot: metres driven.
    pub distance_m: Vec<f64>,
}

#[derive(Clone, Copy, Debug)]
enum Place {
    At(u32),
    OnArc { from: u32, to: u32, left: Cost, len: Cost },
}

struct Bus {
    injectors: Vec<FaultInjector>,
    heap: BinaryHeap<Reverse<(SimTime, u64, usize, u32)>>,
    slab: Vec<Option<Message>>,
    free: Vec<usize>,
    seq: u64,
    tick: SimDuration,
    n: u32,
    events: EventCounts,
    goal_set_at: Vec<SimTime>,
}

impl Bus {
    fn route(&mut self, from: usize, now: SimTime, out: &mut Outbox) {
        for msg in &out.messages {
            self.events.messages_sent += 1;
            let kind = msg.body.kind();
            let (lo, hi) = match msg.to {
                Recipient::All => (0, self.n),
                Recipient::One(j) => (j, (j + 1).min(self.n)),
            };
            for j in lo..hi {
                if j as usize == from {
                    continue;
                }
                if let Delivery::Deliver { extra_delay, copies } = self.injectors[from].plan(kind, j, now) {
                    for _ in 0..copies {
                        let slot = match self.free.pop() {
                            Some(s) => {
                                self.slab[s] = Some(msg.clone());
                                s
                            }
                            None => {
                                self.slab.push(Some(msg.clone()));
                                self.slab.len() - 1
                            }
                        };
                        self.seq += 1;
                        self.heap.push(Reverse((now + self.tick + extra_delay, self.seq, slot, j)));
                    }
                }
            }
        }
        for e in &out.events {
            let c = &mut self.events;
            match e {
                ProtocolEvent::NegotiationStarted { .. } => c.negotiations += 1,
                ProtocolEvent::NegotiationDecided { outcome: Outcome::SelfAllocated, .. } => {
                    c.self_allocated += 1
                }
                ProtocolEvent::NegotiationDecided { outcome: Outcome::Awarded { .. }, .. } => c.awarded += 1,
                ProtocolEvent::SelfAllocatedAfterLostAck { .. } => c.lost_ack_self_allocations += 1,
                ProtocolEvent::TakenOver { .. } => c.takeovers += 1,
                ProtocolEvent::Retransmission { .. } => c.retransmissions += 1,
                ProtocolEvent::DuplicateDetected { .. } => c.duplicates_detected += 1,
                ProtocolEvent::Interrupted { .. } => c.interruptions += 1,
                ProtocolEvent::Allocated { .. } => {}
            }
        }
        if out.goal != GoalUpdate::Unchanged {
            self.goal_set_at[from] = now;
        }
        out.clear();
    }
}

/// Run one simulation of `cfg` on `graph` (the map's costs are the true arc lengths, changed by
/// `cfg.dynamics` if set).
pub fn run(graph: &CsrGraph, cfg: &SimConfig) -> Result<SimResult, SimError> {
    validate(graph, cfg)?;
    let n = cfg.robots.len();
    let mut agents: Vec<Box<dyn Strategy>> = Vec::with_capacity(n);
    for (i, r) in cfg.robots.iter().enumerate() {
        let model = CapabilityModel::virtual_robot(r.velocity, r.mass);
        let setup = AgentSetup {
            id: i as AgentId,
            n_agents: n as u32,
            graph: graph.clone(),
            start: r.start,
            velocity: r.velocity,
            score: capability::score(&cfg.task, &model),
            params: cfg.params.clone(),
        };
        agents.push(build(cfg.method, setup));
    }
    run_with(graph, cfg, agents)
}

/// Run one simulation with the given strategies, one per robot of `cfg.robots` in id order
/// (`cfg.method` only labels the result).
pub fn run_with(
    graph: &CsrGraph,
    cfg: &SimConfig,
    agents: Vec<Box<dyn Strategy>>,
) -> Result<SimResult, SimError> {
    validate(graph, cfg)?;
    if agents.len() != cfg.robots.len() {
        return Err(SimError::StrategyCount { robots: cfg.robots.len(), strategies: agents.len() });
    }
    let mut sim = Sim::new(graph, cfg, agents);
    let end = SimTime::ZERO + cfg.duration;
    while sim.now < end {
        sim.step();
    }
    Ok(sim.finish())
}

fn validate(graph: &CsrGraph, cfg: &SimConfig) -> Result<(), SimError> {
    if cfg.robots.is_empty() {
        return Err(SimError::NoRobots);
    }
    for (i, r) in cfg.robots.iter().enumerate() {
        if r.start as usize >= graph.vertex_count() {
            return Err(SimError::BadStart { robot: i, vertex: r.start });
        }
        if !(r.velocity > 0.0 && r.velocity.is_finite()) {
            return Err(SimError::BadVelocity { robot: i, velocity: r.velocity });
        }
    }
    Ok(())
}

/// The state of one run.
struct Sim<'a> {
    graph: &'a CsrGraph,
    cfg: &'a SimConfig,
    agents: Vec<Box<dyn Strategy>>,
    bus: Bus,
    /// True arc lengths (the map's, changed by the dynamics).
    truth: Vec<Cost>,
    changed: Vec<usize>,
    rng: ChaCha8Rng,
    next_dynamics: Option<SimTime>,
    monitor: Monitor,
    places: Vec<Place>,
    watches: Vec<InterferenceWatch>,
    recent: VecDeque<(SimTime, usize, u32)>,
    unresolved: usize,
    out: Outbox,
    idle_ticks: Vec<u64>,
    driven: Vec<u64>,
    ticks: u64,
    now: SimTime,
}

impl<'a> Sim<'a> {
    fn new(graph: &'a CsrGraph, cfg: &'a SimConfig, agents: Vec<Box<dyn Strategy>>) -> Self {
        let n = agents.len();
        let mut sim = Sim {
            graph,
            cfg,
            agents,
            bus: Bus {
                injectors: (0..n).map(|i| FaultInjector::new(&cfg.faults, cfg.seed, i as u32)).collect(),
                heap: BinaryHeap::new(),
                slab: Vec::new(),
                free: Vec::new(),
                seq: 0,
                tick: cfg.tick,
                n: n as u32,
                events: EventCounts::default(),
                goal_set_at: vec![SimTime::ZERO; n],
            },
            truth: graph.costs().to_vec(),
            changed: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5a0d_e5a0_de00_0001),
            next_dynamics: cfg.dynamics.map(|d| SimTime::ZERO + d.period),
            monitor: Monitor::new(graph.vertex_count()),
            places: cfg.robots.iter().map(|r| Place::At(r.start)).collect(),
            watches: vec![InterferenceWatch::default(); n],
            recent: VecDeque::new(),
            unresolved: 0,
            out: Outbox::new(),
            idle_ticks: vec![0; n],
            driven: vec![0; n],
            ticks: 0,
            now: SimTime::ZERO,
        };
        for (i, r) in cfg.robots.iter().enumerate() {
            // Every robot reports its start vertex reached at the start (the reference's first
            // goal complete; the world's monitor counts a robot starting inside a target too).
            sim.monitor.record(SimTime::ZERO, i as AgentId, r.start);
        }
        for i in 0..n {
            sim.agents[i].start(SimTime::ZERO, &mut sim.out);
            sim.bus.route(i, SimTime::ZERO, &mut sim.out);
        }
        sim
    }

    /// One control period: walls, messages, strategy ticks, interference, motion, duplicates.
    fn step(&mut self) {
        self.now += self.cfg.tick;
        self.move_walls();
        self.deliver();
        for i in 0..self.agents.len() {
            self.agents[i].on_tick(self.now, &mut self.out);
            self.bus.route(i, self.now, &mut self.out);
        }
        self.ticks += 1;
        self.interference();
        for i in 0..self.agents.len() {
            self.drive(i);
        }
        self.count_unresolved_duplicates();
    }

    fn move_walls(&mut self) {
        let (Some(d), Some(t)) = (self.cfg.dynamics, self.next_dynamics) else { return };
        if self.now < t {
            return;
        }
        let graph = self.graph;
        for &e in &self.changed {
            for a in graph.edge_arcs(e) {
                self.truth[a as usize] = graph.cost(a);
            }
        }
        self.changed.clear();
        for _ in 0..d.edges.min(graph.edge_count()) {
            let e = self.rng.random_range(0..graph.edge_count());
            self.changed.push(e);
            for a in graph.edge_arcs(e) {
                self.truth[a as usize] =
                    crate::graph::metres_to_cost(crate::graph::cost_to_metres(graph.cost(a)) * d.factor);
            }
        }
        self.next_dynamics = Some(t + d.period);
    }

    fn deliver(&mut self) {
        while let Some(&Reverse((at, _, slot, to))) = self.bus.heap.peek() {
            if at > self.now {
                break;
            }
            self.bus.heap.pop();
            let msg = self.bus.slab[slot].take().expect("queued message");
            self.bus.free.push(slot);
            self.agents[to as usize].on_message(self.now, &msg, &mut self.out);
            self.bus.route(to as usize, self.now, &mut self.out);
        }
    }

    /// The reference's interference rule, for every method alike (`crate::interference`): a
    /// robot driving a goal checks against everyone's positions at the start of this step.
    fn interference(&mut self) {
        let (graph, places) = (self.graph, &self.places);
        for i in 0..self.agents.len() {
            if self.agents[i].goal().is_none() || self.watches[i].paused(self.now) {
                continue;
            }
            let others = places
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, &p)| (j as AgentId, place_xy(graph, p)));
            let me = place_xy(graph, places[i]);
            if self.watches[i].check(&self.cfg.params.interference, self.now, i as AgentId, me, others) {
                self.bus.events.interferences += 1;
                self.agents[i].on_interference(self.now, &mut self.out);
                self.bus.route(i, self.now, &mut self.out);
            }
        }
    }

    /// Move robot `i` for one step toward its strategy's goal (not while it is paused).
    fn drive(&mut self, i: usize) {
        let now = self.now;
        let a = &mut self.agents[i];
        if a.goal().is_none() {
            self.idle_ticks[i] += 1;
        }
        if self.watches[i].paused(now) {
            return;
        }
        // Rounded: 0.5 m/s * 0.1 s is 49999.99... micrometres in floating point.
        let mut budget = (self.cfg.robots[i].velocity * self.cfg.tick.as_secs_f64() * 1e6).round() as Cost;
        for _ in 0..64 {
            match self.places[i] {
                Place::At(v) => {
                    let Some(goal) = a.goal() else { break };
                    if goal == v {
                        a.on_arrived(now, v, &mut self.out);
                        self.monitor.record(now, i as AgentId, v);
                        self.recent.push_back((now, i, v));
                        self.bus.route(i, now, &mut self.out);
                        if a.goal() == Some(v) {
                            break;
                        }
                        continue;
                    }
                    let arc = a.path_next_hop(v, goal).and_then(|h| self.graph.arc_between(v, h));
                    match arc {
                        Some(arc) => {
                            let len = self.truth[arc as usize];
                            self.places[i] =
                                Place::OnArc { from: v, to: self.graph.arc_to(arc), left: len, len };
                        }
                        None => {
                            a.on_interrupted(now, &mut self.out);
                            self.bus.route(i, now, &mut self.out);
                            break;
                        }
                    }
                }
                Place::OnArc { from, to, left, len } => {
                    if left > budget {
                        let left = left - budget;
                        self.places[i] = Place::OnArc { from, to, left, len };
                        self.driven[i] += budget;
                        a.on_position(Position { last: from, toward: Some((to, left)) });
                        break;
                    }
                    self.driven[i] += left;
                    budget -= left;
                    self.places[i] = Place::At(to);
                    a.on_arc_observed(ArcObservation { from, to, length: len });
                    a.on_position(Position::at(to));
                }
            }
        }
    }

    fn count_unresolved_duplicates(&mut self) {
        while let Some(&(t, robot, v)) = self.recent.front() {
            if t + self.cfg.duplicate_grace > self.now {
                break;
            }
            self.recent.pop_front();
            for (j, a) in self.agents.iter().enumerate() {
                if j != robot && a.goal() == Some(v) && self.bus.goal_set_at[j] < t {
                    self.unresolved += 1;
                }
            }
        }
    }

    fn finish(self) -> SimResult {
        let mut faults = FaultCounters::default();
        for inj in &self.bus.injectors {
            faults.merge(inj.counters());
        }
        let ticks = self.ticks.max(1) as f64;
        SimResult {
            method: self.cfg.method,
            monitor: self.monitor,
            events: self.bus.events,
            faults,
            unresolved_duplicates: self.unresolved,
            idle_fraction: self.idle_ticks.iter().map(|&t| t as f64 / ticks).collect(),
            distance_m: self.driven.iter().map(|&d| crate::graph::cost_to_metres(d)).collect(),
        }
    }
}

/// Where a robot is, metres (interpolated along the arc it drives).
fn place_xy(graph: &CsrGraph, p: Place) -> [f64; 2] {
    match p {
        Place::At(v) => graph.position(v),
        Place::OnArc { from, to, left, len } => {
            let (a, b) = (graph.position(from), graph.position(to));
            let f = 1.0 - left as f64 / len.max(1) as f64;
            [a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f]
        }
    }
}

/// The paper's Table 2 virtual robots (velocity m/s, mass), in robot order.
pub const TABLE2_VIRTUAL: [(f64, f64); 6] =
    [(0.4, 0.10), (0.15, 0.01), (0.4, 0.01), (0.1, 0.20), (0.4, 0.10), (0.15, 0.01)];

/// Start poses (m) of the patrolling simulator on Cumberland for 2, 4 and 6 robots
/// (scenario/maps/initial_poses.txt).
pub fn cumberland_start_poses(n: usize) -> Option<&'static [[f64; 2]]> {
    const P2: [[f64; 2]; 2] = [[22.8, 21.975], [2.325, 21.675]];
    const P4: [[f64; 2]; 4] = [[49.875, 11.325], [2.325, 21.675], [22.8, 21.975], [26.25, 18.525]];
    const P6: [[f64; 2]; 6] =
        [[38.625, 16.5], [26.25, 18.525], [46.0, 24.5], [2.325, 21.675], [21.525, 25.05], [23.1, 12.0]];
    match n {
        2 => Some(&P2),
        4 => Some(&P4),
        6 => Some(&P6),
        _ => None,
    }
}

/// The paper's virtual team of `n` robots (2, 4 or 6) on Cumberland: Table 2 capabilities, each
/// starting at the graph vertex nearest its simulator start pose.
pub fn paper_virtual_team(graph: &CsrGraph, n: usize) -> Option<Vec<RobotSpec>> {
    let poses = cumberland_start_poses(n)?;
    Some(
        poses
            .iter()
            .zip(TABLE2_VIRTUAL)
            .map(|(p, (velocity, mass))| RobotSpec {
                velocity,
                mass,
                start: graph.nearest_vertex(*p).unwrap_or(0),
            })
            .collect(),
    )
}
