//! Who is awake: a run-wide table in shared memory that lets a sender skip the wake-up of a
//! receiver that is awake and will look at its queues before it sleeps (an eventcount).
//!
//! Why: a wake-up is a datagram on the receiver's iceoryx2 listener socket; the sender pays the
//! write and the receiver pays draining it, both on the measured path of a negotiation, even
//! when the receiver was running anyway (in the 2-agent round trip the announcer usually is:
//! the woken responder preempts it). See docs/latency.md, "Presence table".
//!
//! Protocol, per participant (one cache line each): `awake` (1 = awake and watching, 0 = asleep
//! or not taking part), `pending` (the lanes senders posted to since the owner last looked,
//! as [`WakeHint`] bits, with a marker bit so that any post is non-zero) and `senders` (the
//! agents whose broadcasts those posts were for: a receiver polls only their broadcast lanes,
//! [`crate::services::COORDINATION_LANE`]).
//! - A sender publishes its samples, then [`Presence::post`]s: `senders |= its bit` (for its
//!   broadcast lane), `pending |= hint` and, only if `awake` is 0, it notifies as before.
//! - A receiver going to sleep stores `awake = 0` and then takes `pending`: anything posted is
//!   handled first instead of sleeping ([`Presence::going_to_sleep`]). When it wakes (or does
//!   not sleep) it takes `pending` and stores `awake = 1` ([`Presence::woke`]). An awake
//!   receiver may also take `pending` at any time ([`Presence::take_posted`]: a wait's first
//!   look, before any system call).
//!
//! All four accesses are sequentially consistent, so either the sleeper's take sees a post or
//! the poster sees `awake == 0` and notifies: no wake-up is lost. `senders` is set before
//! `pending` and taken after it, so a take that sees a post sees its sender too (or an
//! earlier take already had it, and polled that lane then). The table starts zeroed, so a
//! participant that never takes part (the world, the harness) is always notified, and a waker
//! that does not use the table (the harness) simply always notifies.
//!
//! The clock bell (lockstep): one generation counter after the entries. The world rings it
//! once per control tick ([`Presence::ring`]: one futex wake for every agent waiting on it)
//! instead of notifying each agent's listener: 48 notifications cost the world about 2 ms of
//! each tick, mostly waiting for its CPU back from the agents it had already woken. An agent
//! that waits on the bell says so in its entry ([`Presence::listen_to_bell`]); the world still
//! notifies every agent that does not (agents on another host, behind a bridge). A waiter reads
//! the generation before it looks at the clock queue and sleeps only while it is unchanged, and
//! the world publishes the tick before it rings: no ring is missed.
//!
//! The table is one file per run and host domain, `/dev/shm/<run prefix>presence`, removed
//! with the run's other resources by [`crate::cleanup::remove_run`].

use core::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::ffi::CString;
use std::sync::Arc;
use std::time::Duration;

use crate::agent_set::AGENT_SET_WORDS;
use crate::hint::WakeHint;
use crate::node::BusNode;
use crate::services::{BusError, run_prefix_in};
use crate::shm::Mapping;
use crate::wire::{AgentSet, MAX_PARTICIPANTS, ParticipantId};

/// One participant's entry, alone on its cache line (senders write other entries).
#[repr(C, align(64))]
struct Entry {
    awake: AtomicU32,
    pending: AtomicU32,
    /// An [`AgentSet`], word by word: a post ORs in the words its senders are in, a take swaps
    /// every word (each word follows the protocol on its own; see the module doc).
    senders: [AtomicU64; AGENT_SET_WORDS],
    /// 1 = this participant waits on the clock bell, not on its wake-up listener.
    bell_listener: AtomicU32,
}

const _: () = assert!(core::mem::size_of::<Entry>() == 64, "one cache line per participant");

/// The clock bell, alone on the cache line after the entries.
#[repr(C, align(64))]
struct Bell {
    generation: AtomicU32,
}

/// Marks a post in `pending` whatever its hint.
const POSTED: u32 = 0x100;

const ENTRIES_SIZE: usize = MAX_PARTICIPANTS * core::mem::size_of::<Entry>();
const SIZE: usize = ENTRIES_SIZE + core::mem::size_of::<Bell>();

/// The shared-memory name of run `run_id`'s table in `host`'s domain (the file under /dev/shm).
pub fn presence_name(run_id: u64, host: &str) -> String {
    format!("{}presence", run_prefix_in(run_id, host))
}

