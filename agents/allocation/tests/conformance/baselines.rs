//! DTAG, DTAP and DTAS conformance (docs/baselines.md), and rules shared by every method.
//!
//! Each test is named after the reference's rule and works its expected value out by hand on
//! a tiny graph in its comments. Unless a test says otherwise, edges are 10 m and the `.graph`
//! cost unit is the metre, so path costs read as metres.

use std::cell::RefCell;
use std::rc::Rc;

use allocation::dtag::{Dtag, DtagConfig};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::message::Idleness;
use allocation::sim::{self, RobotSpec, SimConfig};
use allocation::ssi::{BidRule, Ssi, SsiConfig};
use allocation::{
    AgentSetup, ArcObservation, Body, GoalUpdate, Message, Method, Outbox, Position, Recipient, Strategy,
};
use scenario::time::{SimDuration, SimTime};

const M: u64 = 1_000_000;

/// Line 0 - 1 - ... - (n-1), 10 m per edge, vertex i at x = 10 i m, `unit_m` metres per
/// `.graph` cost unit.
fn line(n: u32, unit_m: f64) -> CsrGraph {
    let edges: Vec<EdgeSpec> =
        (0..n - 1).map(|a| EdgeSpec { a, b: a + 1, cost_ab: 10 * M, cost_ba: 10 * M }).collect();
    CsrGraph::from_edges((0..n).map(|i| [i as f64 * 10.0, 0.0]).collect(), &edges)
        .unwrap()
        .with_metres_per_cost_unit(unit_m)
}

fn t(s: f64) -> SimTime {
    SimTime::from_secs_f64(s)
}

fn msg(sender: u32, body: Body) -> Message {
    Message { sender, to: Recipient::All, body }
}

fn dtap(g: CsrGraph, start: u32) -> Ssi {
    Ssi::new(0, g, start, BidRule::Partition, SsiConfig::default())
}

fn dtas(g: CsrGraph, start: u32) -> Ssi {
    Ssi::new(0, g, start, BidRule::Tour, SsiConfig::default())
}

fn requests(out: &Outbox) -> Vec<(u32, f64)> {
    out.messages
        .iter()
        .filter_map(|m| match m.body {
            Body::BidRequest { task, bid } => Some((task, bid)),
            _ => None,
        })
        .collect()
}

fn bids(out: &Outbox) -> Vec<(u32, f64)> {
    out.messages
        .iter()
        .filter_map(|m| match m.body {
            Body::Bid { task, bid } => Some((task, bid)),
            _ => None,
        })
        .collect()
}

/// An idleness broadcast from another robot: `values` in seconds.
fn idleness(next: u32, values: &[f64]) -> Body {
    Body::Idleness(Idleness { next, idleness_ms: values.iter().map(|v| (v * 1e3) as u32).collect() })
}

#[test]
fn ssi_bids_persist_after_target_reached() {
    // Robot 1 asks for 3 at 1000; ours is 30 (cost to the centre 0, times 1): we hold 3.
    let mut s = dtap(line(5, 1.0), 0);
    let mut out = Outbox::new();
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 1000.0 }), &mut out);
    assert_eq!(bids(&out), vec![(3, 30.0)]);
    // Someone reports 3 reached: the table is the standing partition, 3 stays ours.
    s.on_message(t(5.0), &msg(1, Body::TargetReached { vertex: 3 }), &mut out);
    assert_eq!(s.standing_bid(3), (30.0, Some(0)));
    assert_eq!(s.tasks().collect::<Vec<_>>(), vec![3]);

    // Our own arrival does not clear our next target's bid either: the first choice takes 1
    // at bid 10 (cost 10 to the centre 0), we win it at t = 1 and reach it at 1.5.
    let mut s = dtap(line(5, 1.0), 0);
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
    s.on_arrived(t(1.5), 1, &mut out);
    assert_eq!(s.standing_bid(1), (10.0, Some(0)));
    assert!(s.tasks().any(|v| v == 1));
}

