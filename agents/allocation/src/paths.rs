//! Single-source shortest paths with a reusable workspace, and incremental repair after one arc
//! cost changes (Ramalingam-Reps style on the shortest-path tree).
//!
//! The tree is canonical: `parent[v]` is the lowest-index predecessor `u` with
//! `dist[u] + cost(u -> v) == dist[v]`. Because costs are integers and the parent rule does not
//! depend on processing order, a full recompute and any sequence of incremental updates give
//! identical `dist` and `parent` arrays (checked by a property test), and every agent holding
//! the same costs extracts the same path (ties toward the lowest vertex index).
//!
//! Two queues give the same result (the tree does not depend on the settling order). When the
//! arc costs lie within a ratio of about 30 of each other (patrol graphs: 8 on Cumberland;
//! the benchmark grids: 2), a full compute settles vertices bucket by bucket (Dinitz's rule: with
//! buckets no wider than the cheapest arc, every vertex in the lowest non-empty bucket already
//! has its final distance, so a bucket is settled in any order and needs no heap). Otherwise,
//! and for the incremental repairs, a 4-ary heap orders them. docs/performance.md
//! ("Shortest paths") has the measurements behind this.

use crate::graph::{ArcId, Cost, CsrGraph, INF, NONE};
use crate::heap::{BucketRing, LazyHeap, MAX_BUCKETS};

/// Which queue a full compute uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Queue {
    /// Buckets when the graph's cost bounds allow them, else the heap.
    #[default]
    Auto,
    /// Always the heap (the reference for the buckets in tests and benchmarks).
    Heap,
}

/// The bucket width `2^shift` and the ring size for costs in `lo..=hi`, if a ring of at most
/// [`MAX_BUCKETS`] covers them. The width is the largest power of two not above the cheapest
/// arc (so a shift, not a division, finds a bucket); a relaxation from bucket `k` lands in
/// `k + 1 ..= k + 1 + (hi >> shift)`, so that many buckets plus the current one must fit.
fn bucket_plan(lo: Cost, hi: Cost) -> Option<(u32, usize)> {
    let shift = Cost::BITS - 1 - lo.max(1).leading_zeros();
    let span = (hi >> shift).checked_add(2)?;
    let buckets = usize::try_from(span).ok()?.checked_next_power_of_two()?;
    (buckets <= MAX_BUCKETS).then_some((shift, buckets))
}

/// Distances and the shortest-path tree from one source, plus the scratch space to compute and
/// repair them without allocating.
#[derive(Clone, Debug)]
pub struct ShortestPaths {
    source: u32,
    dist: Vec<Cost>,
    parent: Vec<u32>,
    heap: LazyHeap,
    ring: BucketRing,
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
            heap: LazyHeap::new(),
            ring: BucketRing::default(),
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
        self.compute_using(g, source, Queue::Auto);
    }

    /// Full Dijkstra from `source` with the queue `queue` (the result is the same).
    pub fn compute_using(&mut self, g: &CsrGraph, source: u32, queue: Queue) {
        debug_assert_eq!(g.vertex_count(), self.dist.len());
        // Clearing is a memset of 12 bytes a vertex, under 1% of a query at every size measured.
        self.dist.fill(INF);
        self.parent.fill(NONE);
        self.source = source;
        self.dist[source as usize] = 0;
        // Room for the incremental repairs too, so that once one query has run on this graph
        // nothing allocates again.
        self.heap.clear();
        self.heap.reserve_total(g.vertex_count() + g.arc_count());
        let (lo, hi) = g.cost_bounds();
        match bucket_plan(lo, hi).filter(|_| queue == Queue::Auto) {
            Some((shift, buckets)) => {
                self.ring.prepare(buckets, g.vertex_count());
                self.ring.push(0, source);
                self.run_buckets(g, shift);
            }
            None => {
                self.heap.push(source, 0);
                self.run::<false>(g);
            }
        }
    }

    /// Settle the ring bucket by bucket. Bucket `k` (absolute; ring index `k % buckets`) holds
    /// the vertices whose distance is in `[k << shift, (k + 1) << shift)` at the time they were
    /// put there; one whose distance dropped into a lower bucket since is skipped. A vertex
    /// goes into a bucket once at most: not again when a drop keeps it in the same bucket.
    fn run_buckets(&mut self, g: &CsrGraph, shift: u32) {
        let mask = self.ring.buckets() - 1;
        let (dist, parent, ring) = (&mut self.dist[..], &mut self.parent[..], &mut self.ring);
        let (mut k, mut b): (Cost, usize) = (0, 0);
        loop {
            // Relaxations from bucket k land in k + 1 or above, so this bucket does not grow
            // while it is walked.
            for i in 0..ring.len(b) {
                let x = ring.get(b, i);
                let d = dist[x as usize];
                if d >> shift != k {
                    continue;
                }
                let (heads, costs) = g.out_heads_costs(x);
                for (&y, &w) in heads.iter().zip(costs) {
                    let c = d + w;
                    let dy = dist[y as usize];
                    if c < dy {
                        dist[y as usize] = c;
                        parent[y as usize] = x;
                        let kc = c >> shift;
                        if dy == INF || dy >> shift != kc {
                            ring.push(kc as usize & mask, y);
                        }
                    } else if c == dy && x < parent[y as usize] {
                        parent[y as usize] = x;
                    }
                }
            }
            ring.empty_bucket(b);
            let Some(step) = ring.next_after(b) else { break };
            k += step as Cost;
            b = (b + step) & mask;
        }
    }

    /// Settle the heap. With `RESTRICTED`, relax only into the current affected subtree.
    /// A vertex whose distance dropped after it was pushed has a stale entry left in the heap
    /// (no decrease-key); it comes out with a key above the vertex's distance and is skipped.
    #[inline]
    fn run<const RESTRICTED: bool>(&mut self, g: &CsrGraph) {
        let (dist, parent) = (&mut self.dist[..], &mut self.parent[..]);
        while let Some((d, x)) = self.heap.pop() {
            if d != dist[x as usize] {
                continue;
            }
            let (heads, costs) = g.out_heads_costs(x);
            for (&y, &w) in heads.iter().zip(costs) {
                if RESTRICTED && self.stamp[y as usize] != self.epoch {
                    continue;
                }
                let c = d + w;
                let dy = dist[y as usize];
                if c < dy {
                    dist[y as usize] = c;
                    parent[y as usize] = x;
                    self.heap.push(y, c);
                } else if c == dy && x < parent[y as usize] {
                    // Every tight predecessor is settled before y (costs are positive), so the
                    // lowest index wins regardless of order.
                    parent[y as usize] = x;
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
        // A clone does not carry the heap's capacity.
        self.heap.reserve_total(g.vertex_count() + g.arc_count());
        if new < old {
            let c = du + new;
            let dv = self.dist[v as usize];
            if c < dv {
                self.dist[v as usize] = c;
                self.parent[v as usize] = u;
                self.heap.push(v, c);
                self.run::<false>(g);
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
                self.heap.push(s, best.0);
            }
        }
        self.run::<true>(g);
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
