//! A SAUDE latency agent's process: it opens its ports, then loops (sleep, the coordination
//! due, the harness's ticks) until the harness's final tick, and writes its records.

use std::time::{Duration, Instant};

use allocation::Outbox;
use allocation::graph::CsrGraph;
use bus::faults::{FaultConfig, FaultInjector, FaultModel};
use bus::wire::{self, AgentSet, ClockTick, Coordination, HARNESS, TickDone};
use bus::{Batch, BusNode, Inbox, Subscriber, WaitOutcome, Waiter, WakeHint};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use scenario::time::SimTime;

use super::super::plan::{RoundPlan, round_plan};
use super::super::records::{AgentLatencyRecords, monotonic_ns};
use super::args::LatencyAgentArgs;
use super::context::{RoundContext, placeholder_message};
use super::round::Round;

/// Run one SAUDE latency agent until the harness's final tick (or a stop signal); its records
/// are also written to `<out>/latency-agent-<id>.json`.
pub fn run(args: &LatencyAgentArgs) -> Result<AgentLatencyRecords, String> {
    let mut agent = Agent::open(args)?;
    agent.run_rounds()?;
    agent.finish(args)
}

/// What the rounds of a run share and never change.
struct Script {
    graph: CsrGraph,
    plans: Vec<RoundPlan>,
    all_reply: bool,
    /// Loss may drop a decision: the announcer sends SAUDE's retransmissions too.
    faults_active: bool,
    /// The announcer decides after this long without every answer (wall clock).
    fallback: Duration,
    spin: bool,
    run_id: u64,
}

/// Whether the loop goes on.
#[derive(PartialEq, Eq)]
enum Flow {
    Go,
    Stop,
}

/// What one harness tick asks of the clock poll.
enum TickStep {
    /// Read the next tick.
    Next,
    /// The round was announced: wait for its answers before reading more ticks.
    Announced,
    /// The final tick: the run is over.
    Final,
}

/// One latency agent: its fixed script, its round context, its inputs and the loop's state.
struct Agent {
    script: Script,
    ctx: RoundContext,
    clock: Subscriber<ClockTick>,
    coord_in: Inbox<Coordination>,
    waiter: Waiter,
    /// Kept across passes: a copy out of the inbox takes only a message's used bytes.
    batch: Batch<Coordination>,
    /// The winner's arc-length noise (seeded per agent).
    noise: ChaCha8Rng,
    path: Vec<u32>,
    round: Option<Round>,
    last_tick: Option<u64>,
    last_heard: Instant,
    spins: u32,
    /// Poll the clock on the next pass whatever the wake-up's hint (set after announcing).
    clock_due: bool,
}

/// The scenario's graph, the round plans and the fault settings of `args`, checked.
fn script(args: &LatencyAgentArgs) -> Result<(Script, FaultModel), String> {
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
    let script = Script {
        graph,
        plans,
        all_reply: args.all_reply,
        faults_active,
        fallback: Duration::from_millis(args.fallback_ms),
        spin: args.spin,
        run_id: args.run_id,
    };
    Ok((script, faults))
}

impl Agent {
    /// Check the options, open the bus ports and size every buffer.
    fn open(args: &LatencyAgentArgs) -> Result<Agent, String> {
        let (script, faults) = script(args)?;
        let injector = FaultInjector::new(&faults, args.seed, args.agent);
        let me = args.agent;
        let team_mask = AgentSet::first(args.agents as usize);
        let others = team_mask.without(wire::agent_bit(me));

        let bus = BusNode::open_in_team(args.run_id, args.agents as usize, me).map_err(|e| e.to_string())?;
        let clock = bus.subscriber::<ClockTick>().map_err(|e| e.to_string())?;
        let done_out = bus.publisher::<TickDone>().map_err(|e| e.to_string())?;
        let mut coord_out = bus.lane_publisher::<Coordination>().map_err(|e| e.to_string())?;
        // Agents never send to themselves here: their own broadcast lane is not read.
        let coord_in = bus.lane_inbox::<Coordination>(others).map_err(|e| e.to_string())?;
        let mut waiter = bus.waiter(args.spin).map_err(|e| e.to_string())?;
        let mut wakers = bus.wakers();
        if !args.spin {
            // Agents of the team skip wake-ups of each other while awake (the harness notifies).
            let presence = bus.presence().map_err(|e| e.to_string())?;
            waiter.take_part(presence.clone(), me);
            wakers.use_presence(presence);
        }
        wakers.prepare(&bus, HARNESS).map_err(|e| e.to_string())?;
        for j in (0..args.agents).filter(|&j| j != me) {
            wakers.prepare(&bus, j).map_err(|e| e.to_string())?;
        }
        coord_out.open_direct(&bus, others).map_err(|e| e.to_string())?;

        let rounds = args.rounds as usize;
        let records = AgentLatencyRecords {
            agent: me,
            announces: Vec::with_capacity(rounds / args.agents as usize + 1),
            acks: Vec::with_capacity(rounds),
            path_updates: Vec::with_capacity(rounds),
            replies: Vec::with_capacity(rounds),
            ..Default::default()
        };
        let ctx = RoundContext {
            me,
            agents: args.agents,
            others,
            team_mask,
            spin: args.spin,
            bus,
            done_out,
            coord_out,
            wakers,
            injector,
            records,
            out: Outbox::new(),
            received: placeholder_message(),
            wire: Coordination::Heartbeat { tick: 0 },
            wake: Vec::with_capacity(64),
        };
        Ok(Agent {
            path: Vec::with_capacity(script.graph.vertex_count()),
            script,
            ctx,
            clock,
            coord_in,
            waiter,
            batch: Batch::with_capacity(256),
            noise: ChaCha8Rng::seed_from_u64(args.seed.wrapping_mul(31).wrapping_add(me as u64 + 1)),
            round: None,
            last_tick: None,
            last_heard: Instant::now(),
            spins: 0,
            clock_due: false,
        })
    }

