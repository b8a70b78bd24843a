//! Service naming and limits: every iceoryx2 service of a run is built here, through one
//! function per messaging pattern, so that every process asks for exactly the same limits (the
//! creator's values win and an opener asking for more fails).
//!
//! Names are `patrolbench/<run_id>/<name>`. Each run also uses its own iceoryx2 file prefix
//! (`pb<run_id>_`, or `pb<run_id>h<host>_` on another host's domain, see [`crate::hosts`]), so
//! everything a run leaves in `/dev/shm` (its segments, and its files in the iceoryx2 root,
//! [`iceoryx_root`]) can be found (and tested for) by that prefix, and runs never see each other.
//!
//! The iceoryx2 root (node and service files) is `/dev/shm/patrolbench-iox2-<uid>/`, not
//! iceoryx2's default `/tmp/iceoryx2/`: iceoryx2 `fsync`s every static file it creates, and a
//! run creates hundreds (services and nodes of every process, fresh ones in every latency
//! block); on an ext4 `/tmp` those syncs and inode allocations were most of a run's system
//! time (`patrolbench latency --agents 2,8,24`: 18.5 s system, 29 s wall, against 6.7 s and
//! 23 s on tmpfs). One directory per user, so that users of one machine do not share it.
//!
//! Overflow policy: every publish-subscribe service uses iceoryx2's *safe overflow* (a full
//! receiver queue drops its oldest sample). A sender therefore never blocks, not even on a
//! subscriber whose process died (measured: with safe overflow off, `send()` blocked until the
//! dead subscriber was cleaned up). The queues are sized so that live receivers, which drain
//! them every wake-up, never overflow in normal use:
//! - latest-value streams (poses, scans, clock) keep a short queue: only the newest matters;
//! - one-per-agent-per-tick streams (tick-done, commands) hold several ticks of a full team;
//! - coordination holds 64 samples per sender and receiver (iceoryx2 gives every publisher-
//!   subscriber pair its own queue of the buffer size): one sender puts a few messages per tick
//!   in a receiver's queue (an announce, an offer, an award, a task completion of up to 32
//!   arcs per sample), and a receiver polls it by the next tick; the same holds for each agent's
//!   direct lane (`coordination-to/<agent>`). Each queue is mapped by both ends, so its depth
//!   is resident memory paid team x team times: at 128 agents an agent's queue mappings took
//!   14.7 of its 42 MiB with 256-deep coordination queues, 6.6 with 64 (docs/performance.md,
//!   "Agent memory").

use core::fmt;

use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{FileName, SemanticString, ServiceName, ipc};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::wire::{
    AgentSet, ClockTick, Coordination, Envelope, IdlenessBroadcast, LaserScan, ParticipantId, Payload,
    RobotPoses, TickDone, VelocityCommand,
};

/// Why a service or port could not be opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusError {
    pub what: String,
    pub cause: String,
}

impl BusError {
    pub fn new(what: impl Into<String>, cause: impl fmt::Debug) -> Self {
        BusError { what: what.into(), cause: format!("{cause:?}") }
    }
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "bus: {}: {}", self.what, self.cause)
    }
}

impl std::error::Error for BusError {}

/// The iceoryx2 configuration of one run on this process's host ([`crate::hosts::local_host`]):
/// the global config with the run's file prefix.
pub fn run_config(run_id: u64) -> Result<Config, BusError> {
    run_config_in(run_id, crate::hosts::local_host())
}

/// The iceoryx2 configuration of run `run_id` on host `host` (the harness reaches every host's
/// domain on one machine through this).
pub fn run_config_in(run_id: u64, host: &str) -> Result<Config, BusError> {
    quiet_logs();
    let mut config = Config::global_config().clone();
    let prefix = run_prefix_in(run_id, host);
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| BusError::new(format!("file prefix '{prefix}'"), e))?;
    let root = iceoryx_root();
    let path = iceoryx2::prelude::Path::new(root.as_bytes())
        .map_err(|e| BusError::new(format!("iceoryx2 root '{root}'"), e))?;
    config.global.set_root_path(&path);
    config.defaults.publish_subscribe.subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
    // iceoryx2 scans for dead nodes on every node creation and destruction and every service
    // open, each scan listing the run's node folder (one file per node and service it uses:
    // about 22,000 at 128 agents), so a large team's start-up grew with the cube of its size.
    // Dead nodes are cleaned where a death is noticed instead ([`crate::cleanup`]: the
    // harness before a restart and after a run, the world when an agent is gone).
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

