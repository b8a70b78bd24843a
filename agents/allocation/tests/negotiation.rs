//! SAUDE negotiation scenarios driven message by message, and whole runs checking that no
//! target is left unserved.

mod common;

use allocation::capability::{self, CapabilityModel};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::message::{Outcome, TaskComplete};
use allocation::ontology::{PATROLLING_OWL, parse_task};
use allocation::saude::{Saude, SaudeConfig};
use allocation::{Body, Message, Outbox, ProtocolEvent, Recipient, Strategy};
use scenario::time::SimTime;

const M: u64 = 1_000_000; // one metre in cost units

/// Line 0 - 1 - 2 - 3 - 4, 10 m per edge.
fn line() -> CsrGraph {
    let e = |a| EdgeSpec { a, b: a + 1, cost_ab: 10 * M, cost_ba: 10 * M };
    CsrGraph::from_edges((0..5).map(|i| [i as f64 * 10.0, 0.0]).collect(), &[e(0), e(1), e(2), e(3)]).unwrap()
}

fn agent(id: u32, start: u32, velocity: f64, mass: f64) -> Saude {
    let task = parse_task(PATROLLING_OWL, "patrolling.owl", "Patrolling").unwrap();
    let score = capability::score(&task, &CapabilityModel::virtual_robot(velocity, mass));
    // Three agents: the third (id 2) only tells everyone that all targets but 2 were just served.
    Saude::new(id, 3, line(), start, velocity, score, SaudeConfig::default())
}

fn served_except(task: u32, now: SimTime) -> Vec<Message> {
    (0..5)
        .filter(|&v| v != task)
        .map(|v| Message {
            sender: 2,
            to: Recipient::All,
            body: Body::TaskComplete(TaskComplete {
                task: v,
                visited_at: now,
                waiting_s: 0.0,
                arcs: Default::default(),
            }),
        })
        .collect()
}

fn t(s: f64) -> SimTime {
    SimTime::from_secs_f64(s)
}

fn take(out: &mut Outbox) -> (Vec<Message>, Vec<ProtocolEvent>) {
    let r = (out.messages.clone(), out.events.clone());
    out.clear();
    r
}

fn inform(a: &mut Saude, msgs: &[Message], now: SimTime) {
    let mut out = Outbox::new();
    for m in msgs {
        a.on_message(now, m, &mut out);
    }
}

/// A and B stand 20 m from target 2 (A at 0, B at 4), same speed; only the mass differs.
fn contest(a_mass: f64, b_mass: f64) -> (Saude, Saude, Vec<Message>) {
    let mut a = agent(0, 0, 0.4, a_mass);
    let mut b = agent(1, 4, 0.4, b_mass);
    let served = served_except(2, t(0.0));
    inform(&mut a, &served, t(0.0));
    inform(&mut b, &served, t(0.0));
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    let (msgs, events) = take(&mut out);
    assert!(events.contains(&ProtocolEvent::NegotiationStarted { task: 2 }), "{events:?}");
    (a, b, msgs)
}

#[test]
fn the_more_capable_robot_wins_a_contested_task() {
    let (mut a, mut b, announce) = contest(0.20, 0.01);
    let Body::TaskRequest { offer: a_offer, .. } = announce[0].body else { panic!("{announce:?}") };
    // Eq. 4 by hand: A: sigma_n 40 % / sigma_p 40 % = 1.0 unit of 1 m (2.5 s at 0.4 m/s), plus
    // 20 m / 0.4 m/s = 50 s.
    assert!((a_offer - 52.5).abs() < 1e-9, "{a_offer}");
    let mut out = Outbox::new();
    b.on_message(t(0.1), &announce[0], &mut out);
    let (reply, _) = take(&mut out);
    let Body::Offer { offer: b_offer, .. } = reply[0].body else { panic!("{reply:?}") };
    assert!((b_offer - 50.125).abs() < 1e-9, "{b_offer}"); // 2 % / 40 % = 0.05 x 2.5 s, + 50 s
    a.on_message(t(0.2), &reply[0], &mut out);
    a.on_tick(t(2.0), &mut out);
    let (msgs, events) = take(&mut out);
    assert!(
        events.contains(&ProtocolEvent::NegotiationDecided {
            task: 2,
            outcome: Outcome::Awarded { winner: 1 }
        })
    );
    let ack = msgs.iter().find(|m| matches!(m.body, Body::Ack { task: 2, .. })).expect("ack sent");
    assert_eq!(ack.to, Recipient::One(1));
    b.on_message(t(2.1), ack, &mut out);
    assert_eq!(b.goal(), Some(2));
    assert_ne!(a.goal(), Some(2));
}