#[test]
fn ssi_announcer_forces_its_own_bid() {
    // Robot 1 holds 1 at bid 1. Our first choice from 0 is 1 (U(0, 1) = 10 - 2 * 1 * 5 = 0 is
    // the best), bid 10 (cost to the centre 0): written over robot 1's lower bid.
    let mut s = dtap(line(5, 1.0), 0);
    let mut out = Outbox::new();
    s.on_message(t(0.0), &msg(1, Body::Bid { task: 1, bid: 1.0 }), &mut out);
    s.start(t(0.0), &mut out);
    assert_eq!(requests(&out), vec![(1, 10.0)]);
    assert_eq!(s.standing_bid(1), (10.0, Some(0)));
    // The forced bid joins the task set at the next update (any bid heard), not before.
    assert_eq!(s.tasks().count(), 0);
    s.on_message(t(0.2), &msg(2, Body::Bid { task: 4, bid: 100.0 }), &mut out);
    assert_eq!(s.tasks().collect::<Vec<_>>(), vec![1]);
}

#[test]
fn ssi_lowest_bid_wins_by_the_hysteresis_margin() {
    // Hysteresis 0.5: a bid b replaces the standing one v only if v >= 1.5 b.
    let cfg = SsiConfig { hysteresis: 0.5, ..SsiConfig::default() };
    let mut s = Ssi::new(0, line(5, 1.0), 0, BidRule::Partition, cfg);
    let mut out = Outbox::new();
    // Robot 1 asks for 3 at 30 (inf >= 45: taken); ours is 30 too, 30 < 45: no reply.
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 30.0 }), &mut out);
    assert_eq!(s.standing_bid(3), (30.0, Some(1)));
    assert!(bids(&out).is_empty());
    // 30 >= 1.5 * 19 = 28.5: robot 2 takes it; 19 < 1.5 * 13 = 19.5: robot 1 does not;
    // 19 >= 1.5 * 12 = 18: it does.
    s.on_message(t(0.1), &msg(2, Body::Bid { task: 3, bid: 19.0 }), &mut out);
    assert_eq!(s.standing_bid(3), (19.0, Some(2)));
    s.on_message(t(0.2), &msg(1, Body::Bid { task: 3, bid: 13.0 }), &mut out);
    assert_eq!(s.standing_bid(3), (19.0, Some(2)));
    s.on_message(t(0.3), &msg(1, Body::Bid { task: 3, bid: 12.0 }), &mut out);
    assert_eq!(s.standing_bid(3), (12.0, Some(1)));
    // Without hysteresis an equal bid wins (the later report): ours, 30, against 30.
    let mut s = dtap(line(5, 1.0), 0);
    out.clear();
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 30.0 }), &mut out);
    assert_eq!(bids(&out), vec![(3, 30.0)]);
}

#[test]
fn dtas_bid_counts_the_first_leg() {
    let mut s = dtas(line(5, 1.0), 0);
    let mut out = Outbox::new();
    // No next yet: the tour starts with the leg to its best member: 0 -> 1 -> 0 = 20.
    s.start(t(0.0), &mut out);
    assert_eq!(requests(&out), vec![(1, 20.0)]);
    // Won at t = 1 (next = 1, tasks {1}); GII = 2N + 1 = 11 but GII[0] = 0. From 1, {0, 1}
    // excluded: U(1, 2) = 11 - 10 is the best. Tour: current 0 -> next 1 (10), 1 -> 2 (10),
    // back 2 -> 0 (20) = 40.
    out.clear();
    s.on_tick(t(1.0), &mut out);
    assert_eq!(requests(&out), vec![(2, 40.0)]);
}

