//! SAUDE coordination for one agent (paper Sect. 4.1-4.3, Fig. 6), as a message-driven state
//! machine.
//!
//! Fig. 6 functions map to: A `Initialize` = [`Saude::new`] + `start`; B `Task_Complete` =
//! `on_arrived` at the current task; C `Task_Not_Complete` = `on_interrupted` (and giving a task
//! up to a better agent); D `Select_Task` = `select`, which runs as an asynchronous negotiation
//! (announce, wait a window of sim time, decide) instead of a blocking loop; E
//! `Communication_Received` = `on_message`.
//!
//! Choices (see the README):
//! - Costs: arcs hold metres (see `uncertain`); every psi^-1 entering Eq. 4 and Eq. 10 is turned
//!   into seconds of travel at the agent's own nominal velocity, so Eq. 10 subtracts seconds from
//!   seconds and Eq. 4 compares the agents' expected arrival times (plus the capability term).
//! - Eq. 4's psi_n is the cost of finishing the agent's current commitment (current task, and the
//!   planned next one), psi_n' the cost from the end of that commitment to the new task.
//! - Never-visited targets wait `never_visited_s` (Fig. 6 "BIG_NUMBER").
//! - An agent replies to an announce only with a free plan slot and no negotiation of its own,
//!   or when the task is already in its plan (then it usually wins, which is how duplicate
//!   allocations get exposed).
//! - Unanswered messages (announce, ack, not-you, task complete) are sent `repeats` times,
//!   `repeat_interval` apart. The ack goes to the winner, "not you" to every other replier.
//! - Duplicates resolve when a task complete for a target in the plan arrives (the target was
//!   just served) or a "not you" names another winner: the agent drops it.
//! - An interruption (Fig. 6 C) applies the arcs measured so far to the agent's own costs only
//!   (so it routes around a blocked arc); observations up to the next completion are discarded.
//! - Takeover: a claim by another agent older than `takeover_factor` x its announced cost plus
//!   `takeover_grace` is stale; an idle agent may then negotiate that task, and its owner, if it
//!   is overdue by the same measure, concedes on the announce (Fig. 6 C with the task handed over).
//!   The claims of an agent that left the team (crash, partition) are void at once
//!   ([`Strategy::on_peer_gone`]).

use scenario::time::{SimDuration, SimTime};

use crate::capability::{CapabilityScore, capability_term, workload};
use crate::graph::{ArcId, Cost, CsrGraph, INF, NONE};
use crate::message::{
    AgentId, ArcObservation, ArcUpdate, Body, MAX_ARCS, Message, Outbox, Outcome, Position, ProtocolEvent,
    Recipient, TaskComplete,
};
use crate::paths::ShortestPaths;
use crate::strategy::Strategy;
use crate::uncertain::{DEFAULT_ALPHA_PPM, UncertainCosts};

/// SAUDE parameters (times in sim time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SaudeConfig {
    /// Confidence level alpha, parts per million (0.9 in the paper).
    pub alpha_ppm: u32,
    /// How long the announcer collects offers.
    pub window: SimDuration,
    /// How long an agent that replied waits for the ack before assuming it was lost.
    pub ack_timeout: SimDuration,
    /// Sends of each unanswered message (at least 3 in the paper).
    pub repeats: u8,
    pub repeat_interval: SimDuration,
    /// Waiting time assumed for a never-visited target, seconds.
    pub never_visited_s: f64,
    /// Floor of W_m (Eq. 7).
    pub w_min: f64,
    /// Seconds one unit of the capability term of Eq. 4 counts for.
    pub capability_weight_s: f64,
    pub takeover_factor: f64,
    pub takeover_grace: SimDuration,
    /// Weight of the travel time in the Eq. 10 utility (1 = the paper's plain difference).
    pub utility_cost_weight: f64,
}

impl Default for SaudeConfig {
    fn default() -> Self {
        SaudeConfig {
            alpha_ppm: DEFAULT_ALPHA_PPM,
            window: SimDuration::from_millis(1500),
            ack_timeout: SimDuration::from_secs(3),
            repeats: 3,
            repeat_interval: SimDuration::from_millis(400),
            never_visited_s: 100_000.0,
            w_min: 0.1,
            capability_weight_s: 1.0,
            takeover_factor: 3.0,
            takeover_grace: SimDuration::from_secs(30),
            utility_cost_weight: 1.0,
        }
    }
}

