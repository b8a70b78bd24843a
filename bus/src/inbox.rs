//! Receiving faulted messages: an [`Inbox`] takes the samples addressed to its participant
//! from its queues (the type's shared service, its direct lane, the broadcast lanes it was
//! opened for), holds them in a slab until their delivery time and releases them in a
//! deterministic order; a [`Batch`] keeps released envelopes to handle after a drain. The
//! `BusNode` methods that open inboxes live here too.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::prelude::ipc;
use scenario::time::SimTime;

use crate::hint::WakeHint;
use crate::node::{BusCounters, BusNode};
use crate::relay::RelayReader;
use crate::services::{self, BusError, Channel};
use crate::subscriber::Subscriber;
use crate::wire::{AgentSet, Envelope, MAX_AGENTS, MAX_PARTICIPANTS, ParticipantId, Payload};

impl BusNode {
    /// An inbox for faulted messages of `P`, accepting samples addressed to this participant
    /// on the type's shared service and, for an agent, on its own direct lane of `P` if the
    /// type has them: what receives everything [`BusNode::publisher`]s send.
    pub fn inbox<P: Channel>(&self) -> Result<Inbox<P>, BusError> {
        self.inbox_with(AgentSet::EMPTY)
    }

    /// [`BusNode::inbox`] also reading the broadcast lanes of the agents in `peers`, for a type
    /// with them ([`Channel::LANES`]; other types ignore `peers`): what receives the broadcasts
    /// of [`BusNode::lane_publisher`]s. Broadcasts of an agent on none of those lanes are not
    /// heard. The latency agents use it (see [`BusNode::lane_publisher`] for the figure).
    pub fn lane_inbox<P: Channel>(&self, peers: AgentSet) -> Result<Inbox<P>, BusError> {
        self.inbox_with(peers)
    }

    /// [`BusNode::inbox`] reading the world's relay of `P`'s broadcasts ([`crate::relay`])
    /// instead of the shared service (and this agent's direct lane, as ever).
    pub fn relay_inbox<P: Channel>(&self) -> Result<Inbox<P>, BusError> {
        self.inbox_on(Broadcasts::Relayed(self.relay_reader()?), AgentSet::EMPTY)
    }

    fn inbox_with<P: Channel>(&self, peers: AgentSet) -> Result<Inbox<P>, BusError> {
        self.inbox_on(Broadcasts::Shared(self.subscriber::<P>()?), peers)
    }