#[test]
fn dtas_bid_leaves_next_out_of_the_tour_set() {
    // Square 0 (0, 0) - 1 (10, 0) - 2 (10, 10) - 3 (0, 10) - 0, 10 m sides; N = 4, GII = 8.
    let e = |a, b| EdgeSpec { a, b, cost_ab: 10 * M, cost_ba: 10 * M };
    let g = CsrGraph::from_edges(
        vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
        &[e(0, 1), e(1, 2), e(2, 3), e(0, 3)],
    )
    .unwrap();
    let mut s = dtas(g, 0);
    let mut out = Outbox::new();
    // t = 0: U(0, 1) = U(0, 3) = 8 - 8: 1 (lowest). t = 1: won, next = 1; from 1 the candidate
    // is 2 (U(1, 2) = 9 - 8), forced: tasks will be {1, 2}.
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
    // t = 10: robot 1 says 1 was just visited: GII = [9, 0, 18, 18].
    s.on_message(t(10.0), &msg(1, idleness(5, &[1e6, 0.0, 1e6, 1e6])), &mut out);
    // Robot 2 asks for 3. Set {1, 2} u {3} without next 1 = {2, 3}. Tour: 0 -> 1 (10); from
    // 1: U(1, 2) = 18 - 8 beats U(1, 3) = 18 - 16: 2 (10); 3 (10); back 3 -> 0 (10) = 40.
    // Were 1 left in the set (U(1, 1) = 0), the tour would come back to it: 60.
    out.clear();
    s.on_message(t(10.0), &msg(2, Body::BidRequest { task: 3, bid: 1000.0 }), &mut out);
    assert_eq!(bids(&out), vec![(3, 40.0)]);
}

#[test]
fn dtag_weighs_path_cost_in_graph_units() {
    // 0 (0, 0) -10 m- 1 (10, 0) -20 m- 2 (0, 5): 2 is near the origin but 30 m away by path.
    let g = |unit_m| {
        let e = |a, b, m: u64| EdgeSpec { a, b, cost_ab: m * M, cost_ba: m * M };
        CsrGraph::from_edges(vec![[0.0, 0.0], [10.0, 0.0], [0.0, 5.0]], &[e(0, 1, 10), e(1, 2, 20)])
            .unwrap()
            .with_metres_per_cost_unit(unit_m)
    };
    // 0.1 m per unit: U(1) = 100 - 0.75 * 100 - 5 * 10 = -25, U(2) = 100 - 0.75 * 300 - 5 * 5
    // = -150: go to 1.
    let mut a = Dtag::new(0, g(0.1), 0, DtagConfig::default());
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!(a.utility(1), -25.0);
    assert_eq!(a.goal(), Some(1));
    // Metres as the unit: U(1) = 100 - 7.5 - 50 = 42.5 < U(2) = 100 - 22.5 - 25 = 52.5.
    let mut a = Dtag::new(0, g(1.0), 0, DtagConfig::default());
    a.start(t(0.0), &mut out);
    assert_eq!(a.goal(), Some(2));
}

#[test]
fn ssi_bids_are_path_costs_in_graph_units() {
    // 0.1 m per unit: each 10 m edge costs 100. Robot 1 asks for 3.
    let ask = msg(1, Body::BidRequest { task: 3, bid: 1e6 });
    let mut out = Outbox::new();
    // DTAP: cost 3 -> centre 0 = 300, times (0 + 1).
    let mut s = dtap(line(5, 0.1), 0);
    s.on_message(t(0.0), &ask, &mut out);
    assert_eq!(bids(&out), vec![(3, 300.0)]);
    // DTAS: tour 0 -> 3 -> 0 = 600.
    let mut s = dtas(line(5, 0.1), 0);
    out.clear();
    s.on_message(t(0.0), &ask, &mut out);
    assert_eq!(bids(&out), vec![(3, 600.0)]);
    // Hops stay counts: U(0, 3) = 10 - 2 * 3 * 5.
    assert_eq!(s.utility(0, 3), -20.0);
}

