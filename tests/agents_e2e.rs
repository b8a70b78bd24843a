//! End-to-end runs of the world and agent processes through `patrolbench run` (issue 5): every
//! method on Cumberland with four agents, a wall closed across a corridor, and a team of 24.

use std::collections::BTreeMap;
use std::path::Path;

use integration_tests::{describe, read_json, run_patrolbench, scratch, workspace_root};
use serde_json::Value;

fn scenario(name: &str) -> String {
    workspace_root().join("tests/scenarios").join(name).display().to_string()
}

fn trials(run: &Path) -> Vec<std::path::PathBuf> {
    let mut t: Vec<_> = std::fs::read_dir(run.join("trials")).unwrap().map(|e| e.unwrap().path()).collect();
    t.sort();
    t
}

fn agent_reports(trial: &Path) -> Vec<Value> {
    let mut files: Vec<_> = std::fs::read_dir(trial)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("agent-") && n.ends_with(".json")
        })
        .collect();
    files.sort();
    files.iter().map(|f| read_json(f)).collect()
}

fn counts(v: &Value) -> BTreeMap<String, u64> {
    v.as_object()
        .map(|o| o.iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap())).collect())
        .unwrap_or_default()
}

#[test]
fn four_agents_on_cumberland_visit_every_target_with_every_method() {
    let out = scratch("e2e-four");
    let run = out.join("run");
    let o = run_patrolbench(&[
        "run",
        "--scenario",
        &scenario("cumberland-fast4.toml"),
        "--methods",
        "saude,dtap,dtas,dtag",
        "--agents",
        "4",
        "--duration",
        "10m",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    let trials_json = summary["trials"].as_array().unwrap();
    assert_eq!(trials_json.len(), 4);
    for t in trials_json {
        let m = t["method"].as_str().unwrap();
        assert_eq!(t["targets"], 40, "{m}");
        assert_eq!(
            t["targets_never_visited"].as_array().unwrap().len(),
            0,
            "{m}: {}",
            t["targets_never_visited"]
        );
        assert_eq!(t["processes"]["started"], 5, "{m}");
        assert_eq!(t["processes"]["exited_ok"], 5, "{m}: {}", t["processes"]);
        assert_eq!(t["processes"]["died"], 0, "{m}");
    }
    for trial in trials(&run) {
        let world = read_json(&trial.join("world.json"));
        assert_eq!(world["robots_inside_walls"], 0, "{}", trial.display());
        // Message accounting, per kind over the team: every planned delivery the senders'
        // fault injectors let through (plus injected duplicates) was received or was still in
        // flight when the run ended.
        let reports = agent_reports(&trial);
        assert_eq!(reports.len(), 4);
        let mut delivered: BTreeMap<String, i64> = BTreeMap::new();
        let mut arrived: BTreeMap<String, i64> = BTreeMap::new();
        for r in &reports {
            assert_eq!(r["exit_reason"], "final tick", "{}", trial.display());
            for (kind, c) in r["faults"]["per_kind"].as_object().unwrap() {
                let n = c["sent"].as_i64().unwrap() - c["dropped"].as_i64().unwrap()
                    + c["duplicated"].as_i64().unwrap();
                *delivered.entry(kind.clone()).or_default() += n;
            }
            for (kind, n) in
                counts(&r["messages_received"]).into_iter().chain(counts(&r["messages_in_flight_at_exit"]))
            {
                *arrived.entry(kind).or_default() += n as i64;
            }
            // the bus counted what the agent sent, kind by kind
            for (kind, n) in counts(&r["messages_sent"]) {
                assert!(n > 0 && r["faults"]["per_kind"][&kind]["sent"].as_u64().unwrap() >= n, "{kind}");
            }
        }
        assert!(!delivered.is_empty());
        assert_eq!(delivered, arrived, "{}: deliveries vs receipts per kind", trial.display());
    }
}

/// The patrol-graph edge the test scenario's wall closes at 60 s (see cumberland-wall.toml).
const WALLED_EDGE: (u64, u64) = (17, 27);

#[test]
fn agents_route_around_a_wall_closed_across_a_corridor() {
    let out = scratch("e2e-wall");
    let run = out.join("run");
    let o = run_patrolbench(&[
        "run",
        "--scenario",
        &scenario("cumberland-wall.toml"),
        "--methods",
        "saude,dtap,dtas",
        "--agents",
        "4",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let mut blocks = 0;
    for trial in trials(&run) {
        let world = read_json(&trial.join("world.json"));
        assert_eq!(world["targets_never_visited"].as_array().unwrap().len(), 0, "{}", trial.display());
        for r in agent_reports(&trial) {
            let edge = |e: &Value| {
                let (a, b) = (e["from"].as_u64().unwrap(), e["to"].as_u64().unwrap());
                (a.min(b), a.max(b))
            };
            // the wall stands across edge 17-27 (other "blocks" are robots' own judgement of a
            // crowded spot, e.g. a dead end with another robot in it, and may be driven again
            // when no other way exists)
            for b in r["arcs_blocked"].as_array().unwrap().iter().filter(|b| edge(b) == WALLED_EDGE) {
                blocks += 1;
                let (at, blocked_edge) = (b["at_s"].as_f64().unwrap(), edge(b));
                // the blocked arc's cost rose in this agent's graph...
                assert!(
                    r["arcs_raised"].as_array().unwrap().iter().any(|e| edge(e) == blocked_edge),
                    "{}: agent {} found {blocked_edge:?} blocked but did not raise its cost",
                    trial.display(),
                    r["agent"]
                );
                // ...and it did not drive that edge while the wall stood (closed from 60 s on;
                // the routing memory of a block lasts 180 s)
                let again = r["arcs_driven"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .filter(|d| edge(d) == blocked_edge && d["at_s"].as_f64().unwrap() > at)
                    .filter(|d| d["at_s"].as_f64().unwrap() < at + 180.0)
                    .count();
                assert_eq!(
                    again,
                    0,
                    "{}: agent {} drove {blocked_edge:?} again after finding it blocked",
                    trial.display(),
                    r["agent"]
                );
                // and it kept serving targets after the block, by another route
                let later = r["arcs_driven"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .filter(|d| d["at_s"].as_f64().unwrap() > at)
                    .count();
                assert!(
                    later > 0 || at > 540.0,
                    "{}: agent {} stopped after the block",
                    trial.display(),
                    r["agent"]
                );
            }
        }
    }
    assert!(blocks > 0, "no robot met the wall on edge 17-27: the test scenario no longer exercises it");
}

#[test]
fn a_team_of_24_agent_processes_completes_five_minutes() {
    let out = scratch("e2e-24");
    let run = out.join("run");
    let o = run_patrolbench(&[
        "run",
        "--methods",
        "saude",
        "--agents",
        "24",
        "--duration",
        "5m",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    let t = &summary["trials"][0];
    assert_eq!(t["agents"], 24);
    assert_eq!(t["processes"]["started"], 25);
    assert_eq!(t["processes"]["exited_ok"], 25, "{}", t["processes"]);
    assert!(t["sim_seconds"].as_f64().unwrap() >= 300.0 - 0.2);
    assert!(t["waiting"]["count"].as_u64().unwrap() > 0);
}
