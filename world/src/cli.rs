//! The `world` command line (also reached as `patrolbench world ...`): validates scenario files,
//! or runs a scenario's world.
//!
//! `world --validate FILE` checks a scenario, graph, map, image or URDF file and exits 0, or
//! prints the error (file and line or field) and exits 2. Otherwise it runs the scenario
//! (`--scenario FILE` or `--embedded NAME`, default the embedded Cumberland scenario) for a team
//! of `--agents N` robots and writes `visits.csv`, `timeseries.csv` and `world.json` to `--out`,
//! after the checks of [`scenario::check`] (bad input: exit 2; a failure while running: 1).

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

use crate::clock::ClockMode;
use bus::wire::MAX_TEAM;
use clap::Parser;
use scenario::check::{self, RunPlan};
use scenario::embedded;
use scenario::spec::{self, Scenario};
use scenario::time::parse_duration;

#[derive(Parser, Debug)]
#[command(
    name = "world",
    version,
    about = "The patrolbench world process: physics, sensors, clock and patrol monitor"
)]
struct Args {
    /// Check a scenario (.toml), patrol graph (.graph), map (.yaml / .pgm) or robot (.urdf)
    /// file and exit: 0 if valid, 2 with the error otherwise.
    #[arg(long, value_name = "FILE")]
    validate: Option<PathBuf>,
    /// Scenario file to run.
    #[arg(long, value_name = "FILE", conflicts_with = "embedded")]
    scenario: Option<PathBuf>,
    /// Embedded scenario to run (cumberland, grid-test).
    #[arg(long, value_name = "NAME")]
    embedded: Option<String>,
    /// Run id: namespaces the bus services of this run.
    #[arg(long, default_value_t = 0)]
    run_id: u64,
    /// Team size (the first N robots of the scenario; the list repeats beyond its length).
    #[arg(long, default_value_t = 0, value_name = "N")]
    agents: usize,
    /// Seed of every random draw (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// lockstep, realtime or realtime:FACTOR.
    #[arg(long, default_value = "lockstep", value_parser = parse_clock)]
    clock: ClockMode,
    /// Simulated duration (e.g. 30m, 90s; default: the scenario's).
    #[arg(long, value_parser = parse_duration)]
    duration: Option<scenario::time::SimDuration>,
    /// Output folder for visits.csv, timeseries.csv and world.json.
    #[arg(long, default_value = ".")]
    out: PathBuf,
    /// Drive the robots with the built-in scripted graph walker instead of agent processes.
    #[arg(long)]
    scripted: bool,
    /// Drop an agent after this much wall time without a sign of life (e.g. 10s).
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    heartbeat_timeout: scenario::time::SimDuration,
    /// Also publish every control tick's poses on the observer service (for the trial recorder).
    #[arg(long)]
    observer_feed: bool,
    /// Threads taking the range scans: 2 uses the second CPU while the agents sleep between
    /// control ticks; the ranges are the same bit for bit with 1.
    #[arg(long, default_value_t = crate::world::DEFAULT_SCAN_THREADS as u8, value_parser = clap::value_parser!(u8).range(1..=2), value_name = "N")]
    scan_threads: u8,
    /// Relay the agents' broadcasts once per control tick (lockstep, every agent on this host,
    /// each started with `--relayed-broadcasts`).
    #[arg(long)]
    relay_broadcasts: bool,
}

fn parse_clock(s: &str) -> Result<ClockMode, String> {
    s.parse()
}

/// Why the world did not finish: bad input (exit 2) or a failure while running (exit 1).
enum Failure {
    Input(String),
    Run(String),
}

/// Parse `args` (program name first) and run; errors go to stderr with a non-zero exit code.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    if let Some(file) = &args.validate {
        return match crate::validate::validate(file) {
            Ok(v) => {
                for w in &v.warnings {
                    eprintln!("warning: {w}");
                }
                println!("{}", v.summary);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        };
    }
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn load(args: &Args) -> Result<Scenario, String> {
    if let Some(path) = &args.scenario {
        return spec::load(path).map_err(|e| e.to_string());
    }
    let name = args.embedded.as_deref().unwrap_or(embedded::DEFAULT);
    let known = || embedded::SCENARIOS.iter().map(|s| s.name).collect::<Vec<_>>().join(", ");
    embedded::find(name)
        .ok_or_else(|| format!("--embedded: no embedded scenario '{name}' (known: {})", known()))?
        .load()
        .map_err(|e| e.to_string())
}

