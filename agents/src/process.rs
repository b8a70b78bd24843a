//! The agent process: one OS process per robot.
//!
//! It loads the scenario, builds its own capability model (its URDF and declared capabilities,
//! scored against the task description of an OWL file), runs its allocation strategy, drives its
//! robot along the patrol graph with [`crate::nav`], and takes part in the world's clock:
//!
//! - lockstep: it wakes once per control tick (one wake-up carries everything the tick
//!   delivers), handles the coordination messages due by then, acts, publishes its velocity
//!   command and coordination messages (delivered one control tick later plus injected latency),
//!   and reports "tick done";
//! - realtime: the same per tick, and coordination messages are delivered as soon as they are due
//!   (the sender wakes its receivers), with sim time between ticks extrapolated from the wall
//!   clock.
//!
//! It exits 0 on the world's final tick, on SIGTERM/SIGINT, or when the world has gone away,
//! writing `agent-<id>.json` (see [`crate::metrics`]) into the trial folder first.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use allocation::capability::{CapabilityModel, score};
use allocation::graph::{CsrGraph, metres_to_cost};
use allocation::message::{ArcObservation, Position};
use allocation::{AgentSetup, GoalUpdate, Method, Outbox, Strategy};
use bus::faults::{FaultConfig, FaultInjector, FaultModel};
use bus::wire::{
    self, ClockTick, Coordination, IdlenessBroadcast, LaserScan, RobotPoses, TickDone, VelocityCommand,
};
use bus::{BusNode, WaitOutcome};
use glam::DVec2;
use scenario::spec::Scenario;
use scenario::time::{SimDuration, SimTime};

use crate::gridpath::GridPlanner;
use crate::metrics::{AgentMetrics, AgentReport, ArcEvent, GoalLog, Percentiles};
use crate::nav::{Limits, NavEvent, NavParams, Navigator, Pose, ScanView, Traffic};
use crate::wire_map;

pub use scenario::time::ClockMode;

/// What the agent process is told to do (its command line, parsed).
#[derive(Clone, Debug)]
pub struct AgentOptions {
    pub scenario: PathBuf,
    pub run_id: u64,
    pub agent: u32,
    pub team_size: u32,
    pub method: Method,
    pub seed: u64,
    pub clock: ClockMode,
    pub out: PathBuf,
    /// A TOML file holding a `[faults]` table that replaces the scenario's.
    pub faults: Option<PathBuf>,
    /// An OWL task description replacing the shipped patrolling one.
    pub task: Option<PathBuf>,
    /// Restarted after a crash: starts from the nearest vertex with no memory.
    pub restarted: bool,
    /// Crash fault: SIGKILL itself on the first control tick at or after this sim time.
    pub sigkill_at: Option<SimDuration>,
    /// Busy-poll instead of blocking (latency measurements only).
    pub spin: bool,
}

/// Why an agent could not run.
#[derive(Debug)]
pub struct AgentError(pub String);

impl fmt::Display for AgentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for AgentError {}

macro_rules! fail {
    ($($t:tt)*) => { AgentError(format!($($t)*)) };
}

/// Read a `[faults]` table from a TOML file.
pub fn load_faults_file(path: &Path) -> Result<FaultConfig, AgentError> {
    #[derive(serde::Deserialize)]
    struct FaultsFile {
        #[serde(default)]
        faults: Option<FaultConfig>,
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| fail!("{}: cannot read fault file: {e}", path.display()))?;
    let parsed: FaultsFile = toml::from_str(&text).map_err(|e| fail!("{}: {e}", path.display()))?;
    Ok(parsed.faults.unwrap_or_default())
}

/// The strategy and everything it was built from.
pub struct Brain {
    pub strategy: Box<dyn Strategy>,
    pub graph: CsrGraph,
    pub limits: Limits,
    /// Plans each leg on the static occupancy map (graph edges are not straight lines).
    pub planner: GridPlanner,
    /// Planned polylines of the arcs driven so far, by (from, to) vertex.
    pub arc_paths: BTreeMap<(u32, u32), Vec<DVec2>>,
    /// The baselines' routing memory of blocked edges (None for SAUDE, which routes itself).
    pub router: Option<Router>,
}

