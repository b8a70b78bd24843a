//! `patrolbench latency`: negotiation round trip and shortest-path update latency across real
//! processes, beside the raw iceoryx2 transport measured in the same run.
//!
//! For each team size N it spawns N latency-agent processes ([`agents::latency`]) and drives
//! a fixed number of SAUDE negotiations as a clock-only world ([`drive`]), in blocks: each
//! block runs the raw ping-pong and the raw N-way fan-out ([`bus::raw`]) with peers spawned as
//! the same binary's hidden `latency-agent --role pong|leaf`, then its share of the
//! negotiations, and the blocks are pooled. Records of every process carry
//! CLOCK_MONOTONIC stamps and are merged per round ([`merge`]); [`output`] writes the table,
//! `latency.json`, `.hgrm` files and the SVG; [`placement`] pins each measurement to its CPUs
//! (`--cpus`).

pub mod drive;
pub mod figure;
pub mod merge;
pub mod output;
pub mod placement;

use std::ffi::OsString;
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub use agents::latency::Announcers;
use bus::hosts::{HostPlan, MAIN_HOST};
use clap::Args;
use hdrhistogram::Histogram;
use scenario::time::ClockMode;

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
    /// figures taken in the same stretches of time (and process placements), not minutes apart.
    /// Ten by default: a block's raw ping-pong is short enough to fall in one of its two speeds
    /// (see docs/latency.md), so a run needs several blocks for a stable baseline.
    #[arg(long, default_value_t = 10)]
    pub blocks: u32,
    /// Loss probability of every coordination message.
    #[arg(long)]
    pub loss: Option<f64>,
    /// Loss probability of acknowledgements only.
    #[arg(long)]
    pub ack_loss: Option<f64>,
    /// Latency of coordination messages: DUR[:JITTER], e.g. 2ms:1ms (real time here).
    #[arg(long)]
    pub latency: Option<String>,
    /// Busy-poll instead of blocking on events (burns a core per process).
    #[arg(long)]
    pub spin: bool,
    /// Notify every receiving agent, awake or not. By default agents post to the run's presence
    /// table instead of notifying an agent that is awake (see docs/latency.md).
    #[arg(long)]
    pub notify_always: bool,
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
    pub notify_always: bool,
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

/// Check the options; every message names its option.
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
    let bridge_program = if a.bridged { Some(crate::cli::bridge_program().map_err(|e| e.0)?) } else { None };
    let out = a.out.clone().unwrap_or_else(default_out);
    if out.exists() && std::fs::read_dir(&out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(format!(
            "--out {}: the folder exists and is not empty (choose a new one)",
            out.display()
        ));
    }
    std::fs::create_dir_all(&out).map_err(|e| format!("--out {}: {e}", out.display()))?;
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
        notify_always: a.notify_always,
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

/// Histograms in nanoseconds: 1 ns .. 60 s, 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("static histogram bounds are valid")
}

/// Everything one team size measured.
pub struct TeamMeasurement {
    pub agents: u32,
    /// The CPUs of the ping-pong and of the team (with its fan-out), see [`placement`].
    pub pingpong_cpus: Vec<usize>,
    pub team_cpus: Vec<usize>,
    /// `--bridged`: the CPUs of the bridged negotiations (never one: bridges form a pipeline).
    pub bridged_cpus: Vec<usize>,
    /// The raw 2-process ping-pong, measured beside this team.
    pub pingpong: Histogram<u64>,
    pub fanout: Histogram<u64>,
    pub merged: merge::Merged,
    /// `--bridged`: the same negotiations with the upper half of the team behind the bridge.
    pub bridged: Option<merge::Merged>,
    /// Each block's own p50 ratios (the spread behind the pooled figures).
    pub block_ratios: Vec<BlockRatios>,
}

/// One block's p50 ratios: round trip / raw ping-pong, all offers / raw fan-out, with the p50s
/// they divide (microseconds; 0 when empty): a ratio that moves shows which side moved (the raw
/// ping-pong's round trips come in a fast and a slow mode, see docs/latency.md).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BlockRatios {
    pub round_trip: Option<f64>,
    pub all_offers: Option<f64>,
    pub round_trip_p50_us: f64,
    pub raw_pingpong_p50_us: f64,
    pub all_offers_p50_us: f64,
    pub raw_fanout_p50_us: f64,
}

