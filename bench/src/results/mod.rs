//! A run's results files: the harness calls [`write_run`] after its trials, which reads each
//! trial folder the world wrote (`trials/<method>-<agents>r-t<trial>/{visits.csv,
//! timeseries.csv, world.json}`), merges the CSVs into the run-level `visits.csv` and
//! `timeseries.csv` (rows copied byte for byte behind `method,agents,trial,seed`) and writes
//! `summary.json`. [`read_run`] reads a run folder back for the report.

pub mod csv;
mod error;
pub mod model;

pub use csv::{TrialKey, Visit, Window};
pub use error::ResultsError;
pub use model::*;

use crate::bound;
use scenario::graph::PatrolGraph;
use std::path::{Path, PathBuf};

/// The trial folder of one trial, relative to the run folder.
pub fn trial_dir(method: &str, agents: u32, trial: u32) -> String {
    format!("trials/{method}-{agents}r-t{trial}")
}

/// Sort key putting methods in the paper's Table 3 order (SAUDE, DTAP, DTAS, DTAG), then any
/// other method by name.
pub fn method_order(method: &str) -> (usize, String) {
    let known = ["saude", "dtap", "dtas", "dtag"];
    let lower = method.to_ascii_lowercase();
    (known.iter().position(|m| *m == lower).unwrap_or(known.len()), lower)
}

/// What the harness knows about the run as a whole.
#[derive(Clone, Debug, Default)]
pub struct RunInfo<'a> {
    pub scenario: ScenarioInfo,
    /// The command line (no host names or times: it is part of the deterministic summary).
    pub created_by: String,
    /// The patrol graph, for the reference bound (None: no bound).
    pub graph: Option<&'a PatrolGraph>,
    pub wall_clock: RunWallClock,
    /// Ctrl-C or SIGTERM stopped the run; the records are the trials that had finished.
    pub interrupted: bool,
    /// Trial folders (relative to the run folder) the interrupt stopped or kept from starting.
    pub unfinished_trials: Vec<String>,
    /// `run --live`.
    pub live: Option<model::LiveRun>,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ResultsError> {
    let text = std::fs::read_to_string(path).map_err(|e| ResultsError::io(path, &e))?;
    serde_json::from_str(&text)
        .map_err(|e| ResultsError::Json { path: path.to_path_buf(), message: e.to_string() })
}

fn write_file(path: &Path, text: &str) -> Result<(), ResultsError> {
    std::fs::write(path, text).map_err(|e| ResultsError::io(path, &e))
}

/// Reads a trial's `world.json`.
pub fn read_world_json(path: &Path) -> Result<WorldJson, ResultsError> {
    read_json(path)
}

/// Reads `summary.json`.
pub fn read_summary(path: &Path) -> Result<Summary, ResultsError> {
    read_json(path)
}

/// Builds the run-level files from the trial folders under `run_dir` and the harness's
/// `records`, writes `visits.csv`, `timeseries.csv` and `summary.json` into `run_dir`, and
/// returns the summary. Trials are ordered by team size, method (paper order) and trial
/// number, whatever order they finished in.
pub fn write_run(run_dir: &Path, info: &RunInfo, records: &[TrialRecord]) -> Result<Summary, ResultsError> {
    if !run_dir.is_dir() {
        return Err(ResultsError::MissingFolder(run_dir.to_path_buf()));
    }
    let mut records: Vec<&TrialRecord> = records.iter().collect();
    records.sort_by(|a, b| {
        (a.agents, method_order(&a.method), a.trial).cmp(&(b.agents, method_order(&b.method), b.trial))
    });
    for w in records.windows(2) {
        if (w[0].agents, &w[0].method, w[0].trial) == (w[1].agents, &w[1].method, w[1].trial) {
            return Err(ResultsError::Records(format!(
                "trial {} of {} with {} agents appears twice",
                w[0].trial, w[0].method, w[0].agents
            )));
        }
    }

    let mut visits_out = format!("{},{}\n", csv::RUN_PREFIX_HEADER, csv::TRIAL_VISITS_HEADER);
    let mut series_out = format!("{},{}\n", csv::RUN_PREFIX_HEADER, csv::TRIAL_TIMESERIES_HEADER);
    let mut trials = Vec::with_capacity(records.len());
    for r in &records {
        let rel = trial_dir(&r.method, r.agents, r.trial);
        let dir = run_dir.join(&rel);
        if !dir.is_dir() {
            return Err(ResultsError::MissingFolder(dir));
        }
        if r.status != TrialStatus::Ok {
            // A failed trial is never a result: none of its rows reach the run's CSVs.
            trials.push(without_results(r, rel, &dir, info));
            continue;
        }
        let world = read_world_json(&dir.join("world.json"))?;
        let visits = csv::read_trial_visits(&dir.join("visits.csv"))?;
        let series = csv::read_trial_timeseries(&dir.join("timeseries.csv"))?;
        let prefix = csv::run_row_prefix(&r.method, r.agents, r.trial, r.seed);
        for row in visits.iter().map(|v| &v.line) {
            visits_out.push_str(&prefix);
            visits_out.push_str(row);
            visits_out.push('\n');
        }
        for row in &series {
            series_out.push_str(&prefix);
            series_out.push_str(&row.line);
            series_out.push('\n');
        }
        trials.push(TrialSummary {
            method: r.method.clone(),
            agents: r.agents,
            trial: r.trial,
            seed: r.seed,
            dir: rel,
            status: TrialStatus::Ok,
            failure: None,
            parameters: r.parameters.clone(),
            robots: r.robots.clone(),
            sim_seconds: world.sim_seconds,
            wall_seconds: r.wall_seconds,
            targets: world.targets,
            targets_never_visited: world.targets_never_visited,
            waiting: world.waiting,
            per_target: world.per_target,
            worst_idleness: world.worst_idleness,
            average_idleness: world.average_idleness,
            complete_cycles: world.complete_cycles,
            total_visits: visits.len() as u64,
            interferences: world.interferences,
            interference_rate_per_min: world.interference_rate_per_min,
            robots_inside_walls: world.robots_inside_walls,
            robot_speeds: r.robot_speeds.clone(),
            faults: r.faults.clone(),
            processes: r.processes.clone(),
            protocol: r.protocol.clone(),
            latency: r.sim_latency.clone(),
            wall_clock: trial_wall_clock(r, world.sim_seconds),
        });
    }

    let reference = match info.graph {
        Some(graph) => Some(reference_for(graph, &trials)?),
        None => None,
    };
    let summary = Summary {
        schema_version: SCHEMA_VERSION,
        patrolbench_version: env!("CARGO_PKG_VERSION").to_string(),
        scenario: ScenarioInfo { file: relative_to(run_dir, &info.scenario.file), ..info.scenario.clone() },
        created_by: info.created_by.clone(),
        reference,
        trials,
        interrupted: info.interrupted,
        unfinished_trials: info.unfinished_trials.clone(),
        wall_clock: info.wall_clock.clone(),
        live: info.live.clone(),
    };
    write_file(&run_dir.join("visits.csv"), &visits_out)?;
    write_file(&run_dir.join("timeseries.csv"), &series_out)?;
    write_file(&run_dir.join("summary.json"), &summary.full_json())?;
    Ok(summary)
}

