//! `patrolbench latency` end to end: a 2-agent run of 50 negotiations across real processes
//! prints the table with raw-transport ratios, writes latency.json, .hgrm files and the SVG,
//! leaves nothing in shared memory; bad options get one clear message and exit code 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn patrolbench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_patrolbench")).args(args).output().expect("patrolbench runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pb-latency-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Run `patrolbench latency ARGS --out OUT`, require success, and return its latency.json.
fn latency_json(args: &[&str], out: &Path) -> serde_json::Value {
    let out_s = out.display().to_string();
    let run = patrolbench(&[&["latency"], args, &["--out", &out_s]].concat());
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{args:?}: {stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    let text = std::fs::read_to_string(out.join("latency.json")).expect("latency.json");
    serde_json::from_str(&text).expect("latency.json parses")
}

fn row<'a>(rows: &'a [serde_json::Value], metric: &str, agents: u64) -> &'a serde_json::Value {
    rows.iter()
        .find(|r| r["metric"] == metric && r["agents"] == agents)
        .unwrap_or_else(|| panic!("no row {metric} N={agents}"))
}

/// Run ids this test's child processes used: every run's entries start with `pb<run id>_`.
fn our_leftovers(pid: u32) -> Vec<String> {
    bus::cleanup::runs_with_leftovers()
        .into_iter()
        .filter(|(run, _)| run >> 24 == pid as u64)
        .flat_map(|(run, host)| bus::cleanup::leftovers_in(run, &host).unwrap_or_default())
        .collect()
}

