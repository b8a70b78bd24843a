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
//! ([`crate::Wakers`]): `notify()` costs about 6 us per listener here, so one event
//! per message would not scale to a team. Every wake-up drains the listener (`try_wait`),
//! otherwise ppoll would find the socket readable at once and spin.
//!
//! The event ids of the drained notifications make the waiter's [`WakeHint`]: which queues the
//! notifiers published in, so a receiver can skip polling the others.
//!
//! Coarse waits ([`Waiter::wait_coarse`]): a timeout given to ppoll is a high-resolution timer
//! armed before every sleep and cancelled after every wake-up, about 0.3 us of each 2-agent
//! round trip here (measured: 6.8-6.9 us p50 with it, 6.5 us without). Where a timeout is only
//! a safety net (a peer's liveness, a lost message's fallback) the sleep arms no timer of its
//! own: it is one `epoll_wait` without a timeout on the listener's socket and a periodic timer
//! of the waiter ([`COARSE_PERIOD`], a timerfd armed once; both registered once), so such a
//! timeout may run late by up to one period. (The timerfd as a second descriptor in ppoll's set
//! cost half the gain.) Pacing (the world's real-time clock, held
//! messages' delivery times) keeps the precise [`Waiter::wait`].
//!
//! Presence ([`Waiter::take_part`], [`crate::presence`]): a waiter taking part counts as awake
//! between its waits, senders using the table post to it instead of notifying, and every wait
//! takes those posts (as its hint) before it sleeps. A wait that finds posts on entry returns
//! with them before any system call (no drain, no clock read: in a 2-agent round trip that is
//! the announcer reading an offer its preempting responder posted). Drains and sleeps are
//! otherwise unchanged.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{EventActivation, FileDescriptorBased, ipc};
use iceoryx2_bb_posix::signal::SignalHandler;

use crate::hint::WakeHint;
use crate::node::BusNode;
use crate::presence::Presence;
use crate::services::{self, BusError, EventService};
use crate::shutdown::{latch_shutdown, shutdown_latched};
use crate::wire::ParticipantId;

/// The longest single wait (a larger timeout is cut to this; callers loop anyway).
const LONGEST_WAIT: Duration = Duration::from_secs(24 * 3600);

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

/// The period of a waiter's coarse timer: how late a [`Waiter::wait_coarse`] timeout may be.
pub const COARSE_PERIOD: Duration = Duration::from_millis(50);

/// Waits for wake-ups of one participant. One per process.
pub struct Waiter {
    listener: Listener<ipc::Service>,
    _service: EventService,
    spin: bool,
    hint: WakeHint,
    /// Coarse waits' epoll set (the listener and a periodic timerfd), made by the first one.
    coarse: Option<Coarse>,
    /// The run's presence table, if this participant takes part in it (see
    /// [`Waiter::take_part`]).
    presence: Option<(Arc<Presence>, ParticipantId)>,
}

impl BusNode {
    /// This process's waiter: blocks until some participant wakes it, a timeout passes, or a
    /// termination signal arrives. `spin` polls instead of blocking (latency runs only).
    pub fn waiter(&self, spin: bool) -> Result<Waiter, BusError> {
        Waiter::new(self, spin)
    }
}

impl Waiter {
    fn new(bus: &BusNode, spin: bool) -> Result<Waiter, BusError> {
        let service = services::open_wake_service(bus.node(), bus.run_id(), bus.team(), bus.me())?;
        let listener = services::listener(&service, "own wake-up service")?;
        Ok(Waiter {
            listener,
            _service: service,
            spin,
            hint: WakeHint::EVERYTHING,
            coarse: None,
            presence: None,
        })
    }

    /// Take part in the run's presence table ([`crate::presence`]): between waits this
    /// participant counts as awake, and senders whose [`crate::Wakers`] use the table skip its
    /// wake-ups, posting to the table instead; every wait looks at the table before sleeping.
    /// So the caller must look at all of its queues after every wait (it does anyway). The
    /// latency agents take part: docs/latency.md's N = 2 round trip (section "Presence table")
    /// depends on it. A waiter that does not take part is notified for every wake-up.
    pub fn take_part(&mut self, presence: Arc<Presence>, me: ParticipantId) {
        self.presence = Some((presence, me));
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
        self.wait_with(timeout, false)
    }

