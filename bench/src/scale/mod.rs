//! `patrolbench scale`: how the bench scales with the team, and what the multi-process lockstep
//! costs. For each team size, one after the other so both see the same machine load: the world
//! alone with the built-in scripted robots (`patrolbench world --scripted`, same scenario, seed
//! and duration), then the full lockstep run (the world and one agent process per robot, one
//! trial as `run` runs it), `--repeat` times. Writes `scale.json` and `scale.svg` into the
//! output folder and prints a table; every measurement's own files stay in `world-<N>r/` and
//! `full-<N>r/` (`world-<N>r-<k>/`, `full-<N>r-<k>/` for measurement k of a repeated sweep).
//!
//! Exit codes as `run`'s: 0, 2 (bad input), 3 (a measurement failed: it shows no figures),
//! 130 (interrupted: what finished is written), 1 (the harness itself failed).

mod args;
pub mod measure;
pub mod output;

use std::path::Path;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

pub(crate) use args::ScaleArgs;
use args::{ScaleConfig, resolve_scale, run_dir, world_dir};
use measure::{FullFigures, Measured, WorldFigures};
use output::{ScalePair, ScaleRow, ScaleSummary};

use crate::exit_code;
use crate::plan::TrialSpec;
use crate::run::RunConfig;
use crate::run_args::UsageError;
use crate::status::{TrialStatus, last_error_line};
use crate::supervise::{self, Supervisor};
use crate::trial::{self, TrialEvent, TrialSetup};

/// The `scale` subcommand.
pub(crate) fn command(a: &ScaleArgs) -> ExitCode {
    let cfg = match resolve_scale(a) {
        Ok(c) => c,
        Err(UsageError(msg)) => {
            eprintln!("patrolbench scale: {msg}");
            return ExitCode::from(exit_code::BAD_INPUT);
        }
    };
    supervise::install_stop_handler();
    supervise::clean_stale_runs("patrolbench scale");
    let base = cfg.run.out.clone();
    let mut rows = Vec::new();
    for &n in &cfg.run.team_sizes {
        if supervise::stop_requested() {
            break;
        }
        match measure_team(&cfg, n) {
            Ok(Some(row)) => rows.push(row),
            Ok(None) => break,
            Err(e) => {
                eprintln!("patrolbench scale: {e}");
                return ExitCode::from(exit_code::HARNESS_ERROR);
            }
        }
    }
    let summary = summary(&cfg, rows);
    print!("{}", output::table(&summary));
    for r in &summary.rows {
        for (k, p) in r.repeats.iter().enumerate() {
            let which = if r.repeats.len() > 1 { format!(" (measurement {})", k + 1) } else { String::new() };
            for (what, why) in [("full run", &p.full.failure), ("world alone", &p.world_alone.failure)] {
                if let Some(why) = why {
                    println!("FAILED: {} agents{which}, {what}: {why}", r.agents);
                }
            }
        }
    }
    if let Err(e) = write(&base, &summary) {
        eprintln!("patrolbench scale: {}: {e}", base.display());
        return ExitCode::from(exit_code::HARNESS_ERROR);
    }
    println!("scale: {} and {}", base.join("scale.json").display(), base.join("scale.svg").display());
    ExitCode::from(if summary.interrupted {
        exit_code::INTERRUPTED
    } else if summary.rows.iter().any(ScaleRow::failed) {
        exit_code::TRIAL_FAILED
    } else {
        exit_code::OK
    })
}

fn summary(cfg: &ScaleConfig, rows: Vec<ScaleRow>) -> ScaleSummary {
    ScaleSummary {
        schema_version: 2,
        patrolbench_version: env!("CARGO_PKG_VERSION").into(),
        created_by: cfg.run.created_by.clone(),
        scenario: cfg.run.scenario.name.clone(),
        method: cfg.run.methods[0].name().into(),
        clock: cfg.run.clock.to_string(),
        repeat: cfg.repeat,
        broadcasts: if cfg.run.relay_broadcasts { "relayed" } else { "direct" }.into(),
        duration_seconds: cfg.run.duration.as_secs_f64(),
        max_team: bus::wire::MAX_TEAM,
        interrupted: supervise::stop_requested(),
        rows,
    }
}

fn write(base: &Path, s: &ScaleSummary) -> Result<(), String> {
    let json = serde_json::to_string_pretty(s).map_err(|e| e.to_string())? + "\n";
    std::fs::write(base.join("scale.json"), json).map_err(|e| e.to_string())?;
    let svg = output::figure(s)?;
    std::fs::write(base.join("scale.svg"), svg).map_err(|e| e.to_string())
}

/// Every measurement of one team size (`--repeat` pairs of the world alone and the full run);
/// None when the sweep was interrupted meanwhile.
fn measure_team(cfg: &ScaleConfig, n: usize) -> Result<Option<ScaleRow>, String> {
    let base = &cfg.run.out;
    let seed = crate::plan::trial_seed(cfg.run.seed, n, 1);
    let mut pairs = Vec::with_capacity(cfg.repeat);
    let starting = |what: &str, dir: &Path| {
        if !cfg.quiet {
            eprintln!("patrolbench scale: {n} agents: {what} -> {}", dir.display());
        }
    };
    for k in 1..=cfg.repeat {
        let repeat = (cfg.repeat > 1).then_some(k);
        let dir = world_dir(base, n, repeat);
        starting("the world alone, scripted robots", &dir);
        let world = world_alone(&cfg.run, n, seed, &dir)?;
        if supervise::stop_requested() {
            return Ok(None);
        }
        let dir = run_dir(base, n, repeat);
        starting("the full run", &dir);
        let full = full_run(&cfg.run, n, seed, &dir)?;
        if supervise::stop_requested() {
            return Ok(None);
        }
        pairs.push(ScalePair::new(full, world));
    }
    Ok(Some(ScaleRow::new(n, seed, pairs)))
}

