//! Blocking until something happens: a [`Waiter`] listens on its process's wake-up event
//! service (`wake/<participant>`) through an iceoryx2 WaitSet, with a timeout, and turns
//! SIGINT/SIGTERM into a clean [`WaitOutcome::Shutdown`].
//!
//! Senders publish all samples of a batch first and then notify each receiver once
//! ([`crate::endpoint::Wakers`]): `notify()` costs about 6 us per listener here, so one event
//! per message would not scale to a team. Every wake-up drains the listener (`try_wait`),
//! otherwise the WaitSet would report it again at once and spin.
//!
//! The event ids of the drained notifications make the waiter's [`WakeHint`]: which queues the
//! notifiers published in, so a receiver can skip polling the others.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{CallbackProgression, WaitSet, WaitSetBuilder, WaitSetGuard, ipc};
use iceoryx2::waitset::WaitSetRunResult;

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
    // Field order is drop order: the guard borrows `waitset` and `listener` (both boxed so their
    // addresses never move) and must go first.
    guard: WaitSetGuard<'static, 'static, ipc::Service>,
    waitset: Box<WaitSet<ipc::Service>>,
    listener: Box<Listener<ipc::Service>>,
    _service: EventService,
    spin: bool,
    hint: WakeHint,
}

impl Waiter {
    pub(crate) fn new(bus: &BusNode, spin: bool) -> Result<Waiter, BusError> {
        let service = services::open_wake_service(bus.node(), bus.run_id(), bus.me())?;
        let listener = Box::new(services::listener(&service, "own wake-up service")?);
        let waitset = Box::new(
            WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| BusError::new("create WaitSet", e))?,
        );
        let guard = waitset
            .attach_notification(listener.as_ref())
            .map_err(|e| BusError::new("attach listener to WaitSet", e))?;
        // SAFETY: the guard refers to the boxed waitset and listener, which live at stable heap
        // addresses as long as `self`, are never moved out or replaced, and are dropped after the
        // guard (declaration order above).
        let guard = unsafe {
            core::mem::transmute::<
                WaitSetGuard<'_, '_, ipc::Service>,
                WaitSetGuard<'static, 'static, ipc::Service>,
            >(guard)
        };
        Ok(Waiter { guard, waitset, listener, _service: service, spin, hint: WakeHint::EVERYTHING })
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
        let mut woken = false;
        let mut hint = WakeHint::NONE;
        // Drain before blocking. iceoryx2 0.10 skips the socket write of a notify while the
        // listener's state says "notified", and a drain that races a notifier can leave that
        // state set with the socket empty: the WaitSet then never fires again and every later
        // notify is skipped. Only a drain resets it, so drain on every call, not only when the
        // WaitSet reports an event (seen as a lockstep world woken only by its 100 ms timeout).
        self.listener
            .try_wait(|event| {
                woken = true;
                hint = hint.union(WakeHint::from_event_id(event.id.as_value()));
            })
            .map_err(|e| BusError::new("drain wake-up listener", e))?;
        if woken {
            self.hint = hint;
            return Ok(WaitOutcome::Woken);
        }
        let mut listener_error = None;
        let guard = &self.guard;
        let listener = &self.listener;
        let on_event = |id: iceoryx2::prelude::WaitSetAttachmentId<ipc::Service>| {
            if id.has_event_from(guard) {
                // Drain every pending notification: one wake-up may stand for many.
                if let Err(e) = listener.try_wait(|event| {
                    woken = true;
                    hint = hint.union(WakeHint::from_event_id(event.id.as_value()));
                }) {
                    listener_error = Some(e);
                }
            }
            CallbackProgression::Continue
        };
        let mut result = self
            .waitset
            .wait_and_process_once_with_timeout(on_event, timeout)
            .map_err(|e| BusError::new("wait on WaitSet", e))?;
        if result == WaitSetRunResult::Interrupt {
            // EINTR from some signal: ask again without waiting; a SIGINT/SIGTERM shows up now as
            // a termination request, any other signal as nothing.
            result = self
                .waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, Duration::ZERO)
                .map_err(|e| BusError::new("wait on WaitSet", e))?;
        }
        if let Some(e) = listener_error {
            return Err(BusError::new("drain wake-up listener", e));
        }
        match result {
            WaitSetRunResult::TerminationRequest => {
                latch_shutdown();
                Ok(WaitOutcome::Shutdown)
            }
            _ if woken => {
                self.hint = hint;
                Ok(WaitOutcome::Woken)
            }
            _ => {
                self.hint = WakeHint::EVERYTHING;
                Ok(WaitOutcome::Timeout)
            }
        }
    }
}