    /// [`Waiter::wait`] for a timeout that is only a safety net: it may come up to
    /// [`COARSE_PERIOD`] late, and in exchange the sleep arms no timer of its own (see the
    /// module doc). A wake-up or a signal ends it as promptly as [`Waiter::wait`]. The latency
    /// agents' safety-net waits use it: docs/latency.md's N = 2 round trip (section "Coarse
    /// waits", about 0.3 us of it) depends on it; everyone else waits with [`Waiter::wait`].
    pub fn wait_coarse(&mut self, timeout: Duration) -> Result<WaitOutcome, BusError> {
        if self.coarse.is_none() && !self.spin {
            // SAFETY: `native_handle` asks that the descriptor is not closed by us and not used
            // after its listener: it is only registered in the epoll set, which never closes it,
            // and a descriptor closed with the listener leaves an epoll set by itself.
            let fd = unsafe { self.listener.file_descriptor().native_handle() };
            self.coarse = Some(Coarse::new(fd, COARSE_PERIOD)?);
        }
        self.wait_with(timeout, true)
    }

    fn wait_with(&mut self, timeout: Duration, coarse: bool) -> Result<WaitOutcome, BusError> {
        if shutdown_latched() {
            return Ok(WaitOutcome::Shutdown);
        }
        if self.spin {
            let start = Instant::now();
            loop {
                match self.wait_once(Duration::ZERO, false)? {
                    WaitOutcome::Timeout if start.elapsed() < timeout => core::hint::spin_loop(),
                    outcome => return Ok(outcome),
                }
            }
        }
        self.wait_once(timeout, coarse)
    }

    fn wait_once(&mut self, timeout: Duration, coarse: bool) -> Result<WaitOutcome, BusError> {
        // Read the clock only once the first drain found nothing: a wake-up that is already
        // pending (the common case on a busy team) costs no clock read.
        // Peers that saw this participant awake since its last wait posted instead of
        // notifying: take their posts before any system call. Only on entry: after a sleep the
        // listener is drained first, as the loop does (its datagram would otherwise wake the
        // next wait for nothing). A notification also waiting in the socket (a peer that saw
        // this participant asleep just before it woke, or a waker outside the table) stays
        // there for the next wait, whose drain takes it. (A latched shutdown was answered by
        // the caller, `wait_with`, before this.)
        if let Some((presence, me)) = self.taking_part()
            && let Some(posted) = presence.take_posted(me)
        {
            self.hint = posted;
            return Ok(WaitOutcome::Woken);
        }
        let mut deadline: Option<Instant> = None;
        loop {
            // A signal that came while this process was busy or interrupted the sleep.
            if SignalHandler::termination_requested() {
                latch_shutdown();
                self.woke();
                return Ok(WaitOutcome::Shutdown);
            }
            // Drain every pending notification: one wake-up may stand for many.
            let mut woken = false;
            let mut hint = WakeHint::NONE;
            // With the table, a notifier that posted senders there says so in its event id.
            let of_id = if self.presence.is_some() {
                WakeHint::from_posted_event_id
            } else {
                WakeHint::from_event_id
            };
            self.listener
                .try_wait(|event: EventActivation| {
                    woken = true;
                    hint = hint.union(of_id(event.id.as_value()));
                })
                .map_err(|e| BusError::new("drain wake-up listener", e))?;
            if woken {
                self.hint = hint.union(self.woke());
                return Ok(WaitOutcome::Woken);
            }
            let now = Instant::now();
            let end = *deadline.get_or_insert_with(|| now.checked_add(timeout).unwrap_or(now + LONGEST_WAIT));
            let left = end.saturating_duration_since(now);
            if left.is_zero() {
                self.woke();
                self.hint = WakeHint::EVERYTHING;
                return Ok(WaitOutcome::Timeout);
            }
            // Senders that saw this participant awake posted instead of notifying: look first.
            if let Some((presence, me)) = self.taking_part()
                && let Some(posted) = presence.going_to_sleep(me)
            {
                self.hint = posted;
                return Ok(WaitOutcome::Woken);
            }
            match self.coarse.as_ref().filter(|_| coarse) {
                Some(set) => set.sleep()?,
                None => self.sleep_until_readable(left)?,
            }
        }
    }