impl BlockRatios {
    fn of(
        first_offer: &Histogram<u64>,
        pingpong: &Histogram<u64>,
        all_offers: &Histogram<u64>,
        fanout: &Histogram<u64>,
    ) -> Self {
        BlockRatios {
            round_trip: ratio_p50(first_offer, pingpong),
            all_offers: ratio_p50(all_offers, fanout),
            round_trip_p50_us: quantile_us(first_offer, 0.5),
            raw_pingpong_p50_us: quantile_us(pingpong, 0.5),
            all_offers_p50_us: quantile_us(all_offers, 0.5),
            raw_fanout_p50_us: quantile_us(fanout, 0.5),
        }
    }
}

/// Quantile `q` of a nanosecond histogram, in microseconds (0 when empty).
pub(crate) fn quantile_us(h: &Histogram<u64>, q: f64) -> f64 {
    if h.is_empty() { 0.0 } else { h.value_at_quantile(q) as f64 / 1000.0 }
}

/// p50 of `ours` over p50 of `raw`; None when either is empty.
pub(crate) fn ratio_p50(ours: &Histogram<u64>, raw: &Histogram<u64>) -> Option<f64> {
    (!ours.is_empty() && !raw.is_empty()).then(|| quantile_us(ours, 0.5) / quantile_us(raw, 0.5))
}

/// The whole run's measurements.
pub struct LatencyMeasurement {
    pub teams: Vec<TeamMeasurement>,
}

/// A run id no other run on this machine uses (pid, time and a counter).
fn fresh_run_id(k: u64) -> u64 {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    ((std::process::id() as u64) << 24) | ((nanos as u64 & 0xffff) << 8) | (k & 0xff)
}

/// Spawn this binary in the hidden `latency-agent` role, on `host` (its iceoryx2 domain).
pub(crate) fn spawn_role(
    program: &Path,
    args: &[OsString],
    log: &Path,
    host: &str,
) -> Result<Child, LatencyError> {
    let stderr = std::fs::File::create(log).map_err(|e| err(format!("{}: {e}", log.display())))?;
    let mut command = Command::new(program);
    crate::supervise::die_with_parent(&mut command);
    command
        .env(bus::hosts::HOST_ENV, host)
        .arg("latency-agent")
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .map_err(|e| err(format!("cannot start {}: {e}", program.display())))
}

/// Wait for children to exit (SIGKILL after `grace`); false if any failed.
pub(crate) fn reap(children: &mut [Child], grace: Duration) -> bool {
    let deadline = Instant::now() + grace;
    let mut ok = true;
    for c in children.iter_mut() {
        loop {
            match c.try_wait() {
                Ok(Some(status)) => {
                    ok &= status.success();
                    break;
                }
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                _ => {
                    let _ = c.kill();
                    let _ = c.wait();
                    ok = false;
                    break;
                }
            }
        }
    }
    ok
}

fn finish_run(run_id: u64) -> Result<(), LatencyError> {
    let left = bus::cleanup::remove_run(run_id).map_err(|e| err(e.to_string()))?;
    if left.is_empty() {
        Ok(())
    } else {
        Err(err(format!("run {run_id} left shared memory behind: {left:?}")))
    }
}

fn raw_pingpong(cfg: &LatencyConfig, run_id: u64) -> Result<Histogram<u64>, LatencyError> {
    let mut args: Vec<OsString> =
        vec!["--role".into(), "pong".into(), "--run-id".into(), run_id.to_string().into()];
    if cfg.spin {
        args.push("--spin".into());
    }
    let mut child = vec![spawn_role(&cfg.program, &args, &cfg.out.join("logs/raw-pong.log"), MAIN_HOST)?];
    let options = bus::raw::RawOptions {
        run_id,
        iterations: cfg.rounds as u64,
        warmup: cfg.warmup as u64,
        spin: cfg.spin,
    };
    let result = bus::raw::run_ping(&options).map_err(|e| err(format!("raw ping-pong: {e}")));
    let ok = reap(&mut child, Duration::from_secs(5));
    let h = result?;
    if !ok {
        return Err(err("raw ping-pong: the pong process failed (see logs/raw-pong.log)"));
    }
    finish_run(run_id)?;
    Ok(h)
}

