//! Fault injection end to end through `patrolbench run` (issue 8): SAUDE under 50%
//! acknowledgement loss, SIGKILL of an agent (with and without restart), SIGKILL of the world,
//! and the message faults of the command line (bursty loss, latency with jitter, duplication,
//! reordering, a partition) all at once. Every run is lockstep, so it goes as fast as the CPU.
//! An injected death is never a failed trial: a killed agent's trial is `ok`, a killed world's
//! `no-results`, and both runs exit 0.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use integration_tests::{Run, describe, read_json, run_id_of, scratch, shared_memory_entries_containing};
use serde_json::Value;

/// `patrolbench run` on the fast four-robot Cumberland scenario with SAUDE, plus `extra`.
fn run_saude(name: &str, duration: &str, extra: &[&str]) -> (PathBuf, std::process::Output) {
    let run = scratch(name).join("run");
    let o = Run::test_scenario("cumberland-fast4.toml")
        .methods("saude")
        .agents(4)
        .duration(duration)
        .args(extra)
        .output(&run);
    (run, o)
}

fn only_trial(run: &Path) -> Value {
    let summary = read_json(&run.join("summary.json"));
    let trials = summary["trials"].as_array().expect("trials").clone();
    assert_eq!(trials.len(), 1, "{summary}");
    trials.into_iter().next().unwrap()
}

/// (time_s, robot, target) of every visit in the run-level visits.csv.
fn visits(run: &Path) -> Vec<(f64, String, u32)> {
    let text = std::fs::read_to_string(run.join("visits.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, r, g) = (col("time_s"), col("robot"), col("target"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[t].parse().unwrap(), f[r].to_string(), f[g].parse().unwrap())
        })
        .collect()
}

fn assert_no_shared_memory_left(trial_dir: &Path, trial: &Value) {
    assert!(trial["processes"].get("shared_memory_leftovers").is_none(), "{}", trial["processes"]);
    integration_tests::assert_no_shared_memory_left(trial_dir);
}

/// Duplicate allocations under lost acknowledgements must be resolved within this many sim
/// seconds: an acknowledgement timeout plus a retransmission round, and the next task-complete
/// message, are each well under a minute; two minutes is ample and still far below the 30 min run.
const DUPLICATE_BOUND_S: f64 = 120.0;

#[test]
fn saude_under_half_the_acknowledgements_lost_visits_everything_and_resolves_duplicates() {
    let (run, o) = run_saude("faults-ack50", "30m", &["--ack-loss", "0.5"]);
    assert!(o.status.success(), "{}", describe(&o));
    let t = only_trial(&run);
    assert_eq!(t["targets"], 40);
    assert_eq!(t["targets_never_visited"].as_array().unwrap().len(), 0, "{}", t["targets_never_visited"]);
    assert_eq!(t["processes"]["started"], 5, "{}", t["processes"]);
    assert_eq!(t["processes"]["exited_ok"], 5, "{}", t["processes"]);
    assert_eq!(t["processes"]["died"], 0, "{}", t["processes"]);
    // the fault really happened, and the protocol noticed
    assert!(t["faults"]["dropped"].as_u64().unwrap() > 50, "{}", t["faults"]);
    let p = &t["protocol"];
    assert!(p["retransmissions"].as_u64().unwrap() > 0, "{p}");
    let dups = p.get("duplicates").and_then(|d| d.as_array()).cloned().unwrap_or_default();
    assert_eq!(p["duplicate_allocations"].as_u64().unwrap(), dups.len() as u64, "{p}");
    for d in &dups {
        let (from, until) = (d["from_s"].as_f64().unwrap(), d["until_s"].as_f64().unwrap());
        assert!(until - from <= DUPLICATE_BOUND_S, "duplicate allocation lasted {} s: {d}", until - from);
        assert!(until < 1800.0, "a duplicate allocation was still open at the end: {d}");
    }
    assert!(p["duplicate_longest_s"].as_f64().unwrap() <= DUPLICATE_BOUND_S, "{p}");
    // no target waited longer than the whole run (sanity of the metric) and it is reported
    let longest = p["longest_wait_s"].as_f64().unwrap();
    assert!(longest > 0.0 && longest < 1800.0, "{p}");
    assert_no_shared_memory_left(&run.join(t["dir"].as_str().unwrap()), &t);
}

#[test]
fn after_one_agent_is_killed_the_other_three_visit_every_target() {
    let (run, o) = run_saude("faults-kill", "30m", &["--kill", "1@10m"]);
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("injected") && stdout.contains("agent-1"), "{stdout}");
    let t = only_trial(&run);
    let procs = &t["processes"];
    assert_eq!(procs["started"], 5, "{procs}");
    assert_eq!(procs["died"], 1, "{procs}");
    assert_eq!(procs["exited_ok"], 4, "{procs}");
    let deaths = procs["deaths"].as_array().unwrap();
    assert_eq!(deaths.len(), 1, "{procs}");
    assert_eq!(deaths[0]["name"], "agent-1");
    assert_eq!(deaths[0]["injected"], true);
    assert!(deaths[0]["how"].as_str().unwrap().contains("signal 9"), "{procs}");
    assert_eq!(t["faults"]["crashes"], 1);
    assert_eq!(t["status"], "ok", "an injected crash is the experiment, not a failure: {t}");

    let all = visits(&run);
    let after: BTreeSet<u32> =
        all.iter().filter(|(time, robot, _)| *time >= 600.0 && robot != "1").map(|v| v.2).collect();
    assert_eq!(after.len(), 40, "targets visited by the three survivors after the crash: {after:?}");
    assert!(
        !all.iter().any(|(time, robot, _)| *time > 601.0 && robot == "1"),
        "the killed robot kept visiting targets"
    );
    assert_no_shared_memory_left(&run.join(t["dir"].as_str().unwrap()), &t);
}

