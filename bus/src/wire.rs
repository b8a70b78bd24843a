//! Wire types: the fixed-size `#[repr(C)]` values that cross process boundaries through iceoryx2
//! shared memory (no serialisation, no heap).
//!
//! Every sample is an [`Envelope`]: a [`Header`] (run id, sender, sequence numbers, sim times,
//! receiver mask, kind) followed by one payload type. Payloads:
//! - [`ClockTick`], [`TickDone`]: the lockstep clock (world -> agents, agents -> world);
//! - [`RobotPoses`]: every robot's pose and twist in one array (world -> everyone);
//! - [`LaserScan`]: one robot's scan, filled in place in loaned shared memory (world -> agent);
//! - [`VelocityCommand`]: agent -> world;
//! - [`Coordination`]: every agent-to-agent message of the paper's Fig. 6 plus the baselines'
//!   bids, heartbeats, target-reached and interference notices;
//! - [`IdlenessBroadcast`]: the baselines' idleness table (agent -> agents).
//!
//! Choice: coordination messages share ONE `#[repr(C)]` enum, so a team needs one set of
//! services for every message kind rather than one per kind (fewer shared-memory segments, and
//! the receiver drains messages in delivery order across kinds). A sample for several agents
//! (an announce, an award) goes on its sender's broadcast lane `coordination-lane/<lane>`
//! ([`crate::services::COORDINATION_LANE`]: one lane per agent in a team of up to 32), so a
//! receiver woken for it looks at that sender's queue only (or, in a lockstep team that polls
//! everything each tick, on the shared `coordination` service); a sample for exactly one agent (an
//! offer, an ack, a bid) goes on that agent's direct lane `coordination-to/<agent>`, so it
//! reaches one queue rather than every agent's ([`crate::services::COORDINATION_TO`]). One
//! sequence number per sender spans all, so the delivery order is the same either way. The idleness table
//! (2 KiB) has its own service so the common coordination sample stays small (about 1.3 KiB,
//! most of it the 32 arc updates of a task-complete message). Only a value's used bytes are
//! copied ([`Payload::used_len`]: an offer is about 60 bytes of its envelope), into shared
//! memory and out of it.
//!
//! A task completion with more than [`MAX_ARC_OBSERVATIONS`] arcs, or an idleness table of more
//! than [`MAX_IDLENESS_VERTICES`] vertices, travels as consecutive fragments of these same
//! fixed-size payloads ([`Coordination::CompleteMore`], [`IdlenessBroadcast::part`]); see
//! [`crate::fragment`]. A message that fits one sample is one sample, exactly as without
//! fragments.
//!
//! Invariant of every payload: the all-zero bit pattern is a valid value ([`Payload`] is an
//! `unsafe trait` for that reason), so a loaned sample can be zeroed in place and filled.

use core::fmt::Debug;
use core::mem::offset_of;

use iceoryx2::prelude::ZeroCopySend;
use scenario::faults::MessageKind;

pub use crate::agent_set::AgentSet;

/// A process's id on the bus: agents are `0..MAX_AGENTS`, then the world, the harness and the
/// trial recorder.
pub type ParticipantId = u32;

/// Largest team the bus carries: the capacity of the receiver mask ([`AgentSet`]). A run's
/// services are sized for its own team ([`crate::services`]), not for this.
pub const MAX_AGENTS: usize = crate::agent_set::AGENT_SET_CAPACITY;
/// The world process's participant id.
pub const WORLD: ParticipantId = MAX_AGENTS as u32;
/// The harness's participant id.
pub const HARNESS: ParticipantId = MAX_AGENTS as u32 + 1;
/// The trial recorder's participant id (it only subscribes).
pub const RECORDER: ParticipantId = MAX_AGENTS as u32 + 2;
/// Every participant id that can exist in one run (agents + world + harness + recorder).
pub const MAX_PARTICIPANTS: usize = MAX_AGENTS + 3;

/// Receiver mask meaning "every agent".
pub const ALL_AGENTS: AgentSet = AgentSet::FULL;

/// Value of a `to` field meaning "addressed to everyone" (a broadcast).
pub const ALL_PARTICIPANTS: ParticipantId = u32::MAX;

/// The receiver mask of one agent; participants outside `0..MAX_AGENTS` (world, harness) have
/// none: they read services that only they subscribe to and accept every sample.
pub const fn agent_bit(agent: ParticipantId) -> AgentSet {
    AgentSet::one(agent)
}

