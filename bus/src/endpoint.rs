//! Typed endpoints of one process: the [`BusNode`] (one iceoryx2 node per process), publishers
//! that stamp headers and apply injected faults, subscribers for latest-value streams, and the
//! [`Inbox`] that holds faulted messages until their delivery time.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering as AtomicOrdering};
use std::time::Duration;

use iceoryx2::node::{Node, NodeBuilder, NodeWaitFailure};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as RawPublisher;
use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::prelude::{EventId, NodeName, SignalHandlingMode, ipc};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use scenario::faults::{Delivery, FaultInjector, MessageKind};
use scenario::time::SimTime;

use crate::presence::Presence;
use crate::services::{self, BusError, Channel, EventService, PubSubService, PubSubSpec, run_config};
use crate::waiter::Waiter;
use crate::wire::{
    AgentSet, Envelope, Header, LaserScan, MAX_AGENTS, MAX_PARTICIPANTS, ParticipantId, Payload, PeoplePoses,
    RobotPoses, WORLD,
};

/// Latched once a SIGINT/SIGTERM was seen by any part of the bus in this process.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

pub(crate) fn latch_shutdown() {
    SHUTDOWN.store(true, AtomicOrdering::SeqCst);
}

pub(crate) fn shutdown_latched() -> bool {
    SHUTDOWN.load(AtomicOrdering::SeqCst)
}

/// Per-kind message counts of one process's endpoints.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Messages handed to a publisher (one per call, whatever the receiver count).
    pub sent: [u64; MessageKind::COUNT],
    /// Samples actually published (one per distinct delivery time and copy).
    pub samples: [u64; MessageKind::COUNT],
    /// Messages accepted by this process's inboxes and subscribers.
    pub received: [u64; MessageKind::COUNT],
}

impl BusCounters {
    pub fn sent(&self, kind: MessageKind) -> u64 {
        self.sent[kind.index()]
    }
    pub fn samples(&self, kind: MessageKind) -> u64 {
        self.samples[kind.index()]
    }
    pub fn received(&self, kind: MessageKind) -> u64 {
        self.received[kind.index()]
    }
}

/// One process's presence on the bus of one run.
pub struct BusNode {
    node: Node<ipc::Service>,
    run_id: u64,
    /// The run's team size: it sizes every service this node opens ([`services::Limit`]).
    team: usize,
    me: ParticipantId,
}

impl BusNode {
    /// Create this process's node for run `run_id`, a run of `team` agents, as participant
    /// `me`, and install the SIGINT/SIGTERM handling right away (iceoryx2 installs it lazily;
    /// without this a process killed by SIGTERM before its first wait would leave a dead node
    /// behind). Every process of a run must give the same `team`: it sizes the services, and
    /// a process asking for more than a service was created with cannot open it.
    pub fn open_in_team(run_id: u64, team: usize, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_with(run_id, team, me, SignalHandlingMode::HandleTerminationRequests)
    }

    /// [`BusNode::open_in_team`] for a run whose every process uses the largest team
    /// ([`MAX_AGENTS`]): tools and tests that do not know the team, whose services are then
    /// sized for the largest one.
    pub fn open(run_id: u64, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_in_team(run_id, MAX_AGENTS, me)
    }

    /// [`BusNode::open_in_team`] for a process that handles SIGINT and SIGTERM itself (the
    /// harness, see [`crate::waiter::take_termination_signals`]): the node never looks at
    /// iceoryx2's signal latch, so its [`BusNode::shutdown_requested`] only reports a latched
    /// shutdown.
    pub fn open_with_own_signals(run_id: u64, team: usize, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_with(run_id, team, me, SignalHandlingMode::Disabled)
    }