/// How many departed publishers' connections a subscriber keeps while they still hold unread
/// samples (iceoryx2's default: 128). iceoryx2 allocates a subscriber's connection table for
/// that many plus its service's publishers, at about 4 KiB per entry, whether used or not: with
/// the default, the 32 broadcast-lane subscribers of an agent in a 48-agent team took 16 MiB of
/// heap (42.6 instead of 26.1 MiB resident). Eight is plenty: a publisher departs when its
/// process exits, our subscribers borrow at most two samples at a time (so an eviction always
/// finds a connection that is not borrowed from), and the samples of a ninth departing
/// publisher with unread data would be dropped with it (a crashed or finished process's last
/// messages).
pub const EXPIRED_CONNECTIONS: usize = 8;

/// The iceoryx2 root of every run (see the module doc): on tmpfs, one per user.
pub fn iceoryx_root() -> String {
    // SAFETY: getuid(2) has no preconditions, touches no memory of ours and cannot fail.
    format!("/dev/shm/patrolbench-iox2-{}/", unsafe { libc::getuid() })
}

/// iceoryx2 logs warnings (e.g. "no config file was loaded") on stderr of every process; keep
/// only errors unless `IOX2_LOG_LEVEL` asks for more.
pub(crate) fn quiet_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error));
}

/// The file prefix of a run's shared-memory and iceoryx2-root entries on this process's host.
pub fn run_prefix(run_id: u64) -> String {
    run_prefix_in(run_id, crate::hosts::local_host())
}

/// The file prefix of run `run_id` on `host`: `pb<run>_` on the main host, `pb<run>h<host>_`
/// elsewhere. No prefix is a prefix of another run's or host's, so domains never overlap.
pub fn run_prefix_in(run_id: u64, host: &str) -> String {
    if host == crate::hosts::MAIN_HOST { format!("pb{run_id}_") } else { format!("pb{run_id}h{host}_") }
}

/// The iceoryx2 node name of participant `who` in run `run_id`.
pub fn node_name(run_id: u64, who: ParticipantId) -> String {
    format!("{}{who}", node_name_prefix(run_id))
}

/// What every node name of run `run_id` starts with (the participant id follows).
pub fn node_name_prefix(run_id: u64) -> String {
    format!("patrolbench-{run_id}-")
}

/// The full service name of `name` in run `run_id`.
pub fn service_name(run_id: u64, name: &str) -> Result<ServiceName, BusError> {
    let full = format!("patrolbench/{run_id}/{name}");
    ServiceName::new(&full).map_err(|e| BusError::new(format!("service name '{full}'"), e))
}

/// How one limit of a service follows the run's team.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// The same for every team.
    Fixed(usize),
    /// One port per participant of the run (its agents, the world, the harness), plus
    /// [`SPARE_PORTS`].
    Participants,
    /// The agents of one broadcast lane ([`COORDINATION_LANE`]), plus a bridge and a spare.
    LaneAgents,
    /// This many per agent of the team.
    PerAgent(usize),
}

/// Ports a team-sized service keeps beyond one per participant: a host's bridge, a monitor or
/// cleanup tool. A bridged host's remote agents reach its services through its one bridge.
pub const SPARE_PORTS: usize = 2;

/// The participants of a run with `team` agents: the agents, the world, the harness and the
/// trial recorder.
pub const fn participants(team: usize) -> usize {
    team + 3
}

impl Limit {
    /// The limit for a run of `team` agents.
    pub const fn of(self, team: usize) -> usize {
        match self {
            Limit::Fixed(n) => n,
            Limit::Participants => participants(team) + SPARE_PORTS,
            Limit::LaneAgents => team.div_ceil(BROADCAST_LANES as usize) + 2,
            Limit::PerAgent(n) => n * team,
        }
    }
}