/// Largest team a run may have: the capacity of [`AgentSet`] (128 agents on Cumberland run end to
/// end: docs/performance.md "128 agents").
pub const MAX_TEAM: usize = 128;

/// Most robots in one [`RobotPoses`] sample.
pub const MAX_ROBOTS: usize = MAX_AGENTS;
/// Most rays in one [`LaserScan`].
pub const MAX_SCAN_RANGES: usize = 1024;
/// Most arc observations in one task-complete sample (a completion with more is fragmented).
pub const MAX_ARC_OBSERVATIONS: usize = 32;
/// Most vertices in one idleness sample (a bigger table is fragmented).
pub const MAX_IDLENESS_VERTICES: usize = 512;
/// Most samples one idleness table is split into ([`IdlenessBroadcast::part`] is a `u8`).
pub const MAX_IDLENESS_PARTS: usize = 256;
/// Most vertices of one idleness table: 131,072.
pub const MAX_IDLENESS_TABLE: usize = MAX_IDLENESS_PARTS * MAX_IDLENESS_VERTICES;
/// Version of the fragment rules ([`crate::fragment`]), part of [`layout_fingerprint`]: a build
/// that would misread another's fragments must not share its samples.
const FRAGMENT_FORMAT: usize = 1;

/// Metadata in front of every payload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    pub run_id: u64,
    /// Per-publisher sequence number, starting at 1.
    pub seq: u64,
    /// Sim time (us) at which the sender sent it.
    pub sent_at_us: u64,
    /// Sim time (us) before which the receiver must not see it.
    pub deliver_at_us: u64,
    /// Agents that must accept it; see [`agent_bit`].
    pub receivers: AgentSet,
    pub sender: ParticipantId,
    /// [`MessageKind`] discriminant.
    pub kind: u16,
    /// 0 for the original, 1 for an injected duplicate.
    pub copy: u8,
    pub _reserved: u8,
    /// Per-publisher, per-lane sequence number, starting at 1: a sender's samples on one service
    /// (its broadcast lane, or the direct lane to one receiver) are numbered without gaps, so a
    /// receiver counts samples its full queue dropped. `seq` spans every lane and orders delivery.
    pub lane_seq: u64,
}

impl Header {
    pub fn message_kind(&self) -> Option<MessageKind> {
        MessageKind::from_u16(self.kind)
    }
    /// Whether `me` must accept this sample.
    pub fn is_for(&self, me: ParticipantId) -> bool {
        (me as usize) >= MAX_AGENTS || self.receivers.contains(me)
    }
}

/// One sample: header plus payload.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct Envelope<P: Payload> {
    pub header: Header,
    pub payload: P,
}

/// A fingerprint of the wire layout: the bus crate's version, the size and alignment of every
/// envelope, and the header's field offsets. Processes that exchange samples (the harness, its
/// bridge program, the bridges of other hosts) must agree on it: iceoryx2 refuses a type of
/// another size, but two builds with equally sized, differently laid out types would misread
/// each other silently.
pub fn layout_fingerprint() -> u64 {
    use core::mem::{align_of, offset_of, size_of};
    let numbers = [
        size_of::<Envelope<ClockTick>>(),
        size_of::<Envelope<TickDone>>(),
        size_of::<Envelope<RobotPoses>>(),
        size_of::<Envelope<LaserScan>>(),
        size_of::<Envelope<VelocityCommand>>(),
        size_of::<Envelope<Coordination>>(),
        size_of::<Envelope<IdlenessBroadcast>>(),
        align_of::<Envelope<Coordination>>(),
        offset_of!(Header, run_id),
        offset_of!(Header, seq),
        offset_of!(Header, sent_at_us),
        offset_of!(Header, deliver_at_us),
        offset_of!(Header, receivers),
        offset_of!(Header, sender),
        offset_of!(Header, kind),
        offset_of!(Header, copy),
        offset_of!(Header, lane_seq),
        MAX_AGENTS,
        MAX_PARTICIPANTS,
        MAX_ARC_OBSERVATIONS,
        MAX_IDLENESS_VERTICES,
        FRAGMENT_FORMAT,
    ];
    // FNV-1a: stable across builds and platforms of the same layout.
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let bytes =
        env!("CARGO_PKG_VERSION").bytes().chain(numbers.iter().flat_map(|n| (*n as u64).to_le_bytes()));
    for b in bytes {
        hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    hash
}

/// A payload type of the bus.
///
/// # Safety
/// The type must be `#[repr(C)]`, contain no pointers, and the all-zero bit pattern must be a
/// valid value of it (the bus zeroes loaned samples in place before handing them out).
/// [`Payload::used_len`] must be at most the type's size, and the value's first `used_len`
/// bytes must hold all of it: those bytes followed by the rest of ANY valid value of the type
/// must be a valid value that means the same (the bus copies only the used bytes).
pub unsafe trait Payload: ZeroCopySend + Copy + Debug + Send + 'static {
    /// The fault-filter kind of this value.
    fn kind(&self) -> MessageKind;

    /// How many leading bytes of this value carry it; the rest is the unused tail of a
    /// fixed-capacity array or of a smaller enum variant. The whole value by default.
    fn used_len(&self) -> usize {
        size_of::<Self>()
    }
}

