//! The `patrolbench` command line: parse, validate (every bad value named by its option), and
//! dispatch to the library. Also the hidden `world` and `agent` roles the harness re-executes
//! itself in, so one binary carries every process of a run.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use scenario::faults::FaultConfig;
use scenario::time::{SimDuration, parse_duration};

use crate::plan::{self, Method};
use crate::presets::{self, Experiment};
use crate::run::{self, RunConfig};
use crate::trial::{self, ClockMode, KillSpec, KillTarget};

#[derive(Parser)]
#[command(
    name = "patrolbench",
    version,
    about = "Multi-robot dynamic task allocation bench: SAUDE vs DTAG, DTAP, DTAS"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run an experiment: the world process and one process per agent, per trial.
    Run(Box<RunArgs>),
    /// List the presets (or write one out as an editable scenario folder).
    Presets {
        /// Write the named preset's scenario files into DIR.
        #[arg(long, num_args = 2, value_names = ["NAME", "DIR"])]
        write: Option<Vec<String>>,
    },
    /// Rebuild the figures (figures/*.svg) and index.html of a run folder from its raw files
    /// (summary.json, visits.csv, timeseries.csv) and print the Table-3 table.
    Report {
        /// The run folder.
        dir: PathBuf,
    },
    /// Run this machine's agents of a multi-host run started elsewhere with `run --hosts ...
    /// --remote HOST` (which prints this command, filled in).
    Join(Box<crate::join::JoinArgs>),
    /// Negotiation and shortest-path update latency across real processes, beside the raw
    /// iceoryx2 ping-pong and fan-out measured in the same run.
    Latency(crate::latency::LatencyArgs),
    /// A latency-bench agent or raw transport peer (started by `latency`).
    #[command(hide = true, disable_help_flag = true)]
    LatencyAgent {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// The world process (started by `run`; runnable by hand, see `patrolbench world --help`).
    #[command(hide = true, disable_help_flag = true)]
    World {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// An agent process (started by `run`; see `patrolbench agent --help`).
    #[command(hide = true, disable_help_flag = true)]
    Agent {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
}

#[derive(Args, Debug, Clone)]
struct RunArgs {
    /// A preset (see `patrolbench presets`); default: the embedded default.
    #[arg(long, conflicts_with = "scenario")]
    preset: Option<String>,
    /// A scenario file (TOML); its [experiment] table gives the defaults of the options below.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Methods, comma-separated: saude,dtap,dtas,dtag.
    #[arg(long)]
    methods: Option<String>,
    /// Team size(s), comma-separated, e.g. 2,4,6.
    #[arg(long)]
    agents: Option<String>,
    /// Trials per method and team size.
    #[arg(long)]
    trials: Option<u32>,
    /// Simulated duration of each trial (s, m, h suffixes).
    #[arg(long)]
    duration: Option<String>,
    /// Run seed (trial seeds derive from it).
    #[arg(long)]
    seed: Option<u64>,
    /// lockstep (default), realtime or realtime:FACTOR.
    #[arg(long)]
    clock: Option<String>,
    /// Loss probability of every coordination message.
    #[arg(long)]
    loss: Option<f64>,
    /// Loss probability of acknowledgements only.
    #[arg(long)]
    ack_loss: Option<f64>,
    /// Latency of coordination messages: DUR[:JITTER] (sim time), e.g. 200ms:100ms.
    #[arg(long)]
    latency: Option<String>,
    /// Bursty loss of every coordination message (Gilbert-Elliott): P:MEAN_BURST, e.g. 0.3:5
    /// (long-run loss rate P, bursts of MEAN_BURST messages on average).
    #[arg(long)]
    burst_loss: Option<String>,
    /// Probability that a coordination message is delivered twice.
    #[arg(long)]
    duplicate: Option<f64>,
    /// Probability that a coordination message is held back behind later ones.
    #[arg(long)]
    reorder: Option<f64>,
    /// Cut agents off from the rest of the team for a while: AGENTS@FROM-UNTIL, e.g. 0,1@5m-10m
    /// (repeatable).
    #[arg(long)]
    partition: Vec<String>,
    /// SIGKILL an agent at a sim time, optionally restarting it: AGENT@TIME[:RESTART_AT]; or
    /// the world: world@TIME (repeatable).
    #[arg(long)]
    kill: Vec<String>,
    /// Run agents on other hosts: HOST:AGENTS[;HOST:AGENTS...], e.g. b:2,3. On this machine each
    /// host is its own iceoryx2 domain with its own bridge (patrolbench-bridge), the bridges
    /// connected by Zenoh over loopback TCP; the world and unlisted agents stay on `main`.
    #[arg(long)]
    hosts: Option<String>,
    /// Hosts of --hosts that are other machines (comma-separated): the harness prints the
    /// `patrolbench join` command to run on each and waits for them (one trial only).
    #[arg(long, requires = "hosts")]
    remote: Option<String>,
    /// Zenoh endpoint the main host's bridge listens on, e.g. tcp/0.0.0.0:7447 (default: a free
    /// loopback port; give one other machines can reach with --remote).
    #[arg(long, requires = "hosts")]
    listen: Option<String>,
    /// Run one experiment per fault level: FAULT=L1,L2,... with FAULT one of ack-loss, loss,
    /// duplicate, reorder, burst-loss (mean burst 5), e.g. ack-loss=0,0.1,0.3,0.5,0.9, or a
    /// numeric method parameter SECTION.KEY (e.g. saude.utility_cost_weight=0.5,1,2). Each
    /// level goes into OUT/FAULT-LEVEL/; OUT gets sweep.json and sweep.svg.
    #[arg(long)]
    sweep: Option<String>,
    /// Set a method parameter over the scenario's [methods.*] tables: SECTION.KEY=VALUE, e.g.
    /// saude.capability_weight_m=0 (repeatable; sections saude, dtap, dtas, dtag, interference;
    /// a wrong key lists the valid ones; docs/fidelity.md has them all).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE", value_parser = agents::cli::parse_setting)]
    set: Vec<(String, String)>,
    /// Output folder (default: a new folder under runs/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Trials run at the same time (default: 2 on machines with 2 or more cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Record each trial into trials/<trial>/run.mcap (Foxglove opens it): off, light (no range
    /// scans) or full (with every robot's scans at 2 Hz).
    #[arg(long, default_value = "light", value_parser = recorder::RecordMode::parse)]
    record: recorder::RecordMode,
}

/// A command-line problem: one message naming the option, exit code 2.
pub(crate) struct UsageError(pub(crate) String);

fn usage(msg: impl Into<String>) -> UsageError {
    UsageError(msg.into())
}

/// The bridge program for `--hosts`: `PATROLBENCH_BRIDGE`, or `patrolbench-bridge` beside this
/// executable (cargo builds both into the same folder).
pub(crate) fn bridge_program() -> Result<PathBuf, UsageError> {
    let program = find_bridge_program()?;
    same_wire_layout(&program)?;
    Ok(program)
}

/// A bridge program from another build would misread or refuse this build's samples: ask it
/// for its wire layout's fingerprint first.
fn same_wire_layout(program: &std::path::Path) -> Result<(), UsageError> {
    let ours = format!("{:016x}", bus::wire::layout_fingerprint());
    let out = std::process::Command::new(program)
        .arg("--wire-fingerprint")
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| usage(format!("{}: cannot run the bridge program: {e}", program.display())))?;
    let theirs = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if !out.status.success() || theirs != ours {
        return Err(usage(format!(
            "{}: built from other sources than this patrolbench (wire layout {}, this one {ours}): \
             build both together, e.g. `cargo build --release -p patrolbench -p bridge`",
            program.display(),
            if theirs.is_empty() { "unknown" } else { &theirs }
        )));
    }
    Ok(())
}

fn find_bridge_program() -> Result<PathBuf, UsageError> {
    if let Some(p) = std::env::var_os("PATROLBENCH_BRIDGE") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(usage(format!("PATROLBENCH_BRIDGE={}: no such file", p.display())))
        };
    }
    let exe =
        std::env::current_exe().map_err(|e| usage(format!("cannot find the patrolbench executable: {e}")))?;
    let beside = exe.with_file_name("patrolbench-bridge");
    if beside.is_file() {
        Ok(beside)
    } else {
        Err(usage(format!(
            "--hosts needs the bridge program, not found at {}: build it with `cargo build --release -p bridge` \
             (or set PATROLBENCH_BRIDGE)",
            beside.display()
        )))
    }
}

