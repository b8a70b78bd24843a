//! One latency round on one agent: its fresh SAUDE strategy and the steps of the negotiation
//! (prepare, announce, answer, decide, complete), each acting through the [`RoundContext`].

use allocation::capability::CapabilityScore;
use allocation::graph::CsrGraph;
use allocation::message::{ArcObservation, Body, Position, TaskComplete};
use allocation::{AgentSetup, Message, Method, Recipient, Strategy};
use bus::wire::{AgentSet, Coordination, Envelope};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use scenario::time::{SimDuration, SimTime};

use super::super::plan::RoundPlan;
use super::super::records::{AnnounceRecord, RoundTime, monotonic_ns};
use super::context::{Filter, RoundContext, SETUP_SENDER, monotonic_sim, of_round, untag_round};
use agents::wire_map;

/// Nominal velocity of every robot of the latency team (m/s): a homogeneous team, so offers
/// differ by travel distance only.
const VELOCITY: f64 = 1.0;
/// The announcer's velocity in `--all-reply` mode: its own offer is the worst, so every other
/// agent replies.
const SLOW_VELOCITY: f64 = 1e-3;

/// The state of the round in progress.
pub(super) struct Round {
    pub index: u32,
    pub plan: RoundPlan,
    pub strategy: Box<dyn Strategy>,
    /// Added to the monotonic clock for the SAUDE state machine (the skipped window).
    clock_offset: SimDuration,
    /// Announcer: the record being filled.
    pub record: Option<AnnounceRecord>,
    pub answered_by: AgentSet,
    pub decided: bool,
    pub done: bool,
}

