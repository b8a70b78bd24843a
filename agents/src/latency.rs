//! The latency-agent role (`patrolbench latency-agent ...`): an agent process with no world and
//! no physics that takes part in a fixed series of SAUDE negotiations driven by the harness,
//! timing every step with CLOCK_MONOTONIC so records from different processes share one clock.
//! The same role also runs the raw transport peers (`--role pong|leaf`) of [`bus::raw`].
//!
//! One round (harness = the clock-only world, participant `HARNESS`):
//! 1. prepare tick `2r`: every agent builds a fresh SAUDE strategy with [`allocation::build`],
//!    places it at its start vertex of the round plan ([`round_plan`]), warms its shortest-path
//!    tree, arms the lane of its first message (`bus::Publisher::arm`), and answers "tick done";
//! 2. go tick `2r+1`: the round's announcer (agent 0, or agent r mod N: [`Announcers`]) calls
//!    `start` (SAUDE selects the round's task, the only never-visited target, and announces it
//!    with its own offer); the others answer through the real `on_message`; every message
//!    crosses the bus through [`crate::wire_map`] and `send_with_faults` (offers and acks on the
//!    receiver's direct lane); receivers are woken once per batch, with a hint naming the lanes
//!    to poll;
//! 3. the announcer decides as soon as every other agent answered (an offer, or a heartbeat
//!    saying "no offer"), by running its SAUDE clock to the window's deadline, and sends the
//!    ack and the "not you"s; the winner, on the ack, drives the path (arc observations with
//!    seeded noise) and broadcasts the task complete whose arc updates every receiver applies
//!    (the path-update latency);
//! 4. each agent says "done" with tick `2r+1`.
//!
//! Choices (see docs/latency.md): sim time is CLOCK_MONOTONIC in microseconds for every process
//! (injected latency is real time); the announcer skips its idle collection window once every
//! answer is in (the window is a sim-time protocol parameter, the bench measures message
//! handling and transport), with a wall-clock fallback when answers were lost; the bench tags
//! the wire `round`/`attempt` field with its round number so late messages of an earlier round
//! are recognised; follow-on negotiations SAUDE would start after a round (its next task) are
//! not sent (counted as `suppressed`): every round measures one negotiation alone; an agent
//! sleeps in a coarse wait (`bus::Waiter::wait_coarse`: no timer armed per sleep, its timeouts
//! may come up to 50 ms late) unless a delayed message is held, when it waits precisely.

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use allocation::capability::CapabilityScore;
use allocation::graph::CsrGraph;
use allocation::message::{ArcObservation, Body, Position, TaskComplete};
use allocation::paths::ShortestPaths;
use allocation::{AgentSetup, Message, Method, Outbox, Recipient, Strategy};
use bus::faults::{FaultConfig, FaultInjector};
use bus::raw::{RawOptions, run_fanout_leaf, run_pong};
use bus::wire::{self, AgentSet, ClockTick, Coordination, Envelope, HARNESS, TickDone};
use bus::{BusNode, WaitOutcome, WakeHint};
use clap::Parser;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::time::{SimDuration, SimTime};
use serde::{Deserialize, Serialize};

use crate::wire_map;

/// CLOCK_MONOTONIC in nanoseconds: the one clock every process of a latency run shares.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid, exclusive pointer, and
    // CLOCK_MONOTONIC is always available on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn monotonic_sim() -> SimTime {
    SimTime(monotonic_ns() / 1000)
}

/// Nominal velocity of every robot of the latency team (m/s): a homogeneous team, so offers
/// differ by travel distance only.
pub const VELOCITY: f64 = 1.0;
/// The announcer's velocity in `--all-reply` mode: its own offer is the worst, so every other
/// agent replies.
pub const SLOW_VELOCITY: f64 = 1e-3;
/// Sender id of the bench's in-process set-up messages (no agent has it).
const SETUP_SENDER: u32 = u32::MAX - 1;
/// The embedded scenario whose patrol graph the latency team negotiates on.
pub const SCENARIO: &str = "cumberland";

/// What one round is: who announces, which task, where everyone stands.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoundPlan {
    pub announcer: u32,
    pub task: u32,
    pub starts: Vec<u32>,
}

/// Who announces the bench's negotiations.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Announcers {
    /// Agent 0 announces every round: the shape of the raw fan-out it is compared with (one
    /// publisher, the others reply), so the ratio measures the stack, not cache warmth.
    #[default]
    One,
    /// Round r's announcer is agent r mod N: each agent's broadcast publisher, and each lane
    /// to a given announcer, is used once every N rounds and is cold in shared memory when it
    /// is (the raw fan-out's root is never cold; see docs/latency.md).
    Rotate,
}

