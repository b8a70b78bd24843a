//! In-process simulation acceptance: the paper's virtual experiment on Cumberland, fault
//! tolerance of SAUDE's negotiation, and determinism.

mod common;

use std::cell::RefCell;
use std::rc::Rc;

use allocation::dtag::{Dtag, DtagConfig};
use allocation::experiment::{format_table3, paper_virtual};
use allocation::graph::{CsrGraph, EdgeSpec};
use allocation::sim::{self, SimConfig};
use allocation::{ArcObservation, Message, Method, Outbox, Position, Strategy};
use scenario::faults::{FaultConfig, FaultRule, LossModel};
use scenario::time::{SimDuration, SimTime};

#[test]
fn every_method_visits_all_40_targets_with_2_4_and_6_robots_and_the_table_prints() {
    let g = common::load_map("cumberland");
    let cells = paper_virtual(&g, &[2, 4, 6], &Method::ALL, 1, SimDuration::from_secs(1800), 1).unwrap();
    assert_eq!(cells.len(), 12);
    let table = format_table3(&cells);
    println!("{table}");
    for c in &cells {
        assert!(
            c.never_visited.is_empty(),
            "{} with {} robots never visited {:?}",
            c.method,
            c.robots,
            c.never_visited
        );
        let w =
            c.waiting.unwrap_or_else(|| panic!("{} with {} robots: no waiting sample", c.method, c.robots));
        assert!(w.count >= 10, "{} with {} robots: only {} waiting samples", c.method, c.robots, w.count);
        assert!(w.mean > 0.0 && w.max >= w.mean && w.max <= 1800.0);
    }
    for header in [
        "SAUDE",
        "DTAP",
        "DTAS",
        "DTAG",
        "2 virtual robots",
        "4 virtual robots",
        "6 virtual robots",
        "std dev",
    ] {
        assert!(table.contains(header), "missing {header}:\n{table}");
    }
    // More robots serve targets more often, whatever the method.
    for m in Method::ALL {
        let mean = |n| cells.iter().find(|c| c.robots == n && c.method == m).unwrap().waiting.unwrap().mean;
        assert!(mean(6) < mean(2), "{m}: 6 robots ({}) should beat 2 ({})", mean(6), mean(2));
    }
}

fn lose(kinds: &[&str], p: f64) -> FaultRule {
    FaultRule {
        kinds: Some(kinds.iter().map(|k| k.to_string()).collect()),
        loss: Some(LossModel::Bernoulli { p }),
        ..FaultRule::default()
    }
}

#[test]
fn with_acknowledgements_dropped_every_task_still_gets_done_and_duplicates_resolve() {
    let g = common::load_map("cumberland");
    let team = sim::paper_virtual_team(&g, 6).unwrap();
    let mut cfg = SimConfig::new(Method::Saude, team, 7);
    cfg.duration = SimDuration::from_secs(1200);
    // Every ack and every "not you" is lost: winners and losers alike self-allocate.
    cfg.faults = FaultConfig { rules: vec![lose(&["ack", "not-you"], 1.0)] }.validate().unwrap();
    let r = sim::run(&g, &cfg).unwrap();
    assert!(r.monitor.never_visited().is_empty(), "never visited {:?}", r.monitor.never_visited());
    assert!(r.events.lost_ack_self_allocations > 0, "{:?}", r.events);
    assert!(r.faults.kind(scenario::faults::MessageKind::Ack).dropped > 0);
    assert!(r.events.duplicates_detected + r.events.takeovers > 0, "no duplicate ever arose: {:?}", r.events);
    assert_eq!(r.unresolved_duplicates, 0, "{:?}", r.events);
}

#[test]
fn saude_survives_general_message_loss_and_latency() {
    let g = common::load_map("cumberland");
    let mut cfg = SimConfig::new(Method::Saude, sim::paper_virtual_team(&g, 4).unwrap(), 3);
    // The paper's 30 minutes: with every robot pausing 3 s per interference (about one a
    // minute per robot here) 20 minutes left a target unvisited on this seed.
    cfg.duration = SimDuration::from_secs(1800);
    cfg.faults = FaultConfig::from_options(Some(0.3), None, Some("200ms:100ms")).unwrap().validate().unwrap();
    let r = sim::run(&g, &cfg).unwrap();
    assert!(r.monitor.never_visited().is_empty(), "never visited {:?}", r.monitor.never_visited());
    assert!(r.faults.total.dropped > 0 && r.faults.total.delayed > 0, "{:?}", r.faults.total);
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let g = common::load_map("cumberland");
    for method in Method::ALL {
        let mut cfg = SimConfig::new(method, sim::paper_virtual_team(&g, 4).unwrap(), 11);
        cfg.duration = SimDuration::from_secs(600);
        cfg.faults =
            FaultConfig::from_options(Some(0.2), None, Some("100ms:50ms")).unwrap().validate().unwrap();
        let (a, b) = (sim::run(&g, &cfg).unwrap(), sim::run(&g, &cfg).unwrap());
        assert_eq!(a.monitor.visits(), b.monitor.visits(), "{method}");
        assert_eq!(a.events, b.events, "{method}");
    }
}

