//! A range scan allocates nothing once the world has taken one: every robot's scans (noise
//! included) on Cumberland while the team moves, and a tick's due scans on two threads, counted
//! by a global allocator. Alone in its binary, because the count is process-wide.

use test_support::{CountingAllocator, allocations, count_this_thread};
use world::World;
use world::scripted::ScriptedDriver;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn scans_after_the_first_allocate_nothing() {
    let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
    let team = 24;
    let mut w = World::new(&s, team, 5).unwrap();
    let mut driver = ScriptedDriver::new(&w, &s.graph, 5);
    let mut buf = vec![0.0f32; 360];
    for r in 0..team {
        w.scan(r, &mut buf);
    }
    count_this_thread();
    let mut scans = 0;
    let allocated = allocations_while_driving(&mut w, &mut driver, |w| {
        for r in 0..team {
            if w.scan_due(r) {
                w.scan(r, &mut buf);
                scans += 1;
            }
        }
    });
    assert!(scans >= 2000, "{scans} scans");
    assert_eq!(allocated, 0, "{allocated} allocations in {scans} scans");

    // A tick's due scans on two threads: handing half of them to the helper thread and taking
    // them back allocates nothing on the world's thread either (the helper runs the same scans).
    w.set_scan_threads(2).unwrap();
    w.take_due_scans();
    let allocated = allocations_while_driving(&mut w, &mut driver, World::take_due_scans);
    assert_eq!(allocated, 0, "{allocated} allocations in 500 ticks of due scans on two threads");
}

/// Drive the team for 500 physics ticks (commands at the control rate) and count the
/// allocations of `scan` after each step.
fn allocations_while_driving(
    w: &mut World,
    driver: &mut ScriptedDriver,
    mut scan: impl FnMut(&mut World),
) -> u64 {
    let mut commands = Vec::new();
    let mut allocated = 0;
    for tick in 0..500 {
        if tick % 5 == 0 {
            driver.commands(w, &mut commands);
        }
        w.step_physics(&commands);
        let before = allocations();
        scan(w);
        allocated += allocations() - before;
    }
    allocated
}
