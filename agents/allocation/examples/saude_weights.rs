//! The effect of SAUDE's Eq. 4 / Eq. 10 weights in the in-process simulation: the paper's
//! virtual teams (2, 4, 6 Table 2 robots) on Cumberland, walls "moved" every 10 minutes, for each
//! setting of one parameter, over several seeds.
//!
//! Run: `cargo run -p allocation --example saude_weights -- [--key capability_weight_m]
//! [--values 0,1,3,10,30] [--seeds 5] [--minutes 30] [--set KEY=VALUE,...]`
//! (`--set` fixes other SAUDE parameters for every run). Prints one row per team and value:
//! the waiting-time mean / std / max pooled over the seeds, the range of the per-seed means,
//! the share of negotiations awarded to another agent, and targets never visited.

use std::path::PathBuf;

use allocation::Method;
use allocation::graph::CsrGraph;
use allocation::monitor::Summary;
use allocation::params::Params;
use allocation::sim::{self, Dynamics, SimConfig};
use scenario::time::SimDuration;

struct Options {
    key: String,
    values: Vec<String>,
    seeds: u64,
    minutes: u64,
    set: Vec<(String, String)>,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut o = Options {
        key: "capability_weight_m".into(),
        values: ["0", "1", "3", "10", "30"].map(String::from).to_vec(),
        seeds: 5,
        minutes: 30,
        set: Vec::new(),
    };
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("option '{flag}' needs a value"))?;
        let number =
            |v: &str| v.parse::<u64>().map_err(|_| format!("option '{flag}': '{v}' is not a whole number"));
        match flag.as_str() {
            "--key" => o.key = value.clone(),
            "--values" => o.values = value.split(',').map(String::from).collect(),
            "--seeds" => o.seeds = number(value)?,
            "--minutes" => o.minutes = number(value)?,
            "--set" => {
                for kv in value.split(',') {
                    let (k, v) = kv
                        .split_once('=')
                        .ok_or_else(|| format!("option '--set': '{kv}' is not KEY=VALUE"))?;
                    o.set.push((k.to_string(), v.to_string()));
                }
            }
            _ => {
                return Err(format!(
                    "unknown option '{flag}' (use --key, --values, --seeds, --minutes, --set)"
                ));
            }
        }
    }
    Ok(o)
}

fn load_cumberland() -> Result<CsrGraph, String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let path = [root.join("../../scenario/maps"), root.join("../../../shared/maps")]
        .into_iter()
        .map(|b| b.join("cumberland/cumberland.graph"))
        .find(|p| p.exists())
        .ok_or("cumberland.graph not found under scenario/maps")?;
    scenario::graph::load(&path).map(|g| CsrGraph::from_patrol_graph(&g)).map_err(|e| e.to_string())
}

/// One row: every seed of one team with one value.
fn row(graph: &CsrGraph, o: &Options, robots: usize, value: &str) -> Result<String, String> {
    let team = sim::paper_virtual_team(graph, robots).ok_or("no such team")?;
    let (mut pooled, mut means, mut awarded, mut negotiations, mut never) = (Vec::new(), Vec::new(), 0, 0, 0);
    for seed in 1..=o.seeds {
        let mut cfg = SimConfig::new(Method::Saude, team.clone(), seed);
        cfg.duration = SimDuration::from_secs(o.minutes * 60);
        cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
        for (k, v) in &o.set {
            cfg.params.saude.set(k, v).map_err(|e| e.to_string())?;
        }
        cfg.params.saude.set(&o.key, value).map_err(|e| e.to_string())?;
        let r = sim::run(graph, &cfg).map_err(|e| e.to_string())?;
        pooled.extend_from_slice(r.monitor.intervals());
        means.extend(r.monitor.waiting().map(|w| w.mean));
        awarded += r.events.awarded;
        negotiations += r.events.negotiations;
        never += r.monitor.never_visited().len();
    }
    let s = Summary::of(&pooled).ok_or("no waiting time: no target was visited twice")?;
    let (lo, hi) = means.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &m| (l.min(m), h.max(m)));
    let share = 100.0 * awarded as f64 / negotiations.max(1) as f64;
    Ok(format!(
        "| {robots} | {value} | {:.0} / {:.0} / {:.0} | {lo:.0}-{hi:.0} | {share:.0} % | {never} |",
        s.mean, s.std, s.max
    ))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let o = match parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("saude_weights: {e}");
            std::process::exit(2);
        }
    };
    let graph = match load_cumberland() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("saude_weights: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "SAUDE, Cumberland, {} min, seeds 1-{}, {} varied{}",
        o.minutes,
        o.seeds,
        o.key,
        if o.set.is_empty() { String::new() } else { format!(", fixed {:?}", o.set) }
    );
    println!(
        "| robots | {} | waiting mean / std / max (s) | per-seed means | awarded | never visited |",
        o.key
    );
    println!("|---|---|---|---|---|---|");
    for robots in [2, 4, 6] {
        for value in &o.values {
            match row(&graph, &o, robots, value) {
                Ok(line) => println!("{line}"),
                Err(e) => {
                    eprintln!("saude_weights: {e}");
                    std::process::exit(2);
                }
            }
        }
    }
}