fn raw_fanout(cfg: &LatencyConfig, run_id: u64, leaves: u32) -> Result<Histogram<u64>, LatencyError> {
    let mut children = Vec::new();
    for i in 0..leaves {
        let mut args: Vec<OsString> = vec![
            "--role".into(),
            "leaf".into(),
            "--run-id".into(),
            run_id.to_string().into(),
            "--agents".into(),
            leaves.to_string().into(),
        ];
        if cfg.spin {
            args.push("--spin".into());
        }
        match spawn_role(
            &cfg.program,
            &args,
            &cfg.out.join(format!("logs/raw-leaf-n{leaves}-{i}.log")),
            MAIN_HOST,
        ) {
            Ok(c) => children.push(c),
            Err(e) => {
                reap(&mut children, Duration::ZERO);
                return Err(e);
            }
        }
    }
    let options = bus::raw::RawOptions {
        run_id,
        iterations: cfg.rounds as u64,
        warmup: cfg.warmup as u64,
        spin: cfg.spin,
    };
    let result =
        bus::raw::run_fanout_root(&options, leaves as usize).map_err(|e| err(format!("raw fan-out: {e}")));
    let ok = reap(&mut children, Duration::from_secs(5));
    let h = result?;
    if !ok {
        return Err(err(format!("raw fan-out to {leaves}: a leaf process failed (see logs/)")));
    }
    finish_run(run_id)?;
    Ok(h)
}

/// The team's negotiations with agents `n/2..n` on host `b`: one bridge per host, connected over
/// loopback TCP, started (and connected) before the agents and stopped after them.
fn bridged_negotiations(
    cfg: &LatencyConfig,
    program: &Path,
    run_id: u64,
    n: u32,
) -> Result<drive::TeamRecords, LatencyError> {
    let plan = HostPlan::parse(&format!("b:{}-{}", n / 2, n - 1), n as usize).map_err(err)?;
    eprintln!("patrolbench latency: {n} agents, {} of them behind the bridge", plan.to_spec());
    let dir = cfg.out.join(format!("bridges-n{n}"));
    std::fs::create_dir_all(&dir).map_err(|e| err(format!("{}: {e}", dir.display())))?;
    let hosts = crate::trial::Hosts {
        spec: plan.to_spec(),
        bridge_program: program.to_path_buf(),
        remote: Vec::new(),
        listen: None,
    };
    let spec = crate::plan::TrialSpec {
        method: crate::plan::Method::Saude,
        agents: n as usize,
        trial: 1,
        seed: cfg.seed,
        dir: dir.clone(),
    };
    let mut sup = crate::supervise::Supervisor::new();
    let started =
        crate::trial::start_bridges(&mut sup, &hosts, &plan, &spec, run_id, ClockMode::Realtime(1.0), &[]);
    let result = started.map_err(err).and_then(|()| drive::negotiations(cfg, run_id, n, Some(&plan)));
    let failed = crate::trial::stop_bridges(&mut sup, Some(&plan));
    sup.shutdown(Duration::from_secs(2));
    let records = result?;
    if let Some(d) = failed.first() {
        return Err(err(format!("{} (see {})", d.description, dir.display())));
    }
    for host in plan.hosts() {
        let left = bus::cleanup::remove_run_in(run_id, host).map_err(|e| err(e.to_string()))?;
        if !left.is_empty() {
            return Err(err(format!("run {run_id} left shared memory behind on host {host}: {left:?}")));
        }
    }
    Ok(records)
}

