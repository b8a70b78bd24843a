//! Running one trial: the world process and one process per agent, supervised until the world
//! finishes, with scheduled crashes (`--kill`), Ctrl-C handling and shared-memory cleanup. A
//! death no fault injected is told at once; when every agent is gone before the end the world is
//! stopped (it would simulate an empty floor); the trial's status follows [`crate::status`].
//!
//! The harness re-executes its own binary in the `world` and `agent` roles (hidden subcommands
//! that call the same library entry points as the stand-alone `world` and `agent` binaries), so a
//! single `cargo run -p patrolbench` builds everything a run needs and never starts a stale binary.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use scenario::time::{SimDuration, SimTime};

use bus::hosts::{HostPlan, MAIN_HOST};

use crate::plan::TrialSpec;
pub use crate::status::Death;
use crate::status::{Ending, TrialFailure, TrialStatus, WorldEnd, classify};
use crate::supervise::{self, Exit, ProcessCounts, Supervisor};

pub use scenario::time::ClockMode;

/// Which process a `--kill` is for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum KillTarget {
    Agent(usize),
    /// The world process: the agents must notice it is gone and exit by themselves.
    World,
    /// The bridge of a host (`--hosts`): its agents are cut off from the rest (a partition).
    Bridge(String),
}

/// `--kill AGENT@TIME[:RESTART_AT]`, `--kill world@TIME` or `--kill bridge-HOST@TIME`: SIGKILL
/// an agent (optionally restarting it), the world or a host's bridge at a sim time.
#[derive(Clone, Debug, PartialEq)]
pub struct KillSpec {
    pub target: KillTarget,
    pub at: SimDuration,
    pub restart_at: Option<SimDuration>,
}

impl KillSpec {
    pub fn parse(text: &str) -> Result<Self, String> {
        let (agent, times) = text.split_once('@').ok_or_else(|| {
            format!("'{text}': expected AGENT@TIME[:RESTART_AT], world@TIME or bridge-HOST@TIME, e.g. 2@10m")
        })?;
        let target = match agent.trim() {
            "world" => KillTarget::World,
            b if b.starts_with("bridge-") => {
                let host = &b["bridge-".len()..];
                bus::hosts::validate_host_name(host).map_err(|e| format!("'{text}': {e}"))?;
                if host == bus::hosts::MAIN_HOST {
                    return Err(format!("'{text}': kill the main host's bridge with world@TIME instead"));
                }
                KillTarget::Bridge(host.to_string())
            }
            a => KillTarget::Agent(a.parse().map_err(|_| {
                format!("'{text}': '{agent}' is not an agent number, 'world' nor 'bridge-HOST'")
            })?),
        };
        let (at, restart) = match times.split_once(':') {
            Some((a, r)) => (a, Some(r)),
            None => (times, None),
        };
        let at = scenario::time::parse_duration(at).map_err(|e| format!("'{text}': {e}"))?;
        let restart_at =
            restart.map(scenario::time::parse_duration).transpose().map_err(|e| format!("'{text}': {e}"))?;
        if let Some(r) = restart_at {
            if !matches!(target, KillTarget::Agent(_)) {
                return Err(format!("'{text}': only agents can be restarted"));
            }
            if r <= at {
                return Err(format!("'{text}': the restart time must come after the kill time"));
            }
        }
        Ok(KillSpec { target, at, restart_at })
    }

    /// The supervised process name (`agent-2`, `world`).
    pub fn process(&self) -> String {
        match &self.target {
            KillTarget::Agent(a) => format!("agent-{a}"),
            KillTarget::World => "world".into(),
            KillTarget::Bridge(h) => format!("bridge-{h}"),
        }
    }
}

/// Everything a trial needs besides its [`TrialSpec`].
#[derive(Clone, Debug)]
pub struct TrialSetup {
    /// The program to run in the world/agent roles (normally the harness's own executable).
    pub program: PathBuf,
    /// Arguments that select the role before the role's own options, e.g. `["world"]`.
    pub world_role: Vec<OsString>,
    pub agent_role: Vec<OsString>,
    pub scenario_file: PathBuf,
    pub duration: SimDuration,
    pub clock: ClockMode,
    /// A TOML file with the effective fault model, if any.
    pub faults_file: Option<PathBuf>,
    pub kills: Vec<KillSpec>,
    /// Wall-clock limit for the whole trial (a hung child must not hang the harness).
    pub wall_timeout: Duration,
    pub spin: bool,
    /// The world relays the agents' broadcasts ([`bus::relay`]) when the clock is lockstep and
    /// nothing spins: every agent must be on the world's host.
    pub relay: bool,
    /// Agents placed on other hosts (`--hosts`), each host its own iceoryx2 domain bridged over
    /// Zenoh on loopback; `None`: one host.
    pub hosts: Option<Hosts>,
    /// `--set` method parameters for every agent.
    pub method_overrides: Vec<(String, String)>,
    /// `--record light|full`: what each trial records into its `run.mcap`; `None`: no recording.
    pub record: Option<crate::recording::Record>,
}

