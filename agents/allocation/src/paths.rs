//! Single-source shortest paths with a reusable workspace, and incremental repair after one arc
//! cost changes (Ramalingam-Reps style on the shortest-path tree).
//!
//! The tree is canonical: `parent[v]` is the lowest-index predecessor `u` with
//! `dist[u] + cost(u -> v) == dist[v]`. Because costs are integers and the parent rule does not
//! depend on processing order, a full recompute and any sequence of incremental updates give
//! identical `dist` and `parent` arrays (checked by a property test), and every agent holding
//! the same costs extracts the same path (ties toward the lowest vertex index).

use crate::graph::{ArcId, Cost, CsrGraph, INF, NONE};
use crate::heap::QuadHeap;

/// Distances and the shortest-path tree from one source, plus the scratch space to compute and
/// repair them without allocating.
#[derive(Clone, Debug)]
pub struct ShortestPaths {
    source: u32,
    dist: Vec<Cost>,
    parent: Vec<u32>,
    heap: QuadHeap,
    /// Affected-subtree scratch for increases: membership stamps and the member list.
    stamp: Vec<u32>,
    epoch: u32,
    subtree: Vec<u32>,
}

impl ShortestPaths {
    /// A workspace for graphs of `n` vertices (no source computed yet: every distance is INF).
    pub fn new(n: usize) -> Self {
        ShortestPaths {
            source: NONE,
            dist: vec![INF; n],
            parent: vec![NONE; n],
            heap: QuadHeap::new(n),
            stamp: vec![0; n],
            epoch: 0,
            subtree: Vec::with_capacity(n),
        }
    }

    pub fn source(&self) -> u32 {
        self.source
    }
    #[inline]
    pub fn dist(&self, v: u32) -> Cost {
        self.dist[v as usize]
    }
    pub fn distances(&self) -> &[Cost] {
        &self.dist
    }
    #[inline]
    pub fn parent(&self, v: u32) -> u32 {
        self.parent[v as usize]
    }
    pub fn parents(&self) -> &[u32] {
        &self.parent
    }

    /// Full Dijkstra from `source`.
    pub fn compute(&mut self, g: &CsrGraph, source: u32) {
        debug_assert_eq!(g.vertex_count(), self.dist.len());
        self.dist.fill(INF);
        self.parent.fill(NONE);
        self.heap.clear();
        self.source = source;
        self.dist[source as usize] = 0;
        self.heap.push_or_decrease(source, 0);
        self.run(g, false);
    }

    /// Settle the heap. With `restricted`, relax only into the current affected subtree.
    #[inline]
    fn run(&mut self, g: &CsrGraph, restricted: bool) {
        while let Some((d, x)) = self.heap.pop() {
            for a in g.out_arcs(x) {
                let y = g.arc_to(a);
                if restricted && self.stamp[y as usize] != self.epoch {
                    continue;
                }
                let c = d + g.cost(a);
                let dy = self.dist[y as usize];
                if c < dy {
                    self.dist[y as usize] = c;
                    self.parent[y as usize] = x;
                    self.heap.push_or_decrease(y, c);
                } else if c == dy && x < self.parent[y as usize] {
                    // Every tight predecessor is settled before y (costs are positive), so the
                    // lowest index wins regardless of order.
                    self.parent[y as usize] = x;
                }
            }
        }
    }

    /// Repair after arc `arc` changed from `old` to its current cost in `g`. O(affected vertices).
    pub fn update_arc(&mut self, g: &CsrGraph, arc: ArcId, old: Cost) {
        let new = g.cost(arc);
        let (u, v) = (g.arc_from(arc), g.arc_to(arc));
        let du = self.dist[u as usize];
        if new == old || du == INF || self.source == NONE {
            return;
        }
        if new < old {
            let c = du + new;
            let dv = self.dist[v as usize];
            if c < dv {
                self.dist[v as usize] = c;
                self.parent[v as usize] = u;
                self.heap.push_or_decrease(v, c);
                self.run(g, false);
            } else if c == dv && u < self.parent[v as usize] {
                self.parent[v as usize] = u;
            }
            return;
        }
        // Increase: only matters if the arc was the tree arc into v.
        if self.parent[v as usize] != u || du + old != self.dist[v as usize] {
            return;
        }
        let dv = self.dist[v as usize];
        let mut alt = NONE;
        for &a in g.in_arcs(v) {
            let p = g.arc_from(a);
            if a != arc && p < alt && self.dist[p as usize] != INF && self.dist[p as usize] + g.cost(a) == dv
            {
                alt = p;
            }
        }
        if alt != NONE {
            self.parent[v as usize] = alt;
            return;
        }
        self.collect_subtree(g, v);
        for i in 0..self.subtree.len() {
            let s = self.subtree[i];
            self.dist[s as usize] = INF;
            self.parent[s as usize] = NONE;
        }
        for i in 0..self.subtree.len() {
            let s = self.subtree[i];
            let mut best = (INF, NONE);
            for &a in g.in_arcs(s) {
                let p = g.arc_from(a);
                let dp = self.dist[p as usize];
                if self.stamp[p as usize] != self.epoch && dp != INF {
                    best = best.min((dp + g.cost(a), p));
                }
            }
            if best.0 != INF {
                self.dist[s as usize] = best.0;
                self.parent[s as usize] = best.1;
                self.heap.push_or_decrease(s, best.0);
            }
        }
        self.run(g, true);
    }

