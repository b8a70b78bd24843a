//! Every measurement of a latency run, per team size and block: the raw ping-pong and fan-out,
//! the negotiations ([`super::drive`]) and, with `--bridged`, the bridged negotiations.

use std::ffi::OsString;
use std::path::Path;
use std::time::Duration;

use bus::hosts::{HostPlan, MAIN_HOST};
use hdrhistogram::Histogram;
use scenario::time::ClockMode;

use super::config::{Announcers, LatencyConfig, LatencyError, err};
use super::hist::{add, histogram, quantile_us, ratio_p50};
use super::procs::{finish_run, fresh_run_id, reap, spawn_role};
use super::{drive, merge, placement};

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

/// The whole run's measurements.
pub struct LatencyMeasurement {
    pub teams: Vec<TeamMeasurement>,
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

fn pin(cpus: &[usize]) -> Result<(), LatencyError> {
    placement::pin_to(cpus)
        .map_err(|e| err(format!("--cpus: cannot run on CPUs {}: {e}", placement::list(cpus))))
}
