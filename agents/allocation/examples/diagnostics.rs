//! One simulated run per method on Cumberland with protocol counters, idle fractions and
//! distances driven: for understanding the Table 3 numbers.
//!
//! Run: `cargo run --release -p allocation --example diagnostics [-- ROBOTS [SEED]]`
//! (ROBOTS is 2, 4 or 6; default 6).

use std::path::PathBuf;

use allocation::Method;
use allocation::graph::CsrGraph;
use allocation::sim::{self, Dynamics, SimConfig};
use scenario::time::SimDuration;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let robots: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(6);
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let Some(path) = [root.join("../../scenario/maps"), root.join("../../../shared/maps")]
        .into_iter()
        .map(|b| b.join("cumberland/cumberland.graph"))
        .find(|p| p.exists())
    else {
        eprintln!("diagnostics: cumberland.graph not found under scenario/maps");
        std::process::exit(1);
    };
    let graph = match scenario::graph::load(&path) {
        Ok(g) => CsrGraph::from_patrol_graph(&g),
        Err(e) => {
            eprintln!("diagnostics: {e}");
            std::process::exit(1);
        }
    };
    let Some(team) = sim::paper_virtual_team(&graph, robots) else {
        eprintln!("diagnostics: the paper's teams have 2, 4 or 6 robots, not {robots}");
        std::process::exit(2);
    };
    for method in Method::ALL {
        let mut cfg = SimConfig::new(method, team.clone(), seed);
        cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
        let r = sim::run(&graph, &cfg).expect("valid configuration");
        // NaN: no target was visited twice.
        let nan = f64::NAN;
        let (mean, std, max) = r.monitor.waiting().map_or((nan, nan, nan), |w| (w.mean, w.std, w.max));
        println!(
            "{method}: visits {} waiting mean {:.1} std {:.1} max {:.1} s; metres per visit {:.1}; idle {:.2?}",
            r.monitor.visits().len(),
            mean,
            std,
            max,
            r.distance_m.iter().sum::<f64>() / r.monitor.visits().len().max(1) as f64,
            r.idle_fraction
        );
        println!("    {:?}", r.events);
    }
}
