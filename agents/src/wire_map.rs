//! Mapping between the allocation core's [`allocation::Message`] and the bus's wire types.
//!
//! The mapping is lossless: every field the core sends arrives unchanged (costs stay integer
//! micrometres, idleness integer milliseconds), so a multi-process run and the in-process
//! simulation decide the same things from the same messages.

use allocation::message::{ArcUpdate, Body, Idleness, MAX_ARCS, MAX_VERTICES, TaskComplete};
use allocation::{Message, Recipient};
use bus::wire::{self, Coordination, Envelope, IdlenessBroadcast, WireArc};
use scenario::time::SimTime;

/// A core message as the bus sends it.
#[allow(clippy::large_enum_variant)] // a returned value, fixed-size by design: no heap on the hot path
pub enum Wire {
    Coordination(Coordination),
    Idleness(IdlenessBroadcast),
}

/// Core -> wire.
pub fn to_wire(msg: &Message) -> Wire {
    let mut c = Coordination::Heartbeat { tick: 0 };
    if coordination_into(msg, &mut c) {
        return Wire::Coordination(c);
    }
    let mut b = IdlenessBroadcast::default();
    if let Body::Idleness(i) = &msg.body {
        b.next = i.next;
        b.count = i.vertex_count as u32;
        b.idleness_ms[..i.values().len()].copy_from_slice(i.values());
    }
    Wire::Idleness(b)
}