/// Most nodes (processes) that may open one service of a run with `team` agents: every
/// participant, a bridge's two nodes, and a few helpers (a cleanup tool, a monitor).
pub const fn max_nodes(team: usize) -> usize {
    participants(team) + 6
}

/// Most notifiers of one wake-up service ([`open_wake_service`]) in a run with `team` agents.
pub const fn max_notifiers(team: usize) -> usize {
    participants(team) + 2 + SPARE_PORTS
}

/// The limits of one publish-subscribe service. Team-sized limits ([`Limit`]) are computed
/// from the run's team when the service is opened: every process of a run is told the team
/// before it opens anything (`--agents`, as it is told the run id), so all of them ask for the
/// same limits and a small team's segments stay small.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PubSubSpec {
    pub name: &'static str,
    pub publishers: Limit,
    pub subscribers: Limit,
    /// Samples a subscriber's queue holds, per publisher.
    pub buffer_size: Limit,
}

impl PubSubSpec {
    pub const fn max_publishers(&self, team: usize) -> usize {
        self.publishers.of(team)
    }
    pub const fn max_subscribers(&self, team: usize) -> usize {
        self.subscribers.of(team)
    }
}

/// Clock ticks: world -> every agent and the harness; short queue, newest wins.
pub const CLOCK: PubSubSpec = PubSubSpec {
    name: "clock",
    publishers: Limit::Fixed(2),
    subscribers: Limit::Participants,
    buffer_size: Limit::Fixed(16),
};
/// Tick-done: every agent -> world (and harness); room for four ticks of a full team.
pub const TICK_DONE: PubSubSpec = PubSubSpec {
    name: "tick-done",
    publishers: Limit::Participants,
    subscribers: Limit::Fixed(4),
    buffer_size: Limit::Fixed(256),
};
/// Poses: world -> everyone; only the newest matters.
pub const POSES: PubSubSpec = PubSubSpec {
    name: "poses",
    publishers: Limit::Fixed(2),
    subscribers: Limit::Participants,
    buffer_size: Limit::Fixed(2),
};
/// Poses for observers that do not take part in the lockstep (the trial recorder): the world
/// publishes every control tick's poses here as well as on [`POSES`], which keeps only the 2
/// newest. A recorder that never holds the clock back falls behind by many ticks whenever it is
/// descheduled (a lockstep world runs thousands of control ticks a second), so this queue holds
/// 2048 ticks for its one subscriber, and the world waits while it is that far ahead
/// ([`OBSERVER_ACK`]); the service exists only when a recorder runs.
pub const OBSERVER_POSES: PubSubSpec = PubSubSpec {
    name: "observer-poses",
    publishers: Limit::Fixed(2),
    subscribers: Limit::Fixed(1),
    buffer_size: Limit::Fixed(2048),
};
/// The recorder's progress on [`OBSERVER_POSES`], recorder -> world: the last control tick it
/// has read (a [`crate::wire::ClockTick`]). The world never gets a whole observer queue ahead of
/// it, so no pose is lost while the recorder is descheduled; only the newest matters.
pub const OBSERVER_ACK: PubSubSpec = PubSubSpec {
    name: "observer-ack",
    publishers: Limit::Fixed(1),
    subscribers: Limit::Fixed(2),
    buffer_size: Limit::Fixed(1),
};
/// People for observers, beside [`OBSERVER_POSES`] and as deep: every control tick's
/// [`crate::wire::PeoplePoses`]; the world publishes it only with the observer feed on and people
/// in the scenario.
pub const OBSERVER_PEOPLE: PubSubSpec = PubSubSpec {
    name: "observer-people",
    publishers: Limit::Fixed(2),
    subscribers: Limit::Fixed(1),
    buffer_size: Limit::Fixed(2048),
};
/// Velocity commands: every agent -> world.
pub const COMMANDS: PubSubSpec = PubSubSpec {
    name: "commands",
    publishers: Limit::Participants,
    subscribers: Limit::Fixed(4),
    buffer_size: Limit::Fixed(256),
};
/// Shared coordination broadcasts: of participants that are not agents (tools, tests), and of
/// the simulation agents ([`crate::BusNode::publisher`]; their receivers poll it when a sender
/// posted to them, [`crate::presence::Presence::post_all`]). Every agent reads it. Event-driven agents (the latency
/// agents) broadcast on broadcast lanes instead ([`COORDINATION_LANE`]).
pub const COORDINATION: PubSubSpec = PubSubSpec {
    name: "coordination",
    publishers: Limit::Participants,
    subscribers: Limit::Participants,
    buffer_size: Limit::Fixed(64),
};
/// Direct coordination: one service per agent, `coordination-to/<agent>`: any agent -> that
/// agent, for coordination samples with exactly one receiver (offers, acks, bids, "no offer"), so
/// they reach one queue instead of every agent's. Three subscribers: the owner, a bridge and the
/// trial recorder.
pub const COORDINATION_TO: PubSubSpec = PubSubSpec {
    name: "coordination-to",
    publishers: Limit::Participants,
    subscribers: Limit::Fixed(3),
    buffer_size: Limit::Fixed(64),
};
/// Agents' broadcast lanes: [`BROADCAST_LANES`] services, `coordination-lane/<k>`, agent `a`
/// broadcasting on lane `a % BROADCAST_LANES` (announces, awards, task-completes: samples with
/// several receivers). Why not one service for all: iceoryx2 looks at every publisher's queue
/// of a service on each `receive`, so on one shared service a receiver's poll for one announce
/// looked at the queues of the whole team (a raw 24-way fan-out whose leaves each also held an
/// idle publisher on the fan-out service: 214 -> 244 us, median of nine alternating runs). A
/// wake-up names its senders ([`crate::WakeHint::senders`]), and the receiver polls their lanes
/// only: one publisher each in a team of up to 32, two in a team of 64. Why not always one per
/// agent: every service a process opens costs it milliseconds at start-up (iceoryx2 parses the
/// service's TOML description and formats its whole configuration for each port), and a team
/// opens team x lanes of them: the bus test's 64-agent team started in 6 s on one shared
/// service, 12 s with 64 lanes, 10-11 s with 32. Publishers: the agents of the lane, a bridge.
/// Lanes pay off for receivers that poll what their wake-ups name; the simulation agents, which
/// poll what senders posted to them, measured no gain from them at 48 or 128 agents and 2.5 MiB
/// more per agent for the 32 services, so they broadcast on the shared service
/// ([`COORDINATION`]).
pub const COORDINATION_LANE: PubSubSpec = PubSubSpec {
    name: "coordination-lane",
    publishers: Limit::LaneAgents,
    subscribers: Limit::Participants,
    buffer_size: Limit::Fixed(256),
};

