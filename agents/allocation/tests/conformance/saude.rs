//! SAUDE conformance (paper Sect. 4, Fig. 5 and 6).
//!
//! Unless a test says otherwise: the line 0 - 1 - 2 - 3 - 4 with 10 m edges, robots at 0.5 m/s
//! (10 m = 20 s), the capability term switched off (`capability_weight_m = 0`) so an offer is
//! the travel time alone, and every target but the ones a test names served at t = 0 by a
//! phantom agent 9 (so they have waited ~0 s and a never-served one 100 000 s).

use allocation::capability::CapabilityScore;
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::message::{Outcome, TaskComplete};
use allocation::saude::{Saude, SaudeConfig};
use allocation::{ArcObservation, Body, Message, Outbox, Position, ProtocolEvent, Recipient, Strategy};
use scenario::time::SimTime;

const M: u64 = 1_000_000; // one metre in cost units
const V: f64 = 0.5; // m/s
const NEUTRAL: CapabilityScore = CapabilityScore { sigma_p: 100.0, sigma_n: 0.0 };

fn t(s: f64) -> SimTime {
    SimTime::from_secs_f64(s)
}

fn graph(n: usize, edges: &[(u32, u32, u64)]) -> CsrGraph {
    let e: Vec<EdgeSpec> =
        edges.iter().map(|&(a, b, m)| EdgeSpec { a, b, cost_ab: m * M, cost_ba: m * M }).collect();
    CsrGraph::from_edges((0..n).map(|i| [i as f64, 0.0]).collect(), &e).unwrap()
}

fn line() -> CsrGraph {
    graph(5, &[(0, 1, 10), (1, 2, 10), (2, 3, 10), (3, 4, 10)])
}

fn no_capability() -> SaudeConfig {
    SaudeConfig { capability_weight_m: 0.0, ..SaudeConfig::default() }
}

fn agent(id: u32, n: u32, start: u32, cfg: SaudeConfig) -> Saude {
    Saude::new(id, n, line(), start, V, NEUTRAL, cfg)
}

fn completion(sender: u32, task: u32, visited_at: SimTime) -> Message {
    let tc = TaskComplete { task, visited_at, waiting_s: 0.0, arcs: Default::default() };
    Message { sender, to: Recipient::All, body: Body::TaskComplete(tc) }
}

/// Phantom agent 9 served every vertex of `a`'s graph except `unserved`, at t = 0.
fn serve_all_but(a: &mut Saude, unserved: &[u32]) {
    let mut out = Outbox::new();
    for v in 0..a.graph().vertex_count() as u32 {
        if !unserved.contains(&v) {
            a.on_message(t(0.0), &completion(9, v, t(0.0)), &mut out);
        }
    }
}

fn take(out: &mut Outbox) -> (Vec<Message>, Vec<ProtocolEvent>) {
    let r = (out.messages.clone(), out.events.clone());
    out.clear();
    r
}

fn find(msgs: &[Message], f: impl Fn(&Body) -> bool) -> Option<Message> {
    msgs.iter().find(|m| f(&m.body)).cloned()
}

fn count(msgs: &[Message], f: impl Fn(&Body) -> bool) -> usize {
    msgs.iter().filter(|m| f(&m.body)).count()
}

fn started(events: &[ProtocolEvent]) -> Vec<u32> {
    events
        .iter()
        .filter_map(|e| match e {
            ProtocolEvent::NegotiationStarted { task } => Some(*task),
            _ => None,
        })
        .collect()
}

/// Three agents, target 4 unserved: A (0) at 2 announces 4 at t = 0 with 2 -> 4 = 20 m = 40 s;
/// B (1) at 3 offers 3 -> 4 = 10 m = 20 s; C (2) at 0 would need 0 -> 4 = 40 m = 80 s and stays
/// silent. Returns the agents after the announce and the offer were exchanged (t = 0.2 s).
fn contest(cfg: SaudeConfig) -> (Saude, Saude, Saude, Message) {
    let (mut a, mut b, mut c) = (agent(0, 3, 2, cfg), agent(1, 3, 3, cfg), agent(2, 3, 0, cfg));
    for x in [&mut a, &mut b, &mut c] {
        serve_all_but(x, &[4]);
    }
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    let (msgs, _) = take(&mut out);
    let announce = find(&msgs, |b| matches!(b, Body::TaskRequest { task: 4, .. })).expect("A announces 4");
    let Body::TaskRequest { offer, .. } = announce.body else { unreachable!() };
    assert_eq!(offer, 40.0);
    c.on_message(t(0.1), &announce, &mut out);
    assert!(take(&mut out).0.is_empty(), "C (80 s) is worse than A (40 s) and stays silent");
    b.on_message(t(0.1), &announce, &mut out);
    let (msgs, _) = take(&mut out);
    let reply = find(&msgs, |b| matches!(b, Body::Offer { task: 4, .. })).expect("B offers");
    assert_eq!(reply.body, Body::Offer { round: 1, task: 4, offer: 20.0 });
    a.on_message(t(0.2), &reply, &mut out);
    (a, b, c, announce)
}

