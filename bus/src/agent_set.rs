//! [`AgentSet`]: a fixed-width set of agent ids, the receiver mask of every sample's header and
//! the team, host and sender masks of every process.
//!
//! Choice: 128 bits (two `u64` words). A team of 128 is what the bench verifies end to end
//! (docs/performance.md), and at 128 bits the [`crate::wire::Header`] is exactly one 64-byte
//! cache line (56 bytes with a `u64` mask); 256 bits would make it 80 bytes, two lines, for
//! teams nobody has run. The width is [`AGENT_SET_WORDS`]: raising it is one constant, and the
//! wire fingerprint ([`crate::wire::layout_fingerprint`]) changes with it.
//!
//! Plain `#[repr(C)]` words, `Copy`, all-zero = empty (a valid zeroed payload, see
//! [`crate::wire::Payload`]); every operation is allocation-free (per-tick paths use them).

use core::fmt;
use core::ops::{BitAnd, BitAndAssign, BitOr, BitOrAssign, Not};

use iceoryx2::prelude::ZeroCopySend;

/// Words of an [`AgentSet`].
pub const AGENT_SET_WORDS: usize = 2;
/// Agents an [`AgentSet`] can hold: ids `0..AGENT_SET_CAPACITY`.
pub const AGENT_SET_CAPACITY: usize = 64 * AGENT_SET_WORDS;

/// A set of agent ids below [`AGENT_SET_CAPACITY`] (bit `i % 64` of word `i / 64` = agent `i`).
#[derive(Clone, Copy, Default, PartialEq, Eq, Hash, ZeroCopySend)]
#[repr(C)]
pub struct AgentSet {
    words: [u64; AGENT_SET_WORDS],
}

impl AgentSet {
    /// No agent.
    pub const EMPTY: AgentSet = AgentSet { words: [0; AGENT_SET_WORDS] };
    /// Every agent id the set can hold.
    pub const FULL: AgentSet = AgentSet { words: [u64::MAX; AGENT_SET_WORDS] };

    /// The set of `agent` alone; empty for an id the set cannot hold (the world, the harness).
    pub const fn one(agent: u32) -> AgentSet {
        let mut set = AgentSet::EMPTY;
        if (agent as usize) < AGENT_SET_CAPACITY {
            set.words[agent as usize / 64] = 1 << (agent % 64);
        }
        set
    }

    /// Agents `0..n` (a team of `n`; `n` past the capacity gives the full set).
    pub const fn first(n: usize) -> AgentSet {
        let mut set = AgentSet::EMPTY;
        let mut w = 0;
        while w < AGENT_SET_WORDS {
            let below = n.saturating_sub(64 * w);
            set.words[w] = if below >= 64 { u64::MAX } else { (1u64 << below) - 1 };
            w += 1;
        }
        set
    }

    /// The set as its words (word `k` holds agents `64k..64k+64`).
    pub const fn words(&self) -> [u64; AGENT_SET_WORDS] {
        self.words
    }

    /// The set of the given words (see [`AgentSet::words`]).
    pub const fn from_words(words: [u64; AGENT_SET_WORDS]) -> AgentSet {
        AgentSet { words }
    }

    pub const fn contains(&self, agent: u32) -> bool {
        (agent as usize) < AGENT_SET_CAPACITY && self.words[agent as usize / 64] & (1 << (agent % 64)) != 0
    }

    /// Add `agent`; an id the set cannot hold is ignored (returns whether it was added).
    pub fn insert(&mut self, agent: u32) -> bool {
        let added = (agent as usize) < AGENT_SET_CAPACITY && !self.contains(agent);
        *self |= AgentSet::one(agent);
        added
    }

    pub fn remove(&mut self, agent: u32) {
        *self &= !AgentSet::one(agent);
    }

    pub const fn is_empty(&self) -> bool {
        let mut w = 0;
        while w < AGENT_SET_WORDS {
            if self.words[w] != 0 {
                return false;
            }
            w += 1;
        }
        true
    }