/// How many broadcast lanes a type with them has (see [`COORDINATION_LANE`]).
pub const BROADCAST_LANES: u32 = 32;

/// The broadcast lane agent `agent` publishes on.
pub const fn broadcast_lane(agent: ParticipantId) -> u32 {
    agent % BROADCAST_LANES
}

/// The broadcast lanes of the agents in `agents` (bit k = lane k): lane k holds the agents whose
/// id is k modulo [`BROADCAST_LANES`] (a power of two dividing 64), i.e. the set's words OR-ed
/// together and folded onto their low `BROADCAST_LANES` bits.
pub fn broadcast_lanes_of(agents: AgentSet) -> u64 {
    let mut lanes = agents.words().iter().fold(0, |m, w| m | w);
    let mut width = u64::BITS;
    while width > BROADCAST_LANES {
        width /= 2;
        lanes = (lanes | (lanes >> width)) & ((1 << width) - 1);
    }
    lanes
}

/// Idleness broadcasts (baselines): every agent -> every agent, one per agent per tick at most.
pub const IDLENESS: PubSubSpec = PubSubSpec {
    name: "idleness",
    publishers: Limit::Participants,
    subscribers: Limit::Participants,
    buffer_size: Limit::Fixed(128),
};

/// The world's relay board of one type's broadcasts ([`crate::relay`]).
#[derive(Clone, Copy, Debug)]
pub struct RelaySpec {
    /// The board's name after the run prefix (`/dev/shm/<prefix><name>`).
    pub name: &'static str,
    /// Envelopes it holds per control tick.
    pub capacity: Limit,
}