/// `--hosts`: where agents run, and the bridge program that connects the hosts.
#[derive(Clone, Debug)]
pub struct Hosts {
    /// `HOST:AGENTS[;...]` (see [`bus::hosts::HostPlan::parse`]), checked for every team size.
    pub spec: String,
    pub bridge_program: PathBuf,
    /// Hosts that are other machines: the harness starts neither their bridge nor their agents;
    /// it prints the `patrolbench join` command to run there and waits for them.
    pub remote: Vec<String>,
    /// Where the main host's bridge listens (default: a free loopback port).
    pub listen: Option<String>,
}

impl Hosts {
    /// Whether `host` is another machine's (started there by `patrolbench join`).
    pub fn is_remote(&self, host: &str) -> bool {
        self.remote.iter().any(|r| r == host)
    }
}

/// Whether `host` of a trial is another machine's.
fn host_is_remote(setup: &TrialSetup, host: &str) -> bool {
    setup.hosts.as_ref().is_some_and(|h| h.is_remote(host))
}

/// What the harness itself observed of a trial (the world and agents write their own files).
#[derive(Clone, Debug)]
pub struct TrialOutcome {
    pub spec: TrialSpec,
    pub run_id: u64,
    pub wall_seconds: f64,
    pub processes: ProcessCounts,
    pub deaths: Vec<Death>,
    /// The world finished its run (exit 0).
    pub world_ok: bool,
    /// Ctrl-C / SIGTERM stopped the trial (then `status` means nothing).
    pub interrupted: bool,
    pub status: TrialStatus,
    /// Why it failed or has no results.
    pub failure: Option<TrialFailure>,
    /// Sim time the harness saw the world reach.
    pub sim_seconds: f64,
    /// Shared-memory entries of the run still present after cleanup (should be empty).
    pub leftovers: Vec<String>,
}

/// What a running trial tells its caller.
#[derive(Debug)]
pub enum TrialEvent<'a> {
    /// Sim time reached, about five times a second.
    Progress(SimTime),
    /// The trial failed (told once, as soon as the harness knows), at this sim time.
    Failed(&'a TrialFailure, SimTime),
}

/// A run id unique on this machine: pid, time and a counter, so two runs never share services.
pub fn fresh_run_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    crate::plan::mix_seed(nanos ^ ((std::process::id() as u64) << 40) ^ n) & 0x0000_FFFF_FFFF_FFFF
}

fn world_command(setup: &TrialSetup, spec: &TrialSpec, run_id: u64) -> Command {
    let mut c = Command::new(&setup.program);
    c.env_remove(bus::hosts::HOST_ENV)
        .args(&setup.world_role)
        .arg("--scenario")
        .arg(&setup.scenario_file)
        .arg("--run-id")
        .arg(run_id.to_string())
        .arg("--agents")
        .arg(spec.agents.to_string())
        .arg("--seed")
        .arg(spec.seed.to_string())
        .arg("--duration")
        .arg(format!("{}s", setup.duration.as_secs_f64()))
        .arg("--clock")
        .arg(setup.clock.to_string())
        .arg("--out")
        .arg(&spec.dir);
    if setup.record.is_some() {
        c.arg("--observer-feed");
    }
    if relays(setup) {
        c.arg("--relay-broadcasts");
    }
    c
}

/// Whether a trial of `setup` relays the agents' broadcasts through the world.
fn relays(setup: &TrialSetup) -> bool {
    setup.relay && matches!(setup.clock, ClockMode::Lockstep) && !setup.spin
}

pub(crate) fn agent_command(
    setup: &TrialSetup,
    spec: &TrialSpec,
    run_id: u64,
    agent: usize,
    restarted: bool,
    plan: Option<&HostPlan>,
) -> Command {
    let mut c = Command::new(&setup.program);
    if let Some(plan) = plan {
        c.env(bus::hosts::HOST_ENV, plan.host_of(agent as u32));
    }
    c.args(&setup.agent_role)
        .arg("--scenario")
        .arg(&setup.scenario_file)
        .arg("--run-id")
        .arg(run_id.to_string())
        .arg("--agent")
        .arg(agent.to_string())
        .arg("--agents")
        .arg(spec.agents.to_string())
        .arg("--method")
        .arg(spec.method.name())
        .arg("--seed")
        .arg(spec.seed.to_string())
        .arg("--clock")
        .arg(setup.clock.to_string())
        .arg("--out")
        .arg(&spec.dir);
    if let Some(f) = &setup.faults_file {
        c.arg("--faults").arg(f);
    }
    for (name, value) in &setup.method_overrides {
        c.arg("--set").arg(format!("{name}={value}"));
    }
    if restarted {
        c.arg("--restarted");
    }
    if setup.spin {
        c.arg("--spin");
    }
    if relays(setup) {
        c.arg("--relayed-broadcasts");
    }
    c
}

pub(crate) fn log_file(dir: &Path, name: &str) -> std::io::Result<Stdio> {
    Ok(Stdio::from(fs::File::create(dir.join(format!("{name}.log")))?))
}

/// Sim time the world has reached, read from its clock service (for progress and `--kill`).
pub struct ClockWatch {
    /// The run's services on the main host, created before any process starts (see
    /// [`bus::services::create_run_services`]); declared first, dropped before the node.
    _services: bus::services::RunServices,
    _bus: bus::BusNode,
    clock: bus::Subscriber<bus::wire::ClockTick>,
    last: SimTime,
    final_seen: bool,
}

