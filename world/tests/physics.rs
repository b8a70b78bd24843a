//! Robots stop at walls (no tunnelling at max speed, even for a very fast robot).

mod common;

use world::{VelocityCommand, World};

/// Drive robot 0 straight north from vertex 0 of the grid map into the outer wall, whose inner
/// face is at y = 25.725 m (the top pixel row), and check it stops against it.
fn drive_into_north_wall(max_velocity: &str, max_acc: &str, seconds: u64) {
    let s = common::grid_variant(&[
        ("max_velocity = 0.4", max_velocity),
        ("max_acceleration = 1.0\nmass = 0.10", max_acc),
        ("start_vertex = 0", "start_vertex = 0\nstart_heading_deg = 90"),
        ("count = 1", "count = 0"),
    ]);
    let mut w = World::new(&s, 1, 1).unwrap();
    let r = w.robots()[0].radius;
    let v = w.robots()[0].max_velocity;
    let cmd = [VelocityCommand { linear: v, angular: 0.0, goal: None, interferences: 0 }];
    let mut max_y: f64 = 0.0;
    for _ in 0..seconds * 50 {
        w.step_physics(&cmd);
        max_y = max_y.max(w.robot_pose(0).y);
    }
    let face = 25.725;
    let y = w.robot_pose(0).y;
    assert!(max_y <= face - r + 0.02, "robot centre reached {max_y}, wall face at {face}, radius {r}");
    assert!(y >= face - r - 0.03, "robot should be resting against the wall, at {y}");
    assert_eq!(w.monitor().robots_inside_walls(), 0);
}

#[test]
fn robot_at_max_speed_stops_at_the_wall() {
    drive_into_north_wall("max_velocity = 0.4", "max_acceleration = 1.0\nmass = 0.10", 10);
}

#[test]
fn very_fast_robot_does_not_tunnel_through_a_one_pixel_wall() {
    // 8 m/s = 16 cm per 50 Hz step, more than twice the 7.5 cm wall: CCD must stop it
    drive_into_north_wall("max_velocity = 8.0", "max_acceleration = 100.0\nmass = 0.10", 3);
}

#[test]
fn velocity_and_acceleration_limits_hold() {
    let s = common::grid_variant(&[("count = 1", "count = 0"), ("start_vertex = 0", "start_vertex = 12")]);
    let mut w = World::new(&s, 2, 1).unwrap();
    let cmd = [
        VelocityCommand { linear: 5.0, angular: 0.0, goal: None, interferences: 0 },
        VelocityCommand { linear: 5.0, angular: 0.0, goal: None, interferences: 0 },
    ];
    let x0 = w.robot_pose(0).x;
    w.step_physics(&cmd);
    // after one 20 ms step at 1 m/s^2 the speed is at most 0.02 m/s
    let (v, _) = w.physics().velocity(w.physics().robots[0]);
    assert!(v[0].hypot(v[1]) <= 0.0201, "{v:?}");
    for _ in 0..200 {
        w.step_physics(&cmd);
    }
    let (v, _) = w.physics().velocity(w.physics().robots[0]);
    assert!((v[0].hypot(v[1]) - 0.4).abs() < 1e-3, "capped at 0.4 m/s: {v:?}");
    let (v1, _) = w.physics().velocity(w.physics().robots[1]);
    assert!(v1[0].hypot(v1[1]) <= 0.15 + 1e-3, "robot 1 capped at 0.15 m/s: {v1:?}");
    assert!(w.robot_pose(0).x > x0);
}