fn trial_wall_clock(r: &TrialRecord, sim_seconds: f64) -> TrialWallClock {
    TrialWallClock {
        wall_seconds: r.wall_seconds,
        realtime_factor: if r.wall_seconds > 0.0 { sim_seconds / r.wall_seconds } else { f64::NAN },
        latency: r.wall_latency.clone(),
    }
}

/// The summary of a trial that failed or has no results: what happened to its processes and
/// why, and no statistics (empty, NaN), whatever its files hold. Its sim time is the world's
/// own if it wrote one, else what the harness saw.
fn without_results(r: &TrialRecord, rel: String, dir: &Path, info: &RunInfo) -> TrialSummary {
    let world = read_world_json(&dir.join("world.json")).ok();
    let sim_seconds = world.as_ref().map_or(r.sim_seconds_seen, |w| w.sim_seconds);
    let targets =
        world.as_ref().map(|w| w.targets).or(info.graph.map(|g| g.vertices.len() as u32)).unwrap_or(0);
    let empty = WaitingStats {
        mean: f64::NAN,
        std: f64::NAN,
        max: f64::NAN,
        min: f64::NAN,
        count: 0,
        median: f64::NAN,
    };
    TrialSummary {
        method: r.method.clone(),
        agents: r.agents,
        trial: r.trial,
        seed: r.seed,
        dir: rel,
        status: r.status,
        failure: r.failure.clone(),
        parameters: r.parameters.clone(),
        robots: r.robots.clone(),
        sim_seconds,
        wall_seconds: r.wall_seconds,
        targets,
        targets_never_visited: Vec::new(),
        waiting: empty,
        per_target: Vec::new(),
        worst_idleness: f64::NAN,
        average_idleness: f64::NAN,
        complete_cycles: 0,
        total_visits: 0,
        interferences: 0,
        interference_rate_per_min: f64::NAN,
        robots_inside_walls: 0,
        robot_speeds: r.robot_speeds.clone(),
        faults: r.faults.clone(),
        processes: r.processes.clone(),
        protocol: ProtocolCounters::default(),
        latency: Vec::new(),
        wall_clock: trial_wall_clock(r, sim_seconds),
    }
}

/// `file` relative to `dir` when it lies inside it, else unchanged.
fn relative_to(dir: &Path, file: &str) -> String {
    match Path::new(file).strip_prefix(dir) {
        Ok(rel) if !rel.as_os_str().is_empty() => rel.display().to_string(),
        _ => file.to_string(),
    }
}

/// The tour and one bound per team size (speeds of that size's first trial).
fn reference_for(graph: &PatrolGraph, trials: &[TrialSummary]) -> Result<Reference, ResultsError> {
    let tour = bound::short_tour(graph).map_err(ResultsError::Bound)?;
    let mut bounds = Vec::new();
    let mut sizes: Vec<u32> = trials.iter().map(|t| t.agents).collect();
    sizes.dedup();
    for agents in sizes {
        let speeds = trials
            .iter()
            .find(|t| t.agents == agents && !t.robot_speeds.is_empty())
            .map(|t| t.robot_speeds.as_slice());
        if let Some(speeds) = speeds {
            bounds.push(bound::cyclic_bound(&tour, speeds).map_err(ResultsError::Bound)?);
        }
    }
    Ok(Reference { tour, bounds })
}

/// Everything the report needs, read back from a run folder.
#[derive(Clone, Debug)]
pub struct RunData {
    pub dir: PathBuf,
    pub summary: Summary,
    pub visits: Vec<(TrialKey, Visit)>,
    pub windows: Vec<(TrialKey, Window)>,
}

/// Reads `summary.json`, `visits.csv` and `timeseries.csv` of a run folder.
pub fn read_run(run_dir: &Path) -> Result<RunData, ResultsError> {
    if !run_dir.is_dir() {
        return Err(ResultsError::MissingFolder(run_dir.to_path_buf()));
    }
    Ok(RunData {
        dir: run_dir.to_path_buf(),
        summary: read_summary(&run_dir.join("summary.json"))?,
        visits: csv::read_run_visits(&run_dir.join("visits.csv"))?,
        windows: csv::read_run_timeseries(&run_dir.join("timeseries.csv"))?,
    })
}