    fn open_with(
        run_id: u64,
        team: usize,
        me: ParticipantId,
        signals: SignalHandlingMode,
    ) -> Result<BusNode, BusError> {
        if team == 0 || team > MAX_AGENTS {
            return Err(BusError::new(
                format!("a team of {team}"),
                format!("teams have 1 to {MAX_AGENTS} agents"),
            ));
        }
        let agent_outside_team = (me as usize) >= team && (me as usize) < MAX_AGENTS;
        if me as usize >= MAX_PARTICIPANTS || agent_outside_team {
            return Err(BusError::new(
                format!("participant id {me}"),
                format!(
                    "must be an agent of the team (0..{team}), the world ({WORLD}), the harness or the recorder"
                ),
            ));
        }
        let config = run_config(run_id)?;
        let name = services::node_name(run_id, me);
        let node_name = NodeName::new(&name).map_err(|e| BusError::new(format!("node name {name}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(signals)
            .create::<ipc::Service>()
            .map_err(|e| BusError::new(format!("create node {name}"), e))?;
        let bus = BusNode { node, run_id, team, me };
        let _ = bus.shutdown_requested();
        Ok(bus)
    }

    pub fn run_id(&self) -> u64 {
        self.run_id
    }
    pub fn me(&self) -> ParticipantId {
        self.me
    }
    /// The run's team size (see [`BusNode::open_in_team`]).
    pub fn team(&self) -> usize {
        self.team
    }
    /// The underlying iceoryx2 node (for services the bus does not wrap).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// True once SIGINT or SIGTERM was received by this process (latched).
    pub fn shutdown_requested(&self) -> bool {
        if SHUTDOWN.load(AtomicOrdering::SeqCst) {
            return true;
        }
        match self.node.wait(Duration::ZERO) {
            Ok(()) => false,
            Err(NodeWaitFailure::TerminationRequest | NodeWaitFailure::Interrupt) => {
                latch_shutdown();
                true
            }
        }
    }

    /// A publisher on the service of `P` (see [`Channel`]); an agent's publisher of a type with
    /// broadcast lanes publishes on its lane instead ([`Channel::LANES`]). Types with direct
    /// lanes publish single-receiver samples on the receiver's lane once
    /// [`Publisher::open_direct`] opened it.
    pub fn publisher<P: Channel>(&self) -> Result<Publisher<P>, BusError> {
        self.publisher_with(true)
    }

    /// [`BusNode::publisher`] broadcasting on the type's shared service even from an agent: for
    /// teams whose receivers poll every queue on every tick anyway (the lockstep simulation
    /// agents), where one service is one poll and broadcast lanes would be one poll per lane
    /// (see [`services::COORDINATION_LANE`]). Everyone of a run must make the same choice; their
    /// inboxes then need no lanes (`peers` = 0).
    pub fn shared_publisher<P: Channel>(&self) -> Result<Publisher<P>, BusError> {
        self.publisher_with(false)
    }

    fn publisher_with<P: Channel>(&self, lanes: bool) -> Result<Publisher<P>, BusError> {
        let mut publisher = match P::LANES {
            Some(spec) if lanes && (self.me as usize) < MAX_AGENTS => {
                let lane = services::broadcast_lane(self.me);
                let mut publisher = self.publisher_on(&services::lane_name(&spec, lane), &spec)?;
                publisher.broadcast_hint = WakeHint::from_agent(self.me);
                publisher
            }
            _ => self.publisher_on(P::SPEC.name, &P::SPEC)?,
        };
        if let Some(spec) = P::DIRECT {
            publisher.direct_spec = Some(spec);
            publisher.direct = (0..self.team).map(|_| None).collect();
        }
        Ok(publisher)
    }

    /// A subscriber on the service of `P`.
    pub fn subscriber<P: Channel>(&self) -> Result<Subscriber<P>, BusError> {
        self.subscriber_on(P::SPEC.name, &P::SPEC)
    }

    /// The world's publisher of `agent`'s laser scans (`scan/<agent>`).
    pub fn scan_publisher(&self, agent: ParticipantId) -> Result<Publisher<LaserScan>, BusError> {
        self.publisher_on(&format!("scan/{agent}"), &LaserScan::SPEC)
    }

    /// An agent's subscriber to its own laser scans.
    pub fn scan_subscriber(&self, agent: ParticipantId) -> Result<Subscriber<LaserScan>, BusError> {
        self.subscriber_on(&format!("scan/{agent}"), &LaserScan::SPEC)
    }

    /// The world's publisher of poses for observers ([`services::OBSERVER_POSES`]).
    pub fn observer_poses_publisher(&self) -> Result<Publisher<RobotPoses>, BusError> {
        self.publisher_on(services::OBSERVER_POSES.name, &services::OBSERVER_POSES)
    }

    /// An observer's subscriber to every control tick's poses ([`services::OBSERVER_POSES`]).
    pub fn observer_poses_subscriber(&self) -> Result<Subscriber<RobotPoses>, BusError> {
        self.subscriber_on(services::OBSERVER_POSES.name, &services::OBSERVER_POSES)
    }

    /// The world's publisher of people for observers ([`services::OBSERVER_PEOPLE`]).
    pub fn observer_people_publisher(&self) -> Result<Publisher<PeoplePoses>, BusError> {
        self.publisher_on(services::OBSERVER_PEOPLE.name, &services::OBSERVER_PEOPLE)
    }

    /// An observer's subscriber to every control tick's people ([`services::OBSERVER_PEOPLE`]).
    pub fn observer_people_subscriber(&self) -> Result<Subscriber<PeoplePoses>, BusError> {
        self.subscriber_on(services::OBSERVER_PEOPLE.name, &services::OBSERVER_PEOPLE)
    }

    /// A plain subscriber to agent `agent`'s direct lane of `P` (`coordination-to/<agent>`), for
    /// an observer that reads every agent's unicasts (the recorder); `None` for types without
    /// direct lanes.
    pub fn direct_subscriber<P: Channel>(
        &self,
        agent: ParticipantId,
    ) -> Result<Option<Subscriber<P>>, BusError> {
        match P::DIRECT {
            Some(spec) => self.subscriber_on(&services::lane_name(&spec, agent), &spec).map(Some),
            None => Ok(None),
        }
    }

    /// An inbox for faulted messages of `P`, accepting samples addressed to this participant;
    /// an agent's inbox also reads its own direct lane of `P`, if the type has them. For a type
    /// with broadcast lanes ([`Channel::LANES`]) it reads the lanes of the agents in `peers`:
    /// broadcasts of an agent on none of those lanes are not heard. Other types ignore `peers`.
    pub fn inbox<P: Channel>(&self, peers: AgentSet) -> Result<Inbox<P>, BusError> {
        let mut inbox = Inbox::new(self.subscriber::<P>()?, self.me);
        if let Some(spec) = P::DIRECT
            && (self.me as usize) < MAX_AGENTS
        {
            inbox.direct = Some(self.subscriber_on(&services::lane_name(&spec, self.me), &spec)?);
        }
        if let Some(spec) = P::LANES {
            inbox.lanes = (0..services::BROADCAST_LANES).map(|_| None).collect();
            inbox.lanes_open = services::broadcast_lanes_of(peers);
            let mut lanes = inbox.lanes_open;
            while lanes != 0 {
                let lane = lanes.trailing_zeros();
                lanes &= lanes - 1;
                inbox.lanes[lane as usize] =
                    Some(self.subscriber_on(&services::lane_name(&spec, lane), &spec)?);
            }
        }
        Ok(inbox)
    }

    /// The run's presence table on this host (opened once per call; share it with an `Arc`).
    pub fn presence(&self) -> Result<Arc<Presence>, BusError> {
        Presence::open(self.run_id).map(Arc::new)
    }

    /// This process's waiter: blocks until some participant wakes it, a timeout passes, or a
    /// termination signal arrives. `spin` polls instead of blocking (latency runs only).
    pub fn waiter(&self, spin: bool) -> Result<Waiter, BusError> {
        Waiter::new(self, spin)
    }

    /// Notifiers to other participants' wake-up services, opened on first use; an agent's
    /// notifier to the world is opened right away (see [`Wakers::prepare`]).
    pub fn wakers(&self) -> Wakers {
        let mut wakers = Wakers {
            run_id: self.run_id,
            team: self.team,
            targets: (0..MAX_PARTICIPANTS).map(|_| None).collect(),
            presence: None,
            skip_awake: false,
        };
        if (self.me as usize) < MAX_AGENTS {
            // Best effort: on failure the first `wake` opens it (and reports the error).
            let _ = wakers.prepare(self, WORLD);
        }
        wakers
    }

    fn lane<P: Payload>(&self, name: &str, spec: &PubSubSpec) -> Result<Lane<P>, BusError> {
        let service = services::open_pubsub::<P>(&self.node, self.run_id, self.team, name, spec)?;
        let port = service
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(|e| BusError::new(format!("publisher on '{name}'"), e))?;
        Ok(Lane { armed: None, _service: service, port, seq: 0 })
    }

    fn publisher_on<P: Payload>(&self, name: &str, spec: &PubSubSpec) -> Result<Publisher<P>, BusError> {
        Ok(Publisher {
            lane: self.lane(name, spec)?,
            direct: Vec::new(),
            direct_spec: None,
            broadcast_hint: WakeHint::BROADCAST,
            run_id: self.run_id,
            sender: self.me,
            seq: 0,
            counters: BusCounters::default(),
            plan: Vec::with_capacity(2 * MAX_AGENTS),
        })
    }

    fn subscriber_on<P: Payload>(&self, name: &str, spec: &PubSubSpec) -> Result<Subscriber<P>, BusError> {
        let service = services::open_pubsub::<P>(&self.node, self.run_id, self.team, name, spec)?;
        let port = service
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::new(format!("subscriber on '{name}'"), e))?;
        Ok(Subscriber { _service: service, port, run_id: self.run_id, counters: BusCounters::default() })
    }
}

/// What one send published.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SendReport {
    /// Samples published (0 when every receiver's copy was dropped).
    pub samples: usize,
    /// Agents that will receive at least one copy (wake these).
    pub delivered_to: AgentSet,
    /// The lanes the samples went on (pass it to [`Wakers::wake_agents`]).
    pub hint: WakeHint,
}

/// What a wake-up announces: which coordination lanes of the receiver the notifier published
/// in (the shared broadcast service, its direct lane, the broadcast lanes of some agents), so the
/// receiver polls only those. It travels as the wake-up's iceoryx2 event id (the lanes) and, for
/// agents' broadcast lanes, in the run's presence table (which agents: an agent set does not fit
/// an event id; see [`crate::presence`]). A plain notify (event id 0, what the world and the harness
/// send) gives no hint: poll everything, the clock included.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WakeHint {
    lanes: u8,
    /// Agents whose broadcast lanes ([`WakeHint::FROM`]) may hold new samples.
    senders: AgentSet,
}

