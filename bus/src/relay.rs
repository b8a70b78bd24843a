//! The world's relay of the agents' broadcasts, for a lockstep run with every agent on the
//! world's host.
//!
//! Why: iceoryx2 gives a subscriber one queue per publisher and looks at them from the first on
//! every `receive`, so when every agent reads the shared broadcast service of a team of N, each
//! broadcast sample costs every receiver about N / 2 looks, and the team O(N^2) per control
//! tick (docs/performance.md, "Where a large lockstep run spends its CPU"). Relayed, the agents
//! still publish on the shared service, but only the world (and the trial recorder) read it;
//! once per control tick, when every agent has answered, the world copies what arrived onto a
//! board in shared memory, and each agent reads the board.
//!
//! The board is one file per type and run (`/dev/shm/<run prefix><type>-relay`), written by the
//! world alone: a header word `generation << 24 | count`, then `count` slots, each an envelope
//! with a stamp (`2 * generation` once written, odd while being written). The world writes
//! only after every agent answered the tick before, when none is reading, so the stamps only
//! matter for an agent the world stopped waiting for (dropped): a slot whose stamp is not its
//! generation's, before or after the copy, is counted lost, never handed on. A pub-sub relay
//! would give every agent its own queue of a whole tick's samples, and iceoryx2 sizes the
//! world's segment and every connection for all of them full: 687 MiB of /dev/shm and 30 s of
//! start-up at 128 agents. The board is one copy for the whole team.
//!
//! Nothing changes for the messages: the relay copies each envelope as it is (sender, sequence
//! numbers, receivers, delivery time), each sender's samples in their order, and everything
//! sent during a control tick is relayed before the next tick is published, when the agents
//! would have read it anyway (a lockstep message is due one control tick after it was sent).
//! The inbox orders what it holds by (delivery time, sender, sequence), so an agent hands its
//! core the same messages in the same order either way. Unicasts keep their direct lanes (one
//! receiver, polled only when posted).

use crate::node::BusNode;
use crate::services::{BusError, Channel, run_prefix_in};
use crate::shm::Mapping;
use crate::subscriber::Subscriber;
use crate::wire::Envelope;
use core::sync::atomic::{AtomicU64, Ordering};

/// Bits of the header word that hold the count (the rest is the generation).
const COUNT_BITS: u32 = 24;
/// The header's cache line, before the slots.
const HEADER_BYTES: usize = 64;

/// One relayed envelope and the generation it belongs to.
#[repr(C)]
struct Slot<P: Channel> {
    stamp: AtomicU64,
    envelope: Envelope<P>,
}

/// A mapping of one type's board (see the module doc).
struct Board<P: Channel> {
    header: *const AtomicU64,
    slots: *mut Slot<P>,
    capacity: usize,
    /// Keeps `header` and `slots` mapped.
    _map: Mapping,
}

// SAFETY: the pointers are into `_map`, a MAP_SHARED mapping that lives as long as the board
// and belongs to no thread; other processes access it concurrently anyway, under the stamps.
unsafe impl<P: Channel> Send for Board<P> {}

impl<P: Channel> Board<P> {
    /// Open (or create) the board of `P` for run `run_id` with a team of `team`.
    fn open(run_id: u64, team: usize) -> Result<Self, BusError> {
        let spec = P::RELAY.ok_or_else(|| BusError::new("relay", "the type has no relay"))?;
        let capacity = spec.capacity.of(team).min((1 << COUNT_BITS) - 1);
        let name = board_name(run_id, spec.name);
        assert!(
            HEADER_BYTES.is_multiple_of(core::mem::align_of::<Slot<P>>()),
            "slots aligned after the header"
        );
        let len = HEADER_BYTES + capacity * core::mem::size_of::<Slot<P>>();
        let map = Mapping::open(&name, len, &format!("relay board /dev/shm/{name}"))?;
        // SAFETY: the slots start HEADER_BYTES into the page-aligned mapping of `len` bytes, a
        // multiple of their alignment; all-zero bytes are a valid header and stamps (atomics).
        let slots = unsafe { map.base().add(HEADER_BYTES).cast() };
        Ok(Board { header: map.base().cast(), slots, capacity, _map: map })
    }

