//! The sequential single-item auction core shared by DTAS and DTAP (shared/docs/baselines.md),
//! with the two bid rules.
//!
//! Choices/deviations (see the README):
//! - The blocking `choose` loop of the reference becomes a state (`Choosing`) advanced by
//!   `on_tick`; if the robot reaches its next target before `next_next` is chosen, it waits
//!   there until the choice is made.
//! - Task requests and bids are broadcast (the reference publishes every message on one shared
//!   topic), so every robot keeps the same bid table.
//! - When any robot reports TARGET_REACHED for v, the bid on v is reset (value +inf, no robot),
//!   so `tasks` holds only targets still to be served.
//! - Path costs are metres; bids are metres (DTAS: greedy tour length; DTAP: distance to the
//!   centre times (|tasks| + 1)).

use scenario::time::{SimDuration, SimTime};

use crate::dtag::{INTERFERENCE_WAIT, TooManyVertices};
use crate::graph::{CsrGraph, INF, cost_to_metres};
use crate::idleness::Gii;
use crate::message::{AgentId, ArcObservation, Body, MAX_VERTICES, Message, Outbox, Position, Recipient};
use crate::paths::PairTable;
use crate::strategy::Strategy;

/// Which bid rule the auction uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BidRule {
    /// DTAS: cost of the greedy tour through my tasks plus the new one.
    Tour,
    /// DTAP: distance to my partition's centre, times (|tasks| + 1).
    Partition,
}

/// SSI parameters (profile "default").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsiConfig {
    pub timeout: SimDuration,
    pub theta_idl: f64,
    pub theta_hop: f64,
    pub hysteresis: f64,
}

impl Default for SsiConfig {
    fn default() -> Self {
        SsiConfig { timeout: SimDuration::from_secs(3), theta_idl: 1.0, theta_hop: -2.0, hysteresis: 0.0 }
    }
}

crate::params!(SsiConfig {
    timeout: "s", "longest wait for bids after a task request";
    theta_idl: "", "weight of the vertex idleness in the utility";
    theta_hop: "", "weight of the hop count (times the vertex count) in the utility";
    hysteresis: "", "a bid must beat the standing one by this fraction";
});

#[derive(Clone, Copy, Debug)]
struct Choosing {
    from: u32,
    candidate: u32,
    deadline: SimTime,
}

#[derive(Clone, Debug)]
pub struct Ssi {
    id: AgentId,
    rule: BidRule,
    cfg: SsiConfig,
    graph: CsrGraph,
    pairs: PairTable,
    gii: Gii,
    bids: Vec<(f64, Option<AgentId>)>,
    current: u32,
    next: Option<u32>,
    next_next: Option<u32>,
    choosing: Option<Choosing>,
    excluded: Vec<bool>,
    scratch: Vec<u32>,
    at: u32,
    /// Waiting after an interference until this time (goal withheld).
    paused_until: Option<SimTime>,
}

impl Ssi {
    pub fn new(
        id: AgentId,
        graph: CsrGraph,
        start: u32,
        rule: BidRule,
        cfg: SsiConfig,
    ) -> Result<Self, TooManyVertices> {
        let n = graph.vertex_count();
        if n > MAX_VERTICES {
            return Err(TooManyVertices { vertices: n });
        }
        Ok(Ssi {
            id,
            rule,
            cfg,
            pairs: PairTable::full(&graph),
            gii: Gii::new(n, 2.0 * n as f64, SimTime::ZERO),
            bids: vec![(f64::INFINITY, None); n],
            current: start,
            next: None,
            next_next: None,
            choosing: None,
            excluded: vec![false; n],
            scratch: Vec::with_capacity(n),
            at: start,
            paused_until: None,
            graph,
        })
    }

    fn n(&self) -> usize {
        self.graph.vertex_count()
    }

    fn utility(&self, c: u32, v: u32) -> f64 {
        let hops = self.pairs.hops(c, v);
        if hops == u32::MAX {
            return f64::NEG_INFINITY;
        }
        self.cfg.theta_idl * self.gii.get(v) + self.cfg.theta_hop * hops as f64 * self.n() as f64
    }

    fn path_m(&self, a: u32, b: u32) -> f64 {
        let c = self.pairs.cost(a, b);
        if c == INF { f64::INFINITY } else { cost_to_metres(c) }
    }