/// Fig. 5 / Eq. 3 as written: xi ~ L(d_{t-1}, d_t), Phi^-1(0.9) = 0.1 d_{t-1} + 0.9 d_t.
/// Arc 0 -> 1 of map length 10 m, observed 1000 m (a wall), then 10 m again (it reopened):
/// L(10, 1000) -> 1 + 900 = 901 m; L(1000, 10) -> 100 + 9 = 109 m. The sorted reading
/// (`eq3_sorted`) takes L(10, 1000) both times: 901 m twice.
#[test]
fn eq3_cost_falls_back_when_an_arc_reopens() {
    for (sorted, second) in [(false, 109), (true, 901)] {
        let cfg = SaudeConfig { eq3_sorted: sorted, ..no_capability() };
        let g = graph(2, &[(0, 1, 10)]);
        let arc = g.arc_between(0, 1).unwrap();
        let back = g.arc_between(1, 0).unwrap();
        let mut a = Saude::new(0, 1, g, 0, V, NEUTRAL, cfg);
        serve_all_but(&mut a, &[1]);
        let mut out = Outbox::new();
        a.start(t(0.0), &mut out);
        assert_eq!(a.goal(), Some(1));
        let mut drive = |a: &mut Saude, from: u32, to: u32, metres: u64, at: f64| {
            a.on_arc_observed(ArcObservation { from, to, length: metres * M });
            a.on_position(Position::at(to));
            a.on_arrived(t(at), to, &mut out);
        };
        drive(&mut a, 0, 1, 1000, 2000.0);
        assert_eq!(a.graph().cost(arc), 901 * M, "sorted {sorted}: after 1000 m");
        assert_eq!(a.goal(), Some(0));
        drive(&mut a, 1, 0, 10, 2020.0);
        assert_eq!(a.graph().cost(back), 10 * M);
        assert_eq!(a.goal(), Some(1));
        drive(&mut a, 0, 1, 10, 2040.0);
        assert_eq!(a.graph().cost(arc), second * M, "sorted {sorted}: after 10 m");
        let b = a.costs().belief(arc);
        assert_eq!((b.last, b.phi), (10 * M, second * M));
    }
}

/// Step D, Sect. 4.1: the announcer "sends an acknowledgement to the best-suited agent ... and
/// informs everyone else not to take it". A awards 4 to B (20 s < 40 s): the ack goes to B, the
/// award ("not you", winner B, 20 s) to everyone. C never replied, yet records B's claim, so
/// its next choice skips 4: at t = 1.6 s from 0, target 1 has utility 1.6 - 20 = -18.4 s, the
/// best of 1, 2, 3 (4 would be 100 000 - 80 s). B takes the ack, not the broadcast, as its award.
#[test]
fn step_d_award_reaches_every_agent_and_non_repliers_record_the_winner() {
    let (mut a, mut b, mut c, _) = contest(no_capability());
    let mut out = Outbox::new();
    a.on_tick(t(1.5), &mut out);
    let (msgs, events) = take(&mut out);
    assert!(
        events.contains(&ProtocolEvent::NegotiationDecided {
            task: 4,
            outcome: Outcome::Awarded { winner: 1 }
        })
    );
    let ack = find(&msgs, |b| matches!(b, Body::Ack { task: 4, .. })).expect("ack");
    assert_eq!(ack.to, Recipient::One(1));
    let award = find(&msgs, |b| matches!(b, Body::NotYou { task: 4, .. })).expect("award broadcast");
    assert_eq!(award.to, Recipient::All);
    assert_eq!(award.body, Body::NotYou { round: 1, task: 4, winner: 1, winner_offer: 20.0 });

    c.on_message(t(1.6), &award, &mut out);
    let (msgs, events) = take(&mut out);
    assert_eq!(c.claim_holder(4), Some(1));
    assert_eq!(started(&events), vec![1], "C's next choice, computed with B's claim on 4");
    assert!(
        find(&msgs, |b| matches!(b, Body::TaskRequest { task: 1, offer, .. } if *offer == 20.0)).is_some()
    );

    b.on_message(t(1.6), &award, &mut out);
    assert_eq!(b.goal(), None, "the broadcast is not B's ack");
    b.on_message(t(1.6), &ack, &mut out);
    assert_eq!(b.goal(), Some(4));
}

/// Fig. 6 B/E, claims: a completion of v visited at t voids every claim on v made before t,
/// whoever made it. C holds B's claim on 4 since it heard the award at 1.6 s. A completion of 4
/// by A (not the holder) visited at 1.0 s is older than the claim and leaves it; one visited at
/// 5.0 s voids it, and 4 is selectable again (C at 0 then announces it: 100 000 - 80 s).
#[test]
fn fig6_a_completion_by_anyone_voids_older_claims() {
    let (mut a, _b, mut c, _) = contest(no_capability());
    let mut out = Outbox::new();
    a.on_tick(t(1.5), &mut out);
    let (msgs, _) = take(&mut out);
    let award = find(&msgs, |b| matches!(b, Body::NotYou { .. })).unwrap();
    c.on_message(t(1.6), &award, &mut out);
    // C's own negotiation for 1 closes at 3.1 s; it takes 1.
    c.on_tick(t(3.1), &mut out);
    out.clear();
    c.on_message(t(3.2), &completion(0, 4, t(1.0)), &mut out);
    assert_eq!(c.claim_holder(4), Some(1), "a visit before the claim does not serve it");
    c.on_message(t(5.1), &completion(0, 4, t(5.0)), &mut out);
    assert_eq!(c.claim_holder(4), None, "a later visit by another agent voids B's claim");
    // A late repeat of the same award is not a new claim.
    c.on_message(t(5.2), &award, &mut out);
    assert_eq!(c.claim_holder(4), None, "a repeated copy of the award revived the claim");
}

