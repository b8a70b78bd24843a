//! The serde structs of a run's results: what the harness hands over per trial
//! ([`TrialRecord`]), what the world process writes per trial ([`WorldJson`]) and the run's
//! `summary.json` ([`Summary`]). Field names and units are part of the contract other tools
//! rely on (design.md, "Results"): extend, never rename.
//!
//! Everything that depends on the wall clock lives in `wall_seconds` and `wall_clock` keys, so
//! [`Summary::deterministic_json`] can drop exactly those and two runs of the same scenario and
//! seed can be compared byte for byte.

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer, Serialize};

use crate::bound::{CyclicBound, Tour};

/// Version of the `summary.json` layout; bumped on incompatible changes.
pub const SCHEMA_VERSION: u32 = 1;

/// A float that JSON writes as `null` when it is not finite (serde_json's behaviour) and that
/// reads `null` back as NaN, so "no samples" survives a round trip.
fn nullable_f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Messages the fault injector saw and what it did to them (bus counters, summed over agents).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultCounters {
    pub sent: u64,
    pub dropped: u64,
    pub delayed: u64,
    pub duplicated: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reordered: Option<u64>,
    /// Messages not delivered because of a partition.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partitioned: Option<u64>,
    /// Agent processes killed by the crash fault.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crashes: Option<u64>,
}

/// How a trial ended (`summary.json` `status`): only an `ok` trial is a result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrialStatus {
    /// Every process ran to the end of the trial (or died of an injected fault).
    #[default]
    Ok,
    /// A process died or exited non-zero that no fault injected, every agent was gone early, or
    /// the world stopped early: see its `failure`.
    Failed,
    /// The world was killed on purpose (`--kill world@TIME`): nothing to measure.
    NoResults,
}

impl TrialStatus {
    /// As in `summary.json` and the tables: `ok`, `failed`, `no-results`.
    pub fn name(self) -> &'static str {
        match self {
            TrialStatus::Ok => "ok",
            TrialStatus::Failed => "failed",
            TrialStatus::NoResults => "no-results",
        }
    }
}

/// Why a trial failed or has no results (`summary.json` `failure`). No process id and no
/// wall-clock time: it is part of the deterministic summary.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrialFailure {
    /// The process that made it fail, e.g. "agent-3", "world", "bridge-b", "harness".
    pub process: String,
    /// How that process ended, e.g. "exited with status 2", "was killed by signal 11 (SIGSEGV)".
    pub exit: String,
    /// One line: what happened, e.g. "agent-3 exited with status 2".
    pub reason: String,
    /// The last non-empty line of the process's error log.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error_line: Option<String>,
    /// That log, in the trial folder, e.g. "agent-3.err.log".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

impl TrialFailure {
    /// The reason with the last error line and the log, for terminals and reports.
    pub fn line(&self) -> String {
        let mut s = self.reason.clone();
        if let Some(l) = &self.last_error_line {
            s.push_str(&format!(": \"{l}\""));
        }
        if let Some(log) = &self.log {
            s.push_str(&format!(" (see {log})"));
        }
        s
    }
}

/// One child process that ended abnormally.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessDeath {
    /// e.g. "agent-3" or "world".
    pub name: String,
    /// How it ended, e.g. "signal 9" or "exit status 101".
    pub how: String,
    /// Simulation time at which the harness noticed it, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim_seconds: Option<f64>,
    /// True when the death was an injected crash fault.
    #[serde(default)]
    pub injected: bool,
}

/// What happened to the trial's child processes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessCounters {
    pub started: u32,
    pub exited_ok: u32,
    pub died: u32,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub deaths: Vec<ProcessDeath>,
    /// Shared-memory entries of the trial's run (`pb<run_id>_...` in /dev/shm, the iceoryx2 root
    /// included) still present after the harness cleaned up; empty is the healthy case.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shared_memory_leftovers: Vec<String>,
}

/// Negotiation counts and protocol health, summed over the team; every field is optional
/// because not every method has every notion (DTAG does not negotiate).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProtocolCounters {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub negotiations: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offers: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acknowledgements: Option<u64>,
    /// A target held by two robots at once.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_allocations: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retransmissions: Option<u64>,
    /// Allocations a robot made to itself without an answer (timeout fallbacks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub self_allocations: Option<u64>,
    /// A better robot took a target over from the one that held it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub takeovers: Option<u64>,
    /// Duplicates the agents themselves noticed (a message showed another holder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicates_detected: Option<u64>,
    /// Longest duplicate allocation, sim seconds (0 when there was none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_longest_s: Option<f64>,
    /// Sum of the durations of all duplicate allocations, sim seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_total_s: Option<f64>,
    /// Every duplicate allocation (from the agents' goal logs, see `crate::health`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub duplicates: Vec<crate::health::DuplicateAllocation>,
    /// The longest time any target waited for a visit, sim seconds, counting the start of the
    /// trial, its end and never-visited targets (unlike `waiting.max`, which only counts
    /// intervals between two visits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub longest_wait_s: Option<f64>,
}