/// Entry point of the `patrolbench` binary.
pub fn main() -> ExitCode {
    // Die quietly on a closed pipe (`patrolbench run | head`) instead of panicking in print!.
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    let is_role =
        matches!(cli.command, Command::World { .. } | Command::Agent { .. } | Command::LatencyAgent { .. });
    if !is_role && bus::hosts::local_host() != bus::hosts::MAIN_HOST {
        eprintln!(
            "patrolbench: {} is set to '{}': it is for the processes the harness places on other hosts; unset it (use --hosts)",
            bus::hosts::HOST_ENV,
            bus::hosts::local_host()
        );
        return ExitCode::from(2);
    }
    match cli.command {
        Command::World { args } => world_role(prefixed("world", args)),
        Command::Agent { args } => match test_agent_exit(&args) {
            Some(code) => code,
            None => agents::cli::main_with_args(prefixed("agent", args)),
        },
        Command::LatencyAgent { args } => agents::latency::main_with_args(prefixed("latency-agent", args)),
        Command::Latency(args) => match crate::latency::resolve(&args, default_out) {
            Err(msg) => {
                eprintln!("patrolbench latency: {msg}");
                ExitCode::from(2)
            }
            Ok(cfg) => crate::latency::command(&cfg),
        },
        Command::Join(args) => crate::join::command(&args),
        Command::Presets { write } => presets_command(write),
        Command::Report { dir } => report_command(&dir),
        Command::Run(args) if args.sweep.is_some() => sweep_command(&args),
        Command::Run(args) => match resolve_run(&args) {
            Err(UsageError(msg)) => {
                eprintln!("patrolbench run: {msg}");
                ExitCode::from(2)
            }
            Ok(cfg) => run_command(&cfg),
        },
    }
}