crate::params!(SaudeConfig {
    alpha_ppm: "ppm", "confidence level alpha of Eq. 3 (900000 = 0.9)";
    window: "s", "how long the announcer collects offers";
    ack_timeout: "s", "how long a replier waits for the acknowledgement";
    repeats: "", "sends of a message that expects an answer";
    repeat_interval: "s", "time between repeats";
    never_visited_s: "s", "waiting time assumed for a never-visited target";
    w_min: "", "floor of the workload W_m (Eq. 7)";
    capability_weight_s: "s", "seconds one unit of Eq. 4's capability term counts for";
    takeover_factor: "", "a claim is stale after this many times its announced cost";
    takeover_grace: "s", "plus this";
    utility_cost_weight: "", "weight of the travel time in the Eq. 10 utility";
});

#[derive(Clone, Copy, Debug)]
struct Commit {
    task: u32,
    since: SimTime,
    expected_s: f64,
    /// Won in another agent's negotiation: others hold a claim for us, so it is never replaced.
    promised: bool,
}

#[derive(Clone, Copy, Debug)]
struct Negotiation {
    round: u32,
    task: u32,
    deadline: SimTime,
    best: Option<(f64, AgentId)>,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    announcer: AgentId,
    round: u32,
    task: u32,
    deadline: SimTime,
    in_plan: bool,
}

#[derive(Clone, Copy, Debug)]
struct Claim {
    agent: AgentId,
    since: SimTime,
    expected_s: f64,
}

#[derive(Clone, Copy, Debug)]
struct Resend {
    msg: Message,
    at: SimTime,
    left: u8,
}

/// One SAUDE agent.
#[derive(Clone, Debug)]
pub struct Saude {
    id: AgentId,
    n_agents: u32,
    cfg: SaudeConfig,
    velocity: f64,
    score: CapabilityScore,
    graph: CsrGraph,
    rgraph: CsrGraph,
    rev_arc: Vec<ArcId>,
    costs: UncertainCosts,
    fwd: ShortestPaths,
    /// Second cached source: offers need paths from where the agent stands and from its current
    /// task; two trees keep both warm (repaired incrementally like `fwd`).
    aux: ShortestPaths,
    rev: ShortestPaths,
    last_visit: Vec<Option<SimTime>>,
    at: u32,
    current: Option<Commit>,
    next: Option<Commit>,
    interrupted: bool,
    done: u32,
    assigned: u32,
    observed: Vec<ArcObservation>,
    nego: Option<Negotiation>,
    repliers: Vec<AgentId>,
    excluded: Vec<bool>,
    pending: Vec<Pending>,
    claims: Vec<Option<Claim>>,
    resend: Vec<Resend>,
    round: u32,
    updates: Vec<ArcUpdate>,
}

impl Saude {
    /// Fig. 6 A: `graph` holds the map costs (the initial distributions), `velocity` is the
    /// robot's nominal speed (m/s, > 0), `score` its Eq. 5/6 capability sums.
    pub fn new(
        id: AgentId,
        n_agents: u32,
        graph: CsrGraph,
        start: u32,
        velocity: f64,
        score: CapabilityScore,
        cfg: SaudeConfig,
    ) -> Self {
        let n = graph.vertex_count();
        let (rgraph, rev_arc) = graph.reversed();
        let costs = UncertainCosts::from_graph(&graph, cfg.alpha_ppm);
        Saude {
            id,
            n_agents,
            cfg,
            velocity: if velocity > 0.0 { velocity } else { f64::MIN_POSITIVE },
            score,
            rgraph,
            rev_arc,
            costs,
            fwd: ShortestPaths::new(n),
            aux: ShortestPaths::new(n),
            rev: ShortestPaths::new(n),
            last_visit: vec![None; n],
            at: start,
            current: None,
            next: None,
            interrupted: false,
            done: 0,
            assigned: 0,
            observed: Vec::with_capacity(2 * MAX_ARCS),
            nego: None,
            repliers: Vec::with_capacity(n_agents as usize),
            excluded: vec![false; n],
            pending: Vec::with_capacity(n_agents as usize),
            claims: vec![None; n],
            resend: Vec::with_capacity(64),
            round: 0,
            updates: Vec::with_capacity(MAX_ARCS),
            graph,
        }
    }

