//! What every step of a latency round acts through: who this agent is, its output ports, its
//! counters, and the buffers reused from message to message (a round allocates nothing for
//! its messages).

use allocation::message::Body;
use allocation::{Message, Outbox, Recipient};
use bus::faults::FaultInjector;
use bus::wire::{self, AgentSet, Coordination, HARNESS, TickDone};
use bus::{BusNode, Publisher, WakeHint, Wakers};
use scenario::time::SimTime;

use super::super::records::AgentLatencyRecords;
use agents::wire_map;

/// Sender id of the bench's in-process set-up messages (no agent has it).
pub(super) const SETUP_SENDER: u32 = u32::MAX - 1;

/// Which SAUDE output of a step belongs to the measured negotiation.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Filter {
    /// The announcer's first announce only.
    Announce,
    /// A responder's offer.
    Reply,
    /// The announcer's ack and "not you"s.
    Decision,
    /// The winner's task complete.
    Complete,
}

/// The ports, ids, counters and buffers of one latency agent, shared by all its rounds.
pub(super) struct RoundContext {
    pub me: u32,
    /// Team size.
    pub agents: u32,
    /// Every team mate (not this agent).
    pub others: AgentSet,
    pub team_mask: AgentSet,
    /// Spin mode: receivers poll, so agents do not notify each other.
    pub spin: bool,
    pub bus: BusNode,
    pub done_out: Publisher<TickDone>,
    pub coord_out: Publisher<Coordination>,
    pub wakers: Wakers,
    pub injector: FaultInjector,
    pub records: AgentLatencyRecords,
    /// SAUDE's output of the step being handled.
    pub out: Outbox,
    /// The message being handled, mapped in place (see `wire_map::from_wire_into`).
    pub received: Message,
    /// The wire message being sent, built in place (see `wire_map::coordination_into`).
    pub wire: Coordination,
    /// Whom the messages of the last batch reached, in order, with their lanes.
    pub wake: Vec<(AgentSet, WakeHint)>,
}

impl RoundContext {
    /// Send the messages of `out` that `filter` keeps (round-tagged), record whom to wake in
    /// `wake`, count the rest as suppressed. Returns how many were sent.
    pub fn flush(&mut self, round: u32, now: SimTime, filter: Filter) -> Result<usize, String> {
        self.wake.clear();
        let mut sent = 0;
        let mut announced = false;
        for msg in &self.out.messages {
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
                self.records.suppressed += 1;
                continue;
            }
            let receivers = match msg.to {
                Recipient::All => self.others,
                Recipient::One(j) => wire::agent_bit(j) & self.team_mask,
            };
            if !wire_map::coordination_into(msg, &mut self.wire) {
                self.records.suppressed += 1;
                continue;
            }
            tag_round(&mut self.wire, round);
            if matches!(self.wire, Coordination::Offer { .. }) {
                self.records.offers_sent += 1;
            }
            let report = self
                .coord_out
                .send_with_faults(&mut self.injector, &self.wire, receivers, now, monotonic_sim())
                .map_err(|e| e.to_string())?;
            self.wake.push((report.delivered_to, report.hint));
            sent += 1;
        }
        self.out.clear();
        Ok(sent)
    }

    /// "No offer" for round `round` to `announcer` (a heartbeat carrying the round), added to
    /// the batch's wake-ups.
    pub fn no_offer(&mut self, announcer: u32, round: u32) -> Result<(), String> {
        let report = self
            .coord_out
            .send_with_faults(
                &mut self.injector,
                &Coordination::Heartbeat { tick: round as u64 },
                wire::agent_bit(announcer),
                monotonic_sim(),
                monotonic_sim(),
            )
            .map_err(|e| e.to_string())?;
        self.wake.push((report.delivered_to, report.hint));
        Ok(())
    }

    /// Wake the receivers of the batch once each, in the order of the batch's messages, with
    /// the lanes of the whole batch as the hint (an agent woken for an earlier message also
    /// learns of the later ones).
    pub fn wake_all(&mut self) -> Result<(), String> {
        if self.spin {
            return Ok(());
        }
        let hint = self.wake.iter().fold(WakeHint::NONE, |h, &(_, lanes)| h.union(lanes));
        let mut woken = AgentSet::EMPTY;
        for &(mask, _) in &self.wake {
            let fresh = mask.without(woken);
            if !fresh.is_empty() {
                self.wakers.wake_agents(&self.bus, fresh, hint).map_err(|e| e.to_string())?;
            }
            woken |= fresh;
        }
        Ok(())
    }

    /// "Tick done" to the harness, which is woken for it.
    pub fn report(&mut self, tick: u64) -> Result<(), String> {
        let now = monotonic_sim();
        self.done_out
            .send(&TickDone { agent: self.me, tick }, AgentSet::EMPTY, now, now)
            .map_err(|e| e.to_string())?;
        self.wakers.wake(&self.bus, HARNESS).map_err(|e| e.to_string())
    }
}

/// CLOCK_MONOTONIC as sim time (microseconds): the SAUDE clock of a latency agent.
pub(super) fn monotonic_sim() -> SimTime {
    SimTime(super::super::records::monotonic_ns() / 1000)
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
pub(super) fn of_round(c: &Coordination, round: u32) -> bool {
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
pub(super) fn untag_round(body: &mut Body) {
    match body {
        Body::TaskRequest { round, .. }
        | Body::Offer { round, .. }
        | Body::Ack { round, .. }
        | Body::NotYou { round, .. } => *round = 1,
        _ => {}
    }
}

/// A message to fill in place before it is first used (its sender is nobody's).
pub(super) fn placeholder_message() -> Message {
    Message { sender: SETUP_SENDER, to: Recipient::All, body: Body::Interference }
}
