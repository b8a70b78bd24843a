//! The sequential single-item auction core shared by DTAS and DTAP (docs/baselines.md),
//! with the two bid rules.
//!
//! Choices and deviations (see docs/baselines.md):
//! - The blocking `choose` loop of the reference becomes a state (`Choosing`) advanced by
//!   `on_tick`; if the robot reaches its next target before `next_next` is chosen, it waits
//!   there until the choice is made.
//! - Task requests and bids are broadcast (the reference publishes every message on one shared
//!   topic), so every robot keeps the same bid table.
//! - Bids are never cleared, as in the reference: the table is the team's standing partition.
//! - Path costs and bids are in the `.graph` file's own cost units, as in the reference (DTAS:
//!   greedy tour cost; DTAP: cost to the centre times (|tasks| + 1)); hops are counts.

use scenario::time::{SimDuration, SimTime};

use crate::baseline::BaselineCore;
use crate::graph::CsrGraph;
use crate::idleness::Gii;
use crate::message::{AgentId, ArcObservation, Body, Message, Outbox, Position, Recipient};
use crate::strategy::Strategy;

/// Which bid rule the auction uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BidRule {
    /// DTAS: cost of the greedy tour through my tasks plus the new one.
    Tour,
    /// DTAP: cost to my partition's centre, times (|tasks| + 1).
    Partition,
}

/// SSI parameters (profile "default").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsiConfig {
    pub timeout: SimDuration,
    pub theta_idl: f64,
    pub theta_hop: f64,
    pub hysteresis: f64,
    pub goal_resends: u32,
}

impl Default for SsiConfig {
    fn default() -> Self {
        SsiConfig {
            timeout: SimDuration::from_secs(3),
            theta_idl: 1.0,
            theta_hop: -2.0,
            hysteresis: 0.0,
            goal_resends: 3,
        }
    }
}

crate::params!(SsiConfig {
    timeout: "s", "longest wait for bids after a task request";
    theta_idl: "1/s", "weight of the vertex idleness in the utility";
    theta_hop: "", "weight of the hop count (times the vertex count) in the utility";
    hysteresis: "", "a bid must beat the standing one by this fraction";
    goal_resends: "", "times an aborted or interfered goal is sent again before a new vertex is chosen";
});

#[derive(Clone, Copy, Debug)]
struct Choosing {
    from: u32,
    candidate: u32,
    deadline: SimTime,
}

#[derive(Clone, Debug)]
pub struct Ssi {
    core: BaselineCore,
    rule: BidRule,
    cfg: SsiConfig,
    graph: CsrGraph,
    gii: Gii,
    bids: Vec<(f64, Option<AgentId>)>,
    /// The reference's `tasks`: the vertices whose bid I held at the last update. A forced
    /// bid joins at the next update (an incoming bid or request, or winning the auction).
    tasks: Vec<bool>,
    /// DTAP: |tasks| at the last update (the reference's nactivetasks; DTAS never updates it).
    active_tasks: usize,
    /// DTAP: the partition centre, recomputed when the task set changes.
    center: u32,
    current: u32,
    next: Option<u32>,
    next_next: Option<u32>,
    choosing: Option<Choosing>,
    excluded: Vec<bool>,
    scratch: Vec<u32>,
    /// The first choice is the reference's first goal complete (it reports the start vertex).
    first_vertex: bool,
    /// A replacement for a failed `next` is being chosen: the goal is withheld meanwhile.
    replacing: bool,
}

impl Ssi {
    pub fn new(id: AgentId, graph: CsrGraph, start: u32, rule: BidRule, cfg: SsiConfig) -> Self {
        let n = graph.vertex_count();
        Ssi {
            core: BaselineCore::new(id, &graph, start, cfg.goal_resends),
            rule,
            cfg,
            gii: Gii::new(n, 2.0 * n as f64, SimTime::ZERO),
            bids: vec![(f64::INFINITY, None); n],
            tasks: vec![false; n],
            active_tasks: 0,
            center: start,
            current: start,
            next: None,
            next_next: None,
            choosing: None,
            excluded: vec![false; n],
            scratch: Vec::with_capacity(n),
            first_vertex: true,
            replacing: false,
            graph,
        }
    }

