//! The clock-only world of a latency run: spawns the N latency agents, paces the rounds
//! (prepare tick, go tick, wait for every agent's "done"), ends the run with a final tick and
//! reads back each agent's records.

use std::ffi::OsString;
use std::process::Child;
use std::time::{Duration, Instant};

use clap::ValueEnum;

use allocation::graph::CsrGraph;
use bus::hosts::{HostPlan, MAIN_HOST};
use bus::wire::{AgentSet, ClockTick, HARNESS, TickDone};
use bus::{BusNode, WaitOutcome};
use scenario::time::SimTime;

use super::config::{LatencyConfig, LatencyError, err};
use super::plan::{SCENARIO, round_plan};
use super::procs::{reap, spawn_role};
use super::records::{AgentLatencyRecords, monotonic_ns};

/// How long agents get to start and answer the first prepare tick.
const STARTUP: Duration = Duration::from_secs(20);
/// How long one prepare step may take.
const PREPARE: Duration = Duration::from_secs(10);

/// What the agents of one team recorded.
pub struct TeamRecords {
    pub agents: Vec<AgentLatencyRecords>,
    /// Measured rounds that did not finish (a lost message, or no winner).
    pub incomplete: u32,
}

/// Where a team's agents write their records: `agents-n<N>`, `agents-n<N>-bridged`.
fn agents_folder(n: u32, plan: Option<&HostPlan>) -> String {
    if plan.is_some_and(|p| !p.is_single()) { format!("agents-n{n}-bridged") } else { format!("agents-n{n}") }
}

fn agent_args(cfg: &LatencyConfig, run_id: u64, n: u32, i: u32, folder: &str) -> Vec<OsString> {
    let fallback_ms = 50 + 2 * cfg.max_delay.as_millis() as u64;
    let mut a: Vec<String> = vec![
        "--role".into(),
        "agent".into(),
        "--run-id".into(),
        run_id.to_string(),
        "--agent".into(),
        i.to_string(),
        "--agents".into(),
        n.to_string(),
        "--rounds".into(),
        (cfg.warmup + cfg.rounds).to_string(),
        "--seed".into(),
        cfg.seed.to_string(),
        "--out".into(),
        cfg.out.join(folder).display().to_string(),
        "--fallback-ms".into(),
        fallback_ms.to_string(),
    ];
    if cfg.spin {
        a.push("--spin".into());
    }
    if cfg.all_reply {
        a.push("--all-reply".into());
    }
    if let Some(v) = cfg.announcers.to_possible_value() {
        a.extend(["--announcers".into(), v.get_name().into()]);
    }
    if let Some(p) = cfg.loss {
        a.extend(["--loss".into(), p.to_string()]);
    }
    if let Some(p) = cfg.ack_loss {
        a.extend(["--ack-loss".into(), p.to_string()]);
    }
    if let Some(l) = &cfg.latency {
        a.extend(["--latency".into(), l.clone()]);
    }
    a.into_iter().map(OsString::from).collect()
}

struct Harness {
    bus: BusNode,
    clock: bus::Publisher<ClockTick>,
    done: bus::Subscriber<TickDone>,
    waiter: bus::Waiter,
    wakers: bus::Wakers,
    team: AgentSet,
    /// The patrol graph the agents negotiate on (the harness derives the same round plan).
    graph: CsrGraph,
}

impl Harness {
    /// Publish a tick and wake the agents of `wake` (the others read it on their next wake-up).
    fn tick_to(&mut self, tick: u64, is_final: bool, wake: AgentSet) -> Result<(), LatencyError> {
        let now = SimTime(monotonic_ns() / 1000);
        let t = ClockTick { tick, sim_time_us: now.micros(), is_control_tick: true, is_final };
        self.clock.send(&t, AgentSet::EMPTY, now, now).map_err(|e| err(e.to_string()))?;
        self.wakers.wake_agents(&self.bus, wake, bus::WakeHint::EVERYTHING).map_err(|e| err(e.to_string()))
    }

    fn tick(&mut self, tick: u64, is_final: bool) -> Result<(), LatencyError> {
        self.tick_to(tick, is_final, self.team)
    }

    /// Wait until every agent reported `tick`, at most until `deadline`; the agents that did.
    fn collect(
        &mut self,
        tick: u64,
        deadline: Instant,
        children: &mut [Child],
        repeat: bool,
    ) -> Result<AgentSet, LatencyError> {
        let mut seen = AgentSet::EMPTY;
        let mut last_repeat = Instant::now();
        while seen != self.team {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            match self
                .waiter
                .wait((deadline - now).min(Duration::from_millis(100)))
                .map_err(|e| err(e.to_string()))?
            {
                WaitOutcome::Shutdown => return Err(err("interrupted")),
                WaitOutcome::Woken | WaitOutcome::Timeout => {}
            }
            while let Some(s) = self.done.receive().map_err(|e| err(e.to_string()))? {
                let d = s.payload().payload;
                if d.tick == tick {
                    seen.insert(d.agent);
                }
            }
            if repeat && seen != self.team && last_repeat.elapsed() > Duration::from_millis(100) {
                self.tick(tick, false)?;
                last_repeat = Instant::now();
            }
            for (i, c) in children.iter_mut().enumerate() {
                if let Ok(Some(status)) = c.try_wait() {
                    return Err(err(format!("latency agent {i} exited early ({status}); see logs/")));
                }
            }
        }
        Ok(seen)
    }
}