/// Figures only for an ok measurement; an ok one whose files cannot be read has failed.
fn measured<T>(
    status: TrialStatus,
    failure: Option<String>,
    dir: String,
    figures: impl FnOnce() -> Result<T, String>,
) -> Measured<T> {
    if status != TrialStatus::Ok {
        return Measured { status, failure, dir, figures: None };
    }
    match figures() {
        Ok(f) => Measured { status, failure, dir, figures: Some(f) },
        Err(e) => Measured {
            status: TrialStatus::Failed,
            failure: Some(format!("its results cannot be read: {e}")),
            dir,
            figures: None,
        },
    }
}

fn relative(base: &Path, dir: &Path) -> String {
    dir.strip_prefix(base).unwrap_or(dir).display().to_string()
}

/// The full run of `n` agents: one trial as `run` runs it (its processes, supervision, status
/// and trial-folder files), without the run folder's summary and report around it.
fn full_run(cfg: &RunConfig, n: usize, seed: u64, dir: &Path) -> Result<Measured<FullFigures>, String> {
    let setup = TrialSetup {
        program: cfg.program.clone(),
        world_role: vec!["world".into()],
        agent_role: vec!["agent".into()],
        scenario_file: cfg.scenario_file.clone(),
        duration: cfg.duration,
        clock: cfg.clock,
        faults_file: None,
        kills: Vec::new(),
        wall_timeout: crate::run::trial_wall_timeout(cfg.duration, cfg.clock, n),
        spin: false,
        relay: cfg.relay_broadcasts,
        hosts: None,
        method_overrides: cfg.method_overrides.clone(),
        // the full run is measured as `run --record off` runs it
        record: None,
    };
    let spec = TrialSpec { method: cfg.methods[0], agents: n, trial: 1, seed, dir: dir.to_path_buf() };
    let o = trial::run_trial(&setup, &spec, |event| {
        if let TrialEvent::Failed(f, now) = event {
            eprintln!("FAILED: {} agents, full run at sim t = {:.1} s: {}", n, now.as_secs_f64(), f.line());
        }
    })
    .map_err(|e| format!("{}: {e}", dir.display()))?;
    let rel = relative(&cfg.out, dir);
    if o.interrupted {
        return Ok(Measured {
            status: TrialStatus::Failed,
            failure: Some("interrupted".into()),
            dir: rel,
            figures: None,
        });
    }
    let failure = o.failure.as_ref().map(|f| f.line());
    Ok(measured(o.status, failure, rel, || measure::full_figures(dir, n, o.wall_seconds)))
}

/// The world alone: `patrolbench world --scripted` on the run's scenario, seed and duration,
/// supervised as a trial's world is (a wall-clock limit, Ctrl-C, `wait4` usage).
fn world_alone(cfg: &RunConfig, n: usize, seed: u64, dir: &Path) -> Result<Measured<WorldFigures>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let log = |name: &str| {
        std::fs::File::create(dir.join(name)).map(Stdio::from).map_err(|e| format!("{}: {e}", dir.display()))
    };
    let mut c = Command::new(&cfg.program);
    c.env_remove(bus::hosts::HOST_ENV)
        .arg("world")
        .arg("--scenario")
        .arg(&cfg.scenario_file)
        .arg("--agents")
        .arg(n.to_string())
        .arg("--seed")
        .arg(seed.to_string())
        .arg("--duration")
        .arg(format!("{}s", cfg.duration.as_secs_f64()))
        .arg("--scripted")
        .arg("--out")
        .arg(dir)
        .stdin(Stdio::null())
        .stdout(log("world.log")?)
        .stderr(log("world.err.log")?);
    let mut sup = Supervisor::new();
    sup.spawn("world", &mut c).map_err(|e| e.to_string())?;
    // As generous as a trial's: the world alone is the faster of the two.
    let limit = Duration::from_secs_f64(120.0 + cfg.duration.as_secs_f64() * 2.0);
    let deadline = Instant::now() + limit;
    let mut exit = None;
    while exit.is_none() && Instant::now() < deadline && !supervise::stop_requested() {
        exit = sup.next_exit(Duration::from_millis(200));
    }
    let rel = relative(&cfg.out, dir);
    let Some(event) = exit else {
        sup.shutdown(Duration::from_millis(700));
        let why = if supervise::stop_requested() {
            "interrupted".to_string()
        } else {
            format!(
                "the world alone exceeded its wall-clock limit of {:.0} s and was stopped",
                limit.as_secs_f64()
            )
        };
        return Ok(Measured { status: TrialStatus::Failed, failure: Some(why), dir: rel, figures: None });
    };
    if !event.exit.is_ok() {
        let last =
            last_error_line(&dir.join("world.err.log")).map_or_else(String::new, |l| format!(": \"{l}\""));
        let why = format!("the world {}{last} (see {rel}/world.err.log)", event.exit.describe());
        return Ok(Measured { status: TrialStatus::Failed, failure: Some(why), dir: rel, figures: None });
    }
    let duration = cfg.duration.as_secs_f64();
    let figures = || {
        let w = measure::world_figures(
            &dir.join("world.json"),
            event.usage.cpu_seconds,
            event.usage.max_rss_kib,
        )?;
        // Half a millisecond of slack, as for a trial: the clock ends on the duration itself.
        if w.sim_seconds + 5e-4 < duration {
            return Err(format!("the world stopped at {:.1} s of {duration:.1} s", w.sim_seconds));
        }
        Ok(w)
    };
    Ok(measured(TrialStatus::Ok, None, rel, figures))
}