/// The relay board of the agents' coordination broadcasts: as many envelopes as one control
/// tick of the whole team can bring, the depth of the world's queue from each sender on the
/// shared service (what direct broadcasts give every receiver). Bursts need it: 96 DTAP agents
/// overflowed a relay of 1024 at the start of a run.
pub const COORDINATION_RELAY: RelaySpec =
    RelaySpec { name: "coordination-relay", capacity: Limit::PerAgent(COORDINATION.buffer_size.of(1)) };
/// The relay board of the agents' idleness broadcasts (see [`COORDINATION_RELAY`]).
pub const IDLENESS_RELAY: RelaySpec =
    RelaySpec { name: "idleness-relay", capacity: Limit::PerAgent(IDLENESS.buffer_size.of(1)) };

/// Binds a payload type to its service's limits.
pub trait Channel: Payload {
    const SPEC: PubSubSpec;
    /// The world's relay board of this type's broadcasts, if it has one ([`crate::relay`]).
    const RELAY: Option<RelaySpec> = None;
    /// Per-receiver services (`<name>/<agent>`) for single-receiver samples, if the type has them.
    const DIRECT: Option<PubSubSpec> = None;
    /// Broadcast lanes (`<name>/<lane>`, see [`COORDINATION_LANE`]) agents broadcast on instead
    /// of [`Channel::SPEC`], if the type has them.
    const LANES: Option<PubSubSpec> = None;
}

/// The name of service `index` of a per-agent or per-lane `spec` (`coordination-to/<agent>`,
/// `coordination-lane/<lane>`).
pub fn lane_name(spec: &PubSubSpec, index: u32) -> String {
    format!("{}/{index}", spec.name)
}

impl Channel for ClockTick {
    const SPEC: PubSubSpec = CLOCK;
}
impl Channel for TickDone {
    const SPEC: PubSubSpec = TICK_DONE;
}
impl Channel for RobotPoses {
    const SPEC: PubSubSpec = POSES;
}
impl Channel for VelocityCommand {
    const SPEC: PubSubSpec = COMMANDS;
}
impl Channel for Coordination {
    const SPEC: PubSubSpec = COORDINATION;
    const RELAY: Option<RelaySpec> = Some(COORDINATION_RELAY);
    const DIRECT: Option<PubSubSpec> = Some(COORDINATION_TO);
    const LANES: Option<PubSubSpec> = Some(COORDINATION_LANE);
}
impl Channel for IdlenessBroadcast {
    const SPEC: PubSubSpec = IDLENESS;
    const RELAY: Option<RelaySpec> = Some(IDLENESS_RELAY);
}
/// Laser scans: one service per agent, `scan/<agent>`: world -> that agent (and a monitor).
impl Channel for LaserScan {
    const SPEC: PubSubSpec = PubSubSpec {
        name: "scan",
        publishers: Limit::Fixed(2),
        subscribers: Limit::Fixed(4),
        buffer_size: Limit::Fixed(2),
    };
}

/// A publish-subscribe service handle.
pub type PubSubService<P> = publish_subscribe::PortFactory<ipc::Service, Envelope<P>, ()>;

/// Open (or create) the publish-subscribe service `name` of run `run_id`, a run of `team`
/// agents, with the limits `spec`. The only place where pub-sub services are built.
pub fn open_pubsub<P: Payload>(
    node: &Node<ipc::Service>,
    run_id: u64,
    team: usize,
    name: &str,
    spec: &PubSubSpec,
) -> Result<PubSubService<P>, BusError> {
    node.service_builder(&service_name(run_id, name)?)
        .publish_subscribe::<Envelope<P>>()
        .enable_safe_overflow(true)
        .max_publishers(spec.max_publishers(team))
        .max_subscribers(spec.max_subscribers(team))
        .max_nodes(max_nodes(team))
        .subscriber_max_buffer_size(spec.buffer_size.of(team))
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .open_or_create()
        .map_err(|e| BusError::new(format!("open service '{name}'"), e))
}

