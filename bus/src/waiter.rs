//! Blocking until something happens: a [`Waiter`] listens on its process's wake-up event
//! service (`wake/<participant>`) with a timeout, and turns SIGINT/SIGTERM into a clean
//! [`WaitOutcome::Shutdown`].
//!
//! Choice: the waiter blocks in the listener's own `timed_wait`, the raw baseline's wait, not in
//! a WaitSet. iceoryx2 0.10 skips a notify's socket write while the listener's state says
//! "notified", and a drain that races a notifier can leave that state set with the socket
//! empty. A WaitSet only drains when the socket is readable, so it then slept through every
//! later wake-up (seen: a lockstep world advancing only on its 100 ms timeouts). `timed_wait`
//! checks that state before it blocks, so such a wake-up costs nothing. Draining before every
//! WaitSet wait fixed it too, but cost one more syscall per wake-up (+9 % at 24 agents).
//!
//! Senders publish all samples of a batch first and then notify each receiver once
//! ([`crate::endpoint::Wakers`]): `notify()` costs about 6 us per listener here, so one event
//! per message would not scale to a team. Every wake-up drains the listener (`try_wait`),
//! otherwise the WaitSet would report it again at once and spin.
//!
//! The event ids of the drained notifications make the waiter's [`WakeHint`]: which queues the
//! notifiers published in, so a receiver can skip polling the others.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::{EventActivation, ipc};
use iceoryx2_bb_posix::signal::SignalHandler;

use crate::endpoint::{BusNode, WakeHint, latch_shutdown, shutdown_latched};
use crate::services::{self, BusError, EventService};

/// Why [`Waiter::wait`] returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitOutcome {
    /// Someone notified this process (poll your inboxes and subscribers).
    Woken,
    /// The timeout passed without a notification.
    Timeout,
    /// SIGINT or SIGTERM: finish up and exit cleanly.
    Shutdown,
}

/// Waits for wake-ups of one participant. One per process.
pub struct Waiter {
    listener: Listener<ipc::Service>,
    _service: EventService,
    spin: bool,
    hint: WakeHint,
}

impl Waiter {
    pub(crate) fn new(bus: &BusNode, spin: bool) -> Result<Waiter, BusError> {
        let service = services::open_wake_service(bus.node(), bus.run_id(), bus.me())?;
        let listener = services::listener(&service, "own wake-up service")?;
        Ok(Waiter { listener, _service: service, spin, hint: WakeHint::EVERYTHING })
    }

    /// What the notifications of the last [`Waiter::wait`] announced: the union of their hints,
    /// [`WakeHint::EVERYTHING`] after a timeout or when any notifier gave none (a plain notify).
    pub fn hint(&self) -> WakeHint {
        self.hint
    }

    /// Whether this waiter polls instead of blocking.
    pub fn is_spinning(&self) -> bool {
        self.spin
    }

    /// Block until woken, `timeout` passes, or a termination signal arrives. In spin mode it
    /// polls the listener without sleeping (latency measurements only: it burns a core).
    pub fn wait(&mut self, timeout: Duration) -> Result<WaitOutcome, BusError> {
        if shutdown_latched() {
            return Ok(WaitOutcome::Shutdown);
        }
        if self.spin {
            let start = Instant::now();
            loop {
                match self.wait_once(Duration::ZERO)? {
                    WaitOutcome::Timeout if start.elapsed() < timeout => core::hint::spin_loop(),
                    outcome => return Ok(outcome),
                }
            }
        }
        self.wait_once(timeout)
    }

    fn wait_once(&mut self, timeout: Duration) -> Result<WaitOutcome, BusError> {
        // A socket timeout below 1 us rounds to 0, which means "block forever": poll instead.
        const SHORTEST_BLOCK: Duration = Duration::from_micros(1);
        let start = Instant::now();
        // A signal that came while this process was busy (as iceoryx2's WaitSet checks).
        if SignalHandler::termination_requested() {
            latch_shutdown();
            return Ok(WaitOutcome::Shutdown);
        }
        loop {
            let mut woken = false;
            let mut hint = WakeHint::NONE;
            // Drain every pending notification: one wake-up may stand for many.
            let on_event = |event: EventActivation| {
                woken = true;
                hint = hint.union(WakeHint::from_event_id(event.id.as_value()));
            };
            let left = timeout.saturating_sub(start.elapsed());
            let result = if left < SHORTEST_BLOCK {
                self.listener.try_wait(on_event)
            } else {
                self.listener.timed_wait(on_event, left)
            };
            match result {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(BusError::new("wait for a wake-up", e)),
            }
            if woken {
                self.hint = hint;
                return Ok(WaitOutcome::Woken);
            }
            // An interrupted or empty wait (a stale "notified" state, another signal): a
            // termination request ends it, anything else waits out the rest of the timeout.
            if SignalHandler::termination_requested() {
                latch_shutdown();
                return Ok(WaitOutcome::Shutdown);
            }
            if timeout.saturating_sub(start.elapsed()) < SHORTEST_BLOCK {
                self.hint = WakeHint::EVERYTHING;
                return Ok(WaitOutcome::Timeout);
            }
        }
    }
}