/// The checks of a run of `team` robots, before anything starts; warnings go to stderr.
fn check_run(args: &Args, scenario: &Scenario, team: usize) -> Result<(), String> {
    let teams = [team];
    let plan = RunPlan {
        teams: &teams,
        teams_from: if args.agents == 0 { "robots" } else { "--agents" },
        max_team: MAX_TEAM,
        duration: args.duration.unwrap_or(scenario.duration),
        duration_from: if args.duration.is_some() { "--duration" } else { "duration" },
    };
    let checked = check::check(scenario, &plan).map_err(|e| e.to_string())?;
    for w in &checked.warnings {
        eprintln!("world: warning: {w}");
    }
    Ok(())
}

fn run(args: &Args) -> Result<(), Failure> {
    let scenario = load(args).map_err(Failure::Input)?;
    let team = if args.agents == 0 { scenario.robots.len() } else { args.agents };
    check_run(args, &scenario, team).map_err(Failure::Input)?;
    let seed = args.seed.unwrap_or(scenario.seed);
    if args.relay_broadcasts && !matches!(args.clock, ClockMode::Lockstep) {
        return Err(Failure::Input(format!("--relay-broadcasts needs --clock lockstep, not {}", args.clock)));
    }
    if !args.scripted {
        return run_with_agents(args, &scenario, team, seed).map_err(Failure::Run);
    }
    let started = std::time::Instant::now();
    let world =
        crate::scripted::run_in_process_with(&scenario, team, seed, args.duration, args.scan_threads.into())
            .map_err(|e| Failure::Run(e.to_string()))?;
    world
        .write_results(&args.out)
        .map_err(|e| Failure::Run(format!("{}: cannot write results: {e}", args.out.display())))?;
    println!(
        "world: scenario '{}', {team} robots, seed {seed}, run {}: {:.0} s simulated in {:.2} s; {} visits; results in {}",
        scenario.name,
        args.run_id,
        world.time().as_secs_f64(),
        started.elapsed().as_secs_f64(),
        world.monitor().visits().len(),
        args.out.display()
    );
    Ok(())
}

fn run_with_agents(args: &Args, scenario: &Scenario, team: usize, seed: u64) -> Result<(), String> {
    let opts = crate::process::RunOptions {
        run_id: args.run_id,
        team,
        seed,
        clock: args.clock,
        duration: args.duration,
        heartbeat_timeout: std::time::Duration::from_micros(args.heartbeat_timeout.micros()),
        observer_feed: args.observer_feed,
        scan_threads: args.scan_threads.into(),
        relay: args.relay_broadcasts,
    };
    let started = std::time::Instant::now();
    let (world, outcome) = crate::process::run_with_agents(scenario, &opts)?;
    world
        .write_results(&args.out)
        .map_err(|e| format!("{}: cannot write results: {e}", args.out.display()))?;
    println!(
        "world: scenario '{}', {team} agents, seed {seed}, run {}, {}: {:.0} s simulated in {:.2} s; {} visits; {} agents dropped; {}; results in {}",
        scenario.name,
        args.run_id,
        args.clock,
        world.time().as_secs_f64(),
        started.elapsed().as_secs_f64(),
        world.monitor().visits().len(),
        outcome.dropped.len(),
        match args.relay_broadcasts {
            true if outcome.relay_dropped > 0 => format!(
                "{} broadcast samples relayed, {} did not fit on the relay boards",
                outcome.relayed, outcome.relay_dropped
            ),
            true => format!("{} broadcast samples relayed", outcome.relayed),
            false => "broadcasts direct".to_string(),
        },
        args.out.display()
    );
    if outcome.interrupted {
        return Err(format!("interrupted at {}: partial results written", world.time()));
    }
    Ok(())
}