impl ClockWatch {
    /// The harness handles its own signals: its node leaves iceoryx2's signal latch alone.
    /// `team` is the trial's team, as the world and agents are told (`--agents`).
    pub fn open(run_id: u64, team: usize) -> Result<Self, bus::BusError> {
        let node = bus::BusNode::open_with_own_signals(run_id, team, bus::wire::HARNESS)?;
        let services = bus::services::create_run_services(node.node(), run_id, team)?;
        let clock = node.subscriber::<bus::wire::ClockTick>()?;
        Ok(ClockWatch { _services: services, _bus: node, clock, last: SimTime::ZERO, final_seen: false })
    }

    pub fn now(&mut self) -> SimTime {
        if let Ok(Some(tick)) = self.clock.latest() {
            let t = tick.payload().payload;
            self.last = SimTime(t.sim_time_us);
            self.final_seen |= t.is_final;
        }
        self.last
    }

    /// Whether the world has published its final tick (agents exit after it).
    pub fn final_seen(&mut self) -> bool {
        self.now();
        self.final_seen
    }
}

/// How long children get to exit after SIGTERM when the harness itself was asked to stop: the
/// whole stop must take under 2 s of wall time.
const INTERRUPT_GRACE: Duration = Duration::from_millis(700);

/// Run one trial to its end. `on_event` hears its progress about five times a second and its
/// failure as soon as the harness knows of it.
pub fn run_trial(
    setup: &TrialSetup,
    spec: &TrialSpec,
    mut on_event: impl FnMut(TrialEvent<'_>),
) -> std::io::Result<TrialOutcome> {
    fs::create_dir_all(&spec.dir)?;
    let mut t = Trial::new(setup, spec)?;
    match t.start() {
        Ok(()) => t.supervise(&mut on_event)?,
        Err(Started::Interrupted) => t.interrupted = true,
        Err(Started::Failed(why)) => {
            t.sup.shutdown(Duration::from_secs(2));
            t.clean_shared_memory();
            return Err(why);
        }
    }
    t.wind_down();
    t.finish(&mut on_event)
}

/// Why [`Trial::start`] did not start every process.
enum Started {
    /// Ctrl-C while waiting for the bridges.
    Interrupted,
    Failed(std::io::Error),
}

impl From<std::io::Error> for Started {
    fn from(e: std::io::Error) -> Self {
        Started::Failed(e)
    }
}

/// One trial while it runs: its processes, what is still to be done to them, what happened.
struct Trial<'a> {
    setup: &'a TrialSetup,
    spec: &'a TrialSpec,
    run_id: u64,
    started: Instant,
    sup: Supervisor,
    plan: Option<HostPlan>,
    watch: Option<ClockWatch>,
    /// The trial's recorder (`--record`), subscribed before the world starts.
    recording: Option<recorder::Recording>,
    deaths: Vec<Death>,
    /// Each process's current error log (a restarted agent writes a new one).
    logs: BTreeMap<String, String>,
    /// World, bridge and other non-agent kills still to carry out (agents kill themselves).
    pending_kills: Vec<KillSpec>,
    pending_restarts: Vec<(usize, SimDuration)>,
    /// Agents whose first life ends in their own injected SIGKILL.
    self_killers: Vec<String>,
    world_running: bool,
    world_ok: bool,
    /// The harness stopped the world: every agent was gone (the last one's exit).
    agents_gone: Option<Death>,
    interrupted: bool,
    /// The failure already told to the caller.
    told: bool,
}

impl<'a> Trial<'a> {
    fn new(setup: &'a TrialSetup, spec: &'a TrialSpec) -> std::io::Result<Self> {
        let run_id = fresh_run_id();
        let _ = bus::cleanup::cleanup_dead_nodes(run_id);
        let plan = match &setup.hosts {
            Some(h) => Some(
                HostPlan::parse(&h.spec, spec.agents)
                    .map_err(|e| std::io::Error::other(format!("--hosts {e}")))?,
            ),
            None => None,
        };
        Ok(Trial {
            setup,
            spec,
            run_id,
            started: Instant::now(),
            sup: Supervisor::new(),
            plan,
            watch: None,
            recording: None,
            deaths: Vec::new(),
            logs: BTreeMap::new(),
            // Only the world and bridges are killed by the harness; agents kill themselves
            // (`agent --sigkill-at`) and the harness restarts them.
            pending_kills: setup
                .kills
                .iter()
                .filter(|k| !matches!(k.target, KillTarget::Agent(_)))
                .cloned()
                .collect(),
            pending_restarts: setup
                .kills
                .iter()
                .filter_map(|k| match (&k.target, k.restart_at) {
                    (KillTarget::Agent(a), Some(r)) => Some((*a, r)),
                    _ => None,
                })
                .collect(),
            self_killers: setup
                .kills
                .iter()
                .filter(|k| matches!(k.target, KillTarget::Agent(_)))
                .map(KillSpec::process)
                .collect(),
            world_running: false,
            world_ok: false,
            agents_gone: None,
            interrupted: false,
            told: false,
        })
    }