/// Build this agent's strategy from the scenario (pure apart from reading the task file).
pub fn build_brain(scenario: &Scenario, opts: &AgentOptions, start: [f64; 2]) -> Result<Brain, AgentError> {
    let robot = scenario.robot_for(opts.agent as usize);
    let graph = CsrGraph::from_patrol_graph(&scenario.graph);
    let task_text = match &opts.task {
        Some(p) => std::fs::read_to_string(p)
            .map_err(|e| fail!("{}: cannot read task description: {e}", p.display()))?,
        None => allocation::ontology::PATROLLING_OWL.to_string(),
    };
    let task_source =
        opts.task.as_ref().map_or("patrolling.owl (shipped)".to_string(), |p| p.display().to_string());
    let task =
        allocation::ontology::parse_task(&task_text, &task_source, "Patrolling").map_err(|e| fail!("{e}"))?;
    let model = CapabilityModel::new()
        .with("velocity", robot.capabilities.max_velocity)
        .with("acceleration", robot.capabilities.max_acceleration)
        .with("mass", robot.capabilities.mass);
    let start_vertex = graph
        .nearest_vertex(start)
        .ok_or_else(|| fail!("{}: the patrol graph has no vertices", scenario.graph_file.display()))?;
    let setup = AgentSetup {
        id: opts.agent,
        n_agents: opts.team_size,
        graph: graph.clone(),
        start: start_vertex,
        velocity: robot.capabilities.max_velocity,
        score: score(&task, &model),
        params: Default::default(),
    };
    let strategy = allocation::build(opts.method, setup).map_err(|e| fail!("{e}"))?;
    let limits = Limits {
        max_velocity: robot.capabilities.max_velocity,
        max_acceleration: robot.capabilities.max_acceleration,
        max_turn_rate: 2.0,
        radius: robot.description.radius_m,
    };
    let planner = GridPlanner::new(&scenario.map, limits.radius, PLANNING_MARGIN_M);
    let router = (opts.method != Method::Saude).then(|| Router::new(&graph));
    Ok(Brain { strategy, graph, limits, planner, arc_paths: BTreeMap::new(), router })
}

/// Tracks the arc being driven and measures its length by integrating the pose.
#[derive(Default)]
struct ArcMeter {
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

/// Clearance kept from walls when planning, beyond the robot's radius (m).
const PLANNING_MARGIN_M: f64 = 0.05;

/// Routing of the baselines' robots around arcs found blocked.
///
/// DTAG, DTAP and DTAS allocate with the map's fixed costs, as in the reference implementation;
/// there the robots' navigation (ROS move_base) routes around what its costmap has seen. This is
/// our costmap memory: an edge found blocked costs `BLOCKED_ARC_METRES` for routing (both
/// directions) for `BLOCKED_MEMORY` of sim time, then is tried again. SAUDE routes with its own
/// uncertain costs instead, which learn the same thing through the paper's mechanism.
pub struct Router {
    graph: CsrGraph,
    pairs: allocation::paths::PairTable,
    /// (edge's arcs, blocked until)
    blocked: Vec<([allocation::graph::ArcId; 2], SimTime)>,
}

impl Router {
    fn new(graph: &CsrGraph) -> Self {
        Router { graph: graph.clone(), pairs: allocation::paths::PairTable::full(graph), blocked: Vec::new() }
    }

    fn block(&mut self, from: u32, to: u32, now: SimTime) {
        let (Some(a), Some(b)) = (self.graph.arc_between(from, to), self.graph.arc_between(to, from)) else {
            return;
        };
        for arc in [a, b] {
            self.graph.set_cost(arc, metres_to_cost(BLOCKED_ARC_METRES));
        }
        self.blocked.retain(|(arcs, _)| *arcs != [a, b]);
        self.blocked.push(([a, b], now + BLOCKED_MEMORY));
        self.pairs = allocation::paths::PairTable::full(&self.graph);
    }

    /// Forget blocks older than the memory, restoring the map's costs.
    fn expire(&mut self, now: SimTime, map: &CsrGraph) {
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
            self.pairs = allocation::paths::PairTable::full(&self.graph);
        }
    }

    fn next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }
}

/// How long a baseline robot's navigation remembers a blocked edge (sim time).
const BLOCKED_MEMORY: SimDuration = SimDuration::from_secs(180);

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

