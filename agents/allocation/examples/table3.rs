//! Prints a table shaped like the paper's Table 3 (mean / std dev / max waiting time, seconds)
//! for SAUDE, DTAP, DTAS and DTAG with 2, 4 and 6 of the paper's virtual robots on Cumberland,
//! from the in-process simulation (30 simulated minutes, moving-wall stand-in every 10 minutes).
//!
//! Run: `cargo run --release -p allocation --example table3 [-- --trials K --minutes M --seed S]`.
//! Each cell pools the waiting times of all trials.

use std::path::PathBuf;

use allocation::Method;
use allocation::graph::CsrGraph;
use allocation::sim::{self, Dynamics, SimConfig};
use scenario::time::SimDuration;

fn map_path() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for base in [root.join("../../scenario/maps"), root.join("../../../shared/maps")] {
        let p = base.join("cumberland/cumberland.graph");
        if p.exists() {
            return p;
        }
    }
    root.join("../../scenario/maps/cumberland/cumberland.graph")
}

fn arg(args: &[String], name: &str, default: u64) -> Result<u64, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(default),
        Some(i) => args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("{name} needs a non-negative integer")),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parsed = (|| Ok::<_, String>((arg(&args, "--trials", 3)?, arg(&args, "--minutes", 30)?, arg(&args, "--seed", 1)?)))();
    let (trials, minutes, seed) = match parsed {
        Ok(v) => v,
        Err(e) => {
            eprintln!("table3: {e}");
            std::process::exit(2);
        }
    };
    let path = map_path();
    let graph = match scenario::graph::load(&path) {
        Ok(g) => CsrGraph::from_patrol_graph(&g),
        Err(e) => {
            eprintln!("table3: {e}");
            std::process::exit(1);
        }
    };
    println!("Waiting time metrics in seconds (in-process simulation, Cumberland, {minutes} min, {trials} trial(s) pooled)");
    println!("{:<10}{:>10}{:>10}{:>10}{:>10}", "", "SAUDE", "DTAP", "DTAS", "DTAG");
    for n in [2usize, 4, 6] {
        println!("{n} virtual robots");
        let mut cells = Vec::new();
        for method in Method::ALL {
            let mut intervals = Vec::new();
            let mut unvisited = 0;
            for trial in 0..trials {
                let mut cfg = SimConfig::new(method, sim::paper_virtual_team(&graph, n).expect("2, 4 or 6"), seed + trial);
                cfg.duration = SimDuration::from_secs(minutes * 60);
                cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
                let r = sim::run(&graph, &cfg).expect("valid configuration");
                intervals.extend_from_slice(r.monitor.intervals());
                unvisited += r.monitor.never_visited().len();
            }
            cells.push((allocation::monitor::Summary::of(&intervals), unvisited));
        }
        for (label, f) in [
            ("Mean", (|s: &allocation::monitor::Summary| s.mean) as fn(&_) -> f64),
            ("std dev", |s| s.std),
            ("Max", |s| s.max),
        ] {
            print!("{label:<10}");
            for (s, _) in &cells {
                print!("{:>10.1}", f(s));
            }
            println!();
        }
        print!("{:<10}", "unvisited");
        for (_, u) in &cells {
            print!("{u:>10}");
        }
        println!();
    }
}
