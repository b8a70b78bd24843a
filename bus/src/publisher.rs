//! Publishing: [`Publisher`]s stamp headers, apply injected faults ([`Publisher::send_with_faults`],
//! one sample per distinct delivery time and copy) and put single-receiver samples on the
//! receiver's direct lane; a [`Loan`] fills a sample in place (laser scans). The `BusNode`
//! methods that open them live here too.

use iceoryx2::port::publisher::Publisher as RawPublisher;
use iceoryx2::prelude::ipc;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use scenario::faults::{Delivery, FaultInjector, MessageKind};
use scenario::time::SimTime;

use crate::hint::WakeHint;
use crate::node::{BusCounters, BusNode};
use crate::services::{self, BusError, Channel, PubSubService, PubSubSpec};
use crate::wire::{
    AgentSet, ClockTick, Envelope, Header, LaserScan, MAX_AGENTS, ParticipantId, Payload, PeoplePoses,
    RobotPoses,
};

impl BusNode {
    /// A publisher on the service of `P` (see [`Channel`]): how every participant publishes
    /// every type. Types with direct lanes ([`Channel::DIRECT`]) publish single-receiver samples
    /// on the receiver's lane once [`Publisher::open_direct`] opened it; broadcasts go on the
    /// type's one shared service, which a receiver reads in one poll (the simulation agents,
    /// when a sender posted to them).
    pub fn publisher<P: Channel>(&self) -> Result<Publisher<P>, BusError> {
        self.publisher_with(false)
    }

    /// [`BusNode::publisher`] putting an agent's broadcasts of a type with broadcast lanes
    /// ([`Channel::LANES`]) on the agent's own lane ([`services::COORDINATION_LANE`]) instead of
    /// the shared service, for receivers that poll only the lanes their wake-ups name (opened
    /// with [`BusNode::lane_inbox`]); other types and non-agents get [`BusNode::publisher`].
    /// Everyone of a run must make the same choice. The latency agents use it: docs/latency.md's
    /// N = 24 "announce -> all offers" figure (section "Broadcast lanes") depends on it; a
    /// receiver that polls everything would pay one poll per lane instead of one.
    pub fn lane_publisher<P: Channel>(&self) -> Result<Publisher<P>, BusError> {
        self.publisher_with(true)
    }

    fn publisher_with<P: Channel>(&self, lanes: bool) -> Result<Publisher<P>, BusError> {
        let me = self.me();
        let mut publisher = match P::LANES {
            Some(spec) if lanes && (me as usize) < MAX_AGENTS => {
                let lane = services::broadcast_lane(me);
                let mut publisher = self.publisher_on(&services::lane_name(&spec, lane), &spec)?;
                publisher.broadcast_hint = WakeHint::from_agent(me);
                publisher
            }
            _ => self.publisher_on(P::SPEC.name, &P::SPEC)?,
        };
        if let Some(spec) = P::DIRECT {
            publisher.direct_spec = Some(spec);
            publisher.direct = (0..self.team()).map(|_| None).collect();
        }
        Ok(publisher)
    }

    /// The world's publisher of `agent`'s laser scans (`scan/<agent>`).
    pub fn scan_publisher(&self, agent: ParticipantId) -> Result<Publisher<LaserScan>, BusError> {
        self.publisher_on(&format!("scan/{agent}"), &LaserScan::SPEC)
    }

    /// The world's publisher of poses for observers ([`services::OBSERVER_POSES`]).
    pub fn observer_poses_publisher(&self) -> Result<Publisher<RobotPoses>, BusError> {
        self.publisher_on(services::OBSERVER_POSES.name, &services::OBSERVER_POSES)
    }

    /// The world's publisher of people for observers ([`services::OBSERVER_PEOPLE`]).
    pub fn observer_people_publisher(&self) -> Result<Publisher<PeoplePoses>, BusError> {
        self.publisher_on(services::OBSERVER_PEOPLE.name, &services::OBSERVER_PEOPLE)
    }

    /// The recorder's publisher of its progress on the observer poses ([`services::OBSERVER_ACK`]).
    pub fn observer_ack_publisher(&self) -> Result<Publisher<ClockTick>, BusError> {
        self.publisher_on(services::OBSERVER_ACK.name, &services::OBSERVER_ACK)
    }

    fn lane<P: Payload>(&self, name: &str, spec: &PubSubSpec) -> Result<Lane<P>, BusError> {
        let service = self.open_service::<P>(name, spec)?;
        let port = service
            .publisher_builder()
            .max_loaned_samples(4)
            .create()
            .map_err(|e| BusError::new(format!("publisher on '{name}'"), e))?;
        Ok(Lane { armed: None, _service: service, port, seq: 0 })
    }

    /// A publisher on the service `name` with `spec`'s limits (no direct lanes).
    pub(crate) fn publisher_on<P: Payload>(
        &self,
        name: &str,
        spec: &PubSubSpec,
    ) -> Result<Publisher<P>, BusError> {
        Ok(Publisher {
            lane: self.lane(name, spec)?,
            direct: Vec::new(),
            direct_spec: None,
            broadcast_hint: WakeHint::BROADCAST,
            run_id: self.run_id(),
            sender: self.me(),
            seq: 0,
            counters: BusCounters::default(),
            plan: Vec::with_capacity(2 * MAX_AGENTS),
        })
    }
}

/// What one send published.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SendReport {
    /// Samples published (0 when every receiver's copy was dropped).
    pub samples: usize,
    /// Agents that will receive at least one copy (wake these).
    pub delivered_to: AgentSet,
    /// The lanes the samples went on (pass it to [`crate::Wakers::wake_agents`]).
    pub hint: WakeHint,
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

impl<P: Payload> Lane<P> {
    /// Write `header` and `payload`'s used bytes into a loaned sample (the armed one if any)
    /// and send it.
    fn send(&mut self, header: Header, payload: &P) -> Result<(), BusError> {
        let mut sample = match self.armed.take() {
            Some(sample) => sample,
            None => self.port.loan_uninit().map_err(|e| BusError::new("loan sample", e))?,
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
        Ok(())
    }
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
        lane.send(header, payload)?;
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
