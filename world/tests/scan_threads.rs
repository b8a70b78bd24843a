//! The world's range scans on two threads give the same ranges, bit for bit, as on one: each
//! robot's noise is its own stream, drawn in the same order whichever thread scans it.

use world::World;
use world::scripted::ScriptedDriver;

#[test]
fn two_scan_threads_give_the_ranges_of_one_bit_for_bit() {
    let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
    let team = 48;
    let mut one = World::new(&s, team, 9).unwrap();
    let mut two = World::new(&s, team, 9).unwrap();
    one.set_scan_threads(1).unwrap();
    two.set_scan_threads(2).unwrap();
    let mut driver = ScriptedDriver::new(&one, &s.graph, 9);
    let mut commands = Vec::new();
    let mut scans = 0;
    for tick in 0..1500 {
        if tick % 5 == 0 {
            driver.commands(&one, &mut commands);
        }
        one.step_physics(&commands);
        two.step_physics(&commands);
        one.take_due_scans();
        two.take_due_scans();
        let due: Vec<usize> = one.due_scans().collect();
        assert_eq!(due, two.due_scans().collect::<Vec<_>>(), "tick {tick}");
        assert!(due.len() >= 8, "enough scans per tick for the helper to take a share");
        for &r in &due {
            let (a, b) = (one.last_scan(r), two.last_scan(r));
            assert_eq!(a.len(), 360);
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "tick {tick}, robot {r}: the two-thread scan differs");
            scans += 1;
        }
        // Odometry draws from the same streams: they stay in step too.
        assert_eq!(one.odometry(tick % team), two.odometry(tick % team));
    }
    assert!(scans >= 14_000, "{scans} scans compared");
    assert_eq!(one.monitor().visits_csv(), two.monitor().visits_csv());
}
