//! `patrolbench latency`'s options ([`LatencyArgs`]), their resolution ([`resolve`]) into a
//! [`LatencyConfig`], and the run's error type.

use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

pub use super::plan::Announcers;
use clap::Args;

use super::placement;

/// The command line of `patrolbench latency`.
#[derive(Args, Debug, Clone)]
pub struct LatencyArgs {
    /// Team sizes, comma-separated (2..=64 each), e.g. 2,8,24,48.
    #[arg(long, default_value = "2,8,24")]
    pub agents: String,
    /// Measured negotiations per team size (also the raw round trips measured).
    #[arg(long, default_value_t = 1000)]
    pub rounds: u32,
    /// Rounds run before measuring (in every block).
    #[arg(long, default_value_t = 20)]
    pub warmup: u32,
    /// Alternate the raw baselines and the negotiations in this many blocks of rounds/blocks
    /// each, every block with fresh processes, and pool the blocks: a ratio then compares
    /// figures taken in the same stretches of time (and process placements), not minutes apart
    /// (see docs/latency.md).
    #[arg(long, default_value_t = 10)]
    pub blocks: u32,
    /// Loss probability of every coordination message.
    #[arg(long)]
    pub loss: Option<f64>,
    /// Loss probability of acknowledgements only.
    #[arg(long)]
    pub ack_loss: Option<f64>,
    /// Latency of coordination messages: `DUR[:JITTER]`, e.g. 2ms:1ms (real time here).
    #[arg(long)]
    pub latency: Option<String>,
    /// Busy-poll instead of blocking on events (burns a core per process).
    #[arg(long)]
    pub spin: bool,
    /// Every agent replies: the announcer's own offer is made the worst.
    #[arg(long)]
    pub all_reply: bool,
    /// Who announces: one (agent 0 every round, the raw fan-out's shape) or rotate (agent r mod
    /// N in round r; each announcer's publishers and lanes are then cold when used).
    #[arg(long, value_enum, default_value_t = Announcers::One)]
    pub announcers: Announcers,
    /// Also measure each team split across two hosts: the upper half of the agents on host `b`,
    /// its own iceoryx2 domain, behind the Zenoh bridge on loopback (needs patrolbench-bridge).
    #[arg(long)]
    pub bridged: bool,
    /// CPUs of each measurement, the same for a raw baseline and the negotiations compared with
    /// it: auto (pairs that take turns, i.e. the ping-pong and a team of 2, on one CPU; larger
    /// teams on all), all (no pinning), or a list such as 0 or 0-1.
    #[arg(long, default_value = "auto")]
    pub cpus: String,
    /// Seed of the round plan and of the fault injection.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (default: a new folder under runs/).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A validated latency run.
#[derive(Clone, Debug)]
pub struct LatencyConfig {
    pub teams: Vec<u32>,
    pub rounds: u32,
    pub warmup: u32,
    /// Blocks the measured rounds are split into (see [`LatencyArgs::blocks`]).
    pub blocks: u32,
    pub loss: Option<f64>,
    pub ack_loss: Option<f64>,
    pub latency: Option<String>,
    /// Largest injected delay (fixed + jitter), for the answer fallback.
    pub max_delay: Duration,
    pub spin: bool,
    pub all_reply: bool,
    pub announcers: Announcers,
    pub cpus: placement::CpuPolicy,
    /// The CPUs the harness was allowed at start (`--cpus auto` and `all` choose from these).
    pub allowed_cpus: Vec<usize>,
    pub seed: u64,
    pub out: PathBuf,
    pub program: PathBuf,
    /// `--bridged`: the bridge program.
    pub bridge_program: Option<PathBuf>,
}

/// Why a latency run failed.
#[derive(Debug)]
pub struct LatencyError(pub String);

impl fmt::Display for LatencyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for LatencyError {}

pub(crate) fn err(msg: impl Into<String>) -> LatencyError {
    LatencyError(msg.into())
}

/// Check the options; every message names its option. Nothing is written: [`create_out`]
/// creates the folder afterwards.
pub fn resolve(a: &LatencyArgs, default_out: impl FnOnce() -> PathBuf) -> Result<LatencyConfig, String> {
    let mut teams = Vec::new();
    for part in a.agents.split(',') {
        let n: u32 = part
            .trim()
            .parse()
            .map_err(|_| format!("--agents: '{}' is not a team size (e.g. 2,8,24)", part.trim()))?;
        if !(2..=bus::wire::MAX_TEAM as u32).contains(&n) {
            return Err(format!("--agents: {n}: a latency team has 2 to {} agents", bus::wire::MAX_TEAM));
        }
        if !teams.contains(&n) {
            teams.push(n);
        }
    }
    if a.rounds == 0 || a.rounds > 1_000_000 {
        return Err(format!("--rounds {}: must be between 1 and 1000000", a.rounds));
    }
    if a.warmup > 100_000 {
        return Err(format!("--warmup {}: at most 100000", a.warmup));
    }
    if a.blocks == 0 || a.blocks > a.rounds.min(100) {
        return Err(format!(
            "--blocks {}: must be between 1 and the smaller of --rounds ({}) and 100",
            a.blocks, a.rounds
        ));
    }
    let faults = scenario::faults::FaultConfig::from_options(a.loss, a.ack_loss, a.latency.as_deref())
        .map_err(|e| e.to_string())?;
    faults.validate().map_err(|e| e.to_string())?;
    let max_delay = match &a.latency {
        None => Duration::ZERO,
        Some(text) => text
            .split(':')
            .map(|p| scenario::time::parse_duration(p).map(|d| Duration::from_micros(d.micros())))
            .sum::<Result<Duration, _>>()
            .map_err(|e| format!("--latency: {e}"))?,
    };
    let cpus = placement::CpuPolicy::parse(&a.cpus)?;
    let allowed_cpus =
        placement::allowed_cpus().map_err(|e| format!("--cpus: cannot read this process's CPUs: {e}"))?;
    let bridge_program = if a.bridged { Some(crate::bridge::bridge_program()?) } else { None };
    let out = a.out.clone().unwrap_or_else(default_out);
    if out.exists() && std::fs::read_dir(&out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(format!(
            "--out {}: the folder exists and is not empty (choose a new one)",
            out.display()
        ));
    }
    let program =
        std::env::current_exe().map_err(|e| format!("cannot find the patrolbench executable: {e}"))?;
    Ok(LatencyConfig {
        teams,
        rounds: a.rounds,
        warmup: a.warmup,
        blocks: a.blocks,
        loss: a.loss,
        ack_loss: a.ack_loss,
        latency: a.latency.clone(),
        max_delay,
        spin: a.spin,
        all_reply: a.all_reply,
        announcers: a.announcers,
        cpus,
        allowed_cpus,
        seed: a.seed,
        out,
        program,
        bridge_program,
    })
}

/// Create the run folder of a resolved latency run (a bad `--out` is the user's: exit 2).
pub fn create_out(cfg: &LatencyConfig) -> Result<(), String> {
    std::fs::create_dir_all(&cfg.out).map_err(|e| format!("--out {}: {e}", cfg.out.display()))
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        args: LatencyArgs,
    }

