//! The notify side of wake-ups: [`Wakers`] hold notifiers to other participants' wake-up
//! services (`wake/<participant>`) and wake each receiver once per batch, with a
//! [`WakeHint`] naming the lanes published in, optionally through the run's presence table
//! ([`crate::presence`]). The listening side is [`crate::waiter`].

use std::sync::Arc;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{EventId, ipc};

use crate::hint::WakeHint;
use crate::node::BusNode;
use crate::presence::Presence;
use crate::services::{self, BusError, EventService};
use crate::wire::{AgentSet, MAX_AGENTS, MAX_PARTICIPANTS, ParticipantId, WORLD};

impl BusNode {
    /// Notifiers to other participants' wake-up services, opened on first use; an agent's
    /// notifier to the world is opened right away (see [`Wakers::prepare`]).
    pub fn wakers(&self) -> Wakers {
        let mut wakers = Wakers {
            run_id: self.run_id(),
            team: self.team(),
            targets: (0..MAX_PARTICIPANTS).map(|_| None).collect(),
            presence: None,
        };
        if (self.me() as usize) < MAX_AGENTS {
            // Best effort: on failure the first `wake` opens it (and reports the error).
            let _ = wakers.prepare(self, WORLD);
        }
        wakers
    }
}

/// Notifiers to other participants' wake-up services, opened lazily so a process only holds
/// ports to the participants it actually talks to. One notification serves a whole batch:
/// publish every sample of a tick first, then wake each receiver once.
pub struct Wakers {
    run_id: u64,
    team: usize,
    targets: Vec<Option<(EventService, Notifier<ipc::Service>)>>,
    /// With the run's presence table, a wake-up of a receiver that is awake is only a post in
    /// the table (see [`Wakers::use_presence`]).
    presence: Option<Arc<Presence>>,
}

impl Wakers {
    /// Open the notifier to `who` now rather than on first use. Do this at start-up for the
    /// participants you will surely wake (agents: the world): a process SIGKILLed in the middle
    /// of opening a service can leave a dead node iceoryx2 cannot fully remove, so keep service
    /// opening out of the steady state.
    pub fn prepare(&mut self, bus: &BusNode, who: ParticipantId) -> Result<(), BusError> {
        let slot = self
            .targets
            .get_mut(who as usize)
            .ok_or_else(|| BusError::new(format!("wake participant {who}"), "id out of range"))?;
        if slot.is_none() {
            let service = services::open_wake_service(bus.node(), self.run_id, self.team, who)?;
            let notifier = services::notifier(&service, &format!("wake/{who}"))?;
            *slot = Some((service, notifier));
        }
        Ok(())
    }

    /// Use the run's presence table ([`crate::presence`]): a receiver that is awake (between two
    /// of its waits) gets a post in the table instead of a notification; asleep, it is notified.
    /// Pair it with [`crate::Waiter::take_part`] on the receiving side. The latency agents use
    /// it: docs/latency.md's N = 2 round trip (1.08x the raw ping-pong; section "Presence
    /// table") depends on it. Without it every wake-up is a notification (the world, the
    /// simulation agents, the harness).
    pub fn use_presence(&mut self, presence: Arc<Presence>) {
        self.presence = Some(presence);
    }

    /// Wake participant `who`, telling it to poll everything (opens its wake-up service on
    /// first use).
    pub fn wake(&mut self, bus: &BusNode, who: ParticipantId) -> Result<(), BusError> {
        self.wake_hinted(bus, who, WakeHint::EVERYTHING)
    }

    /// Wake every agent of `agents` once, ascending, with `hint` (what they should poll: a
    /// [`crate::SendReport::hint`], or [`WakeHint::EVERYTHING`]).
    pub fn wake_agents(&mut self, bus: &BusNode, agents: AgentSet, hint: WakeHint) -> Result<(), BusError> {
        for who in agents {
            self.wake_hinted(bus, who, hint)?;
        }
        Ok(())
    }

    fn wake_hinted(&mut self, bus: &BusNode, who: ParticipantId, hint: WakeHint) -> Result<(), BusError> {
        self.prepare(bus, who)?;
        let id = match &self.presence {
            Some(presence) if !presence.post(who, hint) => return Ok(()),
            Some(_) => hint.posted_event_id(),
            None => hint.event_id(),
        };
        if let Some((_, notifier)) = self.targets.get(who as usize).and_then(Option::as_ref) {
            notifier
                .notify_with_custom_event_id(EventId::new(id))
                .map_err(|e| BusError::new(format!("notify wake/{who}"), e))?;
        }
        Ok(())
    }
}
