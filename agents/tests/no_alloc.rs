//! The agent core's steady-state tick allocates nothing: a counting allocator around a robot
//! driving a long arc (each method's strategy, the navigator, the route, the watchdog).

mod support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use agents::core::TickOutput;
use allocation::capability::{CapabilityModel, score};
use allocation::{AgentSetup, Method};
use support::{Body, at_tick, graph, new_core, open_map};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the measuring test's thread counts: the test harness's own thread may allocate at any
    // moment (its bookkeeping after spawning the test), which a loaded machine moves into the
    // measured stretch. Const-initialised and without a destructor, so reading it never allocates.
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count_allocation() {
    if COUNTED.try_with(std::cell::Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Count this thread's allocations from now on.
fn count_this_thread() {
    COUNTED.with(|c| c.set(true));
}

// SAFETY: every method forwards to the system allocator with its arguments unchanged, so it
// keeps `System`'s guarantees; counting is one relaxed atomic add, which allocates nothing.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_allocation();
        // SAFETY: the caller's guarantees for `alloc` (non-zero size) are `System.alloc`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` (every allocation here does), with this `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_allocation();
        // SAFETY: `ptr` came from `System` with `layout`; the caller guarantees `new_size`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        // 15 s of driving down the 12 m arc
        for j in k..k + 150 {
            body.tick(&mut core, at_tick(j), &[], &mut out);
        }
        let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(out.goal, Some(1), "{method:?}");
        assert_eq!(allocated, 0, "{method:?}: {allocated} allocations in 150 steady ticks");
    }
}
