//! Laser readings in a known box, moving walls seen by scans, and the fast scan agreeing with
//! the rapier ray-cast oracle.

mod common;

use world::World;

/// Expected distance from `p` along angle `a` to the inner faces of box [x0, x1] x [y0, y1].
fn box_distance(p: [f64; 2], a: f64, lo: [f64; 2], hi: [f64; 2]) -> f64 {
    let (dx, dy) = (a.cos(), a.sin());
    let tx = if dx > 1e-12 {
        (hi[0] - p[0]) / dx
    } else if dx < -1e-12 {
        (lo[0] - p[0]) / dx
    } else {
        f64::INFINITY
    };
    let ty = if dy > 1e-12 {
        (hi[1] - p[1]) / dy
    } else if dy < -1e-12 {
        (lo[1] - p[1]) / dy
    } else {
        f64::INFINITY
    };
    tx.min(ty)
}

#[test]
fn laser_in_a_known_box_reads_the_known_distances() {
    // 8 x 6 m box of 0.05 m cells with 0.1 m walls: inner faces at x 0.1..7.9, y 0.1..5.9
    let start = [3.0, 2.2];
    for noise in [0.0, 0.002] {
        let (s, dir) = common::box_scenario(&format!("box{noise}"), 160, 120, 0.05, 2, start, noise);
        let mut w = World::new(&s, 1, 3).unwrap();
        let mut out = vec![0.0f32; 360];
        let info = w.scan(0, &mut out);
        let pose = w.robot_pose(0);
        assert!((pose.x - start[0]).abs() < 1e-6 && (pose.y - start[1]).abs() < 1e-6);
        for (i, r) in out.iter().enumerate() {
            let a = pose.theta + (info.angle_min + i as f32 * info.angle_step) as f64;
            let want = box_distance(start, a, [0.1, 0.1], [7.9, 5.9]);
            assert!((*r as f64 - want).abs() < 0.01, "noise {noise} beam {i}: read {r}, expected {want:.4}");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn moving_wall_closes_the_corridor_at_its_time_and_the_scan_sees_it() {
    // Robot 0 at vertex 8 (7.125, 7.275) faces north up the corridor x 5.775..8.625. The wall
    // "corridor-1" starts closing at 60 s (2 s move) to y 10.05 +- 0.15: front face at 9.9 m.
    let s = common::grid_variant(&[
        ("count = 1", "count = 0"),
        ("start_vertex = 0", "start_vertex = 8\nstart_heading_deg = 90"),
    ]);
    let mut w = World::new(&s, 2, 1).unwrap();
    let mut out = vec![0.0f32; 360];
    let info = w.scan(0, &mut out);
    // the beam closest to straight ahead
    let ahead = (0..360).min_by(|a, b| {
        let fa = (info.angle_min + *a as f32 * info.angle_step).abs();
        let fb = (info.angle_min + *b as f32 * info.angle_step).abs();
        fa.total_cmp(&fb)
    });
    let ahead = ahead.unwrap();
    let front = |w: &mut World, out: &mut Vec<f32>| {
        w.scan_exact(0, out);
        out[ahead]
    };
    while w.time().as_secs_f64() < 59.99 {
        w.step_physics(&[]);
    }
    assert!(!w.wall_state(0).1);
    assert!(front(&mut w, &mut out) > 9.99, "corridor open before 60 s: {}", out[ahead]);
    while w.time().as_secs_f64() < 61.0 {
        w.step_physics(&[]);
    }
    assert!(!w.wall_state(0).1, "still moving at 61 s");
    while w.time().as_secs_f64() < 62.5 {
        w.step_physics(&[]);
    }
    assert!(w.wall_state(0).1, "closed after 62 s");
    let expect = 9.9 - 7.275;
    let got = front(&mut w, &mut out);
    assert!((got as f64 - expect).abs() < 0.01, "scan sees the wall at {got}, expected {expect}");
    let mut oracle = vec![0.0f32; 360];
    w.scan_oracle(0, &mut oracle);
    assert!((oracle[ahead] - got).abs() < 1e-3, "oracle {} vs fast {got}", oracle[ahead]);
    // and it reopens at 180 s
    while w.time().as_secs_f64() < 183.0 {
        w.step_physics(&[]);
    }
    assert!(front(&mut w, &mut out) > 9.99);
}

/// Compare fast and oracle scans for every robot; return (beams compared, grazing mismatches,
/// non-grazing mismatches).
fn compare(w: &mut World) -> (usize, usize, usize) {
    let mut fast = vec![0.0f32; 512];
    let mut oracle = vec![0.0f32; 512];
    let (mut n, mut grazing, mut bad) = (0, 0, 0);
    for r in 0..w.robots().len() {
        let spec = *w.sensor_spec(r);
        let beams = spec.beams as usize;
        w.scan_exact(r, &mut fast);
        w.scan_oracle(r, &mut oracle);
        let info = {
            let mut tmp = vec![0.0f32; 512];
            w.scan(r, &mut tmp)
        };
        let theta = w.robot_pose(r).theta as f32;
        for i in 0..beams {
            n += 1;
            if (fast[i] - oracle[i]).abs() <= 1e-3 {
                continue;
            }
            // grazing: the oracle itself jumps by > 1 cm within +-1 mrad of this beam
            let a = theta + info.angle_min + i as f32 * info.angle_step;
            let lo = w.physics().oracle_ray(r, a - 1e-3, spec.range as f32);
            let hi = w.physics().oracle_ray(r, a + 1e-3, spec.range as f32);
            if (lo - oracle[i]).abs() > 0.01 || (hi - oracle[i]).abs() > 0.01 {
                grazing += 1;
            } else {
                bad += 1;
                eprintln!("robot {r} beam {i}: fast {} oracle {}", fast[i], oracle[i]);
            }
        }
    }
    (n, grazing, bad)
}

#[test]
fn fast_scan_agrees_with_the_rapier_oracle_on_cumberland() {
    // 48 robots (many near each other), walls closed from the start, after some driving
    // robots 1, 7, 13... carry the depth camera (58 deg, 3.5 m), the others the 270 deg laser
    let s = common::variant(
        "cumberland",
        &[
            ("initially_closed = false", "initially_closed = true"),
            ("sensor = \"laser\"\nstart = [26.25", "sensor = \"depth\"\nstart = [26.25"),
        ],
    );
    let mut w = World::new(&s, 48, 5).unwrap();
    let graph = scenario::embedded::find("cumberland").unwrap().load().unwrap().graph;
    let mut driver = world::scripted::ScriptedDriver::new(&w, &graph, 5);
    let mut cmds = Vec::new();
    let mut total = (0, 0, 0);
    for round in 0..3 {
        for _ in 0..250 {
            driver.commands(&w, &mut cmds);
            w.step_physics(&cmds);
        }
        let (n, g, b) = compare(&mut w);
        total = (total.0 + n, total.1 + g, total.2 + b);
        eprintln!("round {round}: {n} beams, {g} grazing, {b} mismatched");
    }
    assert_eq!(w.robots().iter().filter(|r| r.sensor == scenario::spec::SensorKind::Depth).count(), 8);
    assert_eq!(total.2, 0, "non-grazing beams disagreeing by more than 1 mm: {total:?}");
    assert!(total.1 * 100 < total.0, "grazing beams should be rare: {total:?}");
}
