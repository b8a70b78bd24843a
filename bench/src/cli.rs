//! The `patrolbench` command line: parse, validate (every bad value named by its option), and
//! dispatch to the library. Also the hidden `world` and `agent` roles the harness re-executes
//! itself in, so one binary carries every process of a run.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use scenario::time::SimDuration;

use crate::exit_code;
use crate::presets;
use crate::run::{self, RunConfig};
use crate::run_args::{RunArgs, UsageError, default_out, resolve_run};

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
        /// Write the named preset's scenario files into DIR [default: ./NAME, a folder named
        /// after the preset] and print the `run --scenario` command that runs them.
        #[arg(long, num_args = 1..=2, value_names = ["NAME", "DIR"])]
        write: Option<Vec<String>>,
        /// With --write: overwrite files that exist [default: refuse and name them].
        #[arg(long, requires = "write")]
        force: bool,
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
    /// The full lockstep run beside the world alone with scripted robots, per team size:
    /// real-time factors, their ratio, agent memory and CPU, world time per tick (scale.json).
    Scale(Box<crate::scale::ScaleArgs>),
    /// A latency-bench agent or raw transport peer (started by `latency`).
    #[command(hide = true, disable_help_flag = true)]
    LatencyAgent {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// The world process (started by `run`; runnable by hand, see `patrolbench world --help`).
    #[command(disable_help_flag = true)]
    World {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// An agent process (started by `run`; see `patrolbench agent --help`).
    #[command(disable_help_flag = true)]
    Agent {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
}

/// Entry point of the `patrolbench` binary.
pub fn main() -> ExitCode {
    // Die quietly on a closed pipe (`patrolbench run | head`) instead of panicking in print!.
    // SAFETY: signal(2) with SIG_DFL installs no handler of ours, so nothing can run in a signal
    // context; it is called before any thread starts.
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
        Command::LatencyAgent { args } => {
            crate::latency::agent::main_with_args(prefixed("latency-agent", args))
        }
        Command::Latency(args) => match crate::latency::resolve(&args, default_out)
            .and_then(|cfg| crate::latency::create_out(&cfg).map(|()| cfg))
        {
            Err(msg) => {
                eprintln!("patrolbench latency: {msg}");
                ExitCode::from(2)
            }
            Ok(cfg) => crate::latency::command(&cfg),
        },
        Command::Join(args) => crate::join::command(&args),
        Command::Scale(args) => crate::scale::command(&args),
        Command::Presets { write, force } => presets_command(write, force),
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

fn presets_command(write: Option<Vec<String>>, force: bool) -> ExitCode {
    if let Some(w) = write {
        return match write_preset_command(&w[0], w.get(1).map(Path::new), force) {
            Ok(text) => {
                print!("{text}");
                ExitCode::SUCCESS
            }
            Err(msg) => {
                eprintln!("patrolbench presets: {msg}");
                ExitCode::from(exit_code::BAD_INPUT)
            }
        };
    }
    println!("{:<16} summary", "preset");
    for p in presets::PRESETS {
        println!("{:<16} {}", p.name, p.summary);
    }
    println!(
        "\n`patrolbench presets --write NAME [DIR]` writes a preset's scenario files (into ./NAME by default) to edit and run with --scenario."
    );
    ExitCode::SUCCESS
}

/// Where `presets --write` writes: DIR, else a folder named after the preset.
fn preset_folder(p: &presets::Preset, dir: Option<&Path>) -> PathBuf {
    dir.map_or_else(|| PathBuf::from(p.name), Path::to_path_buf)
}

/// `presets --write NAME [DIR]`: the preset's files into DIR (default `./NAME`), refusing to
/// overwrite any file without `force`; what to print on success (the `run --scenario` command).
fn write_preset_command(name: &str, dir: Option<&Path>, force: bool) -> Result<String, String> {
    let p = presets::find(name).ok_or_else(|| presets::unknown_preset("--write", name))?;
    let dir = preset_folder(p, dir);
    let existing = presets::existing_files(p, &dir);
    if !force && let Some(first) = existing.first() {
        return Err(format!(
            "--write {name} {}: {} exists ({} of the preset's files are there already); nothing written: choose another folder or add --force to overwrite",
            dir.display(),
            first.display(),
            existing.len()
        ));
    }
    let path =
        presets::write_preset(p, &dir).map_err(|e| format!("--write {name} {}: {e}", dir.display()))?;
    Ok(format!(
        "wrote preset '{name}' into {}\nrun it with:\n  patrolbench run --scenario {}\n",
        dir.display(),
        path.display()
    ))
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

/// The world role: the world binary's entry point, run inside this executable.
fn world_role(args: Vec<OsString>) -> ExitCode {
    world::cli::main_with_args(args)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn top_level_help_lists_world_and_agent() {
        let help = Cli::command().render_help().to_string();
        for sub in ["run", "presets", "report", "world", "agent"] {
            assert!(help.lines().any(|l| l.trim_start().starts_with(&format!("{sub} "))), "{sub}:\n{help}");
        }
        assert!(!help.contains("latency-agent"), "the latency bench's peer stays hidden:\n{help}");
    }

    #[test]
    fn a_misspelt_subcommand_gets_a_suggestion() {
        for (typed, meant) in [("reprot", "report"), ("presest", "presets")] {
            let e = Cli::try_parse_from(["patrolbench", typed]).err().expect("refused").render().to_string();
            assert!(e.contains(&format!("similar subcommand exists: '{meant}'")), "{typed}: {e}");
        }
    }

    #[test]
    fn presets_write_refuses_to_overwrite_without_force_and_prints_the_run_command() {
        let dir = std::env::temp_dir().join(format!("term-presets-write-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let said = write_preset_command("grid-test", Some(&dir), false).unwrap_or_else(|e| panic!("{e}"));
        let toml = dir.join("scenarios/grid-test.toml");
        assert!(said.contains(&format!("patrolbench run --scenario {}", toml.display())), "{said}");
        scenario::spec::load(&toml).expect("the written scenario loads");
        std::fs::write(&toml, "edited").unwrap();
        let e = write_preset_command("grid-test", Some(&dir), false).expect_err("refused");
        assert!(e.contains("exists") && e.contains("--force") && e.contains("nothing written"), "{e}");
        assert_eq!(std::fs::read_to_string(&toml).unwrap(), "edited", "the user's edit is kept");
        write_preset_command("grid-test", Some(&dir), true).unwrap_or_else(|e| panic!("{e}"));
        assert_ne!(std::fs::read_to_string(&toml).unwrap(), "edited", "--force overwrites");
        let e = write_preset_command("grid-tset", Some(&dir), false).expect_err("unknown");
        assert!(e.contains("did you mean 'grid-test'?"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn presets_write_without_a_folder_names_it_after_the_preset() {
        let p = presets::find("crash").unwrap();
        assert_eq!(preset_folder(p, None), PathBuf::from("crash"));
        assert_eq!(preset_folder(p, Some(Path::new("x/y"))), PathBuf::from("x/y"));
        let cli =
            Cli::try_parse_from(["patrolbench", "presets", "--write", "crash"]).expect("DIR is optional");
        assert!(matches!(cli.command, Command::Presets { write: Some(w), force: false } if w == ["crash"]));
    }
}
