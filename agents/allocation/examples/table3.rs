//! Prints a table shaped like the paper's Table 3 (mean / std dev / max waiting time, seconds)
//! for SAUDE, DTAP, DTAS and DTAG with 2, 4 and 6 of the paper's virtual robots on Cumberland,
//! from the in-process simulation (30 simulated minutes, moving-wall stand-in every 10 minutes,
//! waiting times pooled over the trials).
//!
//! Run: `cargo run --release -p allocation --example table3 [-- --trials K --minutes M --seed S]`.

use std::path::PathBuf;

use allocation::Method;
use allocation::experiment::{format_table3, paper_virtual};
use allocation::graph::CsrGraph;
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
    if let Some(bad) =
        args.iter().step_by(2).find(|a| !["--trials", "--minutes", "--seed"].contains(&a.as_str()))
    {
        eprintln!("table3: unknown option '{bad}' (use --trials K, --minutes M, --seed S)");
        std::process::exit(2);
    }
    let parsed = (|| {
        Ok::<_, String>((arg(&args, "--trials", 3)?, arg(&args, "--minutes", 30)?, arg(&args, "--seed", 1)?))
    })();
    let (trials, minutes, seed) = match parsed {
        Ok(v) => v,
        Err(e) => {
            eprintln!("table3: {e}");
            std::process::exit(2);
        }
    };
    let graph = match scenario::graph::load(&map_path()) {
        Ok(g) => CsrGraph::from_patrol_graph(&g),
        Err(e) => {
            eprintln!("table3: {e}");
            std::process::exit(1);
        }
    };
    let cells = match paper_virtual(
        &graph,
        &[2, 4, 6],
        &Method::ALL,
        trials,
        SimDuration::from_secs(minutes * 60),
        seed,
    ) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("table3: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "Waiting time metrics in seconds (in-process simulation, Cumberland, {minutes} min, {trials} trial(s) pooled, seed {seed})"
    );
    print!("{}", format_table3(&cells));
}