/// An event service handle.
pub type EventService = event::PortFactory<ipc::Service>;

/// The wake-up service of one receiving process: `wake/<participant>`. Any participant may
/// notify it; only its owner listens.
/// The largest event id a wake-up carries (a [`crate::WakeHint`]).
pub const WAKE_EVENT_ID_MAX: usize = 7;

pub fn open_wake_service(
    node: &Node<ipc::Service>,
    run_id: u64,
    team: usize,
    owner: ParticipantId,
) -> Result<EventService, BusError> {
    let name = format!("wake/{owner}");
    node.service_builder(&service_name(run_id, &name)?)
        .event()
        // The listener drains one counter per possible event id on every wake-up: iceoryx2's
        // default of 256 ids made that drain ~2 us (256 atomic swaps); we send ids 0..=7.
        .event_id_max_value(WAKE_EVENT_ID_MAX)
        .max_listeners(2)
        .max_notifiers(max_notifiers(team))
        .max_nodes(max_nodes(team))
        .open_or_create()
        .map_err(|e| BusError::new(format!("open event service '{name}'"), e))
}

/// How long the processes of a team of `team` may take to open their services, in wall time:
/// 60 s, plus 20 ms per ordered pair of agents. Why per pair: iceoryx2 connects every
/// publisher to every subscriber of a service through files in one /dev/shm directory, and an
/// agent publishes to every other's direct lane and subscribes to every other's broadcasts, so
/// a team's start-up creates team x team files, one at a time under the directory's lock
/// (measured: 128 agents made about 54,000 files in 2.5 minutes on the loaded 2-core machine).
/// 128 agents get 388 s; up to 54 agents, 60 s.
pub fn startup_allowance(team: usize) -> std::time::Duration {
    let pairs = (team * team.saturating_sub(1)) as u64;
    std::time::Duration::from_secs(60).max(std::time::Duration::from_millis(60_000 + 20 * pairs))
}

/// Every service the processes of a run with `team` agents open on one host, created ahead of
/// them; dropping it closes this process's handles (the services live on while others hold
/// theirs).
pub struct RunServices {
    _clock: PubSubService<ClockTick>,
    _tick_done: PubSubService<TickDone>,
    _poses: PubSubService<RobotPoses>,
    _commands: PubSubService<VelocityCommand>,
    _coordination: PubSubService<Coordination>,
    _idleness: PubSubService<IdlenessBroadcast>,
    _per_agent: Vec<(PubSubService<Coordination>, PubSubService<LaserScan>)>,
    _wake: Vec<EventService>,
}

/// Create the services every process of a run of `team` agents opens (the shared ones, each
/// agent's direct lane, scan service and wake-up service, the world's and the harness's
/// wake-up services), before any of them starts. Why: iceoryx2 retries an open without pause
/// while another process is still creating the service, and a team's agents all open the
/// same services at once (every agent a direct lane to every other: team x team opens); on a
/// loaded 2-core machine 128 agents then spun in those retries for minutes, starving the
/// creators. Opening a service that exists is the cheap path. Broadcast lanes are left to the
/// latency agents that use them.
pub fn create_run_services(
    node: &Node<ipc::Service>,
    run_id: u64,
    team: usize,
) -> Result<RunServices, BusError> {
    let mut per_agent = Vec::with_capacity(team);
    let mut wake = Vec::with_capacity(team + 2);
    for agent in 0..team as ParticipantId {
        let direct = open_pubsub(node, run_id, team, &lane_name(&COORDINATION_TO, agent), &COORDINATION_TO)?;
        let scan = open_pubsub(node, run_id, team, &format!("scan/{agent}"), &LaserScan::SPEC)?;
        per_agent.push((direct, scan));
        wake.push(open_wake_service(node, run_id, team, agent)?);
    }
    for other in [crate::wire::WORLD, crate::wire::HARNESS] {
        wake.push(open_wake_service(node, run_id, team, other)?);
    }
    Ok(RunServices {
        _clock: open_pubsub(node, run_id, team, CLOCK.name, &CLOCK)?,
        _tick_done: open_pubsub(node, run_id, team, TICK_DONE.name, &TICK_DONE)?,
        _poses: open_pubsub(node, run_id, team, POSES.name, &POSES)?,
        _commands: open_pubsub(node, run_id, team, COMMANDS.name, &COMMANDS)?,
        _coordination: open_pubsub(node, run_id, team, COORDINATION.name, &COORDINATION)?,
        _idleness: open_pubsub(node, run_id, team, IDLENESS.name, &IDLENESS)?,
        _per_agent: per_agent,
        _wake: wake,
    })
}