impl WakeHint {
    /// No lane (nothing published).
    pub const NONE: WakeHint = WakeHint { lanes: 0, senders: AgentSet::EMPTY };
    /// The receiver's queue on the shared broadcast service of a type (non-agent senders; for a
    /// type without per-agent lanes, every sender).
    pub const BROADCAST: WakeHint = WakeHint { lanes: 1, senders: AgentSet::EMPTY };
    /// The receiver's direct lane of a type.
    pub const DIRECT: WakeHint = WakeHint { lanes: 2, senders: AgentSet::EMPTY };
    /// Lane bit of agents' broadcast lanes (whose: [`WakeHint::senders`]).
    pub(crate) const FROM: u8 = 4;
    /// No hint: poll everything.
    pub const EVERYTHING: WakeHint = WakeHint { lanes: 0xff, senders: AgentSet::FULL };

    /// Agent `sender`'s broadcast lane (see [`crate::services::COORDINATION_LANE`]).
    pub fn from_agent(sender: ParticipantId) -> WakeHint {
        WakeHint { lanes: Self::FROM, senders: crate::wire::agent_bit(sender) }
    }
    pub fn union(self, other: WakeHint) -> WakeHint {
        WakeHint { lanes: self.lanes | other.lanes, senders: self.senders | other.senders }
    }
    /// Whether the shared broadcast queue may hold new samples.
    pub fn broadcast(self) -> bool {
        self.lanes & Self::BROADCAST.lanes != 0
    }
    /// Whether the direct lane may hold new samples.
    pub fn direct(self) -> bool {
        self.lanes & Self::DIRECT.lanes != 0
    }
    /// The agents whose broadcast lanes may hold new samples.
    pub fn senders(self) -> AgentSet {
        if self.lanes & Self::FROM != 0 { self.senders } else { AgentSet::EMPTY }
    }
    /// Whether anything beyond the coordination lanes (the clock, other streams) may be new.
    pub fn everything(self) -> bool {
        self == Self::EVERYTHING
    }
    /// The hint of a received event id, for a receiver that does not read the presence table:
    /// agents' broadcast lanes are then named without their senders, so all of them (unknown
    /// ids mean "everything").
    pub fn from_event_id(id: usize) -> WakeHint {
        let hint = Self::from_posted_event_id(id);
        if hint.lanes & Self::FROM != 0 { WakeHint { senders: AgentSet::FULL, ..hint } } else { hint }
    }
    /// The hint of a received event id, for a receiver that takes the senders from its entry of
    /// the presence table (the notifier posted them there before notifying).
    pub fn from_posted_event_id(id: usize) -> WakeHint {
        match id {
            1..=7 => WakeHint { lanes: id as u8, senders: AgentSet::EMPTY },
            _ => Self::EVERYTHING,
        }
    }
    /// The lane bits (for the presence table).
    pub(crate) fn lane_bits(self) -> u8 {
        self.lanes
    }
    /// From [`WakeHint::lane_bits`] and a senders mask; unions of hints stay what they were.
    pub(crate) fn from_parts(lanes: u8, senders: AgentSet) -> WakeHint {
        WakeHint { lanes, senders }
    }
    /// The event id that carries this hint for a notifier that did not post the senders to the
    /// receiver's presence entry: agents' broadcast lanes cannot be named without them, so such
    /// a hint is sent as a plain notify (poll everything).
    pub fn event_id(self) -> usize {
        if self.lanes & Self::FROM != 0 { 0 } else { self.posted_event_id() }
    }
    /// The event id of this hint once its senders were posted to the receiver's presence entry.
    pub fn posted_event_id(self) -> usize {
        match self.lanes {
            1..=7 => self.lanes as usize,
            _ => 0,
        }
    }
}