    pub fn id(&self) -> AgentId {
        self.id
    }
    /// The planned task after the current one.
    pub fn next_task(&self) -> Option<u32> {
        self.next.map(|c| c.task)
    }
    /// The agent's own arc costs (Phi^-1 per arc).
    pub fn graph(&self) -> &CsrGraph {
        &self.graph
    }
    pub fn costs(&self) -> &UncertainCosts {
        &self.costs
    }
    /// Tasks done and assigned (Eq. 7).
    pub fn workload_counts(&self) -> (u32, u32) {
        (self.done, self.assigned)
    }

    fn seconds(&self, c: Cost) -> f64 {
        if c == INF { f64::INFINITY } else { c as f64 * 1e-6 / self.velocity }
    }

    fn dist(&mut self, from: u32, to: u32) -> Cost {
        if self.fwd.source() == from {
            return self.fwd.dist(to);
        }
        if self.aux.source() != from {
            // Keep the most recent source in `fwd`, the one before in `aux`.
            std::mem::swap(&mut self.fwd, &mut self.aux);
            self.fwd.compute(&self.graph, from);
            return self.fwd.dist(to);
        }
        self.aux.dist(to)
    }

    /// Make `fwd` the tree from `from` (swapping with `aux` if that holds it).
    fn tree_from(&mut self, from: u32) {
        if self.fwd.source() == from {
            return;
        }
        std::mem::swap(&mut self.fwd, &mut self.aux);
        if self.fwd.source() != from {
            self.fwd.compute(&self.graph, from);
        }
    }

    fn waiting_s(&self, v: u32, now: SimTime) -> f64 {
        match self.last_visit[v as usize] {
            Some(t) => now.saturating_since(t).as_secs_f64(),
            None => self.cfg.never_visited_s,
        }
    }

    fn in_plan(&self, task: u32) -> bool {
        self.current.is_some_and(|c| c.task == task) || self.next.is_some_and(|c| c.task == task)
    }

    /// Vertex where the current commitment ends and its remaining cost (seconds).
    fn commitment(&mut self) -> (u32, f64) {
        let mut end = self.at;
        let mut cost = 0.0;
        for c in [self.current, self.next].into_iter().flatten() {
            let d = self.dist(end, c.task);
            cost += self.seconds(d);
            end = c.task;
        }
        (end, cost)
    }

    fn capability_s(&self) -> f64 {
        let w = workload(self.done, self.assigned, self.cfg.w_min);
        self.cfg.capability_weight_s * capability_term(self.score, w)
    }

    /// Eq. 4 offer for `task`, seconds: capability term + psi_n (finish the commitment before
    /// it) + psi_n' (go on to it). A task outside the plan is priced as the next task after the
    /// current one (it would replace a planned next task).
    pub fn offer_for(&mut self, task: u32) -> f64 {
        let cap = self.capability_s();
        let mut end = self.at;
        let mut cost = 0.0;
        for c in [self.current, self.next].into_iter().flatten() {
            let d = self.dist(end, c.task);
            cost += self.seconds(d);
            end = c.task;
            if c.task == task {
                return cap + cost;
            }
        }
        let (from, before) = match self.current {
            Some(c) => {
                let d = self.dist(self.at, c.task);
                (c.task, self.seconds(d))
            }
            None => (self.at, 0.0),
        };
        let d = self.dist(from, task);
        cap + before + self.seconds(d)
    }

    /// Eq. 10 utility of `task` for this agent now, seconds.
    pub fn utility(&mut self, task: u32, now: SimTime) -> f64 {
        let (end, _) = self.commitment();
        let d = self.dist(end, task);
        self.waiting_s(task, now) - self.cfg.utility_cost_weight * self.seconds(d)
    }