/// Fig. 6 B/E, claims: nobody announces a task of its own plan, so the holder of a claim
/// announcing that task has given it up (yielded it after its award, been interrupted): C,
/// holding B's claim on 4, voids it when B announces 4.
#[test]
fn fig6_a_holder_announcing_its_task_releases_its_claim() {
    let (mut a, _b, mut c, _) = contest(no_capability());
    let mut out = Outbox::new();
    a.on_tick(t(1.5), &mut out);
    let (msgs, _) = take(&mut out);
    let award = find(&msgs, |b| matches!(b, Body::NotYou { .. })).unwrap();
    c.on_message(t(1.6), &award, &mut out);
    assert_eq!(c.claim_holder(4), Some(1));
    let by_b =
        Message { sender: 1, to: Recipient::All, body: Body::TaskRequest { round: 3, task: 4, offer: 20.0 } };
    c.on_message(t(9.0), &by_b, &mut out);
    assert_eq!(c.claim_holder(4), None);
}

/// Step D when nobody offers better: the paper's announcer "allocates itself to the selected
/// task" and tells no one (the default); with `notify_self_allocation` it broadcasts the award
/// naming itself (winner A, 40 s) and C records A's claim. The task is then promised: a full
/// plan whose next task others rely on answers no announce (A, holding 4 and then 3, would do
/// 1 in 2 -> 4 -> 1 = 40 + 60 = 100 s against 1000 s, and stays silent; without the broadcast
/// its next task is its own choice and it answers).
#[test]
fn step_d_self_allocation_is_broadcast_only_with_notify_self_allocation() {
    for notify in [false, true] {
        let cfg = SaudeConfig { notify_self_allocation: notify, ..no_capability() };
        let (mut a, mut c) = (agent(0, 3, 2, cfg), agent(2, 3, 0, cfg));
        serve_all_but(&mut a, &[4]);
        serve_all_but(&mut c, &[4]);
        let mut out = Outbox::new();
        a.start(t(0.0), &mut out);
        out.clear();
        a.on_tick(t(1.5), &mut out);
        let (msgs, events) = take(&mut out);
        assert!(
            events.contains(&ProtocolEvent::NegotiationDecided { task: 4, outcome: Outcome::SelfAllocated })
        );
        assert_eq!(a.goal(), Some(4));
        let award = find(&msgs, |b| matches!(b, Body::NotYou { task: 4, .. }));
        assert_eq!(
            award.clone().map(|m| m.body),
            notify.then_some(Body::NotYou { round: 1, task: 4, winner: 0, winner_offer: 40.0 })
        );
        if let Some(award) = award {
            c.on_message(t(1.6), &award, &mut out);
            assert_eq!(c.claim_holder(4), Some(0));
        }
        // A's next negotiation (3: from 4, 1.5 - 20 s) closes at 3.0 s with nobody answering.
        a.on_tick(t(3.0), &mut out);
        assert_eq!(a.next_task(), Some(3));
        out.clear();
        let theirs = Message {
            sender: 1,
            to: Recipient::All,
            body: Body::TaskRequest { round: 7, task: 1, offer: 1000.0 },
        };
        a.on_message(t(3.1), &theirs, &mut out);
        let offered = find(&out.messages, |b| matches!(b, Body::Offer { task: 1, .. }));
        let expected = (!notify).then_some(Body::Offer { round: 7, task: 1, offer: 100.0 });
        assert_eq!(offered.map(|m| m.body), expected, "notify {notify}");
    }
}

/// Fig. 6 D with one negotiation at a time: A at 2 opens its negotiation for 3 (100 000 - 20 s
/// beats 4's 100 000 - 40 s). B announces 4 with 1000 s; A could do it in 40 s but, its own
/// negotiation open, stays silent. At 1.5 s A decides: one SelfAllocated and the matching
/// allocation of 3, its goal.
#[test]
fn fig6_d_one_negotiation_at_a_time() {
    let mut a = agent(0, 3, 2, no_capability());
    serve_all_but(&mut a, &[3, 4]);
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!(started(&take(&mut out).1), vec![3]);
    let theirs = Message {
        sender: 1,
        to: Recipient::All,
        body: Body::TaskRequest { round: 7, task: 4, offer: 1000.0 },
    };
    a.on_message(t(0.1), &theirs, &mut out);
    let (msgs, _) = take(&mut out);
    assert_eq!(count(&msgs, |b| matches!(b, Body::Offer { .. })), 0, "no reply while negotiating: {msgs:?}");
    a.on_tick(t(1.5), &mut out);
    let (_, events) = take(&mut out);
    let decided: Vec<_> =
        events.iter().filter(|e| matches!(e, ProtocolEvent::NegotiationDecided { .. })).collect();
    assert_eq!(
        decided,
        vec![&ProtocolEvent::NegotiationDecided { task: 3, outcome: Outcome::SelfAllocated }]
    );
    let allocated: Vec<_> = events.iter().filter(|e| matches!(e, ProtocolEvent::Allocated { .. })).collect();
    assert_eq!(allocated, vec![&ProtocolEvent::Allocated { task: 3 }]);
    assert_eq!(a.goal(), Some(3));
}

