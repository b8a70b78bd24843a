//! The agent core driven tick by tick in a tiny kinematic world (no processes): where the
//! strategy is told the robot is, what a blocked arc leaves, the interference rule, and the goal
//! the agent reports.

mod support;

use agents::core::{Note, TickOutput};
use allocation::graph::cost_to_metres;
use allocation::message::Position;
use glam::DVec2;
use support::{Body, Scripted, at_tick, graph, new_core, open_map, wall};

const V0: [f64; 2] = [1.0, 2.0];
const V1: [f64; 2] = [6.0, 2.0];

fn dist(p: DVec2, v: [f64; 2]) -> f64 {
    (p - DVec2::new(v[0], v[1])).length()
}

/// Faithful methods 6: while the robot drives an arc, the strategy hears every control tick
/// where it is (the last vertex, the arc's far end and the planned length left to it), and `at`
/// each vertex when it gets there. The route 0 -> 1 -> 2 is two arcs.
#[test]
fn while_driving_an_arc_the_strategy_hears_the_vertex_ahead_and_the_length_left() {
    let map = open_map(8.0, 4.0);
    let mid = [3.5, 2.0];
    let g = graph(&[V0, mid, V1], &[(0, 1), (1, 2)]);
    let (strategy, log) = Scripted::new(&g, 0, &[2]);
    let mut core = new_core(0, &map, g, Box::new(strategy));
    let mut body = Body::new(map, V0, 0.0);
    let mut out = TickOutput::default();
    let mut poses = Vec::new();
    for k in 1..400 {
        poses.push((at_tick(k), body.pose.position));
        body.tick(&mut core, at_tick(k), &[], &mut out);
        if !log.borrow().arrived.is_empty() {
            break;
        }
    }
    let log = log.borrow();
    assert_eq!(log.arrived.len(), 1, "the robot did not reach vertex 2");
    let arrival = log.arrived[0].0;
    let reached_mid = log.positions.iter().find(|(_, p)| *p == Position::at(1)).expect("passed vertex 1").0;
    let driving: Vec<_> = log.positions.iter().filter(|(t, p)| *t < arrival && p.toward.is_some()).collect();
    // every tick from the one after leaving vertex 0 to the one before arriving, but the one at 1
    let ticks_driving =
        poses.iter().filter(|(t, _)| *t > at_tick(1) && *t < arrival && *t != reached_mid).count();
    assert!(ticks_driving > 100, "{ticks_driving}");
    assert_eq!(driving.len(), ticks_driving, "a position report every control tick while driving");
    for (t, p) in &driving {
        let (ahead, left) = p.toward.unwrap();
        let (arc, far) = if *t < reached_mid { ((0, 1), mid) } else { ((1, 2), V1) };
        assert_eq!((p.last, ahead), arc, "at {t}: {p:?}");
        let pose = poses.iter().find(|(tp, _)| tp == t).unwrap().1;
        let expected = dist(pose, far);
        let got = cost_to_metres(left);
        assert!((got - expected).abs() < 0.1, "at {t}: {got} m left, {expected} m to go");
    }
    assert_eq!(log.positions.last().unwrap().1, Position::at(2));
}

/// Faithful methods 5: after a blocked arc the robot stays on the near side: it stops, and the
/// strategy, before it chooses again, hears that it is the way back from the last vertex
/// reached, never that it is at (or heading for) the blocked arc's far end. The same whether the
/// strategy drops its goal or says nothing.
#[test]
fn after_a_blocked_arc_the_strategy_hears_the_robot_is_on_the_near_side() {
    for silent in [false, true] {
        blocked_arc_leaves_the_robot_on_the_near_side(silent);
    }
}