    fn claim_blocks(&self, v: u32, now: SimTime) -> bool {
        let Some(c) = self.claims[v as usize] else { return false };
        if c.agent == self.id {
            return false;
        }
        let stale = now.saturating_since(c.since).as_secs_f64()
            > self.cfg.takeover_factor * c.expected_s + self.cfg.takeover_grace.as_secs_f64();
        // Only an available (idle) agent may take over a stale claim.
        !(stale && self.current.is_none())
    }

    fn overdue(&self, c: &Commit, now: SimTime) -> bool {
        now.saturating_since(c.since).as_secs_f64()
            > self.cfg.takeover_factor * c.expected_s + self.cfg.takeover_grace.as_secs_f64()
    }

    /// Task_with_Max_utility over the selectable tasks (ties toward the lowest index).
    fn best_task(&mut self, now: SimTime) -> Option<u32> {
        let (end, _) = self.commitment();
        self.tree_from(end);
        for pass in 0..2 {
            let mut best: Option<(f64, u32)> = None;
            for v in 0..self.graph.vertex_count() as u32 {
                if self.excluded[v as usize]
                    || self.in_plan(v)
                    || (v == end && self.last_visit[v as usize].is_some())
                    || self.fwd.dist(v) == INF
                    || self.claim_blocks(v, now)
                {
                    continue;
                }
                let r =
                    self.waiting_s(v, now) - self.cfg.utility_cost_weight * self.seconds(self.fwd.dist(v));
                if best.is_none_or(|(br, _)| r > br) {
                    best = Some((r, v));
                }
            }
            if best.is_some() || pass == 1 {
                return best.map(|(_, v)| v);
            }
            if !self.excluded.iter().any(|&e| e) {
                return None;
            }
            self.excluded.fill(false);
        }
        None
    }

    fn send_repeated(&mut self, now: SimTime, to: Recipient, body: Body, out: &mut Outbox) {
        let msg = Message { sender: self.id, to, body };
        out.messages.push(msg);
        if self.cfg.repeats > 1 {
            self.resend.push(Resend { msg, at: now + self.cfg.repeat_interval, left: self.cfg.repeats - 1 });
        }
    }

    /// Fig. 6 D: pick the most rewarding task and announce it with our offer.
    fn select(&mut self, now: SimTime, out: &mut Outbox) {
        if self.nego.is_some()
            || (self.current.is_some() && self.next.is_some())
            || self.pending.iter().any(|p| !p.in_plan)
        {
            return;
        }
        let Some(task) = self.best_task(now) else { return };
        let offer = self.offer_for(task);
        out.event(ProtocolEvent::NegotiationStarted { task });
        if self.n_agents <= 1 {
            out.event(ProtocolEvent::NegotiationDecided { task, outcome: Outcome::SelfAllocated });
            self.allocate(task, now, false, out);
            return;
        }
        self.round = self.round.wrapping_add(1);
        self.nego =
            Some(Negotiation { round: self.round, task, deadline: now + self.cfg.window, best: None });
        self.repliers.clear();
        self.send_repeated(now, Recipient::All, Body::TaskRequest { round: self.round, task, offer }, out);
    }

    /// Put `task` into the plan (current slot first, else next).
    fn allocate(&mut self, task: u32, now: SimTime, via_reply: bool, out: &mut Outbox) {
        let replaceable = via_reply && self.next.is_some_and(|c| !c.promised);
        if self.in_plan(task) || (self.current.is_some() && self.next.is_some() && !replaceable) {
            return;
        }
        if self.current.is_some() && self.next.is_some() {
            self.assigned = self.assigned.saturating_sub(1); // the replaced next task
        }
        self.assigned += 1;
        self.excluded.fill(false);
        self.claims[task as usize] = None;
        out.event(ProtocolEvent::Allocated { task });
        if self.current.is_none() {
            let d = self.dist(self.at, task);
            self.current =
                Some(Commit { task, since: now, expected_s: self.seconds(d), promised: via_reply });
            self.set_goal(out);
        } else {
            let from = self.current.map_or(self.at, |c| c.task);
            let d = self.dist(from, task);
            self.next = Some(Commit { task, since: now, expected_s: self.seconds(d), promised: via_reply });
        }
        self.select(now, out);
    }