    /// The loop: sleep, take the coordination due, then the harness's ticks.
    fn run_rounds(&mut self) -> Result<(), String> {
        loop {
            let Some((hint, idle)) = self.sleep()? else { return Ok(()) };
            self.take_coordination(hint)?;
            // Harness ticks after the coordination, so that the announcer blocks right after
            // announcing instead of polling its lanes first while the responders wait for the
            // CPU.
            if self.poll_clock(hint)? == Flow::Stop {
                return Ok(());
            }
            if idle
                && self.last_heard.elapsed() > Duration::from_secs(10)
                && !bus::cleanup::participant_alive(self.script.run_id, HARNESS)
            {
                return Ok(());
            }
        }
    }

    /// How long the next sleep may last: until a held message is due, the announcer's
    /// fallback, or 50 ms.
    fn timeout(&self) -> Duration {
        let mut timeout = Duration::from_millis(50);
        if let Some(at) = self.coord_in.next_delivery() {
            let now_us = monotonic_ns() / 1000;
            timeout = timeout.min(Duration::from_micros(at.micros().saturating_sub(now_us)));
        }
        if let Some(r) = &self.round
            && let Some(rec) = &r.record
            && !r.decided
        {
            let left =
                (rec.announced_ns + self.script.fallback.as_nanos() as u64).saturating_sub(monotonic_ns());
            timeout = timeout.min(Duration::from_nanos(left));
        }
        timeout
    }

    /// Wait for a wake-up (or spin once). Returns the lanes to poll and whether this pass may
    /// check on the harness (a quiet wait, or every 4096 spins: not on every pass, which would
    /// read the clock once more on the measured path); None on a stop signal.
    fn sleep(&mut self) -> Result<Option<(WakeHint, bool)>, String> {
        let timeout = self.timeout();
        if self.script.spin {
            // Spin mode polls the subscribers themselves, like the raw baseline's spin mode: no
            // notifications between agents at all (see `RoundContext::wake_all`).
            self.spins = self.spins.wrapping_add(1);
            let idle = self.spins.is_multiple_of(4096);
            if idle && self.ctx.bus.shutdown_requested() {
                return Ok(None);
            }
            core::hint::spin_loop();
            // What to poll: everything, unless every wake-up named the lanes it was for.
            return Ok(Some((WakeHint::EVERYTHING, idle)));
        }
        // Held (delayed) messages are due at their delivery time: wait precisely for them;
        // otherwise the timeout is a safety net (fallback, the harness's liveness).
        let outcome = if self.coord_in.pending() > 0 {
            self.waiter.wait(timeout)
        } else {
            self.waiter.wait_coarse(timeout)
        };
        match outcome.map_err(|e| e.to_string())? {
            WaitOutcome::Shutdown => Ok(None),
            outcome => Ok(Some((self.waiter.hint(), outcome == WaitOutcome::Timeout))),
        }
    }

    /// Take the coordination due by now and run the round's steps it makes due: answers,
    /// the announcer's decision, the winner's drive.
    fn take_coordination(&mut self, hint: WakeHint) -> Result<(), String> {
        self.batch.clear();
        // Receipt: the moment the samples are taken from shared memory.
        let received_ns = monotonic_ns();
        let batch = &mut self.batch;
        self.coord_in
            .drain_ready(SimTime(received_ns / 1000), hint, |env| batch.push(env))
            .map_err(|e| e.to_string())?;
        let Some(r) = self.round.as_mut() else {
            if !self.batch.is_empty() {
                self.ctx.records.stale += self.batch.len() as u64;
            }
            return Ok(());
        };
        let ctx = &mut self.ctx;
        for env in self.batch.as_slice() {
            r.handle(env, received_ns, ctx)?;
            if !r.done && matches!(env.payload, Coordination::Complete { .. }) {
                r.done = true;
                ctx.report(2 * r.index as u64 + 1)?;
            }
        }
        decide_when_answered(r, &self.script, ctx)?;
        // The winner drives to the task and reports it complete.
        if r.strategy.goal() == Some(r.plan.task) && r.plan.announcer != ctx.me && !r.done {
            r.complete(&self.script.graph, &mut self.noise, &mut self.path, ctx)?;
            ctx.wake_all()?;
            r.done = true;
            ctx.report(2 * r.index as u64 + 1)?;
        }
        Ok(())
    }