impl Announcers {
    /// Round `r`'s announcer in a team of `team`.
    pub fn of_round(self, r: u32, team: u32) -> u32 {
        match self {
            Announcers::One => 0,
            Announcers::Rotate => r % team,
        }
    }
}

/// The round plan every process derives alike from `(seed, rounds, team, announcers)`;
/// starts are seeded random vertices; the task is never where the announcer stands, and in the
/// default mode some other agent is strictly closer to it than the announcer (so the round has
/// a winner to acknowledge) whenever one of 64 draws allows it.
pub fn round_plan(
    graph: &CsrGraph,
    team: u32,
    rounds: u32,
    seed: u64,
    announcers: Announcers,
) -> Vec<RoundPlan> {
    let n = graph.vertex_count() as u32;
    let (reversed, _) = graph.reversed();
    let mut to_task = ShortestPaths::new(graph.vertex_count());
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x006c_6174_656e_6379);
    (0..rounds)
        .map(|r| {
            let announcer = announcers.of_round(r, team);
            let mut plan = RoundPlan { announcer, task: 0, starts: Vec::new() };
            for _ in 0..64 {
                plan.starts = (0..team).map(|_| rng.random_range(0..n)).collect();
                let mine = plan.starts[announcer as usize];
                plan.task = (mine + rng.random_range(1..n.max(2))) % n;
                to_task.compute(&reversed, plan.task);
                let d_a = to_task.dist(mine);
                let others = plan.starts.iter().enumerate().filter(|&(j, _)| j as u32 != announcer);
                if others.map(|(_, &s)| to_task.dist(s)).any(|d| d < d_a) {
                    break;
                }
            }
            plan
        })
        .collect()
}

/// One negotiation as its announcer saw it (times: CLOCK_MONOTONIC ns).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnnounceRecord {
    pub round: u32,
    pub announced_ns: u64,
    /// When the announcer had published the announce and woken every receiver (diagnostic:
    /// one notification per receiver, so this grows with the team).
    pub woken_ns: u64,
    /// Receipt time of each offer, in arrival order.
    pub offers_ns: Vec<u64>,
    /// Other agents that answered (offer or "no offer") before the decision.
    pub answered: u32,
    /// False when the decision came from the wall-clock fallback (answers lost).
    pub all_answered: bool,
    pub winner: Option<u32>,
}

/// A time stamp of one round.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoundTime {
    pub round: u32,
    pub ns: u64,
}

/// Everything one latency agent measured (`latency-agent-<id>.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentLatencyRecords {
    pub agent: u32,
    pub announces: Vec<AnnounceRecord>,
    /// Rounds this agent won: first ack receipt.
    pub acks: Vec<RoundTime>,
    /// Task-complete handling: receipt (sample taken from shared memory) to updated distances.
    pub path_updates: Vec<RoundTime>,
    /// Announce handling as a responder: receipt to offer (or "no offer") sent and the
    /// announcer woken (diagnostic: the CPU each responder needs per negotiation).
    #[serde(default)]
    pub replies: Vec<RoundTime>,
    pub offers_sent: u64,
    pub no_offer_sent: u64,
    /// SAUDE messages outside the measured negotiation that were not sent.
    pub suppressed: u64,
    /// Late messages of an earlier round, dropped.
    pub stale: u64,
    /// Samples lost to a full queue (must be 0).
    pub overflowed: u64,
    pub faults: serde_json::Value,
}

/// The role's command line.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "latency-agent",
    about = "A latency-bench agent or raw transport peer (started by `patrolbench latency`)"
)]
pub struct LatencyAgentArgs {
    /// agent (a SAUDE latency agent), pong (raw ping-pong peer) or leaf (raw fan-out leaf).
    #[arg(long, default_value = "agent")]
    pub role: String,
    #[arg(long)]
    pub run_id: u64,
    #[arg(long, default_value_t = 0)]
    pub agent: u32,
    /// Team size (agent role) or fan-out width (leaf role).
    #[arg(long, default_value_t = 2)]
    pub agents: u32,
    /// Rounds in the plan (warm-up included).
    #[arg(long, default_value_t = 100)]
    pub rounds: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Embedded scenario whose patrol graph is used.
    #[arg(long, default_value = SCENARIO)]
    pub scenario: String,
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    #[arg(long)]
    pub spin: bool,
    #[arg(long)]
    pub all_reply: bool,
    #[arg(long, value_enum, default_value_t = Announcers::One)]
    pub announcers: Announcers,
    #[arg(long)]
    pub loss: Option<f64>,
    #[arg(long)]
    pub ack_loss: Option<f64>,
    #[arg(long)]
    pub latency: Option<String>,
    /// Decide after this long without every answer (wall clock, ms).
    #[arg(long, default_value_t = 50)]
    pub fallback_ms: u64,
    /// Notify every receiver, awake or not (no presence table; see `bus::presence`).
    #[arg(long)]
    pub notify_always: bool,
}

