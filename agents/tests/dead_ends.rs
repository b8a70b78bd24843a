//! Robots never silently stuck: the agent core driven tick by tick in dead-end corridors one
//! robot wide (the kinematic world of `support`): in and out again, the only exit closed,
//! two robots meeting in the corridor, an idle robot's reason, an interference pause mid-arc.

mod support;

use agents::core::{Note, TickOutput};
use agents::watchdog::{IdleReason, StuckRule};
use allocation::graph::{CsrGraph, cost_to_metres};
use glam::DVec2;
use scenario::map::OccupancyMap;
use scenario::time::SimDuration;
use support::{Body, Scripted, at_tick, graph, new_core, new_core_with, open_map, wall};

/// A room (x 0..4) with a corridor 0.5 m wide (y 1.75..2.25) from x = 4 to its end wall at
/// x = 8; the robot's disc is 0.4 m across. Vertices 0 and 2 in the room, vertex 1 (the dead
/// end, one neighbour) 0.3 m before the end wall, where the robot has 0.1 m to spare ahead.
fn dead_end() -> (OccupancyMap, CsrGraph) {
    corridor(0.5, 4.0)
}

/// [`dead_end`] with a corridor `width` wide and `length` long (its end wall at 4 + length).
fn corridor(width: f64, length: f64) -> (OccupancyMap, CsrGraph) {
    let end = 4.0 + length;
    let mut map = open_map(end + 0.5, 4.0);
    wall(&mut map, 4.0, 0.0, end + 0.5, 2.0 - width / 2.0);
    wall(&mut map, 4.0, 2.0 + width / 2.0, end + 0.5, 4.0);
    wall(&mut map, end, 0.0, end + 0.5, 4.0);
    let g = graph(&[[2.0, 2.0], [end - 0.3, 2.0], [2.0, 3.2]], &[(0, 1), (0, 2)]);
    (map, g)
}

fn notes_of(out: &TickOutput, all: &mut Vec<Note>) {
    all.extend(out.notes.iter().copied());
}

/// In and out of a dead end, three times: a corridor one robot wide and 4 m long, and a short
/// wide one (its vertex in front of the end wall, where steering away from the wall would never
/// let the robot reach it).
#[test]
fn a_robot_drives_into_a_dead_end_corridor_one_robot_wide_and_out_again() {
    for (width, length) in [(0.5, 4.0), (0.8, 1.0), (3.0, 1.0)] {
        in_and_out(width, length);
    }
}

fn in_and_out(width: f64, length: f64) {
    let (map, g) = corridor(width, length);
    let leg = length + 2.0 - 0.3;
    let goals = [1, 0, 1, 0, 1, 0];
    let (strategy, log) = Scripted::new(&g, 0, &goals);
    let mut core = new_core(0, &map, g, Box::new(strategy));
    let mut body = Body::new(map, [2.0, 2.0], 0.0);
    let mut out = TickOutput::default();
    let mut notes = Vec::new();
    let mut k = 1;
    while k < 3000 && log.borrow().arrived.len() < goals.len() {
        body.tick(&mut core, at_tick(k), &[], &mut out);
        notes_of(&out, &mut notes);
        k += 1;
    }
    let arrived: Vec<u32> = log.borrow().arrived.iter().map(|a| a.1).collect();
    assert_eq!(arrived, goals, "corridor {width} x {length}: after {k} ticks; notes {notes:?}");
    assert!(notes.iter().all(|n| !n.is_warning()), "{notes:?}");
    assert_eq!(core.tasks().blocked_arcs, 0);
    let s = core.summary();
    // six legs (each ends within the waypoint tolerance, 0.25 m, of its vertex)
    assert!(s.distance_m > 6.0 * (leg - 0.6) && s.distance_m < 6.0 * (leg + 0.5), "{}", s.distance_m);
    assert_eq!(s.stuck_s, 0.0);
}