#[test]
fn initial_idleness_is_2n_for_ssi_and_100_for_dtag() {
    let mut out = Outbox::new();
    let table = |out: &Outbox| {
        out.messages.iter().find_map(|m| match &m.body {
            Body::Idleness(i) => Some((i.next, i.values().to_vec())),
            _ => None,
        })
    };
    // DTAG: GII = 100 s, the start vertex zeroed, the next vertex 1 sent as 0.
    let mut a = Dtag::new(0, line(5, 1.0), 0, DtagConfig::default());
    a.start(t(0.0), &mut out);
    assert_eq!(table(&out), Some((1, vec![0, 0, 100_000, 100_000, 100_000])));
    // SSI: GII = 2N = 10 s, the start zeroed. The first goal complete (after the first
    // auction, t = 1) broadcasts the table as it stands: next 1 is not zeroed.
    let mut s = dtap(line(5, 1.0), 0);
    out.clear();
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    assert_eq!(out.messages[1].body, Body::TargetReached { vertex: 0 });
    assert_eq!(table(&out), Some((1, vec![0, 10_000, 10_000, 10_000, 10_000])));
}

#[test]
fn dtap_waits_one_second_plus_a_tenth_per_task_held() {
    let mut s = dtap(line(5, 1.0), 0);
    let mut out = Outbox::new();
    // First request (1): no task held yet (the forced candidate does not count): 1 s.
    s.start(t(0.0), &mut out);
    s.on_tick(t(0.95), &mut out);
    assert_eq!(s.goal(), None);
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
    // Second request (2, bid 10 * 2), tasks {1}: 1.1 s, so undecided at 2.05 (a request for 2
    // gets our bid, 20) and decided at 2.1 (2 is next_next: bid 0).
    s.on_tick(t(2.05), &mut out);
    out.clear();
    s.on_message(t(2.05), &msg(1, Body::BidRequest { task: 2, bid: 1000.0 }), &mut out);
    assert_eq!(bids(&out), vec![(2, 20.0)]);
    s.on_tick(t(2.1), &mut out);
    out.clear();
    s.on_message(t(2.1), &msg(1, Body::BidRequest { task: 2, bid: 1000.0 }), &mut out);
    assert_eq!(bids(&out), vec![(2, 0.0)]);
}

#[test]
fn dtas_waits_one_second_whatever_it_holds() {
    let mut s = dtas(line(5, 1.0), 0);
    let mut out = Outbox::new();
    // Win 3 and 4 from robot 1 first: two tasks held.
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 1000.0 }), &mut out);
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 4, bid: 1000.0 }), &mut out);
    assert_eq!(s.tasks().collect::<Vec<_>>(), vec![3, 4]);
    // DTAS never updates active_tasks: the wait stays min(3, 1 + 0) = 1 s.
    s.start(t(0.0), &mut out);
    s.on_tick(t(0.95), &mut out);
    assert_eq!(s.goal(), None);
    s.on_tick(t(1.0), &mut out);
    assert_eq!(s.goal(), Some(1));
}

#[test]
fn ssi_exclusion_reset_keeps_the_current_vertex_out() {
    // Line 0 - 1 - 2, N = 3, GII = 6, GII[0] = 0. Robot 1 outbids us on 1, then on 2.
    let mut s = dtap(line(3, 1.0), 0);
    let mut out = Outbox::new();
    s.start(t(0.0), &mut out); // U(0, 1) = 6 - 6 = 0 > U(0, 2) = -6: asks 1
    s.on_message(t(0.5), &msg(1, Body::Bid { task: 1, bid: 5.0 }), &mut out);
    s.on_tick(t(1.0), &mut out); // lost (no greedy override: 6 < 4 + 2 * 2.83): asks 2
    s.on_message(t(1.5), &msg(1, Body::Bid { task: 2, bid: 5.0 }), &mut out);
    out.clear();
    s.on_tick(t(2.0), &mut out);
    // Everything excluded: the reset keeps the current vertex 0 out, so 1 again. (Resetting
    // all would tie U(0, 0) = GII[0] = 0 with U(0, 1) = 0 and ask for 0, where we stand.)
    assert_eq!(requests(&out), vec![(1, 10.0)]);
}

