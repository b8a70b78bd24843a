//! A small synthetic run folder, written the way the world process and the harness write theirs:
//! 2 and 3 robots, methods SAUDE and DTAG, 2 trials each, a 4-target square graph (10 m sides).
//! Waiting times follow a fixed arithmetic pattern (no randomness) with SAUDE faster than DTAG.

#![allow(dead_code)]

use patrolbench::results::{
    FaultCounters, LatencyPercentiles, ProcessCounters, ProcessDeath, RunInfo, ScenarioInfo, TrialRecord,
    trial_dir,
};
use patrolbench::stats::{Summary, median};
use scenario::graph::PatrolGraph;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh empty folder under the system temp dir, unique per process and call.
pub fn fresh_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "patrolbench-test-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A square of 4 vertices, 10 m sides (resolution 0.1 m/px, arcs of 100 px).
pub fn square_graph() -> PatrolGraph {
    let text = "4\n200 200\n0.1\n0 0\n\
0\n50 50\n2\n1\nE\n100\n3\nN\n100\n\
1\n150 50\n2\n0\nW\n100\n2\nN\n100\n\
2\n150 150\n2\n1\nS\n100\n3\nW\n100\n\
3\n50 150\n2\n2\nE\n100\n0\nS\n100\n";
    scenario::graph::parse(text, Path::new("square.graph")).unwrap()
}

pub const METHODS: [&str; 2] = ["dtag", "saude"];
pub const TEAMS: [u32; 2] = [2, 3];
pub const TRIALS: u32 = 2;
pub const SIM_SECONDS: f64 = 1800.0;