/// Drive `cfg.warmup + cfg.rounds` negotiations among `n` agent processes.
/// With a `plan`, each agent runs on its host (its own iceoryx2 domain, bridged).
pub fn negotiations(
    cfg: &LatencyConfig,
    run_id: u64,
    n: u32,
    plan: Option<&HostPlan>,
) -> Result<TeamRecords, LatencyError> {
    let folder = agents_folder(n, plan);
    let bus = BusNode::open_in_team(run_id, n as usize, HARNESS).map_err(|e| err(e.to_string()))?;
    let clock = bus.publisher::<ClockTick>().map_err(|e| err(e.to_string()))?;
    let done = bus.subscriber::<TickDone>().map_err(|e| err(e.to_string()))?;
    let waiter = bus.waiter(false).map_err(|e| err(e.to_string()))?;
    let mut wakers = bus.wakers();
    for i in 0..n {
        wakers.prepare(&bus, i).map_err(|e| err(e.to_string()))?;
    }
    let team = AgentSet::first(n as usize);
    let scenario = scenario::embedded::find(SCENARIO)
        .ok_or_else(|| err("the embedded Cumberland scenario is missing"))?
        .load()
        .map_err(|e| err(e.to_string()))?;
    let graph = CsrGraph::from_patrol_graph(&scenario.graph);
    let mut h = Harness { bus, clock, done, waiter, wakers, team, graph };

    let mut children = Vec::new();
    for i in 0..n {
        let log = cfg.out.join(format!("logs/{folder}-{i}.log"));
        let host = plan.map_or(MAIN_HOST, |p| p.host_of(i));
        match spawn_role(&cfg.program, &agent_args(cfg, run_id, n, i, &folder), &log, host) {
            Ok(c) => children.push(c),
            Err(e) => {
                reap(&mut children, Duration::ZERO);
                return Err(e);
            }
        }
    }
    let result = drive_rounds(cfg, &mut h, &mut children);
    // Always end the run: the agents write their records on the final tick.
    let _ = h.tick(u64::MAX - 1, true);
    let ok = reap(&mut children, Duration::from_secs(10));
    drop(h);
    let incomplete = result?;
    if !ok {
        return Err(err(format!("a latency agent of the {n}-agent team failed (see logs/)")));
    }
    let mut agents = Vec::new();
    for i in 0..n {
        let file = cfg.out.join(format!("{folder}/latency-agent-{i}.json"));
        let text = std::fs::read_to_string(&file).map_err(|e| err(format!("{}: {e}", file.display())))?;
        let rec: AgentLatencyRecords =
            serde_json::from_str(&text).map_err(|e| err(format!("{}: {e}", file.display())))?;
        agents.push(rec);
    }
    Ok(TeamRecords { agents, incomplete })
}

fn drive_rounds(cfg: &LatencyConfig, h: &mut Harness, children: &mut [Child]) -> Result<u32, LatencyError> {
    let round_timeout = Duration::from_millis(200) + 4 * cfg.max_delay;
    let plans = round_plan(&h.graph, h.team.len() as u32, cfg.warmup + cfg.rounds, cfg.seed, cfg.announcers);
    let mut incomplete = 0;
    for r in 0..(cfg.warmup + cfg.rounds) as u64 {
        h.tick(2 * r, false)?;
        let wait = if r == 0 { STARTUP } else { PREPARE };
        let ready = h.collect(2 * r, Instant::now() + wait, children, true)?;
        if ready != h.team {
            return Err(err(format!(
                "round {r}: agents {:?} did not get ready within {} s",
                missing(ready, h.team),
                wait.as_secs()
            )));
        }
        // Only the announcer acts on the go tick: waking the others too would have them
        // compete for the cores at the very moment the announce goes out.
        let announcer = plans.get(r as usize).map_or(0, |p| p.announcer);
        h.tick_to(2 * r + 1, false, bus::wire::agent_bit(announcer))?;
        let done = h.collect(2 * r + 1, Instant::now() + round_timeout, children, false)?;
        if done != h.team && r >= cfg.warmup as u64 {
            incomplete += 1;
        }
    }
    Ok(incomplete)
}

fn missing(seen: AgentSet, team: AgentSet) -> Vec<u32> {
    team.without(seen).iter().collect()
}