    /// Start the bridges (if any), the world and every local agent.
    fn start(&mut self) -> Result<(), Started> {
        let (setup, spec, run_id) = (self.setup, self.spec, self.run_id);
        if let (Some(hosts), Some(plan)) = (&setup.hosts, &self.plan) {
            for host in plan.hosts().filter(|h| *h != MAIN_HOST) {
                let _ = bus::cleanup::cleanup_dead_nodes_in(run_id, host);
            }
            match start_bridges(
                &mut self.sup,
                hosts,
                plan,
                spec,
                run_id,
                setup.clock,
                &setup.method_overrides,
            ) {
                Ok(()) => {}
                Err(_) if supervise::stop_requested() => return Err(Started::Interrupted),
                Err(why) => return Err(Started::Failed(std::io::Error::other(why))),
            }
            for host in plan.hosts().filter(|h| !hosts.is_remote(h)) {
                self.logs.insert(format!("bridge-{host}"), format!("bridge-{host}.err.log"));
            }
        }
        // Subscribed before the world publishes: a short trial's final tick is not missed. The
        // run's services are created with it, before the world and the agents open them.
        self.watch = ClockWatch::open(run_id, spec.agents).ok();
        if let Some(record) = &setup.record {
            self.recording = crate::recording::start(record, run_id, spec.agents, &spec.dir);
        }
        let mut world = world_command(setup, spec, run_id);
        world
            .stdin(Stdio::null())
            .stdout(log_file(&spec.dir, "world")?)
            .stderr(log_file(&spec.dir, "world.err")?);
        self.sup.spawn("world", &mut world)?;
        self.logs.insert("world".into(), "world.err.log".into());
        self.world_running = true;
        let local: Vec<usize> = (0..spec.agents).filter(|&a| !self.is_remote(a)).collect();
        for agent in local {
            self.spawn_agent(agent, false)?;
        }
        Ok(())
    }

    /// Agents of another machine's host are started there (`patrolbench join`).
    fn is_remote(&self, agent: usize) -> bool {
        self.plan.as_ref().is_some_and(|p| host_is_remote(self.setup, p.host_of(agent as u32)))
    }

    fn spawn_agent(&mut self, agent: usize, restarted: bool) -> std::io::Result<()> {
        let name = format!("agent-{agent}");
        let mut c = agent_command(self.setup, self.spec, self.run_id, agent, restarted, self.plan.as_ref());
        // An agent's crash is carried out by the agent itself on the tick boundary (see
        // `agent --sigkill-at`), so lockstep runs with crashes repeat exactly.
        if !restarted && let Some(k) = self.setup.kills.iter().find(|k| k.target == KillTarget::Agent(agent))
        {
            c.arg("--sigkill-at").arg(format!("{}s", k.at.as_secs_f64()));
        }
        let log = if restarted { format!("{name}-restart") } else { name.clone() };
        c.stdin(Stdio::null())
            .stdout(log_file(&self.spec.dir, &log)?)
            .stderr(log_file(&self.spec.dir, &format!("{log}.err"))?);
        self.sup.spawn(&name, &mut c)?;
        self.logs.insert(name, format!("{log}.err.log"));
        Ok(())
    }

    fn now(&mut self) -> SimTime {
        self.watch.as_mut().map_or(SimTime::ZERO, |w| w.now())
    }

