//! The agent process: one OS process per robot, a thin shell over [`crate::core`].
//!
//! It loads the scenario, builds its own capability model (its URDF and declared capabilities,
//! scored against the task description of an OWL file) and allocation strategy, and moves what
//! the core consumes and produces over the bus. It takes part in the world's clock:
//!
//! - lockstep: it wakes once per control tick (one wake-up carries everything the tick
//!   delivers), hands the core the coordination messages due by then, the poses and its scan,
//!   publishes the core's velocity command and coordination messages (delivered one control
//!   tick later plus injected latency), and reports "tick done";
//! - realtime: the same per tick, and coordination messages are delivered as soon as they are due
//!   (the sender wakes its receivers), with sim time between ticks extrapolated from the wall
//!   clock.
//!
//! It exits 0 on the world's final tick, on SIGTERM/SIGINT, or when the world has gone away,
//! writing `agent-<id>.json` (see [`crate::metrics`]) into the trial folder first; when its robot
//! has been stuck too long (see [`crate::watchdog`]) it writes the report and exits with status
//! [`crate::cli::EXIT_STUCK`]. Its log (blocked arcs, idle spells, stuck warnings) is its stdout,
//! warnings go to stderr too.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use allocation::capability::{CapabilityModel, TaskDescription, score};
use allocation::graph::CsrGraph;
use allocation::method_params::MethodParams;
use allocation::{AgentSetup, Message, Method};
use bus::faults::{FaultConfig, FaultInjector, FaultModel};
use bus::presence::Presence;
use bus::wire::{
    self, AgentSet, ClockTick, Coordination, IdlenessBroadcast, LaserScan, RobotPose, RobotPoses, TickDone,
    VelocityCommand,
};
use bus::{BusError, BusNode, Inbox, Publisher, Subscriber, WaitOutcome, Waiter, WakeHint, Wakers};
use glam::DVec2;
use scenario::spec::Scenario;
use scenario::time::{SimDuration, SimTime};

use crate::core::{AgentCore, Brain, CoreConfig, CoreSummary, TickInput, TickOutput};
use crate::gridpath::GridPlanner;
use crate::metrics::{AgentReport, KindTally};
use crate::nav::{Limits, Pose, ScanView};
use crate::router::Router;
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
    /// Read the world's relay of the team's broadcasts instead of the shared services
    /// ([`bus::relay`]; lockstep, on the world's host, the world started to relay them).
    pub relayed: bool,
    /// Method parameters set on the command line (`section.key`, value), over the scenario's
    /// `[methods.*]` tables.
    pub method_overrides: Vec<(String, String)>,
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

impl From<BusError> for AgentError {
    fn from(e: BusError) -> Self {
        AgentError(format!("bus: {e}"))
    }
}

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

/// Read the task description: the `--task` file, or the shipped patrolling one.
pub fn load_task(task: Option<&Path>) -> Result<TaskDescription, AgentError> {
    let (text, source) = match task {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| fail!("{}: cannot read task description: {e}", p.display()))?,
            p.display().to_string(),
        ),
        None => (allocation::ontology::PATROLLING_OWL.to_string(), "patrolling.owl (shipped)".to_string()),
    };
    allocation::ontology::parse_task(&text, &source, "Patrolling").map_err(|e| fail!("{e}"))
}

/// Build this agent's strategy from the scenario, for a robot starting at `start`.
pub fn build_brain(
    scenario: &Scenario,
    opts: &AgentOptions,
    task: &TaskDescription,
    params: &MethodParams,
    start: [f64; 2],
) -> Result<Brain, AgentError> {
    let robot = scenario.robot_for(opts.agent as usize);
    let graph = CsrGraph::from_patrol_graph(&scenario.graph);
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
        score: score(task, &model),
        params: params.clone(),
    };
    let strategy = allocation::build(opts.method, setup);
    let limits = Limits {
        max_velocity: robot.capabilities.max_velocity,
        max_acceleration: robot.capabilities.max_acceleration,
        max_turn_rate: 2.0,
        radius: robot.description.radius_m,
    };
    let planner = GridPlanner::new(&scenario.map, limits.radius, PLANNING_MARGIN_M);
    let router = (opts.method != Method::Saude).then(|| Router::new(&graph));
    Ok(Brain { strategy, graph, limits, planner, router })
}

