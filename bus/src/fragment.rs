//! Messages bigger than one sample: the sender splits them into consecutive fragments of the
//! same fixed-size payload type, the receiver joins them again, per sender, in order.
//!
//! Two messages grow with the scenario: a task completion (one arc update per arc driven) and an
//! idleness table (one entry per vertex). Their samples keep a fixed size
//! ([`MAX_ARC_OBSERVATIONS`] arcs, [`MAX_IDLENESS_VERTICES`] entries) because iceoryx2 gives
//! every subscriber of a publisher `buffer_size` slots of that size: a bigger slot would cost
//! every run, a 40-vertex one too, for the rare big message.
//!
//! The rules, which the receiver relies on:
//! - a message that fits one sample is one sample, the same as without fragments;
//! - the fragments of one message are published one after the other, by one call
//!   ([`crate::Publisher::send_parts_with_faults`]), with one fault plan: each receiver gets all
//!   of them or none, each at the same delivery time and copy number, so its inbox (ordered by
//!   delivery time, sender, sequence number) releases them consecutively;
//! - hence anything else from the same sender between two fragments of a message, a missing
//!   part number, or a part without its first means a fragment was lost (a full queue: the
//!   inbox counts the gap in [`crate::Inbox::overflowed`]): the whole message is discarded and
//!   counted once in [`Joiner::discarded`].

use crate::wire::{
    Coordination, Envelope, IdlenessBroadcast, MAX_ARC_OBSERVATIONS, MAX_IDLENESS_PARTS,
    MAX_IDLENESS_VERTICES, MAX_PARTICIPANTS, Payload, WireArc,
};

/// Reusable fragment buffers of one payload type: filled by the split functions, read as a
/// slice. Slots are kept across messages, so a steady sender allocates nothing.
pub struct Parts<P: Payload> {
    slots: Vec<P>,
    len: usize,
}

impl<P: Payload> Parts<P> {
    /// Room for `n` fragments before the first growth.
    pub fn with_capacity(n: usize) -> Self {
        Parts { slots: Vec::with_capacity(n), len: 0 }
    }
    pub fn clear(&mut self) {
        self.len = 0;
    }
    pub fn as_slice(&self) -> &[P] {
        &self.slots[..self.len]
    }
    /// The next slot, holding whatever an earlier message left there (overwrite it whole).
    pub fn next_slot(&mut self) -> &mut P {
        if self.len == self.slots.len() {
            // SAFETY: the `Payload` contract makes the all-zero bit pattern a valid value.
            self.slots.push(unsafe { core::mem::zeroed() });
        }
        self.len += 1;
        &mut self.slots[self.len - 1]
    }
}

/// The samples of a task completion with `n` arcs (`arc(i)` is the i-th), into `parts`
/// (cleared first): one [`Coordination::Complete`] when `n <= MAX_ARC_OBSERVATIONS`, else that
/// sample with its first arcs and the message's `count`, then [`Coordination::CompleteMore`]
/// parts 1, 2, ...
pub fn split_complete(
    task: u32,
    visited_at_us: u64,
    waiting_time: f64,
    n: usize,
    arc: impl Fn(usize) -> WireArc,
    parts: &mut Parts<Coordination>,
) {
    parts.clear();
    let count = u32::try_from(n).unwrap_or(u32::MAX);
    let first = parts.next_slot();
    *first = Coordination::Complete {
        task,
        count,
        visited_at_us,
        waiting_time,
        arcs: [WireArc::default(); MAX_ARC_OBSERVATIONS],
    };
    if let Coordination::Complete { arcs, .. } = first {
        for (i, w) in arcs.iter_mut().enumerate().take(n) {
            *w = arc(i);
        }
    }
    let mut start = MAX_ARC_OBSERVATIONS;
    let mut part = 1u32;
    while start < n {
        let len = (n - start).min(MAX_ARC_OBSERVATIONS);
        let slot = parts.next_slot();
        *slot = Coordination::CompleteMore {
            task,
            part,
            count: len as u32,
            arcs: [WireArc::default(); MAX_ARC_OBSERVATIONS],
        };
        if let Coordination::CompleteMore { arcs, .. } = slot {
            for (k, w) in arcs[..len].iter_mut().enumerate() {
                *w = arc(start + k);
            }
        }
        start += len;
        part += 1;
    }
}

/// The table is larger than [`crate::wire::MAX_IDLENESS_TABLE`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TableTooLarge {
    pub vertices: usize,
}