/// The test hook that makes agents fail: `PATROLBENCH_TEST_AGENT_EXIT=METHOD:AGENTS:CODE`
/// (AGENTS `all` or comma-separated ids, e.g. `dtag:all:2`) makes the agent processes of that
/// method exit with CODE at start-up, after one error line on stderr, as an agent that gives up
/// does; the harness inherits the variable to its children. A malformed value fails the agent
/// with status 2 and says why.
pub const TEST_AGENT_EXIT_ENV: &str = "PATROLBENCH_TEST_AGENT_EXIT";

fn test_agent_exit(args: &[OsString]) -> Option<ExitCode> {
    let spec = std::env::var(TEST_AGENT_EXIT_ENV).ok()?;
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|v| v.to_string_lossy().into_owned())
    };
    let (method, agent) = (arg("--method")?, arg("--agent")?);
    let parts: Vec<&str> = spec.split(':').collect();
    let parsed = match parts.as_slice() {
        [m, who, code] => code.parse::<u8>().ok().map(|c| (*m, *who, c)),
        _ => None,
    };
    let Some((m, who, code)) = parsed else {
        eprintln!(
            "agent {agent}: {TEST_AGENT_EXIT_ENV}={spec}: expected METHOD:AGENTS:CODE, e.g. dtag:all:2"
        );
        return Some(ExitCode::from(2));
    };
    let chosen = who == "all" || who.split(',').any(|w| w.trim() == agent);
    if !m.eq_ignore_ascii_case(&method) || !chosen {
        return None;
    }
    eprintln!(
        "agent {agent} ({method}): exiting with status {code} as {TEST_AGENT_EXIT_ENV} asks (a test hook)"
    );
    Some(ExitCode::from(code))
}

