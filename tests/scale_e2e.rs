//! `patrolbench scale` end to end: a real sweep of 6 and 12 agents (the world alone with
//! scripted robots, then the full lockstep run, per team size) whose `scale.json` figures are
//! checked against the files of the ok trials they came from; a sweep whose agents fail shows
//! no figure and exits 3; bad options exit 2 naming the option and leave no folder.

use integration_tests::{describe, read_json, run_patrolbench, scratch};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// The full run's figures of one row against its trial's own files.
fn check_full(base: &Path, row: &Value, agents: usize) {
    let full = &row["full"];
    assert_eq!(full["status"], "ok", "{full}");
    let f = &full["figures"];
    let trial = base.join(full["dir"].as_str().unwrap());
    assert_eq!(full["dir"], format!("full-{agents}r"));
    let harness = read_json(&trial.join("harness.json"));
    assert_eq!(harness["status"], "ok", "the figures come from an ok trial");
    let world = read_json(&trial.join("world.json"));
    assert_eq!(world["seed"], row["seed"]);
    assert_eq!(num(f, "sim_seconds"), 30.0);
    let timing = read_json(&trial.join("world-timing.json"));
    let rtf = num(&world, "sim_seconds") / num(&timing, "loop_wall_seconds");
    assert!((num(f, "realtime_factor") - rtf).abs() < 1e-9 * rtf, "{f}");
    assert!(num(f, "realtime_factor_with_startup") < num(f, "realtime_factor"), "{f}");
    let usage = harness["process_usage"].as_array().unwrap().clone();
    let agent_rss: Vec<f64> = usage
        .iter()
        .filter(|u| u["name"].as_str().unwrap().starts_with("agent-"))
        .map(|u| num(u, "max_rss_kib") / 1024.0)
        .collect();
    assert_eq!(agent_rss.len(), agents);
    let max = agent_rss.iter().copied().fold(0.0, f64::max);
    assert_eq!(num(&f["agent_peak_rss_mib"], "max"), max);
    assert!(num(&f["agent_peak_rss_mib"], "mean") <= max && max > 1.0, "{f}");
    assert!(num(&f["agent_cpu_seconds"], "mean") > 0.0, "{f}");
    let tick = &f["world_per_control_tick_ms"];
    for phase in ["cpu", "physics", "sensors", "publishing", "waiting"] {
        assert!(num(tick, phase) > 0.0, "{phase}: {tick}");
    }
    assert_eq!(num(tick, "driver"), 0.0, "{tick}");
    let never = world["targets_never_visited"].as_array().unwrap();
    assert_eq!(f["all_targets_visited"], never.is_empty(), "{f}");
}

fn check_world_alone(base: &Path, row: &Value, agents: usize) {
    let w = &row["world_alone"];
    assert_eq!(w["status"], "ok", "{w}");
    assert_eq!(w["dir"], format!("world-{agents}r"));
    let world = read_json(&base.join(format!("world-{agents}r/world.json")));
    assert_eq!(world["seed"], row["seed"], "the world alone runs the trial's seed");
    assert_eq!(world["team"].as_array().unwrap().len(), agents);
    let f = &w["figures"];
    assert_eq!(num(f, "sim_seconds"), 30.0);
    assert!(num(f, "world_cpu_seconds") > 0.0 && num(f, "world_peak_rss_mib") > 1.0, "{f}");
    let tick = &f["world_per_control_tick_ms"];
    assert_eq!((num(tick, "publishing"), num(tick, "waiting")), (0.0, 0.0), "{tick}");
    assert!(num(tick, "driver") > 0.0 && num(tick, "sensors") > 0.0, "{tick}");
    let ratio = num(row, "overhead_ratio");
    let expected = num(&row["full"]["figures"], "realtime_factor") / num(f, "realtime_factor");
    assert!((ratio - expected).abs() < 1e-9 * expected, "{row}");
}