/// Parse `args` (program name first) and run the role; errors go to stderr with exit code 2.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match LatencyAgentArgs::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    let raw = RawOptions { run_id: args.run_id, iterations: 0, warmup: 0, spin: args.spin };
    let result = match args.role.as_str() {
        "pong" => run_pong(&raw).map_err(|e| e.to_string()),
        "leaf" => run_fanout_leaf(&raw, args.agents as usize).map_err(|e| e.to_string()),
        "agent" => run(&args).map(|_| ()),
        other => Err(format!("--role {other}: expected agent, pong or leaf")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("latency-agent {}: error: {e}", args.agent);
            ExitCode::from(2)
        }
    }
}

/// The state of the round in progress.
struct Round {
    index: u32,
    plan: RoundPlan,
    strategy: Box<dyn Strategy>,
    /// Added to the monotonic clock for the SAUDE state machine (the skipped window).
    clock_offset: SimDuration,
    /// Announcer: the record being filled.
    record: Option<AnnounceRecord>,
    answered_by: AgentSet,
    decided: bool,
    done: bool,
}

/// Run one SAUDE latency agent until the harness's final tick (or a stop signal).
pub fn run(args: &LatencyAgentArgs) -> Result<AgentLatencyRecords, String> {
    let scenario = scenario::embedded::find(&args.scenario)
        .ok_or_else(|| format!("--scenario {}: not an embedded scenario", args.scenario))?
        .load()
        .map_err(|e| e.to_string())?;
    if args.agents < 2 || args.agents as usize > wire::MAX_TEAM || args.agent >= args.agents {
        return Err(format!(
            "--agent {} of --agents {}: need 0 <= agent < agents, 2..={}",
            args.agent,
            args.agents,
            wire::MAX_TEAM
        ));
    }
    let graph = CsrGraph::from_patrol_graph(&scenario.graph);
    let plans = round_plan(&graph, args.agents, args.rounds, args.seed, args.announcers);
    let faults = FaultConfig::from_options(args.loss, args.ack_loss, args.latency.as_deref())
        .and_then(|c| c.validate())
        .map_err(|e| e.to_string())?;
    let faults_active = args.loss.is_some_and(|p| p > 0.0) || args.ack_loss.is_some_and(|p| p > 0.0);
    let mut injector = FaultInjector::new(&faults, args.seed, args.agent);
    let me = args.agent;
    let team_mask = AgentSet::first(args.agents as usize);
    let others = team_mask.without(wire::agent_bit(me));
    let fallback = Duration::from_millis(args.fallback_ms);

    let bus = BusNode::open_in_team(args.run_id, args.agents as usize, me).map_err(|e| e.to_string())?;
    let mut clock = bus.subscriber::<ClockTick>().map_err(|e| e.to_string())?;
    let mut done_out = bus.publisher::<TickDone>().map_err(|e| e.to_string())?;
    let mut coord_out = bus.publisher::<Coordination>().map_err(|e| e.to_string())?;
    // Agents never send to themselves here: their own broadcast lane is not read.
    let mut coord_in = bus.inbox::<Coordination>(others).map_err(|e| e.to_string())?;
    let mut waiter = bus.waiter(args.spin).map_err(|e| e.to_string())?;
    let mut wakers = bus.wakers();
    if !args.spin {
        let presence = bus.presence().map_err(|e| e.to_string())?;
        if args.notify_always {
            // Every receiver notified; the table only carries the hints' senders.
            waiter.read_posts(presence.clone(), me);
            wakers.post_and_notify(presence);
        } else {
            // Agents of the team skip wake-ups of each other while awake (the harness notifies).
            waiter.take_part(presence.clone(), me);
            wakers.use_presence(presence);
        }
    }
    wakers.prepare(&bus, HARNESS).map_err(|e| e.to_string())?;
    for j in 0..args.agents {
        if j != me {
            wakers.prepare(&bus, j).map_err(|e| e.to_string())?;
        }
    }
    coord_out.open_direct(&bus, others).map_err(|e| e.to_string())?;

    let rounds = args.rounds as usize;
    let mut records = AgentLatencyRecords {
        agent: me,
        announces: Vec::with_capacity(rounds / args.agents as usize + 1),
        acks: Vec::with_capacity(rounds),
        path_updates: Vec::with_capacity(rounds),
        replies: Vec::with_capacity(rounds),
        ..Default::default()
    };
    let mut out = Outbox::new();
    // Kept across passes: a copy out of the inbox takes only a message's used bytes.
    let mut batch: bus::Batch<Coordination> = bus::Batch::with_capacity(256);
    let mut wake_order: Vec<(AgentSet, WakeHint)> = Vec::with_capacity(64);
    let mut path_buf: Vec<u32> = Vec::with_capacity(graph.vertex_count());
    let mut noise = ChaCha8Rng::seed_from_u64(args.seed.wrapping_mul(31).wrapping_add(me as u64 + 1));
    let mut round: Option<Round> = None;
    let mut last_tick: Option<u64> = None;
    let mut last_heard = std::time::Instant::now();

    let mut ctx = Sender {
        coord_out: &mut coord_out,
        injector: &mut injector,
        others,
        team_mask,
        wire: Coordination::Heartbeat { tick: 0 },
    };
    // The message being handled, mapped in place (see `wire_map::from_wire_into`).
    let mut received = Message { sender: SETUP_SENDER, to: Recipient::All, body: Body::Interference };
    SPIN.store(args.spin, Ordering::Relaxed);
    let mut spins = 0u32;
    // Poll the clock on the next pass whatever the wake-up's hint (set after announcing).
    let mut clock_due = false;
    'run: loop {
        let mut timeout = Duration::from_millis(50);
        if let Some(at) = coord_in.next_delivery() {
            let now_us = monotonic_ns() / 1000;
            timeout = timeout.min(Duration::from_micros(at.micros().saturating_sub(now_us)));
        }
        if let Some(r) = &round
            && let Some(rec) = &r.record
            && !r.decided
        {
            let left = (rec.announced_ns + fallback.as_nanos() as u64).saturating_sub(monotonic_ns());
            timeout = timeout.min(Duration::from_nanos(left));
        }
        // What to poll: everything, unless every wake-up named the coordination lanes it was for.
        let mut hint = WakeHint::EVERYTHING;
        // Whether this pass may check on the harness (a quiet wait, or every 4096 spins): not on
        // every pass, which would read the clock once more on the measured path.
        let idle;
        if args.spin {
            // Spin mode polls the subscribers themselves, like the raw baseline's spin mode: no
            // notifications between agents at all (see `wake_all`).
            spins = spins.wrapping_add(1);
            idle = spins.is_multiple_of(4096);
            if idle && bus.shutdown_requested() {
                break 'run;
            }
            core::hint::spin_loop();
        } else {
            // Held (delayed) messages are due at their delivery time: wait precisely for them;
            // otherwise the timeout is a safety net (fallback, the harness's liveness).
            let outcome =
                if coord_in.pending() > 0 { waiter.wait(timeout) } else { waiter.wait_coarse(timeout) };
            match outcome.map_err(|e| e.to_string())? {
                WaitOutcome::Shutdown => break 'run,
                outcome => idle = outcome == WaitOutcome::Timeout,
            }
            hint = waiter.hint();
        }

        // Coordination due by now.
        batch.clear();
        // Receipt: the moment the samples are taken from shared memory.
        let received_ns = monotonic_ns();
        coord_in
            .drain_ready_hinted(SimTime(received_ns / 1000), hint, |env| batch.push(env))
            .map_err(|e| e.to_string())?;
        if let Some(r) = round.as_mut() {
            for env in batch.as_slice() {
                handle(
                    env,
                    &mut received,
                    r,
                    me,
                    received_ns,
                    &mut ctx,
                    &mut out,
                    &mut records,
                    &mut wake_order,
                    &bus,
                    &mut wakers,
                )?;
                if !r.done && matches!(env.payload, Coordination::Complete { .. }) {
                    r.done = true;
                    report(&bus, &mut done_out, &mut wakers, me, 2 * r.index as u64 + 1)?;
                }
            }
            // The announcer decides once everyone answered, or after the fallback.
            let all = r.answered_by.len() as u32 + 1 >= args.agents;
            let timed_out = r
                .record
                .as_ref()
                .is_some_and(|rec| monotonic_ns() >= rec.announced_ns + fallback.as_nanos() as u64);
            if r.plan.announcer == me && r.record.is_some() && !r.decided && (all || timed_out) {
                decide(
                    r,
                    all,
                    faults_active,
                    &mut ctx,
                    &mut out,
                    &mut records,
                    &mut wake_order,
                    &bus,
                    &mut wakers,
                )?;
                if r.record.as_ref().is_some_and(|rec| rec.winner.is_none()) && !r.done {
                    r.done = true;
                    report(&bus, &mut done_out, &mut wakers, me, 2 * r.index as u64 + 1)?;
                }
            }
            // The winner drives to the task and reports it complete.
            if r.strategy.goal() == Some(r.plan.task) && r.plan.announcer != me && !r.done {
                complete(
                    r,
                    &graph,
                    &mut noise,
                    &mut path_buf,
                    &mut ctx,
                    &mut out,
                    &mut records,
                    &mut wake_order,
                )?;
                wake_all(&bus, &mut wakers, &wake_order)?;
                r.done = true;
                report(&bus, &mut done_out, &mut wakers, me, 2 * r.index as u64 + 1)?;
            }
        } else if !batch.is_empty() {
            records.stale += batch.len() as u64;
        }
        // Harness ticks: prepare (even) and go (odd); the harness's wake-ups carry no hint. After
        // the coordination above, so that the announcer blocks right after announcing instead of
        // polling its lanes first while the responders wait for the CPU.
        // (`|`, not `||`: the flag is spent on this pass whatever the hint.)
        let poll_clock = std::mem::take(&mut clock_due) | hint.everything();
        while poll_clock && let Some(sample) = clock.receive().map_err(|e| e.to_string())? {
            let tick = sample.payload().payload;
            last_heard = std::time::Instant::now();
            if tick.is_final {
                break 'run;
            }
            if last_tick.is_some_and(|t| tick.tick <= t) {
                // The harness repeats the first prepare tick until every agent is up.
                if last_tick == Some(tick.tick) && tick.tick % 2 == 0 {
                    report(&bus, &mut done_out, &mut wakers, me, tick.tick)?;
                }
                continue;
            }
            last_tick = Some(tick.tick);
            let index = (tick.tick / 2) as u32;
            let Some(plan) = plans.get(index as usize) else { continue };
            if tick.tick % 2 == 0 {
                // An undecided negotiation of the last round still counts (no winner known).
                if let Some(rec) = round.take().filter(|r| !r.decided).and_then(|r| r.record) {
                    records.announces.push(rec);
                }
                round = Some(prepare(index, plan, &graph, args, &mut out)?);
                // The round's first message leaves on an armed lane: loaned now, while idle
                // (see `Publisher::arm`), as the simulation agents arm theirs after each tick.
                let first = if plan.announcer == me { others } else { wire::agent_bit(plan.announcer) };
                ctx.coord_out.arm(first).map_err(|e| e.to_string())?;
                report(&bus, &mut done_out, &mut wakers, me, tick.tick)?;
            } else if let Some(r) = round.as_mut().filter(|r| r.index == index && r.plan.announcer == me) {
                let now = monotonic_sim();
                out.clear();
                r.strategy.start(now, &mut out);
                let announced_ns = monotonic_ns();
                r.record = Some(AnnounceRecord { round: index, announced_ns, ..Default::default() });
                let sent =
                    ctx.flush(&mut out, index, now, Filter::Announce, &mut wake_order, &mut records)?;
                wake_all(&bus, &mut wakers, &wake_order)?;
                if let Some(rec) = r.record.as_mut() {
                    rec.woken_ns = monotonic_ns();
                }
                if sent == 0 {
                    // SAUDE found nothing to announce: nothing to measure this round.
                    r.decided = true;
                    r.done = true;
                    report(&bus, &mut done_out, &mut wakers, me, 2 * index as u64 + 1)?;
                }
                // The harness sends nothing more until this round is done: wait for the answers
                // now, and look at the clock again on the next pass.
                clock_due = true;
                break;
            }
        }

        if idle
            && last_heard.elapsed() > Duration::from_secs(10)
            && !bus::cleanup::participant_alive(args.run_id, HARNESS)
        {
            break 'run;
        }
    }

    records.overflowed = coord_in.overflowed();
    records.faults = serde_json::to_value(injector.counters()).unwrap_or(serde_json::Value::Null);
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let file = args.out.join(format!("latency-agent-{me}.json"));
    let json = serde_json::to_string(&records).map_err(|e| e.to_string())?;
    std::fs::write(&file, json).map_err(|e| format!("{}: {e}", file.display()))?;
    Ok(records)
}