impl BusNode {
    /// The run's presence table on this host (opened once per call; share it with an `Arc`).
    pub fn presence(&self) -> Result<Arc<Presence>, BusError> {
        Presence::open(self.run_id()).map(Arc::new)
    }
}

/// A mapping of a run's presence table.
pub struct Presence {
    entries: *const Entry,
    /// Keeps `entries` mapped.
    _map: Mapping,
}

// SAFETY: the pointer is to a MAP_SHARED mapping that lives until `drop` and belongs to no
// thread, so moving the owner to another thread is sound.
unsafe impl Send for Presence {}
// SAFETY: every access through `&Presence` is to an `Entry` made only of atomics, and other
// processes write the same memory concurrently anyway: threads sharing it add no new race.
unsafe impl Sync for Presence {}

impl Presence {
    /// Open (or create) run `run_id`'s table.
    pub fn open(run_id: u64) -> Result<Presence, BusError> {
        let name = presence_name(run_id, crate::hosts::local_host());
        let map = Mapping::open(&name, SIZE, &format!("presence table /dev/shm/{name}"))?;
        Ok(Presence { entries: map.base().cast(), _map: map })
    }

    fn entry(&self, who: ParticipantId) -> &Entry {
        assert!((who as usize) < MAX_PARTICIPANTS, "participant {who} out of range");
        // SAFETY: `who` is below MAX_PARTICIPANTS (asserted), so the entry is inside the SIZE
        // bytes mapped by `open`, aligned (mmap is page-aligned, entries are 64 bytes), and the
        // mapping lives as long as `self`; an all-zero or any other bit pattern is valid atomics.
        unsafe { &*self.entries.add(who as usize) }
    }

    /// After publishing to `to` on the lanes of `hint`: whether `to` must still be notified
    /// (it is asleep, or does not take part).
    pub fn post(&self, to: ParticipantId, hint: WakeHint) -> bool {
        let e = self.entry(to);
        for (word, bits) in e.senders.iter().zip(hint.senders().words()) {
            if bits != 0 {
                word.fetch_or(bits, Ordering::SeqCst);
            }
        }
        e.pending.fetch_or(POSTED | hint.lane_bits() as u32, Ordering::SeqCst);
        e.awake.load(Ordering::SeqCst) == 0
    }

    /// [`Presence::post`] to every participant of `to` (what a sender that never skips a
    /// notification does after a send: it tells the receivers which lanes to poll).
    pub fn post_all(&self, to: AgentSet, hint: WakeHint) {
        for who in to {
            self.post(who, hint);
        }
    }

    /// The hint of `posted` (a non-zero `pending` word just taken from `e`), with the senders
    /// of its posts taken too if it names agents' broadcast lanes.
    fn hint_taken(e: &Entry, posted: u32) -> WakeHint {
        let lanes = match posted as u8 {
            // A post that named no lane still means "look everywhere".
            0 => return WakeHint::EVERYTHING,
            lanes => lanes,
        };
        let senders = if lanes & WakeHint::FROM != 0 {
            AgentSet::from_words(core::array::from_fn(|w| e.senders[w].swap(0, Ordering::SeqCst)))
        } else {
            AgentSet::EMPTY
        };
        WakeHint::from_parts(lanes, senders)
    }

    /// `me` is about to sleep: from now on senders notify it. If something was posted since it
    /// last looked, it should not sleep: returns what was posted (and `me` is awake again).
    pub fn going_to_sleep(&self, me: ParticipantId) -> Option<WakeHint> {
        let e = self.entry(me);
        e.awake.store(0, Ordering::SeqCst);
        let posted = e.pending.swap(0, Ordering::SeqCst);
        if posted == 0 {
            return None;
        }
        e.awake.store(1, Ordering::SeqCst);
        Some(Self::hint_taken(e, posted))
    }

    /// `me`, awake, takes what was posted since it last looked, if anything (no write to the
    /// shared line when nothing was). For a waiter's first look, before any system call.
    pub fn take_posted(&self, me: ParticipantId) -> Option<WakeHint> {
        let e = self.entry(me);
        if e.pending.load(Ordering::SeqCst) == 0 {
            return None;
        }
        match e.pending.swap(0, Ordering::SeqCst) {
            0 => None,
            posted => Some(Self::hint_taken(e, posted)),
        }
    }