/// Longest sleep on the clock bell before looking for a stop signal again.
const BELL_WAIT: Duration = Duration::from_millis(100);

/// The exit reason of an agent that gave up because its robot was stuck.
pub const EXIT_REASON_STUCK: &str = "stuck";

/// Clearance kept from walls when planning, beyond the robot's radius (m).
const PLANNING_MARGIN_M: f64 = 0.05;

/// Run the agent until the world's final tick, a stop signal, or the world's disappearance.
pub fn run(opts: &AgentOptions) -> Result<AgentReport, AgentError> {
    let wall_start = Instant::now();
    let scenario = scenario::spec::load(&opts.scenario).map_err(|e| fail!("{e}"))?;
    if opts.team_size == 0 || opts.team_size as usize > wire::MAX_TEAM {
        return Err(fail!("--agents {}: a team has 1 to {} agents", opts.team_size, wire::MAX_TEAM));
    }
    if opts.agent >= opts.team_size {
        return Err(fail!("--agent {} must be below --agents {}", opts.agent, opts.team_size));
    }
    let fault_config = match &opts.faults {
        Some(p) => load_faults_file(p)?,
        None => scenario.faults.clone().unwrap_or_default(),
    };
    let fault_model: FaultModel = fault_config.validate().map_err(|e| fail!("{e}"))?;
    // Read before joining the bus, so a bad file fails at once.
    let task = load_task(opts.task.as_deref())?;
    let params = MethodParams::from_scenario(&scenario, &opts.method_overrides).map_err(|e| fail!("{e}"))?;
    let mut ep = Endpoints::open(opts)?;
    let mut shell = Shell::new(opts, &scenario, task, params, &fault_model);
    let exit_reason = shell.run_loop(&mut ep)?;
    let report = shell.report(&mut ep, exit_reason, wall_start);
    let suffix = if opts.restarted { "-restarted" } else { "" };
    let file = opts.out.join(format!("agent-{}{suffix}.json", opts.agent));
    std::fs::create_dir_all(&opts.out).map_err(|e| fail!("{}: {e}", opts.out.display()))?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| fail!("{e}"))?;
    std::fs::write(&file, json).map_err(|e| fail!("{}: cannot write report: {e}", file.display()))?;
    Ok(report)
}

/// The agent's endpoints on the bus.
struct Endpoints {
    bus: BusNode,
    me: u32,
    clock: Subscriber<ClockTick>,
    poses: Subscriber<RobotPoses>,
    scans: Subscriber<LaserScan>,
    commands: Publisher<VelocityCommand>,
    done: Publisher<TickDone>,
    coord_out: Publisher<Coordination>,
    coord_in: Inbox<Coordination>,
    idle_out: Publisher<IdlenessBroadcast>,
    idle_in: Inbox<IdlenessBroadcast>,
    /// The run's presence table: senders post there which lanes they published to whom, and
    /// each tick polls only what was posted to it ([`Endpoints::drain`]).
    presence: Presence,
    /// Nothing taken from the table yet: the first drain polls every queue.
    first_drain: bool,
    /// Lockstep on the world's host: wait on the run's clock bell instead of the listener.
    on_the_bell: bool,
    /// Broadcasts come through the world's relay: read it every tick, post only unicasts.
    relayed: bool,
    waiter: Waiter,
    wakers: Wakers,
    /// Core messages into samples (fragments when too big for one) and back.
    encoder: wire_map::Encoder,
    decoder: wire_map::Decoder,
    team_mask: AgentSet,
    others_mask: AgentSet,
    realtime: bool,
}

