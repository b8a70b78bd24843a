//! SAUDE coordination for one agent (paper Sect. 4.1-4.3, Fig. 6), as a message-driven state
//! machine.
//!
//! Fig. 6 functions map to: A `Initialize` = [`Saude::new`] + `start`; B `Task_Complete` =
//! `on_arrived` at the current task; C `Task_Not_Complete` = `on_interrupted` (and giving a task
//! up to a better agent); D `Select_Task` = `select`, which runs as an asynchronous negotiation
//! (announce, wait a window of sim time, decide) instead of a blocking loop; E
//! `Communication_Received` = `on_message`.
//!
//! Choices (see docs/fidelity.md):
//! - Costs: arcs hold metres (see `uncertain`, which also says how Eq. 3 is read: as written,
//!   L(d_{t-1}, d_t), unless `eq3_sorted`); every psi^-1 entering Eq. 4 and Eq. 10 is turned
//!   into seconds of travel at the agent's own nominal velocity, so Eq. 10 subtracts seconds from
//!   seconds and Eq. 4 compares the agents' expected arrival times plus the capability term.
//! - Eq. 4's psi_n is the cost of finishing the agent's current commitment (current task, and the
//!   planned next one), psi_n' the cost from the end of that commitment to the new task. Every
//!   path starts where the robot is: on an arc, the length left on it plus the path on from its
//!   far end ([`Position::toward`]); standing, the last vertex reached. An observation of the arc
//!   being driven ends that arc (its far end is reached, and `on_position` says so next, or it
//!   was blocked, and the robot turns back): paths start from its near side until the next
//!   position.
//! - Eq. 4's capability term sigma_n / (sigma_p W_m) is dimensionless and the paper adds it to
//!   psi, a path length: one unit counts as `capability_weight_m` metres of path (1 by default,
//!   the sum as written), in seconds at the agent's own velocity like psi; 0 switches it off.
//!   Eq. 10 is waiting time minus `utility_cost_weight` x travel time (1, the plain difference).
//! - Eq. 7's W_m = done / assigned; for an offer on a task the agent already holds, that task
//!   is left out of `assigned`, as it is in every other agent's offer for it (taking a task would
//!   otherwise raise the holder's own offer for it above the one that won it).
//! - Never-visited targets wait `never_visited_s` (Fig. 6 "BIG_NUMBER").
//! - One negotiation at a time: an agent with its own negotiation open, or with a reply waiting
//!   for its award, answers announces only for tasks already in its plan (it defends them if
//!   better, else gives them up to the announcer unless others record them as ours, below; that
//!   is how duplicate allocations get exposed). A full plan may answer when its next task is its
//!   own choice, nobody else relies on it (it is not promised) and it is not being defended in
//!   another negotiation (a won task replaces it); while such a reply waits, that next task is
//!   neither defended nor given up. So every decision can be carried out: every `SelfAllocated`,
//!   ack and lost-ack self-allocation is an allocation.
//! - Step D informs everyone: the announcer acknowledges the winner and broadcasts the award
//!   ("not you", naming the winner and its offer) to every agent, which records the winner's
//!   claim; with `notify_self_allocation` it broadcasts the award also when it keeps the task
//!   (off by default, as the paper). The winner takes the ack as its award (a lost ack is
//!   recovered by `ack_timeout`, Sect. 4.1), not the broadcast. Repeated copies of one award
//!   (same announcer and round) are recorded once. A task others heard we hold (an award naming
//!   us, or our own broadcast one) is promised: never replaced by a won task. A defence, like a
//!   reply, is settled once, by its ack or the ack's timeout (taken as won, Sect. 4.1), never by
//!   a copy of the broadcast (a late one would promise the task taken again since). If the task
//!   left the plan meanwhile (done, dropped), everyone records our claim all the same: we hold
//!   it too, until a completion voids it, and taking the task again promises it. So a planned
//!   task becomes promised only when its defence is settled, and the next task a waiting reply
//!   would replace is never defended: every ack we get can be taken.
//! - Retransmission (Sect. 4.3, "repeat ... when they do not receive an answer"): a message that
//!   expects an answer is sent up to `repeats` times, `repeat_interval` apart, while it has
//!   none. An announce is answered by an offer for it, and stops at the latest when its window
//!   closes; an ack is answered by any later announce from the winner (it announces only once
//!   no reply of its own is waiting, i.e. once it holds the task) or its completion of the task.
//!   An offer answers one copy of an announce: it is sent again for each repeated copy heard,
//!   which is how a lost offer is repeated. Messages that expect no answer (the award broadcast,
//!   a task complete) are sent `notice_repeats` times (Sect. 4.3 repeats a completion "at least
//!   three times").
//! - Claims: a completion of task v visited at t voids every claim on v made (heard) before t,
//!   whoever holds it, and the sender's own claim on v. An announce of v by its claim's holder
//!   voids the claim (nobody announces a task of its own plan: the holder gave it up). An award
//!   naming another winner for a task in the plan drops it unless our own offer for it was
//!   better (lower, ties to the lower id), so of two crossing awards one holder keeps the task.
//!   Our offer is the one its announcer kept: the lowest we sent in the last round for it.
//! - Giving a held task up to a better announcer (on its announce, before any award) is only for
//!   a task nobody else records as ours: not promised, and not defended by an offer of ours
//!   still waiting for its award. Everyone who heard an award naming us records our claim, and
//!   only our completion or our own announce of the task voids it; the announcer, finding no
//!   better offer, keeps the task without telling anyone (Step D) and, as its own choice, may
//!   replace it with a won task. A claim on us would then outlive our intent with the task in
//!   no plan, unserved for good (a stale claim is taken over only by an idle agent). Such a
//!   task stays in our plan instead, without an answer to the announce: the announcer takes
//!   it too, a temporary duplicate (Sect. 4.1) that the first completion resolves.
//! - An interruption (Fig. 6 C) applies the arcs measured so far to the agent's own costs only
//!   (so it routes around a blocked arc); observations up to the next completion are discarded.
//! - Takeover: a claim by another agent older than `takeover_factor` x its announced cost plus
//!   `takeover_grace` is stale; an idle agent may then negotiate that task, and its owner, if it
//!   is overdue by the same measure, concedes on the announce (Fig. 6 C with the task handed over).
//!   The claims of an agent that left the team (crash, partition) are void at once
//!   ([`Strategy::on_peer_gone`]).