    /// Mark `root` and all its tree descendants with a fresh epoch and list them in `subtree`.
    fn collect_subtree(&mut self, g: &CsrGraph, root: u32) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
        self.subtree.clear();
        self.subtree.push(root);
        self.stamp[root as usize] = self.epoch;
        let mut i = 0;
        while i < self.subtree.len() {
            let x = self.subtree[i];
            i += 1;
            for a in g.out_arcs(x) {
                let y = g.arc_to(a);
                if self.parent[y as usize] == x && self.stamp[y as usize] != self.epoch {
                    self.stamp[y as usize] = self.epoch;
                    self.subtree.push(y);
                }
            }
        }
    }

    /// The path from the source to `target` (both included) written into `buf`; false (and `buf`
    /// empty) when `target` is unreachable.
    pub fn path_to(&self, target: u32, buf: &mut Vec<u32>) -> bool {
        buf.clear();
        if self.dist[target as usize] == INF {
            return false;
        }
        let mut v = target;
        buf.push(v);
        while v != self.source {
            v = self.parent[v as usize];
            buf.push(v);
        }
        buf.reverse();
        true
    }

    /// The first vertex after the source on the path to `target` (`target` itself if adjacent;
    /// None if unreachable or `target` is the source).
    pub fn first_hop(&self, target: u32) -> Option<u32> {
        if self.dist[target as usize] == INF || target == self.source {
            return None;
        }
        let mut v = target;
        loop {
            let p = self.parent[v as usize];
            if p == self.source {
                return Some(v);
            }
            v = p;
        }
    }

    /// Number of arcs on the tree path to `target` (None if unreachable).
    pub fn hops(&self, target: u32) -> Option<u32> {
        if self.dist[target as usize] == INF {
            return None;
        }
        let (mut v, mut h) = (target, 0);
        while v != self.source {
            v = self.parent[v as usize];
            h += 1;
        }
        Some(h)
    }
}

/// Distances, hop counts and first hops between every pair of vertices (for the baselines,
/// whose costs never change): n full Dijkstras at construction, O(1) lookups after.
#[derive(Clone, Debug)]
pub struct PairTable {
    n: usize,
    dist: Vec<Cost>,
    hops: Vec<u32>,
    first_hop: Vec<u32>,
}

impl PairTable {
    pub fn full(g: &CsrGraph) -> Self {
        let n = g.vertex_count();
        let mut sp = ShortestPaths::new(n);
        let mut t = PairTable {
            n,
            dist: Vec::with_capacity(n * n),
            hops: Vec::with_capacity(n * n),
            first_hop: Vec::with_capacity(n * n),
        };
        for s in 0..n as u32 {
            sp.compute(g, s);
            t.dist.extend_from_slice(sp.distances());
            for v in 0..n as u32 {
                t.hops.push(sp.hops(v).unwrap_or(u32::MAX));
                t.first_hop.push(sp.first_hop(v).unwrap_or(NONE));
            }
        }
        t
    }

    /// Shortest path cost `from -> to` (INF if unreachable).
    #[inline]
    pub fn cost(&self, from: u32, to: u32) -> Cost {
        self.dist[from as usize * self.n + to as usize]
    }

    /// Arcs on the canonical shortest path `from -> to` (u32::MAX if unreachable).
    #[inline]
    pub fn hops(&self, from: u32, to: u32) -> u32 {
        self.hops[from as usize * self.n + to as usize]
    }

    /// First hop from `from` toward `to` (None if unreachable or equal).
    #[inline]
    pub fn first_hop(&self, from: u32, to: u32) -> Option<u32> {
        let h = self.first_hop[from as usize * self.n + to as usize];
        (h != NONE).then_some(h)
    }
}