#[test]
fn ssi_greedy_override_takes_an_adjacent_outlier_unless_it_is_someone_s_next() {
    // Line of 8, GII = 16. First candidate from 0: 1 (U = 16 - 16 = 0), bid 10.
    let run = |their_bid: f64| {
        let mut s = dtap(line(8, 1.0), 0);
        let mut out = Outbox::new();
        s.start(t(0.0), &mut out);
        // At 0.5 s robot 1 says everything but 1 was just visited: GII = [0, 16.5, 0, ...];
        // mean 2.06, std 5.46, so 16.5 > mean + 2 std = 12.98. Robot 1 holds 1 at `their_bid`.
        s.on_message(t(0.5), &msg(1, idleness(9, &[0.0, 1e6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])), &mut out);
        s.on_message(t(0.5), &msg(1, Body::Bid { task: 1, bid: their_bid }), &mut out);
        out.clear();
        s.on_tick(t(1.0), &mut out);
        (s.goal(), requests(&out), s.tasks().count())
    };
    // Lost, but 1 is one hop away and an outlier: taken, without joining the task set; the
    // choice of the next one (2 from 1, bid: cost 20 to the centre 0) starts.
    assert_eq!(run(5.0), (Some(1), vec![(2, 20.0)], 0));
    // Bid 0 is robot 1's next target: no override, the next candidate (2) is asked.
    let (goal, asked, _) = run(0.0);
    assert_eq!((goal, asked.first().map(|r| r.0)), (None, Some(2)));
}

#[test]
fn dtap_centre_is_recomputed_when_the_task_set_changes() {
    let mut s = dtap(line(5, 1.0), 0);
    let mut out = Outbox::new();
    // Win 3 (bid 30 * 1): centre = argmin over {0, 3} of the cost to {3} = 3.
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 3, bid: 1000.0 }), &mut out);
    assert_eq!(s.center(), 3);
    // Win 4 (bid 10 * 2): sums 0: 70, 3: 10, 4: 10: the first found, 3, stays.
    s.on_message(t(0.0), &msg(1, Body::BidRequest { task: 4, bid: 1000.0 }), &mut out);
    assert_eq!(bids(&out), vec![(3, 30.0), (4, 20.0)]);
    assert_eq!(s.center(), 3);
    // Robot 2 takes 3: tasks {4}, centre 4; a bid for 2 is 20 * 2.
    s.on_message(t(0.0), &msg(2, Body::Bid { task: 3, bid: 1.0 }), &mut out);
    assert_eq!(s.center(), 4);
    assert_eq!(s.bid(2), 40.0);
}

#[test]
fn dtag_collision_re_chooses_from_the_contested_vertex() {
    // Start at 0: U(1) = 100 - 7.5 - 50 = 42.5 is the best; goal 1.
    let mut a = Dtag::new(0, line(5, 1.0), 0, DtagConfig::default());
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    assert_eq!(a.goal(), Some(1));
    // t = 1: robot 1 heads for 1 too. GII = min(own + 1 s, theirs) = [1, 0, 50, 101, 101].
    // The reference pretends 1 reached and chooses from it, origin still 0: U(0) = 1 - 7.5,
    // U(2) = 50 - 7.5 - 100, U(3) = 101 - 15 - 150: goal 0, and nothing is broadcast. (From 0
    // without 1 it would be 2: U(2) = 50 - 15 - 100 = -65 > U(3) = -71.5.)
    out.clear();
    a.on_message(t(1.0), &msg(1, idleness(1, &[100.0, 0.0, 50.0, 100.0, 100.0])), &mut out);
    assert_eq!(a.goal(), Some(0));
    assert_eq!(out.goal, GoalUpdate::Go(0));
    assert!(out.messages.is_empty());
}