impl std::fmt::Display for TableTooLarge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "an idleness table of {} vertices does not fit {MAX_IDLENESS_PARTS} samples of {MAX_IDLENESS_VERTICES}",
            self.vertices
        )
    }
}

impl std::error::Error for TableTooLarge {}

/// The samples of an idleness table, into `parts` (cleared first): one sample when it fits,
/// else `ceil(len / MAX_IDLENESS_VERTICES)` parts in order.
pub fn split_idleness(
    next: u32,
    values: &[u32],
    parts: &mut Parts<IdlenessBroadcast>,
) -> Result<(), TableTooLarge> {
    parts.clear();
    let n = values.len().div_ceil(MAX_IDLENESS_VERTICES).max(1);
    if n > MAX_IDLENESS_PARTS {
        return Err(TableTooLarge { vertices: values.len() });
    }
    for part in 0..n {
        let chunk = &values[(part * MAX_IDLENESS_VERTICES).min(values.len())..]
            [..(values.len() - (part * MAX_IDLENESS_VERTICES).min(values.len())).min(MAX_IDLENESS_VERTICES)];
        let slot = parts.next_slot();
        slot.next = next;
        slot.count = chunk.len() as u16;
        slot.part = part as u8;
        slot.more = (n - 1 - part) as u8;
        // Only the valid entries are written: the rest is never read (`used_len`).
        slot.idleness_ms[..chunk.len()].copy_from_slice(chunk);
    }
    Ok(())
}

/// A task completion as the receiver sees it, whole (from one sample or joined).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Completion<'a> {
    pub task: u32,
    pub visited_at_us: u64,
    pub waiting_time: f64,
    pub arcs: &'a [WireArc],
}

/// An idleness table as the receiver sees it, whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Table<'a> {
    pub next: u32,
    pub idleness_ms: &'a [u32],
}

/// What one coordination sample gave the receiver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Joined<'a> {
    /// A sample that is a whole message and not a task completion.
    Sample(&'a Coordination),
    /// A whole task completion.
    Completion(Completion<'a>),
    /// A fragment, held until its message is whole (or discarded).
    Held,
}

/// One sender's message being joined.
#[derive(Default)]
enum State {
    #[default]
    Idle,
    /// Parts `0..next_part` of the message `key` (a completion's task, a table's `next`) are in.
    Joining { key: u32, next_part: u32, total: usize },
    /// The rest of `key`'s message, already counted as discarded, is skipped (`part`: the last
    /// part seen; a part not after it starts another message).
    Skipping { key: u32, part: u32 },
}

/// A continuation fragment's items and what it says of its message.
struct Fragment<'a, T> {
    items: &'a [T],
    chunk: usize,
    total: Option<usize>,
    last: bool,
}

/// One sender's join state and buffers (kept across messages: steady joins allocate nothing).
#[derive(Default)]
struct Slot<T> {
    state: State,
    head: (u64, f64),
    items: Vec<T>,
}

/// Joins fragmented messages per sender, for one service (one joiner per inbox).
pub struct Joiner<T> {
    slots: Vec<Slot<T>>,
    discarded: u64,
}

impl<T: Copy> Default for Joiner<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy> Joiner<T> {
    /// State for every participant id of the bus.
    pub fn new() -> Self {
        Joiner {
            slots: (0..MAX_PARTICIPANTS)
                .map(|_| Slot { state: State::Idle, head: (0, 0.0), items: Vec::new() })
                .collect(),
            discarded: 0,
        }
    }

    /// Messages discarded because a fragment of theirs never arrived (counted once each).
    pub fn discarded(&self) -> u64 {
        self.discarded
    }

    /// Messages whose fragments are still being joined (counted as discarded by [`Joiner::finish`]).
    pub fn pending(&self) -> usize {
        self.slots.iter().filter(|s| matches!(s.state, State::Joining { .. })).count()
    }

    /// The end of the stream: a message still missing fragments will not get them.
    pub fn finish(&mut self) {
        for slot in &mut self.slots {
            if let State::Joining { .. } = slot.state {
                self.discarded += 1;
            }
            slot.state = State::Idle;
        }
    }

    /// Something other than the next fragment came from `sender`: a message being joined lost
    /// its tail.
    fn interrupt(&mut self, sender: usize) {
        if let Some(slot) = self.slots.get_mut(sender)
            && let State::Joining { key, next_part, .. } = slot.state
        {
            self.discarded += 1;
            // Its parts still to come are skipped, not counted again.
            slot.state = State::Skipping { key, part: next_part - 1 };
        }
    }