    fn set_goal(&mut self, out: &mut Outbox) {
        let goal = self.current.map(|c| c.task);
        if let Some(g) = goal
            && self.rev.source() != g
        {
            self.rev.compute(&self.rgraph, g);
        }
        out.go(goal);
    }

    /// Move the next task up to current (its clock and expected cost start now).
    fn advance_plan(&mut self, now: SimTime, out: &mut Outbox) {
        self.current = self.next.take().map(|c| {
            let d = self.dist(self.at, c.task);
            Commit { since: now, expected_s: self.seconds(d), ..c }
        });
        self.set_goal(out);
    }

    /// Fig. 6 C: give up the current task (interruption); its observations will be discarded.
    fn abandon_current(&mut self, now: SimTime, out: &mut Outbox) {
        if let Some(c) = self.current {
            self.excluded[c.task as usize] = true;
            // Eq. 7 counts tasks still to do: a task given up is no longer assigned.
            self.assigned = self.assigned.saturating_sub(1);
        }
        // Arcs driven toward the abandoned task (a blocked arc among them) are real
        // measurements: learn them for our own routing, but do not broadcast them. What is
        // observed from here to the next completion is discarded (Sect. 4.3).
        self.apply_own_observations();
        self.updates.clear();
        self.interrupted = true;
        self.advance_plan(now, out);
        self.select(now, out);
    }

    /// Drop `task` from the plan because another agent has it.
    fn drop_task(&mut self, task: u32, now: SimTime, out: &mut Outbox) {
        if self.current.is_some_and(|c| c.task == task) {
            self.abandon_current(now, out);
        } else if self.next.is_some_and(|c| c.task == task) {
            self.next = None;
            self.assigned = self.assigned.saturating_sub(1);
            self.select(now, out);
        }
    }

    fn set_arc_cost(&mut self, arc: ArcId, phi: Cost) {
        let old = self.graph.set_cost(arc, phi);
        if old == self.graph.cost(arc) {
            return;
        }
        let ra = self.rev_arc[arc as usize];
        self.rgraph.set_cost(ra, phi);
        if self.fwd.source() != NONE {
            self.fwd.update_arc(&self.graph, arc, old);
        }
        if self.aux.source() != NONE {
            self.aux.update_arc(&self.graph, arc, old);
        }
        if self.rev.source() != NONE {
            self.rev.update_arc(&self.rgraph, ra, old);
        }
    }

    /// Fig. 5 steps 1-2 for the arcs driven since the last task: returns them for step 3.
    fn apply_own_observations(&mut self) {
        self.updates.clear();
        let skip = self.observed.len().saturating_sub(MAX_ARCS);
        for i in 0..self.observed.len() {
            let o = self.observed[i];
            let Some(arc) = self.graph.arc_between(o.from, o.to) else { continue };
            let b = self.costs.observe(arc, o.length);
            self.set_arc_cost(arc, b.phi);
            if i >= skip {
                self.updates.push(ArcUpdate { arc, a: b.a, b: b.b, last: b.last, phi: b.phi });
            }
        }
        self.observed.clear();
    }

    fn decide(&mut self, now: SimTime, out: &mut Outbox) {
        let Some(n) = self.nego.take() else { return };
        match n.best {
            None => {
                out.event(ProtocolEvent::NegotiationDecided {
                    task: n.task,
                    outcome: Outcome::SelfAllocated,
                });
                self.allocate(n.task, now, false, out);
            }
            Some((offer, winner)) => {
                out.event(ProtocolEvent::NegotiationDecided {
                    task: n.task,
                    outcome: Outcome::Awarded { winner },
                });
                self.send_repeated(
                    now,
                    Recipient::One(winner),
                    Body::Ack { round: n.round, task: n.task },
                    out,
                );
                for i in 0..self.repliers.len() {
                    let r = self.repliers[i];
                    if r != winner {
                        let body = Body::NotYou { round: n.round, task: n.task, winner, winner_offer: offer };
                        self.send_repeated(now, Recipient::One(r), body, out);
                    }
                }
                self.claims[n.task as usize] = Some(Claim { agent: winner, since: now, expected_s: offer });
                self.excluded[n.task as usize] = true;
                self.select(now, out);
            }
        }
    }

