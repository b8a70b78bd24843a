//! Blocking until something happens: a [`Waiter`] listens on its process's wake-up event
//! service (`wake/<participant>`) with a timeout, and turns SIGINT/SIGTERM into a clean
//! [`WaitOutcome::Shutdown`].
//!
//! Choice: the waiter drains the listener without blocking (`try_wait`) and sleeps in ppoll(2)
//! on its socket, not in an iceoryx2 WaitSet nor in the listener's own `timed_wait`:
//! - iceoryx2 0.10 skips a notify's socket write while the listener's state says "notified",
//!   and a drain that races a notifier can leave that state set with the socket empty. A
//!   WaitSet only drains when the socket is readable, so it then slept through every later
//!   wake-up (seen: a lockstep world advancing only on its 100 ms timeouts). Draining before
//!   every sleep clears that state; a drain that found nothing cannot have left it set (the
//!   racing notifier's event would have been drained with it).
//! - `timed_wait` sleeps with a socket receive timeout, which the kernel counts in scheduler
//!   ticks: a 1 ms wait took about 7 ms here (injected 1 ms latencies measured 16 ms per round
//!   trip). ppoll's timeout is a high-resolution timer.
//!
//! Senders publish all samples of a batch first and then notify each receiver once
//! ([`crate::endpoint::Wakers`]): `notify()` costs about 6 us per listener here, so one event
//! per message would not scale to a team. Every wake-up drains the listener (`try_wait`),
//! otherwise ppoll would find the socket readable at once and spin.
//!
//! The event ids of the drained notifications make the waiter's [`WakeHint`]: which queues the
//! notifiers published in, so a receiver can skip polling the others.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{EventActivation, FileDescriptorBased, ipc};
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
        let start = Instant::now();
        loop {
            // A signal that came while this process was busy or interrupted the sleep.
            if SignalHandler::termination_requested() {
                latch_shutdown();
                return Ok(WaitOutcome::Shutdown);
            }
            // Drain every pending notification: one wake-up may stand for many.
            let mut woken = false;
            let mut hint = WakeHint::NONE;
            self.listener
                .try_wait(|event: EventActivation| {
                    woken = true;
                    hint = hint.union(WakeHint::from_event_id(event.id.as_value()));
                })
                .map_err(|e| BusError::new("drain wake-up listener", e))?;
            if woken {
                self.hint = hint;
                return Ok(WaitOutcome::Woken);
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.hint = WakeHint::EVERYTHING;
                return Ok(WaitOutcome::Timeout);
            }
            self.sleep_until_readable(left)?;
        }
    }

    /// Sleep until the listener's socket is readable, `left` passes or a signal arrives.
    fn sleep_until_readable(&self, left: Duration) -> Result<(), BusError> {
        // SAFETY: the descriptor belongs to `self.listener`, which outlives this call.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let mut poll = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let spec = libc::timespec {
            tv_sec: left.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: left.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut poll, 1, &spec, core::ptr::null()) };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(BusError::new("wait for a wake-up (ppoll)", e));
            }
        }
        Ok(())
    }
}
