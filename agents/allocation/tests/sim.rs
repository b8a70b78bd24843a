//! In-process simulation acceptance: the paper's virtual experiment on Cumberland, fault
//! tolerance of SAUDE's negotiation, and determinism.

mod common;

use allocation::Method;
use allocation::experiment::{format_table3, paper_virtual};
use allocation::sim::{self, SimConfig};
use scenario::faults::{FaultConfig, FaultRule, LossModel};
use scenario::time::SimDuration;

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
        assert!(
            c.waiting.count >= 10,
            "{} with {} robots: only {} waiting samples",
            c.method,
            c.robots,
            c.waiting.count
        );
        assert!(c.waiting.mean > 0.0 && c.waiting.max >= c.waiting.mean && c.waiting.max <= 1800.0);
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
        let mean = |n| cells.iter().find(|c| c.robots == n && c.method == m).unwrap().waiting.mean;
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
    cfg.duration = SimDuration::from_secs(1200);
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