/// Fig. 6 C after a blocked arc: the observation names an arc whose far end was not reached.
/// Graph 0 - 1 - 2 - 3 (10 m) plus a bypass 1 - 3 (30 m); one agent at 1, 2 and 3 unserved.
/// Plan: 2 (100 000 - 20 s), then 3 (from 2: 100 000 - 20 s). Driving 1 -> 2 with 4 m left, the
/// arc turns out blocked (1000 m): Phi^-1 = 1 + 900 = 901 m. The agent stays at 1, gives up 2
/// and goes on to 3 over the bypass; an offer for 2 is priced from 1: 1 -> 3 (30 m) + 3 -> 2
/// (10 m) = 40 m = 80 s (from the far end it would be 40 s, from 4 m short of it 48 s).
#[test]
fn fig6_c_position_after_a_blocked_arc_is_its_near_side() {
    let g = graph(4, &[(0, 1, 10), (1, 2, 10), (2, 3, 10), (1, 3, 30)]);
    let mut a = Saude::new(0, 1, g, 1, V, NEUTRAL, no_capability());
    serve_all_but(&mut a, &[2, 3]);
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!((a.goal(), a.next_task()), (Some(2), Some(3)));
    a.on_position(Position { last: 1, toward: Some((2, 4 * M)) });
    a.on_arc_observed(ArcObservation { from: 1, to: 2, length: 1000 * M });
    a.on_interrupted(t(10.0), &mut out);
    let arc12 = a.graph().arc_between(1, 2).unwrap();
    assert_eq!(a.graph().cost(arc12), 901 * M);
    assert_eq!(a.position(), 1);
    assert_eq!(a.goal(), Some(3));
    assert_eq!(a.path_next_hop(1, 3), Some(3), "the bypass, not the blocked arc");
    assert_eq!(a.offer_for(2), 80.0);
}

/// Eq. 4 from where the robot is: arc 0 - 1 of 13 m at 0.1 m/s (130 s), then 1 - 2 of 10 m.
/// One agent at 0 plans 1 then 2. With 2.6 m left on 0 -> 1: psi for 2 = 2.6 + 10 = 12.6 m =
/// 126 s (from the last vertex, 0, it would be 230 s); a task outside the plan, 0, is priced
/// after the current one: 2.6 + 13 = 15.6 m = 156 s (260 s from 0).
#[test]
fn eq4_offers_start_from_the_live_position() {
    let g = graph(3, &[(0, 1, 13), (1, 2, 10)]);
    let mut a = Saude::new(0, 1, g, 0, 0.1, NEUTRAL, no_capability());
    serve_all_but(&mut a, &[1, 2]);
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!((a.goal(), a.next_task()), (Some(1), Some(2)));
    assert!((a.offer_for(2) - 230.0).abs() < 1e-9);
    a.on_position(Position { last: 0, toward: Some((1, 2_600_000)) });
    assert!((a.offer_for(2) - 126.0).abs() < 1e-9, "{}", a.offer_for(2));
    assert!((a.offer_for(0) - 156.0).abs() < 1e-9, "{}", a.offer_for(0));
    // Reaching the far end: the arc is done, paths start at 1.
    a.on_arc_observed(ArcObservation { from: 0, to: 1, length: 13 * M });
    a.on_position(Position::at(1));
    assert!((a.offer_for(2) - 100.0).abs() < 1e-9);
}

/// Sect. 4.3, "repeat their messages at least three times when they do not receive an answer":
/// A's announce (t = 0) goes again at 0.4 and 0.8 s (three sends) and not at 1.2 s while
/// nobody answers; once B's offer arrived (0.2 s) it is not repeated.
#[test]
fn sect43_an_announce_is_repeated_only_until_an_offer_answers_it() {
    let announces = |msgs: &[Message]| count(msgs, |b| matches!(b, Body::TaskRequest { task: 4, .. }));
    let mut a = agent(0, 3, 2, no_capability());
    serve_all_but(&mut a, &[4]);
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!(announces(&take(&mut out).0), 1);
    let mut resent = 0;
    for s in [0.4, 0.8, 1.2] {
        a.on_tick(t(s), &mut out);
        resent += announces(&take(&mut out).0);
    }
    assert_eq!(resent, 2, "three sends in all while unanswered");

    let (mut a, ..) = contest(no_capability());
    let mut out = Outbox::new();
    for s in [0.4, 0.8, 1.2] {
        a.on_tick(t(s), &mut out);
        assert_eq!(announces(&take(&mut out).0), 0, "answered by B's offer at 0.2 s");
    }
}

/// Sect. 4.3 for the decision: the ack to B expects an answer, the award broadcast none. With
/// no answer both go three times (1.5, 1.9, 2.3 s). B's announce of its next task (it announces
/// only once no reply of its own waits: it holds 4) answers the ack: from then on only the
/// broadcast is repeated. `notice_repeats` = 1 sends a notice once.
#[test]
fn sect43_an_ack_is_repeated_until_the_winner_is_heard_and_notices_a_fixed_number_of_times() {
    let acks = |m: &[Message]| count(m, |b| matches!(b, Body::Ack { task: 4, .. }));
    let awards = |m: &[Message]| count(m, |b| matches!(b, Body::NotYou { task: 4, .. }));
    let (mut a, ..) = contest(no_capability());
    let mut out = Outbox::new();
    let mut sent = (0, 0);
    for s in [1.5, 1.9, 2.3, 2.7, 3.1] {
        a.on_tick(t(s), &mut out);
        let (m, _) = take(&mut out);
        sent = (sent.0 + acks(&m), sent.1 + awards(&m));
    }
    assert_eq!(sent, (3, 3), "unanswered: three sends each");

    let (mut a, mut b, ..) = contest(no_capability());
    a.on_tick(t(1.5), &mut out);
    let (m, _) = take(&mut out);
    b.on_message(t(1.6), &find(&m, |b| matches!(b, Body::Ack { .. })).unwrap(), &mut out);
    let (m, _) = take(&mut out);
    let next = find(&m, |b| matches!(b, Body::TaskRequest { .. })).expect("B announces its next task");
    a.on_message(t(1.7), &next, &mut out);
    out.clear();
    let mut sent = (0, 0);
    for s in [1.9, 2.3, 2.7] {
        a.on_tick(t(s), &mut out);
        let (m, _) = take(&mut out);
        sent = (sent.0 + acks(&m), sent.1 + awards(&m));
    }
    assert_eq!(sent, (0, 2), "the ack is answered; the broadcast goes on");

    let (mut a, ..) = contest(SaudeConfig { notice_repeats: 1, ..no_capability() });
    let mut sent = 0;
    for s in [1.5, 1.9, 2.3] {
        a.on_tick(t(s), &mut out);
        sent += awards(&take(&mut out).0);
    }
    assert_eq!(sent, 1);
}