/// Core -> wire for every message but the idleness table (false, `dst` untouched), written
/// into `dst` in place: the hot path of an agent builds no 1.3 KiB `Coordination` to move (an
/// offer's few fields are all it writes).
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
            let mut arcs = [WireArc::default(); wire::MAX_ARC_OBSERVATIONS];
            for (w, a) in arcs.iter_mut().zip(tc.arcs()) {
                *w = WireArc { arc: a.arc, a: a.a, b: a.b, last: a.last, phi: a.phi };
            }
            Coordination::Complete {
                task: tc.task,
                count: tc.arc_count as u32,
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

/// Wire -> core; `None` for wire messages the core does not consume (heartbeats).
pub fn from_wire(env: &Envelope<Coordination>) -> Option<Message> {
    let mut msg = Message { sender: 0, to: Recipient::All, body: Body::Interference };
    from_wire_into(env, &mut msg).then_some(msg)
}

/// [`from_wire`] into `dst` in place (false, `dst` untouched, for heartbeats): the hot path
/// moves no 1.3 KiB core message around.
pub fn from_wire_into(env: &Envelope<Coordination>, dst: &mut Message) -> bool {
    let to = |j: u32| if j == wire::ALL_PARTICIPANTS { Recipient::All } else { Recipient::One(j) };
    // Each arm is built straight into `dst.body`.
    dst.body = match env.payload {
        Coordination::Heartbeat { .. } => return false,
        Coordination::Announce { task, attempt, offer } => Body::TaskRequest { round: attempt, task, offer },
        Coordination::Offer { task, round, offer, .. } => Body::Offer { round, task, offer },
        Coordination::Ack { task, round, .. } => Body::Ack { round, task },
        Coordination::NotYou { task, winner, round, winner_offer } => {
            Body::NotYou { round, task, winner, winner_offer }
        }
        Coordination::Complete { task, count, visited_at_us, waiting_time, ref arcs } => {
            let n = (count as usize).min(MAX_ARCS).min(arcs.len());
            let mut tc = TaskComplete {
                task,
                visited_at: SimTime(visited_at_us),
                waiting_s: waiting_time,
                arc_count: n as u8,
                arcs: [ArcUpdate::default(); MAX_ARCS],
            };
            for (c, w) in tc.arcs.iter_mut().zip(&arcs[..n]) {
                *c = ArcUpdate { arc: w.arc, a: w.a, b: w.b, last: w.last, phi: w.phi };
            }
            Body::TaskComplete(tc)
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

/// The baselines' idleness broadcast, wire -> core.
pub fn idleness_from_wire(env: &Envelope<IdlenessBroadcast>) -> Message {
    let n = (env.payload.count as usize).min(MAX_VERTICES);
    let mut idleness =
        Idleness { next: env.payload.next, vertex_count: n as u16, idleness_ms: [0; MAX_VERTICES] };
    idleness.idleness_ms[..n].copy_from_slice(&env.payload.idleness_ms[..n]);
    Message { sender: env.header.sender, to: Recipient::All, body: Body::Idleness(idleness) }
}

/// True for messages whose handling updates shortest-path costs (their handling time is the
/// path-update latency).
pub fn carries_costs(msg: &Message) -> bool {
    matches!(msg.body, Body::TaskComplete(tc) if tc.arc_count > 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bus::wire::Header;

    fn round_trip(msg: Message) -> Message {
        let header = Header { sender: msg.sender, ..Header::default() };
        match to_wire(&msg) {
            Wire::Coordination(c) => from_wire(&Envelope { header, payload: c }).expect("consumed"),
            Wire::Idleness(i) => idleness_from_wire(&Envelope { header, payload: i }),
        }
    }

    #[test]
    fn every_core_message_survives_the_wire_unchanged() {
        let mut tc = TaskComplete {
            task: 7,
            visited_at: SimTime(123_456),
            waiting_s: 42.5,
            arc_count: 2,
            arcs: [ArcUpdate::default(); MAX_ARCS],
        };
        tc.arcs[0] = ArcUpdate { arc: 3, a: 10, b: 20, last: 20, phi: 19 };
        tc.arcs[1] = ArcUpdate { arc: 4, a: 1_000_000, b: 2_000_000, last: 2_000_000, phi: 1_900_000 };
        let mut idle = Idleness { next: 3, vertex_count: 40, idleness_ms: [0; MAX_VERTICES] };
        for (i, v) in idle.idleness_ms.iter_mut().take(40).enumerate() {
            *v = i as u32 * 1_000 + 7;
        }
        let bodies = [
            (Recipient::All, Body::TaskRequest { round: 9, task: 1, offer: 3.25 }),
            (Recipient::One(2), Body::Offer { round: 9, task: 1, offer: 2.5 }),
            (Recipient::One(2), Body::Ack { round: 9, task: 1 }),
            (Recipient::All, Body::NotYou { round: 9, task: 1, winner: 2, winner_offer: 2.5 }),
            (Recipient::All, Body::TaskComplete(tc)),
            (Recipient::All, Body::Idleness(idle)),
            (Recipient::All, Body::BidRequest { task: 5, bid: 11.0 }),
            (Recipient::All, Body::Bid { task: 5, bid: 12.0 }),
            (Recipient::All, Body::TargetReached { vertex: 8 }),
            (Recipient::One(1), Body::Interference),
        ];
        // The in-place mappings write over whatever their buffers held: the task complete.
        let stale = Message { sender: 9, to: Recipient::One(5), body: Body::TaskComplete(tc) };
        for (to, body) in bodies {
            let msg = Message { sender: 4, to, body };
            assert_eq!(round_trip(msg), msg, "{body:?}");
            let mut wire = Coordination::complete(1, 2, 3.0, &[WireArc::default(); 3]);
            if coordination_into(&msg, &mut wire) {
                let mut got = stale;
                let env =
                    Envelope { header: wire::Header { sender: 4, ..Default::default() }, payload: wire };
                assert!(from_wire_into(&env, &mut got));
                assert_eq!(got, msg, "in place: {body:?}");
            } else {
                assert!(matches!(body, Body::Idleness(_)), "only the idleness table has its own service");
            }
        }
        let heartbeat = Envelope { header: Default::default(), payload: Coordination::Heartbeat { tick: 1 } };
        let mut untouched = stale;
        assert!(!from_wire_into(&heartbeat, &mut untouched));
        assert_eq!(untouched, stale);
    }
}