#[test]
fn a_sweep_of_6_and_12_agents_measures_both_runs_from_ok_trials() {
    let base = scratch("scale-sweep");
    let out = base.join("out");
    let o = run_patrolbench(&[
        "scale",
        "--agents",
        "6,12",
        "--duration",
        "30s",
        "--seed",
        "5",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("full RTF") && !stdout.contains("FAILED"), "{stdout}");
    let s = read_json(&out.join("scale.json"));
    assert_eq!((s["method"].as_str(), s["clock"].as_str()), (Some("saude"), Some("lockstep")));
    assert_eq!(num(&s, "duration_seconds"), 30.0);
    assert!(s["max_team"].as_u64().unwrap() >= 12, "{}", s["max_team"]);
    assert_eq!(s["interrupted"], false);
    let rows = s["rows"].as_array().unwrap();
    assert_eq!(rows.iter().map(|r| r["agents"].as_u64().unwrap()).collect::<Vec<_>>(), [6, 12]);
    for r in rows {
        let n = r["agents"].as_u64().unwrap() as usize;
        check_full(&out, r, n);
        check_world_alone(&out, r, n);
    }
    let svg = std::fs::read_to_string(out.join("scale.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("world alone"), "{}", &svg[..svg.len().min(200)]);
}

#[test]
fn a_sweep_whose_agents_fail_shows_no_figure_and_exits_3() {
    let base = scratch("scale-failed");
    let out = base.join("out");
    let o = Command::new(integration_tests::patrolbench())
        .args(["scale", "--agents", "2", "--duration", "5s", "--quiet", "--out", out.to_str().unwrap()])
        .env("PATROLBENCH_TEST_AGENT_EXIT", "saude:all:2")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let row = stdout.lines().find(|l| l.trim_start().starts_with("2 ")).expect("a row for 2 agents");
    let cells: Vec<&str> = row.split_whitespace().collect();
    assert_eq!(cells[1], "failed", "no real-time factor for a failed run: {row}");
    assert!(cells[2].ends_with('x'), "the world alone's is shown: {row}");
    assert!(stdout.contains("FAILED: 2 agents, full run: agent-"), "{stdout}");
    let s = read_json(&out.join("scale.json"));
    let r = &s["rows"][0];
    assert_eq!(r["full"]["status"], "failed");
    assert!(r["full"]["figures"].is_null() && r["overhead_ratio"].is_null(), "{r}");
    assert!(r["full"]["failure"].as_str().unwrap().contains("exited with status 2"), "{r}");
    assert_eq!(r["world_alone"]["status"], "ok", "the world alone has no agents to fail");
}

#[test]
fn bad_options_exit_2_naming_the_option_and_leave_nothing() {
    let base = scratch("scale-bad");
    for (args, option) in [
        (&["--agents", "0"][..], "--agents"),
        (&["--agents", "6,1000"], "--agents"),
        (&["--agents", "6,six"], "--agents"),
        (&["--duration", "0s"], "--duration"),
        (&["--method", "greedy"], "--method"),
        (&["--preset", "nonesuch"], "--preset"),
    ] {
        let out = base.join("out");
        let mut list = vec!["scale"];
        list.extend_from_slice(args);
        list.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = run_patrolbench(&list);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.starts_with(&format!("patrolbench scale: {option}")), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "one message: {stderr}");
        assert!(!out.exists(), "{args:?} left {}", out.display());
    }
}

#[test]
fn a_repeated_sweep_keeps_every_measurement_and_shows_the_one_with_the_median_ratio() {
    let base = scratch("scale-repeat");
    let out = base.join("out");
    let args =
        ["scale", "--agents", "6", "--duration", "10s", "--repeat", "3", "--seed", "5", "--quiet", "--out"];
    let o = run_patrolbench(&[&args[..], &[out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("ratio range"), "{}", describe(&o));
    let s = read_json(&out.join("scale.json"));
    assert_eq!(s["repeat"], 3);
    let row = &s["rows"][0];
    let repeats = row["repeats"].as_array().unwrap();
    assert_eq!(repeats.len(), 3);
    let mut ratios = Vec::new();
    for (k, p) in repeats.iter().enumerate() {
        assert_eq!(p["full"]["dir"], format!("full-6r-{}", k + 1));
        assert_eq!(p["world_alone"]["dir"], format!("world-6r-{}", k + 1));
        assert_eq!((&p["full"]["status"], &p["world_alone"]["status"]), (&"ok".into(), &"ok".into()), "{p}");
        assert!(out.join(format!("full-6r-{}/visits.csv", k + 1)).is_file());
        ratios.push((num(p, "overhead_ratio"), p["full"]["dir"].clone()));
    }
    ratios.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(num(row, "overhead_ratio"), ratios[1].0, "the median of three");
    assert_eq!(row["full"]["dir"], ratios[1].1, "the row's figures are that measurement's");

    let o = run_patrolbench(&["scale", "--repeat", "0", "--out", base.join("zero").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--repeat"), "{}", describe(&o));
    assert!(!base.join("zero").exists());
}
