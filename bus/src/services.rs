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
//! - coordination holds 256 samples per receiver: a negotiation round of 64 agents puts at
//!   most one announce, one offer and one award per agent in a receiver's queue per tick; the
//!   same holds for each agent's direct lane (`coordination-to/<agent>`).

use core::fmt;

use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{FileName, SemanticString, ServiceName, ipc};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::wire::{
    ClockTick, Coordination, Envelope, IdlenessBroadcast, LaserScan, MAX_AGENTS, MAX_PARTICIPANTS,
    ParticipantId, Payload, RobotPoses, TickDone, VelocityCommand,
};

/// Most nodes (processes) that may open one service: every participant plus a few helpers
/// (a cleanup tool, a monitor).
pub const MAX_NODES: usize = MAX_PARTICIPANTS + 6;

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
    // SAFETY: getuid cannot fail.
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
    format!("patrolbench-{run_id}-{who}")
}

/// The full service name of `name` in run `run_id`.
pub fn service_name(run_id: u64, name: &str) -> Result<ServiceName, BusError> {
    let full = format!("patrolbench/{run_id}/{name}");
    ServiceName::new(&full).map_err(|e| BusError::new(format!("service name '{full}'"), e))
}

/// The limits of one publish-subscribe service.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PubSubSpec {
    pub name: &'static str,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub buffer_size: usize,
}

/// Clock ticks: world -> every agent and the harness; short queue, newest wins.
pub const CLOCK: PubSubSpec =
    PubSubSpec { name: "clock", max_publishers: 2, max_subscribers: MAX_PARTICIPANTS, buffer_size: 16 };
/// Tick-done: every agent -> world (and harness); room for four ticks of a full team.
pub const TICK_DONE: PubSubSpec =
    PubSubSpec { name: "tick-done", max_publishers: MAX_PARTICIPANTS, max_subscribers: 4, buffer_size: 256 };
/// Poses: world -> everyone; only the newest matters.
pub const POSES: PubSubSpec =
    PubSubSpec { name: "poses", max_publishers: 2, max_subscribers: MAX_PARTICIPANTS, buffer_size: 2 };
/// Poses for observers that do not take part in the lockstep (the trial recorder): the world
/// publishes every control tick's poses here as well as on [`POSES`]. That service keeps the 2
/// newest samples, which is all an agent needs, but a recorder that never holds the clock back
/// falls behind by many ticks whenever it is descheduled (a lockstep world runs thousands of
/// control ticks a second). This queue holds 2048 ticks (about 0.8 s of a 4-robot lockstep run)
/// for its one subscriber: 7.5 MB of shared memory, created only when a recorder runs. The
/// world never waits for it (safe overflow); the recorder counts any tick it missed.
pub const OBSERVER_POSES: PubSubSpec =
    PubSubSpec { name: "observer-poses", max_publishers: 2, max_subscribers: 1, buffer_size: 2048 };
/// Velocity commands: every agent -> world.
pub const COMMANDS: PubSubSpec =
    PubSubSpec { name: "commands", max_publishers: MAX_PARTICIPANTS, max_subscribers: 4, buffer_size: 256 };