    /// A first fragment of a message of `total` items from `sender`: start joining it.
    fn start(&mut self, sender: usize, key: u32, total: usize, head: (u64, f64), items: &[T]) {
        self.interrupt(sender);
        match self.slots.get_mut(sender) {
            Some(slot) => {
                slot.items.clear();
                slot.items.extend_from_slice(items);
                slot.head = head;
                slot.state = State::Joining { key, next_part: 1, total };
            }
            // A sender outside the bus's ids: nowhere to join it.
            None => self.discarded += 1,
        }
    }

    /// Fragment `part` of `key` from `sender`, `chunk` the items a sample holds (every part
    /// but the last is full), `total` the message's size if this fragment says it, `last` if
    /// this fragment says it ends the message: true once the message is whole (read it with
    /// [`Joiner::whole`]).
    fn more(&mut self, sender: usize, key: u32, part: u32, frag: Fragment<'_, T>) -> bool {
        let Some(slot) = self.slots.get_mut(sender) else {
            self.discarded += 1;
            return false;
        };
        match slot.state {
            State::Joining { key: k, next_part, total }
                if k == key
                    && next_part == part
                    && slot.items.len() == part as usize * frag.chunk
                    && frag.total.is_none_or(|t| t == total)
                    && slot.items.len() + frag.items.len() <= total =>
            {
                slot.items.extend_from_slice(frag.items);
                if frag.last || slot.items.len() == total {
                    slot.state = State::Idle;
                    return true;
                }
                slot.state = State::Joining { key, next_part: part + 1, total };
                false
            }
            // Later parts of a message already counted lost.
            State::Skipping { key: k, part: p } if k == key && part > p => {
                slot.state = State::Skipping { key, part };
                false
            }
            State::Joining { .. } | State::Skipping { .. } | State::Idle => {
                // A missing fragment: this message is lost, and so is another one being joined.
                if let State::Joining { key: k, .. } = slot.state
                    && k != key
                {
                    self.discarded += 1;
                }
                self.discarded += 1;
                slot.state = State::Skipping { key, part };
                false
            }
        }
    }

    fn whole(&self, sender: usize) -> (&[T], (u64, f64)) {
        let slot = &self.slots[sender];
        (&slot.items, slot.head)
    }
}

impl Joiner<WireArc> {
    /// Take one coordination sample (in delivery order): a whole message, or a fragment held.
    pub fn push<'a>(&'a mut self, env: &'a Envelope<Coordination>) -> Joined<'a> {
        let sender = env.header.sender as usize;
        match &env.payload {
            Coordination::Complete { task, count, visited_at_us, waiting_time, arcs } => {
                let total = *count as usize;
                if total <= MAX_ARC_OBSERVATIONS {
                    self.interrupt(sender);
                    let (task, visited_at_us, waiting_time) = (*task, *visited_at_us, *waiting_time);
                    return Joined::Completion(Completion {
                        task,
                        visited_at_us,
                        waiting_time,
                        arcs: &arcs[..total],
                    });
                }
                self.start(sender, *task, total, (*visited_at_us, *waiting_time), arcs);
                Joined::Held
            }
            Coordination::CompleteMore { task, part, count, arcs } => {
                let n = (*count as usize).min(MAX_ARC_OBSERVATIONS);
                let frag =
                    Fragment { items: &arcs[..n], chunk: MAX_ARC_OBSERVATIONS, total: None, last: false };
                if !self.more(sender, *task, *part, frag) {
                    return Joined::Held;
                }
                let (arcs, (visited_at_us, waiting_time)) = self.whole(sender);
                Joined::Completion(Completion { task: *task, visited_at_us, waiting_time, arcs })
            }
            other => {
                self.interrupt(sender);
                Joined::Sample(other)
            }
        }
    }
}

impl Joiner<u32> {
    /// Take one idleness sample (in delivery order): the whole table once its last part is in.
    pub fn push_table<'a>(&'a mut self, env: &'a Envelope<IdlenessBroadcast>) -> Option<Table<'a>> {
        let sender = env.header.sender as usize;
        let t = &env.payload;
        let values = t.idleness_ms();
        if t.part == 0 && t.more == 0 {
            self.interrupt(sender);
            return Some(Table { next: t.next, idleness_ms: values });
        }
        // The table's length is known once its last part is in: at most this many entries.
        let total = (t.part as usize + t.more as usize + 1) * MAX_IDLENESS_VERTICES;
        if t.part == 0 {
            self.start(sender, t.next, total, (0, 0.0), values);
            return None;
        }
        let frag =
            Fragment { items: values, chunk: MAX_IDLENESS_VERTICES, total: Some(total), last: t.more == 0 };
        if !self.more(sender, t.next, t.part as u32, frag) {
            return None;
        }
        let (items, _) = self.whole(sender);
        Some(Table { next: t.next, idleness_ms: items })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Header, MAX_IDLENESS_TABLE};