    /// Read the harness's ticks (prepare: even, go: odd), when the wake-up may have been the
    /// harness's (its wake-ups carry no hint) or a tick is due.
    fn poll_clock(&mut self, hint: WakeHint) -> Result<Flow, String> {
        // (`|`, not `||`: the flag is spent on this pass whatever the hint.)
        let poll_clock = std::mem::take(&mut self.clock_due) | hint.everything();
        while poll_clock && let Some(sample) = self.clock.receive().map_err(|e| e.to_string())? {
            match self.on_tick(sample.payload().payload)? {
                TickStep::Next => {}
                TickStep::Final => return Ok(Flow::Stop),
                TickStep::Announced => {
                    // The harness sends nothing more until this round is done: wait for the
                    // answers now, and look at the clock again on the next pass.
                    self.clock_due = true;
                    break;
                }
            }
        }
        Ok(Flow::Go)
    }

    /// One harness tick: a prepare tick starts round `tick / 2`, a go tick makes its announcer
    /// announce.
    fn on_tick(&mut self, tick: ClockTick) -> Result<TickStep, String> {
        self.last_heard = Instant::now();
        if tick.is_final {
            return Ok(TickStep::Final);
        }
        if self.last_tick.is_some_and(|t| tick.tick <= t) {
            // The harness repeats the first prepare tick until every agent is up.
            if self.last_tick == Some(tick.tick) && tick.tick.is_multiple_of(2) {
                self.ctx.report(tick.tick)?;
            }
            return Ok(TickStep::Next);
        }
        self.last_tick = Some(tick.tick);
        let index = (tick.tick / 2) as u32;
        if index as usize >= self.script.plans.len() {
            return Ok(TickStep::Next);
        }
        if tick.tick.is_multiple_of(2) {
            self.begin_round(index, tick.tick)?;
        } else if let Some(r) =
            self.round.as_mut().filter(|r| r.index == index && r.plan.announcer == self.ctx.me)
        {
            r.announce(&mut self.ctx)?;
            return Ok(TickStep::Announced);
        }
        Ok(TickStep::Next)
    }

    /// The prepare tick of round `index`: the last round ends, the new one is prepared, the
    /// lane of its first message armed, and the harness told.
    fn begin_round(&mut self, index: u32, tick: u64) -> Result<(), String> {
        // An undecided negotiation of the last round still counts (no winner known).
        if let Some(rec) = self.round.take().filter(|r| !r.decided).and_then(|r| r.record) {
            self.ctx.records.announces.push(rec);
        }
        let plan = &self.script.plans[index as usize];
        self.round =
            Some(Round::prepare(index, plan, &self.script.graph, self.script.all_reply, &mut self.ctx));
        // The round's first message leaves on an armed lane: loaned now, while idle (see
        // `Publisher::arm`), as the simulation agents arm theirs after each tick.
        let me = self.ctx.me;
        let first = if plan.announcer == me { self.ctx.others } else { wire::agent_bit(plan.announcer) };
        self.ctx.coord_out.arm(first).map_err(|e| e.to_string())?;
        self.ctx.report(tick)
    }

    /// The records, completed with the inbox's and the injector's counters and written to
    /// `<out>/latency-agent-<id>.json`.
    fn finish(mut self, args: &LatencyAgentArgs) -> Result<AgentLatencyRecords, String> {
        let records = &mut self.ctx.records;
        records.overflowed = self.coord_in.overflowed();
        records.faults =
            serde_json::to_value(self.ctx.injector.counters()).unwrap_or(serde_json::Value::Null);
        std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
        let file = args.out.join(format!("latency-agent-{}.json", self.ctx.me));
        let json = serde_json::to_string(&*records).map_err(|e| e.to_string())?;
        std::fs::write(&file, json).map_err(|e| format!("{}: {e}", file.display()))?;
        Ok(std::mem::take(&mut self.ctx.records))
    }
}

/// The announcer decides once every other agent answered, or after the fallback; a round with
/// no winner is done then.
fn decide_when_answered(r: &mut Round, script: &Script, ctx: &mut RoundContext) -> Result<(), String> {
    let all = r.answered_by.len() as u32 + 1 >= ctx.agents;
    let timed_out = r
        .record
        .as_ref()
        .is_some_and(|rec| monotonic_ns() >= rec.announced_ns + script.fallback.as_nanos() as u64);
    if r.plan.announcer == ctx.me && r.record.is_some() && !r.decided && (all || timed_out) {
        r.decide(all, script.faults_active, ctx)?;
        if r.record.as_ref().is_some_and(|rec| rec.winner.is_none()) && !r.done {
            r.done = true;
            ctx.report(2 * r.index as u64 + 1)?;
        }
    }
    Ok(())
}
