//! Wake-up hints: what a wake-up tells its receiver to poll. Shared by the notify side
//! ([`crate::wakeup`]), the presence table ([`crate::presence`]), the waiter ([`crate::waiter`])
//! and the inbox's hinted poll ([`crate::Inbox::poll`]); it depends on none of them.

use crate::wire::{AgentSet, ParticipantId};

/// What a wake-up announces: which coordination lanes of the receiver the notifier published
/// in (the shared broadcast service, its direct lane, the broadcast lanes of some agents), so the
/// receiver polls only those. It travels as the wake-up's iceoryx2 event id (the lanes) and, for
/// agents' broadcast lanes, in the run's presence table (which agents: an agent set does not fit
/// an event id; see [`crate::presence`]). A plain notify (event id 0, what the world and the harness
/// send) gives no hint: poll everything, the clock included.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WakeHint {
    lanes: u8,
    /// Agents whose broadcast lanes ([`WakeHint::FROM`]) may hold new samples.
    senders: AgentSet,
}

impl WakeHint {
    /// No lane (nothing published).
    pub const NONE: WakeHint = WakeHint { lanes: 0, senders: AgentSet::EMPTY };
    /// The receiver's queue on the shared broadcast service of a type (non-agent senders; for a
    /// type without per-agent lanes, every sender).
    pub const BROADCAST: WakeHint = WakeHint { lanes: 1, senders: AgentSet::EMPTY };
    /// The receiver's direct lane of a type.
    pub const DIRECT: WakeHint = WakeHint { lanes: 2, senders: AgentSet::EMPTY };
    /// Lane bit of agents' broadcast lanes (whose: [`WakeHint::senders`]).
    pub(crate) const FROM: u8 = 4;
    /// The receiver's queue on the shared idleness service. Posted to the presence table only:
    /// as a wake-up's event id it reads as a plain notify (poll everything).
    pub const IDLENESS: WakeHint = WakeHint { lanes: 8, senders: AgentSet::EMPTY };
    /// No hint: poll everything.
    pub const EVERYTHING: WakeHint = WakeHint { lanes: 0xff, senders: AgentSet::FULL };

    /// Agent `sender`'s broadcast lane (see [`crate::services::COORDINATION_LANE`]).
    pub fn from_agent(sender: ParticipantId) -> WakeHint {
        WakeHint { lanes: Self::FROM, senders: crate::wire::agent_bit(sender) }
    }
    pub fn union(self, other: WakeHint) -> WakeHint {
        WakeHint { lanes: self.lanes | other.lanes, senders: self.senders | other.senders }
    }
    /// Whether the shared broadcast queue may hold new samples.
    pub fn broadcast(self) -> bool {
        self.lanes & Self::BROADCAST.lanes != 0
    }
    /// Whether the shared idleness queue may hold new samples.
    pub fn idleness(self) -> bool {
        self.lanes & Self::IDLENESS.lanes != 0
    }
    /// Whether the direct lane may hold new samples.
    pub fn direct(self) -> bool {
        self.lanes & Self::DIRECT.lanes != 0
    }
    /// The agents whose broadcast lanes may hold new samples.
    pub fn senders(self) -> AgentSet {
        if self.lanes & Self::FROM != 0 { self.senders } else { AgentSet::EMPTY }
    }
    /// Whether anything beyond the coordination lanes (the clock, other streams) may be new.
    pub fn everything(self) -> bool {
        self == Self::EVERYTHING
    }
    /// The hint of a received event id, for a receiver that does not read the presence table:
    /// agents' broadcast lanes are then named without their senders, so all of them (unknown
    /// ids mean "everything").
    pub fn from_event_id(id: usize) -> WakeHint {
        let hint = Self::from_posted_event_id(id);
        if hint.lanes & Self::FROM != 0 { WakeHint { senders: AgentSet::FULL, ..hint } } else { hint }
    }
    /// The hint of a received event id, for a receiver that takes the senders from its entry of
    /// the presence table (the notifier posted them there before notifying).
    pub fn from_posted_event_id(id: usize) -> WakeHint {
        match id {
            1..=7 => WakeHint { lanes: id as u8, senders: AgentSet::EMPTY },
            _ => Self::EVERYTHING,
        }
    }
    /// The lane bits (for the presence table).
    pub(crate) fn lane_bits(self) -> u8 {
        self.lanes
    }
    /// From [`WakeHint::lane_bits`] and a senders mask; unions of hints stay what they were.
    pub(crate) fn from_parts(lanes: u8, senders: AgentSet) -> WakeHint {
        WakeHint { lanes, senders }
    }
    /// The event id that carries this hint for a notifier that did not post the senders to the
    /// receiver's presence entry: agents' broadcast lanes cannot be named without them, so such
    /// a hint is sent as a plain notify (poll everything).
    pub fn event_id(self) -> usize {
        if self.lanes & Self::FROM != 0 { 0 } else { self.posted_event_id() }
    }
    /// The event id of this hint once its senders were posted to the receiver's presence entry.
    pub fn posted_event_id(self) -> usize {
        match self.lanes {
            1..=7 => self.lanes as usize,
            _ => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::WakeHint;
    use crate::wire::AgentSet;

    #[test]
    fn wake_hints_survive_their_event_ids_and_a_plain_notify_means_everything() {
        for hint in [WakeHint::BROADCAST, WakeHint::DIRECT, WakeHint::BROADCAST.union(WakeHint::DIRECT)] {
            assert_eq!(WakeHint::from_event_id(hint.event_id()), hint);
            assert_eq!(WakeHint::from_posted_event_id(hint.posted_event_id()), hint);
            assert!(hint.event_id() <= crate::services::WAKE_EVENT_ID_MAX, "the wake services reject it");
            assert!(!hint.everything());
        }
        assert_eq!(WakeHint::EVERYTHING.event_id(), 0);
        assert_eq!(WakeHint::NONE.event_id(), 0, "no lane named: the receiver polls everything");
        for id in [0, 8, 255] {
            let hint = WakeHint::from_event_id(id);
            assert!(hint.everything() && hint.broadcast() && hint.direct());
            assert_eq!(WakeHint::from_posted_event_id(id), hint);
        }
    }

    #[test]
    fn an_agents_broadcast_lane_is_named_by_id_only_with_its_senders_posted() {
        let hint = WakeHint::from_agent(5).union(WakeHint::DIRECT);
        assert_eq!(hint.senders(), AgentSet::one(5));
        assert!(hint.direct() && !hint.broadcast() && !hint.everything());
        // Without the table the event id cannot carry the sender: a plain notify.
        assert_eq!(hint.event_id(), 0);
        // Posted: the id names the lanes, the receiver takes the senders from its table entry.
        let id = hint.posted_event_id();
        assert!((1..=crate::services::WAKE_EVENT_ID_MAX).contains(&id));
        let by_id = WakeHint::from_posted_event_id(id);
        assert!(by_id.direct() && by_id.senders().is_empty());
        assert_eq!(by_id.union(WakeHint::from_agent(5)), hint);
        // A receiver that does not read the table hears every agent's lane named.
        let blind = WakeHint::from_event_id(id);
        assert!(blind.direct() && blind.senders() == AgentSet::FULL && !blind.everything());
        assert_eq!(WakeHint::EVERYTHING.senders(), AgentSet::FULL);
        assert_eq!(WakeHint::BROADCAST.union(WakeHint::DIRECT).senders(), AgentSet::EMPTY);
        // An agent past the first word is named as well.
        assert_eq!(WakeHint::from_agent(127).union(hint).senders(), [5, 127].into_iter().collect());
    }
}