    fn on_task_request(
        &mut self,
        now: SimTime,
        from: AgentId,
        round: u32,
        task: u32,
        their: f64,
        out: &mut Outbox,
    ) {
        if let Some(c) = self.current
            && c.task == task
            && self.overdue(&c, now)
        {
            // We take much longer than we should and an available agent wants the task.
            out.event(ProtocolEvent::TakenOver { task, by: from });
            self.abandon_current(now, out);
            return;
        }
        let in_plan = self.in_plan(task);
        let already = self.pending.iter().any(|p| p.announcer == from && p.round == round);
        // One outstanding reply at a time; a full plan may still answer when its next task
        // is its own choice (the announced task would replace it; nobody else relies on it).
        let free = !self.pending.iter().any(|p| !p.in_plan) && self.next.is_none_or(|c| !c.promised);
        if !(in_plan || free || already) {
            return;
        }
        let mine = self.offer_for(task);
        if in_plan && mine >= their {
            // The announcer is better placed for a task we hold: it will take it, so let it go
            // now instead of racing it there (a duplicate resolved before it costs a trip).
            out.event(ProtocolEvent::TakenOver { task, by: from });
            self.claims[task as usize] = Some(Claim { agent: from, since: now, expected_s: their });
            self.drop_task(task, now, out);
            return;
        }
        if mine < their {
            out.send(self.id, Recipient::One(from), Body::Offer { round, task, offer: mine });
            if !already {
                let deadline = now + self.cfg.ack_timeout;
                self.pending.push(Pending { announcer: from, round, task, deadline, in_plan });
            }
        }
    }

    fn on_task_complete(&mut self, now: SimTime, from: AgentId, tc: &TaskComplete, out: &mut Outbox) {
        let v = tc.task as usize;
        if self.last_visit[v].is_none_or(|t| t < tc.visited_at) {
            self.last_visit[v] = Some(tc.visited_at);
        }
        for u in tc.arcs() {
            if (u.arc as usize) < self.graph.arc_count() && self.costs.belief(u.arc) != u.belief() {
                self.costs.adopt(u.arc, u.belief());
                self.set_arc_cost(u.arc, u.phi.max(1));
            }
        }
        if self.claims[v].is_some_and(|c| c.agent == from) {
            self.claims[v] = None;
        }
        let held_since =
            [self.current, self.next].into_iter().flatten().find(|c| c.task == tc.task).map(|c| c.since);
        if let Some(since) = held_since
            && since <= tc.visited_at
        {
            out.event(ProtocolEvent::DuplicateDetected { task: tc.task, other: from });
            self.drop_task(tc.task, now, out);
        }
    }

    /// "Not you" from `from` for its negotiation `round`: `task` went to `winner` at `offer`.
    fn on_not_you(
        &mut self,
        now: SimTime,
        from: AgentId,
        (round, task): (u32, u32),
        (winner, offer): (AgentId, f64),
        out: &mut Outbox,
    ) {
        self.pending.retain(|p| !(p.announcer == from && p.round == round));
        if winner == self.id {
            return;
        }
        self.claims[task as usize] = Some(Claim { agent: winner, since: now, expected_s: offer });
        if self.in_plan(task) {
            out.event(ProtocolEvent::DuplicateDetected { task, other: winner });
            self.drop_task(task, now, out);
        } else {
            self.select(now, out);
        }
    }
}