    /// `me` is awake and will look at its queues: senders may skip notifying it until it next
    /// goes to sleep. Returns what was posted since it last looked.
    pub fn woke(&self, me: ParticipantId) -> WakeHint {
        let e = self.entry(me);
        let posted = e.pending.swap(0, Ordering::SeqCst);
        e.awake.store(1, Ordering::SeqCst);
        if posted == 0 { WakeHint::NONE } else { Self::hint_taken(e, posted) }
    }

    fn bell_word(&self) -> &AtomicU32 {
        // SAFETY: the bell is the 64 bytes after the entries, inside the SIZE bytes mapped by
        // `open`, 64-byte aligned, living as long as `self`; any bit pattern is a valid atomic.
        unsafe { &(*self.entries.add(MAX_PARTICIPANTS).cast::<Bell>()).generation }
    }

    /// Ring the clock bell: every participant waiting in [`Presence::wait_for_bell`] wakes (one
    /// system call however many wait). Publish what they should find before ringing.
    pub fn ring(&self) {
        let word = self.bell_word();
        word.fetch_add(1, Ordering::SeqCst);
        // SAFETY: FUTEX_WAKE on an aligned u32 of a live shared mapping (not FUTEX_PRIVATE: the
        // waiters are other processes); it only reads the address.
        unsafe {
            libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, i32::MAX, 0usize, 0usize, 0u32);
        }
    }

    /// The bell's generation: read it before looking for what a ring announces, then pass it to
    /// [`Presence::wait_for_bell`].
    pub fn bell(&self) -> u32 {
        self.bell_word().load(Ordering::SeqCst)
    }

    /// Sleep until the bell's generation is no longer `seen` or `timeout` has passed (or a signal
    /// arrived); returns at once if it already changed.
    pub fn wait_for_bell(&self, seen: u32, timeout: Duration) {
        let word = self.bell_word();
        if word.load(Ordering::SeqCst) != seen {
            return;
        }
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: FUTEX_WAIT on an aligned u32 of a live shared mapping with a valid relative
        // timespec; the kernel returns at once if the word is no longer `seen` (EAGAIN), on a
        // wake, a timeout or a signal (EINTR). Every outcome is handled by the caller looking
        // again.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                word.as_ptr(),
                libc::FUTEX_WAIT,
                seen,
                &ts as *const libc::timespec,
                0usize,
                0u32,
            );
        }
    }

    /// Whether `who` waits on the bell (set by [`Presence::listen_to_bell`]).
    pub fn listens_to_bell(&self, who: ParticipantId) -> bool {
        self.entry(who).bell_listener.load(Ordering::SeqCst) == 1
    }

    /// `me` waits on the bell from now on (`true`) or on its listener again (`false`).
    pub fn listen_to_bell(&self, me: ParticipantId, yes: bool) {
        self.entry(me).bell_listener.store(yes as u32, Ordering::SeqCst);
    }

    /// `me` stops taking part (senders notify it again), e.g. before it exits.
    pub fn leave(&self, me: ParticipantId) {
        self.entry(me).awake.store(0, Ordering::SeqCst);
    }
}

