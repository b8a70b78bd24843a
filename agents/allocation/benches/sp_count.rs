//! A fixed-count driver for instruction-level profiling of the shortest-path core: runs
//! `ITERS` full Dijkstras (ours or petgraph) on one of the `core` bench graphs, with no timing
//! loop, so valgrind counts the same instructions on every run however loaded the machine is.
//!
//! Run: `cargo bench -p allocation --bench sp_count --no-run`, then
//! `valgrind --tool=callgrind <binary> ours grid_10k 20` (or `petgraph`; graphs: cumberland,
//! grid_1k, grid_10k, grid_100k). Divide the instruction count of `ShortestPaths::compute` by
//! the iterations. With `--time` it also prints the fastest and the median iteration (on a
//! loaded machine the fastest is the one least disturbed by other processes).

use std::hint::black_box;
use std::time::{Duration, Instant};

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
    let timed = std::env::args().any(|a| a == "--time");
    // `--rotate`: a different source each iteration, so the branch predictor cannot learn one
    // query's outcomes by heart (the criterion bench repeats one source).
    let rotate = std::env::args().any(|a| a == "--rotate");
    let n = g.vertex_count() as u32;
    let source_of = |i: u32| if rotate { (n / 2 + i.wrapping_mul(7919)) % n } else { n / 2 };
    let mut times = Vec::with_capacity(if timed { iters as usize } else { 0 });
    let mut time = |f: &mut dyn FnMut()| {
        let t = Instant::now();
        f();
        if timed {
            times.push(t.elapsed());
        }
    };
    match which.as_str() {
        "ours" => {
            let mut sp = ShortestPaths::new(g.vertex_count());
            for i in 0..iters {
                time(&mut || {
                    sp.compute(&g, black_box(source_of(i)));
                    black_box(sp.dist(0));
                });
            }
        }
        "petgraph" => {
            let (pg, nodes) = support::to_petgraph(&g);
            for i in 0..iters {
                time(&mut || {
                    let s = nodes[source_of(i) as usize];
                    black_box(petgraph::algo::dijkstra(&pg, s, None, |e| *e.weight()).len());
                });
            }
        }
        other => {
            eprintln!("unknown core {other:?}\n{usage}");
            std::process::exit(2);
        }
    }
    if timed && !times.is_empty() {
        times.sort_unstable();
        let us = |d: Duration| d.as_secs_f64() * 1e6;
        println!(
            "{which} {name}: fastest {:.2} us, median {:.2} us",
            us(times[0]),
            us(times[times.len() / 2])
        );
    }
}
