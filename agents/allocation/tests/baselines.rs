//! DTAG, DTAP and DTAS against hand-computed values of docs/baselines.md: whole rounds
//! of each method on a line (the single rules are in tests/conformance/baselines.rs).

use allocation::dtag::{Dtag, DtagConfig};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::sim::{self, RobotSpec, SimConfig};
use allocation::ssi::{BidRule, Ssi, SsiConfig};
use allocation::{Body, Message, Method, Outbox, Recipient, Strategy};
use scenario::time::{SimDuration, SimTime};

const M: u64 = 1_000_000;

/// Line 0 - 1 - 2 - 3 - 4, 10 m per edge, vertex i at x = 10 i m (file units: metres).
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

fn idleness(out: &Outbox) -> allocation::message::Idleness {
    out.messages
        .iter()
        .rev()
        .find_map(|m| match &m.body {
            Body::Idleness(i) => Some(i.clone()),
            _ => None,
        })
        .expect("an idleness broadcast")
}

fn requested(out: &Outbox) -> Option<(u32, f64)> {
    out.messages.iter().find_map(|m| match m.body {
        Body::BidRequest { task, bid } => Some((task, bid)),
        _ => None,
    })
}

#[test]
fn dtag_goes_to_the_best_weighted_vertex_and_zeroes_what_it_visits() {
    let mut a = Dtag::new(0, line(), 0, DtagConfig::default());
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    // U(v) = 100 - 0.75 * 10 v - 5.0 * 10 v: best is v = 1. The start vertex is reported
    // reached and zeroed, the next vertex is sent as 0.
    assert_eq!(a.goal(), Some(1));
    assert_eq!(out.messages[0].body, Body::TargetReached { vertex: 0 });
    let m = idleness(&out);
    assert_eq!((m.next, m.values()[0], m.values()[1], m.values()[2]), (1, 0, 0, 100_000));
    // Arrival at 1 at t = 10: GII[1] = 0, the others + 10 s; from 1: U(0) = 10 - 7.5 - 0 and
    // U(2) = 110 - 7.5 - 5 * 20 tie at 2.5: the lowest index, 0, wins.
    out.clear();
    a.on_arrived(t(10.0), 1, &mut out);
    assert_eq!(a.goal(), Some(0));
    assert_eq!(out.messages[0].body, Body::TargetReached { vertex: 1 });
    let m = idleness(&out);
    assert_eq!((m.next, m.values()[0], m.values()[1], m.values()[2]), (0, 0, 0, 110_000));
}

#[test]
fn dtap_auction_round_on_a_line() {
    let mut s = Ssi::new(0, line(), 0, BidRule::Partition, SsiConfig::default());
    let mut out = Outbox::new();
    s.start(t(0.0), &mut out);
    // GII = 2N = 10; U(0, v) = 10 - 2 * hops * 5: candidate 1, bid = cost to the centre (0).
    assert_eq!(requested(&out), Some((1, 10.0)));
    out.clear();
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
    // Won: tasks {1}, centre 1. From 1 the next candidate is 2: cost 10 to the centre * 2.
    assert_eq!(s.center(), 1);
    assert_eq!(requested(&out), Some((2, 20.0)));
    // Robot 1 bids lower for 2: at the deadline (1 + 0.1 * 1 s) the next candidate is asked.
    out.clear();
    s.on_message(t(1.2), &msg(1, Body::Bid { task: 2, bid: 0.5 }), &mut out);
    s.on_tick(t(2.1), &mut out);
    // From 1, with {0, 1, 2} excluded: U(1, 3) = 11 - 20 beats U(1, 4) = 11 - 30. Tasks {1}
    // (2 went to robot 1), centre 1: bid 20 * 2.
    assert_eq!(requested(&out), Some((3, 40.0)));
}

#[test]
fn dtas_auction_round_on_a_line() {
    let mut s = Ssi::new(0, line(), 0, BidRule::Tour, SsiConfig::default());
    let mut out = Outbox::new();
    s.start(t(0.0), &mut out);
    // No next: the tour is 0 -> 1 -> 0, 20 m.
    assert_eq!(requested(&out), Some((1, 20.0)));
    out.clear();
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
    // Next 1, tasks {1}: tour 0 -> 1 (first leg) -> 2 -> back to 0 = 10 + 10 + 20.
    assert_eq!(requested(&out), Some((2, 40.0)));
    out.clear();
    s.on_tick(t(2.0), &mut out);
    // Won 2 as next_next: a request for 2 is now answered with 0.
    s.on_message(t(2.5), &msg(1, Body::BidRequest { task: 2, bid: 7.0 }), &mut out);
    assert!(out.messages.iter().any(|m| m.body == Body::Bid { task: 2, bid: 0.0 }), "{:?}", out.messages);
}

#[test]
fn baselines_patrol_the_whole_line_in_the_simulation() {
    let g = line();
    for method in [Method::Dtag, Method::Dtap, Method::Dtas] {
        // Different speeds: with mirror-image robots DTAG's collision rule makes both drop the
        // middle vertex every time (both re-choose on hearing the other's equal next).
        let robots = vec![
            RobotSpec { velocity: 1.0, mass: 0.1, start: 0 },
            RobotSpec { velocity: 0.7, mass: 0.1, start: 4 },
        ];
        let mut cfg = SimConfig::new(method, robots, 3);
        cfg.duration = SimDuration::from_secs(600);
        let r = sim::run(&g, &cfg).unwrap();
        assert!(r.monitor.never_visited().is_empty(), "{method}: {:?}", r.monitor.never_visited());
        assert!(r.monitor.visits().len() > 20, "{method}: {} visits", r.monitor.visits().len());
    }
}