fn blocked_arc_leaves_the_robot_on_the_near_side(silent_on_interrupt: bool) {
    let map = open_map(8.0, 4.0);
    let mut world = map.clone();
    wall(&mut world, 3.4, 0.0, 3.6, 4.0); // across the corridor; the agent's map does not have it
    let g = graph(&[V0, V1], &[(0, 1)]);
    let (mut strategy, log) = Scripted::new(&g, 0, &[1]);
    strategy.silent_on_interrupt = silent_on_interrupt;
    let mut core = new_core(0, &map, g, Box::new(strategy));
    let mut body = Body::new(world, V0, 0.0);
    let mut out = TickOutput::default();
    let mut blocked_at = None;
    for k in 1..600 {
        body.tick(&mut core, at_tick(k), &[], &mut out);
        if let Some(Note::ArcBlocked { from, to, at, .. }) = out.notes.first().copied() {
            assert_eq!((from, to), (0, 1));
            blocked_at = Some((k, at, body.pose.position));
            break;
        }
    }
    let (k, at, pose) = blocked_at.expect("the wall was not found");
    {
        let log = log.borrow();
        assert_eq!(log.interrupted, vec![at]);
        let (t, last) = *log.positions.last().unwrap();
        assert_eq!(t, at, "the position report before the strategy chose again");
        let (back_to, back) = last.toward.expect("not at a vertex");
        assert_eq!((last.last, back_to), (0, 0), "{last:?}");
        assert!((cost_to_metres(back) - dist(pose, V0)).abs() < 0.15, "{back} vs {}", dist(pose, V0));
    }
    // it stops and stays there, and nothing it is told names vertex 1 again
    let before = log.borrow().positions.len();
    for j in k + 1..k + 40 {
        body.tick(&mut core, at_tick(j), &[], &mut out);
    }
    assert_eq!(out.command.velocity, 0.0, "silent: {silent_on_interrupt}");
    assert!(dist(body.pose.position, [pose.x, pose.y]) < 0.2);
    assert_eq!(core.strategy().position(), 0);
    let log = log.borrow();
    let after = &log.positions[before..];
    assert!(after.iter().all(|(_, p)| p.last == 0 && p.toward.is_none_or(|(v, _)| v == 0)), "{after:?}");
}

/// Faithful methods 12: a robot with a lower id within 2 m makes the agent report interference
/// (checked at most every 10 s), stand still for 3 s with its goal kept, then drive on; the
/// lowest id never interferes. Every method's body does this.
#[test]
fn a_lower_id_robot_close_by_stops_the_robot_for_the_pause_then_it_drives_on() {
    let map = open_map(12.0, 4.0);
    let (a, b) = ([1.0, 2.0], [11.0, 2.0]);
    let g = graph(&[a, b], &[(0, 1)]);
    let (strategy, log) = Scripted::new(&g, 0, &[1]);
    let mut core = new_core(1, &map, g.clone(), Box::new(strategy));
    let mut body = Body::new(map.clone(), a, 0.0);
    let mut out = TickOutput::default();
    // agent 0 follows 1.4 m behind and to the left (out of the traffic cone ahead)
    let mut stops: Vec<(u64, DVec2)> = Vec::new();
    let mut moving_in_pause = Vec::new();
    let mut reports = 0;
    for k in 1..600 {
        let companion = [(0u32, body.pose.position + DVec2::new(-1.0, 1.0))];
        let before = body.pose.position;
        body.tick(&mut core, at_tick(k), &companion, &mut out);
        if out.interferences > reports {
            reports = out.interferences;
            stops.push((k, before));
        }
        if let Some(&(s, _)) = stops.last() {
            // braking from 0.4 m/s at 1 m/s^2 takes 0.4 s; then still until 3 s after the report
            if k >= s + 5 && k < s + 30 && (body.pose.position != before || out.command.velocity != 0.0) {
                moving_in_pause.push(k);
            }
            if k >= s && k < s + 30 {
                assert_eq!(out.goal, Some(1), "the goal is kept through the pause");
            }
        }
        if !log.borrow().arrived.is_empty() {
            break;
        }
    }
    let log = log.borrow();
    assert_eq!(log.arrived.len(), 1, "the robot did not drive on to its goal");
    assert!(stops.len() >= 2, "{stops:?}");
    assert_eq!(log.interferences.len(), stops.len());
    assert_eq!(core.tasks().interferences, stops.len() as u64);
    assert!(moving_in_pause.is_empty(), "moved during a pause at ticks {moving_in_pause:?}");
    for w in stops.windows(2) {
        assert!(w[1].0 - w[0].0 >= 100, "checks at most every 10 s: {stops:?}");
    }
    // The lowest id has nobody to give way to.
    let (strategy, log0) = Scripted::new(&g, 0, &[1]);
    let mut core0 = new_core(0, &map, g, Box::new(strategy));
    let mut body0 = Body::new(map, a, 0.0);
    for k in 1..300 {
        let companion = [(1u32, body0.pose.position + DVec2::new(-1.0, 1.0))];
        body0.tick(&mut core0, at_tick(k), &companion, &mut out);
    }
    assert_eq!(core0.tasks().interferences, 0);
    assert!(log0.borrow().interferences.is_empty());
}

