//! A 4-ary indexed min-heap over vertex ids with decrease-key, for Dijkstra.
//!
//! Keys are `(cost, vertex)` so the pop order is fully deterministic. The position table is
//! sized once for the graph; `clear` resets only the entries still in the heap, so a query
//! allocates nothing.

use crate::graph::{Cost, NONE};

const ARITY: usize = 4;

#[derive(Clone, Debug, Default)]
pub struct QuadHeap {
    items: Vec<(Cost, u32)>,
    pos: Vec<u32>,
}

impl QuadHeap {
    /// A heap for vertices `0..n`.
    pub fn new(n: usize) -> Self {
        QuadHeap { items: Vec::with_capacity(n), pos: vec![NONE; n] }
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Remove everything (O(items left)).
    pub fn clear(&mut self) {
        for &(_, v) in &self.items {
            self.pos[v as usize] = NONE;
        }
        self.items.clear();
    }

    /// Insert `v` with `key`, or lower its key if it is already in the heap with a larger one.
    #[inline]
    pub fn push_or_decrease(&mut self, v: u32, key: Cost) {
        let p = self.pos[v as usize];
        if p == NONE {
            self.items.push((key, v));
            let i = self.items.len() - 1;
            self.pos[v as usize] = i as u32;
            self.sift_up(i);
        } else if (key, v) < self.items[p as usize] {
            self.items[p as usize].0 = key;
            self.sift_up(p as usize);
        }
    }

    /// Remove and return the smallest `(key, vertex)`.
    #[inline]
    pub fn pop(&mut self) -> Option<(Cost, u32)> {
        let top = *self.items.first()?;
        let last = self.items.pop().expect("non-empty");
        self.pos[top.1 as usize] = NONE;
        if !self.items.is_empty() {
            self.items[0] = last;
            self.pos[last.1 as usize] = 0;
            self.sift_down(0);
        }
        Some(top)
    }

    #[inline]
    fn sift_up(&mut self, mut i: usize) {
        let item = self.items[i];
        while i > 0 {
            let parent = (i - 1) / ARITY;
            if self.items[parent] <= item {
                break;
            }
            self.items[i] = self.items[parent];
            self.pos[self.items[i].1 as usize] = i as u32;
            i = parent;
        }
        self.items[i] = item;
        self.pos[item.1 as usize] = i as u32;
    }

    #[inline]
    fn sift_down(&mut self, mut i: usize) {
        let n = self.items.len();
        let item = self.items[i];
        loop {
            let first = i * ARITY + 1;
            if first >= n {
                break;
            }
            let mut best = first;
            for c in first + 1..(first + ARITY).min(n) {
                if self.items[c] < self.items[best] {
                    best = c;
                }
            }
            if self.items[best] >= item {
                break;
            }
            self.items[i] = self.items[best];
            self.pos[self.items[i].1 as usize] = i as u32;
            i = best;
        }
        self.items[i] = item;
        self.pos[item.1 as usize] = i as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_in_key_order_with_decrease_key() {
        let mut h = QuadHeap::new(10);
        for (v, k) in [(3, 30), (1, 10), (7, 70), (2, 20), (9, 5), (4, 40)] {
            h.push_or_decrease(v, k);
        }
        h.push_or_decrease(7, 1);
        h.push_or_decrease(1, 50); // not a decrease: ignored
        let order: Vec<_> = std::iter::from_fn(|| h.pop()).collect();
        assert_eq!(order, vec![(1, 7), (5, 9), (10, 1), (20, 2), (30, 3), (40, 4)]);
        h.push_or_decrease(2, 3);
        h.clear();
        assert!(h.is_empty());
        h.push_or_decrease(2, 3);
        assert_eq!(h.pop(), Some((3, 2)));
    }
}