/// A loaned, zero-initialised sample with its header stamped; fill the payload in place, then
/// [`Loan::send`].
pub struct Loan<'a, P: Payload> {
    sample: SampleMut<ipc::Service, Envelope<P>, ()>,
    counters: &'a mut BusCounters,
}

impl<P: Payload> Loan<'_, P> {
    pub fn payload_mut(&mut self) -> &mut P {
        &mut self.sample.payload_mut().payload
    }
    pub fn header(&self) -> &Header {
        &self.sample.payload().header
    }
    pub fn send(mut self) -> Result<(), BusError> {
        let kind = self.sample.payload().payload.kind();
        self.sample.payload_mut().header.kind = kind as u16;
        self.sample.send().map_err(|e| BusError::new("send loaned sample", e))?;
        self.counters.sent[kind.index()] += 1;
        self.counters.samples[kind.index()] += 1;
        Ok(())
    }
}

/// A sample loaned ahead of its send (see [`Publisher::arm`]).
type ArmedSample<P> = SampleMutUninit<ipc::Service, core::mem::MaybeUninit<Envelope<P>>, ()>;

/// One service a publisher sends on: its broadcast service (an agent's: its broadcast lane), or one
/// receiver's direct lane.
struct Lane<P: Payload> {
    /// Loaned ahead, taken by the next send on this lane (declared first: dropped, i.e. handed
    /// back, before the port).
    armed: Option<ArmedSample<P>>,
    _service: PubSubService<P>,
    port: RawPublisher<ipc::Service, Envelope<P>, ()>,
    /// Last lane sequence number stamped (see [`Header::lane_seq`]).
    seq: u64,
}

/// A typed publisher stamping run id, sender, sequence numbers and times.
pub struct Publisher<P: Payload> {
    lane: Lane<P>,
    /// Direct lanes by receiver (empty for types without them; `None` until opened).
    direct: Vec<Option<Lane<P>>>,
    direct_spec: Option<PubSubSpec>,
    /// What a receiver of a sample on `lane` is told to poll: the shared service, or this
    /// agent's broadcast lane.
    broadcast_hint: WakeHint,
    run_id: u64,
    sender: ParticipantId,
    seq: u64,
    counters: BusCounters,
    /// Reused per send: (deliver_at, copy, receivers).
    plan: Vec<(u64, u8, AgentSet)>,
}

impl<P: Payload> Publisher<P> {
    /// Open the direct lanes to every agent of `agents` now (do it at start-up: opening a
    /// service mid-run is where a SIGKILL can leave a dead node behind). From then on a sample
    /// for exactly one of them goes to that agent's queue only; others go to every subscriber of
    /// the broadcast service. No-op for types without direct lanes.
    pub fn open_direct(&mut self, bus: &BusNode, agents: AgentSet) -> Result<(), BusError> {
        let Some(spec) = self.direct_spec else { return Ok(()) };
        for agent in agents {
            let agent = agent as usize;
            if let Some(slot) = self.direct.get_mut(agent)
                && slot.is_none()
            {
                *slot = Some(bus.lane(&services::lane_name(&spec, agent as u32), &spec)?);
            }
        }
        Ok(())
    }

    fn header(
        &mut self,
        kind: MessageKind,
        receivers: AgentSet,
        sent_at: SimTime,
        deliver_at: u64,
        copy: u8,
    ) -> Header {
        self.seq += 1;
        Header {
            run_id: self.run_id,
            seq: self.seq,
            sent_at_us: sent_at.micros(),
            deliver_at_us: deliver_at,
            receivers,
            sender: self.sender,
            kind: kind as u16,
            copy,
            _reserved: 0,
            lane_seq: 0,
        }
    }

    /// The receiver whose direct lane a sample for `receivers` goes on: exactly one receiver,
    /// with its lane open; anything else goes on the broadcast service.
    fn direct_receiver(&self, receivers: AgentSet) -> Option<usize> {
        let receiver = receivers.single()? as usize;
        self.direct.get(receiver).is_some_and(Option::is_some).then_some(receiver)
    }

    fn hint_for(&self, receivers: AgentSet) -> WakeHint {
        if self.direct_receiver(receivers).is_some() { WakeHint::DIRECT } else { self.broadcast_hint }
    }

    fn lane_for(&mut self, receivers: AgentSet) -> &mut Lane<P> {
        match self.direct_receiver(receivers) {
            Some(receiver) => self.direct[receiver].as_mut().unwrap_or(&mut self.lane),
            None => &mut self.lane,
        }
    }