#[test]
fn two_agent_latency_run_writes_every_figure_beside_the_raw_transport() {
    let out = scratch("run");
    let out_s = out.display().to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_patrolbench"))
        .args(["latency", "--agents", "2", "--rounds", "50", "--out", &out_s])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("patrolbench runs");
    let pid = child.id();
    let status = child.wait().expect("waits");
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().expect("stdout"), &mut stdout).expect("utf-8");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().expect("stderr"), &mut stderr).expect("utf-8");
    assert!(status.success(), "exit {status}\nstdout:\n{stdout}\nstderr:\n{stderr}");

    // The table: every metric, with ratios against the raw transport.
    for metric in [
        "raw_pingpong",
        "raw_fanout",
        "announce_to_first_offer",
        "announce_to_all_offers",
        "announce_to_ack",
        "path_update",
    ] {
        assert!(stdout.lines().any(|l| l.starts_with(metric)), "table lacks {metric}:\n{stdout}");
    }
    let ack_line = stdout.lines().find(|l| l.starts_with("announce_to_ack")).expect("ack row");
    assert!(!ack_line.trim_end().ends_with('-'), "the ack row has a ratio: {ack_line}");
    assert!(stdout.contains("target: announce_to_first_offer N=2"), "{stdout}");
    assert!(stdout.contains("announce_to_ack N=2 (three one-way hops)"), "{stdout}");

    // latency.json: the design.md contract.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).expect("latency.json"))
            .expect("json");
    let rows = json["rows"].as_array().expect("rows array");
    for r in rows {
        for field in ["agents", "metric", "p50_us", "p99_us", "p999_us", "max_us"] {
            assert!(!r[field].is_null(), "row lacks {field}: {r}");
        }
    }
    for (metric, raw) in [
        ("announce_to_first_offer", "raw_pingpong"),
        ("announce_to_ack", "raw_pingpong"),
        ("announce_to_all_offers", "raw_fanout"),
    ] {
        let r = row(rows, metric, 2);
        assert!(r["count"].as_u64().expect("count") >= 40, "most of 50 negotiations measured: {r}");
        assert_eq!(r["raw_metric"], raw, "{r}");
        let p50 = r["p50_us"].as_f64().expect("p50");
        let raw_p50 = r["raw_p50_us"].as_f64().expect("raw p50");
        let ratio = r["ratio_p50"].as_f64().expect("ratio p50");
        assert!(p50 > 0.0 && raw_p50 > 0.0, "{r}");
        assert!((ratio - p50 / raw_p50).abs() < 1e-6, "ratio is p50 / raw p50: {r}");
        assert!(r["ratio_p99"].as_f64().is_some(), "{r}");
        assert!(r["p50_us"].as_f64() <= r["p99_us"].as_f64() && r["p99_us"].as_f64() <= r["max_us"].as_f64());
    }
    assert!(row(rows, "path_update", 2)["count"].as_u64().expect("count") > 0);
    // --cpus auto: the ping-pong and the team of 2 take turns, so each runs on one CPU, and a
    // baseline and the figures compared with it always share their CPUs.
    for r in rows {
        let cpus = r["cpus"].as_str().unwrap_or_else(|| panic!("row lacks cpus: {r}"));
        assert!(!cpus.is_empty() && !cpus.contains(','), "one CPU: {r}");
    }
    assert_eq!(row(rows, "raw_fanout", 2)["cpus"], row(rows, "announce_to_all_offers", 2)["cpus"]);
    assert_eq!(json["teams"][0]["overflowed"], 0);
    // Ten blocks by default, pooled: every raw round trip of every block is in the figure,
    // each block left its own records, and each block's ratios are reported.
    assert_eq!(json["options"]["blocks"], 10);
    assert_eq!(row(rows, "raw_pingpong", 2)["count"], 50, "5 per block, pooled");
    for b in 0..10 {
        assert!(out.join(format!("blocks/{b}/agents-n2/latency-agent-1.json")).is_file(), "block {b}");
    }
    let blocks = json["teams"][0]["block_ratios"].as_array().expect("block ratios");
    assert_eq!(blocks.len(), 10);
    // Each block's ratio is the quotient of the block's own p50s, which are reported beside it.
    for b in blocks {
        let [ours, raw] = ["round_trip_p50_us", "raw_pingpong_p50_us"].map(|k| b[k].as_f64().expect(k));
        let ratio = b["round_trip"].as_f64().expect("round trip ratio");
        assert!(ours > 0.0 && raw > 0.0 && (ratio - ours / raw).abs() < 1e-9, "{b}");
        let [ours, raw] = ["all_offers_p50_us", "raw_fanout_p50_us"].map(|k| b[k].as_f64().expect(k));
        let ratio = b["all_offers"].as_f64().expect("all offers ratio");
        assert!(ours > 0.0 && raw > 0.0 && (ratio - ours / raw).abs() < 1e-9, "{b}");
    }
    // One announcer by default (the raw fan-out's shape): agent 0 announced every round.
    assert_eq!(json["options"]["announcers"], "one");
    for b in 0..10 {
        let [a0, a1] =
            [0, 1].map(|i| announces(&out.join(format!("blocks/{b}/agents-n2/latency-agent-{i}.json"))));
        assert_eq!((a0, a1), (25, 0), "block {b}: 20 warm-up + 5 measured rounds, all by agent 0");
    }
    assert!(stdout.contains("N=2: per block (p50 ratios): round trip / ping-pong "), "{stdout}");
    assert!(stdout.contains("N=2: per block (p50 us, ours/raw): round trip "), "{stdout}");

    // Percentile files and the figure.
    for metric in [
        "raw_pingpong",
        "raw_fanout",
        "announce_to_first_offer",
        "announce_to_all_offers",
        "announce_to_ack",
        "path_update",
    ] {
        let p = out.join(format!("hgrm/{metric}-n2.hgrm"));
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(text.contains("Percentile") && text.contains("#[Max"), "{}:\n{text}", p.display());
    }
    let svg = std::fs::read_to_string(out.join("latency.svg")).expect("latency.svg");
    assert!(svg.starts_with("<svg") && svg.contains("announce_to_ack"));

    assert!(our_leftovers(pid).is_empty(), "shared memory left: {:?}", our_leftovers(pid));
    let _ = std::fs::remove_dir_all(&out);
}

/// How many negotiations an agent's latency record says it announced.
fn announces(file: &Path) -> usize {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let rec: serde_json::Value = serde_json::from_str(&text).expect("agent record");
    rec["announces"].as_array().map_or(0, Vec::len)
}

#[test]
fn rotating_announcers_take_turns_and_every_negotiation_completes() {
    let out = scratch("rotate");
    let args =
        ["--agents", "3", "--rounds", "12", "--warmup", "0", "--blocks", "1", "--announcers", "rotate"];
    let json = latency_json(&args, &out);
    assert_eq!(json["options"]["announcers"], "rotate");
    let per_agent = [0, 1, 2].map(|i| announces(&out.join(format!("agents-n3/latency-agent-{i}.json"))));
    assert_eq!(per_agent, [4, 4, 4], "round r is announced by agent r mod 3");
    assert_eq!(json["teams"][0]["incomplete"], 0, "{}", json["teams"][0]);
    let _ = std::fs::remove_dir_all(&out);
}