impl Endpoints {
    fn open(opts: &AgentOptions) -> Result<Self, AgentError> {
        let bus = BusNode::open_in_team(opts.run_id, opts.team_size as usize, opts.agent)?;
        let team_mask = AgentSet::first(opts.team_size as usize);
        let others_mask = team_mask.without(wire::agent_bit(opts.agent));
        let mut ep = Endpoints {
            me: opts.agent,
            clock: bus.subscriber()?,
            poses: bus.subscriber()?,
            scans: bus.scan_subscriber(opts.agent)?,
            commands: bus.publisher()?,
            done: bus.publisher()?,
            // Broadcasts on the one shared service, not on per-sender lanes: receivers poll only
            // what was posted to them either way, and 32 lane services cost every agent 2.5 MiB
            // of resident memory for no measurable gain (48 and 128 agents, alternating runs).
            coord_out: bus.publisher()?,
            coord_in: if opts.relayed { bus.relay_inbox()? } else { bus.inbox()? },
            idle_out: bus.publisher()?,
            idle_in: if opts.relayed { bus.relay_inbox()? } else { bus.inbox()? },
            presence: Presence::open(opts.run_id)?,
            first_drain: true,
            on_the_bell: !opts.spin
                && matches!(opts.clock, ClockMode::Lockstep)
                && bus::hosts::local_host() == bus::hosts::MAIN_HOST,
            relayed: opts.relayed,
            waiter: bus.waiter(opts.spin)?,
            wakers: bus.wakers(),
            encoder: wire_map::Encoder::new(),
            decoder: wire_map::Decoder::new(),
            team_mask,
            others_mask,
            realtime: matches!(opts.clock, ClockMode::Realtime(_)),
            bus,
        };
        // Open every notifier and direct lane now: opening a service later, mid-run, is where a
        // SIGKILL could leave a dead node iceoryx2 cannot remove.
        ep.wakers.prepare(&ep.bus, wire::WORLD)?;
        ep.coord_out.open_direct(&ep.bus, others_mask)?;
        ep.presence.listen_to_bell(ep.me, ep.on_the_bell);
        if ep.realtime {
            for j in (0..opts.team_size).filter(|&j| j != opts.agent) {
                ep.wakers.prepare(&ep.bus, j)?;
            }
        }
        Ok(ep)
    }

    /// The clock bell's generation to wait past, read before looking at the clock queue (None
    /// when this agent waits on its listener).
    fn bell_seen(&self) -> Option<u32> {
        self.on_the_bell.then(|| self.presence.bell())
    }

    /// Sleep until the world rings the bell past `rung` (or notifies this agent when it does
    /// not wait on the bell), at most `timeout`.
    fn wait(&mut self, rung: Option<u32>, timeout: Duration) -> Result<WaitOutcome, AgentError> {
        let Some(seen) = rung else {
            return Ok(self.waiter.wait(timeout)?);
        };
        // A short sleep: a stop signal is noticed right after it.
        self.presence.wait_for_bell(seen, timeout.min(BELL_WAIT));
        Ok(if self.bus.shutdown_requested() { WaitOutcome::Shutdown } else { WaitOutcome::Woken })
    }

    /// Report "tick done" to the world.
    fn answer(&mut self, tick: u64, now: SimTime) -> Result<(), AgentError> {
        self.done.send(&TickDone { agent: self.me, tick }, AgentSet::EMPTY, now, now)?;
        self.wakers.wake(&self.bus, wire::WORLD)?;
        Ok(())
    }