/// Shared coordination broadcasts: of participants that are not agents (tools, tests), and of
/// agents of teams that poll every queue each tick (the lockstep simulation agents,
/// [`crate::BusNode::shared_publisher`]). Every agent reads it. Event-driven agents (the latency
/// agents) broadcast on broadcast lanes instead ([`COORDINATION_LANE`]).
pub const COORDINATION: PubSubSpec = PubSubSpec {
    name: "coordination",
    max_publishers: MAX_PARTICIPANTS,
    max_subscribers: MAX_PARTICIPANTS,
    buffer_size: 256,
};
/// Direct coordination: one service per agent, `coordination-to/<agent>`: any agent -> that
/// agent, for coordination samples with exactly one receiver (offers, acks, bids, "no offer"), so
/// they reach one queue instead of every agent's. Three subscribers: the owner, a bridge and the
/// trial recorder.
pub const COORDINATION_TO: PubSubSpec = PubSubSpec {
    name: "coordination-to",
    max_publishers: MAX_PARTICIPANTS,
    max_subscribers: 3,
    buffer_size: 256,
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
/// Lanes pay off for receivers that poll what their wake-ups name; a receiver that polls
/// everything on every tick pays one poll per lane instead of one, so the lockstep simulation
/// agents broadcast on the shared service ([`COORDINATION`]).
pub const COORDINATION_LANE: PubSubSpec = PubSubSpec {
    name: "coordination-lane",
    max_publishers: MAX_AGENTS / BROADCAST_LANES as usize + 2,
    max_subscribers: MAX_PARTICIPANTS,
    buffer_size: 256,
};

/// How many broadcast lanes a type with them has (see [`COORDINATION_LANE`]).
pub const BROADCAST_LANES: u32 = 32;

/// The broadcast lane agent `agent` publishes on.
pub const fn broadcast_lane(agent: ParticipantId) -> u32 {
    agent % BROADCAST_LANES
}

/// The broadcast lanes of the agents in `agents` (bit k = lane k): lane k holds the agents whose
/// id is k modulo [`BROADCAST_LANES`] (a power of two), i.e. the mask folded onto its low
/// `BROADCAST_LANES` bits.
pub const fn broadcast_lanes_of(agents: u64) -> u64 {
    let mut lanes = agents;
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
    max_publishers: MAX_PARTICIPANTS,
    max_subscribers: MAX_PARTICIPANTS,
    buffer_size: 128,
};

/// Binds a payload type to its service's limits.
pub trait Channel: Payload {
    const SPEC: PubSubSpec;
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
    const DIRECT: Option<PubSubSpec> = Some(COORDINATION_TO);
    const LANES: Option<PubSubSpec> = Some(COORDINATION_LANE);
}
impl Channel for IdlenessBroadcast {
    const SPEC: PubSubSpec = IDLENESS;
}
/// Laser scans: one service per agent, `scan/<agent>`: world -> that agent (and a monitor).
impl Channel for LaserScan {
    const SPEC: PubSubSpec =
        PubSubSpec { name: "scan", max_publishers: 2, max_subscribers: 4, buffer_size: 2 };
}

/// A publish-subscribe service handle.
pub type PubSubService<P> = publish_subscribe::PortFactory<ipc::Service, Envelope<P>, ()>;

/// Open (or create) the publish-subscribe service `name` of run `run_id` with the limits `spec`.
/// The only place where pub-sub services are built.
pub fn open_pubsub<P: Payload>(
    node: &Node<ipc::Service>,
    run_id: u64,
    name: &str,
    spec: &PubSubSpec,
) -> Result<PubSubService<P>, BusError> {
    node.service_builder(&service_name(run_id, name)?)
        .publish_subscribe::<Envelope<P>>()
        .enable_safe_overflow(true)
        .max_publishers(spec.max_publishers)
        .max_subscribers(spec.max_subscribers)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(spec.buffer_size)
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
    owner: ParticipantId,
) -> Result<EventService, BusError> {
    let name = format!("wake/{owner}");
    node.service_builder(&service_name(run_id, &name)?)
        .event()
        // The listener drains one counter per possible event id on every wake-up: iceoryx2's
        // default of 256 ids made that drain ~2 us (256 atomic swaps); we send ids 0..=7.
        .event_id_max_value(WAKE_EVENT_ID_MAX)
        .max_listeners(2)
        .max_notifiers(MAX_PARTICIPANTS + 2)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::new(format!("open event service '{name}'"), e))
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

    #[test]
    fn every_agent_is_on_the_lane_of_its_id_modulo_the_lane_count() {
        assert!(BROADCAST_LANES.is_power_of_two() && BROADCAST_LANES <= u64::BITS);
        for agent in 0..MAX_AGENTS as u32 {
            assert_eq!(broadcast_lanes_of(1 << agent), 1 << broadcast_lane(agent), "agent {agent}");
        }
        assert_eq!(broadcast_lanes_of(0), 0);
        assert_eq!(broadcast_lanes_of(u64::MAX).count_ones(), BROADCAST_LANES);
        let three = (1 << 3) | (1 << 11) | (1 << 63);
        let lanes = [3, 11, 63].iter().fold(0, |m, &a| m | 1 << broadcast_lane(a));
        assert_eq!(broadcast_lanes_of(three), lanes);
        let needed = MAX_AGENTS.div_ceil(BROADCAST_LANES as usize);
        assert!(COORDINATION_LANE.max_publishers > needed, "every agent of a lane and a bridge");
    }
}
