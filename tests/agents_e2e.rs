//! End-to-end runs of the world and agent processes through `patrolbench run` (issue 5): every
//! method on Cumberland with four agents, a wall closed across a corridor, and a team of 24.

use std::collections::BTreeMap;
use std::path::Path;

use integration_tests::{
    Run, agent_reports, describe, read_json, run_patrolbench, scratch, trials, workspace_root,
};
use serde_json::Value;

fn counts(v: &Value) -> BTreeMap<String, u64> {
    v.as_object()
        .map(|o| o.iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap())).collect())
        .unwrap_or_default()
}

#[test]
fn four_agents_on_cumberland_visit_every_target_with_every_method() {
    let out = scratch("e2e-four");
    let run = out.join("run");
    let o = Run::test_scenario("cumberland-fast4.toml")
        .methods("saude,dtap,dtas,dtag")
        .agents(4)
        .duration("10m")
        .output(&run);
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
            // Lockstep without latency faults: a message is read at the tick it is due, so what
            // is left in flight at the end is at most the last tick's (every receiver polls the
            // queues its senders posted to, and nothing else).
            let in_flight: u64 = counts(&r["messages_in_flight_at_exit"]).values().sum();
            let received: u64 = counts(&r["messages_received"]).values().sum();
            assert!(
                in_flight <= 4 * 4 && received > 10 * in_flight,
                "{}: agent {} left {in_flight} messages unread ({received} read)",
                trial.display(),
                r["agent"]
            );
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
    let o = Run::test_scenario("cumberland-wall.toml").methods("saude,dtap,dtas").agents(4).output(&run);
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
    let o = Run::default_scenario().methods("saude").agents(24).duration("5m").output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    let t = &summary["trials"][0];
    assert_eq!(t["agents"], 24);
    assert_eq!(t["processes"]["started"], 25);
    assert_eq!(t["processes"]["exited_ok"], 25, "{}", t["processes"]);
    assert!(t["sim_seconds"].as_f64().unwrap() >= 300.0 - 0.2);
    assert!(t["waiting"]["count"].as_u64().unwrap() > 0);
}

/// A generated floor plan: a room (x 0.5..7, y 0.5..5.5 m) with two dead-end corridors to the
/// east, one 0.40 m wide (the robots are 0.356 m across) and 3.5 m long, one 0.5 m wide and
/// 2.5 m long, a dead-end vertex 0.3 m before each end wall. Cells of 0.05 m, in integer cell
/// coordinates so the corridors are exactly as wide as written.
struct DeadEndMap;

