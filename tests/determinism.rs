//! Determinism (issue 8): three lockstep runs of the same scenario, seed and faults (message
//! faults and the SIGKILL of an agent, which the agent carries out on a tick boundary) give a
//! byte-identical `visits.csv` and the same `summary.json` once its wall-clock fields (and the
//! command line, which names the output folder) are set aside.

use integration_tests::{Run, describe, deterministic_summary, read_json, scratch};

#[test]
fn three_identical_lockstep_runs_with_faults_give_identical_results() {
    let base = scratch("determinism");
    let mut visits = Vec::new();
    let mut summaries = Vec::new();
    for i in 0..3 {
        let run = base.join(format!("run-{i}"));
        let o = Run::test_scenario("cumberland-fast4.toml")
            .methods("saude")
            .agents(4)
            .duration("6m")
            .seed(42)
            .args(["--loss", "0.1", "--ack-loss", "0.3", "--latency", "300ms:200ms"])
            .args(["--duplicate", "0.05", "--reorder", "0.05", "--kill", "1@3m"])
            .output(&run);
        assert!(o.status.success(), "{}", describe(&o));
        visits.push(std::fs::read(run.join("visits.csv")).unwrap());
        summaries.push(deterministic_summary(read_json(&run.join("summary.json")), &[]));
    }
    let rows = String::from_utf8_lossy(&visits[0]).lines().count();
    assert!(rows > 20, "too few visits to compare: {rows}");
    let faults = &summaries[0]["trials"][0]["faults"];
    assert!(faults["dropped"].as_u64().unwrap() > 0 && faults["delayed"].as_u64().unwrap() > 0, "{faults}");
    let procs = &summaries[0]["trials"][0]["processes"];
    assert_eq!(procs["died"], 1, "{procs}");
    assert_eq!(procs["deaths"][0]["injected"], true, "{procs}");
    for i in 1..3 {
        assert!(visits[i] == visits[0], "visits.csv of run {i} differs from run 0");
        assert_eq!(summaries[i], summaries[0], "deterministic summary of run {i} differs from run 0");
    }
}