#[test]
fn aborted_goal_is_sent_again_three_times_then_replaced() {
    // DTAG: goal 1. Three aborts resend it; the fourth chooses again from the current vertex
    // 0 without the failed 1: U(2) = 102 - 15 - 100 = -13 beats U(3) = 102 - 22.5 - 150.
    let mut a = Dtag::new(0, line(5, 1.0), 0, DtagConfig::default());
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    for _ in 0..3 {
        out.clear();
        a.on_interrupted(t(2.0), &mut out);
        assert_eq!((out.goal, a.goal()), (GoalUpdate::Go(1), Some(1)));
    }
    a.on_interrupted(t(2.0), &mut out);
    assert_eq!((out.goal, a.goal()), (GoalUpdate::Go(2), Some(2)));
    // The count starts again for the new goal.
    a.on_interrupted(t(2.5), &mut out);
    assert_eq!(a.goal(), Some(2));

    // DTAP: next 1 from t = 1. The fourth abort (t = 1.5) withholds the goal and auctions a
    // replacement from 0 without 1: GII = 11.5, U(0, 2) = 11.5 - 20 is the best; bid = cost to
    // the centre 1 times (|{1}| + 1) = 20; wait 1 + 0.1 * 1 s.
    let mut s = dtap(line(5, 1.0), 0);
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    for _ in 0..3 {
        out.clear();
        s.on_interrupted(t(1.5), &mut out);
        assert_eq!((out.goal, s.goal()), (GoalUpdate::Go(1), Some(1)));
    }
    out.clear();
    s.on_interrupted(t(1.5), &mut out);
    assert_eq!((out.goal, s.goal()), (GoalUpdate::Stop, None));
    assert_eq!(requests(&out), vec![(2, 20.0)]);
    s.on_tick(t(2.55), &mut out);
    assert_eq!(s.goal(), None);
    // The failed target's bid stays ours.
    assert_eq!(s.standing_bid(1), (10.0, Some(0)));
    s.on_tick(t(2.6), &mut out);
    assert_eq!(s.goal(), Some(2));
}

#[test]
fn interference_resumes_count_as_goal_resends() {
    // DTAG, goal 1: each interference sends the type-12 report; the body resumes the goal,
    // which is a resend. The fourth in one goal chooses again (from 0 without 1, t = 31:
    // U(2) = 131 - 15 - 100 = 16 beats U(3) = 131 - 22.5 - 150).
    let mut a = Dtag::new(0, line(5, 1.0), 0, DtagConfig::default());
    let mut out = Outbox::new();
    a.start(t(0.0), &mut out);
    for k in 0..4 {
        out.clear();
        a.on_interference(t(1.0 + 10.0 * k as f64), &mut out);
        assert_eq!(out.messages.iter().filter(|m| m.body == Body::Interference).count(), 1);
        assert_eq!(a.goal(), Some(if k < 3 { 1 } else { 2 }));
    }
}

/// What the body did to one robot: interference times and (last tick time, position) pairs.
#[derive(Default)]
struct Seen {
    interferences: Vec<SimTime>,
    reports: usize,
    moves: Vec<(SimTime, Position)>,
}

/// A strategy that records what the body tells its inner strategy.
struct Spy {
    inner: Box<dyn Strategy>,
    now: SimTime,
    seen: Rc<RefCell<Seen>>,
}

