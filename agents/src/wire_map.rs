//! Mapping between the allocation core's [`allocation::Message`] and the bus's wire types.
//!
//! The mapping is lossless: every field the core sends arrives unchanged (costs stay integer
//! micrometres, idleness integer milliseconds), so a multi-process run and the in-process
//! simulation decide the same things from the same messages. A task completion or idleness
//! table too big for one sample goes out as fragments ([`Encoder`]) and is joined again per
//! sender ([`Decoder`]); see [`bus::fragment`].

use allocation::message::{ArcUpdate, Body, Idleness, TaskComplete};
use allocation::{Message, Recipient};
use bus::fragment::{self, Completion, Joined, Joiner, Parts, Table, TableTooLarge};
use bus::wire::{self, Coordination, Envelope, IdlenessBroadcast, MAX_ARC_OBSERVATIONS, WireArc};
use scenario::time::SimTime;

/// A core message as the bus sends it: the samples of one message, in order (one unless it
/// needed fragments).
pub enum Wire<'a> {
    Coordination(&'a [Coordination]),
    Idleness(&'a [IdlenessBroadcast]),
}

/// Core -> wire, into fragment buffers kept across messages (a steady sender allocates nothing).
pub struct Encoder {
    coordination: Parts<Coordination>,
    idleness: Parts<IdlenessBroadcast>,
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Encoder {
    pub fn new() -> Self {
        Encoder { coordination: Parts::with_capacity(1), idleness: Parts::with_capacity(1) }
    }

    /// The samples of `msg`.
    pub fn encode(&mut self, msg: &Message) -> Result<Wire<'_>, TableTooLarge> {
        match &msg.body {
            Body::Idleness(i) => {
                fragment::split_idleness(i.next, i.values(), &mut self.idleness)?;
                Ok(Wire::Idleness(self.idleness.as_slice()))
            }
            Body::TaskComplete(tc) if tc.arcs().len() > MAX_ARC_OBSERVATIONS => {
                let arcs = tc.arcs();
                let at = tc.visited_at.micros();
                fragment::split_complete(
                    tc.task,
                    at,
                    tc.waiting_s,
                    arcs.len(),
                    |i| arc_to_wire(&arcs[i]),
                    &mut self.coordination,
                );
                Ok(Wire::Coordination(self.coordination.as_slice()))
            }
            _ => {
                self.coordination.clear();
                coordination_into(msg, self.coordination.next_slot());
                Ok(Wire::Coordination(self.coordination.as_slice()))
            }
        }
    }
}

fn arc_to_wire(a: &ArcUpdate) -> WireArc {
    WireArc { arc: a.arc, a: a.a, b: a.b, last: a.last, phi: a.phi }
}

fn arc_from_wire(w: &WireArc) -> ArcUpdate {
    ArcUpdate { arc: w.arc, a: w.a, b: w.b, last: w.last, phi: w.phi }
}

/// Core -> wire for a message that is ONE coordination sample, written into `dst` in place: the
/// hot path of an agent builds no 1.3 KiB `Coordination` to move (an offer's few fields are all
/// it writes). False, `dst` untouched, for the others: an idleness table (its own service) and
/// a completion of more than [`MAX_ARC_OBSERVATIONS`] arcs (fragments: [`Encoder`]).
pub fn coordination_into(msg: &Message, dst: &mut Coordination) -> bool {
    let to = match msg.to {
        Recipient::One(j) => j,
        Recipient::All => wire::ALL_PARTICIPANTS,
    };
    // Each arm is built straight into `*dst`.
    *dst = match msg.body {
        Body::TaskRequest { round, task, offer } => Coordination::Announce { task, attempt: round, offer },
        Body::Offer { round, task, offer } => Coordination::Offer { task, to, round, offer },
        Body::Ack { round, task } => Coordination::Ack { task, to, round },
        Body::NotYou { round, task, winner, winner_offer } => {
            Coordination::NotYou { task, winner, round, winner_offer }
        }
        Body::TaskComplete(ref tc) => {
            if tc.arcs().len() > MAX_ARC_OBSERVATIONS {
                return false;
            }
            let mut arcs = [WireArc::default(); MAX_ARC_OBSERVATIONS];
            for (w, a) in arcs.iter_mut().zip(tc.arcs()) {
                *w = arc_to_wire(a);
            }
            Coordination::Complete {
                task: tc.task,
                count: tc.arcs().len() as u32,
                visited_at_us: tc.visited_at.micros(),
                waiting_time: tc.waiting_s,
                arcs,
            }
        }
        Body::Idleness(_) => return false,
        Body::BidRequest { task, bid } => Coordination::BidRequest { task, bid },
        Body::Bid { task, bid } => Coordination::Bid { task, value: bid },
        Body::TargetReached { vertex } => Coordination::TargetReached { vertex },
        Body::Interference => Coordination::Interference { other: to, vertex: u32::MAX },
    };
    true
}

/// Wire -> core, joining fragments per sender: one decoder per receiving agent, fed every
/// sample of its inboxes in delivery order.
#[derive(Default)]
pub struct Decoder {
    coordination: Joiner<WireArc>,
    idleness: Joiner<u32>,
}

impl Decoder {
    pub fn new() -> Self {
        Decoder { coordination: Joiner::new(), idleness: Joiner::new() }
    }

    /// The message a coordination sample completes, if any (`None`: a heartbeat, or a fragment
    /// of a message not yet whole).
    pub fn coordination(&mut self, env: &Envelope<Coordination>) -> Option<Message> {
        let sender = env.header.sender;
        match self.coordination.push(env) {
            Joined::Completion(c) => Some(completion(sender, &c)),
            Joined::Sample(_) => {
                let mut msg = Message { sender, to: Recipient::All, body: Body::Interference };
                from_wire_into(env, &mut msg).then_some(msg)
            }
            Joined::Held => None,
        }
    }

    /// The idleness table an idleness sample completes, if any.
    pub fn idleness(&mut self, env: &Envelope<IdlenessBroadcast>) -> Option<Message> {
        let sender = env.header.sender;
        self.idleness.push_table(env).map(|t| table(sender, &t))
    }

    /// Messages discarded because a fragment of theirs was lost (a full queue).
    pub fn discarded(&self) -> u64 {
        self.coordination.discarded() + self.idleness.discarded()
    }

    /// No more samples will come: a message still missing fragments is discarded.
    pub fn finish(&mut self) {
        self.coordination.finish();
        self.idleness.finish();
    }
}

fn completion(sender: u32, c: &Completion<'_>) -> Message {
    let tc = TaskComplete {
        task: c.task,
        visited_at: SimTime(c.visited_at_us),
        waiting_s: c.waiting_time,
        arcs: c.arcs.iter().map(arc_from_wire).collect(),
    };
    Message { sender, to: Recipient::All, body: Body::TaskComplete(tc) }
}

fn table(sender: u32, t: &Table<'_>) -> Message {
    let idleness = Idleness { next: t.next, idleness_ms: t.idleness_ms.into() };
    Message { sender, to: Recipient::All, body: Body::Idleness(idleness) }
}

/// Wire -> core for a sample that is a whole message, into `dst` in place (false, `dst`
/// untouched, for heartbeats and fragments of a bigger completion: [`Decoder`] joins those).
pub fn from_wire_into(env: &Envelope<Coordination>, dst: &mut Message) -> bool {
    let to = |j: u32| if j == wire::ALL_PARTICIPANTS { Recipient::All } else { Recipient::One(j) };
    // Each arm is built straight into `dst.body`.
    dst.body = match env.payload {
        Coordination::Heartbeat { .. } | Coordination::CompleteMore { .. } => return false,
        Coordination::Announce { task, attempt, offer } => Body::TaskRequest { round: attempt, task, offer },
        Coordination::Offer { task, round, offer, .. } => Body::Offer { round, task, offer },
        Coordination::Ack { task, round, .. } => Body::Ack { round, task },
        Coordination::NotYou { task, winner, round, winner_offer } => {
            Body::NotYou { round, task, winner, winner_offer }
        }
        Coordination::Complete { task, count, visited_at_us, waiting_time, ref arcs } => {
            let Some(arcs) = arcs.get(..count as usize) else { return false };
            let c = Completion { task, visited_at_us, waiting_time, arcs };
            completion(env.header.sender, &c).body
        }
        Coordination::BidRequest { task, bid } => Body::BidRequest { task, bid },
        Coordination::Bid { task, value } => Body::Bid { task, bid: value },
        Coordination::TargetReached { vertex } => Body::TargetReached { vertex },
        Coordination::Interference { .. } => Body::Interference,
    };
    dst.sender = env.header.sender;
    dst.to = match env.payload {
        Coordination::Offer { to: j, .. } | Coordination::Ack { to: j, .. } => to(j),
        Coordination::Interference { other, .. } => to(other),
        _ => Recipient::All,
    };
    true
}

/// True for messages whose handling updates shortest-path costs (their handling time is the
/// path-update latency).
pub fn carries_costs(msg: &Message) -> bool {
    matches!(&msg.body, Body::TaskComplete(tc) if !tc.arcs().is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::wire::Header;

    /// `msg` through an encoder, the bus's envelopes (sender stamped) and a decoder.
    fn round_trip(msg: &Message) -> Vec<Message> {
        let header = Header { sender: msg.sender, ..Header::default() };
        let mut decoder = Decoder::new();
        let got: Vec<Message> = match Encoder::new().encode(msg).expect("fits") {
            Wire::Coordination(parts) => parts
                .iter()
                .filter_map(|&payload| decoder.coordination(&Envelope { header, payload }))
                .collect(),
            Wire::Idleness(parts) => {
                parts.iter().filter_map(|&payload| decoder.idleness(&Envelope { header, payload })).collect()
            }
        };
        assert_eq!(decoder.discarded(), 0);
        got
    }

    fn completion(n: usize) -> TaskComplete {
        let arcs = (0..n as u32)
            .map(|i| ArcUpdate {
                arc: i,
                a: 1_000_000 + i as u64,
                b: 2_000_000,
                last: 2_000_000,
                phi: 1_900_000,
            })
            .collect();
        TaskComplete { task: 7, visited_at: SimTime(123_456), waiting_s: 42.5, arcs }
    }

    fn table(n: usize) -> Idleness {
        Idleness { next: 3, idleness_ms: (0..n as u32).map(|i| i * 1_000 + 7).collect() }
    }

    #[test]
    fn every_core_message_survives_the_wire_unchanged() {
        let bodies = [
            (Recipient::All, Body::TaskRequest { round: 9, task: 1, offer: 3.25 }),
            (Recipient::One(2), Body::Offer { round: 9, task: 1, offer: 2.5 }),
            (Recipient::One(2), Body::Ack { round: 9, task: 1 }),
            (Recipient::All, Body::NotYou { round: 9, task: 1, winner: 2, winner_offer: 2.5 }),
            (Recipient::All, Body::TaskComplete(completion(2))),
            (Recipient::All, Body::TaskComplete(completion(0))),
            (Recipient::All, Body::TaskComplete(completion(MAX_ARC_OBSERVATIONS))),
            (Recipient::All, Body::TaskComplete(completion(MAX_ARC_OBSERVATIONS + 1))),
            (Recipient::All, Body::TaskComplete(completion(500))),
            (Recipient::All, Body::Idleness(table(40))),
            (Recipient::All, Body::Idleness(table(2000))),
            (Recipient::All, Body::BidRequest { task: 5, bid: 11.0 }),
            (Recipient::All, Body::Bid { task: 5, bid: 12.0 }),
            (Recipient::All, Body::TargetReached { vertex: 8 }),
            (Recipient::One(1), Body::Interference),
        ];
        // The in-place mappings write over whatever their buffers held: a task complete.
        let stale = Message { sender: 9, to: Recipient::One(5), body: Body::TaskComplete(completion(3)) };
        for (to, body) in bodies {
            let msg = Message { sender: 4, to, body };
            assert_eq!(round_trip(&msg), vec![msg.clone()], "{:?}", msg.body);
            let mut wire = Coordination::complete(1, 2, 3.0, &[WireArc::default(); 3]);
            if coordination_into(&msg, &mut wire) {
                let mut got = stale.clone();
                let env =
                    Envelope { header: wire::Header { sender: 4, ..Default::default() }, payload: wire };
                assert!(from_wire_into(&env, &mut got));
                assert_eq!(got, msg, "in place: {:?}", msg.body);
            } else {
                let fragmented =
                    matches!(&msg.body, Body::TaskComplete(tc) if tc.arcs().len() > MAX_ARC_OBSERVATIONS);
                assert!(matches!(msg.body, Body::Idleness(_)) || fragmented, "one sample: {:?}", msg.body);
            }
        }
        let heartbeat = Envelope { header: Default::default(), payload: Coordination::Heartbeat { tick: 1 } };
        let mut untouched = stale.clone();
        assert!(!from_wire_into(&heartbeat, &mut untouched));
        assert_eq!(untouched, stale);
        assert_eq!(Decoder::new().coordination(&heartbeat), None);
    }

    #[test]
    fn a_message_that_fits_one_sample_is_the_sample_it_always_was() {
        let msg = Message { sender: 1, to: Recipient::All, body: Body::TaskComplete(completion(5)) };
        let mut encoder = Encoder::new();
        let Ok(Wire::Coordination(parts)) = encoder.encode(&msg) else { panic!() };
        let arcs: Vec<WireArc> = completion(5).arcs().iter().map(arc_to_wire).collect();
        assert_eq!(parts, &[Coordination::complete(7, 123_456, 42.5, &arcs)]);
        let msg = Message { sender: 1, to: Recipient::All, body: Body::Idleness(table(40)) };
        let Ok(Wire::Idleness(parts)) = encoder.encode(&msg) else { panic!() };
        assert_eq!(parts.len(), 1);
        assert_eq!((parts[0].next, parts[0].count, parts[0].part, parts[0].more), (3, 40, 0, 0));
        assert_eq!(parts[0].idleness_ms(), table(40).values());
        let msg = Message { sender: 1, to: Recipient::All, body: Body::Idleness(table(1025)) };
        let Ok(Wire::Idleness(parts)) = encoder.encode(&msg) else { panic!() };
        assert_eq!(parts.len(), 3, "512 + 512 + 1");
    }
}