/// Where `field` ends, as an address: a variant's last field ends its used bytes.
fn end_of<T>(field: &T) -> usize {
    field as *const T as usize + size_of::<T>()
}

impl<P: Payload> Envelope<P> {
    /// How many leading bytes of this envelope carry it: the header and the payload's used
    /// bytes ([`Payload::used_len`]). An offer is about 60 bytes of a 1.3 KiB envelope.
    pub fn used_len(&self) -> usize {
        (offset_of!(Envelope<P>, payload) + self.payload.used_len()).min(size_of::<Self>())
    }

    /// Make `dst` this envelope by copying only its used bytes: `dst` keeps its own tail, which
    /// the [`Payload`] contract makes meaningless (a 1.3 KiB envelope copied whole for an offer
    /// of ~60 bytes; measured small, see docs/latency.md).
    pub fn copy_to(&self, dst: &mut Envelope<P>) {
        // SAFETY: both are valid envelopes and distinct (a shared and an exclusive borrow);
        // `used_len` is at most the size; by the `Payload` contract the used bytes of `self`
        // followed by the tail of `dst` are a valid envelope equal in meaning to `self`.
        unsafe {
            core::ptr::copy_nonoverlapping(
                (self as *const Self).cast::<u8>(),
                (dst as *mut Self).cast::<u8>(),
                self.used_len(),
            );
        }
    }
}

/// One tick of the world clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct ClockTick {
    pub tick: u64,
    pub sim_time_us: u64,
    /// True on control ticks (agents act only on these).
    pub is_control_tick: bool,
    /// True on the last tick of a run: agents finish and exit.
    pub is_final: bool,
}

/// An agent finished a tick (lockstep).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct TickDone {
    pub agent: ParticipantId,
    pub tick: u64,
}

/// One robot's pose and twist in the world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct RobotPose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub vx: f64,
    pub vy: f64,
    pub omega: f64,
    pub alive: bool,
}

/// Every robot's pose at one tick (index = agent id).
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct RobotPoses {
    pub tick: u64,
    pub count: u32,
    pub poses: [RobotPose; MAX_ROBOTS],
}

impl Default for RobotPoses {
    fn default() -> Self {
        RobotPoses { tick: 0, count: 0, poses: [RobotPose::default(); MAX_ROBOTS] }
    }
}

impl RobotPoses {
    pub fn as_slice(&self) -> &[RobotPose] {
        &self.poses[..(self.count as usize).min(MAX_ROBOTS)]
    }
}

/// Most people in one [`PeoplePoses`] sample: a scenario may have up to 1000, but an observer
/// sample per control tick for that many would take megabytes of queue; the first
/// `MAX_PEOPLE` are published (the recorder says so when there are more).
pub const MAX_PEOPLE: usize = 64;

/// One walking person as an observer sees it (index = the world's person number).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PersonPose {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    /// In the building; a resting person is out of the physics and of every sensor.
    pub walking: bool,
}

/// Every person's position at one control tick, for observers only (world -> recorder).
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct PeoplePoses {
    pub tick: u64,
    pub count: u32,
    pub people: [PersonPose; MAX_PEOPLE],
}

impl Default for PeoplePoses {
    fn default() -> Self {
        PeoplePoses { tick: 0, count: 0, people: [PersonPose::default(); MAX_PEOPLE] }
    }
}

