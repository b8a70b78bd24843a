//! The common interface of all allocation strategies, driven by the agent process or by the
//! in-process simulation: a clock value and an input in, messages, a goal and events out.

use scenario::time::SimTime;

use crate::message::{AgentId, ArcObservation, Message, Outbox, Position};

/// A pure, message-driven allocation strategy for one agent.
///
/// Callers clear the [`Outbox`] between calls if they want per-call output (the strategies only
/// append). `on_tick` must be called regularly (e.g. at the control rate): it runs timeouts and
/// retransmissions.
pub trait Strategy {
    /// The run starts; the agent stands at its start vertex.
    fn start(&mut self, now: SimTime, out: &mut Outbox);
    fn on_message(&mut self, now: SimTime, msg: &Message, out: &mut Outbox);
    fn on_tick(&mut self, now: SimTime, out: &mut Outbox);
    /// The agent reached `vertex`, its current goal.
    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox);
    /// Navigation measured an arc while driving, or found it blocked. It does not move the
    /// agent: position comes from [`Strategy::on_position`] alone (a blocked arc's far end was
    /// never reached).
    fn on_arc_observed(&mut self, arc: ArcObservation);
    /// Where the robot is now; called whenever it changes (at least on every vertex reached,
    /// and at the control rate while driving).
    fn on_position(&mut self, pos: Position);
    /// The current goal is unreachable or the agent is blocked.
    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox);
    /// The body found a robot with a lower id within the interference distance
    /// ([`crate::interference`]): it stops the robot for the pause and then resumes the goal,
    /// for every method. The baselines send their type-12 report from here (and count the
    /// resume as a goal resend); SAUDE ignores it (default).
    fn on_interference(&mut self, _now: SimTime, _out: &mut Outbox) {}
    /// Agent `peer` left the team (its process crashed, or a partition cut it off: the world
    /// stopped its robot). SAUDE voids its claims; the baselines, whose peers hold no claims
    /// (DTAG, SSI re-auction on their own timers), ignore it (default).
    fn on_peer_gone(&mut self, _now: SimTime, _peer: AgentId, _out: &mut Outbox) {}
    /// The vertex the agent is driving to.
    fn goal(&self) -> Option<u32>;
    /// Next vertex on the way from `from` to `goal`, by this strategy's own arc costs. Always
    /// answered for the current `goal()`; SAUDE answers None for other goals (it keeps one
    /// reverse shortest-path tree, rooted at its goal), the baselines answer for any pair.
    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32>;
    /// The last vertex the agent reached (or its start vertex), from [`Strategy::on_position`].
    fn position(&self) -> u32;
    /// Method name ("saude", "dtag", "dtap", "dtas").
    fn name(&self) -> &'static str;
}