impl Strategy for Spy {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        self.inner.start(now, out)
    }
    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        self.inner.on_message(now, msg, out)
    }
    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        self.now = now;
        self.inner.on_tick(now, out)
    }
    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.inner.on_arrived(now, vertex, out)
    }
    fn on_arc_observed(&mut self, arc: ArcObservation) {
        self.inner.on_arc_observed(arc)
    }
    fn on_position(&mut self, pos: Position) {
        self.seen.borrow_mut().moves.push((self.now, pos));
        self.inner.on_position(pos)
    }
    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        self.inner.on_interrupted(now, out)
    }
    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        let before = out.messages.len();
        self.inner.on_interference(now, out);
        let mut seen = self.seen.borrow_mut();
        seen.interferences.push(now);
        seen.reports += out.messages[before..].iter().filter(|m| m.body == Body::Interference).count();
    }
    fn goal(&self) -> Option<u32> {
        self.inner.goal()
    }
    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.inner.path_next_hop(from, goal)
    }
    fn position(&self) -> u32 {
        self.inner.position()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

#[test]
fn interference_pauses_every_method() {
    // Robots 0 and 1 start 1 m apart (vertices 0 and 1 of 0 -1 m- 1 -10 m- 2 -10 m- 3) and
    // crawl at 0.05 m/s: they stay within 2 m for at least 10 s, so robot 1 interferes as soon
    // as it drives a goal. It must then stand still for 3 s (no position reports), drive again
    // at once after, and be counted. (Not both at one vertex: two SSI robots in the same state
    // tie on every bid, and the later report wins each time, on both sides.)
    let e = |a, b, m: u64| EdgeSpec { a, b, cost_ab: m * M, cost_ba: m * M };
    let g = CsrGraph::from_edges(
        vec![[0.0, 0.0], [1.0, 0.0], [11.0, 0.0], [21.0, 0.0]],
        &[e(0, 1, 1), e(1, 2, 10), e(2, 3, 10)],
    )
    .unwrap();
    for method in Method::ALL {
        let robots: Vec<RobotSpec> =
            (0..2).map(|i| RobotSpec { velocity: 0.05, mass: 0.1, start: i }).collect();
        let mut cfg = SimConfig::new(method, robots, 5);
        cfg.duration = SimDuration::from_secs(60);
        let seen: Vec<Rc<RefCell<Seen>>> = (0..2).map(|_| Rc::default()).collect();
        let agents: Vec<Box<dyn Strategy>> = (0..2)
            .map(|i| {
                let setup = AgentSetup {
                    id: i,
                    n_agents: 2,
                    graph: g.clone(),
                    start: i,
                    velocity: 0.05,
                    score: allocation::capability::score(
                        &cfg.task,
                        &allocation::capability::CapabilityModel::virtual_robot(0.05, 0.1),
                    ),
                    params: cfg.params.clone(),
                };
                let inner = allocation::build(method, setup);
                Box::new(Spy { inner, now: SimTime::ZERO, seen: seen[i as usize].clone() })
                    as Box<dyn Strategy>
            })
            .collect();
        let r = sim::run_with(&g, &cfg, agents).unwrap();
        let (s0, s1) = (seen[0].borrow(), seen[1].borrow());
        assert!(s0.interferences.is_empty(), "{method}: robot 0 has no lower-id neighbour");
        assert!(!s1.interferences.is_empty(), "{method}: robot 1 never interfered");
        assert_eq!(r.events.interferences, s1.interferences.len() as u64, "{method}");
        if method != Method::Saude {
            assert_eq!(s1.reports, s1.interferences.len(), "{method}: one type-12 report each");
        }
        let step = SimDuration::from_millis(100);
        let mut mid_arc = 0;
        for &at in &s1.interferences {
            let resume = at + SimDuration::from_secs(3);
            let next_move = s1.moves.iter().map(|m| m.0).find(|&m| m >= at);
            assert!(next_move.is_none_or(|m| m >= resume), "{method}: moved while paused after {at:?}");
            // Stopped mid-arc (it moved in the step before): it goes on the moment the pause ends.
            if s1.moves.iter().any(|m| m.0 + step == at) {
                mid_arc += 1;
                assert_eq!(next_move, Some(resume), "{method}: interference at {at:?}");
            }
        }
        assert!(mid_arc > 0, "{method}: no interference while driving an arc");
    }
}

#[test]
fn ssi_next_chosen_after_arrival_is_zeroed_like_any_next() {
    // DTAS on the line: next 1 from t = 1, next_next being chosen (candidate 2, decided at
    // t = 2). The robot reaches 1 at 1.5, before the decision; at t = 2 the decision makes 2
    // next, and GII[2] = 0 as the reference's goal complete sets it: U(1, 2) = 0 - 2 * 1 * 5.
    let mut s = dtas(line(5, 1.0), 0);
    let mut out = Outbox::new();
    s.start(t(0.0), &mut out);
    s.on_tick(t(1.0), &mut out);
    s.on_arrived(t(1.5), 1, &mut out);
    assert_eq!(s.goal(), None);
    s.on_tick(t(2.0), &mut out);
    assert_eq!(s.goal(), Some(2));
    assert_eq!(s.utility(1, 2), -10.0);
}