impl PeoplePoses {
    pub fn as_slice(&self) -> &[PersonPose] {
        &self.people[..(self.count as usize).min(MAX_PEOPLE)]
    }
}

/// A 2D laser scan of one robot, written by the world straight into shared memory.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct LaserScan {
    pub tick: u64,
    pub agent: ParticipantId,
    /// Number of valid entries in `ranges`.
    pub count: u32,
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_max: f32,
    /// Sensor pose in the world frame when the scan was taken.
    pub sensor_x: f64,
    pub sensor_y: f64,
    pub sensor_theta: f64,
    pub ranges: [f32; MAX_SCAN_RANGES],
}

impl Default for LaserScan {
    fn default() -> Self {
        LaserScan {
            tick: 0,
            agent: 0,
            count: 0,
            angle_min: 0.0,
            angle_increment: 0.0,
            range_max: 0.0,
            sensor_x: 0.0,
            sensor_y: 0.0,
            sensor_theta: 0.0,
            ranges: [0.0; MAX_SCAN_RANGES],
        }
    }
}

impl LaserScan {
    pub fn ranges(&self) -> &[f32] {
        &self.ranges[..(self.count as usize).min(MAX_SCAN_RANGES)]
    }
}

/// Velocity command in the robot frame: `vx` forward, `vy` lateral (holonomic drives only; a
/// differential drive ignores it), `omega` yaw rate; with it, what the world's monitor needs to
/// know of the agent's mind: its goal and its interference count.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct VelocityCommand {
    pub agent: ParticipantId,
    /// The patrol-graph vertex the robot drives to (the goal it chose), [`NO_GOAL`] for none.
    pub goal: u32,
    pub vx: f64,
    pub vy: f64,
    pub omega: f64,
    /// Interferences this agent reported so far in the run (cumulative; the interference rule
    /// runs in the agent, see `allocation::interference`).
    pub interferences: u32,
}

/// [`VelocityCommand::goal`] of a robot that holds no goal.
pub const NO_GOAL: u32 = u32::MAX;

/// The updated cost distribution of one arc (paper Fig. 5: bounds a, b, the last observed
/// cost and the Phi^-1(alpha) cost), in the allocation core's integer cost unit, so the mapping
/// between the core's messages and the wire is lossless.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct WireArc {
    pub arc: u32,
    pub a: u64,
    pub b: u64,
    pub last: u64,
    pub phi: u64,
}

/// Every agent-to-agent message (paper Fig. 6 plus the baselines'), one `#[repr(C)]` tagged
/// union. Task ids are patrol-graph vertex ids; offers and bids are costs (lower is better)
/// as the method defines them; `round`/`attempt` identify one negotiation at its announcer;
/// a `to` of [`ALL_PARTICIPANTS`] means everyone.
// A fixed-size wire type: every sample has the size of the largest variant by design.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub enum Coordination {
    /// Liveness beacon.
    Heartbeat { tick: u64 },
    /// Task request: the announcer asks for offers and includes its own.
    Announce { task: u32, attempt: u32, offer: f64 },
    /// Offer for an announced task, to the announcer.
    Offer { task: u32, to: ParticipantId, round: u32, offer: f64 },
    /// Acknowledgement / award to the winner.
    Ack { task: u32, to: ParticipantId, round: u32 },
    /// "Not you": tells the others who won, with the winning offer.
    NotYou { task: u32, winner: ParticipantId, round: u32, winner_offer: f64 },
    /// Task complete: when the target was visited, its waiting time (s), and the updated arc
    /// cost distributions. `count` is the message's arc count: the first
    /// `min(count, MAX_ARC_OBSERVATIONS)` of `arcs` are valid, and a bigger `count` means the
    /// rest follow in [`Coordination::CompleteMore`] samples, parts 1, 2, ... in order.
    Complete {
        task: u32,
        count: u32,
        visited_at_us: u64,
        waiting_time: f64,
        arcs: [WireArc; MAX_ARC_OBSERVATIONS],
    },
    /// Baseline task request with the requester's bid (counted as an announce by fault filters).
    BidRequest { task: u32, bid: f64 },
    /// Baseline bid.
    Bid { task: u32, value: f64 },
    /// The sender reached a vertex.
    TargetReached { vertex: u32 },
    /// The sender interferes with `other` near `vertex`.
    Interference { other: ParticipantId, vertex: u32 },
    /// Fragment `part` (1, 2, ...) of the task completion of `task` whose first sample was a
    /// [`Coordination::Complete`]: its arcs `part * MAX_ARC_OBSERVATIONS ..`, `count` of `arcs`
    /// valid (at most [`MAX_ARC_OBSERVATIONS`]).
    CompleteMore { task: u32, part: u32, count: u32, arcs: [WireArc; MAX_ARC_OBSERVATIONS] },
}