/// Remove run `run_id`'s table in `host`'s domain (no-op if there is none).
pub(crate) fn remove(run_id: u64, host: &str) -> Result<(), BusError> {
    let name = presence_name(run_id, host);
    let c_name =
        CString::new(format!("/{name}")).map_err(|e| BusError::new(format!("presence {name}"), e))?;
    // SAFETY: shm_unlink only reads the NUL-terminated name, which lives across the call.
    if unsafe { libc::shm_unlink(c_name.as_ptr()) } != 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::NotFound {
            return Err(BusError::new(format!("remove presence table /dev/shm/{name}"), e));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run() -> u64 {
        (std::process::id() as u64) << 20 | 0x5a5
    }

    #[test]
    fn a_ring_wakes_a_waiter_in_another_mapping_and_a_stale_generation_does_not_sleep() {
        let id = run() + 1;
        let (world, agent) = (Presence::open(id).unwrap(), Arc::new(Presence::open(id).unwrap()));
        assert!(!world.listens_to_bell(2));
        agent.listen_to_bell(2, true);
        assert!(world.listens_to_bell(2) && !world.listens_to_bell(3));
        let seen = agent.bell();
        // A generation that moved on: no sleep at all.
        world.ring();
        let t = std::time::Instant::now();
        agent.wait_for_bell(seen, Duration::from_secs(5));
        assert!(t.elapsed() < Duration::from_secs(1), "returned at once");
        // Nothing rung: the timeout ends the wait.
        let t = std::time::Instant::now();
        agent.wait_for_bell(agent.bell(), Duration::from_millis(50));
        assert!(t.elapsed() >= Duration::from_millis(45));
        // A waiter asleep on the current generation wakes on a ring, long before its timeout.
        let seen = agent.bell();
        let sleeper = {
            let agent = Arc::clone(&agent);
            std::thread::spawn(move || {
                let t = std::time::Instant::now();
                agent.wait_for_bell(seen, Duration::from_secs(20));
                (t.elapsed(), agent.bell())
            })
        };
        std::thread::sleep(Duration::from_millis(100));
        world.ring();
        let (slept, now) = sleeper.join().unwrap();
        assert!(slept < Duration::from_secs(10) && now != seen, "woken by the ring after {slept:?}");
        agent.listen_to_bell(2, false);
        assert!(!world.listens_to_bell(2));
        drop((world, agent));
        remove(id, crate::hosts::local_host()).unwrap();
    }

    #[test]
    fn a_post_to_an_awake_participant_needs_no_notify_and_is_seen_before_it_sleeps() {
        let id = run();
        let (sleeper, sender) = (Presence::open(id).unwrap(), Presence::open(id).unwrap());
        // Not taking part yet: always notified.
        assert!(sender.post(3, WakeHint::DIRECT));
        assert_eq!(sleeper.woke(3), WakeHint::DIRECT);
        // Awake: the post is recorded, no notify needed, and going to sleep finds it.
        assert!(!sender.post(3, WakeHint::BROADCAST));
        assert!(!sender.post(3, WakeHint::DIRECT));
        assert_eq!(sleeper.going_to_sleep(3), Some(WakeHint::BROADCAST.union(WakeHint::DIRECT)));
        // Nothing posted: it sleeps, and from then on a post must notify.
        assert_eq!(sleeper.going_to_sleep(3), None);
        assert!(sender.post(3, WakeHint::EVERYTHING));
        assert!(sender.post(4, WakeHint::DIRECT), "other entries are independent");
        assert_eq!(sleeper.woke(3), WakeHint::EVERYTHING);
        // Awake and looking again before sleeping: the posts are taken once, awake unchanged.
        assert_eq!(sleeper.take_posted(3), None);
        assert!(!sender.post(3, WakeHint::DIRECT));
        assert_eq!(sleeper.take_posted(3), Some(WakeHint::DIRECT));
        assert_eq!(sleeper.take_posted(3), None);
        assert!(!sender.post(3, WakeHint::BROADCAST), "still awake");
        assert_eq!(sleeper.going_to_sleep(3), Some(WakeHint::BROADCAST));
        // A post that names no lane still means "look everywhere".
        assert!(!sender.post(3, WakeHint::NONE));
        assert_eq!(sleeper.going_to_sleep(3), Some(WakeHint::EVERYTHING));
        // Posts for agents' broadcast lanes name their senders, taken with them, once.
        assert!(!sender.post(3, WakeHint::from_agent(5)));
        assert!(!sender.post(3, WakeHint::from_agent(9).union(WakeHint::DIRECT)));
        assert!(!sender.post(3, WakeHint::from_agent(100)), "an agent of the second word");
        let taken = sleeper.take_posted(3).expect("posted");
        assert_eq!((taken.senders(), taken.direct()), ([5, 9, 100].into_iter().collect(), true));
        assert!(!sender.post(3, WakeHint::DIRECT));
        assert_eq!(
            sleeper.take_posted(3).map(WakeHint::senders),
            Some(AgentSet::EMPTY),
            "the senders went with their posts"
        );
        sleeper.leave(3);
        assert!(sender.post(3, WakeHint::DIRECT), "left: notified again");
        drop((sleeper, sender));
        let host = crate::hosts::local_host();
        remove(id, host).unwrap();
        assert!(!std::path::Path::new(&format!("/dev/shm/{}", presence_name(id, host))).exists());
        remove(id, host).unwrap();
    }
}
