//! `patrolbench run`: an experiment of many trials, run one or two at a time, with a progress
//! bar, then the run folder's results files and report.
//!
//! Results are never lost and never wrong: a trial that fails (see [`crate::status`]) is
//! recorded as such, told on the terminal at once and kept out of every statistic; Ctrl-C or
//! SIGTERM stops the current trials cleanly (within 2 s) and still writes the results of every
//! trial that finished, marked `"interrupted": true`.

use allocation::method_params::MethodParams;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use scenario::faults::FaultConfig;
use scenario::spec::Scenario;
use scenario::time::SimDuration;

use crate::plan::{self, Method, TrialSpec};
use crate::results::model::{
    FaultCounters, LatencyPercentiles, ProcessCounters, ProcessDeath, ProtocolCounters, Summary,
};
use crate::results::{self, RobotBody, RunInfo, TrialRecord};
use crate::supervise;
use crate::trial::{self, ClockMode, KillSpec, TrialEvent, TrialOutcome, TrialSetup};

/// Everything `patrolbench run` was asked to do, validated.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// The scenario file the world and agents load (inside the run folder for embedded ones).
    pub scenario_file: PathBuf,
    pub scenario: Scenario,
    pub methods: Vec<Method>,
    pub team_sizes: Vec<usize>,
    pub trials: u32,
    pub seed: u64,
    pub duration: SimDuration,
    pub clock: ClockMode,
    pub faults: FaultConfig,
    pub kills: Vec<KillSpec>,
    /// `--hosts`: agents on other (bridged) hosts.
    pub hosts: Option<trial::Hosts>,
    pub out: PathBuf,
    /// Trials run at the same time (1 or 2 on this machine's 2 cores).
    pub jobs: usize,
    pub progress: bool,
    /// The command line, recorded in summary.json.
    pub created_by: String,
    /// The program run in the world and agent roles (normally this executable).
    pub program: PathBuf,
    /// `--set` method parameters (`section.key`, value), passed on to every agent.
    pub method_overrides: Vec<(String, String)>,
    /// The effective method parameters (scenario tables, then `--set`), for summary.json.
    pub params: MethodParams,
    /// `--record`: what each trial records into `trials/<trial>/run.mcap`.
    pub record: recorder::RecordMode,
    /// `--live`: the run served over the Foxglove WebSocket protocol, one trial at a time.
    pub live: Option<crate::recording::Live>,
    /// `--broadcasts relayed`: the world relays the agents' broadcasts where it can
    /// ([`trial::TrialSetup::relay`]).
    pub relay_broadcasts: bool,
}