    /// The coordination messages due by `now`, in delivery order, into `buf`. Only the queues
    /// senders posted to since the last drain are polled: every sender posts after publishing
    /// (agents in [`Endpoints::send`], the bridge for samples from other hosts), so nothing
    /// published is left unread, and in lockstep everything sent in a tick is posted before the
    /// next tick starts. An empty queue's poll still costs a look at each of its publishers.
    fn drain(&mut self, now: SimTime, buf: &mut Vec<Message>) -> Result<(), AgentError> {
        buf.clear();
        let mut posted = match std::mem::replace(&mut self.first_drain, false) {
            true => WakeHint::EVERYTHING,
            false => self.presence.take_posted(self.me).unwrap_or(WakeHint::NONE),
        };
        if self.relayed {
            // The relay's one queue per type is read every tick: nobody posts broadcasts.
            posted = posted.union(WakeHint::BROADCAST).union(WakeHint::IDLENESS);
        }
        let decoder = &mut self.decoder;
        self.coord_in.drain_ready(now, posted, |env| buf.extend(decoder.coordination(env)))?;
        // Idleness has one shared service, posted apart from coordination's.
        let idle = |env: &_| buf.extend(decoder.idleness(env));
        match posted.idleness() {
            true => self.idle_in.drain_ready(now, WakeHint::EVERYTHING, idle)?,
            false => self.idle_in.release_ready(now, idle),
        };
        Ok(())
    }

    /// Relayed, take the relay boards' new generations into the inboxes without handing anything
    /// on (a tick with no pose yet): a board keeps only the last control tick's broadcasts,
    /// where a queue per team mate would have kept them until this agent first drained.
    fn hold_relayed(&mut self) -> Result<(), AgentError> {
        if self.relayed {
            self.coord_in.poll(WakeHint::BROADCAST)?;
            self.idle_in.poll(WakeHint::EVERYTHING)?;
        }
        Ok(())
    }

    /// What was sent to this agent but is not yet due (counted per kind), so that sent -
    /// dropped + duplicated = received + in flight holds over a run, message by message.
    fn in_flight(&mut self) -> KindTally {
        let mut in_flight = KindTally::default();
        let end_of_time = SimTime(u64::MAX);
        let decoder = &mut self.decoder;
        let _ = self.coord_in.drain_ready(end_of_time, WakeHint::EVERYTHING, |env| {
            if let Some(msg) = decoder.coordination(env) {
                in_flight.add(msg.body.kind());
            }
        });
        let _ = self.idle_in.drain_ready(end_of_time, WakeHint::EVERYTHING, |env| {
            if decoder.idleness(env).is_some() {
                in_flight.add(bus::faults::MessageKind::Idleness);
            }
        });
        in_flight
    }

    /// Send one tick's output: coordination messages, then the velocity command.
    fn send(
        &mut self,
        injector: &mut FaultInjector,
        output: &TickOutput,
        now: SimTime,
        deliver_at: SimTime,
    ) -> Result<(), AgentError> {
        for msg in &output.messages {
            let receivers = match msg.to {
                allocation::Recipient::All => self.others_mask,
                allocation::Recipient::One(j) => wire::agent_bit(j) & self.team_mask,
            };
            // One fault plan per message, however many samples it takes.
            let (report, posted) = match self.encoder.encode(msg).map_err(|e| fail!("{e}"))? {
                wire_map::Wire::Coordination(parts) => {
                    let report =
                        self.coord_out.send_parts_with_faults(injector, parts, receivers, now, deliver_at)?;
                    (report, report.hint)
                }
                wire_map::Wire::Idleness(parts) => {
                    let report =
                        self.idle_out.send_parts_with_faults(injector, parts, receivers, now, deliver_at)?;
                    (report, WakeHint::IDLENESS)
                }
            };
            // Post to every agent whose queues now hold the samples: a unicast's receiver, or for
            // a broadcast every subscriber of the shared service (the sender too, and receivers a
            // fault left out), so that no queue keeps samples it never polls. One message's
            // samples may take both (a copy a fault gave one receiver goes on its direct lane).
            // Relayed, only direct lanes are posted: the relay is read every tick.
            if report.samples > 0 {
                match (self.relayed, posted == WakeHint::DIRECT) {
                    (_, true) => self.presence.post_all(receivers, posted),
                    (false, false) => self.presence.post_all(self.team_mask, posted),
                    (true, false) if posted.direct() => self.presence.post_all(receivers, WakeHint::DIRECT),
                    (true, false) => {}
                }
            }
            if self.realtime {
                self.wakers.wake_agents(&self.bus, report.delivered_to, WakeHint::EVERYTHING)?;
            }
        }
        self.commands.send(&velocity_command(self.me, output), AgentSet::EMPTY, now, now)?;
        Ok(())
    }
}