/// Eq. 4 and Eq. 7 with explicit weights: sigma_p 40 %, sigma_n 20 % (Table 2's Robot_0).
/// Before anything is assigned W_m = 1, and A (at 2) offers for 4: with the default
/// `capability_weight_m` = 1 m (2 s at 0.5 m/s) 2 x 20 / 40 + 40 s = 41 s; with 30 m (60 s)
/// 60 x 20 / 40 + 40 = 70 s; with 0, 40 s. Once A (alone) holds 4 and a next task and has done
/// none, W_m = 0 / 2 clamps to `w_min` = 0.1: the 30 m term is 60 x 20 / (40 x 0.1) = 300 s.
/// Eq. 10 with `utility_cost_weight` = 2: U(4) = 100 000 - 2 x 40 = 99 920 s.
#[test]
fn eq4_eq7_eq10_weights_are_explicit_and_the_capability_term_switches_off() {
    let robot0 = CapabilityScore { sigma_p: 40.0, sigma_n: 20.0 };
    let make = |cfg: SaudeConfig| {
        let mut a = Saude::new(0, 1, line(), 2, V, robot0, cfg);
        serve_all_but(&mut a, &[4]);
        a
    };
    let mut on = make(SaudeConfig { capability_weight_m: 30.0, ..SaudeConfig::default() });
    let mut off = make(no_capability());
    assert!((make(SaudeConfig::default()).offer_for(4) - 41.0).abs() < 1e-9);
    assert!((on.offer_for(4) - 70.0).abs() < 1e-9, "{}", on.offer_for(4));
    assert_eq!(off.offer_for(4), 40.0);
    let mut out = Outbox::new();
    on.start(t(0.0), &mut out);
    assert_eq!((on.goal(), on.workload_counts()), (Some(4), (0, 2)));
    // Offer for 4, in the plan: 300 s + 40 s.
    assert!((on.offer_for(4) - 340.0).abs() < 1e-9, "{}", on.offer_for(4));
    let mut u = make(SaudeConfig { utility_cost_weight: 2.0, ..SaudeConfig::default() });
    assert_eq!(u.utility(4, t(0.0)), 99_920.0);
}

/// Eq. 7 for a task already held: W_m = done / assigned counts the other tasks only, as every
/// other agent's offer for it does. A alone at 2 (sigma_n 20 %, sigma_p 40 %, 30 m = 60 s per
/// unit), 3 and 4 unserved: plan 3 then 4; at 3 (t = 20 s, done 1) it plans 2 next (from 4,
/// 2 has waited 20 s - 40 s = -20 s, 3 0 s - 20 s: the tie goes to 2), so assigned = 3. Offer
/// for its current task 4: W_m = 1 / 2, 60 x 0.5 / 0.5 = 60 s, + 3 -> 4 = 20 s: 80 s. For 0,
/// outside the plan: W_m = 1 / 3, 90 s, + 20 s + 4 -> 0 = 80 s: 190 s.
#[test]
fn eq7_the_workload_of_an_offer_for_a_held_task_leaves_that_task_out() {
    let robot0 = CapabilityScore { sigma_p: 40.0, sigma_n: 20.0 };
    let cfg = SaudeConfig { capability_weight_m: 30.0, ..SaudeConfig::default() };
    let mut a = Saude::new(0, 1, line(), 2, V, robot0, cfg);
    serve_all_but(&mut a, &[3, 4]);
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!((a.goal(), a.next_task()), (Some(3), Some(4)));
    a.on_arc_observed(ArcObservation { from: 2, to: 3, length: 10 * M });
    a.on_position(Position::at(3));
    a.on_arrived(t(20.0), 3, &mut out);
    assert_eq!((a.goal(), a.next_task(), a.workload_counts()), (Some(4), Some(2), (1, 3)));
    assert!((a.offer_for(4) - 80.0).abs() < 1e-9, "{}", a.offer_for(4));
    assert!((a.offer_for(0) - 190.0).abs() < 1e-9, "{}", a.offer_for(0));
}