/// Build the round's fresh strategy, placed and warmed (not timed).
fn prepare(
    index: u32,
    plan: &RoundPlan,
    graph: &CsrGraph,
    args: &LatencyAgentArgs,
    out: &mut Outbox,
) -> Result<Round, String> {
    let me = args.agent;
    let start = plan.starts[me as usize];
    let announcer = plan.announcer == me;
    let velocity = if announcer && args.all_reply { SLOW_VELOCITY } else { VELOCITY };
    let setup = AgentSetup {
        id: me,
        n_agents: args.agents,
        graph: graph.clone(),
        start,
        velocity,
        score: CapabilityScore { sigma_p: 50.0, sigma_n: 5.0 },
        params: Default::default(),
    };
    let mut strategy = allocation::build(Method::Saude, setup);
    let now = monotonic_sim();
    out.clear();
    if announcer {
        // Every target but the round's task was just served: SAUDE's utility picks the task.
        // One message, its task changed per vertex: building one per vertex doubled the
        // announcer's set-up (10.4 against 5.5 us), which alone changed the measured round
        // trip's scheduling pattern (see docs/latency.md).
        let tc = TaskComplete { task: 0, visited_at: now, waiting_s: 0.0, arcs: Default::default() };
        let mut msg = Message { sender: SETUP_SENDER, to: Recipient::All, body: Body::TaskComplete(tc) };
        for v in (0..graph.vertex_count() as u32).filter(|&v| v != plan.task) {
            if let Body::TaskComplete(tc) = &mut msg.body {
                tc.task = v;
            }
            strategy.on_message(now, &msg, out);
        }
    }
    // Warm the shortest-path tree from where the agent stands, as in the steady state: a
    // hopeless announce makes SAUDE price a task (no reply, no state kept).
    let warm = Body::TaskRequest { round: 0, task: start, offer: f64::NEG_INFINITY };
    strategy.on_message(now, &Message { sender: SETUP_SENDER, to: Recipient::All, body: warm }, out);
    out.clear();
    Ok(Round {
        index,
        plan: plan.clone(),
        strategy,
        clock_offset: SimDuration::ZERO,
        record: None,
        answered_by: AgentSet::EMPTY,
        decided: false,
        done: false,
    })
}