/// The command to the world for one tick's output: the velocity, the goal and the
/// interference count.
fn velocity_command(agent: u32, output: &TickOutput) -> VelocityCommand {
    VelocityCommand {
        agent,
        goal: output.goal.unwrap_or(wire::NO_GOAL),
        vx: output.command.velocity,
        vy: 0.0,
        omega: output.command.turn_rate,
        interferences: output.interferences.min(u32::MAX as u64) as u32,
    }
}

/// The agent process's state between ticks: the core (built on the first pose) and what the
/// shell itself keeps (clock, poses, message buffers).
struct Shell<'a> {
    opts: &'a AgentOptions,
    scenario: &'a Scenario,
    task: TaskDescription,
    params: MethodParams,
    injector: FaultInjector,
    control_period: SimDuration,
    core: Option<AgentCore>,
    output: TickOutput,
    inbox: Vec<Message>,
    latest_pose: Option<RobotPose>,
    others: Vec<(u32, DVec2)>,
    ticks: u64,
    now: SimTime,
    last_answered: Option<u64>,
    last_tick_wall: Instant,
    /// Why the agent gave up (it was stuck too long), if it did.
    gave_up: Option<String>,
    /// The messages still in flight at the final tick ([`Endpoints::in_flight`]).
    in_flight: Option<KindTally>,
}

impl<'a> Shell<'a> {
    fn new(
        opts: &'a AgentOptions,
        scenario: &'a Scenario,
        task: TaskDescription,
        params: MethodParams,
        faults: &FaultModel,
    ) -> Self {
        Shell {
            opts,
            scenario,
            task,
            params,
            injector: FaultInjector::new(faults, opts.seed, opts.agent),
            control_period: scenario.rates.control_period(),
            core: None,
            output: TickOutput::default(),
            inbox: Vec::with_capacity(256),
            latest_pose: None,
            others: Vec::with_capacity(wire::MAX_ROBOTS),
            ticks: 0,
            now: SimTime::ZERO,
            last_answered: None,
            last_tick_wall: Instant::now(),
            gave_up: None,
            in_flight: None,
        }
    }

