//! A team across two hosts (issue 9): the world and agents 0, 1 on the main host, agents 2, 3 on
//! host `b`, each host its own iceoryx2 domain with its own bridge, the bridges connected by Zenoh
//! over loopback TCP. A lockstep run split this way must give the very same results as on one
//! host, and killing host b's bridge must cut b's agents off without stopping the others.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use integration_tests::{
    Run, assert_no_shared_memory_left, bridge, describe, deterministic_summary, read_json, scratch,
    test_scenario,
};
use serde_json::Value;

/// `patrolbench run` of SAUDE with 4 agents on the fast Cumberland scenario, plus `extra`.
fn run(dir: &Path, duration: &str, extra: &[&str]) -> std::process::Output {
    // The harness finds the bridge beside itself; make sure it is built.
    let _ = bridge();
    Run::test_scenario("cumberland-fast4.toml")
        .methods("saude")
        .agents(4)
        .duration(duration)
        .seed(42)
        .args(extra)
        .output(dir)
}

/// summary.json without the wall clock, the command line, and the process list (a split run has
/// two bridge processes more).
fn deterministic(summary: Value) -> Value {
    deterministic_summary(summary, &["processes"])
}

fn trial_dir(run: &Path) -> PathBuf {
    let summary = read_json(&run.join("summary.json"));
    run.join(summary["trials"][0]["dir"].as_str().unwrap())
}

fn assert_nothing_left(run: &Path) {
    assert_no_shared_memory_left(&trial_dir(run));
}

#[test]
fn a_lockstep_run_split_across_two_hosts_gives_the_same_visits_as_on_one() {
    let base = scratch("bridge-split");
    let (one, two) = (base.join("one-host"), base.join("two-hosts"));
    // message faults too: they are injected at the sender, so bridged traffic gets them alike
    let faults = ["--loss", "0.1", "--latency", "300ms:200ms"];
    let o = run(&one, "6m", &faults);
    assert!(o.status.success(), "{}", describe(&o));
    let mut split = faults.to_vec();
    split.extend(["--hosts", "b:2,3"]);
    let o = run(&two, "6m", &split);
    assert!(o.status.success(), "{}", describe(&o));

    let (v1, v2) =
        (std::fs::read(one.join("visits.csv")).unwrap(), std::fs::read(two.join("visits.csv")).unwrap());
    assert!(String::from_utf8_lossy(&v1).lines().count() > 20, "too few visits to compare");
    assert!(v1 == v2, "visits.csv of the split run differs from the one-host run");
    assert_eq!(
        deterministic(read_json(&two.join("summary.json"))),
        deterministic(read_json(&one.join("summary.json")))
    );

    // the traffic really crossed the bridges, every kind of it
    let h = read_json(&trial_dir(&two).join("harness.json"));
    assert_eq!(h["hosts"], "b:2,3", "{h}");
    let bridges = h["bridges"].as_array().unwrap();
    assert_eq!(bridges.len(), 2, "{h}");
    let by_host = |host: &str| bridges.iter().find(|b| b["host"] == host).unwrap_or_else(|| panic!("{h}"));
    let (main, b) = (by_host("main"), by_host("b"));
    for kind in ["clock", "poses", "scan"] {
        assert!(main["sent"][kind].as_u64().unwrap_or(0) > 100, "main sent no {kind}: {main}");
        assert_eq!(main["sent"][kind], b["received"][kind], "{main} {b}");
    }
    for kind in ["tick-done", "commands"] {
        assert!(b["sent"][kind].as_u64().unwrap_or(0) > 10, "b sent no {kind}: {b}");
        assert_eq!(b["sent"][kind], main["received"][kind], "{main} {b}");
    }
    // coordination: on the shared service (the simulation agents broadcast there), or on the
    // receiver's direct lane when it has a single receiver (with latency jitter every receiver's
    // copy is its own sample)
    let count =
        |v: &Value| v["coordination"].as_u64().unwrap_or(0) + v["coordination-to"].as_u64().unwrap_or(0);
    assert!(count(&b["sent"]) > 10 && count(&main["sent"]) > 10, "{main} {b}");
    for kind in ["coordination", "coordination-lane", "coordination-to", "wake"] {
        assert_eq!(b["sent"][kind], main["received"][kind], "{kind}: {main} {b}");
        assert_eq!(main["sent"][kind], b["received"][kind], "{kind}: {main} {b}");
    }
    assert_eq!(main["refused"], 0);
    assert!(main["partitions"].as_array().unwrap().is_empty(), "{main}");
    assert_nothing_left(&two);
}