#[test]
fn a_less_capable_robot_does_not_answer_and_the_announcer_keeps_the_task() {
    let (mut a, mut b, announce) = contest(0.01, 0.20);
    let mut out = Outbox::new();
    b.on_message(t(0.1), &announce[0], &mut out);
    assert!(out.messages.is_empty(), "B is worse and must stay silent: {:?}", out.messages);
    a.on_tick(t(2.0), &mut out);
    let (_, events) = take(&mut out);
    assert!(events.contains(&ProtocolEvent::NegotiationDecided { task: 2, outcome: Outcome::SelfAllocated }));
    assert_eq!(a.goal(), Some(2));
}

#[test]
fn an_unreachable_announcer_leads_to_self_allocation() {
    let (_a, mut b, announce) = contest(0.20, 0.01);
    let mut out = Outbox::new();
    b.on_message(t(0.1), &announce[0], &mut out);
    assert!(matches!(out.messages[0].body, Body::Offer { .. }));
    out.clear();
    // The announcer never answers (its ack and "not you" are lost).
    b.on_tick(t(1.0), &mut out);
    assert_eq!(b.goal(), None, "still waiting for the ack");
    b.on_tick(t(3.2), &mut out);
    let (_, events) = take(&mut out);
    assert!(
        events.contains(&ProtocolEvent::SelfAllocatedAfterLostAck { task: 2, announcer: 0 }),
        "{events:?}"
    );
    assert_eq!(b.goal(), Some(2));
}

#[test]
fn an_announcer_nobody_hears_takes_the_task_itself() {
    let (mut a, _b, _announce) = contest(0.20, 0.01);
    let mut out = Outbox::new();
    a.on_tick(t(0.5), &mut out);
    let (msgs, events) = take(&mut out);
    assert!(msgs.iter().any(|m| matches!(m.body, Body::TaskRequest { task: 2, .. })), "announce repeated");
    assert!(events.iter().any(|e| matches!(e, ProtocolEvent::Retransmission { .. })));
    a.on_tick(t(1.6), &mut out);
    let (_, events) = take(&mut out);
    assert!(events.contains(&ProtocolEvent::NegotiationDecided { task: 2, outcome: Outcome::SelfAllocated }));
    assert_eq!(a.goal(), Some(2));
}

#[test]
fn completion_carries_the_observed_costs_and_others_adopt_them() {
    let (mut a, mut b, _) = contest(0.01, 0.20);
    let mut out = Outbox::new();
    a.on_tick(t(2.0), &mut out);
    assert_eq!(a.goal(), Some(2));
    // A drives 0 -> 1 -> 2 and finds 1 -> 2 twice as long as the map says.
    a.on_arc_observed(allocation::ArcObservation { from: 0, to: 1, length: 10 * M });
    a.on_position(allocation::Position::at(1));
    a.on_arc_observed(allocation::ArcObservation { from: 1, to: 2, length: 20 * M });
    a.on_position(allocation::Position::at(2));
    out.clear();
    a.on_arrived(t(60.0), 2, &mut out);
    let tc = out.messages.iter().find_map(|m| match &m.body {
        Body::TaskComplete(tc) => Some((m.clone(), tc.clone())),
        _ => None,
    });
    let (msg, tc) = tc.expect("task complete broadcast");
    assert_eq!(tc.task, 2);
    let arc12 = a.graph().arc_between(1, 2).unwrap();
    let u = tc.arcs().iter().find(|u| u.arc == arc12).expect("arc 1->2 reported");
    // Fig. 5 / Eq. 3: L(10 m, 20 m) -> 0.1 * 10 + 0.9 * 20 = 19 m.
    assert_eq!((u.a, u.b, u.last, u.phi), (10 * M, 20 * M, 20 * M, 19 * M));
    assert_eq!(a.graph().cost(arc12), 19 * M);
    b.on_message(t(60.1), &msg, &mut out);
    assert_eq!(b.graph().cost(arc12), 19 * M);
    assert_eq!(b.costs().belief(arc12), a.costs().belief(arc12));
}

