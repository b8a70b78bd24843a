//! The `agent` command line (also reached as `patrolbench agent ...`).

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

use crate::process::{AgentOptions, ClockMode};

/// One robot's agent process: runs its allocation method, drives its robot through the world
/// process, and takes part in the world's clock over the run's iceoryx2 services.
#[derive(Parser, Debug)]
#[command(name = "agent", version, about, long_about = None)]
pub struct AgentArgs {
    /// Scenario file (TOML) of the run.
    #[arg(long)]
    pub scenario: PathBuf,
    /// The run id that namespaces the run's services.
    #[arg(long)]
    pub run_id: u64,
    /// This agent's id (0-based; robot `agent` of the scenario's team).
    #[arg(long)]
    pub agent: u32,
    /// Team size of the run.
    #[arg(long)]
    pub agents: u32,
    /// Allocation method: saude, dtag, dtap or dtas.
    #[arg(long, value_parser = parse_method)]
    pub method: allocation::Method,
    /// Seed of the trial (fault injection draws come from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// lockstep, realtime or realtime:FACTOR (must match the world's).
    #[arg(long, default_value = "lockstep", value_parser = ClockMode::parse)]
    pub clock: ClockMode,
    /// Folder for `agent-<id>.json`.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// TOML file with a `[faults]` table replacing the scenario's fault model.
    #[arg(long)]
    pub faults: Option<PathBuf>,
    /// OWL task description (RDF/XML) replacing the shipped patrolling description.
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// This process replaces one that crashed.
    #[arg(long)]
    pub restarted: bool,
    /// Crash fault: SIGKILL this process itself on the first control tick at or after this sim
    /// time (the harness's `--kill`; exact and repeatable in lockstep).
    #[arg(long, value_parser = scenario::time::parse_duration)]
    pub sigkill_at: Option<scenario::time::SimDuration>,
    /// Busy-poll instead of blocking on events (latency measurements only).
    #[arg(long)]
    pub spin: bool,
    /// Read the world's relay of the team's broadcasts (lockstep; the world started with
    /// `--relay-broadcasts`).
    #[arg(long)]
    pub relayed_broadcasts: bool,
    /// Set a method parameter over the scenario's [methods.*] tables: SECTION.KEY=VALUE, e.g.
    /// saude.window=2s (repeatable; sections saude, dtap, dtas, dtag, interference).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE", value_parser = parse_setting)]
    pub set: Vec<(String, String)>,
}

/// `SECTION.KEY=VALUE` of `--set`.
pub fn parse_setting(s: &str) -> Result<(String, String), String> {
    let (name, value) = s.split_once('=').ok_or_else(|| format!("'{s}': expected SECTION.KEY=VALUE"))?;
    Ok((name.trim().to_string(), value.trim().to_string()))
}

fn parse_method(s: &str) -> Result<allocation::Method, String> {
    s.parse().map_err(|e: allocation::method::UnknownMethod| e.to_string())
}

/// Exit status of an agent that gave up because its robot was stuck (bad input is 2).
pub const EXIT_STUCK: u8 = 3;

/// Parse `args` (program name first) and run the agent; errors go to stderr, exit code 2; a
/// robot stuck too long, exit code [`EXIT_STUCK`].
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match AgentArgs::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    if args.relayed_broadcasts && !matches!(args.clock, ClockMode::Lockstep) {
        eprintln!(
            "agent {}: error: --relayed-broadcasts needs --clock lockstep, not {}",
            args.agent, args.clock
        );
        return ExitCode::from(2);
    }
    let opts = AgentOptions {
        scenario: args.scenario,
        run_id: args.run_id,
        agent: args.agent,
        team_size: args.agents,
        method: args.method,
        seed: args.seed,
        clock: args.clock,
        out: args.out,
        faults: args.faults,
        task: args.task,
        restarted: args.restarted,
        sigkill_at: args.sigkill_at,
        spin: args.spin,
        relayed: args.relayed_broadcasts,
        method_overrides: args.set,
    };
    match crate::process::run(&opts) {
        Ok(report) => match report.gave_up {
            // the last line on stderr names the reason
            Some(why) => {
                eprintln!("agent {}: exiting with status {EXIT_STUCK}: {why}", opts.agent);
                ExitCode::from(EXIT_STUCK)
            }
            None => ExitCode::SUCCESS,
        },
        Err(e) => {
            eprintln!("agent {}: error: {e}", opts.agent);
            ExitCode::from(2)
        }
    }
}