fn assert_usage_error(args: &[&str], needle: &str) {
    let out = patrolbench(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(needle), "{args:?}: expected '{needle}' in: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_options_are_named_with_exit_code_2() {
    let out = scratch("bad");
    let o = out.display().to_string();
    assert_usage_error(&["latency", "--agents", "1", "--out", &o], "--agents");
    assert_usage_error(&["latency", "--agents", "2,x", "--out", &o], "--agents");
    assert_usage_error(&["latency", "--agents", "129", "--out", &o], "--agents");
    assert_usage_error(&["latency", "--rounds", "0", "--out", &o], "--rounds");
    assert_usage_error(&["latency", "--blocks", "0", "--out", &o], "--blocks");
    assert_usage_error(&["latency", "--rounds", "3", "--blocks", "4", "--out", &o], "--blocks");
    assert_usage_error(&["latency", "--loss", "1.5", "--out", &o], "--loss");
    assert_usage_error(&["latency", "--ack-loss=-0.1", "--out", &o], "--ack-loss");
    assert_usage_error(&["latency", "--latency", "fast", "--out", &o], "--latency");
    assert_usage_error(&["latency", "--frobnicate"], "--frobnicate");
    assert_usage_error(&["latency", "--cpus", "fast", "--out", &o], "--cpus");
    assert_usage_error(&["latency", "--announcers", "sometimes", "--out", &o], "--announcers");
    assert_usage_error(&["latency", "--cpus", "99999", "--out", &o], "--cpus");
    let _ = std::fs::remove_dir_all(&out);
    // A folder that is not empty is refused.
    let full = scratch("full");
    std::fs::create_dir_all(&full).expect("mkdir");
    std::fs::write(full.join("x"), "x").expect("write");
    assert_usage_error(&["latency", "--out", &full.display().to_string()], "--out");
    let _ = std::fs::remove_dir_all(Path::new(&full));
}

#[test]
fn lost_acknowledgements_leave_winners_without_an_ack_and_the_run_still_ends() {
    let out = scratch("ackloss");
    let json = latency_json(
        &["--agents", "2", "--rounds", "10", "--blocks", "5", "--warmup", "0", "--ack-loss", "1"],
        &out,
    );
    let team = &json["teams"][0];
    assert_eq!(team["with_winner"], 10, "{team}");
    assert_eq!(team["acks_received"], 0, "every ack (and its retransmissions) is dropped: {team}");
    assert_eq!(team["incomplete"], 10, "{team}");
    let rows = json["rows"].as_array().expect("rows");
    assert_eq!(row(rows, "announce_to_ack", 2)["count"], 0);
    assert!(row(rows, "announce_to_first_offer", 2)["count"].as_u64() == Some(10));
    let _ = std::fs::remove_dir_all(&out);
}

/// `--bridged`: the same team once more with agent 1 on host `b` behind the Zenoh bridge; every
/// negotiation completes across it, and neither host's domain keeps anything in shared memory.
#[test]
fn bridged_latency_run_reports_the_round_trip_across_the_bridge_beside_the_local_one() {
    let bridge = std::path::Path::new(env!("CARGO_BIN_EXE_patrolbench")).with_file_name("patrolbench-bridge");
    if !bridge.is_file() {
        // `cargo nextest run --workspace` builds it (package bridge has integration tests).
        let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .args(["build", "-q", "-p", "bridge", "--bin", "patrolbench-bridge"])
            .status()
            .expect("cargo build");
        assert!(status.success() && bridge.is_file(), "patrolbench-bridge could not be built");
    }
    let out = scratch("bridged");
    let child = Command::new(env!("CARGO_BIN_EXE_patrolbench"))
        .args([
            "latency",
            "--agents",
            "2",
            "--rounds",
            "30",
            "--blocks",
            "5",
            "--warmup",
            "5",
            "--bridged",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("patrolbench runs");
    let pid = child.id();
    let output = child.wait_with_output().expect("waits");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    let local = row(rows, "announce_to_first_offer", 2);
    let bridged = row(rows, "bridged_announce_to_first_offer", 2);
    assert_eq!(bridged["count"], 30, "{bridged}");
    assert_eq!(row(rows, "bridged_announce_to_ack", 2)["count"], 30);
    assert!(stdout.lines().any(|l| l.starts_with("bridged_announce_to_ack")), "{stdout}");
    // the bridged round trip crosses two bridges each way: it cannot beat the local one
    assert!(bridged["p50_us"].as_f64().unwrap() > local["p50_us"].as_f64().unwrap(), "{bridged} vs {local}");
    assert!(out.join("bridges-n2/bridge-b.json").is_file() && out.join("agents-n2-bridged").is_dir());
    let left = our_leftovers(pid);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}