#[test]
fn observations_after_an_interruption_are_discarded() {
    let (mut a, _b, _) = contest(0.01, 0.20);
    let mut out = Outbox::new();
    a.on_tick(t(2.0), &mut out);
    assert_eq!(a.goal(), Some(2));
    a.on_interrupted(t(3.0), &mut out);
    assert!(out.events.iter().any(|e| matches!(e, ProtocolEvent::Interrupted { task: 2 })));
    // Let it pick and reach some other task; the arcs it drove must not be learned.
    for s in 4..40 {
        a.on_tick(t(s as f64), &mut out);
    }
    let goal = a.goal().expect("a new task after the interruption");
    let before = a.graph().costs().to_vec();
    a.on_arc_observed(allocation::ArcObservation { from: 0, to: 1, length: 50 * M });
    a.on_position(allocation::Position::at(1));
    out.clear();
    a.on_arrived(t(100.0), goal, &mut out);
    assert_eq!(a.graph().costs(), before.as_slice());
    let tc = out.messages.iter().find_map(|m| match &m.body {
        Body::TaskComplete(tc) => Some(tc),
        _ => None,
    });
    assert_eq!(tc.expect("completion still announced").arcs().len(), 0);
}

#[test]
fn a_blocked_arc_reported_before_an_interruption_changes_the_route_but_is_not_broadcast() {
    // Square 0 - 1 - 3 and 0 - 2 - 3 (10 m edges) plus a pendant 4 off 3, so two routes to 3.
    let e = |a, b| EdgeSpec { a, b, cost_ab: 10 * M, cost_ba: 10 * M };
    let g = CsrGraph::from_edges(vec![[0.0; 2]; 5], &[e(0, 1), e(1, 3), e(0, 2), e(2, 3), e(3, 4)]).unwrap();
    let task = parse_task(PATROLLING_OWL, "patrolling.owl", "Patrolling").unwrap();
    let score = capability::score(&task, &CapabilityModel::virtual_robot(0.4, 0.1));
    let mut a = Saude::new(0, 1, g, 0, 0.4, score, SaudeConfig::default());
    let mut out = Outbox::new();
    // Single agent: decisions are immediate. Serve everything but 3 so 3 is the best task.
    for v in [0, 1, 2, 4] {
        let m = Message {
            sender: 9,
            to: Recipient::All,
            body: Body::TaskComplete(TaskComplete {
                task: v,
                visited_at: t(0.0),
                waiting_s: 0.0,
                arcs: Default::default(),
            }),
        };
        a.on_message(t(0.0), &m, &mut out);
    }
    a.start(t(0.0), &mut out);
    assert_eq!(a.goal(), Some(3));
    assert_eq!(a.path_next_hop(0, 3), Some(1), "ties toward the lowest index");
    // Driving 0 -> 1, then 1 -> 3 turns out blocked (reported as a very long arc).
    a.on_arc_observed(allocation::ArcObservation { from: 0, to: 1, length: 10 * M });
    a.on_position(allocation::Position::at(1));
    a.on_arc_observed(allocation::ArcObservation { from: 1, to: 3, length: 1_000 * M });
    a.on_interrupted(t(30.0), &mut out);
    let arc13 = a.graph().arc_between(1, 3).unwrap();
    assert!(a.graph().cost(arc13) > 500 * M, "learned locally");
    // The next completion after the interruption carries no arcs.
    out.clear();
    if let Some(goal) = a.goal() {
        a.on_arrived(t(60.0), goal, &mut out);
        let tc = out.messages.iter().find_map(|m| match &m.body {
            Body::TaskComplete(tc) => Some(tc),
            _ => None,
        });
        assert_eq!(tc.expect("completion").arcs().len(), 0);
    }
    // Going to 3 again now avoids 1 -> 3: from 1 the route backs off through 0 and 2.
    for s in 61..200 {
        a.on_tick(t(s as f64), &mut out);
        if a.goal() == Some(3) {
            break;
        }
        if let Some(g) = a.goal() {
            a.on_arrived(t(s as f64 + 0.5), g, &mut out);
        }
    }
    assert_eq!(a.goal(), Some(3));
    assert_eq!(a.path_next_hop(1, 3), Some(0));
}