pub(crate) fn listener(service: &EventService, what: &str) -> Result<Listener<ipc::Service>, BusError> {
    service.listener_builder().create().map_err(|e| BusError::new(format!("listener on {what}"), e))
}

pub(crate) fn notifier(service: &EventService, what: &str) -> Result<Notifier<ipc::Service>, BusError> {
    service.notifier_builder().create().map_err(|e| BusError::new(format!("notifier on {what}"), e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{MAX_AGENTS, agent_bit};

    #[test]
    fn every_agent_is_on_the_lane_of_its_id_modulo_the_lane_count() {
        assert!(BROADCAST_LANES.is_power_of_two() && BROADCAST_LANES <= u64::BITS);
        for agent in 0..MAX_AGENTS as u32 {
            assert_eq!(broadcast_lanes_of(agent_bit(agent)), 1 << broadcast_lane(agent), "agent {agent}");
        }
        assert_eq!(broadcast_lanes_of(AgentSet::EMPTY), 0);
        assert_eq!(broadcast_lanes_of(AgentSet::FULL).count_ones(), BROADCAST_LANES);
        let three: AgentSet = [3, 11, 63, 64 + 11, 127].into_iter().collect();
        let lanes = [3, 11, 63, 75, 127].iter().fold(0, |m, &a| m | 1 << broadcast_lane(a));
        assert_eq!(broadcast_lanes_of(three), lanes);
        for team in [1, 4, 32, 33, 64, 100, MAX_AGENTS] {
            let needed = team.div_ceil(BROADCAST_LANES as usize);
            assert!(COORDINATION_LANE.max_publishers(team) > needed, "every agent of a lane and a bridge");
        }
    }

    #[test]
    fn team_sized_limits_follow_the_team_and_fixed_ones_do_not() {
        // Every participant of a team of any size gets a port, with spares for a bridge and a tool.
        for team in [1, 4, 64, 72, MAX_AGENTS] {
            for spec in [COORDINATION, IDLENESS, TICK_DONE, COMMANDS, COORDINATION_TO] {
                assert!(spec.max_publishers(team) > team + 2, "{} for {team}", spec.name);
            }
            for spec in [COORDINATION, IDLENESS, CLOCK, POSES, COORDINATION_LANE] {
                assert!(spec.max_subscribers(team) > team + 2, "{} for {team}", spec.name);
            }
            assert!(max_nodes(team) >= team + 2 + 2);
        }
        // A small team's services are small: the limits of 4 agents, not of the largest team.
        assert_eq!(COORDINATION.max_publishers(4), 9, "4 agents, world, harness, recorder, 2 spares");
        assert_eq!(COORDINATION_LANE.max_publishers(4), 3);
        assert!(COORDINATION.max_subscribers(4) < COORDINATION.max_subscribers(MAX_AGENTS) / 10);
        assert_eq!(CLOCK.max_publishers(4), CLOCK.max_publishers(MAX_AGENTS));
    }

    #[test]
    fn a_large_team_gets_more_time_to_start() {
        use std::time::Duration;
        assert_eq!(startup_allowance(1), Duration::from_secs(60));
        assert_eq!(startup_allowance(4), Duration::from_millis(60_240));
        assert_eq!(startup_allowance(128), Duration::from_millis(60_000 + 20 * 128 * 127));
        assert!(startup_allowance(72) > startup_allowance(64));
    }
}