use scenario::time::{SimDuration, SimTime};

use crate::capability::{CapabilityScore, weighted_capability_term, workload};
use crate::graph::{ArcId, Cost, CsrGraph, INF, NONE};
use crate::message::{
    AgentId, ArcObservation, ArcUpdate, Body, Message, Outbox, Outcome, Position, ProtocolEvent, Recipient,
    TaskComplete,
};
use crate::paths::ShortestPaths;
use crate::strategy::Strategy;
use crate::uncertain::{DEFAULT_ALPHA_PPM, Eq3Reading, UncertainCosts};

/// Arc observations held without growing between two completions (a path of this many arcs):
/// longer ones grow the buffers once.
const OBSERVED_CAPACITY: usize = 64;

/// SAUDE parameters. Durations are sim time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SaudeConfig {
    /// Confidence level alpha of Eq. 3, parts per million: 900 000, the paper's 0.9.
    pub alpha_ppm: u32,
    /// Fig. 5 step 1 forms L(min, max) of the last two observations instead of the paper's
    /// L(d_{t-1}, d_t) (see `uncertain`). Off: the paper as written.
    pub eq3_sorted: bool,
    /// How long the announcer collects offers (s). 1.5 s: several message round trips at the
    /// control rate, short against the tens of seconds a robot takes to reach a target.
    pub window: SimDuration,
    /// How long an agent that replied waits for the ack before assuming it was lost (s). 3 s:
    /// longer than the window plus the ack's repeats.
    pub ack_timeout: SimDuration,
    /// Sends at most (count; 0 acts as 1) of a message that expects an answer, while it has
    /// none: 3, the paper's "at least three times".
    pub repeats: u8,
    /// Time between two sends of a repeated message (s). 0.4 s: three sends fit in the window.
    pub repeat_interval: SimDuration,
    /// Sends (count; 0 acts as 1) of a message that expects no answer (a task complete, the
    /// award broadcast): 3, as Sect. 4.3 repeats a completion "at least three times".
    pub notice_repeats: u8,
    /// Broadcast the award also when nobody offered better and the announcer keeps the task
    /// (not in the paper, which informs the others only when it awards another agent). Off, as
    /// the paper: others may then announce a task it holds, and it defends or hands it over
    /// (Sect. 4.1's "take over tasks ... assigned to a poor agent"). On, the task is promised
    /// (never replaced by a won one, or its claim would be orphaned), so a full plan answers
    /// announces only for tasks it holds.
    pub notify_self_allocation: bool,
    /// Waiting time assumed for a never-visited target (s), Fig. 6 "BIG_NUMBER": far above any
    /// real waiting time of a 30-minute run.
    pub never_visited_s: f64,
    /// Floor of the workload W_m of Eq. 7 (dimensionless, in (0, 1]): 0.1 keeps the capability
    /// term finite for an agent with tasks assigned and none done.
    pub w_min: f64,
    /// Metres of path one unit of Eq. 4's dimensionless capability term sigma_n / (sigma_p W_m)
    /// counts for (turned into seconds at the agent's velocity, like psi); 0 switches the term
    /// off. 1 m: Eq. 4 adds the term to psi, a path length in the paper, unscaled, so it keeps
    /// the paper's proportion to psi (Table 2's robots: 0.05-4 m against paths of 10-50 m).
    pub capability_weight_m: f64,
    /// A claim is stale after this many times its announced cost (dimensionless): 3.
    pub takeover_factor: f64,
    /// Plus this (s): 30 s of slack for a robot delayed by traffic.
    pub takeover_grace: SimDuration,
    /// Weight of the travel time against the waiting time in the Eq. 10 utility (dimensionless,
    /// both in seconds): 1, the paper's plain difference.
    pub utility_cost_weight: f64,
}