/// Which SAUDE output of a step belongs to the measured negotiation.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Filter {
    /// The announcer's first announce only.
    Announce,
    /// A responder's offer.
    Reply,
    /// The announcer's ack and "not you"s.
    Decision,
    /// The winner's task complete.
    Complete,
}

struct Sender<'a> {
    coord_out: &'a mut bus::Publisher<Coordination>,
    injector: &'a mut FaultInjector,
    others: AgentSet,
    team_mask: AgentSet,
    /// The wire message being sent, built in place (see `wire_map::coordination_into`).
    wire: Coordination,
}

impl Sender<'_> {
    /// Send the messages of `out` that `filter` keeps (round-tagged), record whom to wake in
    /// `wake`, count the rest as suppressed. Returns how many were sent.
    fn flush(
        &mut self,
        out: &mut Outbox,
        round: u32,
        now: SimTime,
        filter: Filter,
        wake: &mut Vec<(AgentSet, WakeHint)>,
        records: &mut AgentLatencyRecords,
    ) -> Result<usize, String> {
        wake.clear();
        let mut sent = 0;
        let mut announced = false;
        for msg in &out.messages {
            let keep = match (filter, &msg.body) {
                (Filter::Announce, Body::TaskRequest { .. }) if !announced => {
                    announced = true;
                    true
                }
                (Filter::Reply, Body::Offer { .. }) => true,
                (Filter::Decision, Body::Ack { .. } | Body::NotYou { .. }) => true,
                (Filter::Complete, Body::TaskComplete(_)) => true,
                _ => false,
            };
            if !keep {
                records.suppressed += 1;
                continue;
            }
            let receivers = match msg.to {
                Recipient::All => self.others,
                Recipient::One(j) => wire::agent_bit(j) & self.team_mask,
            };
            if !wire_map::coordination_into(msg, &mut self.wire) {
                records.suppressed += 1;
                continue;
            }
            tag_round(&mut self.wire, round);
            if matches!(self.wire, Coordination::Offer { .. }) {
                records.offers_sent += 1;
            }
            let report = self
                .coord_out
                .send_with_faults(self.injector, &self.wire, receivers, now, monotonic_sim())
                .map_err(|e| e.to_string())?;
            wake.push((report.delivered_to, report.hint));
            sent += 1;
        }
        out.clear();
        Ok(sent)
    }

    /// "No offer" for round `round` to `announcer` (a heartbeat carrying the round).
    fn no_offer(
        &mut self,
        announcer: u32,
        round: u32,
        wake: &mut Vec<(AgentSet, WakeHint)>,
    ) -> Result<(), String> {
        let report = self
            .coord_out
            .send_with_faults(
                self.injector,
                &Coordination::Heartbeat { tick: round as u64 },
                wire::agent_bit(announcer),
                monotonic_sim(),
                monotonic_sim(),
            )
            .map_err(|e| e.to_string())?;
        wake.push((report.delivered_to, report.hint));
        Ok(())
    }
}