/// Duplicates from crossing awards (Sect. 4.1, "more than one agent temporary be allocated to
/// the same task"): B holds 4, acknowledged at its offer of 20 s. An award by another announcer
/// naming D at 30 s leaves it with B (20 < 30); one naming D at 10 s makes B drop it.
#[test]
fn sect41_crossing_awards_keep_the_better_offer() {
    for (theirs, keeps) in [(30.0, true), (10.0, false)] {
        let (mut a, mut b, ..) = contest(no_capability());
        let mut out = Outbox::new();
        a.on_tick(t(1.5), &mut out);
        let (m, _) = take(&mut out);
        b.on_message(t(1.6), &find(&m, |b| matches!(b, Body::Ack { .. })).unwrap(), &mut out);
        assert_eq!(b.goal(), Some(4));
        out.clear();
        let other = Body::NotYou { round: 5, task: 4, winner: 2, winner_offer: theirs };
        b.on_message(t(2.0), &Message { sender: 2, to: Recipient::All, body: other }, &mut out);
        let dropped =
            out.events.iter().any(|e| matches!(e, ProtocolEvent::DuplicateDetected { task: 4, .. }));
        assert_eq!((b.goal() == Some(4), dropped), (keeps, !keeps), "their offer {theirs}");
    }
}

/// Giving a held task up to a better announcer is only for a task nobody else records as ours.
/// Three agents, 4 unserved. B (1) at 3 takes 4 by its own negotiation (3 -> 4 = 10 m = 20 s;
/// nobody answers). C (2) at 0 announces 4 at 2.0 s with 0 -> 4 = 40 m = 80 s: B defends it
/// with 20 s. A (0), 4 m short of 4 on 3 -> 4, announces 4 at 2.0 s with 4 m = 8 s, better than
/// B's 20 s. C's window closes at 3.5 s: it awards 4 to B (ack, and the award "B at 20 s" to
/// everyone, who record B's claim). A heard no better offer and keeps 4 without telling anyone.
/// Whether A's announce reaches B while B's offer to C waits (2.3 s) or after C's ack made 4
/// promised (3.7 s), B must keep 4 and stay silent: had it given 4 up to A, the claim everyone
/// holds for B would rest on A's silent choice, which A may replace by a won task, and nothing
/// would void it. A and B both hold 4 until the first completion.
#[test]
fn sect41_a_task_others_record_as_ours_is_not_given_up_to_an_announcer() {
    for a_before_award in [true, false] {
        let cfg = no_capability();
        let (mut a, mut b, mut c) = (agent(0, 3, 3, cfg), agent(1, 3, 3, cfg), agent(2, 3, 0, cfg));
        for x in [&mut a, &mut b, &mut c] {
            serve_all_but(x, &[4]);
        }
        let mut out = Outbox::new();
        b.start(t(0.0), &mut out);
        b.on_tick(t(1.5), &mut out);
        assert_eq!(b.goal(), Some(4));
        out.clear();

        c.start(t(2.0), &mut out);
        let (msgs, _) = take(&mut out);
        let by_c = find(&msgs, |b| matches!(b, Body::TaskRequest { task: 4, .. })).expect("C announces 4");
        assert_eq!(by_c.body, Body::TaskRequest { round: 1, task: 4, offer: 80.0 });
        a.on_position(Position { last: 3, toward: Some((4, 4 * M)) });
        a.start(t(2.0), &mut out);
        let (msgs, _) = take(&mut out);
        let by_a = find(&msgs, |b| matches!(b, Body::TaskRequest { task: 4, .. })).expect("A announces 4");
        assert_eq!(by_a.body, Body::TaskRequest { round: 1, task: 4, offer: 8.0 });

        b.on_message(t(2.1), &by_c, &mut out);
        let (msgs, _) = take(&mut out);
        let defence = find(&msgs, |b| matches!(b, Body::Offer { task: 4, .. })).expect("B defends 4");
        assert_eq!(defence.body, Body::Offer { round: 1, task: 4, offer: 20.0 });
        c.on_message(t(2.2), &defence, &mut out);

        let hear_a = |b: &mut Saude, at: f64| {
            let mut out = Outbox::new();
            b.on_message(t(at), &by_a, &mut out);
            let (msgs, events) = take(&mut out);
            assert!(msgs.is_empty() && events.is_empty(), "A before the award {a_before_award}: {events:?}");
        };
        if a_before_award {
            hear_a(&mut b, 2.3);
        }
        c.on_tick(t(3.5), &mut out);
        let (msgs, events) = take(&mut out);
        assert!(events.contains(&ProtocolEvent::NegotiationDecided {
            task: 4,
            outcome: Outcome::Awarded { winner: 1 }
        }));
        assert_eq!(c.claim_holder(4), Some(1));
        a.on_tick(t(3.5), &mut out);
        assert_eq!(a.goal(), Some(4), "A heard no better offer: it keeps 4 too");
        out.clear();
        for m in msgs.iter().filter(|m| matches!(m.body, Body::Ack { .. } | Body::NotYou { .. })) {
            b.on_message(t(3.6), m, &mut out);
        }
        out.clear();
        if !a_before_award {
            hear_a(&mut b, 3.7);
        }
        assert_eq!(b.goal(), Some(4), "A before the award {a_before_award}: the award names B");
    }
}