/// The visits of one trial: target g is visited at times that drift with the trial and method.
fn visits(method: &str, agents: u32, trial: u32) -> Vec<(f64, u32, u32)> {
    let period = if method == "saude" { 90.0 } else { 140.0 } * 2.0 / agents as f64;
    let mut out = Vec::new();
    for g in 0..4u32 {
        let mut t = 5.0 + 7.0 * g as f64 + trial as f64;
        let mut k = 0u32;
        while t < SIM_SECONDS {
            out.push((t, k % agents, g));
            // A fixed wobble so that intervals differ: -20 %, 0, +20 %, +40 %.
            t += period * (0.8 + 0.2 * ((k + g + trial) % 4) as f64);
            k += 1;
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    out
}

/// Writes one trial folder (visits.csv, timeseries.csv, world.json) and returns its intervals.
pub fn write_trial(run: &Path, method: &str, agents: u32, trial: u32) {
    let dir = run.join(trial_dir(method, agents, trial));
    std::fs::create_dir_all(&dir).unwrap();
    let mut last = [None::<f64>; 4];
    let mut csv = String::from("time_s,robot,target,interval_s,interferences,kind\n");
    let mut intervals: Vec<(f64, f64)> = Vec::new();
    let mut per_target: Vec<Vec<f64>> = vec![Vec::new(); 4];
    let mut counts = [0u64; 4];
    for (i, (t, robot, g)) in visits(method, agents, trial).into_iter().enumerate() {
        let interval = last[g as usize].map(|l| t - l);
        last[g as usize] = Some(t);
        counts[g as usize] += 1;
        let interferences = (i / 50) as u64;
        match interval {
            Some(w) => {
                let _ = writeln!(csv, "{t:.3},{robot},{g},{w:.3},{interferences},goal");
                intervals.push((t, w));
                per_target[g as usize].push(w);
            }
            None => {
                let _ = writeln!(csv, "{t:.3},{robot},{g},,{interferences},goal");
            }
        }
    }
    std::fs::write(dir.join("visits.csv"), csv).unwrap();

    let mut ts = String::from(
        "time_s,window_intervals,window_min_s,window_mean_s,window_std_s,window_max_s,idleness_mean_s,idleness_max_s,total_visits,interferences\n",
    );
    let mut end = 180.0;
    while end <= SIM_SECONDS {
        let w: Vec<f64> =
            intervals.iter().filter(|(t, _)| *t > end - 180.0 && *t <= end).map(|x| x.1).collect();
        let total = intervals.iter().filter(|(t, _)| *t <= end).count() + 4;
        match Summary::of(&w) {
            Some(d) => {
                let _ = writeln!(
                    ts,
                    "{end:.3},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{total},0",
                    d.count,
                    d.min,
                    d.mean,
                    d.std,
                    d.max,
                    d.mean / 2.0,
                    d.max
                );
            }
            None => {
                let _ = writeln!(ts, "{end:.3},0,,,,,0.000,0.000,{total},0");
            }
        }
        end += 180.0;
    }
    std::fs::write(dir.join("timeseries.csv"), ts).unwrap();

    let all: Vec<f64> = intervals.iter().map(|x| x.1).collect();
    let d = Summary::of(&all).unwrap();
    let per: Vec<String> = (0..4)
        .map(|g| {
            let s = Summary::of(&per_target[g]).unwrap();
            format!(
                "{{\"target\":{g},\"visits\":{},\"mean\":{},\"std\":{},\"max\":{}}}",
                counts[g], s.mean, s.std, s.max
            )
        })
        .collect();
    let worst = (0..4).map(|g| Summary::of(&per_target[g]).unwrap().mean).fold(0.0, f64::max);
    let json = format!(
        "{{\"sim_seconds\":{SIM_SECONDS},\"targets\":4,\"targets_never_visited\":[],\
\"waiting\":{{\"mean\":{},\"std\":{},\"max\":{},\"min\":{},\"count\":{},\"median\":{}}},\
\"per_target\":[{}],\"worst_idleness\":{worst},\"average_idleness\":{},\"complete_cycles\":{},\
\"interferences\":3,\"interference_rate_per_min\":0.1,\"robots_inside_walls\":0}}",
        d.mean,
        d.std,
        d.max,
        d.min,
        d.count,
        median(&all).unwrap(),
        per.join(","),
        d.mean,
        counts.iter().min().unwrap()
    );
    std::fs::write(dir.join("world.json"), json).unwrap();
}

/// The harness's record of one trial; `wall` varies the wall-clock fields only.
pub fn record(method: &str, agents: u32, trial: u32, wall: f64) -> TrialRecord {
    let died = u32::from(method == "dtag" && trial == 2);
    TrialRecord {
        method: method.into(),
        agents,
        trial,
        seed: 1000 + trial as u64,
        robot_speeds: (0..agents).map(|i| if i % 2 == 0 { 0.4 } else { 0.2 }).collect(),
        faults: FaultCounters { sent: 500, dropped: 5, delayed: 10, duplicated: 1, ..Default::default() },
        processes: ProcessCounters {
            started: agents + 1,
            exited_ok: agents + 1 - died,
            died,
            deaths: if died == 1 {
                vec![ProcessDeath {
                    name: "agent-1".into(),
                    how: "signal 9".into(),
                    sim_seconds: Some(600.0),
                    injected: false,
                }]
            } else {
                Vec::new()
            },
            ..Default::default()
        },
        sim_latency: vec![LatencyPercentiles {
            metric: "announce_to_decision_sim".into(),
            count: 40,
            p50_us: 200_000.0,
            p99_us: 400_000.0,
            p999_us: 400_000.0,
            max_us: 400_000.0,
        }],
        wall_seconds: wall,
        ..Default::default()
    }
}

/// Writes every trial folder of the synthetic run into a fresh folder and returns it with the
/// harness records (in a scrambled order, as parallel trials would finish).
pub fn synthetic_trials(tag: &str, wall: f64) -> (PathBuf, Vec<TrialRecord>) {
    let run = fresh_dir(tag);
    let mut records = Vec::new();
    for &agents in TEAMS.iter().rev() {
        for method in METHODS {
            for trial in (1..=TRIALS).rev() {
                write_trial(&run, method, agents, trial);
                records.push(record(method, agents, trial, wall + trial as f64));
            }
        }
    }
    (run, records)
}

pub fn run_info<'a>(graph: &'a PatrolGraph, name: &str) -> RunInfo<'a> {
    RunInfo {
        scenario: ScenarioInfo {
            name: name.into(),
            file: "square.toml".into(),
            duration_seconds: SIM_SECONDS,
            clock: "lockstep".into(),
        },
        created_by: "patrolbench run --test".into(),
        graph: Some(graph),
        ..Default::default()
    }
}

/// A complete synthetic run folder: trial folders plus the run-level files.
pub fn synthetic_run(tag: &str) -> PathBuf {
    let graph = square_graph();
    let (run, records) = synthetic_trials(tag, 10.0);
    patrolbench::results::write_run(&run, &run_info(&graph, "square test"), &records).unwrap();
    run
}