/// Why a run could not complete.
#[derive(Debug)]
pub enum RunError {
    Io(PathBuf, std::io::Error),
    Results(results::ResultsError),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Io(p, e) => write!(f, "{}: {e}", p.display()),
            RunError::Results(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RunError {}

/// The outcome of a whole run.
pub struct RunResult {
    pub summary: Summary,
    /// The trials that finished (ok, failed or no-results), in plan order.
    pub outcomes: Vec<TrialOutcome>,
    /// Ctrl-C or SIGTERM stopped the run: `outcomes` are the trials that had finished.
    pub interrupted: bool,
    pub planned: usize,
}

impl RunResult {
    /// Whether any finished trial failed (the run exits 3).
    pub fn any_failed(&self) -> bool {
        self.outcomes.iter().any(|o| o.status == crate::status::TrialStatus::Failed)
    }
}

fn faults_file(cfg: &RunConfig) -> Result<Option<PathBuf>, RunError> {
    if cfg.faults.rules.is_empty() {
        return Ok(None);
    }
    #[derive(serde::Serialize)]
    struct FaultsFile<'a> {
        faults: &'a FaultConfig,
    }
    let path = cfg.out.join("faults.toml");
    let text = toml::to_string(&FaultsFile { faults: &cfg.faults })
        .map_err(|e| RunError::Io(path.clone(), std::io::Error::other(e.to_string())))?;
    std::fs::write(&path, text).map_err(|e| RunError::Io(path.clone(), e))?;
    Ok(Some(path))
}

/// Run every trial of `cfg` and write the run folder.
pub fn run(cfg: &RunConfig) -> Result<RunResult, RunError> {
    std::fs::create_dir_all(&cfg.out).map_err(|e| RunError::Io(cfg.out.clone(), e))?;
    supervise::install_stop_handler();
    supervise::clean_stale_runs("patrolbench run");
    let started = Instant::now();
    let trials = plan::plan(&cfg.out, &cfg.methods, &cfg.team_sizes, cfg.trials, cfg.seed);
    let setup = TrialSetup {
        program: cfg.program.clone(),
        world_role: vec!["world".into()],
        agent_role: vec!["agent".into()],
        scenario_file: cfg.scenario_file.clone(),
        duration: cfg.duration,
        clock: cfg.clock,
        faults_file: faults_file(cfg)?,
        kills: cfg.kills.clone(),
        wall_timeout: wall_timeout(cfg),
        spin: false,
        relay: cfg.relay_broadcasts && cfg.hosts.is_none(),
        hosts: cfg.hosts.clone(),
        method_overrides: cfg.method_overrides.clone(),
        record: (cfg.record != recorder::RecordMode::Off).then(|| crate::recording::Record {
            mode: cfg.record,
            scenario: std::sync::Arc::new(cfg.scenario.clone()),
            scan_hz: recorder::DEFAULT_SCAN_HZ,
            live: live_server(cfg).cloned(),
        }),
    };

    let outcomes = run_all(cfg, &trials, &setup, started)?;
    let result = write_results(cfg, &trials, outcomes, started);
    // The run is over: viewers are disconnected rather than left on a silent server.
    if let Some(server) = live_server(cfg) {
        server.stop();
    }
    result
}

fn live_server(cfg: &RunConfig) -> Option<&std::sync::Arc<recorder::serve::LiveServer>> {
    cfg.live.as_ref().and_then(|l| l.server.as_ref())
}

/// The progress bar on stderr (hidden with `--quiet`).
fn progress_bar(cfg: &RunConfig, total_us: u64) -> ProgressBar {
    if !cfg.progress {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total_us);
    bar.set_draw_target(ProgressDrawTarget::stderr_with_hz(4));
    // The whole line is [`progress_line`], so its width is ours to bound.
    bar.set_style(ProgressStyle::with_template("{msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar
}

/// What the progress line shows.
pub struct Progress<'a> {
    pub finished: usize,
    pub trials: usize,
    /// The trial that reported last, e.g. `saude-4r-t1`.
    pub label: &'a str,
    /// That trial's own sim time and its duration.
    pub trial_sim_s: f64,
    pub duration_s: f64,
    /// Sim time of the whole run done and planned (every trial's), and wall time so far.
    pub done_s: f64,
    pub total_s: f64,
    pub wall_s: f64,
}

/// Width the progress line never exceeds (a classic terminal).
pub const PROGRESS_COLUMNS: usize = 80;

/// `2/8 saude-4r-t1 sim 12:34/30:00 | 85.3x real time | ETA 3:20 [#####-----]`: the trial
/// that reported last and its own sim time, the run's sim seconds per wall second (every
/// trial in flight counted), the wall time left at that rate, and a bar of the whole run.
pub fn progress_line(p: &Progress) -> String {
    let rate = if p.wall_s > 0.0 { p.done_s / p.wall_s } else { 0.0 };
    let eta = match (p.total_s - p.done_s).max(0.0) / rate {
        _ if rate <= 0.0 => "--".to_string(),
        left if left >= 100.0 * 3600.0 => ">99h".to_string(),
        left => clock(left),
    };
    let speed = if rate < 100.0 { format!("{rate:.1}") } else { format!("{:.0}", rate.min(99_999.0)) };
    let times = format!("sim {}/{}", clock(p.trial_sim_s), clock(p.duration_s));
    let rest = format!("{times} | {speed}x real time | ETA {eta}");
    let count = format!("{}/{}", p.finished, p.trials);
    // The label gives way first, so the numbers always show.
    let room = PROGRESS_COLUMNS.saturating_sub(count.chars().count() + rest.chars().count() + 2);
    let label: String = p.label.chars().take(room).collect();
    let mut line = format!("{count} {label} {rest}");
    let room = PROGRESS_COLUMNS.saturating_sub(line.chars().count() + 3);
    if room >= 5 {
        let width = room.min(20);
        let full = if p.total_s > 0.0 { (p.done_s / p.total_s).clamp(0.0, 1.0) } else { 0.0 };
        let n = (full * width as f64).round() as usize;
        line.push_str(&format!(" [{}{}]", "#".repeat(n), "-".repeat(width - n)));
    }
    line
}

/// Seconds as `m:ss`, or `h:mm:ss` from an hour on (at most 999 h).
fn clock(s: f64) -> String {
    let s = if s.is_finite() { s.clamp(0.0, 999.0 * 3600.0).round() as u64 } else { 0 };
    let (h, m, s) = (s / 3600, s / 60 % 60, s % 60);
    if h > 0 { format!("{h}:{m:02}:{s:02}") } else { format!("{m}:{s:02}") }
}

/// Run the trials, `cfg.jobs` at a time, until all are done or the harness is asked to stop;
/// a failure is told on stderr as soon as it is known.
fn run_all(
    cfg: &RunConfig,
    trials: &[TrialSpec],
    setup: &TrialSetup,
    started: Instant,
) -> Result<Vec<TrialOutcome>, RunError> {
    let total_us = cfg.duration.micros() * trials.len() as u64;
    let bar = progress_bar(cfg, total_us);
    let done_us = AtomicU64::new(0);
    let in_flight: Vec<AtomicU64> = (0..cfg.jobs.max(1)).map(|_| AtomicU64::new(0)).collect();
    let finished = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let outcomes: Mutex<Vec<TrialOutcome>> = Mutex::new(Vec::new());
    let errors: Mutex<Vec<RunError>> = Mutex::new(Vec::new());

    let update = |slot: usize, sim_us: u64, label: &str| {
        in_flight[slot].store(sim_us.min(cfg.duration.micros()), Ordering::Relaxed);
        let live: u64 = in_flight.iter().map(|a| a.load(Ordering::Relaxed)).sum();
        let pos = done_us.load(Ordering::Relaxed) + live;
        bar.set_position(pos);
        bar.set_message(progress_line(&Progress {
            finished: finished.load(Ordering::Relaxed),
            trials: trials.len(),
            label,
            trial_sim_s: sim_us.min(cfg.duration.micros()) as f64 * 1e-6,
            duration_s: cfg.duration.as_secs_f64(),
            done_s: pos as f64 * 1e-6,
            total_s: total_us as f64 * 1e-6,
            wall_s: started.elapsed().as_secs_f64(),
        }));
    };
    let tell = |spec: &TrialSpec, f: &crate::status::TrialFailure, now: scenario::time::SimTime| {
        bar.suspend(|| {
            eprintln!(
                "FAILED: trial {} at sim t = {:.1} s: {}",
                spec.dir.display(),
                now.as_secs_f64(),
                f.line()
            )
        })
    };

    std::thread::scope(|scope| {
        for slot in 0..cfg.jobs.max(1) {
            let (update, tell, bar) = (&update, &tell, &bar);
            let (next, outcomes, errors, finished, done_us, in_flight) =
                (&next, &outcomes, &errors, &finished, &done_us, &in_flight);
            scope.spawn(move || {
                while !supervise::stop_requested() {
                    let Some(spec) = trials.get(next.fetch_add(1, Ordering::SeqCst)) else { return };
                    let label = TrialSpec::folder_name(spec.method, spec.agents, spec.trial);
                    if let Some(server) = live_server(cfg) {
                        let n = finished.load(Ordering::SeqCst) + 1;
                        bar.suspend(|| {
                            eprintln!(
                                "patrolbench: live: trial {n}/{} {label} on {}",
                                trials.len(),
                                server.url()
                            )
                        });
                    }
                    let on_event = |event: TrialEvent<'_>| match event {
                        TrialEvent::Progress(now) => update(slot, now.micros(), &label),
                        TrialEvent::Failed(f, now) => tell(spec, f, now),
                    };
                    match trial::run_trial(setup, spec, on_event) {
                        Ok(outcome) => {
                            if !outcome.interrupted {
                                finished.fetch_add(1, Ordering::SeqCst);
                                done_us.fetch_add(setup.duration.micros(), Ordering::Relaxed);
                            }
                            outcomes.lock().expect("outcomes lock").push(outcome);
                        }
                        Err(e) => errors.lock().expect("errors lock").push(RunError::Io(spec.dir.clone(), e)),
                    }
                    in_flight[slot].store(0, Ordering::Relaxed);
                    update(slot, 0, &label);
                }
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = errors.into_inner().expect("errors lock").into_iter().next() {
        return Err(e);
    }
    Ok(outcomes.into_inner().expect("outcomes lock"))
}

/// Write `summary.json`, the run's CSVs and the report for the trials that finished.
fn write_results(
    cfg: &RunConfig,
    trials: &[TrialSpec],
    mut outcomes: Vec<TrialOutcome>,
    started: Instant,
) -> Result<RunResult, RunError> {
    outcomes.retain(|o| !o.interrupted);
    outcomes.sort_by_key(|o| (o.spec.agents, o.spec.trial, o.spec.method));
    let interrupted = supervise::stop_requested();
    let unfinished: Vec<String> = trials
        .iter()
        .filter(|t| !outcomes.iter().any(|o| o.spec.dir == t.dir))
        .map(|t| results::trial_dir(t.method.name(), t.agents as u32, t.trial))
        .collect();
    let records: Vec<TrialRecord> = outcomes.iter().map(|o| trial_record(cfg, o)).collect();
    let info = RunInfo {
        scenario: results::model::ScenarioInfo {
            name: cfg.scenario.name.clone(),
            file: cfg.scenario_file.display().to_string(),
            duration_seconds: cfg.duration.as_secs_f64(),
            clock: cfg.clock.to_string(),
        },
        created_by: cfg.created_by.clone(),
        graph: Some(&cfg.scenario.graph),
        wall_clock: results::model::RunWallClock { wall_seconds: started.elapsed().as_secs_f64() },
        interrupted,
        unfinished_trials: if interrupted { unfinished } else { Vec::new() },
        live: cfg.live.as_ref().map(|l| results::model::LiveRun {
            url: live_server(cfg).map_or_else(|| format!("ws://{}", l.addr), |s| s.url()),
            throttled: l.throttled,
        }),
    };
    let summary = results::write_run(&cfg.out, &info, &records).map_err(RunError::Results)?;
    crate::report::build(&cfg.out, &summary).map_err(RunError::Results)?;
    Ok(RunResult { summary, outcomes, interrupted, planned: trials.len() })
}

/// A generous wall-clock limit per trial, so a hung child never hangs the harness; the
/// largest team's start-up allowance on top ([`bus::services::startup_allowance`]).
fn wall_timeout(cfg: &RunConfig) -> Duration {
    let team = cfg.team_sizes.iter().copied().max().unwrap_or(1);
    trial_wall_timeout(cfg.duration, cfg.clock, team)
}

/// The wall-clock limit of one trial of `team` agents lasting `duration` of sim time: the
/// team's start-up allowance plus twice the trial's own wall time, and two minutes.
pub(crate) fn trial_wall_timeout(duration: SimDuration, clock: ClockMode, team: usize) -> Duration {
    let sim = duration.as_secs_f64();
    let start = bus::services::startup_allowance(team).as_secs_f64();
    let secs = match clock {
        ClockMode::Lockstep => 120.0 + start + sim * 2.0,
        ClockMode::Realtime(f) => 120.0 + start + sim / f * 2.0,
    };
    Duration::from_secs_f64(secs)
}

/// Read the agents' reports of one trial.
fn agent_reports(dir: &Path) -> Vec<agents::metrics::AgentReport> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("agent-"))
        })
        .collect();
    paths.sort();
    for p in paths {
        if let Ok(text) = std::fs::read_to_string(&p)
            && let Ok(r) = serde_json::from_str::<agents::metrics::AgentReport>(&text)
        {
            out.push(r);
        }
    }
    out
}

fn sum_fault_counters(reports: &[agents::metrics::AgentReport]) -> FaultCounters {
    let mut c = FaultCounters::default();
    let get = |v: &serde_json::Value, k: &str| v.get(k).and_then(|x| x.as_u64()).unwrap_or(0);
    let (mut reordered, mut partitioned) = (0, 0);
    for r in reports {
        let total = r.faults.get("total").unwrap_or(&r.faults);
        c.sent += get(total, "sent");
        c.dropped += get(total, "dropped");
        c.delayed += get(total, "delayed");
        c.duplicated += get(total, "duplicated");
        reordered += get(total, "reordered");
        partitioned += get(total, "partitioned");
    }
    c.reordered = Some(reordered);
    c.partitioned = Some(partitioned);
    c
}

fn latency(metric: &str, p: &agents::metrics::Percentiles) -> LatencyPercentiles {
    LatencyPercentiles {
        metric: metric.into(),
        count: p.count,
        p50_us: p.p50_us as f64,
        p99_us: p.p99_us as f64,
        p999_us: p.p999_us as f64,
        max_us: p.max_us as f64,
    }
}

/// Pool per-agent percentiles conservatively: counts add, each percentile is the team's worst.
fn pooled(
    metric: &str,
    ps: impl Iterator<Item = agents::metrics::Percentiles>,
) -> Option<LatencyPercentiles> {
    let mut out: Option<LatencyPercentiles> = None;
    for p in ps.filter(|p| p.count > 0) {
        let l = latency(metric, &p);
        out = Some(match out {
            None => l,
            Some(o) => LatencyPercentiles {
                metric: o.metric,
                count: o.count + l.count,
                p50_us: o.p50_us.max(l.p50_us),
                p99_us: o.p99_us.max(l.p99_us),
                p999_us: o.p999_us.max(l.p999_us),
                max_us: o.max_us.max(l.max_us),
            },
        });
    }
    out
}

/// A death's description without the process id, so that summary.json stays deterministic:
/// "agent-1 (pid 30017) was killed by signal 9" becomes "agent-1 was killed by signal 9".
fn without_pid(description: &str) -> String {
    match (description.find(" (pid "), description.find(") ")) {
        (Some(a), Some(b)) if b > a => format!("{}{}", &description[..a], &description[b + 1..]),
        _ => description.to_string(),
    }
}

/// The longest wait of any target of a trial, from the world's files (None if unreadable).
fn longest_wait(dir: &Path, end_s: f64) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("world.json")).ok()?;
    let world: results::model::WorldJson = serde_json::from_str(&text).ok()?;
    let targets: Vec<u32> = world.per_target.iter().map(|t| t.target).collect();
    let visits = results::csv::read_trial_visits(&dir.join("visits.csv")).ok()?;
    Some(crate::health::longest_wait(
        visits.iter().map(|v| (results::csv::seconds(v.value.time.micros()), v.value.target)),
        &targets,
        end_s,
    ))
}