impl Coordination {
    /// The first sample of a task completion carrying `observations`: the whole message when
    /// they fit one sample, else its first [`MAX_ARC_OBSERVATIONS`] arcs with `count` naming
    /// them all (the rest: [`crate::fragment::split_complete`]).
    pub fn complete(task: u32, visited_at_us: u64, waiting_time: f64, observations: &[WireArc]) -> Self {
        let mut arcs = [WireArc::default(); MAX_ARC_OBSERVATIONS];
        let n = observations.len().min(MAX_ARC_OBSERVATIONS);
        arcs[..n].copy_from_slice(&observations[..n]);
        let count = u32::try_from(observations.len()).unwrap_or(u32::MAX);
        Coordination::Complete { task, count, visited_at_us, waiting_time, arcs }
    }
}

/// Equal as messages: a task complete's arcs past its `count` are not part of it (a receiver's
/// copy keeps whatever its buffer held there, see [`Payload::used_len`]).
impl PartialEq for Coordination {
    fn eq(&self, other: &Self) -> bool {
        use Coordination::*;
        match (self, other) {
            (Heartbeat { tick: a }, Heartbeat { tick: b }) => a == b,
            (Announce { task, attempt, offer }, Announce { task: t, attempt: a, offer: o }) => {
                (task, attempt, offer) == (t, a, o)
            }
            (Offer { task, to, round, offer }, Offer { task: t, to: w, round: r, offer: o }) => {
                (task, to, round, offer) == (t, w, r, o)
            }
            (Ack { task, to, round }, Ack { task: t, to: w, round: r }) => (task, to, round) == (t, w, r),
            (
                NotYou { task, winner, round, winner_offer },
                NotYou { task: t, winner: w, round: r, winner_offer: o },
            ) => (task, winner, round, winner_offer) == (t, w, r, o),
            (
                Complete { task, count, visited_at_us, waiting_time, arcs },
                Complete { task: t, count: c, visited_at_us: v, waiting_time: w, arcs: a },
            ) => {
                let n = (*count as usize).min(MAX_ARC_OBSERVATIONS);
                (task, count, visited_at_us, waiting_time) == (t, c, v, w) && arcs[..n] == a[..n]
            }
            (BidRequest { task, bid }, BidRequest { task: t, bid: b }) => (task, bid) == (t, b),
            (Bid { task, value }, Bid { task: t, value: v }) => (task, value) == (t, v),
            (TargetReached { vertex: a }, TargetReached { vertex: b }) => a == b,
            (Interference { other, vertex }, Interference { other: o, vertex: v }) => {
                (other, vertex) == (o, v)
            }
            (
                CompleteMore { task, part, count, arcs },
                CompleteMore { task: t, part: p, count: c, arcs: a },
            ) => {
                let n = (*count as usize).min(MAX_ARC_OBSERVATIONS);
                (task, part, count) == (t, p, c) && arcs[..n] == a[..n]
            }
            _ => false,
        }
    }
}

// SAFETY: repr(C) (a tag and a union of repr(C) variants), plain numbers, all-zero is
// `Heartbeat { tick: 0 }`; `used_len` ends at the active variant's last field (a task
// complete's: its `count` arcs), so the tail is union bytes no field of it reads, or unused arcs.
unsafe impl Payload for Coordination {
    fn used_len(&self) -> usize {
        let end = match self {
            Coordination::Heartbeat { tick } => end_of(tick),
            Coordination::Announce { offer, .. } | Coordination::Offer { offer, .. } => end_of(offer),
            Coordination::Ack { round, .. } => end_of(round),
            Coordination::NotYou { winner_offer, .. } => end_of(winner_offer),
            Coordination::Complete { count, arcs, .. } | Coordination::CompleteMore { count, arcs, .. } => {
                arcs.as_ptr() as usize + (*count as usize).min(MAX_ARC_OBSERVATIONS) * size_of::<WireArc>()
            }
            Coordination::BidRequest { bid, .. } => end_of(bid),
            Coordination::Bid { value, .. } => end_of(value),
            Coordination::TargetReached { vertex } | Coordination::Interference { vertex, .. } => {
                end_of(vertex)
            }
        };
        end - self as *const Self as usize
    }