    fn my_tasks(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.n() as u32).filter(|&v| self.bids[v as usize].1 == Some(self.id))
    }

    fn active_tasks(&self) -> usize {
        match self.rule {
            BidRule::Tour => 0, // never updated for DTAS in the reference: the wait is always 1 s
            BidRule::Partition => self.my_tasks().count(),
        }
    }

    /// DTAP centre: the vertex of {current} u tasks minimising the summed path cost to the tasks.
    fn center(&self) -> u32 {
        let mut best = (f64::INFINITY, self.current);
        for x in std::iter::once(self.current).chain(self.my_tasks()) {
            let s: f64 = self.my_tasks().map(|t| self.path_m(x, t)).sum();
            if s < best.0 {
                best = (s, x);
            }
        }
        best.1
    }

    /// The robot's bid for `v` (lower is better).
    pub fn bid(&mut self, v: u32) -> f64 {
        if Some(v) == self.next || Some(v) == self.next_next {
            return 0.0;
        }
        match self.rule {
            BidRule::Partition => self.path_m(v, self.center()) * (self.my_tasks().count() + 1) as f64,
            BidRule::Tour => {
                let mut set = std::mem::take(&mut self.scratch);
                set.clear();
                set.extend((0..self.n() as u32).filter(|&t| self.bids[t as usize].1 == Some(self.id)));
                if !set.contains(&v) {
                    set.push(v);
                }
                let mut c = match self.next {
                    Some(n) => n,
                    None => {
                        let i = argmax(&set, |t| self.utility(self.current, t)).expect("non-empty");
                        set.swap_remove(i)
                    }
                };
                let mut cost = 0.0;
                while let Some(i) = argmax(&set, |t| self.utility(c, t)) {
                    let n = set.swap_remove(i);
                    cost += self.path_m(c, n);
                    c = n;
                }
                cost += self.path_m(c, self.current);
                self.scratch = set;
                cost
            }
        }
    }

    /// update(m, b, r) of the reference: lowest bid wins (ties: the later report).
    fn update(&mut self, m: u32, b: f64, r: AgentId) {
        if self.bids[m as usize].0 >= (1.0 + self.cfg.hysteresis) * b {
            self.bids[m as usize] = (b, Some(r));
        }
    }

    fn begin_choose(&mut self, from: u32, now: SimTime, out: &mut Outbox) {
        self.gii.advance(now);
        self.gii.set(self.current, 0.0);
        self.excluded.fill(false);
        self.excluded[self.current as usize] = true;
        self.excluded[from as usize] = true;
        self.choosing = Some(Choosing { from, candidate: from, deadline: now });
        self.request_next_candidate(now, out);
    }

    fn request_next_candidate(&mut self, now: SimTime, out: &mut Outbox) {
        let Some(ch) = self.choosing else { return };
        let c = ch.from;
        if self.excluded.iter().all(|&e| e) {
            self.excluded.fill(false);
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
        self.bids[m as usize] = (b, Some(self.id));
        out.send(self.id, Recipient::All, Body::BidRequest { task: m, bid: b });
        let wait = self.cfg.timeout.as_secs_f64().min(1.0 + 0.1 * self.active_tasks() as f64);
        self.choosing =
            Some(Choosing { from: c, candidate: m, deadline: now + SimDuration::from_secs_f64(wait) });
    }

    fn finish_choose(&mut self, m: u32, out: &mut Outbox, now: SimTime) {
        self.choosing = None;
        if self.next.is_none() {
            self.next = Some(m);
            out.go(self.next);
            self.begin_choose(m, now, out);
        } else {
            self.next_next = Some(m);
        }
    }

    fn greedy_override(&self, c: u32, m: u32) -> bool {
        let (mean, std) = self.gii.mean_std();
        self.pairs.hops(c, m) <= 1 && self.gii.get(m) > mean + 2.0 * std && self.bids[m as usize].0 != 0.0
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
        self.begin_choose(self.current, now, out);
    }

    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox) {
        if msg.sender == self.id {
            return;
        }
        let j = msg.sender;
        match msg.body {
            Body::BidRequest { task, bid } => {
                self.update(task, bid, j);
                let mine = self.bid(task);
                self.update(task, mine, self.id);
                if self.bids[task as usize].1 == Some(self.id) {
                    out.send(self.id, Recipient::All, Body::Bid { task, bid: self.bids[task as usize].0 });
                }
            }
            Body::Bid { task, bid } => self.update(task, bid, j),
            Body::TargetReached { vertex } => {
                self.bids[vertex as usize] = (f64::INFINITY, None);
            }
            Body::Idleness(m) => self.gii.merge(now, &m),
            _ => {}
        }
    }

    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        if self.paused_until.is_some_and(|t| t <= now) {
            self.paused_until = None;
            out.go(self.next);
        }
        let Some(ch) = self.choosing else { return };
        if now < ch.deadline {
            return;
        }
        let m = ch.candidate;
        if self.bids[m as usize].1 == Some(self.id) || self.greedy_override(ch.from, m) {
            self.finish_choose(m, out, now);
        } else {
            self.request_next_candidate(now, out);
        }
    }

    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.at = vertex;
        if Some(vertex) != self.next {
            return;
        }
        self.current = vertex;
        self.next = self.next_next.take();
        self.gii.advance(now);
        self.gii.set(vertex, 0.0);
        if let Some(n) = self.next {
            self.gii.set(n, 0.0);
        }
        self.bids[vertex as usize] = (f64::INFINITY, None);
        out.send(self.id, Recipient::All, Body::TargetReached { vertex });
        out.send(self.id, Recipient::All, Body::Idleness(self.gii.to_message(self.next.unwrap_or(vertex))));
        out.go(self.next);
        if let Some(n) = self.next
            && self.choosing.is_none()
        {
            self.begin_choose(n, now, out);
        }
    }

    fn on_arc_observed(&mut self, _arc: ArcObservation) {}

    fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
    }

    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        // Give up the unreachable target and choose again from where we are.
        if let Some(n) = self.next.take() {
            self.bids[n as usize] = (f64::INFINITY, None);
        }
        self.next_next = None;
        self.current = self.at;
        out.go(None);
        self.begin_choose(self.current, now, out);
    }

    fn goal(&self) -> Option<u32> {
        if self.paused_until.is_some() {
            return None;
        }
        self.next
    }

    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        out.send(self.id, Recipient::All, Body::Interference);
        self.paused_until = Some(now + INTERFERENCE_WAIT);
        out.go(None);
    }

    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }

    fn position(&self) -> u32 {
        self.at
    }

    fn name(&self) -> &'static str {
        match self.rule {
            BidRule::Tour => "dtas",
            BidRule::Partition => "dtap",
        }
    }
}