    const OUT: &str = "/nonexistent/benchcli-latency/out";

    fn resolved(list: &[&str]) -> Result<LatencyConfig, String> {
        let cmd = Cmd::try_parse_from(["latency"].iter().chain(list)).map_err(|e| e.to_string())?;
        resolve(&cmd.args, || PathBuf::from(OUT))
    }

    #[test]
    fn the_defaults_resolve_and_nothing_is_written() {
        let c = resolved(&[]).expect("the defaults are valid");
        assert_eq!(c.teams, vec![2, 8, 24]);
        assert_eq!((c.rounds, c.warmup, c.blocks, c.seed), (1000, 20, 10, 1));
        assert_eq!(c.max_delay, Duration::ZERO);
        assert!(c.bridge_program.is_none());
        assert_eq!(c.out, PathBuf::from(OUT));
        assert!(!c.out.exists(), "resolve creates no folder");
    }

    #[test]
    fn options_resolve() {
        let c = resolved(&["--agents", "4,2,4", "--rounds", "30", "--blocks", "3", "--latency", "2ms:1ms"])
            .expect("valid");
        assert_eq!(c.teams, vec![4, 2], "repeats are dropped, order kept");
        assert_eq!((c.rounds, c.blocks), (30, 3));
        assert_eq!(c.max_delay, Duration::from_millis(3), "fixed plus jitter");
    }

    #[test]
    fn every_bad_value_is_named_by_its_option() {
        let cases: &[(&[&str], &str)] = &[
            (&["--agents", "1"], "--agents: 1: a latency team has 2 to"),
            (&["--agents", "2,x"], "--agents: 'x' is not a team size"),
            (&["--rounds", "0"], "--rounds 0: must be between 1 and 1000000"),
            (&["--warmup", "100001"], "--warmup 100001: at most 100000"),
            (&["--blocks", "0"], "--blocks 0: must be between 1 and"),
            (
                &["--rounds", "3", "--blocks", "4"],
                "--blocks 4: must be between 1 and the smaller of --rounds (3)",
            ),
            (&["--loss", "1.5"], "--loss"),
            (&["--ack-loss=-0.1"], "--ack-loss"),
            (&["--latency", "soon"], "--latency"),
            (&["--cpus", "fast"], "--cpus"),
        ];
        let mut wrong = Vec::new();
        for (list, expected) in cases {
            match resolved(list) {
                Ok(_) => wrong.push(format!("{list:?}: resolved, expected '{expected}'")),
                Err(e) if !e.contains(expected) => wrong.push(format!("{list:?}: '{e}' lacks '{expected}'")),
                Err(_) => {}
            }
        }
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }
}