/// Latency percentiles of one metric, in microseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyPercentiles {
    /// e.g. `announce_to_ack`, `announce_to_all_offers`, `path_update`.
    pub metric: String,
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// What the harness knows about one trial and hands to [`crate::results::write_run`]; the rest
/// comes from the world's files in the trial folder.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrialRecord {
    /// Lower-case method name as on the command line: `saude`, `dtag`, `dtap`, `dtas`.
    pub method: String,
    pub agents: u32,
    /// 1-based trial number.
    pub trial: u32,
    pub seed: u64,
    /// Speed of each robot of the team, m/s, in robot order (for the reference bound).
    pub robot_speeds: Vec<f64>,
    pub faults: FaultCounters,
    pub processes: ProcessCounters,
    pub protocol: ProtocolCounters,
    /// Latencies measured in simulation time (deterministic in lockstep).
    pub sim_latency: Vec<LatencyPercentiles>,
    /// Wall-clock seconds the trial took.
    pub wall_seconds: f64,
    /// Latencies measured in wall-clock time.
    pub wall_latency: Vec<LatencyPercentiles>,
    /// How the trial ended; only an ok trial's files are read and merged.
    pub status: TrialStatus,
    /// Why it failed or has no results.
    pub failure: Option<TrialFailure>,
    /// Sim time the harness saw the trial reach, for a trial whose world wrote no world.json.
    pub sim_seconds_seen: f64,
    /// The method parameters the trial ran with (`section.key` -> value), scenario and `--set`.
    pub parameters: BTreeMap<String, String>,
    /// Each robot's body: distance, idle and stuck time (from its agent's report).
    pub robots: Vec<RobotBody>,
}

/// One robot's body over a trial (its agent's `agent-<id>.json`; a restarted agent's lives
/// are added up).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotBody {
    pub agent: u32,
    pub distance_m: f64,
    /// Sim seconds without a goal.
    pub idle_s: f64,
    /// Sim seconds with a goal and free space around but no progress (warned past 60 s).
    pub stuck_s: f64,
    /// Why the agent gave up, if its robot was stuck past the limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gave_up: Option<String>,
}

/// Waiting-time (visit interval) statistics, seconds of sim time; NaN (JSON null) when empty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaitingStats {
    #[serde(deserialize_with = "nullable_f64")]
    pub mean: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub std: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub max: f64,
    #[serde(default = "nan", deserialize_with = "nullable_f64")]
    pub min: f64,
    pub count: u64,
    #[serde(default = "nan", deserialize_with = "nullable_f64")]
    pub median: f64,
}

fn nan() -> f64 {
    f64::NAN
}

/// Per-target statistics as the monitor reports them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetStats {
    pub target: u32,
    pub visits: u64,
    #[serde(deserialize_with = "nullable_f64")]
    pub mean: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub std: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub max: f64,
}

/// The world process's `world.json` for one trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldJson {
    pub sim_seconds: f64,
    pub targets: u32,
    pub targets_never_visited: Vec<u32>,
    pub waiting: WaitingStats,
    #[serde(default)]
    pub per_target: Vec<TargetStats>,
    #[serde(default = "nan", deserialize_with = "nullable_f64")]
    pub worst_idleness: f64,
    #[serde(default = "nan", deserialize_with = "nullable_f64")]
    pub average_idleness: f64,
    #[serde(default)]
    pub complete_cycles: u64,
    #[serde(default)]
    pub interferences: u64,
    #[serde(default = "nan", deserialize_with = "nullable_f64")]
    pub interference_rate_per_min: f64,
    #[serde(default)]
    pub robots_inside_walls: u64,
}

/// Wall-clock-dependent facts of one trial.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrialWallClock {
    pub wall_seconds: f64,
    /// Simulated seconds per wall second.
    #[serde(default, deserialize_with = "nullable_f64")]
    pub realtime_factor: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub latency: Vec<LatencyPercentiles>,
}