    fn publish(&mut self, mut header: Header, payload: &P) -> Result<(), BusError> {
        let lane = self.lane_for(header.receivers);
        lane.seq += 1;
        header.lane_seq = lane.seq;
        let mut sample = match lane.armed.take() {
            Some(sample) => sample,
            None => lane.port.loan_uninit().map_err(|e| BusError::new("loan sample", e))?,
        };
        // Header and the payload's used bytes straight into shared memory: no envelope built on
        // the stack first, and an offer writes ~60 bytes, not the 1.3 KiB of a full envelope.
        // SAFETY: `dst` points to one loaned, writable envelope, and the copy's length is at most
        // `size_of::<P>()`. Its bytes past the ones written are what the segment held: zeros (a
        // fresh segment) or an earlier envelope of this type; by the `Payload` contract the
        // written bytes followed by either are a valid envelope that means what `header` and
        // `payload` say, so `assume_init` is sound.
        let sample = unsafe {
            let dst = sample.payload_mut().as_mut_ptr();
            core::ptr::addr_of_mut!((*dst).header).write(header);
            core::ptr::copy_nonoverlapping(
                (payload as *const P).cast::<u8>(),
                core::ptr::addr_of_mut!((*dst).payload).cast::<u8>(),
                payload.used_len().min(size_of::<P>()),
            );
            sample.assume_init()
        };
        sample.send().map_err(|e| BusError::new("send", e))?;
        self.counters.samples[payload.kind().index()] += 1;
        Ok(())
    }

    /// Loan the sample the next send to `receivers` will fill, now, on the lane that send
    /// will use (no-op if that lane is armed already). A loan is where iceoryx2 reclaims the
    /// samples every subscriber of the lane handed back since the last send (one queue per
    /// subscriber, in cold shared memory: 5-12 us on the 24-agent broadcast service here), so an
    /// agent arms its lanes while it is idle and its next message leaves without that work.
    pub fn arm(&mut self, receivers: AgentSet) -> Result<(), BusError> {
        let lane = self.lane_for(receivers);
        if lane.armed.is_none() {
            lane.armed = Some(lane.port.loan_uninit().map_err(|e| BusError::new("loan sample", e))?);
        }
        Ok(())
    }

    /// Publish one sample to `receivers` (agent mask; world/harness services ignore it), visible
    /// from `deliver_at`. No faults.
    pub fn send(
        &mut self,
        payload: &P,
        receivers: AgentSet,
        now: SimTime,
        deliver_at: SimTime,
    ) -> Result<(), BusError> {
        let kind = payload.kind();
        let header = self.header(kind, receivers, now, deliver_at.micros(), 0);
        self.publish(header, payload)?;
        self.counters.sent[kind.index()] += 1;
        Ok(())
    }

    /// Loan a zeroed sample on the broadcast service to fill in place (laser scans): no copy of
    /// the payload.
    pub fn loan(
        &mut self,
        receivers: AgentSet,
        now: SimTime,
        deliver_at: SimTime,
    ) -> Result<Loan<'_, P>, BusError> {
        // The kind is taken from the filled payload when the loan is sent.
        let mut header = self.header(MessageKind::Clock, receivers, now, deliver_at.micros(), 0);
        self.lane.seq += 1;
        header.lane_seq = self.lane.seq;
        let mut sample = self.lane.port.loan_uninit().map_err(|e| BusError::new("loan sample", e))?;
        // SAFETY: the loaned sample is one writable envelope; zeroing all of it makes it a valid
        // value (`Payload` guarantees the all-zero bit pattern is one), so `assume_init` is sound.
        let sample = unsafe {
            sample.payload_mut().as_mut_ptr().write_bytes(0, 1);
            let mut sample = sample.assume_init();
            sample.payload_mut().header = header;
            sample
        };
        Ok(Loan { sample, counters: &mut self.counters })
    }

    /// Send `payload` to every agent in `receivers` through the fault injector: each receiver
    /// (ascending id, for determinism) gets a planned fate; one sample is published per distinct
    /// (delivery time, copy) with the mask of its receivers, so a fault-free broadcast is ONE
    /// sample. Delivery time = `earliest` + injected delay (`earliest` is normally the next
    /// tick, so nothing sent during a tick is seen in the same tick).
    pub fn send_with_faults(
        &mut self,
        injector: &mut FaultInjector,
        payload: &P,
        receivers: AgentSet,
        now: SimTime,
        earliest: SimTime,
    ) -> Result<SendReport, BusError> {
        self.send_parts_with_faults(injector, core::slice::from_ref(payload), receivers, now, earliest)
    }

    /// [`Publisher::send_with_faults`] for one message in consecutive fragments (see
    /// [`crate::fragment`]): the fates are planned ONCE, from the first part's kind, and every
    /// plan entry publishes all parts in order, so a receiver gets the whole message or none of
    /// it, every part at the same delivery time and copy number. One part is exactly
    /// `send_with_faults` (the same samples, the same draws from the injector). `parts` must
    /// not be empty.
    pub fn send_parts_with_faults(
        &mut self,
        injector: &mut FaultInjector,
        parts: &[P],
        receivers: AgentSet,
        now: SimTime,
        earliest: SimTime,
    ) -> Result<SendReport, BusError> {
        let Some(first) = parts.first() else {
            return Err(BusError::new("send", "a message of no parts"));
        };
        let kind = first.kind();
        self.plan.clear();
        let mut delivered_to = AgentSet::EMPTY;
        for receiver in receivers {
            if let Delivery::Deliver { extra_delay, copies } = injector.plan(kind, receiver, now) {
                delivered_to.insert(receiver);
                let at = earliest.micros() + extra_delay.micros();
                for copy in 0..copies {
                    match self.plan.iter_mut().find(|(t, c, _)| *t == at && *c == copy) {
                        Some(entry) => {
                            entry.2.insert(receiver);
                        }
                        None => self.plan.push((at, copy, AgentSet::one(receiver))),
                    }
                }
            }
        }
        // (delivery time, copy) is unique in the plan: that order is total.
        self.plan.sort_unstable_by_key(|&(at, copy, _)| (at, copy));
        self.counters.sent[kind.index()] += 1;
        let entries = self.plan.len();
        for i in 0..entries {
            let (at, copy, receivers) = self.plan[i];
            for part in parts {
                let header = self.header(kind, receivers, now, at, copy);
                self.publish(header, part)?;
            }
        }
        let hint = self.plan[..entries]
            .iter()
            .fold(WakeHint::NONE, |h, &(_, _, receivers)| h.union(self.hint_for(receivers)));
        Ok(SendReport { samples: entries * parts.len(), delivered_to, hint })
    }

    pub fn counters(&self) -> &BusCounters {
        &self.counters
    }
}