    fn n(&self) -> usize {
        self.graph.vertex_count()
    }

    /// `U(c, v) = theta_idl * GII[v] + theta_hop * hops(c, v) * N`.
    pub fn utility(&self, c: u32, v: u32) -> f64 {
        let hops = self.core.pairs.hops(c, v);
        if hops == u32::MAX {
            return f64::NEG_INFINITY;
        }
        self.cfg.theta_idl * self.gii.get(v) + self.cfg.theta_hop * hops as f64 * self.n() as f64
    }

    /// Path cost in the `.graph` file's units.
    fn path(&self, a: u32, b: u32) -> f64 {
        self.graph.in_file_units(self.core.pairs.cost(a, b))
    }

    /// The standing bid on `v` (value, holder).
    pub fn standing_bid(&self, v: u32) -> (f64, Option<AgentId>) {
        self.bids[v as usize]
    }

    /// The vertices in this robot's task set.
    pub fn tasks(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.n() as u32).filter(|&v| self.tasks[v as usize])
    }

    /// DTAP's partition centre.
    pub fn center(&self) -> u32 {
        self.center
    }

    /// The reference's update_tasks: tasks = the vertices I hold the bid of; DTAP also counts
    /// them and recomputes its centre when the set changed.
    fn update_tasks(&mut self) {
        let mut changed = false;
        let mut count = 0;
        for (t, b) in self.tasks.iter_mut().zip(&self.bids) {
            let mine = b.1 == Some(self.core.id);
            changed |= *t != mine;
            *t = mine;
            count += mine as usize;
        }
        if self.rule == BidRule::Partition {
            self.active_tasks = count;
            if changed {
                self.center = self.compute_center();
            }
        }
    }

    /// The vertex of {current} u tasks with the least summed path cost to the tasks (ties:
    /// current, then the lowest index). The reference's loop also skips the previous centre
    /// unless it is the current vertex; baselines.md leaves that out, and so do we.
    fn compute_center(&self) -> u32 {
        let sum = |x: u32| self.tasks().map(|t| self.path(x, t)).sum::<f64>();
        let mut best = (sum(self.current), self.current);
        for x in self.tasks() {
            let s = sum(x);
            if s < best.0 {
                best = (s, x);
            }
        }
        best.1
    }

    /// The robot's bid for `v` (lower is better), from its task set as of the last update.
    pub fn bid(&mut self, v: u32) -> f64 {
        if Some(v) == self.next || Some(v) == self.next_next {
            return 0.0;
        }
        match self.rule {
            BidRule::Partition => self.path(v, self.center) * (self.tasks().count() + 1) as f64,
            BidRule::Tour => self.tour_bid(v),
        }
    }

    /// DTAS: the greedy tour from the current vertex through tasks u {v} and back. With a next
    /// target the tour's first leg is current -> next and next leaves the set; without one it
    /// starts at the best-utility member. Then always the best-utility remaining member.
    fn tour_bid(&mut self, v: u32) -> f64 {
        let mut set = std::mem::take(&mut self.scratch);
        set.clear();
        set.extend(self.tasks());
        if !set.contains(&v) {
            set.push(v);
        }
        let first = match self.next {
            Some(n) => {
                set.retain(|&t| t != n);
                n
            }
            None => {
                let i = argmax(&set, |t| self.utility(self.current, t)).expect("v is in the set");
                set.swap_remove(i)
            }
        };
        let mut cost = self.path(self.current, first);
        let mut c = first;
        while let Some(i) = argmax(&set, |t| self.utility(c, t)) {
            let n = set.swap_remove(i);
            cost += self.path(c, n);
            c = n;
        }
        cost += self.path(c, self.current);
        self.scratch = set;
        cost
    }

    /// update(m, b, r) of the reference: lowest bid wins (ties: the later report); then the
    /// task set follows the table.
    fn update(&mut self, m: u32, b: f64, r: AgentId) {
        if self.bids[m as usize].0 >= (1.0 + self.cfg.hysteresis) * b {
            self.bids[m as usize] = (b, Some(r));
        }
        self.update_tasks();
    }

    /// choose(from): exclude {current, from} (and `avoid`), then auction candidates in
    /// utility order.
    fn begin_choose(&mut self, from: u32, avoid: Option<u32>, now: SimTime, out: &mut Outbox) {
        self.gii.advance(now);
        self.gii.set(self.current, 0.0);
        self.excluded.fill(false);
        self.excluded[self.current as usize] = true;
        self.excluded[from as usize] = true;
        if let Some(a) = avoid {
            self.excluded[a as usize] = true;
        }
        self.choosing = Some(Choosing { from, candidate: from, deadline: now });
        self.request_next_candidate(now, out);
    }

    fn request_next_candidate(&mut self, now: SimTime, out: &mut Outbox) {
        let Some(ch) = self.choosing else { return };
        let c = ch.from;
        if self.excluded.iter().all(|&e| e) {
            // The reference's reset keeps only the current vertex out.
            self.excluded.fill(false);
            self.excluded[self.current as usize] = true;
        }
        let mut best: Option<(f64, u32)> = None;
        for v in 0..self.n() as u32 {
            if !self.excluded[v as usize] {
                let u = self.utility(c, v);
                if best.is_none_or(|(b, _)| u > b) {
                    best = Some((u, v));
                }
            }
        }
        let Some((_, m)) = best else {
            self.choosing = None;
            return;
        };
        self.excluded[m as usize] = true;
        let b = self.bid(m);
        // The announcer forces its own bid, whatever stood; its task set follows at the next
        // update.
        self.bids[m as usize] = (b, Some(self.core.id));
        out.send(self.core.id, Recipient::All, Body::BidRequest { task: m, bid: b });
        let active = match self.rule {
            BidRule::Tour => 0, // never updated for DTAS in the reference: the wait is always 1 s
            BidRule::Partition => self.active_tasks,
        };
        let wait = self.cfg.timeout.as_secs_f64().min(1.0 + 0.1 * active as f64);
        self.choosing =
            Some(Choosing { from: c, candidate: m, deadline: now + SimDuration::from_secs_f64(wait) });
    }

    fn finish_choose(&mut self, m: u32, now: SimTime, out: &mut Outbox) {
        self.choosing = None;
        if self.replacing {
            self.replacing = false;
            self.next = Some(m);
            out.go(self.next);
            if self.next_next.is_none() {
                self.begin_choose(m, None, now, out);
            }
        } else if self.next.is_none() {
            self.next = Some(m);
            if std::mem::take(&mut self.first_vertex) {
                // The reference's first goal complete reports the start vertex and broadcasts.
                out.send(self.core.id, Recipient::All, Body::TargetReached { vertex: self.current });
                out.send(self.core.id, Recipient::All, Body::Idleness(self.gii.to_message(self.next, false)));
            } else {
                // We reached the target before this choice was made (the reference's blocking
                // choice makes the goal complete wait for it): finish the goal complete's part
                // that needed the new next.
                self.gii.advance(now);
                self.gii.set(m, 0.0);
            }
            out.go(self.next);
            self.begin_choose(m, None, now, out);
        } else {
            self.next_next = Some(m);
        }
    }

    fn greedy_override(&self, c: u32, m: u32) -> bool {
        let (mean, std) = self.gii.mean_std();
        self.core.pairs.hops(c, m) <= 1
            && self.gii.get(m) > mean + 2.0 * std
            && self.bids[m as usize].0 != 0.0
    }

    /// The resends are used up: auction a replacement for `next` from the current vertex,
    /// goal withheld, `next_next` kept (the reference's onGoalNotComplete). The reference takes
    /// a random neighbour when the choice repeats the failed goal; we leave the failed goal out
    /// of the first round instead, which needs no random draw.
    fn goal_not_complete(&mut self, now: SimTime, out: &mut Outbox) {
        self.replacing = true;
        out.go(None);
        let failed = self.next;
        self.begin_choose(self.current, failed, now, out);
    }
}