/// Each robot's body over the trial, from its agents' reports (a restarted agent's lives added).
fn robot_bodies(reports: &[agents::metrics::AgentReport], team: usize) -> Vec<RobotBody> {
    let mut bodies: Vec<RobotBody> =
        (0..team as u32).map(|agent| RobotBody { agent, ..Default::default() }).collect();
    for r in reports {
        if let Some(b) = bodies.get_mut(r.agent as usize) {
            b.distance_m += r.distance_m;
            b.idle_s += r.idle_s;
            b.stuck_s += r.stuck_s;
            if r.gave_up.is_some() {
                b.gave_up.clone_from(&r.gave_up);
            }
        }
    }
    bodies
}

fn trial_record(cfg: &RunConfig, o: &TrialOutcome) -> TrialRecord {
    let reports = agent_reports(&o.spec.dir);
    let duplicates = crate::health::duplicate_allocations(&crate::health::holdings(&reports));
    let sum =
        |f: fn(&agents::metrics::TaskCounts) -> u64| Some(reports.iter().map(|r| f(&r.tasks)).sum::<u64>());
    let protocol = ProtocolCounters {
        negotiations: sum(|t| t.negotiations),
        offers: None,
        acknowledgements: None,
        duplicate_allocations: Some(duplicates.len() as u64),
        retransmissions: sum(|t| t.retransmissions),
        self_allocations: sum(|t| t.self_allocated_after_lost_ack),
        takeovers: sum(|t| t.taken_over),
        duplicates_detected: sum(|t| t.duplicates_detected),
        duplicate_longest_s: Some(duplicates.iter().map(|d| d.duration_s()).fold(0.0, f64::max)),
        duplicate_total_s: Some(duplicates.iter().map(|d| d.duration_s()).fold(0.0, |a, b| a + b)),
        longest_wait_s: longest_wait(&o.spec.dir, cfg.duration.as_secs_f64()),
        duplicates,
    };
    let mut faults = sum_fault_counters(&reports);
    let crashes = cfg
        .kills
        .iter()
        .filter(|k| matches!(k.target, crate::trial::KillTarget::Agent(a) if a < o.spec.agents))
        .count() as u64;
    if crashes > 0 {
        faults.crashes = Some(crashes);
    }
    let died = o.processes.died.max(o.deaths.len() as u32);
    let deaths = o
        .deaths
        .iter()
        .map(|d| ProcessDeath {
            name: d.process.clone(),
            how: without_pid(&d.description),
            // An injected kill is the harness acting at its `--kill` sim time.
            sim_seconds: d
                .injected
                .then(|| cfg.kills.iter().find(|k| k.process() == d.process).map(|k| k.at.as_secs_f64()))
                .flatten(),
            injected: d.injected,
        })
        .collect();
    let sim_latency: Vec<LatencyPercentiles> =
        pooled("announce_to_decision_sim", reports.iter().map(|r| r.negotiation_sim.clone()))
            .into_iter()
            .collect();
    let wall_latency: Vec<LatencyPercentiles> = [
        pooled("announce_to_decision", reports.iter().map(|r| r.negotiation_wall.clone())),
        pooled("path_update", reports.iter().map(|r| r.path_update.clone())),
    ]
    .into_iter()
    .flatten()
    .collect();
    TrialRecord {
        method: o.spec.method.name().to_string(),
        agents: o.spec.agents as u32,
        trial: o.spec.trial,
        seed: o.spec.seed,
        robot_speeds: (0..o.spec.agents)
            .map(|k| cfg.scenario.robot_for(k).capabilities.max_velocity)
            .collect(),
        faults,
        // The supervisor's counts are per process name, so a restarted agent's first life is not
        // counted; the deaths list has every death.
        processes: ProcessCounters {
            started: o.processes.started.max(o.processes.exited_ok + died),
            exited_ok: o.processes.exited_ok,
            died,
            deaths,
            shared_memory_leftovers: o.leftovers.clone(),
        },
        protocol,
        sim_latency,
        wall_seconds: o.wall_seconds,
        wall_latency,
        status: o.status,
        failure: o.failure.clone(),
        sim_seconds_seen: o.sim_seconds,
        parameters: cfg.params.entries_for(o.spec.method).into_iter().collect(),
        robots: robot_bodies(&reports, o.spec.agents),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(
        label: &str,
        trial_sim_s: f64,
        duration_s: f64,
        done_s: f64,
        total_s: f64,
        wall_s: f64,
    ) -> String {
        progress_line(&Progress {
            finished: 1,
            trials: 8,
            label,
            trial_sim_s,
            duration_s,
            done_s,
            total_s,
            wall_s,
        })
    }

    #[test]
    fn the_progress_line_shows_the_trials_sim_time_the_speed_and_an_eta() {
        // 1200 sim s of 4800 done in 10 wall s: 120x; 3600 sim s left take 30 s.
        let l = line("saude-4r-t1", 754.0, 1800.0, 1200.0, 4800.0, 10.0);
        assert!(l.contains("1/8 saude-4r-t1 sim 12:34/30:00"), "{l}");
        assert!(l.contains("| 120x real time |"), "{l}");
        assert!(l.contains("ETA 0:30"), "{l}");
        assert!(l.contains("[#####"), "a quarter of the bar is full: {l}");
        assert!(l.chars().count() <= PROGRESS_COLUMNS, "{} columns: {l}", l.chars().count());
        assert!(line("dtag-2r-t1", 0.0, 60.0, 0.0, 60.0, 0.0).contains("ETA --"));
    }

    #[test]
    fn the_progress_line_fits_80_columns_whatever_the_numbers() {
        let long = "saude-128r-t1000";
        for (sim, dur, done, total, wall) in [
            (1e9, 1e9, 1e9, 1e12, 1e-6),
            (86_399.0, 360_000.0, 5.0, 1e8, 1e6),
            (359_999.0, 359_999.0, 1e5, 1e9, 1e3),
            (0.0, 1.0, 0.0, 1.0, 1.0),
        ] {
            let l = line(long, sim, dur, done, total, wall);
            assert!(l.chars().count() <= PROGRESS_COLUMNS, "{} columns: {l}", l.chars().count());
            assert!(l.contains("saude-") && l.contains("x real time") && l.contains("ETA"), "{l}");
        }
        // A label too long for the line gives way to the numbers.
        let l = line(&"saude-".repeat(12), 5.0, 60.0, 5.0, 60.0, 1.0);
        assert!(l.chars().count() <= PROGRESS_COLUMNS, "{} columns: {l}", l.chars().count());
        assert!(l.ends_with("ETA 0:11"), "{l}");
        assert_eq!(clock(3725.0), "1:02:05");
        assert_eq!(clock(65.4), "1:05");
    }
}