impl Default for SaudeConfig {
    fn default() -> Self {
        SaudeConfig {
            alpha_ppm: DEFAULT_ALPHA_PPM,
            eq3_sorted: false,
            window: SimDuration::from_millis(1500),
            ack_timeout: SimDuration::from_secs(3),
            repeats: 3,
            repeat_interval: SimDuration::from_millis(400),
            notice_repeats: 3,
            notify_self_allocation: false,
            never_visited_s: 100_000.0,
            w_min: 0.1,
            capability_weight_m: 1.0,
            takeover_factor: 3.0,
            takeover_grace: SimDuration::from_secs(30),
            utility_cost_weight: 1.0,
        }
    }
}

crate::params!(SaudeConfig {
    alpha_ppm: "ppm", "confidence level alpha of Eq. 3 (900000 = 0.9)";
    eq3_sorted: "", "Eq. 3 on L(min, max) of the last two observations instead of L(d_{t-1}, d_t)";
    window: "s", "how long the announcer collects offers";
    ack_timeout: "s", "how long a replier waits for the acknowledgement";
    repeats: "", "sends at most of a message that expects an answer (announce, ack), while unanswered";
    repeat_interval: "s", "time between two sends of a repeated message";
    notice_repeats: "", "sends of a message that expects no answer (task complete, award broadcast)";
    notify_self_allocation: "", "broadcast the award also when the announcer keeps the task";
    never_visited_s: "s", "waiting time assumed for a never-visited target";
    w_min: "", "floor of the workload W_m (Eq. 7)";
    capability_weight_m: "m", "metres of path one unit of Eq. 4's capability term counts for (0 = off)";
    takeover_factor: "", "a claim is stale after this many times its announced cost";
    takeover_grace: "s", "plus this";
    utility_cost_weight: "", "weight of the travel time against the waiting time in Eq. 10";
});

#[derive(Clone, Copy, Debug)]
struct Commit {
    task: u32,
    since: SimTime,
    expected_s: f64,
    /// Our Eq. 4 offer for it in the last round that decided or defended it (the lowest we sent
    /// in that round, as its announcer keeps), seconds: what a crossing award's offer is compared
    /// with.
    offer_s: f64,
    /// Others hold a claim for us (won in another agent's negotiation, or our own award was
    /// broadcast), so it is never replaced.
    promised: bool,
}