    /// The presence table and this participant's id, if it takes part.
    fn taking_part(&self) -> Option<(&Presence, ParticipantId)> {
        self.presence.as_ref().map(|(presence, me)| (&**presence, *me))
    }

    /// Back from a sleep (or not sleeping): awake in the presence table again; what senders
    /// posted meanwhile.
    fn woke(&self) -> WakeHint {
        match &self.presence {
            Some((presence, me)) => presence.woke(*me),
            None => WakeHint::NONE,
        }
    }

    /// Sleep until the listener's socket is readable, `left` passes or a signal arrives.
    fn sleep_until_readable(&self, left: Duration) -> Result<(), BusError> {
        // SAFETY: `native_handle` asks that the descriptor is not closed by us and not kept: it
        // is used for this one ppoll, while `self.listener` (borrowed) keeps it open.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let mut poll = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let spec = libc::timespec {
            tv_sec: left.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: left.subsec_nanos() as libc::c_long,
        };
        // SAFETY: ppoll reads one pollfd from a valid pointer (nfds = 1) and writes its revents,
        // reads a valid timespec, and a null sigmask leaves the signal mask alone.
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

impl Drop for Waiter {
    fn drop(&mut self) {
        // No one waits here any more: senders notify again (whoever listens next).
        if let Some((presence, me)) = self.taking_part() {
            presence.leave(me);
        }
    }
}

/// The epoll set of coarse waits: the listener's socket and a timer ticking every period,
/// registered once, so a sleep is one `epoll_wait` with no timeout (no timer armed per sleep).
struct Coarse {
    epoll: OwnedFd,
    ticker: OwnedFd,
}

/// The epoll token of the ticker (the listener's is 0).
const TICKER: u64 = 1;

impl Coarse {
    fn new(listener_fd: i32, period: Duration) -> Result<Coarse, BusError> {
        let ticker = periodic_timer(period)?;
        // SAFETY: epoll_create1 has no preconditions and its descriptor is owned at once by an
        // OwnedFd (closed once); epoll_ctl reads one valid epoll_event and only registers the
        // descriptors, which stay open while the set is used (see `wait_coarse`).
        unsafe {
            let epoll = libc::epoll_create1(libc::EPOLL_CLOEXEC);
            if epoll < 0 {
                return Err(BusError::new("coarse wait (epoll_create1)", std::io::Error::last_os_error()));
            }
            let epoll = OwnedFd::from_raw_fd(epoll);
            for (fd, token) in [(listener_fd, 0), (ticker.as_raw_fd(), TICKER)] {
                let mut event = libc::epoll_event { events: libc::EPOLLIN as u32, u64: token };
                if libc::epoll_ctl(epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut event) != 0 {
                    return Err(BusError::new("coarse wait (epoll_ctl)", std::io::Error::last_os_error()));
                }
            }
            Ok(Coarse { epoll, ticker })
        }
    }

    /// Sleep until the listener is readable, the ticker ticks or a signal arrives.
    fn sleep(&self) -> Result<(), BusError> {
        let mut events = [libc::epoll_event { events: 0, u64: 0 }; 2];
        // SAFETY: epoll_wait writes at most maxevents = 2 events into an array of two, on an
        // epoll descriptor owned by `self`.
        let n = unsafe { libc::epoll_wait(self.epoll.as_raw_fd(), events.as_mut_ptr(), 2, -1) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                return Err(BusError::new("wait for a wake-up (epoll_wait)", e));
            }
        }
        if events[..n.max(0) as usize].iter().any(|e| e.u64 == TICKER) {
            // A tick: take its expiration count so the timer is not readable until the next.
            let mut expirations = 0u64;
            // SAFETY: read writes at most 8 bytes into an 8-byte u64, from the non-blocking
            // timerfd owned by `self` (it never blocks).
            let _ = unsafe { libc::read(self.ticker.as_raw_fd(), (&mut expirations as *mut u64).cast(), 8) };
        }
        Ok(())
    }
}