#[test]
fn bad_configurations_are_typed_errors() {
    let g = common::load_map("cumberland");
    let bad_start = vec![sim::RobotSpec { velocity: 0.4, mass: 0.1, start: 99 }];
    assert!(matches!(
        sim::run(&g, &SimConfig::new(Method::Dtag, bad_start, 1)),
        Err(sim::SimError::BadStart { .. })
    ));
    let bad_speed = vec![sim::RobotSpec { velocity: 0.0, mass: 0.1, start: 0 }];
    let e = sim::run(&g, &SimConfig::new(Method::Saude, bad_speed, 1)).unwrap_err();
    assert!(e.to_string().contains("velocity"), "{e}");
    assert!(matches!(sim::run(&g, &SimConfig::new(Method::Saude, vec![], 1)), Err(sim::SimError::NoRobots)));
}

/// A strategy that records what the body tells its inner strategy, stamped with the time of
/// the last tick.
struct Spy {
    inner: Box<dyn Strategy>,
    now: SimTime,
    log: Rc<RefCell<Vec<(SimTime, Position)>>>,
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
        self.log.borrow_mut().push((self.now, pos));
        self.inner.on_position(pos)
    }
    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        self.inner.on_interrupted(now, out)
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

/// Two vertices 10 m apart.
fn one_arc() -> CsrGraph {
    let e = EdgeSpec { a: 0, b: 1, cost_ab: 10_000_000, cost_ba: 10_000_000 };
    CsrGraph::from_edges(vec![[0.0, 0.0], [10.0, 0.0]], &[e]).unwrap()
}

#[test]
fn the_body_reports_the_arc_being_driven_every_step() {
    let g = one_arc();
    let mut cfg =
        SimConfig::new(Method::Dtag, vec![sim::RobotSpec { velocity: 0.5, mass: 0.1, start: 0 }], 1);
    cfg.duration = SimDuration::from_secs(21);
    let log = Rc::new(RefCell::new(Vec::new()));
    let inner = Box::new(Dtag::new(0, g.clone(), 0, DtagConfig::default()));
    let spy = Spy { inner, now: SimTime::ZERO, log: log.clone() };
    sim::run_with(&g, &cfg, vec![Box::new(spy)]).unwrap();
    let log = log.borrow();
    // 0.5 m/s, 0.1 s steps: 5 cm a step, so after step k the robot has 10 m - k * 5 cm left
    // toward vertex 1; step 200 (t = 20 s) reaches it.
    let toward = |k: u64| Position { last: 0, toward: Some((1, 10_000_000 - k * 50_000)) };
    assert_eq!(log[0], (SimTime::from_secs_f64(0.1), toward(1)));
    assert_eq!(log[1], (SimTime::from_secs_f64(0.2), toward(2)));
    assert_eq!(log[198], (SimTime::from_secs_f64(19.9), toward(199)));
    assert_eq!(log[199], (SimTime::from_secs_f64(20.0), Position::at(1)));
}

#[test]
fn every_robot_start_counts_as_a_visit_at_time_zero() {
    let g = one_arc();
    let robots = vec![sim::RobotSpec { velocity: 0.5, mass: 0.1, start: 1 }];
    let mut cfg = SimConfig::new(Method::Dtag, robots, 1);
    cfg.duration = SimDuration::from_secs(50);
    let r = sim::run(&g, &cfg).unwrap();
    // Start at 1 (t = 0), reach 0 at 20 s, 1 again at 40 s: one interval, 40 s, at vertex 1.
    let v = r.monitor.visits();
    assert_eq!((v[0].time, v[0].target, v[0].interval), (SimTime::ZERO, 1, None));
    assert_eq!((v[1].target, v[1].interval), (0, None));
    assert_eq!((v[2].target, v[2].interval), (1, Some(SimDuration::from_secs(40))));
}

#[test]
fn run_with_needs_one_strategy_per_robot() {
    let g = one_arc();
    let cfg = SimConfig::new(Method::Dtag, vec![sim::RobotSpec { velocity: 0.5, mass: 0.1, start: 0 }], 1);
    let e = sim::run_with(&g, &cfg, Vec::new()).unwrap_err();
    assert_eq!(e.to_string(), "1 robots need 1 strategies, not 0");
}