/// The iceoryx2 sample a subscriber hands out (borrowed shared memory, no copy).
pub type Received<P> = Sample<ipc::Service, Envelope<P>, ()>;

/// A typed subscriber for streams read directly (poses, scans, clock, tick-done, commands).
pub struct Subscriber<P: Payload> {
    _service: PubSubService<P>,
    port: RawSubscriber<ipc::Service, Envelope<P>, ()>,
    run_id: u64,
    counters: BusCounters,
}

impl<P: Payload> Subscriber<P> {
    /// The next sample of this run, if any.
    pub fn receive(&mut self) -> Result<Option<Received<P>>, BusError> {
        loop {
            match self.port.receive().map_err(|e| BusError::new("receive", e))? {
                None => return Ok(None),
                Some(s) if s.payload().header.run_id != self.run_id => continue,
                Some(s) => {
                    self.counters.received[s.payload().payload.kind().index()] += 1;
                    return Ok(Some(s));
                }
            }
        }
    }

    /// The newest sample, dropping older ones (latest-value streams).
    pub fn latest(&mut self) -> Result<Option<Received<P>>, BusError> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    pub fn counters(&self) -> &BusCounters {
        &self.counters
    }
}

/// Where a held message sits in an inbox's slab, ordered by (deliver_at, sender, seq, copy).
/// The heap orders these small keys; the envelopes (up to 1.3 KiB) stay where they were copied
/// out of shared memory, so a heap operation never moves a whole envelope.
#[derive(Clone, Copy, PartialEq, Eq)]
struct Held {
    key: (u64, u32, u64, u8),
    slot: u32,
}

impl Held {
    fn of<P: Payload>(envelope: &Envelope<P>, slot: u32) -> Held {
        let h = &envelope.header;
        Held { key: (h.deliver_at_us, h.sender, h.seq, h.copy), slot }
    }
}
impl PartialOrd for Held {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Held {
    // Reversed: BinaryHeap is a max-heap and we want the earliest first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.key.cmp(&self.key).then(other.slot.cmp(&self.slot))
    }
}

/// The envelopes an inbox holds, in reusable slots (allocation-free once warm).
struct Slab<P: Payload> {
    slots: Vec<Envelope<P>>,
    free: Vec<u32>,
}

impl<P: Payload> Slab<P> {
    fn with_capacity(n: usize) -> Self {
        Slab { slots: Vec::with_capacity(n), free: Vec::with_capacity(n) }
    }

    /// Copy `envelope` (its used bytes, into a slot used before) into a free slot; its index.
    fn insert(&mut self, envelope: &Envelope<P>) -> u32 {
        match self.free.pop() {
            Some(slot) => {
                envelope.copy_to(&mut self.slots[slot as usize]);
                slot
            }
            None => {
                self.slots.push(*envelope);
                (self.slots.len() - 1) as u32
            }
        }
    }
}

/// Envelopes copied out of an inbox's drain to be handled after it, in slots kept across
/// batches: a push copies only the envelope's used bytes ([`Envelope::copy_to`]) once the slot
/// exists, so a batch of offers costs ~60 bytes each, not 1.3 KiB.
pub struct Batch<P: Payload> {
    slots: Vec<Envelope<P>>,
    len: usize,
}

impl<P: Payload> Batch<P> {
    pub fn with_capacity(n: usize) -> Self {
        Batch { slots: Vec::with_capacity(n), len: 0 }
    }
    pub fn clear(&mut self) {
        self.len = 0;
    }
    pub fn push(&mut self, envelope: &Envelope<P>) {
        match self.slots.get_mut(self.len) {
            Some(slot) => envelope.copy_to(slot),
            None => self.slots.push(*envelope),
        }
        self.len += 1;
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn as_slice(&self) -> &[Envelope<P>] {
        &self.slots[..self.len]
    }
}

/// Receives messages addressed to one participant and releases them at their delivery time in
/// a deterministic order (delivery time, then sender, then sequence number).
pub struct Inbox<P: Payload> {
    subscriber: Subscriber<P>,
    /// This agent's direct lane of `P`, if the type has them.
    direct: Option<Subscriber<P>>,
    /// The broadcast lanes of `P` (empty for types without them; `None` if no peer is on it).
    lanes: Vec<Option<Subscriber<P>>>,
    /// The lanes open in `lanes` (bit k = lane k).
    lanes_open: u64,
    me: ParticipantId,
    heap: BinaryHeap<Held>,
    slab: Slab<P>,
    /// Last lane sequence number seen per sender, broadcast (shared or the sender's lane) and
    /// direct lane (0 = none yet).
    last_seq: Vec<u64>,
    last_direct_seq: Vec<u64>,
    overflowed: u64,
}

impl<P: Payload> Inbox<P> {
    pub fn new(subscriber: Subscriber<P>, me: ParticipantId) -> Self {
        Inbox {
            subscriber,
            direct: None,
            lanes: Vec::new(),
            lanes_open: 0,
            me,
            heap: BinaryHeap::with_capacity(1024),
            slab: Slab::with_capacity(1024),
            last_seq: vec![0; MAX_PARTICIPANTS],
            last_direct_seq: vec![0; MAX_PARTICIPANTS],
            overflowed: 0,
        }
    }