    fn inbox_on<P: Channel>(&self, broadcasts: Broadcasts<P>, peers: AgentSet) -> Result<Inbox<P>, BusError> {
        let me = self.me();
        let mut inbox = Inbox::new(broadcasts, self.run_id(), me);
        if let Some(spec) = P::DIRECT
            && (me as usize) < MAX_AGENTS
        {
            inbox.direct = Some(self.subscriber_on(&services::lane_name(&spec, me), &spec)?);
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
pub struct Inbox<P: Channel> {
    broadcasts: Broadcasts<P>,
    run_id: u64,
    counters: BusCounters,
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

/// Where an inbox reads broadcasts: the type's shared service, or the world's relay of it.
// One per inbox (a few per process): its size does not matter, a box would add a pointer to
// follow on every poll.
#[allow(clippy::large_enum_variant)]
enum Broadcasts<P: Channel> {
    Shared(Subscriber<P>),
    Relayed(RelayReader<P>),
}

impl<P: Channel> Inbox<P> {
    fn new(broadcasts: Broadcasts<P>, run_id: u64, me: ParticipantId) -> Self {
        Inbox {
            broadcasts,
            run_id,
            counters: BusCounters::default(),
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

    /// Move every arrived sample addressed to us on the lanes `hint` names from shared memory
    /// into the inbox: the header is checked in place and only accepted samples are copied (the
    /// shared-memory queue is free again either way). Returns how many were accepted.
    /// [`WakeHint::EVERYTHING`] polls every queue (a receiver that polls every tick); the
    /// waiter's hint ([`crate::Waiter::hint`]) polls only what the wake-ups named: each lane's
    /// poll scans every publisher of its service, so skipping an idle one saves that scan.
    /// Samples on a lane that is not polled stay queued for a later poll.
    pub fn poll(&mut self, hint: WakeHint) -> Result<usize, BusError> {
        let Inbox {
            broadcasts,
            run_id,
            counters,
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
        let run_id = *run_id;
        let mut held = Holder { heap, slab, counters };
        let mut accepted = 0;
        if let Some(direct) = direct
            && hint.direct()
        {
            accepted += poll_lane(&direct.port, run_id, *me, last_direct_seq, overflowed, &mut held)?;
        }
        // A type without direct lanes has everything on its broadcast service.
        if hint.broadcast() || direct.is_none() {
            accepted += match broadcasts {
                Broadcasts::Shared(shared) => {
                    poll_lane(&shared.port, run_id, *me, last_seq, overflowed, &mut held)?
                }
                Broadcasts::Relayed(relay) => poll_relay(relay, run_id, *me, last_seq, overflowed, &mut held),
            };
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

    /// Poll the lanes of `hint` ([`Inbox::poll`]), then hand every message with
    /// `deliver_at <= now` to `f`, earliest first; returns how many were released.
    pub fn drain_ready(
        &mut self,
        now: SimTime,
        hint: WakeHint,
        f: impl FnMut(&Envelope<P>),
    ) -> Result<usize, BusError> {
        self.poll(hint)?;
        Ok(self.release_ready(now, f))
    }

    /// Hand every held message with `deliver_at <= now` to `f`, earliest first, without
    /// polling any queue (a receiver that knows nothing new arrived); returns how many.
    pub fn release_ready(&mut self, now: SimTime, mut f: impl FnMut(&Envelope<P>)) -> usize {
        let mut released = 0;
        while self.heap.peek().is_some_and(|h| h.key.0 <= now.micros()) {
            if let Some(h) = self.heap.pop() {
                f(&self.slab.slots[h.slot as usize]);
                self.slab.free.push(h.slot);
                released += 1;
            }
        }
        released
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
        &self.counters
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
        if let Some(slot) = copy_if_for_me(sample.payload(), run_id, me, last_seq, overflowed, held) {
            held.heap.push(Held::of(&held.slab.slots[slot as usize], slot));
            accepted += 1;
        }
    }
    Ok(accepted)
}

/// Take a new generation of the world's relay board into the inbox; see [`Inbox::poll`]. A copy
/// the world wrote over meanwhile (only an agent it stopped waiting for reads that late) is
/// dropped and counted as overflowed.
fn poll_relay<P: Channel>(
    relay: &mut RelayReader<P>,
    run_id: u64,
    me: ParticipantId,
    last_seq: &mut [u64],
    overflowed: &mut u64,
    held: &mut Holder<'_, P>,
) -> usize {
    let mut accepted = 0;
    let (count, skipped) = relay.begin();
    // A skipped generation lost at least one envelope: counted, so that a reader that skipped
    // never reports nothing lost (the gaps in its senders' numbers may count more).
    *overflowed += u64::from(skipped);
    for i in 0..count {
        let Some(entry) = relay.entry(i) else {
            *overflowed += 1;
            continue;
        };
        let Some(slot) = copy_if_for_me(entry.envelope(), run_id, me, last_seq, overflowed, held) else {
            continue;
        };
        if entry.still_whole() {
            held.heap.push(Held::of(&held.slab.slots[slot as usize], slot));
            accepted += 1;
        } else {
            let kind = held.slab.slots[slot as usize].payload.kind();
            held.counters.received[kind.index()] -= 1;
            held.slab.free.push(slot);
            *overflowed += 1;
        }
    }
    accepted
}

/// Copy `envelope` into the inbox's slab if it is of this run and addressed to `me`; its slot.
/// Counts the samples a full queue dropped from the gaps in each sender's lane numbers.
fn copy_if_for_me<P: Payload>(
    envelope: &Envelope<P>,
    run_id: u64,
    me: ParticipantId,
    last_seq: &mut [u64],
    overflowed: &mut u64,
    held: &mut Holder<'_, P>,
) -> Option<u32> {
    let header = &envelope.header;
    if header.run_id != run_id {
        return None;
    }
    // Every subscriber of a lane sees every sample a sender publishes on it (the receiver mask
    // is applied here), so a gap in a sender's lane numbers is a sample the full queue dropped.
    if let Some(last) = last_seq.get_mut(header.sender as usize) {
        if *last != 0 && header.lane_seq > *last + 1 {
            *overflowed += header.lane_seq - *last - 1;
        }
        *last = header.lane_seq;
    }
    if !header.is_for(me) {
        return None;
    }
    // The one copy out of shared memory, straight into the inbox's slab.
    held.counters.received[envelope.payload.kind().index()] += 1;
    Some(held.slab.insert(envelope))
}