#[test]
fn a_killed_agent_restarted_later_rejoins_the_run() {
    let (run, o) = run_saude("faults-restart", "8m", &["--kill", "2@2m:3m"]);
    assert!(o.status.success(), "{}", describe(&o));
    let t = only_trial(&run);
    let dir = run.join(t["dir"].as_str().unwrap());
    let restarted = read_json(&dir.join("agent-2-restarted.json"));
    assert_eq!(restarted["restarted"], true);
    assert_eq!(restarted["exit_reason"], "final tick", "{restarted}");
    assert!(restarted["tasks"]["targets_reached"].as_u64().unwrap() > 0, "{}", restarted["tasks"]);
    let procs = &t["processes"];
    assert_eq!(procs["started"], 6, "{procs}");
    assert_eq!(procs["died"], 1, "{procs}");
    assert_eq!(procs["deaths"][0]["injected"], true, "{procs}");
    assert!(
        visits(&run).iter().any(|(time, robot, _)| *time > 190.0 && robot == "2"),
        "no visit after restart"
    );
    assert_no_shared_memory_left(&dir, &t);
}

#[test]
fn when_the_world_is_killed_the_agents_exit_cleanly_and_the_harness_reports_it() {
    let (run, o) = run_saude("faults-world", "5m", &["--kill", "world@1m"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked"), "{}", describe(&o));
    assert!(stdout.contains("injected") && stdout.contains("world"), "{}", describe(&o));
    assert!(stdout.contains("no results"), "{}", describe(&o));
    // No results by design is not a failure: the run exits 0, and the trial says why.
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let t = only_trial(&run);
    assert_eq!(t["status"], "no-results", "{t}");
    assert!(t["failure"]["reason"].as_str().unwrap().contains("on purpose"), "{t}");
    assert_eq!(t["waiting"]["count"], 0, "{t}");
    let dir = run.join("trials/saude-4r-t1");
    for agent in 0..4 {
        let report = read_json(&dir.join(format!("agent-{agent}.json")));
        assert!(report["exit_reason"].as_str().unwrap().starts_with("world gone"), "agent {agent}: {report}");
        assert!(report["sim_seconds"].as_f64().unwrap() < 120.0, "agent {agent}: {report}");
    }
    assert!(!stdout.contains("DIED"), "an agent died instead of exiting: {}", describe(&o));
    let prefix = format!("pb{}_", run_id_of(&dir));
    let h = read_json(&dir.join("harness.json"));
    assert_eq!(h["world_ok"], false, "{h}");
    assert_eq!(h["deaths"][0]["process"], "world", "{h}");
    assert_eq!(h["deaths"][0]["injected"], true, "{h}");
    assert!(shared_memory_entries_containing(&prefix).is_empty(), "{prefix} left in shared memory");
}

#[test]
fn message_faults_from_the_command_line_all_take_effect() {
    let (run, o) = run_saude(
        "faults-mix",
        "4m",
        &[
            "--burst-loss",
            "0.2:4",
            "--latency",
            "1s:800ms",
            "--duplicate",
            "0.1",
            "--reorder",
            "0.1",
            "--partition",
            "0,1@60s-120s",
        ],
    );
    assert!(o.status.success(), "{}", describe(&o));
    let t = only_trial(&run);
    let f = &t["faults"];
    for key in ["dropped", "delayed", "duplicated", "reordered", "partitioned"] {
        assert!(f[key].as_u64().unwrap() > 0, "{key}: {f}");
    }
    assert_eq!(t["processes"]["died"], 0, "{}", t["processes"]);
    assert!(t["waiting"]["count"].as_u64().unwrap() > 0, "{}", t["waiting"]);
    let faults_toml = std::fs::read_to_string(run.join("faults.toml")).unwrap();
    assert!(faults_toml.contains("gilbert-elliott") && faults_toml.contains("partitions"), "{faults_toml}");
}

#[test]
fn a_sweep_runs_one_experiment_per_level_and_writes_its_summary_and_figure() {
    let (run, o) = run_saude("faults-sweep", "2m", &["--sweep", "ack-loss=0,0.9"]);
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("sweep of ack-loss") && stdout.contains("duplicates"), "{stdout}");
    let sweep = read_json(&run.join("sweep.json"));
    assert_eq!(sweep["fault"], "ack-loss");
    let points = sweep["points"].as_array().unwrap();
    assert_eq!(points.len(), 2, "{sweep}");
    for (p, level) in points.iter().zip([0.0, 0.9]) {
        assert_eq!(p["level"].as_f64().unwrap(), level);
        let sub = run.join(p["dir"].as_str().unwrap());
        let t = only_trial(&sub);
        assert_eq!(p["waiting_mean_s"], t["waiting"]["mean"], "{p}");
        assert!(p["duplicate_allocations"].is_u64(), "{p}");
    }
    // the 90 % level really lost acknowledgements, the 0 % level none
    let dropped = |dir: &str| only_trial(&run.join(dir))["faults"]["dropped"].as_u64().unwrap();
    assert_eq!(dropped("ack-loss-0"), 0);
    assert!(dropped("ack-loss-0.9") > 0);
    let svg = std::fs::read_to_string(run.join("sweep.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("duplicate allocations"), "sweep.svg");
}
