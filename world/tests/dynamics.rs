//! The shipped Cumberland walls really cut corridors; people walk clear of walls on their
//! schedule and scans see them; odometry follows the robot and drifts only with noise.

mod common;

use world::walls::Rect;
use world::{VelocityCommand, World};

/// Cells of `map` covered by `r`: (blocked, free).
fn covered(map: &scenario::map::OccupancyMap, r: &Rect) -> (usize, usize) {
    let (mut blocked, mut free) = (0, 0);
    let res = map.resolution as f32;
    let mut y = r.min[1] + res / 2.0;
    while y < r.max[1] {
        let mut x = r.min[0] + res / 2.0;
        while x < r.max[0] {
            if map.blocked_at(x as f64, y as f64) {
                blocked += 1;
            } else {
                free += 1;
            }
            x += res;
        }
        y += res;
    }
    (blocked, free)
}

#[test]
fn cumberland_walls_close_real_corridors_and_hide_when_open() {
    let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
    for w in &s.walls {
        let closed = Rect::from_centre(w.closed, w.size);
        // a closed wall spans from wall to wall: both ends (along its long side) are on walls,
        // its middle is free corridor
        let long_x = w.size[0] > w.size[1];
        let end = |t: f64| {
            if long_x {
                [w.closed[0] + t * w.size[0] / 2.0, w.closed[1]]
            } else {
                [w.closed[0], w.closed[1] + t * w.size[1] / 2.0]
            }
        };
        let e0 = end(-0.97);
        let e1 = end(0.97);
        assert!(
            s.map.blocked_at(e0[0], e0[1]) && s.map.blocked_at(e1[0], e1[1]),
            "{}: ends not on walls",
            w.name
        );
        assert!(!s.map.blocked_at(w.closed[0], w.closed[1]), "{}: middle is not free", w.name);
        let (_, free) = covered(&s.map, &closed);
        assert!(free > 10, "{} closes nothing", w.name);
        // no target under a wall, open or closed, and nothing within reach of a robot when open
        for v in &s.graph.vertices {
            let p = [v.position_m[0] as f32, v.position_m[1] as f32];
            assert!(closed.distance(p) > 0.5, "{} closed covers vertex {}", w.name, v.id);
            let open = Rect::from_centre(w.open, w.size);
            assert!(open.distance(p) > 1.5, "{} open lies near vertex {}", w.name, v.id);
        }
    }
}

#[test]
fn people_walk_on_schedule_clear_of_walls_and_scans_see_them() {
    // grid-test: one person, walks 60 s then rests 30 s; starts walking at 0
    let s = common::grid_variant(&[]);
    let mut w = World::new(&s, 2, 9).unwrap();
    let mut beams = vec![0.0f32; 512];
    let mut seen = 0;
    let mut moved = 0.0;
    let mut last: Option<[f64; 2]> = None;
    for tick in 0..(120 * 50) {
        w.step_physics(&[]);
        let t = w.time().as_secs_f64();
        let people: Vec<[f64; 2]> = w.people_positions().collect();
        let walking = !people.is_empty();
        assert_eq!(walking, (t % 90.0) < 60.0 && t > 0.0, "t = {t}");
        for p in &people {
            assert!(w.map().disc_is_free(p[0], p[1], 0.2), "person inside a wall at {p:?}");
            if let Some(q) = last {
                moved += (p[0] - q[0]).hypot(p[1] - q[1]);
            }
            last = Some(*p);
        }
        if !walking {
            last = None;
        }
        if tick % 50 == 0 && walking {
            // does any beam of robot 0's exact scan end on the person's disc?
            w.scan_exact(0, &mut beams);
            let pose = w.robot_pose(0);
            let p = people[0];
            let spec = *w.sensor_spec(0);
            let n = spec.beams as usize;
            let step = spec.fov / (n - 1) as f64;
            for (i, r) in beams[..n].iter().enumerate() {
                let a = pose.theta - spec.fov / 2.0 + i as f64 * step;
                let hit = [pose.x + *r as f64 * a.cos(), pose.y + *r as f64 * a.sin()];
                if (*r as f64) < spec.range && ((hit[0] - p[0]).hypot(hit[1] - p[1]) - 0.25).abs() < 0.01 {
                    seen += 1;
                    break;
                }
            }
        }
    }
    assert!(moved > 30.0, "the person should walk about 0.7 m/s x 90 s, walked {moved}");
    assert!(seen > 0, "robot 0's laser never saw the person");
}

#[test]
fn odometry_tracks_the_robot_and_drifts_only_with_noise() {
    let drive = |noise: &str| {
        let s =
            common::grid_variant(&[("count = 1", "count = 0"), ("[[robots]]\nname = \"Robot_0\"", noise)]);
        let mut w = World::new(&s, 1, 4).unwrap();
        let cmd = [VelocityCommand { linear: 0.3, angular: 0.2, goal: None, interferences: 0 }];
        for _ in 0..(30 * 50) {
            w.step_physics(&cmd);
        }
        let (o, p) = (w.odometry(0).pose, w.robot_pose(0));
        ((o.x - p.x).hypot(o.y - p.y), (o.theta - p.theta).abs())
    };
    let (d0, a0) =
        drive("[odometry]\nlinear_noise = 0.0\nangular_noise = 0.0\n[[robots]]\nname = \"Robot_0\"");
    assert!(d0 < 0.01 && a0 < 1e-3, "noise-free odometry should match the true pose: {d0} m, {a0} rad");
    let (d1, a1) =
        drive("[odometry]\nlinear_noise = 0.05\nangular_noise = 0.05\n[[robots]]\nname = \"Robot_0\"");
    assert!(d1 > d0 && a1 > a0, "noise should make odometry drift: {d1} m, {a1} rad");
    assert!(d1 < 1.0, "but not absurdly after 9 m: {d1}");
}