/// Run every measurement of `cfg`.
pub fn measure(cfg: &LatencyConfig) -> Result<LatencyMeasurement, LatencyError> {
    std::fs::create_dir_all(cfg.out.join("logs")).map_err(|e| err(format!("{}: {e}", cfg.out.display())))?;
    crate::supervise::clean_stale_runs("patrolbench latency");
    let mut k = 0;
    let mut next_id = || {
        k += 1;
        fresh_run_id(k)
    };
    let mut teams = Vec::new();
    for &n in &cfg.teams {
        let who = match cfg.announcers {
            Announcers::One => "agent 0 announcing",
            Announcers::Rotate => "announcers rotating",
        };
        eprintln!(
            "patrolbench latency: {n} agents: raw ping-pong, fan-out and {} negotiations ({who}), in {} blocks",
            cfg.rounds, cfg.blocks
        );
        let pingpong_cpus = cfg.cpus.cpus_for(&cfg.allowed_cpus, true);
        let team_cpus = cfg.cpus.cpus_for(&cfg.allowed_cpus, n == 2);
        let mut pingpong = histogram();
        let mut fanout = histogram();
        let mut merged: Option<merge::Merged> = None;
        let mut block_ratios = Vec::new();
        // Blocks alternate the raw baselines and the negotiations (each with fresh processes),
        // so that slow stretches of this shared machine, and lucky or unlucky placements of
        // one set of processes, fall on both sides of a ratio alike.
        for b in 0..cfg.blocks {
            let block = block_config(cfg, b);
            let logs = block.out.join("logs");
            std::fs::create_dir_all(&logs).map_err(|e| err(format!("{}: {e}", logs.display())))?;
            pin(&pingpong_cpus)?;
            let block_pingpong = raw_pingpong(&block, next_id())?;
            pin(&team_cpus)?;
            let block_fanout = raw_fanout(&block, next_id(), n)?;
            let run_id = next_id();
            let records = drive::negotiations(&block, run_id, n, None)?;
            finish_run(run_id)?;
            let m = merge::merge(&records.agents, n, block.warmup, block.all_reply, records.incomplete);
            block_ratios.push(BlockRatios::of(&m.first_offer, &block_pingpong, &m.all_offers, &block_fanout));
            add(&mut pingpong, &block_pingpong);
            add(&mut fanout, &block_fanout);
            match merged.as_mut() {
                None => merged = Some(m),
                Some(all) => all.absorb(m),
            }
        }
        let merged = merged.ok_or_else(|| err("no block measured"))?;
        // Two bridges and Zenoh's threads form a pipeline: never squeeze them on one CPU.
        let bridged_cpus = cfg.cpus.cpus_for(&cfg.allowed_cpus, false);
        let bridged = match &cfg.bridge_program {
            None => None,
            Some(program) => {
                pin(&bridged_cpus)?;
                let records = bridged_negotiations(cfg, program, next_id(), n)?;
                Some(merge::merge(&records.agents, n, cfg.warmup, cfg.all_reply, records.incomplete))
            }
        };
        teams.push(TeamMeasurement {
            agents: n,
            pingpong_cpus,
            team_cpus,
            bridged_cpus,
            pingpong,
            fanout,
            merged,
            bridged,
            block_ratios,
        });
    }
    pin(&cfg.allowed_cpus)?;
    Ok(LatencyMeasurement { teams })
}

/// Block `b` of `cfg`: its share of the rounds, its own seed (`seed + b`: every block draws new
/// rounds from the plan) and, with several blocks, its own folder `blocks/<b>` for records and
/// logs.
fn block_config(cfg: &LatencyConfig, b: u32) -> LatencyConfig {
    let mut block = cfg.clone();
    let base = cfg.rounds / cfg.blocks;
    block.rounds = base + u32::from(b < cfg.rounds % cfg.blocks);
    block.seed = cfg.seed.wrapping_add(b as u64);
    if cfg.blocks > 1 {
        block.out = cfg.out.join(format!("blocks/{b}"));
    }
    block
}

fn add(pooled: &mut Histogram<u64>, block: &Histogram<u64>) {
    // Same bounds on both sides: adding cannot fail; saturate instead of panicking if it did.
    if pooled.add(block).is_err() {
        for v in block.iter_recorded() {
            pooled.saturating_record_n(v.value_iterated_to(), v.count_at_value());
        }
    }
}

fn pin(cpus: &[usize]) -> Result<(), LatencyError> {
    placement::pin_to(cpus)
        .map_err(|e| err(format!("--cpus: cannot run on CPUs {}: {e}", placement::list(cpus))))
}

/// `patrolbench latency` after parsing: measure, print, write. Exit code 1 on failure.
pub fn command(cfg: &LatencyConfig) -> std::process::ExitCode {
    let result = measure(cfg).and_then(|m| {
        let rows = output::rows(&m);
        print!("{}", output::table(&rows, &m));
        output::write_all(cfg, &m, &rows)?;
        Ok(())
    });
    match result {
        Ok(()) => {
            println!("results: {}", cfg.out.display());
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("patrolbench latency: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