    /// Move every arrived sample addressed to us from shared memory into the inbox: the header
    /// is checked in place and only accepted samples are copied (the shared-memory queue is
    /// free again either way). Returns how many were accepted.
    pub fn poll(&mut self) -> Result<usize, BusError> {
        self.poll_hinted(WakeHint::EVERYTHING)
    }

    /// [`Inbox::poll`] limited to the lanes `hint` names (from [`crate::Waiter::hint`]): each
    /// lane's poll scans every publisher of its service, so skipping an idle one saves that
    /// scan. Samples on a lane that is not polled stay queued for a later poll.
    pub fn poll_hinted(&mut self, hint: WakeHint) -> Result<usize, BusError> {
        let Inbox {
            subscriber,
            direct,
            lanes,
            lanes_open,
            me,
            heap,
            slab,
            last_seq,
            last_direct_seq,
            overflowed,
        } = self;
        let run_id = subscriber.run_id;
        let counters = &mut subscriber.counters;
        let mut held = Holder { heap, slab, counters };
        let mut accepted = 0;
        if let Some(direct) = direct
            && hint.direct()
        {
            accepted += poll_lane(&direct.port, run_id, *me, last_direct_seq, overflowed, &mut held)?;
        }
        // A type without direct lanes has everything on its broadcast service.
        if hint.broadcast() || direct.is_none() {
            accepted += poll_lane(&subscriber.port, run_id, *me, last_seq, overflowed, &mut held)?;
        }
        let mut polled = services::broadcast_lanes_of(hint.senders()) & *lanes_open;
        while polled != 0 {
            let index = polled.trailing_zeros() as usize;
            polled &= polled - 1;
            if let Some(lane) = &lanes[index] {
                accepted += poll_lane(&lane.port, run_id, *me, last_seq, overflowed, &mut held)?;
            }
        }
        Ok(accepted)
    }

    /// Poll, then hand every message with `deliver_at <= now` to `f`, earliest first.
    pub fn drain_ready(&mut self, now: SimTime, f: impl FnMut(&Envelope<P>)) -> Result<usize, BusError> {
        self.drain_ready_hinted(now, WakeHint::EVERYTHING, f)
    }

    /// [`Inbox::drain_ready`] polling only the lanes of `hint` (see [`Inbox::poll_hinted`]).
    pub fn drain_ready_hinted(
        &mut self,
        now: SimTime,
        hint: WakeHint,
        mut f: impl FnMut(&Envelope<P>),
    ) -> Result<usize, BusError> {
        self.poll_hinted(hint)?;
        let mut released = 0;
        while self.heap.peek().is_some_and(|h| h.key.0 <= now.micros()) {
            if let Some(h) = self.heap.pop() {
                f(&self.slab.slots[h.slot as usize]);
                self.slab.free.push(h.slot);
                released += 1;
            }
        }
        Ok(released)
    }

    /// The delivery time of the earliest held message.
    pub fn next_delivery(&self) -> Option<SimTime> {
        self.heap.peek().map(|h| SimTime(h.key.0))
    }

    /// Samples lost because this inbox's shared-memory queues overflowed before they were polled
    /// (counted from gaps in each sender's lane sequence numbers; includes samples not addressed
    /// to us). Zero in a healthy run: poll at least once per tick.
    pub fn overflowed(&self) -> u64 {
        self.overflowed
    }

    /// Messages held back (accepted, not yet released).
    pub fn pending(&self) -> usize {
        self.heap.len()
    }

    pub fn counters(&self) -> &BusCounters {
        &self.subscriber.counters
    }
}

/// Where [`poll_lane`] puts accepted messages.
struct Holder<'a, P: Payload> {
    heap: &'a mut BinaryHeap<Held>,
    slab: &'a mut Slab<P>,
    counters: &'a mut BusCounters,
}

/// Drain one lane's queue into the inbox; see [`Inbox::poll`].
fn poll_lane<P: Payload>(
    port: &RawSubscriber<ipc::Service, Envelope<P>, ()>,
    run_id: u64,
    me: ParticipantId,
    last_seq: &mut [u64],
    overflowed: &mut u64,
    held: &mut Holder<'_, P>,
) -> Result<usize, BusError> {
    let mut accepted = 0;
    while let Some(sample) = port.receive().map_err(|e| BusError::new("receive", e))? {
        let header = &sample.payload().header;
        if header.run_id != run_id {
            continue;
        }
        // Every subscriber of a lane sees every sample a sender publishes on it (the receiver
        // mask is applied here), so a gap in a sender's lane numbers is a sample the full queue
        // dropped.
        if let Some(last) = last_seq.get_mut(header.sender as usize) {
            if *last != 0 && header.lane_seq > *last + 1 {
                *overflowed += header.lane_seq - *last - 1;
            }
            *last = header.lane_seq;
        }
        if !header.is_for(me) {
            continue;
        }
        // The one copy out of shared memory, straight into the inbox's slab.
        let envelope = sample.payload();
        held.counters.received[envelope.payload.kind().index()] += 1;
        let slot = held.slab.insert(envelope);
        held.heap.push(Held::of(envelope, slot));
        accepted += 1;
    }
    Ok(accepted)
}

/// Notifiers to other participants' wake-up services, opened lazily so a process only holds
/// ports to the participants it actually talks to. One notification serves a whole batch:
/// publish every sample of a tick first, then wake each receiver once.
pub struct Wakers {
    run_id: u64,
    team: usize,
    targets: Vec<Option<(EventService, Notifier<ipc::Service>)>>,
    /// With the run's presence table, a wake-up posts its hint to the table, and ...
    presence: Option<Arc<Presence>>,
    /// ... a wake-up of an awake receiver is only that post.
    skip_awake: bool,
}