/// The corridor's only exit closed right behind the robot standing at the dead-end vertex
/// (a wall 0.55 m away, inside the dead-end radius): it does not mark its only way out
/// blocked, keeps its goal and keeps trying; it is reported stuck after `report_after`, and
/// drives out when the wall goes. Left closed, it gives up after `give_up_after`.
#[test]
fn a_robot_whose_only_way_out_is_closed_keeps_trying_is_reported_and_gives_up() {
    let rule = StuckRule {
        report_after: SimDuration::from_secs(30),
        give_up_after: SimDuration::from_secs(90),
        ..StuckRule::default()
    };
    for reopen in [true, false] {
        let (map, g) = dead_end();
        let mut closed = map.clone();
        wall(&mut closed, 7.0, 1.75, 7.1, 2.25);
        let (strategy, log) = Scripted::new(&g, 1, &[0]);
        let mut core = new_core_with(0, &map, g, Box::new(strategy), |c| c.stuck = rule);
        // standing at the dead-end vertex, facing the end wall, as after arriving
        let mut body = Body::new(closed, [7.7, 2.0], 0.0);
        let mut out = TickOutput::default();
        let mut notes = Vec::new();
        let mut gave_up_at = None;
        for k in 1..1500 {
            if reopen && k == 450 {
                body.world = map.clone();
            }
            body.tick(&mut core, at_tick(k), &[], &mut out);
            notes_of(&out, &mut notes);
            if k > 10 && log.borrow().arrived.is_empty() {
                assert_eq!(out.goal, Some(0), "the goal is kept");
            }
            if out.gave_up {
                gave_up_at = Some(k);
                break;
            }
            if !log.borrow().arrived.is_empty() {
                break;
            }
        }
        let dead_end =
            notes.iter().filter(|n| matches!(n, Note::DeadEnd { vertex: 1, toward: 0, .. })).count();
        assert_eq!(dead_end, 1, "reopen {reopen}: {notes:?}");
        assert!(!notes.iter().any(|n| matches!(n, Note::ArcBlocked { .. })), "{notes:?}");
        assert_eq!(core.tasks().blocked_arcs, 0);
        let observed = log.borrow().observed.clone();
        assert!(
            observed.iter().all(|o| cost_to_metres(o.length) < 10.0),
            "told of a blocked arc: {observed:?}"
        );
        let stuck: Vec<_> = notes.iter().filter(|n| matches!(n, Note::Stuck { .. })).collect();
        assert_eq!(stuck.len(), 1, "{notes:?}");
        if reopen {
            assert_eq!(log.borrow().arrived.len(), 1, "it drove out once the wall went: {notes:?}");
            assert!(notes.iter().any(|n| matches!(n, Note::Unstuck { .. })), "{notes:?}");
            assert!(gave_up_at.is_none());
        } else {
            // no progress since about the first tick: reported at 30 s, gives up at 90 s
            let k = gave_up_at.expect("gave up");
            assert!((895..=920).contains(&k), "gave up at tick {k}");
            assert!(matches!(notes.last(), Some(Note::GiveUp { goal: Some(0), .. })), "{notes:?}");
            assert!(core.summary().stuck_s >= 89.0);
        }
    }
}