/// The bench's round number in the wire's round field (a fresh SAUDE numbers its first
/// negotiation 1; the bench keeps rounds apart).
fn tag_round(c: &mut Coordination, round: u32) {
    match c {
        Coordination::Announce { attempt, .. } => *attempt = round,
        Coordination::Offer { round: r, .. }
        | Coordination::Ack { round: r, .. }
        | Coordination::NotYou { round: r, .. } => *r = round,
        _ => {}
    }
}

/// Whether a wire message belongs to bench round `round` (read in place: no copy of the
/// envelope, which is up to 1.3 KiB).
fn of_round(c: &Coordination, round: u32) -> bool {
    match *c {
        Coordination::Announce { attempt: r, .. }
        | Coordination::Offer { round: r, .. }
        | Coordination::Ack { round: r, .. }
        | Coordination::NotYou { round: r, .. } => r == round,
        Coordination::Heartbeat { tick } => tick == round as u64,
        _ => true,
    }
}

/// The round of a mapped message back to SAUDE's own numbering (a fresh SAUDE's first
/// negotiation is round 1).
fn untag_round(body: &mut Body) {
    match body {
        Body::TaskRequest { round, .. }
        | Body::Offer { round, .. }
        | Body::Ack { round, .. }
        | Body::NotYou { round, .. } => *round = 1,
        _ => {}
    }
}