fn prefixed(name: &str, args: Vec<OsString>) -> Vec<OsString> {
    std::iter::once(OsString::from(name)).chain(args).collect()
}

fn presets_command(write: Option<Vec<String>>) -> ExitCode {
    if let Some(w) = write {
        let (name, dir) = (&w[0], Path::new(&w[1]));
        let Some(p) = presets::find(name) else {
            eprintln!("patrolbench presets: unknown preset '{name}' (see `patrolbench presets`)");
            return ExitCode::from(2);
        };
        return match presets::write_preset(p, dir) {
            Ok(path) => {
                println!("wrote {}", path.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("patrolbench presets: {}: {e}", dir.display());
                ExitCode::from(2)
            }
        };
    }
    println!("{:<16} summary", "preset");
    for p in presets::PRESETS {
        println!("{:<16} {}", p.name, p.summary);
    }
    println!(
        "\n`patrolbench presets --write NAME DIR` writes a preset's scenario files to edit and run with --scenario."
    );
    ExitCode::SUCCESS
}

fn report_command(dir: &Path) -> ExitCode {
    use crate::results::ResultsError;
    match crate::report::build_report(dir) {
        Ok(report) => {
            print!("{}", crate::report::table3_text(&report.summary));
            for t in report.summary.trials_without_results() {
                let why = t.failure.as_ref().map_or_else(String::new, |f| f.line());
                println!("{}: trial {}: {why}", t.status.name(), t.dir);
            }
            println!("report: {}", report.index.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("patrolbench report: {e}");
            // A folder or file that is not a run's is bad input; a failed write is not.
            let bad_input = matches!(
                e,
                ResultsError::MissingFolder(_) | ResultsError::Csv { .. } | ResultsError::Json { .. }
            ) || matches!(&e, ResultsError::Io { message, .. } if message == "file not found");
            ExitCode::from(if bad_input { exit_code::BAD_INPUT } else { exit_code::HARNESS_ERROR })
        }
    }
}

/// Exit codes of `patrolbench run` (and `run --sweep`): every trial ended ok or has no results
/// by design (0), bad input (2), a trial failed (3), Ctrl-C or SIGTERM (130, before 3), and the
/// harness itself could not go on, e.g. could not write the run folder (1).
pub mod exit_code {
    pub const OK: u8 = 0;
    pub const HARNESS_ERROR: u8 = 1;
    pub const BAD_INPUT: u8 = 2;
    pub const TRIAL_FAILED: u8 = 3;
    pub const INTERRUPTED: u8 = 130;
}

fn run_command(cfg: &RunConfig) -> ExitCode {
    eprintln!(
        "patrolbench: {} trial(s) of {} simulated, {} -> {}",
        cfg.methods.len() * cfg.team_sizes.len() * cfg.trials as usize,
        format_duration(cfg.duration),
        cfg.scenario.name,
        cfg.out.display()
    );
    match run::run(cfg) {
        Ok(result) => {
            print!("{}", crate::report::table3_text(&result.summary));
            print_outcomes(&result.outcomes);
            println!("results: {}", cfg.out.display());
            println!("report:  {}", cfg.out.join("index.html").display());
            ExitCode::from(run_exit_code(&result, cfg))
        }
        Err(e) => {
            eprintln!("patrolbench run: {e}");
            ExitCode::from(exit_code::HARNESS_ERROR)
        }
    }
}

/// Every death, shared-memory leftover and trial without results, one line each.
fn print_outcomes(outcomes: &[crate::trial::TrialOutcome]) {
    use crate::status::TrialStatus;
    for o in outcomes {
        for d in &o.deaths {
            let tag = if d.injected {
                "injected"
            } else if d.stopped_by_harness {
                "stopped"
            } else {
                "DIED"
            };
            println!("{tag}: trial {}: {}", o.spec.dir.display(), d.description);
        }
        if !o.leftovers.is_empty() {
            println!(
                "WARNING: trial {}: shared memory left after cleanup: {}",
                o.spec.dir.display(),
                o.leftovers.join(", ")
            );
        }
        let why = o.failure.as_ref().map_or_else(String::new, |f| f.line());
        match o.status {
            TrialStatus::Ok => {}
            TrialStatus::Failed => println!("FAILED: trial {}: {why}", o.spec.dir.display()),
            TrialStatus::NoResults => println!("trial {}: no results: {why}", o.spec.dir.display()),
        }
    }
}

/// 130 after an interrupt, else 3 when a trial failed, else 0.
fn run_exit_code(result: &run::RunResult, cfg: &RunConfig) -> u8 {
    if result.interrupted {
        eprintln!(
            "patrolbench run: interrupted: {} of {} trials finished; their results were written to {}",
            result.outcomes.len(),
            result.planned,
            cfg.out.display()
        );
        exit_code::INTERRUPTED
    } else if result.any_failed() {
        let n = result.outcomes.iter().filter(|o| o.status == crate::status::TrialStatus::Failed).count();
        eprintln!("patrolbench run: {n} trial(s) failed (see FAILED above); their methods show \"failed\"");
        exit_code::TRIAL_FAILED
    } else {
        exit_code::OK
    }
}

fn format_duration(d: SimDuration) -> String {
    let s = d.as_secs_f64();
    if s >= 60.0 && (s / 60.0).fract() == 0.0 { format!("{} min", s / 60.0) } else { format!("{s} s") }
}

/// A fresh folder under `runs/`, named by local time and a counter.
fn default_out() -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let base = PathBuf::from("runs");
    for i in 0.. {
        let p = base.join(format!("run-{secs}-{i}"));
        if !p.exists() {
            return p;
        }
    }
    unreachable!("an unbounded counter always finds a free folder name")
}

/// Resolve `run`'s options; on an error, remove the output folder if this call created it, so a
/// mistyped option leaves nothing behind.
fn resolve_run(a: &RunArgs) -> Result<RunConfig, UsageError> {
    let out = a.out.clone().unwrap_or_else(default_out);
    let existed = out.exists();
    resolve_run_into(a, out.clone()).inspect_err(|_| {
        if !existed {
            let _ = std::fs::remove_dir_all(&out);
        }
    })
}

fn resolve_run_into(a: &RunArgs, out: PathBuf) -> Result<RunConfig, UsageError> {
    if out.exists() && std::fs::read_dir(&out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(usage(format!(
            "--out {}: the folder exists and is not empty (choose a new one)",
            out.display()
        )));
    }
    std::fs::create_dir_all(&out).map_err(|e| usage(format!("--out {}: {e}", out.display())))?;

    // The scenario: a user file, or an embedded preset written into the run folder.
    let (scenario_file, toml_text) = match (&a.scenario, &a.preset) {
        (Some(file), _) => {
            let text = std::fs::read_to_string(file)
                .map_err(|e| usage(format!("--scenario {}: {e}", file.display())))?;
            (file.clone(), text)
        }
        (None, preset) => {
            let name = preset.as_deref().unwrap_or("default");
            let p = presets::find(name).ok_or_else(|| {
                usage(format!("--preset {name}: unknown preset (see `patrolbench presets`)"))
            })?;
            let path = presets::write_preset(p, &out.join("scenario"))
                .map_err(|e| usage(format!("--out {}: {e}", out.display())))?;
            let text =
                std::fs::read_to_string(&path).map_err(|e| usage(format!("{}: {e}", path.display())))?;
            (path, text)
        }
    };
    let scenario = scenario::spec::load(&scenario_file).map_err(|e| usage(e.to_string()))?;
    let exp: Experiment =
        presets::experiment_of(&toml_text, &scenario_file.display().to_string()).map_err(usage)?;

    let methods = match (&a.methods, &exp.methods) {
        (Some(m), _) => plan::parse_methods(m).map_err(|e| usage(format!("--methods: {e}")))?,
        (None, Some(list)) => plan::parse_methods(&list.join(","))
            .map_err(|e| usage(format!("{}: [experiment] methods: {e}", scenario_file.display())))?,
        (None, None) => Method::ALL.to_vec(),
    };
    // Teams larger than the scenario's robot list repeat it (see `Scenario::robot_for`).
    let max_team = bus::wire::MAX_AGENTS;
    let team_sizes = match (&a.agents, &exp.agents) {
        (Some(t), _) => plan::parse_team_sizes(t, max_team).map_err(|e| {
            usage(format!("--agents: {e} (the scenario defines {} robots)", scenario.robots.len()))
        })?,
        (None, Some(list)) => {
            let text = list.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(",");
            plan::parse_team_sizes(&text, max_team)
                .map_err(|e| usage(format!("{}: [experiment] agents: {e}", scenario_file.display())))?
        }
        (None, None) => vec![scenario.robots.len().min(4)],
    };
    let trials = a.trials.or(exp.trials).unwrap_or(1);
    if trials == 0 || trials > 1000 {
        return Err(usage(format!("--trials {trials}: must be between 1 and 1000")));
    }
    let duration = match (&a.duration, &exp.duration) {
        (Some(d), _) => parse_duration(d).map_err(|e| usage(format!("--duration: {e}")))?,
        (None, Some(d)) => parse_duration(d)
            .map_err(|e| usage(format!("{}: [experiment] duration: {e}", scenario_file.display())))?,
        (None, None) => scenario.duration,
    };
    if duration < SimDuration::from_secs(1) {
        return Err(usage("--duration: a trial must last at least 1 s of sim time"));
    }
    let clock_text = a.clock.clone().or(exp.clock.clone()).unwrap_or_else(|| "lockstep".into());
    let clock = ClockMode::parse(&clock_text).map_err(|e| usage(format!("--clock: {e}")))?;
    let options = FaultConfig::from_options(
        a.loss.or(exp.loss),
        a.ack_loss.or(exp.ack_loss),
        a.latency.as_deref().or(exp.latency.as_deref()),
    )
    .map_err(|e| usage(e.to_string()))?;
    let options = with_more_fault_options(a, &exp, options).map_err(usage)?;
    let faults = presets::merge_faults(scenario.faults.as_ref(), options);
    faults.validate().map_err(|e| usage(e.to_string()))?;
    let kill_texts: Vec<String> =
        if a.kill.is_empty() { exp.kill.clone().unwrap_or_default() } else { a.kill.clone() };
    let mut kills = Vec::new();
    for k in &kill_texts {
        let spec = KillSpec::parse(k).map_err(|e| usage(format!("--kill {e}")))?;
        let smallest = team_sizes.iter().copied().min().unwrap_or(0);
        if let KillTarget::Agent(agent) = spec.target
            && agent >= smallest
        {
            return Err(usage(format!("--kill {k}: agent {agent} does not exist in a team of {smallest}")));
        }
        if spec.at >= duration {
            return Err(usage(format!("--kill {k}: the kill time is after the end of the trial")));
        }
        kills.push(spec);
    }
    let hosts = match a.hosts.as_deref().or(exp.hosts.as_deref()) {
        None => None,
        Some(spec) => {
            for &n in &team_sizes {
                bus::hosts::HostPlan::parse(spec, n)
                    .map_err(|e| usage(format!("--hosts {e} (team of {n})")))?;
            }
            let remote: Vec<String> = a
                .remote
                .as_deref()
                .map(|r| r.split(',').map(|h| h.trim().to_string()).filter(|h| !h.is_empty()).collect())
                .unwrap_or_default();
            for h in &remote {
                let plan = bus::hosts::HostPlan::parse(spec, team_sizes[0]).map_err(usage)?;
                if h == bus::hosts::MAIN_HOST || !plan.has_host(h) {
                    return Err(usage(format!("--remote {h}: not one of the other hosts of --hosts {spec}")));
                }
            }
            if !remote.is_empty() && (team_sizes.len() * methods.len() > 1 || trials > 1) {
                return Err(usage(
                    "--remote: a run with another machine has one trial (one method, one team size, --trials 1)",
                ));
            }
            if let Some(e) = &a.listen
                && !e.starts_with("tcp/")
            {
                return Err(usage(format!("--listen {e}: expected tcp/HOST:PORT, e.g. tcp/0.0.0.0:7447")));
            }
            let plan = bus::hosts::HostPlan::parse(spec, team_sizes[0]).map_err(usage)?;
            for k in &kills {
                if let KillTarget::Agent(agent) = k.target
                    && remote.iter().any(|r| r == plan.host_of(agent as u32))
                {
                    return Err(usage(format!(
                        "--kill {}: agent {agent} runs on the remote host {}; the harness cannot kill it",
                        k.process(),
                        plan.host_of(agent as u32)
                    )));
                }
            }
            Some(trial::Hosts {
                spec: spec.to_string(),
                bridge_program: bridge_program()?,
                remote,
                listen: a.listen.clone(),
            })
        }
    };
    for k in &kills {
        if let KillTarget::Bridge(h) = &k.target {
            let known = hosts.as_ref().is_some_and(|hs| {
                team_sizes
                    .iter()
                    .all(|&n| bus::hosts::HostPlan::parse(&hs.spec, n).is_ok_and(|p| p.has_host(h)))
            });
            if !known {
                return Err(usage(format!("--kill bridge-{h}@...: no host '{h}' in --hosts")));
            }
        }
    }
    let smallest = team_sizes.iter().copied().min().unwrap_or(0);
    for rule in &faults.rules {
        for part in &rule.partitions {
            if let Some(a) = part.agents.iter().find(|&&a| a as usize >= smallest) {
                return Err(usage(format!(
                    "--partition (or a [faults] partition): agent {a} does not exist in a team of {smallest}"
                )));
            }
        }
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or(if cores >= 2 { 2 } else { 1 });
    if jobs == 0 || jobs > 16 {
        return Err(usage(format!("--jobs {jobs}: must be between 1 and 16")));
    }
    // Everything the run needs of its scenario, before any process starts (scenario::check).
    let plan = scenario::check::RunPlan {
        teams: &team_sizes,
        teams_from: if a.agents.is_some() {
            "--agents"
        } else if exp.agents.is_some() {
            "experiment.agents"
        } else {
            "robots"
        },
        max_team,
        duration,
        duration_from: if a.duration.is_some() {
            "--duration"
        } else if exp.duration.is_some() {
            "experiment.duration"
        } else {
            "duration"
        },
    };
    let checked = scenario::check::check(&scenario, &plan).map_err(|e| usage(e.to_string()))?;
    for w in &checked.warnings {
        eprintln!("patrolbench run: warning: {w}");
    }
    let program =
        std::env::current_exe().map_err(|e| usage(format!("cannot find the patrolbench executable: {e}")))?;
    let seed = a.seed.unwrap_or(scenario.seed);
    let params = allocation::method_params::MethodParams::from_scenario(&scenario, &a.set)
        .map_err(|e| usage(e.to_string()))?;
    Ok(RunConfig {
        scenario_file,
        scenario,
        methods,
        team_sizes,
        trials,
        seed,
        duration,
        clock,
        faults,
        kills,
        hosts,
        out,
        jobs,
        progress: !a.quiet,
        created_by: std::iter::once("patrolbench".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        program,
        method_overrides: a.set.clone(),
        params,
        record: a.record,
    })
}

/// `run --sweep`: one run per level into sub-folders, then sweep.json, a table and sweep.svg.
fn sweep_command(args: &RunArgs) -> ExitCode {
    let fail = |msg: String| {
        eprintln!("patrolbench run: {msg}");
        ExitCode::from(2)
    };
    let sweep = match crate::sweep::Sweep::parse(args.sweep.as_deref().unwrap_or_default()) {
        Ok(s) => s,
        Err(msg) => return fail(msg),
    };
    let base = args.out.clone().unwrap_or_else(default_out);
    let mut configs = Vec::new();
    for &level in &sweep.levels {
        let mut a = args.clone();
        a.sweep = None;
        a.out = Some(base.join(sweep.folder(level)));
        match sweep.fault.as_str() {
            name if sweep.is_method_parameter() => a.set.push((name.to_string(), format!("{level}"))),
            "ack-loss" => a.ack_loss = Some(level),
            "loss" => a.loss = Some(level),
            "duplicate" => a.duplicate = Some(level),
            "reorder" => a.reorder = Some(level),
            _ => a.burst_loss = Some(format!("{level}:5")),
        }
        match resolve_run(&a) {
            Ok(cfg) => configs.push((level, cfg)),
            Err(UsageError(msg)) => return fail(msg),
        }
    }
    let mut points = Vec::new();
    let mut failed = false;
    for (level, cfg) in &configs {
        eprintln!("patrolbench: sweep {}={level} -> {}", sweep.fault, cfg.out.display());
        match run::run(cfg) {
            Ok(result) => {
                print_outcomes(&result.outcomes);
                if result.interrupted {
                    return ExitCode::from(run_exit_code(&result, cfg));
                }
                failed |= result.any_failed();
                points.push(crate::sweep::point(*level, sweep.folder(*level), &result.summary));
            }
            Err(e) => {
                eprintln!("patrolbench run: {e}");
                return ExitCode::from(exit_code::HARNESS_ERROR);
            }
        }
    }
    let summary = crate::sweep::SweepSummary { fault: sweep.fault.clone(), points };
    print!("{}", crate::sweep::table(&summary));
    let json = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
    let written = std::fs::write(base.join("sweep.json"), json)
        .map_err(|e| e.to_string())
        .and_then(|_| crate::sweep::figure(&summary))
        .and_then(|svg| std::fs::write(base.join("sweep.svg"), svg).map_err(|e| e.to_string()));
    if let Err(e) = written {
        eprintln!("patrolbench run: {}: {e}", base.display());
        return ExitCode::from(exit_code::HARNESS_ERROR);
    }
    println!("sweep: {} and {}", base.join("sweep.json").display(), base.join("sweep.svg").display());
    ExitCode::from(if failed { exit_code::TRIAL_FAILED } else { exit_code::OK })
}

/// The fault options beyond `--loss`, `--ack-loss` and `--latency` (or their `[experiment]`
/// fields), appended as further rules.
fn with_more_fault_options(
    a: &RunArgs,
    exp: &Experiment,
    mut faults: FaultConfig,
) -> Result<FaultConfig, String> {
    if let Some(text) = a.burst_loss.as_deref().or(exp.burst_loss.as_deref()) {
        faults.rules.push(presets::burst_loss_rule(text)?);
    }
    if let Some(p) = a.duplicate.or(exp.duplicate) {
        faults.rules.push(presets::probability_rule("duplicate", p)?);
    }
    if let Some(p) = a.reorder.or(exp.reorder) {
        faults.rules.push(presets::probability_rule("reorder", p)?);
    }
    let partitions =
        if a.partition.is_empty() { exp.partition.clone().unwrap_or_default() } else { a.partition.clone() };
    for text in &partitions {
        faults.rules.push(presets::partition_rule(text)?);
    }
    Ok(faults)
}

/// The world role: the world binary's entry point, run inside this executable.
fn world_role(args: Vec<OsString>) -> ExitCode {
    world::cli::main_with_args(args)
}