    fn arc(i: usize) -> WireArc {
        WireArc { arc: i as u32, a: i as u64, b: 2 * i as u64 + 1, last: 3, phi: 4 * i as u64 }
    }

    fn envelopes<P: Payload>(sender: u32, parts: &Parts<P>) -> Vec<Envelope<P>> {
        parts
            .as_slice()
            .iter()
            .map(|&payload| Envelope { header: Header { sender, ..Header::default() }, payload })
            .collect()
    }

    fn completion(sender: u32, task: u32, n: usize) -> Vec<Envelope<Coordination>> {
        let mut parts = Parts::with_capacity(1);
        split_complete(task, 1_000 + task as u64, 2.5, n, arc, &mut parts);
        envelopes(sender, &parts)
    }

    fn table(sender: u32, next: u32, n: usize) -> Vec<Envelope<IdlenessBroadcast>> {
        let values: Vec<u32> = (0..n as u32).map(|v| v * 7 + next).collect();
        let mut parts = Parts::with_capacity(1);
        split_idleness(next, &values, &mut parts).expect("fits");
        envelopes(sender, &parts)
    }

    /// Feed `samples` in order; the whole completions, as (sender, task, arc count).
    fn join(joiner: &mut Joiner<WireArc>, samples: &[Envelope<Coordination>]) -> Vec<(u32, u32, usize)> {
        let mut whole = Vec::new();
        for env in samples {
            if let Joined::Completion(c) = joiner.push(env) {
                let want: Vec<WireArc> = (0..c.arcs.len()).map(arc).collect();
                assert_eq!(c.arcs, &want[..], "arcs intact, in order");
                assert_eq!((c.visited_at_us, c.waiting_time), (1_000 + c.task as u64, 2.5));
                whole.push((env.header.sender, c.task, c.arcs.len()));
            }
        }
        whole
    }

    #[test]
    fn completions_of_every_size_round_trip_and_only_big_ones_are_fragmented() {
        for (n, samples) in
            [(0, 1), (1, 1), (MAX_ARC_OBSERVATIONS, 1), (MAX_ARC_OBSERVATIONS + 1, 2), (1000, 32)]
        {
            let sent = completion(3, 9, n);
            assert_eq!(sent.len(), samples, "{n} arcs");
            if n <= MAX_ARC_OBSERVATIONS {
                // One sample, the very one a plain completion is.
                let arcs: Vec<WireArc> = (0..n).map(arc).collect();
                assert_eq!(sent[0].payload, Coordination::complete(9, 1_009, 2.5, &arcs));
                assert_eq!(
                    sent[0].used_len(),
                    Envelope { header: Header::default(), payload: sent[0].payload }.used_len()
                );
            }
            let mut joiner = Joiner::new();
            assert_eq!(join(&mut joiner, &sent), vec![(3, 9, n)], "{n} arcs");
            assert_eq!((joiner.discarded(), joiner.pending()), (0, 0));
        }
    }

    #[test]
    fn idleness_tables_of_every_size_round_trip() {
        for (n, samples) in
            [(0, 1), (1, 1), (MAX_IDLENESS_VERTICES, 1), (MAX_IDLENESS_VERTICES + 1, 2), (2000, 4)]
        {
            let sent = table(2, 11, n);
            assert_eq!(sent.len(), samples, "{n} vertices");
            let mut joiner = Joiner::new();
            let mut got = Vec::new();
            for env in &sent {
                if let Some(t) = joiner.push_table(env) {
                    got.push((t.next, t.idleness_ms.to_vec()));
                }
            }
            let want: Vec<u32> = (0..n as u32).map(|v| v * 7 + 11).collect();
            assert_eq!(got, vec![(11, want)], "{n} vertices");
            assert_eq!(joiner.discarded(), 0);
        }
        let mut parts = Parts::with_capacity(1);
        assert!(split_idleness(0, &vec![0; MAX_IDLENESS_TABLE], &mut parts).is_ok());
        let too_big = split_idleness(0, &vec![0; MAX_IDLENESS_TABLE + 1], &mut parts);
        assert_eq!(too_big, Err(TableTooLarge { vertices: MAX_IDLENESS_TABLE + 1 }));
    }

