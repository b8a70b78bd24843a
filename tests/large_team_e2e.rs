//! A team of 128 agent processes (the bus's largest) on the default scenario: every agent
//! starts, answers every tick and reports; the trial is `ok`, robots move, and the run leaves
//! nothing in /dev/shm. At this size a per-agent node listing or iceoryx2's automatic dead-node
//! scans (each cubic in the team) stall the run for good, so this is their regression test.

use integration_tests::*;

#[test]
fn a_team_of_128_agents_runs_to_the_end_and_every_trial_is_ok() {
    let out = scratch("large-team");
    let o = Run::default_scenario().methods("saude").agents(128).duration("20s").seed(42).output(&out);
    assert!(o.status.success(), "{}", describe(&o));
    let summary = read_json(&out.join("summary.json"));
    let trial = &summary["trials"][0];
    assert_eq!(trial["status"], "ok", "{trial}");
    assert_eq!(trial["agents"], 128);
    let dir = trials(&out).pop().expect("a trial folder");
    let reports = agent_reports(&dir);
    assert_eq!(reports.len(), 128, "every agent wrote its report");
    for r in &reports {
        let sim = r["sim_seconds"].as_f64().unwrap();
        assert!(sim >= 19.9, "agent {} stopped at {sim} s of 20", r["agent"]);
    }
    let moved =
        trial["robots"].as_array().unwrap().iter().filter(|r| r["distance_m"].as_f64() > Some(0.5)).count();
    // 40 targets for 128 robots: most robots wait for a task, but those that win one drive.
    assert!(moved >= 16, "only {moved} of 128 robots drove more than 0.5 m");
    assert_no_shared_memory_left(&dir);
}