    fn kind(&self) -> MessageKind {
        match self {
            Coordination::Heartbeat { .. } => MessageKind::Heartbeat,
            Coordination::Announce { .. } => MessageKind::TaskRequest,
            Coordination::Offer { .. } => MessageKind::Offer,
            Coordination::Ack { .. } => MessageKind::Ack,
            Coordination::NotYou { .. } => MessageKind::NotYou,
            Coordination::Complete { .. } | Coordination::CompleteMore { .. } => MessageKind::TaskComplete,
            Coordination::BidRequest { .. } => MessageKind::TaskRequest,
            Coordination::Bid { .. } => MessageKind::Bid,
            Coordination::TargetReached { .. } => MessageKind::TargetReached,
            Coordination::Interference { .. } => MessageKind::Interference,
        }
    }
}

/// The baselines' idleness broadcast: the sender's next vertex and its view of every vertex's
/// idleness, in integer milliseconds of sim time (lossless for the allocation core). A table of
/// more than [`MAX_IDLENESS_VERTICES`] vertices is sent as `more + 1` consecutive samples, part
/// `part` holding vertices `part * MAX_IDLENESS_VERTICES ..`.
///
/// Choice: `count`, `part` and `more` share the 4 bytes a `u32` count took, so a table that fits
/// one sample (`part` = `more` = 0) is the very same bytes it was before fragments existed, and
/// the sample does not grow; the price is [`MAX_IDLENESS_PARTS`] parts, 131,072 vertices.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct IdlenessBroadcast {
    pub next: u32,
    /// Valid entries of `idleness_ms` in this sample.
    pub count: u16,
    /// This sample's index among the table's fragments (0 for the first or only one).
    pub part: u8,
    /// Fragments after this one (0 for the last or only one).
    pub more: u8,
    pub idleness_ms: [u32; MAX_IDLENESS_VERTICES],
}

impl Default for IdlenessBroadcast {
    fn default() -> Self {
        IdlenessBroadcast { next: 0, count: 0, part: 0, more: 0, idleness_ms: [0; MAX_IDLENESS_VERTICES] }
    }
}

impl IdlenessBroadcast {
    pub fn idleness_ms(&self) -> &[u32] {
        &self.idleness_ms[..(self.count as usize).min(MAX_IDLENESS_VERTICES)]
    }
}

macro_rules! payload_kind {
    ($t:ty, $k:expr) => {
        // SAFETY: repr(C), no pointers, and all-zero is a valid value (numbers and `false`).
        unsafe impl Payload for $t {
            fn kind(&self) -> MessageKind {
                $k
            }
        }
    };
}

payload_kind!(ClockTick, MessageKind::Clock);
payload_kind!(TickDone, MessageKind::TickDone);
payload_kind!(LaserScan, MessageKind::Scan);
payload_kind!(VelocityCommand, MessageKind::Command);

// SAFETY: repr(C), plain numbers, all-zero valid; `used_len` ends at the `count`th pose (poses
// past `count` are never read: `as_slice()`), so a 4-robot table copies 4 poses, not the
// MAX_ROBOTS the type holds.
unsafe impl Payload for RobotPoses {
    fn kind(&self) -> MessageKind {
        MessageKind::Pose
    }
    fn used_len(&self) -> usize {
        let n = (self.count as usize).min(MAX_ROBOTS);
        self.poses.as_ptr() as usize + n * size_of::<RobotPose>() - self as *const Self as usize
    }
}

// SAFETY: repr(C), plain numbers, all-zero valid; `used_len` ends at the `count`th person
// (people past `count` are never read: `as_slice()`).
unsafe impl Payload for PeoplePoses {
    fn kind(&self) -> MessageKind {
        MessageKind::Pose
    }
    fn used_len(&self) -> usize {
        let n = (self.count as usize).min(MAX_PEOPLE);
        self.people.as_ptr() as usize + n * size_of::<PersonPose>() - self as *const Self as usize
    }
}