/// Capability term off, 0.5 m/s: an offer is the travel time (10 m = 20 s).
fn plain(id: u32, start: u32) -> Saude {
    let cfg = SaudeConfig { capability_weight_m: 0.0, ..SaudeConfig::default() };
    Saude::new(
        id,
        3,
        line(),
        start,
        0.5,
        allocation::capability::CapabilityScore { sigma_p: 100.0, sigma_n: 0.0 },
        cfg,
    )
}

fn announce(sender: u32, round: u32, task: u32, offer: f64) -> Message {
    Message { sender, to: Recipient::All, body: Body::TaskRequest { round, task, offer } }
}

fn offers(out: &mut Outbox) -> Vec<Body> {
    let (msgs, _) = take(out);
    msgs.into_iter().map(|m| m.body).filter(|b| matches!(b, Body::Offer { .. })).collect()
}

/// B (1) at 0, targets 1, 2 and 4 unserved: it plans 1 (20 s), then 2 (from 1, 20 s), both its
/// own choice; 4 is left.
fn full_plan() -> Saude {
    let mut b = plain(1, 0);
    let served: Vec<Message> = served_except(1, t(0.0))
        .into_iter()
        .filter(|m| !matches!(&m.body, Body::TaskComplete(tc) if tc.task == 2 || tc.task == 4))
        .collect();
    inform(&mut b, &served, t(0.0));
    let mut out = Outbox::new();
    b.start(t(0.0), &mut out);
    b.on_tick(t(1.5), &mut out);
    b.on_tick(t(3.0), &mut out);
    assert_eq!((b.goal(), b.next_task()), (Some(1), Some(2)));
    b
}

#[test]
fn a_reply_that_would_replace_the_next_task_leaves_that_task_alone_until_decided() {
    let mut b = full_plan();
    let mut out = Outbox::new();
    // A announces 4 at 1000 s: B offers 0 -> 1 -> 4 = 20 + 60 = 80 s (it would replace 2).
    b.on_message(t(4.0), &announce(0, 5, 4, 1000.0), &mut out);
    assert_eq!(offers(&mut out), vec![Body::Offer { round: 5, task: 4, offer: 80.0 }]);
    // C announces 2 at 1000 s: B neither defends it (40 s) nor gives it up.
    b.on_message(t(4.1), &announce(2, 9, 2, 1000.0), &mut out);
    let (msgs, events) = take(&mut out);
    assert!(msgs.is_empty() && events.is_empty(), "{msgs:?} {events:?}");
    assert_eq!(b.next_task(), Some(2));
    // A's ack: 4 replaces 2.
    b.on_message(
        t(5.6),
        &Message { sender: 0, to: Recipient::One(1), body: Body::Ack { round: 5, task: 4 } },
        &mut out,
    );
    assert_eq!(b.next_task(), Some(4));
}

