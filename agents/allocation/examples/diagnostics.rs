//! Developer diagnostics: one run per method with event counts (not part of the table).
use allocation::Method;
use allocation::graph::CsrGraph;
use allocation::sim::{self, Dynamics, SimConfig};
use scenario::time::SimDuration;

fn main() {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/maps/cumberland/cumberland.graph");
    let graph = CsrGraph::from_patrol_graph(&scenario::graph::load(&p).unwrap());
    let dyn_on = std::env::args().any(|a| a == "--dyn");
    for n in [2usize, 6] {
        for method in Method::ALL {
            let mut cfg = SimConfig::new(method, sim::paper_virtual_team(&graph, n).unwrap(), 1);
            if let Ok(w) = std::env::var("UW") {
                cfg.saude.utility_cost_weight = w.parse().unwrap();
            }
            cfg.duration = SimDuration::from_secs(1800);
            if dyn_on {
                cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
            }
            let r = sim::run(&graph, &cfg).unwrap();
            let w = r.monitor.waiting();
            println!(
                "{n} {method}: visits {} mean {:.0} std {:.0} max {:.0} unresolved {} idle {:.2?} dist {:.0?}\n   {:?}",
                r.monitor.visits().len(),
                w.mean,
                w.std,
                w.max,
                r.unresolved_duplicates,
                r.idle_fraction,
                r.distance_m,
                r.events
            );
        }
    }
}