#[derive(Clone, Copy, Debug)]
struct Negotiation {
    round: u32,
    task: u32,
    /// Our own offer, seconds.
    offer: f64,
    deadline: SimTime,
    best: Option<(f64, AgentId)>,
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    announcer: AgentId,
    round: u32,
    task: u32,
    /// Our lowest offer of this round (one is sent for each copy of the announce), seconds: the
    /// announcer keeps the lowest it hears.
    offer: f64,
    deadline: SimTime,
    in_plan: bool,
}

/// How a task came into the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Won {
    /// Our own negotiation; `announced`: the award was broadcast, so others rely on it.
    Own { announced: bool },
    /// A reply to another agent's announce (acknowledged, or its ack assumed lost).
    Reply,
}

impl Won {
    fn promised(self) -> bool {
        self != Won::Own { announced: false }
    }
}

#[derive(Clone, Copy, Debug)]
struct Claim {
    agent: AgentId,
    since: SimTime,
    expected_s: f64,
}

#[derive(Clone, Debug)]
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
    /// The last vertex reached.
    at: u32,
    /// While driving an arc out of `at`: its far end and the length left to it, micrometres.
    toward: Option<(u32, Cost)>,
    current: Option<Commit>,
    next: Option<Commit>,
    interrupted: bool,
    done: u32,
    assigned: u32,
    observed: Vec<ArcObservation>,
    nego: Option<Negotiation>,
    excluded: Vec<bool>,
    pending: Vec<Pending>,
    claims: Vec<Option<Claim>>,
    /// Per task, the award (announcer, round) last recorded: its repeated copies are ignored.
    award_seen: Vec<Option<(AgentId, u32)>>,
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
        let reading = if cfg.eq3_sorted { Eq3Reading::Sorted } else { Eq3Reading::AsWritten };
        let costs = UncertainCosts::from_graph(&graph, cfg.alpha_ppm, reading);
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
            toward: None,
            current: None,
            next: None,
            interrupted: false,
            done: 0,
            assigned: 0,
            observed: Vec::with_capacity(OBSERVED_CAPACITY),
            nego: None,
            excluded: vec![false; n],
            pending: Vec::with_capacity(n_agents as usize),
            claims: vec![None; n],
            award_seen: vec![None; n],
            resend: Vec::with_capacity(64),
            round: 0,
            updates: Vec::with_capacity(OBSERVED_CAPACITY),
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
    /// The agent holding a live claim on `task` as this agent knows it (not itself).
    pub fn claim_holder(&self, task: u32) -> Option<AgentId> {
        self.claims.get(task as usize).copied().flatten().map(|c| c.agent).filter(|&a| a != self.id)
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

    /// Where paths from the robot start: the vertex it stands on or drives to, and the length
    /// left before it is there (micrometres).
    fn origin(&self) -> (u32, Cost) {
        self.toward.unwrap_or((self.at, 0))
    }

    /// Path cost from where the robot is to `to`.
    fn dist_here(&mut self, to: u32) -> Cost {
        let (o, left) = self.origin();
        self.dist(o, to).saturating_add(left)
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

    fn plan_full(&self) -> bool {
        self.current.is_some() && self.next.is_some()
    }

    /// Where the current commitment ends (a vertex and the length left before the robot is
    /// there: nonzero only with an empty plan, mid-arc) and its remaining cost (seconds).
    fn commitment(&mut self) -> (u32, Cost, f64) {
        let (mut end, mut left) = self.origin();
        let mut cost = 0.0;
        for c in [self.current, self.next].into_iter().flatten() {
            let d = self.dist(end, c.task).saturating_add(left);
            cost += self.seconds(d);
            (end, left) = (c.task, 0);
        }
        (end, left, cost)
    }

    /// Eq. 4's capability term, seconds. Eq. 7's W_m counts the tasks assigned to us; for a task
    /// already among them it counts the others only, as every other agent's offer for it does
    /// (else taking a task would itself make our offer for it worse than the one that won it).
    fn capability_s(&self, task_in_plan: bool) -> f64 {
        let assigned = self.assigned - u32::from(task_in_plan && self.assigned > 0);
        let w = workload(self.done, assigned, self.cfg.w_min);
        weighted_capability_term(self.score, w, self.cfg.capability_weight_m / self.velocity)
    }

    /// Eq. 4 offer for `task`, seconds: capability term + psi_n (finish the commitment before
    /// it) + psi_n' (go on to it), from where the robot is. A task outside the plan is priced as
    /// the next task after the current one (it would replace a planned next task).
    pub fn offer_for(&mut self, task: u32) -> f64 {
        let cap = self.capability_s(self.in_plan(task));
        let (mut end, mut left) = self.origin();
        let mut cost = 0.0;
        for c in [self.current, self.next].into_iter().flatten() {
            let d = self.dist(end, c.task).saturating_add(left);
            cost += self.seconds(d);
            (end, left) = (c.task, 0);
            if c.task == task {
                return cap + cost;
            }
        }
        let (from, left, before) = match self.current {
            Some(c) => {
                let d = self.dist_here(c.task);
                (c.task, 0, self.seconds(d))
            }
            None => {
                let (o, left) = self.origin();
                (o, left, 0.0)
            }
        };
        let d = self.dist(from, task).saturating_add(left);
        cap + before + self.seconds(d)
    }

    /// Eq. 10 utility of `task` for this agent now, seconds.
    pub fn utility(&mut self, task: u32, now: SimTime) -> f64 {
        let (end, left, _) = self.commitment();
        let d = self.dist(end, task).saturating_add(left);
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
        let (end, left, _) = self.commitment();
        self.tree_from(end);
        for pass in 0..2 {
            let mut best: Option<(f64, u32)> = None;
            for v in 0..self.graph.vertex_count() as u32 {
                if self.excluded[v as usize]
                    || self.in_plan(v)
                    || (v == end && left == 0 && self.last_visit[v as usize].is_some())
                    || self.fwd.dist(v) == INF
                    || self.claim_blocks(v, now)
                {
                    continue;
                }
                let d = self.fwd.dist(v).saturating_add(left);
                let r = self.waiting_s(v, now) - self.cfg.utility_cost_weight * self.seconds(d);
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

    /// Send `body` now and `sends - 1` more times, `repeat_interval` apart, unless
    /// [`Saude::stop_repeating`] stops it first.
    fn send_times(&mut self, now: SimTime, to: Recipient, body: Body, sends: u8, out: &mut Outbox) {
        let msg = Message { sender: self.id, to, body };
        if sends > 1 {
            // A copy shares a completion's arcs: no allocation.
            self.resend.push(Resend {
                msg: msg.clone(),
                at: now + self.cfg.repeat_interval,
                left: sends - 1,
            });
        }
        out.messages.push(msg);
    }

    /// A repeated message got its answer (or no longer needs one): send it no more.
    fn stop_repeating(&mut self, answered: impl Fn(&Message) -> bool) {
        self.resend.retain(|r| !answered(&r.msg));
    }

    /// Fig. 6 D: pick the most rewarding task and announce it with our offer.
    fn select(&mut self, now: SimTime, out: &mut Outbox) {
        if self.nego.is_some() || self.plan_full() || self.pending.iter().any(|p| !p.in_plan) {
            return;
        }
        let Some(task) = self.best_task(now) else { return };
        let offer = self.offer_for(task);
        out.event(ProtocolEvent::NegotiationStarted { task });
        if self.n_agents <= 1 {
            out.event(ProtocolEvent::NegotiationDecided { task, outcome: Outcome::SelfAllocated });
            self.allocate(task, now, Won::Own { announced: false }, offer, out);
            return;
        }
        self.round = self.round.wrapping_add(1);
        let round = self.round;
        self.nego = Some(Negotiation { round, task, offer, deadline: now + self.cfg.window, best: None });
        let body = Body::TaskRequest { round, task, offer };
        self.send_times(now, Recipient::All, body, self.cfg.repeats, out);
    }

    /// Whether `task` can go into the plan now (a reply's award may replace a next task we chose
    /// ourselves).
    fn can_allocate(&self, task: u32, won: Won) -> bool {
        let replaceable = won == Won::Reply && self.next.is_some_and(|c| !c.promised);
        !self.in_plan(task) && (!self.plan_full() || replaceable)
    }

    /// Put `task` into the plan (current slot first, else next); `offer` is ours, seconds.
    fn allocate(&mut self, task: u32, now: SimTime, won: Won, offer: f64, out: &mut Outbox) {
        if !self.can_allocate(task, won) {
            return;
        }
        if self.plan_full() {
            self.assigned = self.assigned.saturating_sub(1); // the replaced next task
        }
        self.assigned += 1;
        self.excluded.fill(false);
        // Others record our claim on it (an award for it reached us after it left the plan).
        let promised = won.promised() || self.claims[task as usize].is_some_and(|c| c.agent == self.id);
        self.claims[task as usize] = None;
        out.event(ProtocolEvent::Allocated { task });
        if self.current.is_none() {
            let d = self.dist_here(task);
            let c = Commit { task, since: now, expected_s: self.seconds(d), offer_s: offer, promised };
            self.current = Some(c);
            self.set_goal(out);
        } else {
            let from = self.current.map_or(self.at, |c| c.task);
            let d = self.dist(from, task);
            let c = Commit { task, since: now, expected_s: self.seconds(d), offer_s: offer, promised };
            self.next = Some(c);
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
        self.current = match self.next.take() {
            Some(c) => {
                let d = self.dist_here(c.task);
                Some(Commit { since: now, expected_s: self.seconds(d), ..c })
            }
            None => None,
        };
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
        for i in 0..self.observed.len() {
            let o = self.observed[i];
            let Some(arc) = self.graph.arc_between(o.from, o.to) else { continue };
            let b = self.costs.observe(arc, o.length);
            self.set_arc_cost(arc, b.phi);
            self.updates.push(ArcUpdate { arc, a: b.a, b: b.b, last: b.last, phi: b.phi });
        }
        self.observed.clear();
    }

    /// The window closed: allocate to ourselves, or acknowledge the best replier; either way
    /// tell everyone who holds the task.
    fn decide(&mut self, now: SimTime, out: &mut Outbox) {
        let Some(n) = self.nego.take() else { return };
        let (round, task) = (n.round, n.task);
        self.stop_repeating(|m| matches!(m.body, Body::TaskRequest { round: r, .. } if r == round));
        let (winner, winner_offer) = n.best.map_or((self.id, n.offer), |(o, a)| (a, o));
        let award = Body::NotYou { round, task, winner, winner_offer };
        if winner == self.id {
            // One negotiation at a time keeps the plan as `select` found it: the task fits.
            let won = Won::Own { announced: self.cfg.notify_self_allocation };
            debug_assert!(self.can_allocate(task, won), "agent {} cannot take {task}", self.id);
            out.event(ProtocolEvent::NegotiationDecided { task, outcome: Outcome::SelfAllocated });
            if self.cfg.notify_self_allocation {
                self.send_times(now, Recipient::All, award, self.cfg.notice_repeats, out);
            }
            self.allocate(task, now, won, n.offer, out);
            return;
        }
        out.event(ProtocolEvent::NegotiationDecided { task, outcome: Outcome::Awarded { winner } });
        let ack = Body::Ack { round, task };
        self.send_times(now, Recipient::One(winner), ack, self.cfg.repeats, out);
        self.send_times(now, Recipient::All, award, self.cfg.notice_repeats, out);
        self.claims[task as usize] = Some(Claim { agent: winner, since: now, expected_s: winner_offer });
        self.excluded[task as usize] = true;
        self.select(now, out);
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
        // Nobody announces a task of its own plan: a holder announcing it has given it up.
        if self.claims[task as usize].is_some_and(|c| c.agent == from) {
            self.claims[task as usize] = None;
        }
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
        // One negotiation at a time: no reply while our own is open or another reply waits for
        // its award; a full plan may still answer when its next task is its own choice (the
        // announced task would replace it; nobody else relies on it) and not one we are
        // defending in another negotiation (winning that would promise it).
        let free = self.nego.is_none()
            && !self.pending.iter().any(|p| !p.in_plan)
            && self.next.is_none_or(|c| !c.promised && !self.pending.iter().any(|p| p.task == c.task));
        if !(in_plan || free || already) {
            return;
        }
        // A next task a waiting reply of ours would replace is neither defended (winning it
        // would promise it, and the award we wait for could then not be taken) nor given up
        // (the announcer may have given it up to us): we keep it until that reply is decided.
        if self.next.is_some_and(|c| c.task == task && !c.promised) && self.pending.iter().any(|p| !p.in_plan)
        {
            return;
        }
        let mine = self.offer_for(task);
        if in_plan && mine >= their {
            // Others record a promised task, or one our waiting offer defends (its award will
            // name us), as ours; the announcer would keep it silently and may replace it, and
            // then nothing voids their claim. Keep it: a duplicate the first completion ends.
            let promised =
                [self.current, self.next].into_iter().flatten().any(|c| c.task == task && c.promised);
            if promised || self.pending.iter().any(|p| p.in_plan && p.task == task) {
                return;
            }
            // The announcer is better placed for a task we hold: it will take it, so let it go
            // now instead of racing it there (a duplicate resolved before it costs a trip).
            out.event(ProtocolEvent::TakenOver { task, by: from });
            self.claims[task as usize] = Some(Claim { agent: from, since: now, expected_s: their });
            self.drop_task(task, now, out);
            return;
        }
        if mine < their {
            // Each copy of the announce gets its answer: that repeats a lost offer.
            out.send(self.id, Recipient::One(from), Body::Offer { round, task, offer: mine });
            // The offer changes as we move, and the announcer keeps the lowest it heard: the
            // reply records the lowest sent this round, the offer its award carries (or lower,
            // if that one was lost on the way).
            let kept = match self.pending.iter_mut().find(|p| p.announcer == from && p.round == round) {
                Some(p) => {
                    p.offer = p.offer.min(mine);
                    p.offer
                }
                None => {
                    let deadline = now + self.cfg.ack_timeout;
                    self.pending.push(Pending {
                        announcer: from,
                        round,
                        task,
                        offer: mine,
                        deadline,
                        in_plan,
                    });
                    mine
                }
            };
            // Defending a task we hold: crossing awards compare the offers their announcers kept.
            for c in [&mut self.current, &mut self.next].into_iter().flatten() {
                if c.task == task {
                    c.offer_s = kept;
                }
            }
        }
    }

    fn on_offer(&mut self, from: AgentId, round: u32, task: u32, offer: f64) {
        let Some(n) = &mut self.nego else { return };
        if n.round != round || n.task != task {
            return;
        }
        if n.best.is_none_or(|(o, a)| (offer, from) < (o, a)) {
            n.best = Some((offer, from));
        }
        self.stop_repeating(|m| matches!(m.body, Body::TaskRequest { round: r, .. } if r == round));
    }

    fn on_ack(&mut self, now: SimTime, from: AgentId, round: u32, task: u32, out: &mut Outbox) {
        let i = self.pending.iter().position(|p| p.announcer == from && p.round == round);
        if let Some(i) = i {
            let p = self.pending.swap_remove(i);
            if p.in_plan {
                self.claimed(task, now, p.offer);
            } else {
                debug_assert!(self.can_allocate(task, Won::Reply), "agent {} cannot take {task}", self.id);
                self.allocate(task, now, Won::Reply, p.offer, out);
            }
        }
    }

    /// Others record `task` as ours (the award of a negotiation we answered): promise it if it is
    /// in the plan, else hold their claim too, so that taking it again promises it.
    fn claimed(&mut self, task: u32, now: SimTime, offer: f64) {
        if self.in_plan(task) {
            self.promise(task);
        } else {
            self.claims[task as usize] = Some(Claim { agent: self.id, since: now, expected_s: offer });
        }
    }

    /// Everyone has heard that we hold `task`: never replace it (its claim would be orphaned).
    fn promise(&mut self, task: u32) {
        for c in [&mut self.current, &mut self.next].into_iter().flatten() {
            if c.task == task {
                c.promised = true;
            }
        }
    }

    fn on_task_complete(&mut self, now: SimTime, from: AgentId, tc: &TaskComplete, out: &mut Outbox) {
        let v = tc.task as usize;
        // The winner's completion answers our ack.
        self.stop_repeating(|m| {
            m.to == Recipient::One(from) && matches!(m.body, Body::Ack { task, .. } if task == tc.task)
        });
        if self.last_visit[v].is_none_or(|t| t < tc.visited_at) {
            self.last_visit[v] = Some(tc.visited_at);
        }
        for u in tc.arcs() {
            if (u.arc as usize) < self.graph.arc_count() && self.costs.belief(u.arc) != u.belief() {
                self.costs.adopt(u.arc, u.belief());
                self.set_arc_cost(u.arc, u.phi.max(1));
            }
        }
        // Whoever held it, a claim made before this visit is served.
        if self.claims[v].is_some_and(|c| c.agent == from || c.since < tc.visited_at) {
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

    /// The award of `from`'s negotiation `round`: `task` went to `winner` at `offer`.
    fn on_award(
        &mut self,
        now: SimTime,
        from: AgentId,
        (round, task): (u32, u32),
        (winner, offer): (AgentId, f64),
        out: &mut Outbox,
    ) {
        // Our award is its ack (or the ack's timeout), which settles our offer once: a later
        // copy of the broadcast could promise a task taken again since.
        if winner == self.id {
            return;
        }
        if self.award_seen[task as usize] == Some((from, round)) {
            return;
        }
        self.award_seen[task as usize] = Some((from, round));
        self.pending.retain(|p| !(p.announcer == from && p.round == round));
        self.claims[task as usize] = Some(Claim { agent: winner, since: now, expected_s: offer });
        let ours = [self.current, self.next].into_iter().flatten().find(|c| c.task == task);
        match ours {
            // Crossing awards: the better offer keeps the task.
            Some(c) if (c.offer_s, self.id) < (offer, winner) => {}
            Some(_) => {
                out.event(ProtocolEvent::DuplicateDetected { task, other: winner });
                self.drop_task(task, now, out);
            }
            None => self.select(now, out),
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
                // An agent announces only with no reply of its own waiting: it holds what we
                // acknowledged.
                self.stop_repeating(|m| m.to == Recipient::One(from) && matches!(m.body, Body::Ack { .. }));
                self.on_task_request(now, from, round, task, offer, out)
            }
            Body::Offer { round, task, offer } => self.on_offer(from, round, task, offer),
            Body::Ack { round, task } => self.on_ack(now, from, round, task, out),
            Body::NotYou { round, task, winner, winner_offer } => {
                self.on_award(now, from, (round, task), (winner, winner_offer), out)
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
                out.messages.push(r.msg.clone());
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
                if p.in_plan {
                    // A defence with no answer: its award may name us (a lost ack, Sect. 4.1).
                    self.claimed(p.task, now, p.offer);
                } else {
                    // Found ourselves better, heard nothing: the ack was lost (Sect. 4.1). While
                    // this reply waited we took nothing else, so the task still fits.
                    debug_assert!(
                        self.can_allocate(p.task, Won::Reply),
                        "agent {} cannot take {}",
                        self.id,
                        p.task
                    );
                    out.event(ProtocolEvent::SelfAllocatedAfterLostAck {
                        task: p.task,
                        announcer: p.announcer,
                    });
                    self.allocate(p.task, now, Won::Reply, p.offer, out);
                }
                continue;
            }
            i += 1;
        }
        self.select(now, out);
    }

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.at = vertex;
        self.toward = None;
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
        // Every arc observed since the task started, in one allocation (a visit is an event).
        let tc = TaskComplete {
            task: cur.task,
            visited_at: now,
            waiting_s: waited.min(self.cfg.never_visited_s),
            arcs: self.updates.as_slice().into(),
        };
        self.send_times(now, Recipient::All, Body::TaskComplete(tc), self.cfg.notice_repeats, out);
        self.advance_plan(now, out);
        self.select(now, out);
    }

    fn on_arc_observed(&mut self, arc: ArcObservation) {
        // Every arc since the task started is kept (the completion carries them all); past the
        // initial capacity the buffer grows once and keeps its size.
        self.observed.push(arc);
        // The arc being driven is over: reached (the next `on_position` says so) or blocked.
        if self.at == arc.from && self.toward.is_some_and(|(far, _)| far == arc.to) {
            self.toward = None;
        }
    }

    fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
        self.toward = pos.toward.filter(|&(far, _)| far != pos.last);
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