    /// How many agents the set holds.
    pub fn len(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The lowest agent id in the set.
    pub fn lowest(&self) -> Option<u32> {
        self.iter().next()
    }

    /// The agent, if the set holds exactly one.
    pub fn single(&self) -> Option<u32> {
        let mut it = self.iter();
        match (it.next(), it.next()) {
            (Some(a), None) => Some(a),
            _ => None,
        }
    }

    /// Whether the two sets share an agent.
    pub fn intersects(&self, other: &AgentSet) -> bool {
        !(*self & *other).is_empty()
    }

    /// The agents of `self` that are not in `other`.
    pub fn without(self, other: AgentSet) -> AgentSet {
        self & !other
    }

    /// The agents, ascending.
    pub fn iter(&self) -> Agents {
        Agents { words: self.words, word: 0 }
    }
}

/// The agents of an [`AgentSet`], ascending (see [`AgentSet::iter`]).
#[derive(Clone, Debug)]
pub struct Agents {
    words: [u64; AGENT_SET_WORDS],
    word: usize,
}

impl Iterator for Agents {
    type Item = u32;
    fn next(&mut self) -> Option<u32> {
        while self.word < AGENT_SET_WORDS {
            let w = &mut self.words[self.word];
            if *w != 0 {
                let bit = w.trailing_zeros();
                *w &= *w - 1;
                return Some(self.word as u32 * 64 + bit);
            }
            self.word += 1;
        }
        None
    }
}

impl IntoIterator for AgentSet {
    type Item = u32;
    type IntoIter = Agents;
    fn into_iter(self) -> Agents {
        self.iter()
    }
}

impl FromIterator<u32> for AgentSet {
    fn from_iter<I: IntoIterator<Item = u32>>(iter: I) -> AgentSet {
        let mut set = AgentSet::EMPTY;
        for a in iter {
            set.insert(a);
        }
        set
    }
}

impl BitOr for AgentSet {
    type Output = AgentSet;
    fn bitor(mut self, rhs: AgentSet) -> AgentSet {
        self |= rhs;
        self
    }
}

impl BitOrAssign for AgentSet {
    fn bitor_assign(&mut self, rhs: AgentSet) {
        for (a, b) in self.words.iter_mut().zip(rhs.words) {
            *a |= b;
        }
    }
}

impl BitAnd for AgentSet {
    type Output = AgentSet;
    fn bitand(mut self, rhs: AgentSet) -> AgentSet {
        self &= rhs;
        self
    }
}

impl BitAndAssign for AgentSet {
    fn bitand_assign(&mut self, rhs: AgentSet) {
        for (a, b) in self.words.iter_mut().zip(rhs.words) {
            *a &= b;
        }
    }
}

/// The complement within the set's capacity.
impl Not for AgentSet {
    type Output = AgentSet;
    fn not(mut self) -> AgentSet {
        for w in &mut self.words {
            *w = !*w;
        }
        self
    }
}

/// As the list of its agents: `{0, 3, 127}`.
impl fmt::Debug for AgentSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_contains_remove_and_count_reach_every_word() {
        let mut set = AgentSet::EMPTY;
        assert!(set.is_empty() && set.lowest().is_none());
        for a in [0, 1, 63, 64, 65, 127] {
            assert!(set.insert(a), "agent {a} is new");
            assert!(!set.insert(a), "agent {a} is there already");
        }
        assert!([0, 1, 63, 64, 65, 127].iter().all(|&a| set.contains(a)));
        assert!(!set.contains(2) && !set.contains(62) && !set.contains(66) && !set.contains(126));
        assert_eq!(set.len(), 6);
        set.remove(64);
        assert!(!set.contains(64) && set.contains(63) && set.contains(65) && set.len() == 5);
        // Ids the set cannot hold: never in it, never added (the world and the harness).
        let cap = AGENT_SET_CAPACITY as u32;
        assert!(!set.insert(cap) && !set.contains(cap) && !set.contains(u32::MAX));
        assert_eq!(AgentSet::one(cap), AgentSet::EMPTY);
        assert_eq!(set.len(), 5);
    }

    #[test]
    fn iteration_is_ascending_across_words() {
        let ids = [127, 3, 64, 0, 99, 63];
        let set: AgentSet = ids.into_iter().collect();
        assert_eq!(set.iter().collect::<Vec<_>>(), [0, 3, 63, 64, 99, 127]);
        assert_eq!(set.lowest(), Some(0));
        assert_eq!(AgentSet::one(100).iter().collect::<Vec<_>>(), [100]);
        assert_eq!(AgentSet::FULL.iter().count(), AGENT_SET_CAPACITY);
        assert!(AgentSet::FULL.iter().eq(0..AGENT_SET_CAPACITY as u32));
        assert_eq!(format!("{set:?}"), "{0, 3, 63, 64, 99, 127}");
    }

    #[test]
    fn first_n_is_a_team_of_n() {
        for n in [0, 1, 4, 63, 64, 65, 100, 127, 128] {
            let team = AgentSet::first(n);
            assert_eq!(team.len(), n, "team of {n}");
            assert!(team.iter().eq(0..n as u32), "team of {n}");
        }
        assert_eq!(AgentSet::first(1000), AgentSet::FULL);
        assert_eq!(AgentSet::first(AGENT_SET_CAPACITY), AgentSet::FULL);
    }

    #[test]
    fn set_algebra_and_single_members() {
        let a: AgentSet = [1, 70, 100].into_iter().collect();
        let b: AgentSet = [70, 5].into_iter().collect();
        assert_eq!((a | b).iter().collect::<Vec<_>>(), [1, 5, 70, 100]);
        assert_eq!((a & b).iter().collect::<Vec<_>>(), [70]);
        assert_eq!(a.without(b).iter().collect::<Vec<_>>(), [1, 100]);
        assert!(a.intersects(&b) && !a.intersects(&AgentSet::one(5)));
        assert_eq!((!a).len(), AGENT_SET_CAPACITY - 3);
        assert!(!(!a).contains(70) && (!a).contains(71));
        assert_eq!((a & b).single(), Some(70));
        assert_eq!(AgentSet::one(127).single(), Some(127));
        assert_eq!(a.single(), None);
        assert_eq!(AgentSet::EMPTY.single(), None);
        assert_eq!(AgentSet::from_words(a.words()), a);
        assert_eq!(AgentSet::first(10).without(AgentSet::one(3)).len(), 9);
    }

    #[test]
    fn all_zero_is_empty_and_the_layout_is_plain_words() {
        // SAFETY: plain integers; the wire relies on all-zero being the empty set.
        let zeroed: AgentSet = unsafe { core::mem::zeroed() };
        assert_eq!(zeroed, AgentSet::EMPTY);
        assert_eq!(core::mem::size_of::<AgentSet>(), 8 * AGENT_SET_WORDS);
        assert_eq!(core::mem::align_of::<AgentSet>(), 8);
        const _: () = assert!(AGENT_SET_CAPACITY >= 128, "issue 22: teams of at least 128 agents");
    }
}