/// One trial in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    pub method: String,
    pub agents: u32,
    pub trial: u32,
    pub seed: u64,
    /// Trial folder relative to the run folder, e.g. `trials/saude-4r-t1`.
    pub dir: String,
    /// `ok`, `failed` or `no-results`; the statistics below are empty unless `ok`.
    #[serde(default)]
    pub status: TrialStatus,
    /// Why the trial failed or has no results.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<TrialFailure>,
    /// The method parameters the trial ran with (`section.key` -> value).
    #[serde(default)]
    pub parameters: BTreeMap<String, String>,
    /// Each robot's distance driven, idle and stuck time.
    #[serde(default)]
    pub robots: Vec<RobotBody>,
    pub sim_seconds: f64,
    /// Required by the contract at this level; also in `wall_clock`.
    pub wall_seconds: f64,
    pub targets: u32,
    pub targets_never_visited: Vec<u32>,
    pub waiting: WaitingStats,
    pub per_target: Vec<TargetStats>,
    #[serde(deserialize_with = "nullable_f64")]
    pub worst_idleness: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub average_idleness: f64,
    pub complete_cycles: u64,
    pub total_visits: u64,
    pub interferences: u64,
    #[serde(deserialize_with = "nullable_f64")]
    pub interference_rate_per_min: f64,
    pub robots_inside_walls: u64,
    pub robot_speeds: Vec<f64>,
    pub faults: FaultCounters,
    pub processes: ProcessCounters,
    #[serde(default)]
    pub protocol: ProtocolCounters,
    /// Latency percentiles in simulation time.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub latency: Vec<LatencyPercentiles>,
    #[serde(default)]
    pub wall_clock: TrialWallClock,
}

/// The scenario a run used.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScenarioInfo {
    pub name: String,
    /// The scenario file (or the preset's name) as given; relative to the run folder when it
    /// lies inside it (a copied scenario), so that the summary does not name the output folder.
    pub file: String,
    /// Simulated length of each trial.
    pub duration_seconds: f64,
    /// Clock mode, as on the command line (`lockstep`, `realtime:2`).
    pub clock: String,
}

/// The cyclic-strategy reference (see [`crate::bound`]): one tour, one bound per team.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub tour: Tour,
    pub bounds: Vec<CyclicBound>,
}

/// Wall-clock facts of the whole run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunWallClock {
    /// Wall-clock seconds the whole run took.
    pub wall_seconds: f64,
}

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub schema_version: u32,
    pub patrolbench_version: String,
    pub scenario: ScenarioInfo,
    /// The command line that produced the run (deterministic; no host or time).
    pub created_by: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Reference>,
    pub trials: Vec<TrialSummary>,
    /// Ctrl-C or SIGTERM stopped the run: `trials` holds the trials that had finished.
    #[serde(default)]
    pub interrupted: bool,
    /// Trial folders of the trials the interrupt stopped or kept from starting.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unfinished_trials: Vec<String>,
    #[serde(default)]
    pub wall_clock: RunWallClock,
    /// The run was served live (`run --live`); its clock is `scenario.clock`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveRun>,
}

/// A run watched live over the Foxglove WebSocket protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LiveRun {
    /// The address it was served at, e.g. `ws://127.0.0.1:8765`.
    pub url: String,
    /// The clock would have been lockstep: `--live` made it real time (`scenario.clock`).
    pub throttled: bool,
}

impl Summary {
    /// The whole summary, pretty-printed, with a final newline.
    pub fn full_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The summary without anything that depends on the wall clock (`wall_seconds` and the
    /// `wall_clock` sections) or on where the run was written (`created_by`, whose command line
    /// names the output folder): equal bytes for equal scenario and seed in lockstep.
    pub fn deterministic_json(&self) -> String {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Some(top) = v.as_object_mut() {
            top.remove("wall_clock");
            top.remove("created_by");
            if let Some(trials) = top.get_mut("trials").and_then(|t| t.as_array_mut()) {
                for t in trials.iter_mut().filter_map(|t| t.as_object_mut()) {
                    t.remove("wall_seconds");
                    t.remove("wall_clock");
                }
            }
        }
        let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The trials that did not end ok.
    pub fn trials_without_results(&self) -> impl Iterator<Item = &TrialSummary> {
        self.trials.iter().filter(|t| t.status != TrialStatus::Ok)
    }

    /// Team sizes present, ascending.
    pub fn team_sizes(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self.trials.iter().map(|t| t.agents).collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The reference bound for a team size, if one was computed.
    pub fn bound_for(&self, agents: u32) -> Option<&CyclicBound> {
        self.reference.as_ref()?.bounds.iter().find(|b| b.agents == agents as usize)
    }
}