/// Spin mode of this process: receivers poll, so agents do not notify each other.
static SPIN: AtomicBool = AtomicBool::new(false);

/// Wake the receivers of a batch once each, in the order of the batch's messages, with the
/// lanes of the whole batch as the hint (an agent woken for an earlier message also learns of
/// the later ones).
fn wake_all(bus: &BusNode, wakers: &mut bus::Wakers, order: &[(AgentSet, WakeHint)]) -> Result<(), String> {
    if SPIN.load(Ordering::Relaxed) {
        return Ok(());
    }
    let hint = order.iter().fold(WakeHint::NONE, |h, &(_, lanes)| h.union(lanes));
    let mut woken = AgentSet::EMPTY;
    for &(mask, _) in order {
        let fresh = mask.without(woken);
        if !fresh.is_empty() {
            wakers.wake_agents(bus, fresh, hint).map_err(|e| e.to_string())?;
        }
        woken |= fresh;
    }
    Ok(())
}

fn report(
    bus: &BusNode,
    done: &mut bus::Publisher<TickDone>,
    wakers: &mut bus::Wakers,
    me: u32,
    tick: u64,
) -> Result<(), String> {
    let now = monotonic_sim();
    done.send(&TickDone { agent: me, tick }, AgentSet::EMPTY, now, now).map_err(|e| e.to_string())?;
    wakers.wake(bus, HARNESS).map_err(|e| e.to_string())
}