// SAFETY: repr(C), plain numbers, all-zero valid; `used_len` ends at the `count`th entry of the
// table (entries past `count` are never read: `idleness_ms()`).
unsafe impl Payload for IdlenessBroadcast {
    fn kind(&self) -> MessageKind {
        MessageKind::Idleness
    }
    fn used_len(&self) -> usize {
        let n = (self.count as usize).min(MAX_IDLENESS_VERTICES);
        self.idleness_ms.as_ptr() as usize + n * size_of::<u32>() - self as *const Self as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zeroed<P: Payload>() -> P {
        // SAFETY: the Payload contract says all-zero is valid.
        unsafe { core::mem::zeroed() }
    }

    #[test]
    fn zeroed_payloads_are_valid_values() {
        assert_eq!(zeroed::<Coordination>(), Coordination::Heartbeat { tick: 0 });
        assert_eq!(zeroed::<ClockTick>(), ClockTick::default());
        assert_eq!(zeroed::<LaserScan>().ranges().len(), 0);
    }

    #[test]
    fn sizes_stay_small_enough_for_128_agent_queues() {
        assert!(core::mem::size_of::<Envelope<Coordination>>() <= 1400);
        assert_eq!(core::mem::size_of::<Header>(), 64, "one cache line");
        assert!(core::mem::size_of::<Envelope<LaserScan>>() <= 4 * 1024 + 128);
    }

    #[test]
    fn receiver_mask_selects_agents_and_world_accepts_all() {
        let h = Header { receivers: agent_bit(3) | agent_bit(63) | agent_bit(127), ..Header::default() };
        assert!(h.is_for(3) && h.is_for(63) && h.is_for(127) && !h.is_for(4) && !h.is_for(64));
        assert!(h.is_for(WORLD) && h.is_for(HARNESS));
    }

    /// One value of every coordination variant, a task complete with `n` arcs among them.
    fn every_variant(n: usize) -> Vec<Coordination> {
        let arcs: Vec<WireArc> =
            (0..n as u32).map(|i| WireArc { arc: i, a: 1, b: 2, last: 3, phi: 4 }).collect();
        vec![
            Coordination::Heartbeat { tick: 7 },
            Coordination::Announce { task: 1, attempt: 2, offer: 3.5 },
            Coordination::Offer { task: 1, to: 2, round: 3, offer: 4.5 },
            Coordination::Ack { task: 1, to: 2, round: 3 },
            Coordination::NotYou { task: 1, winner: 2, round: 3, winner_offer: 4.5 },
            Coordination::complete(5, 6, 7.5, &arcs),
            Coordination::BidRequest { task: 1, bid: 2.5 },
            Coordination::Bid { task: 1, value: 2.5 },
            Coordination::TargetReached { vertex: 9 },
            Coordination::Interference { other: 3, vertex: 9 },
            Coordination::CompleteMore {
                task: 5,
                part: 1,
                count: n as u32,
                arcs: core::array::from_fn(|i| arcs.get(i).copied().unwrap_or_default()),
            },
        ]
    }

    #[test]
    fn copying_only_the_used_bytes_over_any_earlier_envelope_gives_the_same_message() {
        // The earlier contents of a reused buffer: a full task complete, every arc set.
        let full = WireArc { arc: u32::MAX, a: u64::MAX, b: u64::MAX, last: u64::MAX, phi: u64::MAX };
        let stale = Envelope {
            header: Header { seq: 99, ..Header::default() },
            payload: Coordination::complete(0, 0, 0.0, &[full; MAX_ARC_OBSERVATIONS]),
        };
        for n in [0, 1, 3, MAX_ARC_OBSERVATIONS] {
            for payload in every_variant(n) {
                let sent = Envelope { header: Header { seq: 5, sender: 2, ..Header::default() }, payload };
                assert!(sent.used_len() <= size_of::<Envelope<Coordination>>());
                let mut buffer = stale;
                sent.copy_to(&mut buffer);
                assert_eq!(buffer.header, sent.header);
                assert_eq!(buffer.payload, sent.payload, "{payload:?} over a stale task complete");
            }
        }
        // What the copy saves: an offer is a header and a few numbers.
        let offer = Envelope { header: Header::default(), payload: every_variant(0)[2] };
        assert!(offer.used_len() <= size_of::<Header>() + 32, "{} bytes", offer.used_len());
        let three = Envelope { header: Header::default(), payload: every_variant(3)[5] };
        assert!(three.used_len() < offer.used_len() + 4 * size_of::<WireArc>() + 32);
    }

    #[test]
    fn a_task_complete_is_equal_whatever_lies_past_its_count() {
        let obs = [WireArc { arc: 1, a: 1, b: 2, last: 2, phi: 2 }; 2];
        let a = Coordination::complete(5, 9, 3.0, &obs);
        let mut b = a;
        if let Coordination::Complete { arcs, .. } = &mut b {
            arcs[2].arc = 77; // past count: not part of the message
        }
        assert_eq!(a, b);
        if let Coordination::Complete { arcs, .. } = &mut b {
            arcs[1].phi = 3; // within count
        }
        assert_ne!(a, b);
        assert_ne!(every_variant(0)[1], every_variant(0)[2], "different variants");
    }

    #[test]
    fn an_idleness_table_copies_its_count_entries_only() {
        let mut table = IdlenessBroadcast { next: 3, count: 40, ..Default::default() };
        for (i, v) in table.idleness_ms.iter_mut().take(40).enumerate() {
            *v = i as u32 * 10;
        }
        let sent = Envelope { header: Header::default(), payload: table };
        let mut buffer = Envelope {
            header: Header::default(),
            payload: IdlenessBroadcast {
                next: 0,
                count: 512,
                part: 0,
                more: 0,
                idleness_ms: [9; MAX_IDLENESS_VERTICES],
            },
        };
        sent.copy_to(&mut buffer);
        assert_eq!((buffer.payload.next, buffer.payload.idleness_ms()), (3, table.idleness_ms()));
        assert!(sent.used_len() <= size_of::<Header>() + 8 + 40 * 4);
    }

    #[test]
    fn a_pose_table_copies_its_count_poses_only() {
        let mut table = RobotPoses { tick: 9, count: 4, ..RobotPoses::default() };
        for (i, p) in table.poses.iter_mut().take(4).enumerate() {
            p.x = i as f64;
            p.alive = true;
        }
        let sent = Envelope { header: Header::default(), payload: table };
        let mut buffer = Envelope {
            header: Header::default(),
            payload: RobotPoses {
                tick: 1,
                count: MAX_ROBOTS as u32,
                poses: [RobotPose { x: -1.0, ..RobotPose::default() }; MAX_ROBOTS],
            },
        };
        sent.copy_to(&mut buffer);
        assert_eq!((buffer.payload.tick, buffer.payload.as_slice()), (9, table.as_slice()));
        assert!(sent.used_len() <= size_of::<Header>() + 16 + 4 * size_of::<RobotPose>());
        let full = RobotPoses { count: MAX_ROBOTS as u32, ..RobotPoses::default() };
        assert_eq!(full.used_len(), size_of::<RobotPoses>());
    }

    #[test]
    fn a_completion_names_every_arc_and_its_first_sample_carries_what_fits() {
        let obs: Vec<WireArc> = (0..40).map(|i| WireArc { arc: i, a: 1, b: 2, last: 2, phi: 2 }).collect();
        let Coordination::Complete { count, arcs, .. } = Coordination::complete(5, 9, 3.0, &obs) else {
            panic!()
        };
        assert_eq!(count, 40, "the message's arc count: the rest follow as fragments");
        assert_eq!(arcs[..], obs[..MAX_ARC_OBSERVATIONS]);
        let first = Envelope { header: Header::default(), payload: Coordination::complete(5, 9, 3.0, &obs) };
        assert_eq!(first.used_len(), size_of::<Envelope<Coordination>>(), "a full first sample");
    }

    #[test]
    fn an_idleness_sample_that_fits_is_the_bytes_of_a_u32_count() {
        // `count`, `part` and `more` took the place of a u32 count: a single sample reads the same.
        let table = IdlenessBroadcast { next: 7, count: 300, ..Default::default() };
        // SAFETY: a repr(C) value of plain numbers, read as its bytes.
        let bytes = unsafe {
            core::slice::from_raw_parts(
                (&table as *const IdlenessBroadcast).cast::<u8>(),
                size_of::<IdlenessBroadcast>(),
            )
        };
        assert_eq!(bytes[4..8], 300u32.to_le_bytes());
        assert_eq!(offset_of!(IdlenessBroadcast, idleness_ms), 8);
        assert_eq!(size_of::<IdlenessBroadcast>(), 8 + 4 * MAX_IDLENESS_VERTICES);
    }
}
