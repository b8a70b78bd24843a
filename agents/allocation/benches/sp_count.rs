//! A fixed-count driver for instruction-level profiling of the shortest-path core: runs
//! `ITERS` full Dijkstras (ours or petgraph) on one of the `core` bench graphs, with no timing
//! loop, so valgrind counts the same instructions on every run however loaded the machine is.
//!
//! Run: `cargo bench -p allocation --bench sp_count --no-run`, then
//! `valgrind --tool=callgrind <binary> ours grid_10k 20` (or `petgraph`; graphs: cumberland,
//! grid_1k, grid_10k, grid_100k). Divide the instruction count of `ShortestPaths::compute` by
//! the iterations.

use std::hint::black_box;

use allocation::paths::ShortestPaths;

mod support;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let usage = "usage: sp_count ours|petgraph cumberland|grid_1k|grid_10k|grid_100k ITERS";
    let (Some(which), Some(name)) = (args.first(), args.get(1)) else {
        // `cargo bench` runs every bench target with no arguments: nothing to count then.
        eprintln!("{usage}");
        return;
    };
    let iters: u32 = match args.get(2).map(|s| s.parse()) {
        Some(Ok(n)) => n,
        None => 10,
        Some(Err(_)) => {
            eprintln!("ITERS: not a number: {:?}\n{usage}", args[2]);
            std::process::exit(2);
        }
    };
    let Some((_, g)) = support::graphs().into_iter().find(|(n, _)| n == name) else {
        eprintln!("unknown graph {name:?}\n{usage}");
        std::process::exit(2);
    };
    let source = g.vertex_count() as u32 / 2;
    match which.as_str() {
        "ours" => {
            let mut sp = ShortestPaths::new(g.vertex_count());
            for _ in 0..iters {
                sp.compute(&g, black_box(source));
                black_box(sp.dist(0));
            }
        }
        "petgraph" => {
            let (pg, nodes) = support::to_petgraph(&g);
            for _ in 0..iters {
                black_box(petgraph::algo::dijkstra(&pg, nodes[source as usize], None, |e| *e.weight()).len());
            }
        }
        other => {
            eprintln!("unknown core {other:?}\n{usage}");
            std::process::exit(2);
        }
    }
}