    /// Wait for clock ticks and answer them until the run ends; returns why it ended.
    fn run_loop(&mut self, ep: &mut Endpoints) -> Result<&'static str, AgentError> {
        let timeout = if ep.realtime { Duration::from_millis(50) } else { Duration::from_secs(1) };
        // A generation already past: the first look at the clock does not wait for a ring.
        let mut rung = ep.bell_seen().map(|g| g.wrapping_sub(1));
        loop {
            if let WaitOutcome::Shutdown = ep.wait(rung, timeout)? {
                return Ok("shutdown signal");
            }
            rung = ep.bell_seen();
            let mut got_tick = false;
            while let Some(tick) = ep.clock.receive()?.map(|s| s.payload().payload) {
                got_tick = true;
                self.last_tick_wall = Instant::now();
                if let Some(reason) = self.on_clock(ep, tick)? {
                    return Ok(reason);
                }
            }
            if !got_tick
                && self.last_tick_wall.elapsed() > Duration::from_secs(2)
                && !bus::cleanup::participant_alive(self.opts.run_id, wire::WORLD)
            {
                return Ok("world gone (no clock for 2 s)");
            }
        }
    }

    /// One clock tick; `Some(reason)` when the run is over.
    fn on_clock(&mut self, ep: &mut Endpoints, tick: ClockTick) -> Result<Option<&'static str>, AgentError> {
        if !tick.is_control_tick && !tick.is_final {
            return Ok(None);
        }
        if tick.is_final {
            self.now = SimTime(tick.sim_time_us);
            // Counted before answering: once every agent has answered, the world goes, and
            // with it the relay's samples.
            self.in_flight = Some(ep.in_flight());
            ep.answer(tick.tick, self.now)?;
            return Ok(Some("final tick"));
        }
        // The world republishes a tick while it waits for slow agents: answer it again, act
        // only once.
        if self.last_answered.is_some_and(|t| tick.tick <= t) {
            ep.answer(tick.tick, self.now)?;
            return Ok(None);
        }
        self.last_answered = Some(tick.tick);
        self.now = SimTime(tick.sim_time_us);
        if self.opts.sigkill_at.is_some_and(|at| self.now.micros() >= at.micros()) {
            // The injected crash: no report, no goodbye, exactly like an outside SIGKILL, but on
            // a tick boundary so that lockstep runs repeat it exactly.
            // SAFETY: kill(2) and getpid(2) touch no memory of ours; the signal ends this process.
            unsafe {
                libc::kill(libc::getpid(), libc::SIGKILL);
            }
        }
        self.ticks += 1;
        // Tick 0 is the join barrier: every agent answers it only after opening all its
        // endpoints, and the world starts tick 1 only when all have answered, so nothing anyone
        // sends from tick 1 on can miss a subscriber that was not open yet (lockstep runs would
        // otherwise depend on process start-up order).
        let mut acted = false;
        if tick.tick != 0 {
            self.read_poses(ep)?;
            // no pose yet: take part in the clock but do nothing else
            if let Some(pose) = self.latest_pose {
                self.control_tick(ep, pose)?;
                acted = true;
            } else {
                ep.hold_relayed()?;
            }
        }
        ep.answer(tick.tick, self.now)?;
        if self.gave_up.is_some() {
            return Ok(Some(EXIT_REASON_STUCK));
        }
        if acted {
            // Idle until the next tick: loan the next broadcast's sample now (`Publisher::arm`).
            ep.coord_out.arm(ep.others_mask)?;
        }
        Ok(None)
    }

    fn read_poses(&mut self, ep: &mut Endpoints) -> Result<(), AgentError> {
        if let Some(sample) = ep.poses.latest()? {
            let all = &sample.payload().payload;
            let me = self.opts.agent as usize;
            self.latest_pose = all.as_slice().get(me).copied();
            self.others.clear();
            self.others.extend(
                all.as_slice()
                    .iter()
                    .enumerate()
                    .filter(|(i, p)| *i != me && p.alive)
                    .map(|(i, p)| (i as u32, DVec2::new(p.x, p.y))),
            );
        }
        Ok(())
    }

    /// A control tick with the robot's pose known: the core's tick between the bus's inputs and
    /// outputs.
    fn control_tick(&mut self, ep: &mut Endpoints, pose_w: RobotPose) -> Result<(), AgentError> {
        if self.core.is_none() {
            let brain =
                build_brain(self.scenario, self.opts, &self.task, &self.params, [pose_w.x, pose_w.y])?;
            let cfg = CoreConfig {
                interference: self.params.interference,
                ..CoreConfig::new(self.opts.agent, self.control_period.as_secs_f64())
            };
            self.core = Some(AgentCore::new(brain, cfg));
        }
        let core = self.core.as_mut().expect("built above");
        let now = self.now;
        let wall = Instant::now();
        ep.drain(now, &mut self.inbox)?;
        let scan_sample = ep.scans.latest()?;
        let scan =
            scan_sample.as_ref().map(|s| &s.payload().payload).filter(|s| s.count > 0).map(|s| ScanView {
                ranges: s.ranges(),
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_max: s.range_max,
            });
        let input = TickInput {
            now,
            wall,
            pose: Pose { position: DVec2::new(pose_w.x, pose_w.y), heading: pose_w.theta },
            others: &self.others,
            scan,
            messages: &self.inbox,
        };
        core.tick(&input, &mut self.output);
        drop(scan_sample);
        // The agent's log is its stdout (agent-<id>.log); warnings go to stderr too.
        for note in &self.output.notes {
            println!("agent {}: t={now}: {note}", self.opts.agent);
            if note.is_warning() {
                eprintln!("agent {}: {note}", self.opts.agent);
            }
        }
        if self.output.gave_up {
            self.gave_up = self.output.notes.last().map(|n| n.to_string());
        }
        let deliver_at = if ep.realtime { now } else { now + self.control_period };
        ep.send(&mut self.injector, &self.output, now, deliver_at)
    }

    /// The agent's report at the end of the run.
    fn report(&mut self, ep: &mut Endpoints, exit_reason: &str, wall_start: Instant) -> AgentReport {
        let in_flight = self.in_flight.take().unwrap_or_else(|| ep.in_flight());
        ep.decoder.finish();
        let mut sent = crate::metrics::KindCounts::new();
        let mut samples = crate::metrics::KindCounts::new();
        for kind in bus::faults::MessageKind::ALL {
            let (coord, idle) = (ep.coord_out.counters(), ep.idle_out.counters());
            let n = coord.sent(kind) + idle.sent(kind);
            if n > 0 {
                sent.insert(kind.name().to_string(), n);
            }
            let n = coord.samples(kind) + idle.samples(kind);
            if n > 0 {
                samples.insert(kind.name().to_string(), n);
            }
        }
        let core = self.core.as_ref().map(AgentCore::summary).unwrap_or_default();
        let CoreSummary {
            tasks,
            received,
            arcs_driven,
            arcs_blocked,
            arcs_raised,
            goals,
            negotiation_wall,
            negotiation_sim,
            path_update,
            distance_m,
            idle_s,
            stuck_s,
        } = core;
        AgentReport {
            agent: self.opts.agent,
            method: self.opts.method.name().to_string(),
            robot: self.scenario.robot_for(self.opts.agent as usize).name.clone(),
            restarted: self.opts.restarted,
            sim_seconds: self.now.as_secs_f64(),
            wall_seconds: wall_start.elapsed().as_secs_f64(),
            ticks: self.ticks,
            tasks,
            messages_sent: sent,
            samples_sent: samples,
            messages_received: received,
            messages_in_flight_at_exit: in_flight.counts(),
            messages_discarded_incomplete: ep.decoder.discarded(),
            samples_overflowed: ep.coord_in.overflowed() + ep.idle_in.overflowed(),
            arcs_driven,
            arcs_blocked,
            arcs_raised,
            goals,
            faults: serde_json::to_value(self.injector.counters()).unwrap_or(serde_json::Value::Null),
            negotiation_wall,
            negotiation_sim,
            path_update,
            distance_m,
            idle_s,
            stuck_s,
            gave_up: self.gave_up.clone(),
            exit_reason: exit_reason.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_velocity_command_carries_the_goal_and_the_interference_count() {
        let mut out = TickOutput {
            command: crate::nav::Command { velocity: 0.3, turn_rate: -0.5 },
            goal: Some(7),
            interferences: 4,
            ..TickOutput::default()
        };
        let c = velocity_command(2, &out);
        assert_eq!((c.agent, c.goal, c.vx, c.vy, c.omega, c.interferences), (2, 7, 0.3, 0.0, -0.5, 4));
        out.goal = None;
        assert_eq!(velocity_command(2, &out).goal, wire::NO_GOAL);
    }
}