    fn header(&self) -> &AtomicU64 {
        // SAFETY: the first word of the live mapping, 8-byte aligned (page-aligned mapping).
        unsafe { &*self.header }
    }

    fn slot(&self, i: usize) -> *mut Slot<P> {
        assert!(i < self.capacity, "slot {i} of {}", self.capacity);
        // SAFETY: in bounds of the mapping (asserted); Slot's alignment divides the offset.
        unsafe { self.slots.add(i) }
    }
}

/// The shared-memory name of `P`'s board in run `run_id` on this host.
fn board_name(run_id: u64, relay: &str) -> String {
    format!("{}{relay}", run_prefix_in(run_id, crate::hosts::local_host()))
}

/// One type's relay: the world's subscriber on the shared service and its board.
pub struct Relay<P: Channel> {
    from: Subscriber<P>,
    to: Board<P>,
    generation: u64,
    dropped: u64,
}

impl BusNode {
    /// The relay of `P`'s broadcasts (the world opens it; see the module doc).
    pub fn relay<P: Channel>(&self) -> Result<Relay<P>, BusError> {
        let to = Board::open(self.run_id(), self.team())?;
        Ok(Relay { from: self.subscriber::<P>()?, to, generation: 0, dropped: 0 })
    }

    /// The reader of the world's relay of `P` (an agent's relay inbox reads it).
    pub(crate) fn relay_reader<P: Channel>(&self) -> Result<RelayReader<P>, BusError> {
        Ok(RelayReader { board: Board::open(self.run_id(), self.team())?, seen: 0 })
    }
}

impl<P: Channel> Relay<P> {
    /// Put on the board, unchanged, every sample of this run broadcast since the last call (the
    /// board's previous contents go, unless nothing came: an empty call leaves the board as it
    /// was, so that a generation the agents have not read yet is not lost to one that brings
    /// nothing); returns how many. Call it only when no agent is reading: after every agent
    /// answered the control tick.
    pub fn forward(&mut self) -> Result<usize, BusError> {
        let generation = self.generation + 1;
        let mut count = 0;
        while let Some(sample) = self.from.port.receive().map_err(|e| BusError::new("receive", e))? {
            let envelope = sample.payload();
            if envelope.header.run_id != self.from.run_id {
                continue;
            }
            if count == self.to.capacity {
                // Its receivers count it lost from the gap in the sender's numbers.
                self.dropped += 1;
                continue;
            }
            let slot = self.to.slot(count);
            // SAFETY: the world is the board's only writer and `slot` is in bounds; readers
            // take the envelope only with the stamp set after the copy (Release).
            unsafe {
                (*slot).stamp.store(2 * generation - 1, Ordering::Relaxed);
                core::sync::atomic::fence(Ordering::Release);
                envelope.copy_to(&mut (*slot).envelope);
                (*slot).stamp.store(2 * generation, Ordering::Release);
            }
            count += 1;
        }
        if count > 0 {
            self.to.header().store(generation << COUNT_BITS | count as u64, Ordering::Release);
            self.generation = generation;
        }
        Ok(count)
    }

    /// Samples that did not fit on the board (none in a healthy run: it holds as many as the
    /// world's queues from every sender can).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// An agent's view of one type's board: [`RelayReader::begin`] a generation not read yet, then
/// [`RelayReader::entry`] each of its slots.
pub(crate) struct RelayReader<P: Channel> {
    board: Board<P>,
    /// The generation read last (or being read).
    seen: u64,
}

impl<P: Channel> RelayReader<P> {
    /// How many envelopes the board holds of a generation not read yet (0: nothing new), and
    /// whether a generation was skipped (written over before this reader looked: its envelopes
    /// are lost; an agent reads every control tick, so only a late one skips).
    pub(crate) fn begin(&mut self) -> (usize, bool) {
        let word = self.board.header().load(Ordering::Acquire);
        let generation = word >> COUNT_BITS;
        if generation == self.seen {
            return (0, false);
        }
        let skipped = self.seen != 0 && generation != self.seen + 1;
        self.seen = generation;
        (((word & ((1 << COUNT_BITS) - 1)) as usize).min(self.board.capacity), skipped)
    }