/// Faithful methods 13 (the agent's part): every tick's output names the vertex the robot
/// drives to, the goal it chose, and none once it holds no goal.
#[test]
fn the_output_names_the_goal_the_robot_drives_to() {
    let map = open_map(8.0, 4.0);
    let g = graph(&[V0, V1], &[(0, 1)]);
    let (strategy, log) = Scripted::new(&g, 0, &[1, 0]);
    let mut core = new_core(0, &map, g, Box::new(strategy));
    let mut body = Body::new(map, V0, 0.0);
    let mut out = TickOutput::default();
    let mut goals = Vec::new();
    for k in 1..800 {
        body.tick(&mut core, at_tick(k), &[], &mut out);
        let arrived = log.borrow().arrived.len();
        goals.push((arrived, out.goal));
        if arrived == 2 {
            break;
        }
    }
    assert_eq!(log.borrow().arrived.iter().map(|a| a.1).collect::<Vec<_>>(), vec![1, 0]);
    // before the first arrival the goal is 1, between the two it is 0, after the last none
    assert!(goals.iter().filter(|(n, _)| *n == 0).all(|(_, g)| *g == Some(1)), "{goals:?}");
    assert!(goals.iter().filter(|(n, _)| *n == 1).all(|(_, g)| *g == Some(0)), "{goals:?}");
    assert_eq!(goals.last().unwrap().1, None);
}

/// A corridor one robot wide (0.7 m) that two robots drive one behind the other, to 1: robot 1
/// from 2, robot 0 (the lower id, right of way) from 0, 2 m behind it; a wall the agents' map
/// does not have closes it between 2 and 1 (spurs 3 and 4 make the line no dead end). Robot 1
/// reaches the wall first and robot 0 closes up behind it: robot 0 is in nobody's way but the
/// wall's, and robot 1 stands still for robot 0 (the interference rule's 3 s pause, every
/// 10 s), so neither waits for the other. Both find the arc blocked: robot 1's window of no
/// progress counts across the pauses, robot 0's in spite of the robot standing in its way.
#[test]
fn robots_pinned_at_a_wall_one_behind_the_other_both_find_the_arc_blocked() {
    let map = open_map(12.0, 0.8);
    let mut world = map.clone();
    wall(&mut world, 6.4, 0.0, 6.6, 0.8);
    let y = 0.4;
    let g = graph(&[[1.0, y], [11.0, y], [3.0, y], [0.4, y], [11.6, y]], &[(0, 2), (2, 1), (3, 0), (1, 4)]);
    let mut robots: Vec<_> = [(0u32, 0u32), (1, 2)]
        .into_iter()
        .map(|(id, start)| {
            let (strategy, _) = Scripted::new(&g, start, &[1]);
            let at = g.position(start);
            (id, new_core(id, &map, g.clone(), Box::new(strategy)), Body::new(world.clone(), at, 0.0))
        })
        .collect();
    let mut out = TickOutput::default();
    let mut blocked = [None, None];
    for k in 1..1200 {
        for i in 0..2 {
            let other = [(robots[1 - i].0, robots[1 - i].2.pose.position)];
            let (id, core, body) = &mut robots[i];
            body.tick(core, at_tick(k), &other, &mut out);
            for n in &out.notes {
                if let Note::ArcBlocked { from, to, .. } = *n {
                    assert_eq!((from, to), (2, 1), "robot {id}");
                    blocked[*id as usize].get_or_insert(k);
                }
            }
        }
    }
    let p: Vec<_> = robots.iter().map(|r| r.2.pose.position).collect();
    assert!(blocked.iter().all(Option::is_some), "blocked at ticks {blocked:?}; robots at {p:?}");
}