impl DeadEndMap {
    const W: usize = 240;
    const H: usize = 120;
    /// Free rectangles as cell ranges [col0, col1) x [row0, row1), rows from the bottom.
    const FREE: [(usize, usize, usize, usize); 3] =
        [(10, 140, 10, 110), (138, 210, 86, 94), (138, 190, 25, 35)];
    /// Vertices (cells) and undirected edges; 6 and 7 are the dead ends.
    const VERTICES: [(usize, usize); 8] =
        [(30, 30), (80, 30), (126, 30), (30, 90), (80, 90), (126, 90), (204, 90), (184, 30)];
    const EDGES: [(usize, usize); 9] =
        [(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (1, 4), (2, 5), (5, 6), (2, 7)];

    fn write(dir: &Path) -> std::path::PathBuf {
        let free = |c: usize, r: usize| {
            Self::FREE.iter().any(|&(c0, c1, r0, r1)| c >= c0 && c < c1 && r >= r0 && r < r1)
        };
        let mut pgm = format!("P5\n{} {}\n255\n", Self::W, Self::H).into_bytes();
        for r in (0..Self::H).rev() {
            pgm.extend((0..Self::W).map(|c| if free(c, r) { 254u8 } else { 0 }));
        }
        std::fs::write(dir.join("deadend.pgm"), pgm).unwrap();
        std::fs::write(
            dir.join("deadend.yaml"),
            "image: deadend.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        )
        .unwrap();
        let mut graph = format!("{} {} {} 0.05 0 0\n", Self::VERTICES.len(), Self::W, Self::H);
        for (i, &(x, y)) in Self::VERTICES.iter().enumerate() {
            let nbs: Vec<usize> = Self::EDGES
                .iter()
                .filter_map(|&(a, b)| {
                    if a == i {
                        Some(b)
                    } else if b == i {
                        Some(a)
                    } else {
                        None
                    }
                })
                .collect();
            graph += &format!("{i} {x} {y} {}", nbs.len());
            for j in nbs {
                let (u, v) = Self::VERTICES[j];
                let (dx, dy) = (u as f64 - x as f64, v as f64 - y as f64);
                // compass label (informational in the format)
                let dir = if dx.abs() > dy.abs() {
                    if dx > 0.0 { "E" } else { "W" }
                } else if dy > 0.0 {
                    "N"
                } else {
                    "S"
                };
                graph += &format!(" {j} {dir} {}", (dx * dx + dy * dy).sqrt().round());
            }
            graph += "\n";
        }
        std::fs::write(dir.join("deadend.graph"), graph).unwrap();
        let robots = workspace_root().join("scenario/robots");
        let mut toml = String::from(
            "name = \"deadend\"\ndescription = \"generated: a room with two dead-end corridors\"\nduration = \"30m\"\n\
             seed = 3\nmap = \"deadend.yaml\"\ngraph = \"deadend.graph\"\n",
        );
        // two fast robots and a slow one, starting in the room
        for (k, (start, v)) in [(0, 0.4), (5, 0.4), (2, 0.15)].into_iter().enumerate() {
            toml += &format!(
                "\n[[robots]]\nname = \"R{k}\"\nurdf = \"{}\"\nmax_velocity = {v}\nmax_acceleration = 1.0\nmass = 0.1\n\
                 sensor = \"laser\"\nstart_vertex = {start}\n",
                robots.join(format!("robot_{k}.urdf")).display()
            );
        }
        let file = dir.join("deadend.toml");
        std::fs::write(&file, toml).unwrap();
        file
    }
}

/// Robots never silently stuck: every method's team of three drives in and out of two
/// dead-end corridors (one a robot wide) for 30 simulated minutes; no robot is ever stuck (no
/// minute without progress), none gives up, no arc into a dead end is marked blocked, and both
/// dead ends are served throughout.
#[test]
fn robots_patrol_dead_end_corridors_without_getting_stuck() {
    let out = scratch("e2e-deadend");
    let scenario = DeadEndMap::write(&out);
    let run = out.join("run");
    let o = Run::scenario(&scenario).methods("saude,dtap,dtas,dtag").agents(3).output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    for t in summary["trials"].as_array().unwrap() {
        let m = t["method"].as_str().unwrap();
        assert_eq!(t["processes"]["exited_ok"], t["processes"]["started"], "{m}: {}", t["processes"]);
    }
    for trial in trials(&run) {
        let name = trial.file_name().unwrap().to_string_lossy().to_string();
        let visits = std::fs::read_to_string(trial.join("visits.csv")).unwrap();
        let mut late = [0u32; 2];
        for row in visits.lines().skip(1) {
            let f: Vec<&str> = row.split(',').collect();
            let (time, target): (f64, usize) = (f[0].parse().unwrap(), f[2].parse().unwrap());
            if target >= 6 && time > 900.0 {
                late[target - 6] += 1;
            }
        }
        assert!(late.iter().all(|&n| n >= 2), "{name}: dead ends 6, 7 visited {late:?} times after 15 min");
        for r in agent_reports(&trial) {
            let who = format!("{name} agent {}", r["agent"]);
            assert_eq!(r["exit_reason"], "final tick", "{who}");
            assert_eq!(r["stuck_s"].as_f64(), Some(0.0), "{who}: stuck");
            assert!(r.get("gave_up").is_none(), "{who}: {}", r["gave_up"]);
            assert!(r["distance_m"].as_f64().unwrap() > 50.0, "{who}: {}", r["distance_m"]);
            for b in r["arcs_blocked"].as_array().unwrap() {
                let (a, z) = (b["from"].as_u64().unwrap(), b["to"].as_u64().unwrap());
                assert!(a < 6 && z < 6, "{who}: arc {a} -> {z} into or out of a dead end marked blocked");
            }
        }
    }
}

/// `--set` reaches every agent and summary.json records each trial's effective parameters and
/// its robots' bodies: SAUDE agents told to send every message once retransmit nothing (by
/// default they repeat unanswered announces), and the robots drive.
#[test]
fn method_parameters_from_the_command_line_reach_the_agents_and_the_summary() {
    let out = scratch("e2e-set");
    let run = out.join("run");
    let o = Run::preset("grid-test")
        .methods("saude,dtag")
        .agents(3)
        .duration("3m")
        .args(["--set", "saude.window=2s", "--set", "saude.repeats=1", "--set", "saude.notice_repeats=1"])
        .args(["--set", "interference.enabled=false"])
        .output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    for t in summary["trials"].as_array().unwrap() {
        let p = &t["parameters"];
        assert_eq!(p["interference.enabled"], "false", "{t}");
        assert_eq!(t["interferences"], 0, "{t}");
        if t["method"] == "saude" {
            assert_eq!(t["protocol"]["retransmissions"], 0, "{}", t["protocol"]);
        }
        let robots = t["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 3);
        assert!(robots.iter().all(|r| r["distance_m"].as_f64().unwrap() > 1.0), "{robots:?}");
        match t["method"].as_str().unwrap() {
            "saude" => {
                assert_eq!(p["saude.window"], "2s");
                assert!(p.get("dtag.theta_nav").is_none());
            }
            _ => assert_eq!(p["dtag.theta_nav"], "-0.75"),
        }
    }
}

/// The patrolling simulator's map semantics: a `.graph` whose pixel coordinates are negative,
/// with a header offset that puts every vertex back on the map (position = px * res + offset),
/// loads and runs with every method. The grid preset's graph is shifted 172 px west and its
/// offset 12.9 m east, so every vertex keeps its position and half have negative pixels.
#[test]
fn a_graph_with_negative_pixel_coordinates_runs_with_every_method() {
    let out = scratch("e2e-negative-px");
    let files = out.join("files");
    let o = run_patrolbench(&["presets", "--write", "grid-test", files.to_str().unwrap()]);
    assert!(o.status.success(), "{}", describe(&o));
    let graph = files.join("maps/grid/grid.graph");
    let text = std::fs::read_to_string(&graph).unwrap();
    let t: Vec<&str> = text.split_whitespace().collect();
    let (n, res): (usize, f64) = (t[0].parse().unwrap(), t[3].parse().unwrap());
    let shift = 172i64;
    let mut shifted: Vec<String> = t[..6].iter().map(|s| s.to_string()).collect();
    shifted[4] = format!("{}", t[4].parse::<f64>().unwrap() + shift as f64 * res);
    let mut i = 6;
    for _ in 0..n {
        let k: usize = t[i + 3].parse().unwrap();
        shifted.push(t[i].to_string());
        shifted.push((t[i + 1].parse::<i64>().unwrap() - shift).to_string());
        shifted.extend(t[i + 2..i + 4 + 3 * k].iter().map(|s| s.to_string()));
        i += 4 + 3 * k;
    }
    assert!(shifted.iter().any(|s| s.starts_with('-')), "some pixel coordinates are negative");
    std::fs::write(&graph, shifted.join("\n") + "\n").unwrap();
    let scenario = files.join("scenarios/grid-test.toml");
    let run = out.join("run");
    let o = Run::scenario(&scenario).agents(3).duration("3m").output(&run);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&run.join("summary.json"));
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 4);
    for t in trials {
        assert_eq!(t["status"], "ok", "{t}");
        assert!(t["total_visits"].as_u64().unwrap() >= 6, "{t}");
    }
}