#[test]
fn a_next_task_being_defended_is_not_offered_away_and_stays_once_won() {
    let mut b = full_plan();
    let mut out = Outbox::new();
    // C announces 2 (B's next) at 1000 s: B defends it with 0 -> 1 -> 2 = 40 s.
    b.on_message(t(4.0), &announce(2, 9, 2, 1000.0), &mut out);
    assert_eq!(offers(&mut out), vec![Body::Offer { round: 9, task: 2, offer: 40.0 }]);
    // Meanwhile A announces 4: winning it would replace the task B is defending.
    b.on_message(t(4.1), &announce(0, 5, 4, 1000.0), &mut out);
    assert_eq!(offers(&mut out), vec![]);
    // C acknowledges B for 2: everyone heard B holds it, so it is never replaced.
    b.on_message(
        t(5.6),
        &Message { sender: 2, to: Recipient::One(1), body: Body::Ack { round: 9, task: 2 } },
        &mut out,
    );
    out.clear();
    b.on_message(t(6.0), &announce(0, 6, 4, 1000.0), &mut out);
    assert_eq!(offers(&mut out), vec![]);
    assert_eq!(b.next_task(), Some(2));
}

#[test]
fn crossing_awards_compare_the_offers_their_announcers_saw() {
    // B at 3 holds 4, won by its own negotiation at 3 -> 4 = 20 s.
    let mut b = plain(1, 3);
    inform(&mut b, &served_except(4, t(0.0)), t(0.0));
    let mut out = Outbox::new();
    b.start(t(0.0), &mut out);
    b.on_tick(t(1.5), &mut out);
    assert_eq!(b.goal(), Some(4));
    // Driving, 5 m left: C announces 4 at 50 s and B defends it with 10 s.
    b.on_position(allocation::Position { last: 3, toward: Some((4, 5 * M)) });
    out.clear();
    b.on_message(t(5.0), &announce(2, 9, 4, 50.0), &mut out);
    assert_eq!(offers(&mut out), vec![Body::Offer { round: 9, task: 4, offer: 10.0 }]);
    // Another announcer's award names agent 0 at 15 s: B's 10 s (not its first 20 s) is better.
    let award = Body::NotYou { round: 4, task: 4, winner: 0, winner_offer: 15.0 };
    b.on_message(t(5.5), &Message { sender: 2, to: Recipient::All, body: award }, &mut out);
    assert_eq!(b.goal(), Some(4), "{:?}", out.events);
}

/// No claim is orphaned for long: in the in-process simulation (Cumberland, walls moved every
/// 10 min) every target is visited within 30 minutes by 2, 4 and 6 robots, 20 seeds each,
/// without faults, with 30 % loss and 200 ms latency, and with 10 % loss and 1 s latency.
#[test]
fn no_target_is_left_unvisited_with_or_without_message_faults() {
    use allocation::sim::{self, Dynamics, SimConfig};
    use scenario::faults::FaultConfig;
    use scenario::time::SimDuration;
    let g = common::load_map("cumberland");
    let mut starved = Vec::new();
    for fault in [None, Some((0.3, "200ms:100ms")), Some((0.1, "1s:500ms"))] {
        for n in [2, 4, 6] {
            for seed in 1..=20 {
                let mut cfg =
                    SimConfig::new(allocation::Method::Saude, sim::paper_virtual_team(&g, n).unwrap(), seed);
                cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
                if let Some((p, latency)) = fault {
                    cfg.faults =
                        FaultConfig::from_options(Some(p), None, Some(latency)).unwrap().validate().unwrap();
                }
                let never = sim::run(&g, &cfg).unwrap().monitor.never_visited();
                if !never.is_empty() {
                    starved.push((fault, n, seed, never));
                }
            }
        }
    }
    assert!(starved.is_empty(), "(faults, robots, seed, never visited): {starved:?}");
}