    #[test]
    fn a_lost_fragment_discards_its_message_once_and_the_next_message_arrives() {
        let n = 4 * MAX_ARC_OBSERVATIONS; // 4 samples
        for lost in 0..4 {
            let mut samples = completion(1, 5, n);
            samples.remove(lost);
            samples.extend(completion(1, 6, 40));
            let mut joiner = Joiner::new();
            assert_eq!(join(&mut joiner, &samples), vec![(1, 6, 40)], "part {lost} lost");
            assert_eq!(joiner.discarded(), 1, "part {lost} lost: counted once");
        }
        // A message cut short by another message of its sender (a heartbeat here).
        let mut samples = completion(1, 5, n);
        samples.insert(
            2,
            Envelope {
                header: Header { sender: 1, ..Header::default() },
                payload: Coordination::Heartbeat { tick: 1 },
            },
        );
        let mut joiner = Joiner::new();
        let heard: Vec<bool> = samples.iter().map(|e| matches!(joiner.push(e), Joined::Sample(_))).collect();
        assert_eq!(
            heard,
            [false, false, true, false, false],
            "the heartbeat is heard, the rest held or skipped"
        );
        assert_eq!((joiner.discarded(), joiner.pending()), (1, 0));
        // The last part never came: the end of the stream discards it.
        let mut samples = completion(1, 5, n);
        samples.pop();
        let mut joiner = Joiner::new();
        assert!(join(&mut joiner, &samples).is_empty());
        assert_eq!((joiner.discarded(), joiner.pending()), (0, 1));
        joiner.finish();
        assert_eq!((joiner.discarded(), joiner.pending()), (1, 0));
        // The same for an idleness table.
        let mut samples = table(4, 3, 3 * MAX_IDLENESS_VERTICES);
        samples.remove(1);
        samples.extend(table(4, 8, 10));
        let mut joiner = Joiner::new();
        let got: Vec<u32> = samples.iter().filter_map(|e| joiner.push_table(e).map(|t| t.next)).collect();
        assert_eq!((got, joiner.discarded()), (vec![8], 1));
    }

    #[test]
    fn a_duplicated_fragmented_message_arrives_twice_whole() {
        // Both copies' parts, one copy after the other (the inbox's order: seq before copy).
        let once = completion(2, 7, 100);
        let twice: Vec<_> = once.iter().chain(&once).copied().collect();
        let mut joiner = Joiner::new();
        assert_eq!(join(&mut joiner, &twice), vec![(2, 7, 100), (2, 7, 100)]);
        assert_eq!(joiner.discarded(), 0);
    }

    #[test]
    fn interleaved_senders_are_joined_apart() {
        let a = completion(0, 1, 100);
        let b = completion(5, 2, 70);
        let mut mixed = Vec::new();
        for i in 0..a.len().max(b.len()) {
            mixed.extend(a.get(i));
            mixed.extend(b.get(i));
        }
        let mut joiner = Joiner::new();
        assert_eq!(join(&mut joiner, &mixed), vec![(5, 2, 70), (0, 1, 100)]);
        assert_eq!(joiner.discarded(), 0);
        // A sender outside the bus's ids cannot be joined: its big message is counted lost.
        let stranger = completion(u32::MAX, 3, 100);
        assert!(join(&mut joiner, &stranger).is_empty());
        assert!(joiner.discarded() >= 1);
    }

    #[test]
    fn reused_parts_carry_a_small_message_after_a_big_one_intact() {
        let mut parts = Parts::with_capacity(1);
        split_complete(1, 2, 3.0, 100, arc, &mut parts);
        assert_eq!(parts.as_slice().len(), 4);
        split_complete(1, 2, 3.0, 3, arc, &mut parts);
        assert_eq!(parts.as_slice(), &[Coordination::complete(1, 2, 3.0, &[arc(0), arc(1), arc(2)])]);
        let values = vec![5; 1500];
        split_idleness(9, &values, &mut parts_idle()).expect("fits");
        let mut idle = parts_idle();
        split_idleness(9, &values, &mut idle).expect("fits");
        split_idleness(4, &[1, 2], &mut idle).expect("fits");
        assert_eq!(idle.as_slice().len(), 1);
        assert_eq!(
            (idle.as_slice()[0].idleness_ms(), idle.as_slice()[0].part, idle.as_slice()[0].more),
            (&[1, 2][..], 0, 0)
        );
    }

    fn parts_idle() -> Parts<IdlenessBroadcast> {
        Parts::with_capacity(1)
    }
}