/// Crossing awards (Sect. 4.1) compare the offer each announcer kept. Four agents, 4 unserved.
/// A (0) at 0 announces 4 at t0 with 0 -> 4 = 40 m = 80 s and repeats it at t0 + 0.4 and
/// t0 + 0.8 s, before any offer reaches it. B (1) answers each copy from where it is then: at 2
/// (t0 + 0.1 s), 2 -> 4 = 20 m = 40 s; 5 m short of 3 on 2 -> 3 (t0 + 0.5 s), 5 + 10 = 15 m =
/// 30 s; 5 m short of 2 on 3 -> 2 (t0 + 0.9 s), 5 + 20 = 25 m = 50 s. A hears the three at
/// t0 + 1.0 s and keeps the lowest: at t0 + 1.5 s it awards 4 to B at 30 s. Either B replies
/// for a task it does not hold (t0 = 0) and takes 4 at 30 s, by the ack or, the ack lost, after
/// `ack_timeout` = 3 s from t0 + 0.1 s; or it defends 4, taken at 1.5 s by its own negotiation
/// (2 -> 4 = 40 s, nobody answered; t0 = 2), at 30 s. C's crossing award names D (3) at 35 s:
/// B keeps 4 (30 < 35), and D, comparing its 35 s with A's award of B at 30 s, drops it. Had B
/// kept its first offer (40 s) or its last (50 s), it would drop 4 too, and nobody would hold
/// it while everyone records a claim on it.
#[test]
fn sect41_crossing_awards_compare_the_offer_the_announcer_kept() {
    for (holds, ack_lost) in [(false, false), (false, true), (true, false)] {
        let case = format!("B holds 4 {holds}, ack lost {ack_lost}");
        let cfg = no_capability();
        let (mut a, mut b) = (agent(0, 4, 0, cfg), agent(1, 4, 2, cfg));
        for x in [&mut a, &mut b] {
            serve_all_but(x, &[4]);
        }
        let mut out = Outbox::new();
        let t0 = if holds {
            b.start(t(0.0), &mut out);
            b.on_tick(t(1.5), &mut out);
            assert_eq!(b.goal(), Some(4));
            out.clear();
            2.0
        } else {
            0.0
        };
        a.start(t(t0), &mut out);
        for at in [0.4, 0.8] {
            a.on_tick(t(t0 + at), &mut out);
        }
        let (msgs, _) = take(&mut out);
        let copies: Vec<Message> =
            msgs.into_iter().filter(|m| matches!(m.body, Body::TaskRequest { task: 4, .. })).collect();
        assert_eq!(copies.len(), 3, "{copies:?}");
        assert_eq!(copies[0].body, Body::TaskRequest { round: 1, task: 4, offer: 80.0 });

        let places = [
            Position::at(2),
            Position { last: 2, toward: Some((3, 5 * M)) },
            Position { last: 3, toward: Some((2, 5 * M)) },
        ];
        for ((copy, place), at) in copies.iter().zip(places).zip([0.1, 0.5, 0.9]) {
            b.on_position(place);
            b.on_message(t(t0 + at), copy, &mut out);
        }
        let (msgs, _) = take(&mut out);
        let replies: Vec<Message> =
            msgs.into_iter().filter(|m| matches!(m.body, Body::Offer { .. })).collect();
        let sent: Vec<Body> = replies.iter().map(|m| m.body.clone()).collect();
        let offer = |offer| Body::Offer { round: 1, task: 4, offer };
        assert_eq!(sent, vec![offer(40.0), offer(30.0), offer(50.0)], "{case}");
        for r in &replies {
            a.on_message(t(t0 + 1.0), r, &mut out);
        }
        a.on_tick(t(t0 + 1.5), &mut out);
        let (msgs, _) = take(&mut out);
        let award = find(&msgs, |b| matches!(b, Body::NotYou { .. })).expect("A awards 4");
        assert_eq!(award.body, Body::NotYou { round: 1, task: 4, winner: 1, winner_offer: 30.0 });
        if ack_lost {
            b.on_tick(t(t0 + 3.1), &mut out);
        } else {
            let ack = find(&msgs, |b| matches!(b, Body::Ack { .. })).expect("ack");
            b.on_message(t(t0 + 1.6), &ack, &mut out);
        }
        assert_eq!(b.goal(), Some(4), "{case}");
        out.clear();

        let crossing = Body::NotYou { round: 7, task: 4, winner: 3, winner_offer: 35.0 };
        b.on_message(t(t0 + 3.2), &Message { sender: 2, to: Recipient::All, body: crossing }, &mut out);
        let (_, events) = take(&mut out);
        assert!(
            !events.iter().any(|e| matches!(e, ProtocolEvent::DuplicateDetected { task: 4, .. })),
            "{case}: {events:?}"
        );
        assert_eq!(b.goal(), Some(4), "{case}: B's kept 30 s beats D's 35 s");
    }
}

/// Four agents; B (1) at 2, target 3 never visited, 0, 1 and 4 held by D (3), so B's only
/// choices are 3 and 2: B takes 3 (own, 2 -> 3 = 20 s) and then 2 (from 3, 1.5 - 20 s). At 4 s A
/// (0) announces 3 at 1000 s and B defends it (20 s). Returns B and the messages of A's award of
/// 3 to B (its ack, a copy of its broadcast).
fn defending_3() -> (Saude, Message, Message) {
    let mut b = agent(1, 4, 2, no_capability());
    serve_all_but(&mut b, &[3]);
    let mut out = Outbox::new();
    for (round, task) in [(1, 0), (2, 1), (3, 4)] {
        let award = Body::NotYou { round, task, winner: 3, winner_offer: 10.0 };
        b.on_message(t(0.0), &Message { sender: 2, to: Recipient::All, body: award }, &mut out);
    }
    b.start(t(0.0), &mut out);
    b.on_tick(t(1.5), &mut out);
    b.on_tick(t(3.0), &mut out);
    assert_eq!((b.goal(), b.next_task()), (Some(3), Some(2)));
    out.clear();
    let by_a = Body::TaskRequest { round: 7, task: 3, offer: 1000.0 };
    b.on_message(t(4.0), &Message { sender: 0, to: Recipient::All, body: by_a }, &mut out);
    let (msgs, _) = take(&mut out);
    let defence = find(&msgs, |b| matches!(b, Body::Offer { task: 3, .. })).expect("B defends 3");
    assert_eq!(defence.body, Body::Offer { round: 7, task: 3, offer: 20.0 });
    let ack = Message { sender: 0, to: Recipient::One(1), body: Body::Ack { round: 7, task: 3 } };
    let award = Body::NotYou { round: 7, task: 3, winner: 1, winner_offer: 20.0 };
    (b, ack, Message { sender: 0, to: Recipient::All, body: award })
}

