//! Signals to the harness with real processes. SIGINT and SIGTERM stop a run of two 3-hour
//! trials (`--jobs 1`) during its second trial within 2 s of wall time: exit 130, the children
//! gone, the trial's shared memory removed, and the first trial's results written with
//! `"interrupted": true`. SIGKILL of the harness takes its world and agents with it within 3 s,
//! and the next `patrolbench run` removes the shared memory they left, saying so.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use integration_tests::{Run, read_json, scratch, shared_memory_entries_containing};

/// `patrolbench run` of `trials` trials of one agent for 3 simulated hours, in the background.
fn start_long_run(out: &Path, agents: &str, trials: &str) -> Child {
    Run::preset("grid-test")
        .methods("saude")
        .agents(agents)
        .duration("3h")
        .args(["--trials", trials, "--jobs", "1"])
        .command(out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start patrolbench")
}

/// Poll `done` every 50 ms for up to `limit`.
fn wait_for(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + limit;
    while Instant::now() < end {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    done()
}

/// Pids of live processes whose command line mentions `needle` (zombies have none).
fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(needle) && pid != std::process::id() {
            out.push((pid, cmdline));
        }
    }
    out
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) touches no memory of ours; the pid is a child of this test not reaped yet
    // (the `Child` is borrowed), so it cannot name another process.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, sig) }, 0);
}

fn output_of(child: Child) -> String {
    let o = child.wait_with_output().expect("collect output");
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn stop_run_with(sig: i32, name: &str) {
    let run = scratch(name).join("run");
    let mut child = start_long_run(&run, "1", "2");
    let first = run.join("trials/saude-1r-t1/harness.json");
    let second = run.join("trials/saude-1r-t2");
    let started =
        wait_for(Duration::from_secs(300), || first.is_file() && second.join("world.log").is_file());
    if !started {
        let _ = child.kill();
        panic!("the first trial did not finish in 300 s: {}", output_of(child));
    }
    // Let the second trial get going (its agents connected, its clock running).
    std::thread::sleep(Duration::from_millis(1500));
    let t = Instant::now();
    signal(&child, sig);
    let exited = wait_for(Duration::from_secs(10), || child.try_wait().ok().flatten().is_some());
    let took = t.elapsed();
    assert!(exited, "the harness did not stop in 10 s after signal {sig}");
    let status = child.try_wait().unwrap().unwrap();
    let output = output_of(child);
    assert!(took < Duration::from_secs(2), "signal {sig}: took {took:?} to stop\n{output}");
    assert_eq!(status.code(), Some(130), "signal {sig}\n{output}");
    assert!(output.contains("interrupted: 1 of 2 trials finished"), "{output}");

    let needle = run.to_string_lossy().into_owned();
    assert!(processes_mentioning(&needle).is_empty(), "left running: {:?}", processes_mentioning(&needle));
    let h = read_json(&second.join("harness.json"));
    assert_eq!(h["interrupted"], true, "{h}");
    let prefix = format!("pb{}_", h["run_id"]);
    assert!(shared_memory_entries_containing(&prefix).is_empty(), "{prefix} left in shared memory");

    let summary = read_json(&run.join("summary.json"));
    assert_eq!(summary["interrupted"], true, "{summary}");
    assert_eq!(summary["unfinished_trials"], serde_json::json!(["trials/saude-1r-t2"]), "{summary}");
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 1, "{summary}");
    assert_eq!(
        (trials[0]["dir"].as_str(), trials[0]["status"].as_str()),
        (Some("trials/saude-1r-t1"), Some("ok"))
    );
    assert_eq!(trials[0]["sim_seconds"], 10800.0);
    assert!(trials[0]["waiting"]["count"].as_u64().unwrap() > 0);
    let index = std::fs::read_to_string(run.join("index.html")).unwrap();
    assert!(index.contains("Interrupted (Ctrl-C or SIGTERM)"), "index.html");
}

#[test]
fn sigint_stops_a_long_run_within_2_s_and_keeps_the_finished_trial() {
    stop_run_with(libc::SIGINT, "signals-int");
}

#[test]
fn sigterm_stops_a_long_run_within_2_s_and_keeps_the_finished_trial() {
    stop_run_with(libc::SIGTERM, "signals-term");
}

#[test]
fn sigkill_of_the_harness_takes_its_children_along_and_the_next_run_cleans_up() {
    let dir = scratch("signals-kill");
    let run = dir.join("run");
    let mut child = start_long_run(&run, "2", "1");
    let needle = run.to_string_lossy().into_owned();
    let children = || processes_mentioning(&needle).into_iter().filter(|(pid, _)| *pid != child.id()).count();
    let up = wait_for(Duration::from_secs(60), || {
        children() == 3 && run.join("trials/saude-2r-t1/world.log").is_file()
    });
    assert!(up, "world and 2 agents did not start: {:?}", processes_mentioning(&needle));
    let run_id = processes_mentioning(&needle)
        .iter()
        .find_map(|(_, c)| c.split_whitespace().skip_while(|w| *w != "--run-id").nth(1).map(str::to_string))
        .expect("a child's --run-id");
    // Let them open their nodes and services.
    std::thread::sleep(Duration::from_secs(1));
    child.kill().expect("SIGKILL the harness");
    child.wait().unwrap();
    let gone = wait_for(Duration::from_secs(3), || processes_mentioning(&needle).is_empty());
    assert!(gone, "alive 3 s after the harness was killed: {:?}", processes_mentioning(&needle));

    let prefix = format!("pb{run_id}_");
    // Another harness on this machine may clean it first: then there is nothing to say.
    let left_before = !shared_memory_entries_containing(&prefix).is_empty();
    let next = Run::preset("grid-test").methods("saude").agents(1).duration("10s").output(&dir.join("next"));
    let stderr = String::from_utf8_lossy(&next.stderr);
    assert!(next.status.success(), "{stderr}");
    if left_before {
        assert!(stderr.contains(&format!("removed the shared memory of dead run {run_id}")), "{stderr}");
    }
    let left = shared_memory_entries_containing(&prefix);
    assert!(left.is_empty(), "the next run left the dead run's shared memory: {left:?}");
}