    /// Supervise until the world ends (or is stopped, or the harness is asked to stop).
    fn supervise(&mut self, on_event: &mut impl FnMut(TrialEvent<'_>)) -> std::io::Result<()> {
        let deadline = self.started + self.setup.wall_timeout;
        while self.world_running {
            if supervise::stop_requested() {
                break;
            }
            if Instant::now() >= deadline {
                let exit = format!(
                    "stopped the trial: it exceeded its wall-clock limit of {:.0} s",
                    self.setup.wall_timeout.as_secs_f64()
                );
                let death = Death {
                    process: "harness".into(),
                    description: format!("harness {exit}"),
                    exit,
                    wall_seconds: self.started.elapsed().as_secs_f64(),
                    ..Death::default()
                };
                self.record(death, on_event);
                break;
            }
            let now = self.now();
            on_event(TrialEvent::Progress(now));
            self.carry_out_kills_and_restarts(SimDuration(now.0))?;
            // A lockstep world runs many sim seconds per wall second: poll often while a kill
            // or restart is due so it lands close to its sim time (still only as exact as this).
            let poll = if self.pending_kills.is_empty() && self.pending_restarts.is_empty() {
                Duration::from_millis(200)
            } else {
                Duration::from_millis(2)
            };
            if let Some(event) = self.sup.next_exit(poll) {
                self.on_exit(event, on_event);
            }
        }
        // Ctrl-C reaches the whole process group: the world may have ended of it first.
        self.interrupted |= supervise::stop_requested();
        Ok(())
    }

    /// Scheduled crashes and restarts (sim time).
    fn carry_out_kills_and_restarts(&mut self, elapsed: SimDuration) -> std::io::Result<()> {
        let (sup, restarts) = (&mut self.sup, &mut self.pending_restarts);
        self.pending_kills.retain(|k| {
            if elapsed < k.at {
                return true;
            }
            sup.signal(&k.process(), libc::SIGKILL, true);
            if let (Some(r), KillTarget::Agent(agent)) = (k.restart_at, &k.target) {
                restarts.push((*agent, r));
            }
            false
        });
        let mut restart_now = Vec::new();
        self.pending_restarts.retain(|&(agent, at)| {
            if elapsed >= at && !sup.is_running(&format!("agent-{agent}")) {
                restart_now.push(agent);
                false
            } else {
                true
            }
        });
        for agent in restart_now {
            self.spawn_agent(agent, true)?;
        }
        Ok(())
    }

    /// One child exited: record it; stop the world if no agent is left to patrol.
    fn on_exit(&mut self, event: supervise::ExitEvent, on_event: &mut impl FnMut(TrialEvent<'_>)) {
        let self_killed = event.exit == Exit::Signalled(libc::SIGKILL)
            && self
                .self_killers
                .iter()
                .position(|n| *n == event.name)
                .map(|i| self.self_killers.remove(i))
                .is_some();
        let injected = self_killed
            || self.sup.records().any(|r| r.name == event.name && r.pid == event.pid && r.killed_by_harness);
        let is_world = event.name == "world";
        let stopped = is_world && self.agents_gone.is_some();
        let death = self.death_of(&event, injected, stopped);
        if !event.exit.is_ok() || event.name.starts_with("bridge-") {
            self.record(death.clone(), on_event);
            // Remove the dead process's node and ports now, so no live publisher keeps trying
            // to deliver to its queues for the rest of the run.
            cleanup_dead_everywhere(self.run_id, self.plan.as_ref());
        }
        if is_world {
            self.world_running = false;
            self.world_ok = event.exit == Exit::Ok;
            return;
        }
        if event.name.starts_with("agent-") && self.agents_gone.is_none() && self.every_agent_gone_early() {
            // Nothing moves any more: the world would simulate an empty floor to the end.
            self.agents_gone = Some(death);
            self.sup.signal("world", libc::SIGTERM, false);
        }
    }

    /// A death record of `event`, with the last line of the process's error log.
    fn death_of(&self, event: &supervise::ExitEvent, injected: bool, stopped: bool) -> Death {
        let log = self.logs.get(&event.name).cloned();
        Death {
            process: event.name.clone(),
            description: describe_exit(event, self.plan.as_ref()),
            exit: event.exit.describe(),
            injected,
            stopped_by_harness: stopped,
            wall_seconds: event.after.as_secs_f64(),
            last_error_line: log
                .as_ref()
                .and_then(|l| crate::status::last_error_line(&self.spec.dir.join(l))),
            log,
        }
    }

    /// Record a death; the first one that fails the trial is told at once.
    fn record(&mut self, death: Death, on_event: &mut impl FnMut(TrialEvent<'_>)) {
        let fails = crate::status::first_failure(std::slice::from_ref(&death)).is_some();
        if fails && !self.told && !supervise::stop_requested() {
            self.told = true;
            let now = self.now();
            on_event(TrialEvent::Failed(&crate::status::failure_of(&death), now));
        }
        self.deaths.push(death);
    }

    /// True when the world still runs but no agent does, none is due back and the world has not
    /// reached its end: agents exit after its final tick, which the clock shows, and so do their
    /// reports ("final tick"). Agents on another machine cannot be seen from here, and without a
    /// clock the end cannot be told: then never.
    fn every_agent_gone_early(&mut self) -> bool {
        let remote = (0..self.spec.agents).any(|a| self.is_remote(a));
        let agent_running = self.sup.running().any(|r| r.name.starts_with("agent-"));
        if !self.world_running || remote || agent_running || !self.pending_restarts.is_empty() {
            return false;
        }
        let ended = self.watch.as_mut().is_none_or(|w| w.final_seen());
        !ended && !(0..self.spec.agents).all(|a| saw_final_tick(&self.spec.dir, a))
    }

    /// The world is done (or gone): agents finish on the final tick or notice the world left;
    /// then the bridges are stopped and anything still running is stopped.
    fn wind_down(&mut self) {
        if self.interrupted || supervise::stop_requested() {
            self.interrupted = true;
            self.sup.shutdown(INTERRUPT_GRACE);
            return;
        }
        // Agents notice a vanished world after 2 s without a clock tick; allow for a loaded
        // machine.
        let wait_until = Instant::now() + Duration::from_secs(10);
        let is_bridge = |name: &str| name.starts_with("bridge-");
        while self.sup.running().any(|r| !is_bridge(&r.name))
            && Instant::now() < wait_until
            && !supervise::stop_requested()
        {
            if let Some(event) = self.sup.next_exit(Duration::from_millis(100))
                && !event.exit.is_ok()
            {
                let death = self.death_of(&event, false, false);
                self.deaths.push(death);
            }
        }
        // Every world and agent process is done: stop the bridges (they exit cleanly on SIGTERM);
        // after Ctrl-C the shutdown below does, without waiting for each.
        if !supervise::stop_requested() {
            self.deaths.extend(stop_bridges(&mut self.sup, self.plan.as_ref()));
        }
        let grace = if supervise::stop_requested() { INTERRUPT_GRACE } else { Duration::from_secs(2) };
        for event in self.sup.shutdown(grace) {
            let mut death = self.death_of(&event, false, false);
            death.description = format!(
                "{} (pid {}) did not exit by itself and was stopped: {}",
                event.name,
                event.pid,
                event.exit.describe()
            );
            death.exit = format!("did not exit by itself and was stopped ({})", event.exit.describe());
            self.deaths.push(death);
        }
        self.interrupted |= supervise::stop_requested();
    }

    /// Every host's domain on this machine (another machine's `join` cleans its own).
    fn clean_shared_memory(&self) -> Vec<String> {
        let hosts: Vec<String> = match &self.plan {
            Some(p) => p.hosts().filter(|h| !host_is_remote(self.setup, h)).map(str::to_string).collect(),
            None => vec![MAIN_HOST.to_string()],
        };
        let mut leftovers = Vec::new();
        for host in &hosts {
            let _ = bus::cleanup::cleanup_dead_nodes_in(self.run_id, host);
            let _ = bus::cleanup::remove_run_in(self.run_id, host);
            leftovers.extend(bus::cleanup::leftovers_in(self.run_id, host).unwrap_or_default());
        }
        leftovers
    }

    /// Clean up, decide the trial's status, write `harness.json`.
    fn finish(mut self, on_event: &mut impl FnMut(TrialEvent<'_>)) -> std::io::Result<TrialOutcome> {
        let sim_seconds = self.now().as_secs_f64();
        drop(self.watch.take());
        if let Some(recording) = self.recording.take() {
            crate::recording::finish(recording, &self.trial_end(sim_seconds), &self.spec.dir);
        }
        let leftovers = self.clean_shared_memory();
        let (status, failure) = self.status();
        if let Some(f) =
            failure.as_ref().filter(|_| status == TrialStatus::Failed && !self.told && !self.interrupted)
        {
            on_event(TrialEvent::Failed(f, SimTime::from_secs_f64(sim_seconds)));
        }
        let usage: Vec<serde_json::Value> = self
            .sup
            .records()
            .map(|r| {
                let u = r.usage.unwrap_or_default();
                serde_json::json!({ "name": r.name, "pid": r.pid, "max_rss_kib": u.max_rss_kib, "cpu_seconds": u.cpu_seconds })
            })
            .collect();
        HarnessRecord {
            run_id: self.run_id,
            world_ok: self.world_ok,
            interrupted: self.interrupted,
            status,
            failure: failure.as_ref(),
            deaths: &self.deaths,
            leftovers: &leftovers,
            usage: &usage,
            plan: self.plan.as_ref(),
        }
        .write(&self.spec.dir)?;
        Ok(TrialOutcome {
            spec: self.spec.clone(),
            run_id: self.run_id,
            wall_seconds: self.started.elapsed().as_secs_f64(),
            processes: self.sup.counts(),
            deaths: self.deaths,
            world_ok: self.world_ok,
            interrupted: self.interrupted,
            status,
            failure,
            sim_seconds,
            leftovers,
        })
    }

    /// The kills and deaths of the trial, for its recording.
    fn trial_end(&self, sim_seconds: f64) -> recorder::TrialEnd {
        recorder::TrialEnd {
            sim_seconds,
            kills: (self.setup.kills.iter())
                .map(|k| (k.process(), k.at.as_secs_f64(), k.restart_at.map(|r| r.as_secs_f64())))
                .collect(),
            deaths: self.deaths.iter().map(|d| (d.process.clone(), d.description.clone())).collect(),
        }
    }

    /// The trial's status from what the harness saw and what the world wrote.
    fn status(&self) -> (TrialStatus, Option<TrialFailure>) {
        let world = if !self.world_ok {
            WorldEnd::Died
        } else {
            match crate::results::read_world_json(&self.spec.dir.join("world.json")) {
                Ok(w) => WorldEnd::Finished { sim_seconds: w.sim_seconds },
                Err(_) => WorldEnd::NoSummary,
            }
        };
        classify(&Ending {
            deaths: &self.deaths,
            world_killed: self.deaths.iter().any(|d| d.injected && d.process == "world"),
            agents_gone: self.agents_gone.as_ref(),
            world,
            duration: self.setup.duration,
        })
    }
}

/// Whether agent `agent`'s last report (its restarted life's, if any) says it stopped on the
/// world's final tick.
fn saw_final_tick(dir: &Path, agent: usize) -> bool {
    let report = [format!("agent-{agent}-restarted.json"), format!("agent-{agent}.json")]
        .iter()
        .find_map(|name| fs::read_to_string(dir.join(name)).ok());
    report
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .is_some_and(|v| v["exit_reason"] == "final tick")
}

/// SIGTERM every running bridge and wait (5 s at most) for them to exit; the ones that failed.
pub(crate) fn stop_bridges(sup: &mut Supervisor, plan: Option<&HostPlan>) -> Vec<Death> {
    let is_bridge = |name: &str| name.starts_with("bridge-");
    let bridges: Vec<String> = sup.running().filter(|r| is_bridge(&r.name)).map(|r| r.name.clone()).collect();
    for name in &bridges {
        sup.signal(name, libc::SIGTERM, false);
    }
    let mut deaths = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while sup.running().any(|r| is_bridge(&r.name)) && Instant::now() < deadline {
        if let Some(event) = sup.next_exit(Duration::from_millis(100))
            && !event.exit.is_ok()
        {
            deaths.push(Death {
                process: event.name.clone(),
                description: describe_exit(&event, plan),
                exit: event.exit.describe(),
                wall_seconds: event.after.as_secs_f64(),
                ..Death::default()
            });
        }
    }
    deaths
}

/// A free TCP port on loopback for the main host's bridge to listen on.
fn free_loopback_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind(("127.0.0.1", 0))?.local_addr()?.port())
}

/// Start one bridge per host (the main host's listens on loopback, the others connect to it) and
/// wait until each one sees all the others, so no agent starts before its host is connected.
pub(crate) fn start_bridges(
    sup: &mut Supervisor,
    hosts: &Hosts,
    plan: &HostPlan,
    spec: &TrialSpec,
    run_id: u64,
    clock: ClockMode,
    overrides: &[(String, String)],
) -> Result<(), String> {
    let endpoint = match &hosts.listen {
        Some(e) => e.clone(),
        None => {
            let port = free_loopback_port()
                .map_err(|e| format!("find a free loopback port for the bridges: {e}"))?;
            format!("tcp/127.0.0.1:{port}")
        }
    };
    for host in plan.hosts().filter(|h| !hosts.is_remote(h)) {
        let mut c = Command::new(&hosts.bridge_program);
        if host == MAIN_HOST {
            c.env_remove(bus::hosts::HOST_ENV).arg("--listen").arg(&endpoint);
        } else {
            c.env(bus::hosts::HOST_ENV, host).arg("--connect").arg(&endpoint);
        }
        c.arg("--run-id")
            .arg(run_id.to_string())
            .arg("--host")
            .arg(host)
            .arg("--agents")
            .arg(spec.agents.to_string())
            .arg("--hosts")
            .arg(plan.to_spec())
            .arg("--out")
            .arg(&spec.dir);
        let name = format!("bridge-{host}");
        let log = |suffix: &str| log_file(&spec.dir, &format!("{name}{suffix}"));
        c.stdin(Stdio::null())
            .stdout(log("").map_err(|e| e.to_string())?)
            .stderr(log(".err").map_err(|e| e.to_string())?);
        sup.spawn(&name, &mut c).map_err(|e| format!("start {}: {e}", hosts.bridge_program.display()))?;
    }
    // Another machine needs a person to start it: wait long for it, and say what to run there.
    let wait = if hosts.remote.is_empty() { Duration::from_secs(30) } else { Duration::from_secs(30 * 60) };
    for host in &hosts.remote {
        eprintln!("{}", join_instructions(host, plan, spec, run_id, &endpoint, clock, overrides));
    }
    let deadline = Instant::now() + wait;
    loop {
        let missing: Vec<&str> = plan
            .hosts()
            .filter(|h| !hosts.is_remote(h))
            .filter(|h| !spec.dir.join(format!("bridge-{h}.ready")).is_file())
            .collect();
        if missing.is_empty() {
            for h in plan.hosts() {
                let _ = fs::remove_file(spec.dir.join(format!("bridge-{h}.ready")));
            }
            return Ok(());
        }
        if let Some(event) = sup.next_exit(Duration::from_millis(20)) {
            let log = spec.dir.join(format!("{}.err.log", event.name));
            let why = fs::read_to_string(&log).unwrap_or_default();
            let why = why.trim();
            let why = if why.is_empty() { format!(" (see {})", log.display()) } else { format!(": {why}") };
            return Err(format!(
                "{} {} before the hosts were connected{why}",
                event.name,
                event.exit.describe()
            ));
        }
        if Instant::now() >= deadline {
            return Err(format!("the bridges of {} did not connect within {wait:?}", missing.join(", ")));
        }
        if supervise::stop_requested() {
            return Err("interrupted while the bridges were connecting".into());
        }
    }
}

/// What to run on a remote host's machine to join this trial.
fn join_instructions(
    host: &str,
    plan: &HostPlan,
    spec: &TrialSpec,
    run_id: u64,
    endpoint: &str,
    clock: ClockMode,
    overrides: &[(String, String)],
) -> String {
    let reach = endpoint.replace("0.0.0.0", "<this machine's address>");
    let sets: String = overrides.iter().map(|(k, v)| format!(" --set '{k}={v}'")).collect();
    format!(
        "host {host} (agents {agents}) is another machine: copy the run's scenario files there and run\n  \
         patrolbench join --connect {reach} --run-id {run_id} --host {host} --hosts '{hosts}' \
         --agents {n} --method {method} --seed {seed} --clock {clock} --scenario SCENARIO.toml \
         [--faults FAULTS.toml]{sets} --out DIR\n\
         waiting for host {host} (30 min at most)...",
        agents = plan.participants_on(host).iter().map(u32::to_string).collect::<Vec<_>>().join(","),
        hosts = plan.to_spec(),
        n = spec.agents,
        method = spec.method.name(),
        seed = spec.seed,
    )
}

/// A process exit as the results tell it; a bridge's exit says which agents it cut off.
fn describe_exit(event: &supervise::ExitEvent, plan: Option<&HostPlan>) -> String {
    let base = format!("{} (pid {}) {}", event.name, event.pid, event.exit.describe());
    match (event.name.strip_prefix("bridge-"), plan) {
        (Some(host), Some(_)) if host == MAIN_HOST => {
            format!("{base}: partition, every other host is cut off from the world")
        }
        (Some(host), Some(plan)) => {
            let agents: Vec<String> = plan.agent_mask(host).iter().map(|a| a.to_string()).collect();
            format!("{base}: partition, host {host} (agents {}) is cut off from the world", agents.join(", "))
        }
        _ => base,
    }
}

/// Clean dead nodes in every host's domain of the run.
fn cleanup_dead_everywhere(run_id: u64, plan: Option<&HostPlan>) {
    match plan {
        Some(p) => {
            for host in p.hosts() {
                let _ = bus::cleanup::cleanup_dead_nodes_in(run_id, host);
            }
        }
        None => {
            let _ = bus::cleanup::cleanup_dead_nodes(run_id);
        }
    }
}

fn read_bridge_report(dir: &Path, host: &str) -> Option<serde_json::Value> {
    let text = fs::read_to_string(dir.join(format!("bridge-{host}.json"))).ok()?;
    serde_json::from_str(&text).ok()
}

/// What the harness saw of a trial, written as `harness.json` in the trial folder (run id,
/// hosts and bridges, deaths, shared memory left), even when the world died and left no results,
/// so a failed trial can be examined.
struct HarnessRecord<'a> {
    run_id: u64,
    world_ok: bool,
    interrupted: bool,
    status: TrialStatus,
    failure: Option<&'a TrialFailure>,
    deaths: &'a [Death],
    leftovers: &'a [String],
    usage: &'a [serde_json::Value],
    plan: Option<&'a HostPlan>,
}

impl HarnessRecord<'_> {
    fn write(&self, dir: &Path) -> std::io::Result<()> {
        let bridges: Vec<serde_json::Value> = self
            .plan
            .map(|p| p.hosts().filter_map(|h| read_bridge_report(dir, h)).collect())
            .unwrap_or_default();
        let run_id = self.run_id;
        let v = serde_json::json!({
            "run_id": run_id,
            "shared_memory_prefix": format!("pb{run_id}_"),
            "hosts": self.plan.map(HostPlan::to_spec),
            // what each host's bridge forwarded, and the partitions it saw (hosts that went away)
            "bridges": bridges,
            "world_ok": self.world_ok,
            "interrupted": self.interrupted,
            "status": self.status,
            "failure": self.failure,
            "deaths": self.deaths,
            "shared_memory_leftovers": self.leftovers,
            // peak resident memory and CPU time of every child, from wait4 (wall-clock dependent)
            "process_usage": self.usage,
        });
        let text = serde_json::to_string_pretty(&v).map_err(std::io::Error::other)? + "\n";
        fs::write(dir.join("harness.json"), text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_modes_parse() {
        assert_eq!(ClockMode::parse("lockstep").unwrap(), ClockMode::Lockstep);
        assert_eq!(ClockMode::parse("realtime").unwrap(), ClockMode::Realtime(1.0));
        assert_eq!(ClockMode::parse("realtime:4").unwrap(), ClockMode::Realtime(4.0));
        assert!(ClockMode::parse("realtime:-1").is_err());
        assert!(ClockMode::parse("fast").unwrap_err().contains("not a clock mode"));
    }

    #[test]
    fn kill_specs_parse() {
        assert_eq!(
            KillSpec::parse("2@10m").unwrap(),
            KillSpec { target: KillTarget::Agent(2), at: SimDuration::from_secs(600), restart_at: None }
        );
        assert_eq!(KillSpec::parse("world@1m").unwrap().target, KillTarget::World);
        assert!(KillSpec::parse("world@1m:2m").unwrap_err().contains("only agents can be restarted"));
        assert_eq!(KillSpec::parse("bridge-b@1m").unwrap().target, KillTarget::Bridge("b".into()));
        assert_eq!(KillSpec::parse("bridge-b@1m").unwrap().process(), "bridge-b");
        assert!(KillSpec::parse("bridge-b@1m:2m").unwrap_err().contains("only agents"));
        assert!(KillSpec::parse("bridge-main@1m").unwrap_err().contains("world@TIME"));
        assert!(KillSpec::parse("bridge-B@1m").unwrap_err().contains("host name"));
        assert_eq!(KillSpec::parse("1@60s:120s").unwrap().restart_at, Some(SimDuration::from_secs(120)));
        assert!(KillSpec::parse("1@60s:30s").unwrap_err().contains("after"));
        assert!(KillSpec::parse("x@1m").is_err());
        assert!(KillSpec::parse("3").unwrap_err().contains("AGENT@TIME"));
    }

    #[test]
    fn run_ids_differ() {
        let a = fresh_run_id();
        let b = fresh_run_id();
        assert_ne!(a, b);
    }
}
