//! Criterion benchmarks of the allocation core: full Dijkstra (ours beside petgraph, same run) on
//! Cumberland and on 1k / 10k / 100k-vertex grids, one incremental update (increase and
//! decrease) on the same graphs, and one SAUDE negotiation step (task request in, offer out).
//! Before the criterion groups it prints per-update latency percentiles of the incremental
//! update (criterion reports means of batches, the target is a p50).
//!
//! Run: `cargo bench -p allocation --bench core -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;
use std::time::{Duration, Instant};

mod support;

use allocation::capability::CapabilityScore;
use allocation::graph::{CsrGraph, grid_graph};
use allocation::paths::ShortestPaths;
use allocation::saude::{Saude, SaudeConfig};
use allocation::{Body, Message, Outbox, Recipient, Strategy};
use criterion::{BenchmarkId, Criterion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::time::SimTime;

fn dijkstra(c: &mut Criterion) {
    let mut group = c.benchmark_group("dijkstra");
    for (name, g) in support::graphs() {
        let source = g.vertex_count() as u32 / 2;
        let mut sp = ShortestPaths::new(g.vertex_count());
        group.bench_function(BenchmarkId::new("ours", name), |b| {
            b.iter(|| {
                sp.compute(&g, black_box(source));
                black_box(sp.dist(0))
            })
        });
        let (pg, nodes) = support::to_petgraph(&g);
        group.bench_function(BenchmarkId::new("petgraph", name), |b| {
            b.iter(|| {
                black_box(petgraph::algo::dijkstra(&pg, nodes[source as usize], None, |e| *e.weight()).len())
            })
        });
    }
    group.finish();
}

/// Random arcs and the state to update them from a centre source.
struct Incremental {
    g: CsrGraph,
    sp: ShortestPaths,
    arcs: Vec<u32>,
    next: usize,
}

impl Incremental {
    fn new(g: CsrGraph, seed: u64) -> Self {
        let mut sp = ShortestPaths::new(g.vertex_count());
        sp.compute(&g, g.vertex_count() as u32 / 2);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let arcs = (0..4096).map(|_| rng.random_range(0..g.arc_count() as u32)).collect();
        Incremental { g, sp, arcs, next: 0 }
    }

    /// Change one arc by `factor` (timed), then put it back (untimed). Returns the timed part.
    fn step(&mut self, factor: f64) -> Duration {
        let a = self.arcs[self.next % self.arcs.len()];
        self.next += 1;
        let base = self.g.cost(a);
        let changed = ((base as f64 * factor) as u64).max(1);
        let old = self.g.set_cost(a, changed);
        let t = Instant::now();
        self.sp.update_arc(&self.g, a, old);
        let dt = t.elapsed();
        let old = self.g.set_cost(a, base);
        self.sp.update_arc(&self.g, a, old);
        dt
    }
}

fn incremental(c: &mut Criterion) {
    let mut group = c.benchmark_group("incremental");
    for (name, g) in support::graphs() {
        for (kind, factor) in [("increase", 2.0), ("decrease", 0.5)] {
            let mut inc = Incremental::new(g.clone(), 7);
            group.bench_function(BenchmarkId::new(kind, name), |b| {
                b.iter_custom(|iters| (0..iters).map(|_| inc.step(factor)).sum())
            });
        }
    }
    group.finish();
}

fn negotiation(c: &mut Criterion) {
    let g = support::cumberland();
    let score = CapabilityScore { sigma_p: 40.0, sigma_n: 2.0 };
    let mut b_agent = Saude::new(1, 4, g, 17, 0.4, score, SaudeConfig::default());
    let mut out = Outbox::new();
    b_agent.start(SimTime::ZERO, &mut out);
    // Nobody answers its own first announce: it takes that task and starts planning the next,
    // so an offer needs paths from two different sources (the cache cannot serve both).
    b_agent.on_tick(SimTime::from_secs_f64(2.0), &mut out);
    let first = b_agent.goal().expect("a first task");
    b_agent.on_arrived(SimTime::from_secs_f64(2.1), first, &mut out);
    b_agent.on_tick(SimTime::from_secs_f64(4.0), &mut out);
    assert!(b_agent.goal().is_some_and(|g| g != b_agent.position()), "a task away from where it stands");
    out.clear();
    // The announcer's offer is hopeless, so the agent always computes and sends its own.
    let request = Message {
        sender: 0,
        to: Recipient::All,
        body: Body::TaskRequest { round: 1, task: 33, offer: f64::INFINITY },
    };
    let now = SimTime::from_secs_f64(4.5);
    c.bench_function("negotiation/task_request_to_offer", |b| {
        b.iter(|| {
            b_agent.on_message(now, black_box(&request), &mut out);
            let n = out.messages.len();
            out.clear();
            black_box(n)
        })
    });
    // Cold: the agent moved since the last offer, so one of the two path trees is recomputed
    // (one full Dijkstra on Cumberland) before the offer can be priced.
    let here = b_agent.position();
    let g = b_agent.graph().clone();
    let there = g.arc_to(g.out_arcs(here).start);
    let mut flip = false;
    c.bench_function("negotiation/task_request_to_offer_after_moving", |b| {
        b.iter(|| {
            flip = !flip;
            let (from, to) = if flip { (here, there) } else { (there, here) };
            b_agent.on_arc_observed(allocation::ArcObservation { from, to, length: 1_000_000 });
            b_agent.on_message(now, black_box(&request), &mut out);
            let n = out.messages.len();
            out.clear();
            black_box(n)
        })
    });
}

/// Per-update latency percentiles of the incremental update on the 100k grid.
fn percentiles() {
    let g = grid_graph(316, 316, 1.0, 3);
    for (kind, factor) in [("increase", 2.0), ("decrease", 0.5)] {
        let mut inc = Incremental::new(g.clone(), 11);
        for _ in 0..2000 {
            inc.step(factor);
        }
        let mut ns: Vec<u128> = (0..20_000).map(|_| inc.step(factor).as_nanos()).collect();
        ns.sort_unstable();
        let p = |q: f64| ns[((ns.len() - 1) as f64 * q) as usize];
        println!(
            "incremental {kind} on grid_100k, per update: p50 {} ns, p90 {} ns, p99 {} ns, max {} ns",
            p(0.5),
            p(0.9),
            p(0.99),
            ns[ns.len() - 1]
        );
    }
}

/// Whether the command line asks for the incremental percentiles: always, unless it lists the
/// benchmarks or names filters none of which is about the incremental update (so a
/// `-- dijkstra` run does not wait for them).
fn wants_percentiles() -> bool {
    // Criterion's options that take a value: their values are not filters.
    const VALUED: &[&str] = &[
        "--warm-up-time",
        "--measurement-time",
        "--sample-size",
        "--profile-time",
        "--save-baseline",
        "--baseline",
        "--load-baseline",
        "--noise-threshold",
        "--confidence-level",
        "--significance-level",
        "--nresamples",
        "--output-format",
        "--color",
        "--format",
        "--plotting-backend",
        "--logfile",
    ];
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--list") {
        return false;
    }
    let mut filters = Vec::new();
    let mut i = 0;
    while i < args.len() {
        if VALUED.contains(&args[i].as_str()) {
            i += 1;
        } else if !args[i].starts_with('-') {
            filters.push(args[i].as_str());
        }
        i += 1;
    }
    filters.is_empty() || filters.iter().any(|f| f.contains("incremental"))
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    if wants_percentiles() {
        percentiles();
    }
    dijkstra(&mut c);
    incremental(&mut c);
    negotiation(&mut c);
    c.final_summary();
}