/// Two robots meet in the dead-end corridor: robot 1 at the dead end wants out, robot 0 (the
/// lower id, which has right of way elsewhere) drives in. The one coming out goes first: robot
/// 0 gives way and backs out of the corridor, and both get where they were going.
#[test]
fn robots_meeting_in_a_dead_end_corridor_let_the_one_coming_out_pass() {
    for right_of_way in [true, false] {
        let (map, g) = dead_end();
        let (s0, log0) = Scripted::new(&g, 0, &[1]);
        let (s1, log1) = Scripted::new(&g, 1, &[0]);
        let tune = |c: &mut agents::core::CoreConfig| c.dead_end_right_of_way = right_of_way;
        let mut c0 = new_core_with(0, &map, g.clone(), Box::new(s0), tune);
        let mut c1 = new_core_with(1, &map, g, Box::new(s1), tune);
        let mut b0 = Body::new(map.clone(), [2.0, 2.0], 0.0);
        let mut b1 = Body::new(map, [7.7, 2.0], std::f64::consts::PI);
        let (mut o0, mut o1) = (TickOutput::default(), TickOutput::default());
        let mut k = 1;
        let done =
            |k: u64| k > 3000 || (!log0.borrow().arrived.is_empty() && !log1.borrow().arrived.is_empty());
        while !done(k) {
            let p1 = [(1u32, b1.pose.position)];
            b0.tick(&mut c0, at_tick(k), &p1, &mut o0);
            let p0 = [(0u32, b0.pose.position)];
            b1.tick(&mut c1, at_tick(k), &p0, &mut o1);
            assert!((b0.pose.position - b1.pose.position).length() >= 0.4 - 1e-9);
            k += 1;
        }
        let both = !log0.borrow().arrived.is_empty() && !log1.borrow().arrived.is_empty();
        if right_of_way {
            assert!(both, "not both arrived in 300 s: robots at {:?} and {:?}", b0.pose, b1.pose);
        } else {
            // the lower id first everywhere: robot 1 cannot back off, robot 0 waits for it
            assert!(!both, "the id rule alone was expected to deadlock here (the test shows nothing)");
        }
    }
}

/// An idle robot says why, once per idle spell; its idle time is counted.
#[test]
fn an_idle_robot_says_why_once() {
    let (map, g) = dead_end();
    let (strategy, log) = Scripted::new(&g, 0, &[1]);
    let mut core = new_core(0, &map, g, Box::new(strategy));
    let mut body = Body::new(map, [2.0, 2.0], 0.0);
    let mut out = TickOutput::default();
    let mut notes = Vec::new();
    let mut arrival = None;
    for k in 1..600 {
        body.tick(&mut core, at_tick(k), &[], &mut out);
        notes_of(&out, &mut notes);
        if arrival.is_none() && !log.borrow().arrived.is_empty() {
            arrival = Some(k);
        }
    }
    let arrival = arrival.expect("arrived");
    let idle: Vec<_> = notes.iter().filter(|n| matches!(n, Note::Idle { .. })).collect();
    assert_eq!(idle.len(), 1, "{notes:?}");
    assert!(matches!(idle[0], Note::Idle { reason: IdleReason::Arrived(1), .. }), "{idle:?}");
    let idle_s = core.summary().idle_s;
    let expected = (599 - arrival) as f64 * 0.1;
    assert!((idle_s - expected).abs() < 0.25, "{idle_s} vs {expected}");
}

/// A strategy that drops its goal on an interference and takes it up again after the pause (as
/// the baselines do) makes the robot stand still and then drive on along the route it was on,
/// not back to the vertex nearest to it.
#[test]
fn a_goal_taken_up_again_after_an_interference_pause_keeps_its_route() {
    let map = open_map(12.0, 4.0);
    let g = graph(&[[1.0, 2.0], [11.0, 2.0]], &[(0, 1)]);
    let (mut strategy, log) = Scripted::new(&g, 0, &[1]);
    strategy.drop_on_interference = true;
    let mut core = new_core(1, &map, g, Box::new(strategy));
    let mut body = Body::new(map, [1.0, 2.0], 0.0);
    let mut out = TickOutput::default();
    let mut xs = Vec::new();
    for k in 1..500 {
        // robot 0 appears behind robot 1 once it is 3 m down the arc, nearer vertex 0 than 1
        let companion = [(0u32, body.pose.position + DVec2::new(-1.2, 0.0))];
        let others: &[(u32, DVec2)] = if body.pose.position.x > 4.0 { &companion } else { &[] };
        body.tick(&mut core, at_tick(k), others, &mut out);
        xs.push(body.pose.position.x);
        if !log.borrow().arrived.is_empty() {
            break;
        }
    }
    let log = log.borrow();
    assert!(!log.interferences.is_empty(), "no interference happened");
    assert_eq!(log.arrived.len(), 1);
    // it never drove back toward vertex 0
    assert!(xs.windows(2).all(|w| w[1] >= w[0] - 1e-6), "drove back");
    assert!(log.positions.iter().all(|(_, p)| p.toward.is_none_or(|(v, _)| v == 1)));
}