impl Strategy for Saude {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        self.select(now, out);
    }

    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if msg.sender == self.id || matches!(msg.to, Recipient::One(r) if r != self.id) {
            return;
        }
        let from = msg.sender;
        match msg.body {
            Body::TaskRequest { round, task, offer } => {
                self.on_task_request(now, from, round, task, offer, out)
            }
            Body::Offer { round, task, offer } => {
                if let Some(n) = &mut self.nego
                    && n.round == round
                    && n.task == task
                {
                    if n.best.is_none_or(|(o, a)| (offer, from) < (o, a)) {
                        n.best = Some((offer, from));
                    }
                    if !self.repliers.contains(&from) {
                        self.repliers.push(from);
                    }
                }
            }
            Body::Ack { round, task } => {
                let i = self.pending.iter().position(|p| p.announcer == from && p.round == round);
                if let Some(i) = i {
                    let p = self.pending.swap_remove(i);
                    if !p.in_plan {
                        self.allocate(task, now, true, out);
                    }
                }
            }
            Body::NotYou { round, task, winner, winner_offer } => {
                self.on_not_you(now, from, (round, task), (winner, winner_offer), out)
            }
            Body::TaskComplete(ref tc) => self.on_task_complete(now, from, tc, out),
            _ => {}
        }
    }

    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        let mut i = 0;
        while i < self.resend.len() {
            if self.resend[i].at <= now {
                let r = &mut self.resend[i];
                out.messages.push(r.msg);
                out.events.push(ProtocolEvent::Retransmission { kind: r.msg.body.kind() });
                r.left -= 1;
                r.at += self.cfg.repeat_interval;
                if r.left == 0 {
                    self.resend.swap_remove(i);
                    continue;
                }
            }
            i += 1;
        }
        if self.nego.is_some_and(|n| n.deadline <= now) {
            self.decide(now, out);
        }
        let mut i = 0;
        while i < self.pending.len() {
            if self.pending[i].deadline <= now {
                let p = self.pending.swap_remove(i);
                if !p.in_plan {
                    // Found ourselves better, heard nothing: the ack was lost (Sect. 4.1).
                    out.event(ProtocolEvent::SelfAllocatedAfterLostAck {
                        task: p.task,
                        announcer: p.announcer,
                    });
                    self.allocate(p.task, now, true, out);
                }
                continue;
            }
            i += 1;
        }
        self.select(now, out);
    }

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.at = vertex;
        let Some(cur) = self.current.filter(|c| c.task == vertex) else { return };
        // Fig. 6 B.
        let waited = self.waiting_s(vertex, now);
        if self.interrupted {
            self.observed.clear();
            self.updates.clear();
            self.interrupted = false;
        } else {
            self.apply_own_observations();
        }
        self.done += 1;
        self.last_visit[vertex as usize] = Some(now);
        self.claims[vertex as usize] = None;
        let mut tc = TaskComplete {
            task: cur.task,
            visited_at: now,
            waiting_s: waited.min(self.cfg.never_visited_s),
            arc_count: self.updates.len() as u8,
            arcs: [ArcUpdate::default(); MAX_ARCS],
        };
        tc.arcs[..self.updates.len()].copy_from_slice(&self.updates);
        self.send_repeated(now, Recipient::All, Body::TaskComplete(tc), out);
        self.advance_plan(now, out);
        self.select(now, out);
    }

    fn on_arc_observed(&mut self, arc: ArcObservation) {
        if self.observed.len() == self.observed.capacity() {
            self.observed.remove(0);
        }
        self.observed.push(arc);
    }

    fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
    }

    fn on_peer_gone(&mut self, _now: SimTime, peer: AgentId, _out: &mut Outbox) {
        // Not in the paper (it has no crashes): a departed agent's claims would otherwise block
        // its tasks until they went stale, which only an idle agent may act on.
        for claim in self.claims.iter_mut() {
            if claim.is_some_and(|c| c.agent == peer) {
                *claim = None;
            }
        }
    }

    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        if let Some(c) = self.current {
            out.event(ProtocolEvent::Interrupted { task: c.task });
            self.abandon_current(now, out);
        }
    }

    fn goal(&self) -> Option<u32> {
        self.current.map(|c| c.task)
    }

    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        if self.rev.source() != goal || from == goal {
            return None;
        }
        let p = self.rev.parent(from);
        (p != NONE).then_some(p)
    }

    fn position(&self) -> u32 {
        self.at
    }

    fn name(&self) -> &'static str {
        "saude"
    }
}
