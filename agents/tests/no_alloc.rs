//! The agent core's steady-state tick allocates nothing: a counting allocator around a robot
//! driving a long arc (each method's strategy, the navigator, the route, the watchdog).

mod support;

use agents::core::TickOutput;
use allocation::capability::{CapabilityModel, score};
use allocation::{AgentSetup, Method};
use support::{Body, at_tick, graph, new_core, open_map};
use test_support::{CountingAllocator, allocations, count_this_thread};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn driving_an_arc_allocates_nothing_per_tick() {
    count_this_thread();
    let task =
        allocation::ontology::parse_task(allocation::ontology::PATROLLING_OWL, "shipped", "Patrolling")
            .expect("shipped task");
    let model = CapabilityModel::new().with("velocity", 0.4).with("acceleration", 1.0).with("mass", 0.1);
    for method in [Method::Saude, Method::Dtag, Method::Dtap, Method::Dtas] {
        let map = open_map(14.0, 4.0);
        let g = graph(&[[1.0, 2.0], [13.0, 2.0]], &[(0, 1)]);
        let setup = AgentSetup {
            id: 0,
            n_agents: 1,
            graph: g.clone(),
            start: 0,
            velocity: 0.4,
            score: score(&task, &model),
            params: Default::default(),
        };
        let strategy = allocation::build(method, setup);
        let mut core = new_core(0, &map, g, strategy);
        let mut body = Body::new(map, [1.0, 2.0], 0.0);
        let mut out = TickOutput::default();
        // warm up: the first goal, the route, the arc's polyline, the first messages
        let mut k = 1;
        while k < 100 {
            body.tick(&mut core, at_tick(k), &[], &mut out);
            k += 1;
        }
        assert_eq!(out.goal, Some(1), "{method:?} is not driving to vertex 1");
        let before = allocations();
        // 15 s of driving down the 12 m arc
        for j in k..k + 150 {
            body.tick(&mut core, at_tick(j), &[], &mut out);
        }
        let allocated = allocations() - before;
        assert_eq!(out.goal, Some(1), "{method:?}");
        assert_eq!(allocated, 0, "{method:?}: {allocated} allocations in 150 steady ticks");
    }
}