/// Handle one coordination message of the current round.
#[allow(clippy::too_many_arguments)]
fn handle(
    env: &Envelope<Coordination>,
    msg: &mut Message,
    r: &mut Round,
    me: u32,
    received_ns: u64,
    ctx: &mut Sender<'_>,
    out: &mut Outbox,
    records: &mut AgentLatencyRecords,
    wake: &mut Vec<(AgentSet, WakeHint)>,
    bus: &BusNode,
    wakers: &mut bus::Wakers,
) -> Result<(), String> {
    if !of_round(&env.payload, r.index) {
        records.stale += 1;
        return Ok(());
    }
    let from = env.header.sender;
    if let Coordination::Heartbeat { .. } = env.payload {
        if r.plan.announcer == me && !r.decided {
            r.answered_by.insert(from);
        }
        return Ok(());
    }
    if !wire_map::from_wire_into(env, msg) {
        return Ok(());
    }
    untag_round(&mut msg.body);
    // SAUDE's clock: the moment the batch was taken from shared memory.
    let now = SimTime(received_ns / 1000) + r.clock_offset;
    out.clear();
    match msg.body {
        Body::Offer { .. } if r.plan.announcer == me => {
            if let Some(rec) = r.record.as_mut().filter(|_| !r.decided) {
                rec.offers_ns.push(received_ns);
                r.answered_by.insert(from);
            }
            r.strategy.on_message(now, msg, out);
            out.clear();
        }
        Body::TaskRequest { .. } => {
            r.strategy.on_message(now, msg, out);
            let offered = out.messages.iter().any(|m| matches!(m.body, Body::Offer { .. }));
            ctx.flush(out, r.index, now, Filter::Reply, wake, records)?;
            if !offered {
                records.no_offer_sent += 1;
                ctx.no_offer(from, r.index, wake)?;
            }
            wake_all(bus, wakers, wake)?;
            records
                .replies
                .push(RoundTime { round: r.index, ns: monotonic_ns().saturating_sub(received_ns) });
        }
        Body::Ack { .. } => {
            if !records.acks.iter().any(|a| a.round == r.index) {
                records.acks.push(RoundTime { round: r.index, ns: received_ns });
            }
            r.strategy.on_message(now, msg, out);
            records.suppressed += out.messages.len() as u64;
            out.clear();
        }
        Body::TaskComplete(_) => {
            r.strategy.on_message(now, msg, out);
            let updated_ns = monotonic_ns();
            if wire_map::carries_costs(msg) {
                records
                    .path_updates
                    .push(RoundTime { round: r.index, ns: updated_ns.saturating_sub(received_ns) });
            }
            records.suppressed += out.messages.len() as u64;
            out.clear();
        }
        _ => {
            r.strategy.on_message(now, msg, out);
            records.suppressed += out.messages.len() as u64;
            out.clear();
        }
    }
    Ok(())
}

/// The announcer's decision: run SAUDE's clock to the window's deadline and send what it
/// decides (with its retransmissions when faults may have dropped them).
#[allow(clippy::too_many_arguments)]
fn decide(
    r: &mut Round,
    all: bool,
    faults_active: bool,
    ctx: &mut Sender<'_>,
    out: &mut Outbox,
    records: &mut AgentLatencyRecords,
    wake: &mut Vec<(AgentSet, WakeHint)>,
    bus: &BusNode,
    wakers: &mut bus::Wakers,
) -> Result<(), String> {
    let cfg = allocation::saude::SaudeConfig::default();
    r.decided = true;
    r.clock_offset = cfg.window;
    let now = monotonic_sim() + r.clock_offset;
    out.clear();
    r.strategy.on_tick(now, out);
    let winner = out.messages.iter().find_map(|m| match (&m.body, m.to) {
        (Body::Ack { .. }, Recipient::One(w)) => Some(w),
        _ => None,
    });
    if let Some(rec) = r.record.as_mut() {
        rec.answered = r.answered_by.len() as u32;
        rec.all_answered = all;
        rec.winner = winner;
        records.announces.push(rec.clone());
    }
    ctx.flush(out, r.index, now, Filter::Decision, wake, records)?;
    wake_all(bus, wakers, wake)?;
    if faults_active && winner.is_some() {
        for k in 1..cfg.repeats as u64 {
            let at = now + SimDuration(k * cfg.repeat_interval.micros());
            r.strategy.on_tick(at, out);
            ctx.flush(out, r.index, at, Filter::Decision, wake, records)?;
            wake_all(bus, wakers, wake)?;
        }
    }
    Ok(())
}

/// The winner drives its path to the task (arc observations with seeded noise) and arrives:
/// SAUDE updates its beliefs and emits the task complete with the updated arcs.
#[allow(clippy::too_many_arguments)]
fn complete(
    r: &mut Round,
    graph: &CsrGraph,
    noise: &mut ChaCha8Rng,
    path: &mut Vec<u32>,
    ctx: &mut Sender<'_>,
    out: &mut Outbox,
    records: &mut AgentLatencyRecords,
    wake: &mut Vec<(AgentSet, WakeHint)>,
) -> Result<(), String> {
    let task = r.plan.task;
    path.clear();
    let mut v = r.strategy.position();
    while v != task && path.len() <= graph.vertex_count() {
        let Some(n) = r.strategy.path_next_hop(v, task) else { break };
        path.push(n);
        let Some(arc) = graph.arc_between(v, n) else { break };
        let length = (graph.cost(arc) as f64 * noise.random_range(0.8..1.6)) as u64;
        r.strategy.on_arc_observed(ArcObservation { from: v, to: n, length: length.max(1) });
        r.strategy.on_position(Position::at(n));
        v = n;
    }
    let now = monotonic_sim() + r.clock_offset;
    out.clear();
    r.strategy.on_arrived(now, task, out);
    ctx.flush(out, r.index, now, Filter::Complete, wake, records)?;
    Ok(())
}