#[test]
fn killing_host_bs_bridge_partitions_its_agents_and_the_others_keep_serving_every_target() {
    let run_dir = scratch("bridge-kill").join("run");
    let o = run(&run_dir, "30m", &["--hosts", "b:2,3", "--kill", "bridge-b@5m"]);
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("bridge-b") && stdout.contains("partition"), "{stdout}");

    let summary = read_json(&run_dir.join("summary.json"));
    let t = &summary["trials"][0];
    let deaths = t["processes"]["deaths"].as_array().unwrap();
    let bridge_death = deaths.iter().find(|d| d["name"] == "bridge-b").unwrap_or_else(|| panic!("{t}"));
    assert_eq!(bridge_death["injected"], true, "{bridge_death}");
    let how = bridge_death["how"].as_str().unwrap();
    assert!(how.contains("partition") && how.contains("agents 2, 3"), "{how}");
    // the main host's bridge saw host b go
    let h = read_json(&trial_dir(&run_dir).join("harness.json"));
    let main = h["bridges"].as_array().unwrap().iter().find(|b| b["host"] == "main").cloned().unwrap();
    let parts = main["partitions"].as_array().unwrap();
    assert_eq!(parts.len(), 1, "{main}");
    assert_eq!(parts[0]["host"], "b");
    assert_eq!(parts[0]["agents"], serde_json::json!([2, 3]));

    // agents 0 and 1 visit every one of the 40 targets after the partition; 2 and 3 nothing
    let text = std::fs::read_to_string(run_dir.join("visits.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (tc, rc, gc) = (col("time_s"), col("robot"), col("target"));
    let mut after = BTreeSet::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let time: f64 = f[tc].parse().unwrap();
        if time > 310.0 {
            assert!(
                f[rc] == "0" || f[rc] == "1",
                "robot {} visited a target after its host was cut off",
                f[rc]
            );
            after.insert(f[gc].to_string());
        }
    }
    assert_eq!(after.len(), 40, "targets visited by host main's agents after the partition: {after:?}");
    assert_nothing_left(&run_dir);
}

/// The two-machine workflow on one machine: `run --remote b` starts only the main host and prints
/// the `patrolbench join` command; running that command (in host b's own domain) completes the
/// run, with the same visits as on one host.
#[test]
fn run_remote_prints_a_join_command_that_completes_the_run_like_one_host() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};

    let base = scratch("bridge-join");
    let (one, main, b) = (base.join("one-host"), base.join("main"), base.join("b"));
    let o = run(&one, "3m", &[]);
    assert!(o.status.success(), "{}", describe(&o));

    let port = std::net::TcpListener::bind(("127.0.0.1", 0)).unwrap().local_addr().unwrap().port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let fast4 = test_scenario("cumberland-fast4.toml");
    let mut harness = Run::scenario(&fast4)
        .methods("saude")
        .agents(4)
        .duration("3m")
        .seed(42)
        .args(["--hosts", "b:2,3", "--remote", "b", "--listen", &listen])
        .command(&main)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(harness.stderr.take().unwrap());
    let mut line = String::new();
    let join_line = loop {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "the harness printed no join command");
        if line.trim_start().starts_with("patrolbench join") {
            break line.trim().to_string();
        }
    };
    assert!(join_line.contains(&format!("--connect {listen}")), "{join_line}");
    let mut args: Vec<String> = join_line
        .replace("[--faults FAULTS.toml]", "")
        .replace('\'', "")
        .split_whitespace()
        .skip(1)
        .map(str::to_string)
        .collect();
    for a in args.iter_mut() {
        if a == "SCENARIO.toml" {
            *a = fast4.clone();
        } else if a == "DIR" {
            *a = b.display().to_string();
        }
    }
    let joined = Command::new(integration_tests::patrolbench()).args(&args).output().unwrap();
    assert!(joined.status.success(), "{}", describe(&joined));
    let out = harness.wait_with_output().unwrap();
    assert!(out.status.success(), "harness: {:?}\n{}", out.status, String::from_utf8_lossy(&out.stdout));

    assert!(b.join("agent-2.json").is_file() && b.join("agent-3.json").is_file(), "host b's agent files");
    // the main host ran only its own part: the world, agents 0 and 1, and its bridge
    let summary = read_json(&main.join("summary.json"));
    let procs = &summary["trials"][0]["processes"];
    assert_eq!(procs["started"], 4, "{procs}");
    assert_eq!(procs["exited_ok"], 4, "{procs}");
    let (v1, v2) =
        (std::fs::read(one.join("visits.csv")).unwrap(), std::fs::read(main.join("visits.csv")).unwrap());
    assert!(v1 == v2, "visits.csv of the two-machine run differs from the one-host run");
    assert_nothing_left(&main);
}

/// A bridge program left over from another build would misread this build's samples (or be
/// refused by iceoryx2 deep inside a run): the harness asks it for its wire layout first and
/// stops with one message naming the program. The real bridge agrees with this build.
#[test]
fn a_bridge_program_of_another_build_is_refused_by_name_before_the_run() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("bridge-other-build");
    let stale = dir.join("stale-patrolbench-bridge");
    std::fs::write(&stale, "#!/bin/sh\necho 0123456789abcdef\n").unwrap();
    std::fs::set_permissions(&stale, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = Run::test_scenario("cumberland-fast4.toml")
        .methods("saude")
        .agents(4)
        .duration("1m")
        .args(["--hosts", "b:2,3"])
        .env("PATROLBENCH_BRIDGE", stale.to_str().unwrap())
        .output(&dir.join("run"));
    assert!(!o.status.success(), "{}", describe(&o));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("stale-patrolbench-bridge")
            && stderr.contains("wire layout")
            && !stderr.contains("panicked"),
        "{stderr}"
    );
    let real = std::process::Command::new(bridge()).arg("--wire-fingerprint").output().expect("bridge runs");
    let ours = String::from_utf8_lossy(&real.stdout).trim().to_string();
    assert!(real.status.success() && ours.len() == 16 && ours != "0123456789abcdef", "{ours}");
}