fn argmax(set: &[u32], f: impl Fn(u32) -> f64) -> Option<usize> {
    let mut best: Option<(f64, u32, usize)> = None;
    for (i, &t) in set.iter().enumerate() {
        let u = f(t);
        if best.is_none_or(|(b, bt, _)| u > b || (u == b && t < bt)) {
            best = Some((u, t, i));
        }
    }
    best.map(|(.., i)| i)
}

impl Strategy for Ssi {
    fn start(&mut self, now: SimTime, out: &mut Outbox) {
        self.gii = Gii::new(self.n(), 2.0 * self.n() as f64, now);
        self.begin_choose(self.current, None, now, out);
    }

    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if msg.sender == self.core.id {
            return;
        }
        let j = msg.sender;
        match msg.body {
            Body::BidRequest { task, bid } if (task as usize) < self.n() => {
                self.update(task, bid, j);
                let mine = self.bid(task);
                self.update(task, mine, self.core.id);
                if self.bids[task as usize].1 == Some(self.core.id) {
                    out.send(
                        self.core.id,
                        Recipient::All,
                        Body::Bid { task, bid: self.bids[task as usize].0 },
                    );
                }
            }
            Body::Bid { task, bid } if (task as usize) < self.n() => self.update(task, bid, j),
            Body::Idleness(ref m) => self.gii.merge(now, m),
            // TARGET_REACHED is for the monitor: the reference's SSI agents ignore it.
            _ => {}
        }
    }

    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        let Some(ch) = self.choosing else { return };
        if now < ch.deadline {
            return;
        }
        let m = ch.candidate;
        if self.bids[m as usize].1 == Some(self.core.id) {
            self.update_tasks();
            self.finish_choose(m, now, out);
        } else if self.greedy_override(ch.from, m) {
            // Taken without joining the task set, as in the reference.
            self.finish_choose(m, now, out);
        } else {
            self.request_next_candidate(now, out);
        }
    }

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.core.at = vertex;
        if Some(vertex) != self.next || self.replacing {
            return;
        }
        // The reference zeroes the previous current vertex here; the one just reached is
        // zeroed when the next choice starts, after the broadcast.
        self.gii.advance(now);
        self.gii.set(self.current, 0.0);
        self.current = vertex;
        self.next = self.next_next.take();
        if let Some(n) = self.next {
            self.gii.set(n, 0.0);
        }
        self.core.goal_reached();
        out.send(self.core.id, Recipient::All, Body::TargetReached { vertex });
        out.send(self.core.id, Recipient::All, Body::Idleness(self.gii.to_message(self.next, false)));
        out.go(self.next);
        if let Some(n) = self.next
            && self.choosing.is_none()
        {
            self.begin_choose(n, None, now, out);
        }
    }

    fn on_arc_observed(&mut self, _arc: ArcObservation) {}

    fn on_position(&mut self, pos: Position) {
        self.core.on_position(pos);
    }

    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        // Nothing to resend while no goal is out (none chosen yet, or a replacement is).
        if self.next.is_none() || self.replacing {
            return;
        }
        if !self.core.resend_interrupted(self.next, out) {
            self.goal_not_complete(now, out);
        }
    }

    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        if self.core.interfered(self.next.is_some() && !self.replacing, out) {
            self.goal_not_complete(now, out);
        }
    }

    fn goal(&self) -> Option<u32> {
        if self.replacing { None } else { self.next }
    }

    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.core.next_hop(from, goal)
    }

    fn position(&self) -> u32 {
        self.core.at
    }

    fn name(&self) -> &'static str {
        match self.rule {
            BidRule::Tour => "dtas",
            BidRule::Partition => "dtap",
        }
    }
}
