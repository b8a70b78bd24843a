//! The two priority queues of Dijkstra: a 4-ary min-heap of `(cost, vertex)` entries without
//! decrease-key, and a ring of buckets for when the arc costs lie within a small ratio of each
//! other (paths.rs says which runs when).
//!
//! The heap: Dijkstra pushes a vertex again when its distance drops and skips the stale entry when it
//! comes out (paths.rs), so the heap needs no position table. The order is on the cost alone:
//! entries of equal cost come out in an order fixed by the pushes, and the shortest-path tree
//! does not depend on that order (paths.rs, "canonical"). A pop walks the hole left at the root
//! down to a leaf, taking the smallest child at each level without a data-dependent branch,
//! then lifts the last entry into it; the lift is short, because the last entry is large.
//!
//! Capacity: Dijkstra has at most one entry per vertex (the live ones) plus one per improving
//! relaxation (the stale ones), so `reserve(vertices + arcs)` before a query means no query on
//! that graph ever allocates.

use crate::graph::Cost;

/// Most buckets a [`BucketRing`] has (its occupancy is one u64).
pub const MAX_BUCKETS: usize = 64;

/// A ring of `2^k <= 64` buckets of vertex ids, each with room for every vertex once.
///
/// Paths.rs puts a vertex in bucket `dist >> shift` (modulo the ring) and never twice in one
/// bucket, which is what makes `n` entries per bucket enough: no push ever allocates. The
/// storage is sized at the first query that needs it ([`BucketRing::prepare`]).
#[derive(Clone, Debug)]
pub struct BucketRing {
    slots: Vec<u32>,
    lens: [u32; MAX_BUCKETS],
    stride: usize,
    buckets: usize,
    occupied: u64,
}

impl Default for BucketRing {
    fn default() -> Self {
        BucketRing { slots: Vec::new(), lens: [0; MAX_BUCKETS], stride: 0, buckets: 1, occupied: 0 }
    }
}

impl BucketRing {
    /// Empty the ring and give it `buckets` (a power of two, at most 64) buckets of room `n`.
    pub fn prepare(&mut self, buckets: usize, n: usize) {
        debug_assert!(buckets.is_power_of_two() && buckets <= MAX_BUCKETS);
        if self.slots.len() < buckets * n {
            self.slots.resize(buckets * n, 0);
        }
        self.stride = n;
        self.buckets = buckets;
        self.lens = [0; MAX_BUCKETS];
        self.occupied = 0;
    }

    /// Number of buckets (a power of two).
    #[inline]
    pub fn buckets(&self) -> usize {
        self.buckets
    }

    /// Add `v` to bucket `b` (already reduced modulo the ring).
    #[inline]
    pub fn push(&mut self, b: usize, v: u32) {
        let len = &mut self.lens[b];
        self.slots[b * self.stride + *len as usize] = v;
        *len += 1;
        self.occupied |= 1 << b;
    }

    /// Number of vertices in bucket `b`.
    #[inline]
    pub fn len(&self, b: usize) -> usize {
        self.lens[b] as usize
    }

    /// The `i`-th vertex of bucket `b` (`i < len(b)`).
    #[inline]
    pub fn get(&self, b: usize, i: usize) -> u32 {
        self.slots[b * self.stride + i]
    }

    #[inline]
    pub fn empty_bucket(&mut self, b: usize) {
        self.lens[b] = 0;
        self.occupied &= !(1 << b);
    }

    /// Steps forward from bucket `b` to the next non-empty one, going round the ring; None when
    /// every bucket is empty.
    #[inline]
    pub fn next_after(&self, b: usize) -> Option<usize> {
        if self.occupied == 0 {
            return None;
        }
        let above = self.occupied >> b;
        Some(if above != 0 {
            above.trailing_zeros() as usize
        } else {
            self.buckets - b + self.occupied.trailing_zeros() as usize
        })
    }
}

/// Children per node: a pop walks about log4(len) levels, each choosing the smallest of four
/// keys that sit in one or two cache lines, with two compares and a conditional move.
const ARITY: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Entry {
    key: Cost,
    v: u32,
}

#[derive(Clone, Debug, Default)]
pub struct LazyHeap {
    items: Vec<Entry>,
}

impl LazyHeap {
    pub fn new() -> Self {
        LazyHeap::default()
    }

    /// Room for `total` entries without allocating (a no-op once the capacity is there).
    pub fn reserve_total(&mut self, total: usize) {
        if self.items.capacity() < total {
            self.items.reserve(total - self.items.len());
        }
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Insert `v` with `key`.
    #[inline]
    pub fn push(&mut self, v: u32, key: Cost) {
        let i = self.items.len();
        self.items.push(Entry { key, v });
        Self::lift(&mut self.items, i, Entry { key, v });
    }

    /// Put `e` at `hole` or above it, moving larger parents down. New keys are at least the
    /// current minimum and usually near the largest, so this stops after a step or two.
    #[inline]
    fn lift(items: &mut [Entry], mut hole: usize, e: Entry) {
        while hole > 0 {
            let p = (hole - 1) / ARITY;
            if items[p].key <= e.key {
                break;
            }
            items[hole] = items[p];
            hole = p;
        }
        items[hole] = e;
    }

    /// Remove and return an entry of smallest key.
    #[inline]
    pub fn pop(&mut self) -> Option<(Cost, u32)> {
        let last = self.items.pop()?;
        let items = &mut self.items[..];
        let n = items.len();
        let Some(&top) = items.first() else {
            return Some((last.key, last.v));
        };
        // Hole from the root down to a leaf along the smallest children, then the old last
        // entry is lifted into it.
        let mut hole = 0;
        loop {
            let c = hole * ARITY + 1;
            if let Some(ch) = items.get(c..c + ARITY) {
                let a = (ch[1].key < ch[0].key) as usize;
                let b = 2 + (ch[3].key < ch[2].key) as usize;
                let m = c + if ch[b].key < ch[a].key { b } else { a };
                items[hole] = items[m];
                hole = m;
            } else {
                if c < n {
                    let mut m = c;
                    for j in c + 1..n {
                        if items[j].key < items[m].key {
                            m = j;
                        }
                    }
                    items[hole] = items[m];
                    hole = m;
                }
                break;
            }
        }
        Self::lift(items, hole, last);
        Some((top.key, top.v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_key_order() {
        let mut h = LazyHeap::new();
        h.reserve_total(16);
        for (v, k) in [(3, 30), (1, 10), (7, 70), (2, 20), (9, 5), (4, 40), (8, 10), (6, 70), (5, 1)] {
            h.push(v, k);
        }
        let mut keys = Vec::new();
        while let Some((k, v)) = h.pop() {
            keys.push(k);
            if k == 20 {
                h.push(v, 25);
            }
        }
        assert_eq!(keys, vec![1, 5, 10, 10, 20, 25, 30, 40, 70, 70]);
        assert!(h.is_empty() && h.pop().is_none());
        h.push(2, 3);
        h.clear();
        assert_eq!(h.len(), 0);
    }
}