impl Round {
    /// Build the round's fresh strategy, placed and warmed (not timed); `all_reply` slows the
    /// announcer so that every other agent replies.
    pub fn prepare(
        index: u32,
        plan: &RoundPlan,
        graph: &CsrGraph,
        all_reply: bool,
        ctx: &mut RoundContext,
    ) -> Round {
        let me = ctx.me;
        let start = plan.starts[me as usize];
        let announcer = plan.announcer == me;
        let velocity = if announcer && all_reply { SLOW_VELOCITY } else { VELOCITY };
        let setup = AgentSetup {
            id: me,
            n_agents: ctx.agents,
            graph: graph.clone(),
            start,
            velocity,
            score: CapabilityScore { sigma_p: 50.0, sigma_n: 5.0 },
            params: Default::default(),
        };
        let mut strategy = allocation::build(Method::Saude, setup);
        let now = monotonic_sim();
        let out = &mut ctx.out;
        out.clear();
        if announcer {
            // Every target but the round's task was just served: SAUDE's utility picks the task.
            // One message, its task changed per vertex: building one per vertex doubled the
            // announcer's set-up, which alone changed the measured round trip's scheduling
            // pattern (see docs/latency.md).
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
        Round {
            index,
            plan: plan.clone(),
            strategy,
            clock_offset: SimDuration::ZERO,
            record: None,
            answered_by: AgentSet::EMPTY,
            decided: false,
            done: false,
        }
    }

    /// The announcer's go tick: SAUDE starts the negotiation, its announce goes out and every
    /// receiver is woken. A round with nothing to announce is done at once.
    pub fn announce(&mut self, ctx: &mut RoundContext) -> Result<(), String> {
        let index = self.index;
        let now = monotonic_sim();
        ctx.out.clear();
        self.strategy.start(now, &mut ctx.out);
        let announced_ns = monotonic_ns();
        self.record = Some(AnnounceRecord { round: index, announced_ns, ..Default::default() });
        let sent = ctx.flush(index, now, Filter::Announce)?;
        ctx.wake_all()?;
        if let Some(rec) = self.record.as_mut() {
            rec.woken_ns = monotonic_ns();
        }
        if sent == 0 {
            // SAUDE found nothing to announce: nothing to measure this round.
            self.decided = true;
            self.done = true;
            ctx.report(2 * index as u64 + 1)?;
        }
        Ok(())
    }

    /// Handle one coordination message of the current round, taken from shared memory at
    /// `received_ns`.
    pub fn handle(
        &mut self,
        env: &Envelope<Coordination>,
        received_ns: u64,
        ctx: &mut RoundContext,
    ) -> Result<(), String> {
        if !of_round(&env.payload, self.index) {
            ctx.records.stale += 1;
            return Ok(());
        }
        let from = env.header.sender;
        if let Coordination::Heartbeat { .. } = env.payload {
            if self.plan.announcer == ctx.me && !self.decided {
                self.answered_by.insert(from);
            }
            return Ok(());
        }
        if !wire_map::from_wire_into(env, &mut ctx.received) {
            return Ok(());
        }
        untag_round(&mut ctx.received.body);
        // SAUDE's clock: the moment the batch was taken from shared memory.
        let now = SimTime(received_ns / 1000) + self.clock_offset;
        ctx.out.clear();
        match ctx.received.body {
            Body::Offer { .. } if self.plan.announcer == ctx.me => {
                if let Some(rec) = self.record.as_mut().filter(|_| !self.decided) {
                    rec.offers_ns.push(received_ns);
                    self.answered_by.insert(from);
                }
                self.strategy.on_message(now, &ctx.received, &mut ctx.out);
                ctx.out.clear();
            }
            Body::TaskRequest { .. } => self.reply(from, now, received_ns, ctx)?,
            Body::Ack { .. } => {
                if !ctx.records.acks.iter().any(|a| a.round == self.index) {
                    ctx.records.acks.push(RoundTime { round: self.index, ns: received_ns });
                }
                self.absorb(now, ctx);
            }
            Body::TaskComplete(_) => {
                self.strategy.on_message(now, &ctx.received, &mut ctx.out);
                let updated_ns = monotonic_ns();
                if wire_map::carries_costs(&ctx.received) {
                    let ns = updated_ns.saturating_sub(received_ns);
                    ctx.records.path_updates.push(RoundTime { round: self.index, ns });
                }
                ctx.records.suppressed += ctx.out.messages.len() as u64;
                ctx.out.clear();
            }
            _ => self.absorb(now, ctx),
        }
        Ok(())
    }

    /// A responder's answer to the announce from `from`: its offer, or "no offer".
    fn reply(
        &mut self,
        from: u32,
        now: SimTime,
        received_ns: u64,
        ctx: &mut RoundContext,
    ) -> Result<(), String> {
        self.strategy.on_message(now, &ctx.received, &mut ctx.out);
        let offered = ctx.out.messages.iter().any(|m| matches!(m.body, Body::Offer { .. }));
        ctx.flush(self.index, now, Filter::Reply)?;
        if !offered {
            ctx.records.no_offer_sent += 1;
            ctx.no_offer(from, self.index)?;
        }
        ctx.wake_all()?;
        let ns = monotonic_ns().saturating_sub(received_ns);
        ctx.records.replies.push(RoundTime { round: self.index, ns });
        Ok(())
    }

    /// SAUDE takes in the received message; whatever it would send is not part of the
    /// measured negotiation.
    fn absorb(&mut self, now: SimTime, ctx: &mut RoundContext) {
        self.strategy.on_message(now, &ctx.received, &mut ctx.out);
        ctx.records.suppressed += ctx.out.messages.len() as u64;
        ctx.out.clear();
    }

    /// The announcer's decision: run SAUDE's clock to the window's deadline and send what it
    /// decides (with its retransmissions when faults may have dropped them). `all`: every
    /// other agent answered.
    pub fn decide(&mut self, all: bool, faults_active: bool, ctx: &mut RoundContext) -> Result<(), String> {
        let cfg = allocation::saude::SaudeConfig::default();
        self.decided = true;
        self.clock_offset = cfg.window;
        let now = monotonic_sim() + self.clock_offset;
        ctx.out.clear();
        self.strategy.on_tick(now, &mut ctx.out);
        let winner = ctx.out.messages.iter().find_map(|m| match (&m.body, m.to) {
            (Body::Ack { .. }, Recipient::One(w)) => Some(w),
            _ => None,
        });
        if let Some(rec) = self.record.as_mut() {
            rec.answered = self.answered_by.len() as u32;
            rec.all_answered = all;
            rec.winner = winner;
            ctx.records.announces.push(rec.clone());
        }
        ctx.flush(self.index, now, Filter::Decision)?;
        ctx.wake_all()?;
        if faults_active && winner.is_some() {
            for k in 1..cfg.repeats as u64 {
                let at = now + SimDuration(k * cfg.repeat_interval.micros());
                self.strategy.on_tick(at, &mut ctx.out);
                ctx.flush(self.index, at, Filter::Decision)?;
                ctx.wake_all()?;
            }
        }
        Ok(())
    }

    /// The winner drives its path to the task (arc observations with seeded noise, hops kept
    /// in `path`) and arrives: SAUDE updates its beliefs and emits the task complete with the
    /// updated arcs, which goes out (its receivers are woken by the caller).
    pub fn complete(
        &mut self,
        graph: &CsrGraph,
        noise: &mut ChaCha8Rng,
        path: &mut Vec<u32>,
        ctx: &mut RoundContext,
    ) -> Result<(), String> {
        let task = self.plan.task;
        path.clear();
        let mut v = self.strategy.position();
        while v != task && path.len() <= graph.vertex_count() {
            let Some(n) = self.strategy.path_next_hop(v, task) else { break };
            path.push(n);
            let Some(arc) = graph.arc_between(v, n) else { break };
            let length = (graph.cost(arc) as f64 * noise.random_range(0.8..1.6)) as u64;
            self.strategy.on_arc_observed(ArcObservation { from: v, to: n, length: length.max(1) });
            self.strategy.on_position(Position::at(n));
            v = n;
        }
        let now = monotonic_sim() + self.clock_offset;
        ctx.out.clear();
        self.strategy.on_arrived(now, task, &mut ctx.out);
        ctx.flush(self.index, now, Filter::Complete)?;
        Ok(())
    }
}