impl Wakers {
    /// Open the notifier to `who` now rather than on first use. Do this at start-up for the
    /// participants you will surely wake (agents: the world): a process SIGKILLed in the middle
    /// of opening a service can leave a dead node iceoryx2 cannot fully remove, so keep service
    /// opening out of the steady state.
    pub fn prepare(&mut self, bus: &BusNode, who: ParticipantId) -> Result<(), BusError> {
        let slot = self
            .targets
            .get_mut(who as usize)
            .ok_or_else(|| BusError::new(format!("wake participant {who}"), "id out of range"))?;
        if slot.is_none() {
            let service = services::open_wake_service(bus.node(), self.run_id, self.team, who)?;
            let notifier = services::notifier(&service, &format!("wake/{who}"))?;
            *slot = Some((service, notifier));
        }
        Ok(())
    }

    /// Use the run's presence table ([`crate::presence`]): a receiver that is awake (between two
    /// of its waits) gets a post in the table instead of a notification; asleep, it is notified.
    pub fn use_presence(&mut self, presence: Arc<Presence>) {
        self.presence = Some(presence);
        self.skip_awake = true;
    }

    /// Post every wake-up's hint to the run's presence table and notify the receiver, awake
    /// or not (for receivers that read their posts without taking part, [`Waiter::read_posts`]:
    /// the table carries the senders an event id cannot).
    pub fn post_and_notify(&mut self, presence: Arc<Presence>) {
        self.presence = Some(presence);
        self.skip_awake = false;
    }

    /// Wake participant `who` (opens its wake-up service on first use).
    pub fn wake(&mut self, bus: &BusNode, who: ParticipantId) -> Result<(), BusError> {
        self.wake_hinted(bus, who, WakeHint::EVERYTHING)
    }

    /// Wake participant `who` with `hint` (what it should poll).
    pub fn wake_hinted(&mut self, bus: &BusNode, who: ParticipantId, hint: WakeHint) -> Result<(), BusError> {
        self.prepare(bus, who)?;
        let id = match &self.presence {
            Some(presence) if !presence.post(who, hint) && self.skip_awake => return Ok(()),
            Some(_) => hint.posted_event_id(),
            None => hint.event_id(),
        };
        if let Some((_, notifier)) = self.targets.get(who as usize).and_then(Option::as_ref) {
            notifier
                .notify_with_custom_event_id(EventId::new(id))
                .map_err(|e| BusError::new(format!("notify wake/{who}"), e))?;
        }
        Ok(())
    }

    /// Wake every agent of `agents` with `hint`, ascending.
    pub fn wake_agents(&mut self, bus: &BusNode, agents: AgentSet, hint: WakeHint) -> Result<(), BusError> {
        for who in agents {
            self.wake_hinted(bus, who, hint)?;
        }
        Ok(())
    }

    /// Wake every agent in `agents`, ascending.
    pub fn wake_mask(&mut self, bus: &BusNode, agents: AgentSet) -> Result<(), BusError> {
        for who in agents {
            self.wake(bus, who)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::WakeHint;
    use crate::wire::AgentSet;

    #[test]
    fn wake_hints_survive_their_event_ids_and_a_plain_notify_means_everything() {
        for hint in [WakeHint::BROADCAST, WakeHint::DIRECT, WakeHint::BROADCAST.union(WakeHint::DIRECT)] {
            assert_eq!(WakeHint::from_event_id(hint.event_id()), hint);
            assert_eq!(WakeHint::from_posted_event_id(hint.posted_event_id()), hint);
            assert!(hint.event_id() <= crate::services::WAKE_EVENT_ID_MAX, "the wake services reject it");
            assert!(!hint.everything());
        }
        assert_eq!(WakeHint::EVERYTHING.event_id(), 0);
        assert_eq!(WakeHint::NONE.event_id(), 0, "no lane named: the receiver polls everything");
        for id in [0, 8, 255] {
            let hint = WakeHint::from_event_id(id);
            assert!(hint.everything() && hint.broadcast() && hint.direct());
            assert_eq!(WakeHint::from_posted_event_id(id), hint);
        }
    }

    #[test]
    fn an_agents_broadcast_lane_is_named_by_id_only_with_its_senders_posted() {
        let hint = WakeHint::from_agent(5).union(WakeHint::DIRECT);
        assert_eq!(hint.senders(), AgentSet::one(5));
        assert!(hint.direct() && !hint.broadcast() && !hint.everything());
        // Without the table the event id cannot carry the sender: a plain notify.
        assert_eq!(hint.event_id(), 0);
        // Posted: the id names the lanes, the receiver takes the senders from its table entry.
        let id = hint.posted_event_id();
        assert!((1..=crate::services::WAKE_EVENT_ID_MAX).contains(&id));
        let by_id = WakeHint::from_posted_event_id(id);
        assert!(by_id.direct() && by_id.senders().is_empty());
        assert_eq!(by_id.union(WakeHint::from_agent(5)), hint);
        // A receiver that does not read the table hears every agent's lane named.
        let blind = WakeHint::from_event_id(id);
        assert!(blind.direct() && blind.senders() == AgentSet::FULL && !blind.everything());
        assert_eq!(WakeHint::EVERYTHING.senders(), AgentSet::FULL);
        assert_eq!(WakeHint::BROADCAST.union(WakeHint::DIRECT).senders(), AgentSet::EMPTY);
        // An agent past the first word is named as well.
        assert_eq!(WakeHint::from_agent(127).union(hint).senders(), [5, 127].into_iter().collect());
    }
}