/// Cost reported for an arc found blocked: long enough that any detour wins.
const BLOCKED_ARC_METRES: f64 = 1_000.0;

/// Run the agent until the world's final tick, a stop signal, or the world's disappearance.
pub fn run(opts: &AgentOptions) -> Result<AgentReport, AgentError> {
    let wall_start = Instant::now();
    let scenario = scenario::spec::load(&opts.scenario).map_err(|e| fail!("{e}"))?;
    if opts.team_size == 0 || opts.team_size as usize > wire::MAX_AGENTS {
        return Err(fail!("--agents {}: a team has 1 to {} agents", opts.team_size, wire::MAX_AGENTS));
    }
    if opts.agent >= opts.team_size {
        return Err(fail!("--agent {} must be below --agents {}", opts.agent, opts.team_size));
    }
    let fault_config = match &opts.faults {
        Some(p) => load_faults_file(p)?,
        None => scenario.faults.clone().unwrap_or_default(),
    };
    let fault_model: FaultModel = fault_config.validate().map_err(|e| fail!("{e}"))?;
    if let Some(p) = &opts.task {
        // Checked before joining the bus so a bad file fails at once (build_brain reads it again).
        let text = std::fs::read_to_string(p)
            .map_err(|e| fail!("{}: cannot read task description: {e}", p.display()))?;
        allocation::ontology::parse_task(&text, &p.display().to_string(), "Patrolling")
            .map_err(|e| fail!("{e}"))?;
    }
    let mut injector = FaultInjector::new(&fault_model, opts.seed, opts.agent);
    let robot = scenario.robot_for(opts.agent as usize);
    let control_period = scenario.rates.control_period();
    let dt = control_period.as_secs_f64();

    let bus = BusNode::open(opts.run_id, opts.agent).map_err(|e| fail!("bus: {e}"))?;
    let mut clock = bus.subscriber::<ClockTick>().map_err(|e| fail!("bus: {e}"))?;
    let mut poses = bus.subscriber::<RobotPoses>().map_err(|e| fail!("bus: {e}"))?;
    // Peers whose robots were alive in the last poses (bit i = agent i).
    let mut peers_alive = 0u64;
    let mut scans = bus.scan_subscriber(opts.agent).map_err(|e| fail!("bus: {e}"))?;
    let mut commands = bus.publisher::<VelocityCommand>().map_err(|e| fail!("bus: {e}"))?;
    let mut done = bus.publisher::<TickDone>().map_err(|e| fail!("bus: {e}"))?;
    // This loop polls every queue on every tick: one shared broadcast service is one poll, the
    // broadcast lanes the latency agents use would be one per team mate (measured at 48 agents:
    // +19% agent CPU, +10% wall time).
    let mut coord_out = bus.shared_publisher::<Coordination>().map_err(|e| fail!("bus: {e}"))?;
    let team_mask: u64 = if opts.team_size >= 64 { u64::MAX } else { (1u64 << opts.team_size) - 1 };
    let others_mask = team_mask & !wire::agent_bit(opts.agent);
    let mut coord_in = bus.inbox::<Coordination>(0).map_err(|e| fail!("bus: {e}"))?;
    let mut idle_out = bus.publisher::<IdlenessBroadcast>().map_err(|e| fail!("bus: {e}"))?;
    let mut idle_in = bus.inbox::<IdlenessBroadcast>(team_mask).map_err(|e| fail!("bus: {e}"))?;
    let mut waiter = bus.waiter(opts.spin).map_err(|e| fail!("bus: {e}"))?;
    let mut wakers = bus.wakers();

    let realtime = matches!(opts.clock, ClockMode::Realtime(_));
    // Open every notifier and direct lane now: opening a service later, mid-run, is where a
    // SIGKILL could leave a dead node iceoryx2 cannot remove.
    wakers.prepare(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
    coord_out.open_direct(&bus, others_mask).map_err(|e| fail!("bus: {e}"))?;
    if realtime {
        for j in (0..opts.team_size).filter(|&j| j != opts.agent) {
            wakers.prepare(&bus, j).map_err(|e| fail!("bus: {e}"))?;
        }
    }

    let mut brain: Option<Brain> = None;
    let mut nav: Option<Navigator> = None;
    let mut meter = ArcMeter::default();
    let mut route_goal: Option<u32> = None;
    let mut out = Outbox::new();
    let mut metrics = AgentMetrics::new();
    let mut received = crate::metrics::KindCounts::new();
    let mut ticks = 0u64;
    let mut now = SimTime::ZERO;
    let mut last_tick_wall = Instant::now();
    let exit_reason: &str;
    // For each navigator waypoint, the patrol-graph vertex it is (None for intermediate points).
    let mut route_buf: Vec<Option<u32>> = Vec::with_capacity(256);
    let mut last_answered: Option<u64> = None;
    let mut arcs = ArcLog::default();
    let mut goals = GoalLog::default();
    // After a blocked arc the next route starts back at the last vertex reached, not at the
    // nearest one (which may lie behind the obstacle).
    let mut came_back_from_block = false;
    let mut latest_pose: Option<wire::RobotPose> = None;
    let mut others: Vec<(u32, DVec2)> = Vec::with_capacity(wire::MAX_ROBOTS);

    'run: loop {
        let timeout = if realtime { Duration::from_millis(50) } else { Duration::from_secs(1) };
        match waiter.wait(timeout).map_err(|e| fail!("bus: {e}"))? {
            WaitOutcome::Shutdown => {
                exit_reason = "shutdown signal";
                break 'run;
            }
            WaitOutcome::Timeout | WaitOutcome::Woken => {}
        }
        let mut got_tick = false;
        while let Some(sample) = clock.receive().map_err(|e| fail!("bus: {e}"))? {
            let tick: ClockTick = sample.payload().payload;
            got_tick = true;
            last_tick_wall = Instant::now();
            if !tick.is_control_tick && !tick.is_final {
                continue;
            }
            if tick.is_final {
                now = SimTime(tick.sim_time_us);
                done.send(&TickDone { agent: opts.agent, tick: tick.tick }, 0, now, now)
                    .map_err(|e| fail!("bus: {e}"))?;
                wakers.wake(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
                exit_reason = "final tick";
                break 'run;
            }
            // The world republishes a tick while it waits for slow agents: answer it again,
            // act only once.
            if last_answered.is_some_and(|t| tick.tick <= t) {
                done.send(&TickDone { agent: opts.agent, tick: tick.tick }, 0, now, now)
                    .map_err(|e| fail!("bus: {e}"))?;
                wakers.wake(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
                continue;
            }
            last_answered = Some(tick.tick);
            now = SimTime(tick.sim_time_us);
            if opts.sigkill_at.is_some_and(|at| now.micros() >= at.micros()) {
                // The injected crash: no report, no goodbye, exactly like an outside SIGKILL,
                // but on a tick boundary so that lockstep runs repeat it exactly.
                // SAFETY: kill(2) on our own pid has no memory-safety preconditions.
                unsafe {
                    libc::kill(libc::getpid(), libc::SIGKILL);
                }
            }
            ticks += 1;
            // Tick 0 is the join barrier: every agent answers it only after opening all its
            // endpoints, and the world starts tick 1 only when all have answered, so nothing
            // anyone sends from tick 1 on can miss a subscriber that was not open yet (lockstep
            // runs would otherwise depend on process start-up order).
            if tick.tick == 0 {
                done.send(&TickDone { agent: opts.agent, tick: tick.tick }, 0, now, now)
                    .map_err(|e| fail!("bus: {e}"))?;
                wakers.wake(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
                continue;
            }
            if let Some(sample) = poses.latest().map_err(|e| fail!("bus: {e}"))? {
                let all = sample.payload().payload;
                latest_pose = all.as_slice().get(opts.agent as usize).copied();
                others.clear();
                others.extend(
                    all.as_slice()
                        .iter()
                        .enumerate()
                        .filter(|(i, p)| *i != opts.agent as usize && p.alive)
                        .map(|(i, p)| (i as u32, DVec2::new(p.x, p.y))),
                );
            }
            let Some(pose_w) = latest_pose else {
                // no pose yet: take part in the clock but do nothing else
                done.send(&TickDone { agent: opts.agent, tick: tick.tick }, 0, now, now)
                    .map_err(|e| fail!("bus: {e}"))?;
                wakers.wake(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
                continue;
            };
            let pose = Pose { position: DVec2::new(pose_w.x, pose_w.y), heading: pose_w.theta };

            if brain.is_none() {
                let b = build_brain(&scenario, opts, [pose_w.x, pose_w.y])?;
                nav = Some(Navigator::new(b.limits, NavParams::default()));
                meter.from = Some(b.strategy.position());
                brain = Some(b);
                out.clear();
                let b = brain.as_mut().expect("just built");
                b.strategy.start(now, &mut out);
            }
            let b = brain.as_mut().expect("built above");
            let nav = nav.as_mut().expect("built with the brain");

            // coordination due by now
            let wall = Instant::now();
            coord_in
                .drain_ready(now, |env| {
                    if let Some(msg) = wire_map::from_wire(env) {
                        *received.entry(msg.body.kind().name().to_string()).or_default() += 1;
                        let t0 = Instant::now();
                        let carries_costs = wire_map::carries_costs(&msg);
                        if let allocation::Body::TaskComplete(tc) = &msg.body {
                            for u in tc.arcs() {
                                if (u.arc as usize) < b.graph.arc_count() && u.phi > 2 * b.graph.cost(u.arc) {
                                    let (from, to) = (b.graph.arc_from(u.arc), b.graph.arc_to(u.arc));
                                    arcs.raise(ArcEvent { from, to, at_s: now.as_secs_f64() });
                                }
                            }
                        }
                        b.strategy.on_message(now, &msg, &mut out);
                        if carries_costs {
                            metrics.record_path_update(t0.elapsed().as_micros() as u64);
                        }
                    }
                })
                .map_err(|e| fail!("bus: {e}"))?;
            idle_in
                .drain_ready(now, |env| {
                    let msg = wire_map::idleness_from_wire(env);
                    *received.entry("idleness".to_string()).or_default() += 1;
                    b.strategy.on_message(now, &msg, &mut out);
                })
                .map_err(|e| fail!("bus: {e}"))?;
            // Peers whose robot the world stopped (crashed, or cut off behind a dead bridge):
            // the strategy forgets their claims at once instead of waiting for them to go stale.
            let alive_now = others.iter().fold(0u64, |m, (i, _)| m | wire::agent_bit(*i));
            let mut gone = peers_alive & !alive_now;
            peers_alive = alive_now;
            while gone != 0 {
                let peer = gone.trailing_zeros();
                gone &= gone - 1;
                b.strategy.on_peer_gone(now, peer, &mut out);
            }
            b.strategy.on_tick(now, &mut out);
            if let Some(r) = b.router.as_mut() {
                r.expire(now, &b.graph);
            }

            // navigation
            meter.advance(pose.position);
            let scan_sample = scans.latest().map_err(|e| fail!("bus: {e}"))?;
            let scan_payload: Option<&LaserScan> = scan_sample.as_ref().map(|s| &s.payload().payload);
            let scan_view = scan_payload.filter(|s| s.count > 0).map(|s| ScanView {
                ranges: s.ranges(),
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_max: s.range_max,
            });
            let start_hint = if came_back_from_block { meter.from } else { None };
            if apply_goal(&mut out, b, nav, &mut route_goal, &mut route_buf, pose.position, start_hint) {
                came_back_from_block = false;
            }
            let traffic = nearest_traffic(&others, opts.agent, pose);
            let (command, event) = nav.step_in_traffic(pose, scan_view, traffic, dt);
            match event {
                NavEvent::Reached(i) => {
                    if let Some(v) = route_buf.get(i).copied().flatten() {
                        if let Some(obs) = meter.arrive(v, &b.graph) {
                            arcs.driven.push(ArcEvent {
                                from: obs.from,
                                to: obs.to,
                                at_s: now.as_secs_f64(),
                            });
                            b.strategy.on_arc_observed(obs);
                        }
                        b.strategy.on_position(Position::at(v));
                        if Some(v) == route_goal && nav.is_idle() {
                            metrics.tasks.targets_reached += 1;
                            route_goal = None;
                            b.strategy.on_arrived(now, v, &mut out);
                        } else if nav.is_idle() && route_goal.is_some() {
                            // the route ended short of the goal (no path in the agent's graph)
                            route_goal = None;
                            b.strategy.on_interrupted(now, &mut out);
                        }
                    }
                }
                NavEvent::Blocked(i) => {
                    metrics.tasks.blocked_arcs += 1;
                    let next_vertex =
                        route_buf.get(i..).and_then(|rest| rest.iter().flatten().next().copied());
                    if let (Some(from), Some(to)) = (meter.from, next_vertex)
                        && from != to
                    {
                        eprintln!(
                            "agent {}: arc {from} -> {to} blocked at t={now} near ({:.2}, {:.2}) heading {:.2}",
                            opts.agent, pose.position.x, pose.position.y, pose.heading
                        );
                        let event = ArcEvent { from, to, at_s: now.as_secs_f64() };
                        arcs.blocked.push(event);
                        arcs.raise(event);
                        if let Some(r) = b.router.as_mut() {
                            r.block(from, to, now);
                        }
                        b.strategy.on_arc_observed(ArcObservation {
                            from,
                            to,
                            length: metres_to_cost(BLOCKED_ARC_METRES),
                        });
                    }
                    route_goal = None;
                    came_back_from_block = true;
                    b.strategy.on_interrupted(now, &mut out);
                }
                NavEvent::None => {}
            }
            let start_hint = if came_back_from_block { meter.from } else { None };
            if apply_goal(&mut out, b, nav, &mut route_goal, &mut route_buf, pose.position, start_hint) {
                came_back_from_block = false;
            }
            goals.note(now, route_goal);

            // protocol events and messages
            for e in &out.events {
                metrics.record(e, wall, now);
            }
            let deliver_at = if realtime { now } else { now + control_period };
            for msg in &out.messages {
                let receivers = match msg.to {
                    allocation::Recipient::All => others_mask,
                    allocation::Recipient::One(j) => wire::agent_bit(j) & team_mask,
                };
                let report = match wire_map::to_wire(msg) {
                    wire_map::Wire::Coordination(c) => {
                        coord_out.send_with_faults(&mut injector, &c, receivers, now, deliver_at)
                    }
                    wire_map::Wire::Idleness(i) => {
                        idle_out.send_with_faults(&mut injector, &i, receivers, now, deliver_at)
                    }
                }
                .map_err(|e| fail!("bus: {e}"))?;
                if realtime {
                    wakers.wake_mask(&bus, report.delivered_to).map_err(|e| fail!("bus: {e}"))?;
                }
            }
            out.clear();

            commands
                .send(
                    &VelocityCommand {
                        agent: opts.agent,
                        vx: command.velocity,
                        vy: 0.0,
                        omega: command.turn_rate,
                        goal: route_goal.unwrap_or(wire::NO_GOAL),
                    },
                    0,
                    now,
                    now,
                )
                .map_err(|e| fail!("bus: {e}"))?;
            done.send(&TickDone { agent: opts.agent, tick: tick.tick }, 0, now, now)
                .map_err(|e| fail!("bus: {e}"))?;
            wakers.wake(&bus, wire::WORLD).map_err(|e| fail!("bus: {e}"))?;
            // Idle until the next tick: loan the next broadcast's sample now (`Publisher::arm`).
            coord_out.arm(others_mask).map_err(|e| fail!("bus: {e}"))?;
        }
        if !got_tick
            && last_tick_wall.elapsed() > Duration::from_secs(2)
            && !bus::cleanup::participant_alive(opts.run_id, wire::WORLD)
        {
            exit_reason = "world gone (no clock for 2 s)";
            break 'run;
        }
    }

    // What was sent to this agent but not yet due when it stopped (counted per kind), so that
    // sent - dropped + duplicated = received + in flight holds over a run, message by message.
    let mut in_flight = crate::metrics::KindCounts::new();
    let end_of_time = SimTime(u64::MAX);
    let _ = coord_in.drain_ready(end_of_time, |env| {
        if let Some(msg) = wire_map::from_wire(env) {
            *in_flight.entry(msg.body.kind().name().to_string()).or_default() += 1;
        }
    });
    let _ = idle_in.drain_ready(end_of_time, |_| *in_flight.entry("idleness".to_string()).or_default() += 1);
    let faults = serde_json::to_value(injector.counters()).unwrap_or(serde_json::Value::Null);
    let mut sent = crate::metrics::KindCounts::new();
    for kind in bus::faults::MessageKind::ALL {
        let n = coord_out.counters().sent(kind) + idle_out.counters().sent(kind);
        if n > 0 {
            sent.insert(kind.name().to_string(), n);
        }
    }
    let report = AgentReport {
        agent: opts.agent,
        method: opts.method.name().to_string(),
        robot: robot.name.clone(),
        restarted: opts.restarted,
        sim_seconds: now.as_secs_f64(),
        wall_seconds: wall_start.elapsed().as_secs_f64(),
        ticks,
        tasks: metrics.tasks.clone(),
        messages_sent: sent,
        messages_received: received,
        messages_in_flight_at_exit: in_flight,
        arcs_driven: arcs.driven,
        arcs_blocked: arcs.blocked,
        arcs_raised: arcs.raised,
        goals: goals.changes,
        faults,
        negotiation_wall: Percentiles::of(&metrics.negotiation_wall),
        negotiation_sim: Percentiles::of(&metrics.negotiation_sim),
        path_update: Percentiles::of(&metrics.path_update),
        exit_reason: exit_reason.to_string(),
    };
    let suffix = if opts.restarted { "-restarted" } else { "" };
    let file = opts.out.join(format!("agent-{}{suffix}.json", opts.agent));
    std::fs::create_dir_all(&opts.out).map_err(|e| fail!("{}: {e}", opts.out.display()))?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| fail!("{e}"))?;
    std::fs::write(&file, json).map_err(|e| fail!("{}: cannot write report: {e}", file.display()))?;
    Ok(report)
}

/// Turn a strategy's goal decision into a route for the navigator: the vertices of the
/// strategy's shortest path, each leg planned on the occupancy map.
/// `start_hint` is the vertex to start from instead of the nearest one (after a blocked arc: the
/// last vertex reached). Returns true when it built a new route.
fn apply_goal(
    out: &mut Outbox,
    b: &mut Brain,
    nav: &mut Navigator,
    route_goal: &mut Option<u32>,
    route: &mut Vec<Option<u32>>,
    position: DVec2,
    start_hint: Option<u32>,
) -> bool {
    let goal = match std::mem::take(&mut out.goal) {
        GoalUpdate::Unchanged => return false,
        GoalUpdate::Stop => {
            *route_goal = None;
            route.clear();
            nav.set_route(std::iter::empty());
            return false;
        }
        GoalUpdate::Go(g) => g,
    };
    if *route_goal == Some(goal) && !nav.is_idle() {
        return false;
    }
    // The vertex sequence, from the vertex nearest to the robot (it may be between two).
    let nearest = b.graph.nearest_vertex([position.x, position.y]).unwrap_or(b.strategy.position());
    let from = start_hint.unwrap_or(nearest);
    let mut vertices = vec![from];
    let mut v = from;
    while v != goal && vertices.len() <= b.graph.vertex_count() {
        let hop = match &b.router {
            Some(r) => r.next_hop(v, goal),
            None => b.strategy.path_next_hop(v, goal),
        };
        match hop {
            Some(n) => {
                vertices.push(n);
                v = n;
            }
            None => break,
        }
    }
    let vertex_pos = |g: &CsrGraph, v: u32| {
        let p = g.position(v);
        DVec2::new(p[0], p[1])
    };
    let mut points: Vec<DVec2> = Vec::with_capacity(64);
    route.clear();
    // first leg: from where the robot is to the first vertex
    let mut leg = Vec::new();
    let first = vertex_pos(&b.graph, from);
    if b.planner.plan(position, first, &mut leg) {
        for &p in &leg[..leg.len() - 1] {
            points.push(p);
            route.push(None);
        }
    }
    points.push(first);
    route.push(Some(from));
    for pair in vertices.windows(2) {
        let (u, w) = (pair[0], pair[1]);
        let (pu, pw) = (vertex_pos(&b.graph, u), vertex_pos(&b.graph, w));
        let planner = &mut b.planner;
        let path = b.arc_paths.entry((u, w)).or_insert_with(|| {
            let mut p = Vec::new();
            if !planner.plan(pu, pw, &mut p) {
                p = vec![pw]; // no way on the static map: drive straight, the sensor decides
            }
            p
        });
        for &p in &path[..path.len() - 1] {
            points.push(p);
            route.push(None);
        }
        points.push(pw);
        route.push(Some(w));
    }
    *route_goal = Some(goal);
    nav.set_route(points);
    true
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