    /// Slot `i` of the generation begun, unless the world has begun writing another over it.
    pub(crate) fn entry(&self, i: usize) -> Option<BoardEntry<'_, P>> {
        // SAFETY: `slot` is in bounds of the live mapping and its stamp is an atomic.
        let slot = unsafe { &*self.board.slot(i) };
        (slot.stamp.load(Ordering::Acquire) == 2 * self.seen)
            .then_some(BoardEntry { slot, stamp: 2 * self.seen })
    }
}

/// One envelope on a board, written whole when it was taken.
pub(crate) struct BoardEntry<'a, P: Channel> {
    slot: &'a Slot<P>,
    stamp: u64,
}

impl<P: Channel> BoardEntry<'_, P> {
    pub(crate) fn envelope(&self) -> &Envelope<P> {
        &self.slot.envelope
    }

    /// Whether the envelope is still the one stamped when the entry was taken: false only if
    /// the world began the next generation meanwhile (this reader was too late), and then what
    /// was copied from [`BoardEntry::envelope`] must be dropped.
    pub(crate) fn still_whole(&self) -> bool {
        core::sync::atomic::fence(Ordering::Acquire);
        self.slot.stamp.load(Ordering::Relaxed) == self.stamp
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{AgentSet, Coordination, WORLD};
    use scenario::time::SimTime;

    #[test]
    fn a_reader_late_for_its_generation_takes_nothing_the_world_wrote_over() {
        let run = (std::process::id() as u64) << 20 | 0x7e1;
        let world = BusNode::open_in_team(run, 2, WORLD).unwrap();
        let mut relay = world.relay::<Coordination>().unwrap();
        let sender = BusNode::open_in_team(run, 2, 0).unwrap();
        let mut out = sender.publisher::<Coordination>().unwrap();
        let reader_node = BusNode::open_in_team(run, 2, 1).unwrap();
        let mut reader = reader_node.relay_reader::<Coordination>().unwrap();
        let mut send = |n: u64| {
            for tick in 0..n {
                out.send(&Coordination::Heartbeat { tick }, AgentSet::one(1), SimTime(0), SimTime(0))
                    .unwrap();
            }
        };
        send(3);
        assert_eq!(relay.forward().unwrap(), 3);
        assert_eq!(reader.begin(), (3, false));
        assert_eq!(reader.begin(), (0, false), "a generation is read once");
        {
            let first = reader.entry(0).expect("written whole");
            assert!(first.still_whole());
            // The world writes the next generation over the first two slots meanwhile.
            send(2);
            assert_eq!(relay.forward().unwrap(), 2);
            assert!(!first.still_whole(), "a copy taken while the slot was written over is not whole");
        }
        assert!(reader.entry(1).is_none(), "a slot of the next generation is not this one's");
        assert!(reader.entry(2).is_some(), "a slot not written over is still this generation's");
        assert_eq!(reader.begin(), (2, false));
        assert!((0..2).all(|i| reader.entry(i).is_some_and(|e| e.still_whole())));
        // A forward with nothing to relay keeps the board: the agents have not read it yet.
        assert_eq!(relay.forward().unwrap(), 0);
        assert_eq!(reader.begin(), (0, false));
        // Two generations written before the reader looks: the first one's envelopes are lost.
        send(1);
        relay.forward().unwrap();
        send(1);
        relay.forward().unwrap();
        assert_eq!(reader.begin(), (1, true));
        drop((reader, reader_node, out, sender, relay, world));
        let left = crate::cleanup::remove_run(run).unwrap();
        assert!(left.is_empty(), "{left:?}");
    }
}