/// A non-blocking timerfd on CLOCK_MONOTONIC that ticks every `period`.
fn periodic_timer(period: Duration) -> Result<OwnedFd, BusError> {
    // SAFETY: timerfd_create has no preconditions and its descriptor is owned at once by an
    // OwnedFd (closed once); timerfd_settime reads a valid itimerspec and may take a null
    // old-value pointer.
    unsafe {
        let fd = libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC);
        if fd < 0 {
            return Err(BusError::new("coarse wait timer (timerfd_create)", std::io::Error::last_os_error()));
        }
        let fd = OwnedFd::from_raw_fd(fd);
        let every = libc::timespec {
            tv_sec: period.as_secs() as libc::time_t,
            tv_nsec: period.subsec_nanos() as libc::c_long,
        };
        let spec = libc::itimerspec { it_interval: every, it_value: every };
        if libc::timerfd_settime(fd.as_raw_fd(), 0, &spec, core::ptr::null_mut()) != 0 {
            return Err(BusError::new(
                "coarse wait timer (timerfd_settime)",
                std::io::Error::last_os_error(),
            ));
        }
        Ok(fd)
    }
}

/// The handler [`take_termination_signals`] installed, and the one it replaced per signal (0:
/// none to chain to).
static OWN_HANDLER: AtomicUsize = AtomicUsize::new(0);
static CHAINED_INT: AtomicUsize = AtomicUsize::new(0);
static CHAINED_TERM: AtomicUsize = AtomicUsize::new(0);

/// Make SIGINT and SIGTERM call `handler` in this process, for a process that handles them
/// itself (the harness) while it also has iceoryx2 nodes.
///
/// iceoryx2 installs its own catcher for SIGINT, SIGTERM and a dozen other signals the first
/// time anything in the process touches its signal singleton (a node's wait, zeroing new shared
/// memory, a [`Waiter`]), and never again: installed before that moment, `handler` would be
/// replaced at the first node a trial opens (the harness then ignored Ctrl-C). So the singleton
/// is touched here first, and `handler` goes over it. iceoryx2's catcher is still called after
/// `handler` (chained), so a [`Waiter`] or a node in the default mode in this process still sees
/// the signal. `handler` must be async-signal-safe.
pub fn take_termination_signals(handler: extern "C" fn(libc::c_int)) {
    // Initialises the singleton (its catchers installed now); nothing to fetch this early.
    let _ = SignalHandler::last_signal();
    OWN_HANDLER.store(handler as usize, AtomicOrdering::SeqCst);
    for (signal, chained) in [(libc::SIGINT, &CHAINED_INT), (libc::SIGTERM, &CHAINED_TERM)] {
        // SAFETY: all-zero is a valid sigaction; sigaction reads a fully set-up one and writes
        // the previous one into valid memory. The installed trampoline is async-signal-safe: it
        // only loads atomics and calls handlers that are async-signal-safe themselves.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = termination_trampoline as extern "C" fn(libc::c_int) as libc::sighandler_t;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            let mut previous: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(signal, &action, &mut previous) != 0 {
                continue;
            }
            let old = previous.sa_sigaction;
            let plain = previous.sa_flags & libc::SA_SIGINFO == 0;
            let is_function = old != libc::SIG_DFL && old != libc::SIG_IGN;
            let is_ours = old == action.sa_sigaction;
            if plain && is_function && !is_ours {
                chained.store(old, AtomicOrdering::SeqCst);
            }
        }
    }
}

extern "C" fn termination_trampoline(signal: libc::c_int) {
    let own = OWN_HANDLER.load(AtomicOrdering::SeqCst);
    let chained = match signal {
        libc::SIGINT => CHAINED_INT.load(AtomicOrdering::SeqCst),
        libc::SIGTERM => CHAINED_TERM.load(AtomicOrdering::SeqCst),
        _ => 0,
    };
    for f in [own, chained] {
        if f != 0 {
            // SAFETY: a non-zero value here was stored from an `extern "C" fn(c_int)` (our own
            // handler, or a plain non-SA_SIGINFO previous handler: see
            // `take_termination_signals`), so it converts back to that same function pointer.
            let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(f) };
            f(signal);
        }
    }
}
