//! DTAG, DTAP and DTAS against hand-computed values of shared/docs/baselines.md.

use allocation::dtag::{Dtag, DtagConfig};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::ssi::{BidRule, Ssi, SsiConfig};
use allocation::{Body, Message, Outbox, Recipient, Strategy};
use scenario::time::SimTime;

const M: u64 = 1_000_000;

/// Line 0 - 1 - 2 - 3 - 4, 10 m per edge, vertex i at x = 10 i m.
fn line() -> CsrGraph {
    let e = |a| EdgeSpec { a, b: a + 1, cost_ab: 10 * M, cost_ba: 10 * M };
    CsrGraph::from_edges((0..5).map(|i| [i as f64 * 10.0, 0.0]).collect(), &[e(0), e(1), e(2), e(3)]).unwrap()
}

fn t(s: f64) -> SimTime {
    SimTime::from_secs_f64(s)
}

fn msg(sender: u32, body: Body) -> Message {
    Message { sender, to: Recipient::All, body }
}

#[test]
fn dtag_picks_the_best_weighted_vertex_and_yields_a_shared_target() {
    let mut a = Dtag::new(0, line(), 0, DtagConfig::default()).unwrap();
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    // U(v) = 1.0 * 100 - 0.75 * 10 v - 5.0 * 10 v: best is v = 1.
    assert_eq!(a.goal(), Some(1));
    let Body::Idleness(m) = out.messages[0].body else { panic!("{:?}", out.messages) };
    assert_eq!((m.next, m.values()[1], m.values()[2]), (1, 0, 100_000));
    // Robot 1 announces the same next vertex: choose again without it -> v = 2.
    let mut remote = m;
    remote.idleness_ms[3] = 5_000;
    out.clear();
    a.on_message(t(1.0), &msg(1, Body::Idleness(remote)), &mut out);
    assert_eq!(a.goal(), Some(2));
    // On arrival at 2: GII[2] = 0, others advanced; GII[3] = min(100 + dt, 5) + 9 s.
    a.on_arrived(t(10.0), 2, &mut out);
    let Body::Idleness(m) = out.messages.last().unwrap().body else { panic!() };
    assert_eq!(m.values()[2], 0);
    assert_eq!(m.values()[3], 14_000);
}

/// An SSI robot at vertex 0 that holds task 3 after out-bidding robot 1's request for it.
fn ssi_holding_3(rule: BidRule) -> (Ssi, Vec<Message>) {
    let mut s = Ssi::new(0, line(), 0, rule, SsiConfig::default()).unwrap();
    let mut out = Outbox::new();
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 1000.0 }), &mut out);
    (s, out.messages)
}

#[test]
fn dtap_bids_distance_to_centre_times_task_count() {
    let (mut s, replies) = ssi_holding_3(BidRule::Partition);
    // No tasks yet: centre = current (0), bid(3) = 30 m * 1.
    assert_eq!(replies[0].body, Body::Bid { task: 3, bid: 30.0 });
    // Tasks {3}: centre = argmin over {0, 3} of the summed cost to {3} = 3; bid(4) = 10 m * 2.
    assert_eq!(s.bid(4), 20.0);
    assert_eq!(s.bid(0), 60.0);
}

#[test]
fn dtas_bids_the_greedy_tour_through_its_tasks() {
    let mut fresh = Ssi::new(0, line(), 0, BidRule::Tour, SsiConfig::default()).unwrap();
    // set {2}, no next: start at 2, tour back to current 0 -> 20 m.
    assert_eq!(fresh.bid(2), 20.0);
    let (mut s, replies) = ssi_holding_3(BidRule::Tour);
    assert_eq!(replies[0].body, Body::Bid { task: 3, bid: 30.0 });
    // set {3, 1}: U(0, n) = GII - 2 * hops * N = 10 - 10 hops: start at 1, then 3 (20 m), back to 0 (30 m).
    assert_eq!(s.bid(1), 50.0);
}

#[test]
fn ssi_auction_round_the_lowest_bid_wins() {
    let mut s = Ssi::new(0, line(), 0, BidRule::Partition, SsiConfig::default()).unwrap();
    let mut out = Outbox::new();
    s.start(t(0.0), &mut out);
    // First choice from vertex 0: argmax of U = 10 - 10 hops -> 1, requested with bid 10 m.
    assert_eq!(out.messages[0].body, Body::BidRequest { task: 1, bid: 10.0 });
    out.clear();
    // DTAP waits min(3 s, 1 + 0.1 * |tasks|) with the candidate counted: 1.1 s.
    s.on_tick(t(1.05), &mut out);
    assert_eq!(s.goal(), None);
    s.on_tick(t(1.1), &mut out);
    assert_eq!(s.goal(), Some(1));
    // It now plans next_next from 1: vertex 2.
    let req = out.messages.iter().find_map(|m| match m.body {
        Body::BidRequest { task, .. } => Some(task),
        _ => None,
    });
    assert_eq!(req, Some(2));
    // Robot 1 bids lower for 2: at the deadline the robot moves on to the next candidate.
    out.clear();
    s.on_message(t(1.2), &msg(1, Body::Bid { task: 2, bid: 0.5 }), &mut out);
    // Tasks {1, 2}: this wait is 1.2 s.
    s.on_tick(t(2.3), &mut out);
    let req = out.messages.iter().find_map(|m| match m.body {
        Body::BidRequest { task, .. } => Some(task),
        _ => None,
    });
    assert_eq!(req, Some(3));
    // A target reached by anyone clears its bid: a request for 2 at any price is now ours
    // again, at our own bid. Tasks {1, 3}, centre 1 (tie with 3, lowest first): 10 m * 3.
    s.on_message(t(2.4), &msg(1, Body::TargetReached { vertex: 2 }), &mut out);
    out.clear();
    s.on_message(t(2.5), &msg(1, Body::BidRequest { task: 2, bid: 1000.0 }), &mut out);
    assert_eq!(out.messages[0].body, Body::Bid { task: 2, bid: 30.0 });
}

#[test]
fn interference_reports_cancels_the_goal_waits_three_seconds_and_resumes() {
    let mut a = Dtag::new(0, line(), 0, DtagConfig::default()).unwrap();
    let mut s = Ssi::new(1, line(), 4, BidRule::Tour, SsiConfig::default()).unwrap();
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    let (ga, gs) = (a.goal(), s.goal());
    assert!(ga.is_some() && gs.is_some());
    for robot in [&mut a as &mut dyn Strategy, &mut s] {
        out.clear();
        robot.on_interference(t(10.0), &mut out);
        assert!(out.messages.iter().any(|m| m.body == Body::Interference));
        assert_eq!(robot.goal(), None);
        robot.on_tick(t(12.9), &mut out);
        assert_eq!(robot.goal(), None);
        robot.on_tick(t(13.0), &mut out);
    }
    assert_eq!((a.goal(), s.goal()), (ga, gs));
}