/// B completes 3 at `at`, goes on to 2 and, from there, announces 3 again (its only choice,
/// 0 - 20 s); nobody answers, and it takes 3 as its next task at `at` + 1.5 s
/// ([`take_3_again`]).
fn complete_3(b: &mut Saude, at: f64) {
    let mut out = Outbox::new();
    b.on_position(Position::at(3));
    b.on_arrived(t(at), 3, &mut out);
    assert_eq!(started(&take(&mut out).1), vec![3], "B's only choice from 2");
    assert_eq!((b.goal(), b.next_task()), (Some(2), None));
}

fn take_3_again(b: &mut Saude, at: f64) {
    b.on_tick(t(at + 1.5), &mut Outbox::new());
    assert_eq!((b.goal(), b.next_task()), (Some(2), Some(3)));
}

/// C (2) announces 4 at 1000 s: B, planning 2 then 3, could do 4 in 2 (20 s) + 2 -> 4 (40 s) =
/// 60 s, replacing 3.
fn announce_4() -> Message {
    Message { sender: 2, to: Recipient::All, body: Body::TaskRequest { round: 5, task: 4, offer: 1000.0 } }
}

fn offers_for_4(out: &mut Outbox) -> usize {
    count(&take(out).0, |b| matches!(b, Body::Offer { task: 4, .. }))
}

/// Step D and Sect. 4.1: the award of a defence that comes after the task left the plan
/// ([`defending_3`]; B completes 3 at 5 s and takes it again at 6.5 s). Everyone records B on 3
/// until B completes it again, so B's new commitment to 3 is promised, however B learnt of the
/// award: the ack and a copy of the broadcast at 5.5 s; or nothing, the ack assumed lost at
/// 4 + 3 = 7 s (a copy delayed to 7.2 s). To C's announce of 4 (6.6 s, again at 7.1 s) B stays
/// silent: taking 4 would replace the promised 3, so its ack could not be taken (a claim on B
/// that nobody serves).
#[test]
fn sect41_an_award_heard_after_the_task_was_done_promises_it_when_taken_again() {
    for ack_heard in [true, false] {
        let case = format!("ack heard {ack_heard}");
        let (mut b, ack, award) = defending_3();
        let mut out = Outbox::new();
        complete_3(&mut b, 5.0);
        if ack_heard {
            b.on_message(t(5.5), &ack, &mut out);
            b.on_message(t(5.5), &award, &mut out);
        }
        take_3_again(&mut b, 5.0);
        out.clear();
        for at in [6.6, 7.1] {
            if at == 7.1 {
                b.on_tick(t(7.0), &mut out);
            }
            b.on_message(t(at), &announce_4(), &mut out);
            // copies of A's award: the last one, or the delayed only one
            if ack_heard || at == 7.1 {
                b.on_message(t(at + 0.1), &award, &mut out);
            }
            assert_eq!(offers_for_4(&mut out), 0, "{case}: at {at} s B offered to replace the 3 it holds");
        }
        let c_ack = Message { sender: 2, to: Recipient::One(1), body: Body::Ack { round: 5, task: 4 } };
        b.on_message(t(8.1), &c_ack, &mut out);
        assert_eq!((b.goal(), b.next_task()), (Some(2), Some(3)), "{case}");
    }
}

/// Sect. 4.1: a defence is settled once. B ([`defending_3`]) hears A's ack at 5.5 s while 3 is
/// its current task (promised), completes 3 at 5.6 s (voiding every claim on it made before)
/// and takes it again at 7.1 s as its own choice. It then answers C's announce of 4 (7.2 s): 4
/// would replace the 3 nobody else relies on. A late copy of A's award (7.3 s) changes nothing,
/// and C's ack (8.7 s) is taken: B plans 2, then 4.
#[test]
fn sect41_a_late_copy_of_a_settled_award_leaves_a_waiting_reply_its_ack() {
    let (mut b, ack, award) = defending_3();
    let mut out = Outbox::new();
    b.on_message(t(5.5), &ack, &mut out);
    complete_3(&mut b, 5.6);
    take_3_again(&mut b, 5.6);
    out.clear();
    b.on_message(t(7.2), &announce_4(), &mut out);
    assert_eq!(offers_for_4(&mut out), 1, "B's next task 3 is its own choice");
    b.on_message(t(7.3), &award, &mut out);
    let c_ack = Message { sender: 2, to: Recipient::One(1), body: Body::Ack { round: 5, task: 4 } };
    b.on_message(t(8.7), &c_ack, &mut out);
    assert_eq!((b.goal(), b.next_task()), (Some(2), Some(4)));
}
