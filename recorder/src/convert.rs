//! Pure conversions from the scenario and the bus's wire types to Foxglove's well-known message
//! types (`foxglove::messages`), so Foxglove and Lichtblick show a recording with no set-up.
//!
//! Frames: everything is in the map frame `map` (metres, as the scenario's map and graph); robot
//! `k` is the frame `robot_<k>`, published as a transform from `map` at every control tick.
//! Timestamps are sim time since the start of the trial (Foxglove shows them as 1970-01-01 plus
//! the sim time).

use bus::wire::AgentSet;
use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, Grid, KeyValuePair, LaserScan,
    LinePrimitive, Log, PackedElementField, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3, line_primitive, log::Level,
    packed_element_field::NumericType,
};
use scenario::SimTime;
use scenario::graph::PatrolGraph;
use scenario::map::{Cell, OccupancyMap};
use scenario::spec::MovingWallSpec;

/// The fixed frame of every recording.
pub const MAP_FRAME: &str = "map";

/// The frame of robot `k`.
pub fn robot_frame(k: usize) -> String {
    format!("robot_{k}")
}

/// A sim time as a Foxglove timestamp.
pub fn timestamp(t: SimTime) -> Timestamp {
    let us = t.micros();
    Timestamp::new((us / 1_000_000) as u32, ((us % 1_000_000) * 1000) as u32)
}

/// A sim time as MCAP log time (nanoseconds).
pub fn log_time(t: SimTime) -> u64 {
    t.micros() * 1000
}

fn pose_2d(x: f64, y: f64, theta: f64) -> Pose {
    Pose { position: Some(Vector3 { x, y, z: 0.0 }), orientation: Some(yaw(theta)) }
}

/// A rotation of `theta` about z.
pub fn yaw(theta: f64) -> Quaternion {
    let (s, c) = (theta / 2.0).sin_cos();
    Quaternion { x: 0.0, y: 0.0, z: s, w: c }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// The occupancy map as a grid of int8 cells in ROS's occupancy convention (0 free, 100
/// occupied, -1 unknown), which Foxglove's 3D panel colours as a map. Rows run bottom-up from the
/// map's origin, as in [`OccupancyMap::cells`].
pub fn map_grid(map: &OccupancyMap) -> Grid {
    let data: Vec<u8> = map
        .cells
        .iter()
        .map(|c| match c {
            Cell::Free => 0u8,
            Cell::Occupied => 100u8,
            Cell::Unknown => (-1i8) as u8,
        })
        .collect();
    Grid {
        timestamp: Some(timestamp(SimTime::ZERO)),
        frame_id: MAP_FRAME.into(),
        pose: Some(pose_2d(map.origin[0], map.origin[1], 0.0)),
        column_count: map.width,
        cell_size: Some(Vector2 { x: map.resolution, y: map.resolution }),
        row_stride: map.width,
        cell_stride: 1,
        fields: vec![PackedElementField {
            name: "occupancy".into(),
            offset: 0,
            r#type: NumericType::Int8 as i32,
        }],
        data: data.into(),
    }
}

fn point(p: [f64; 2], z: f64) -> Point3 {
    Point3 { x: p[0], y: p[1], z }
}

fn text(p: [f64; 2], z: f64, label: String, size: f64) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose_2d(p[0], p[1] + size, 0.0).with_z(z)),
        billboard: true,
        font_size: size,
        scale_invariant: false,
        color: Some(colour(0.1, 0.1, 0.1, 1.0)),
        text: label,
    }
}

trait WithZ {
    fn with_z(self, z: f64) -> Self;
}
impl WithZ for Pose {
    fn with_z(mut self, z: f64) -> Self {
        if let Some(p) = self.position.as_mut() {
            p.z = z;
        }
        self
    }
}

/// The patrol graph: one entity with a sphere and a label per vertex and one line per listed arc
/// (both directions of an edge draw the same segment).
pub fn graph_scene(graph: &PatrolGraph) -> SceneUpdate {
    let vertex = colour(0.15, 0.35, 0.85, 0.9);
    let spheres = graph
        .vertices
        .iter()
        .map(|v| SpherePrimitive {
            pose: Some(pose_2d(v.position_m[0], v.position_m[1], 0.0)),
            size: Some(Vector3 { x: 0.3, y: 0.3, z: 0.3 }),
            color: Some(vertex),
        })
        .collect();
    let mut points = Vec::new();
    for v in &graph.vertices {
        for a in &v.arcs {
            if let Some(to) = graph.vertices.get(a.to as usize) {
                points.push(point(v.position_m, 0.01));
                points.push(point(to.position_m, 0.01));
            }
        }
    }
    let lines = vec![LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(pose_2d(0.0, 0.0, 0.0)),
        thickness: 0.05,
        scale_invariant: false,
        points,
        color: Some(colour(0.3, 0.3, 0.3, 0.8)),
        colors: Vec::new(),
        indices: Vec::new(),
    }];
    let texts = graph.vertices.iter().map(|v| text(v.position_m, 0.2, v.id.to_string(), 0.35)).collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(SimTime::ZERO)),
            frame_id: MAP_FRAME.into(),
            id: "patrol-graph".into(),
            spheres,
            lines,
            texts,
            ..Default::default()
        }],
    }
}

/// Every moving wall at sim time `t`: a box at its centre, dark when closed, light while open or
/// moving (the state is [`MovingWallSpec::state_at`], the very function the world moves it by).
pub fn walls_scene(walls: &[MovingWallSpec], t: SimTime) -> SceneUpdate {
    let entities = walls
        .iter()
        .map(|w| {
            let (centre, closed) = w.state_at(t);
            let shade = if closed { colour(0.2, 0.2, 0.2, 0.95) } else { colour(0.6, 0.6, 0.6, 0.6) };
            SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: MAP_FRAME.into(),
                id: format!("wall-{}", w.name),
                metadata: vec![KeyValuePair { key: "closed".into(), value: closed.to_string() }],
                cubes: vec![CubePrimitive {
                    pose: Some(pose_2d(centre[0], centre[1], 0.0).with_z(0.25)),
                    size: Some(Vector3 { x: w.size[0], y: w.size[1], z: 0.5 }),
                    color: Some(shade),
                }],
                ..Default::default()
            }
        })
        .collect();
    SceneUpdate { deletions: Vec::new(), entities }
}

/// Whether any wall moves between `a` and `b` (a new wall scene is due at `b`).
pub fn walls_changed(walls: &[MovingWallSpec], a: SimTime, b: SimTime) -> bool {
    walls.iter().any(|w| w.state_at(a) != w.state_at(b))
}

/// Robot bodies: a cylinder of each robot's radius, locked to its frame, with its name.
pub fn robots_scene(robots: &[(String, f64)]) -> SceneUpdate {
    let entities = robots
        .iter()
        .enumerate()
        .map(|(k, (name, radius))| SceneEntity {
            timestamp: Some(timestamp(SimTime::ZERO)),
            frame_id: robot_frame(k),
            id: format!("robot-{k}"),
            frame_locked: true,
            cylinders: vec![CylinderPrimitive {
                pose: Some(pose_2d(0.0, 0.0, 0.0).with_z(0.15)),
                size: Some(Vector3 { x: 2.0 * radius, y: 2.0 * radius, z: 0.3 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: Some(robot_colour(k)),
            }],
            texts: vec![text([0.0, 0.0], 0.5, format!("{k} {name}"), 0.3)],
            ..Default::default()
        })
        .collect();
    SceneUpdate { deletions: Vec::new(), entities }
}

/// The colour of a walking person (a resting one is drawn fully transparent).
const PERSON: Color = Color { r: 0.95, g: 0.75, b: 0.1, a: 0.9 };

/// A reusable people scene of `count` persons: one entity `person-<k>` each, a cylinder of the
/// person's radius and a `walking` metadata entry; [`set_people`] refills it in place every
/// control tick. A resting person (out of the building) stays in the scene, hidden (alpha 0,
/// `walking` false), so the per-tick path allocates nothing.
pub fn people_scene(count: usize) -> SceneUpdate {
    let entities = (0..count)
        .map(|k| SceneEntity {
            timestamp: Some(timestamp(SimTime::ZERO)),
            frame_id: MAP_FRAME.into(),
            id: format!("person-{k}"),
            metadata: vec![KeyValuePair { key: "walking".into(), value: String::with_capacity(5) }],
            cylinders: vec![CylinderPrimitive {
                pose: Some(pose_2d(0.0, 0.0, 0.0).with_z(0.85)),
                size: Some(Vector3 { x: 0.5, y: 0.5, z: 1.7 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: Some(PERSON),
            }],
            ..Default::default()
        })
        .collect();
    SceneUpdate { deletions: Vec::new(), entities }
}

/// Write one tick's people into `msg` (from [`people_scene`]); persons past `people` keep their
/// last state.
pub fn set_people(msg: &mut SceneUpdate, t: SimTime, people: &[bus::wire::PersonPose]) {
    for (e, p) in msg.entities.iter_mut().zip(people) {
        e.timestamp = Some(timestamp(t));
        if let Some(kv) = e.metadata.first_mut() {
            kv.value.clear();
            kv.value.push_str(if p.walking { "true" } else { "false" });
        }
        if let Some(c) = e.cylinders.first_mut() {
            c.pose = Some(pose_2d(p.x, p.y, 0.0).with_z(0.85));
            c.size = Some(Vector3 { x: 2.0 * p.radius, y: 2.0 * p.radius, z: 1.7 });
            c.color = Some(Color { a: if p.walking { PERSON.a } else { 0.0 }, ..PERSON });
        }
    }
}

/// A distinct colour per robot (a fixed palette, repeated).
pub fn robot_colour(k: usize) -> Color {
    const PALETTE: [[f64; 3]; 8] = [
        [0.89, 0.10, 0.11],
        [0.22, 0.49, 0.72],
        [0.30, 0.69, 0.29],
        [0.60, 0.31, 0.64],
        [1.00, 0.50, 0.00],
        [0.65, 0.34, 0.16],
        [0.97, 0.51, 0.75],
        [0.40, 0.40, 0.40],
    ];
    let [r, g, b] = PALETTE[k % PALETTE.len()];
    colour(r, g, b, 1.0)
}

/// A reusable frame-transform message for a team (one transform per robot, `map` ->
/// `robot_<k>`); [`set_poses`] refills it in place every control tick, so the per-tick path
/// allocates nothing of its own.
pub fn team_transforms(team: usize) -> FrameTransforms {
    FrameTransforms {
        transforms: (0..team)
            .map(|k| FrameTransform {
                timestamp: Some(timestamp(SimTime::ZERO)),
                parent_frame_id: MAP_FRAME.into(),
                child_frame_id: robot_frame(k),
                translation: Some(Vector3::default()),
                rotation: Some(yaw(0.0)),
            })
            .collect(),
    }
}

/// Write one tick's poses into `msg` (from [`team_transforms`]); robots past `poses` keep their
/// last transform.
pub fn set_poses(msg: &mut FrameTransforms, t: SimTime, poses: &[bus::wire::RobotPose]) {
    for (tf, p) in msg.transforms.iter_mut().zip(poses) {
        tf.timestamp = Some(timestamp(t));
        tf.translation = Some(Vector3 { x: p.x, y: p.y, z: 0.0 });
        tf.rotation = Some(yaw(p.theta));
    }
}

/// A laser or depth scan in the robot's own frame. The world takes the scan from the sensor pose
/// it sends along; the robot frame is that pose at the control tick, which a scan between two
/// ticks may differ from by one physics step: the scan is placed at its own sensor pose, in the
/// map frame, so it lines up with the walls exactly.
pub fn laser_scan(scan: &bus::wire::LaserScan, t: SimTime) -> LaserScan {
    let ranges: Vec<f64> = scan.ranges().iter().map(|&r| f64::from(r)).collect();
    let n = ranges.len().max(1) as f64;
    let start = f64::from(scan.angle_min);
    LaserScan {
        timestamp: Some(timestamp(t)),
        frame_id: MAP_FRAME.into(),
        pose: Some(pose_2d(scan.sensor_x, scan.sensor_y, scan.sensor_theta)),
        start_angle: start,
        end_angle: start + f64::from(scan.angle_increment) * (n - 1.0),
        ranges,
        intensities: Vec::new(),
    }
}

/// The `/events` line of robot `k` dropped by the world (`alive` false) or back.
pub fn liveness_text(k: usize, alive: bool) -> String {
    match alive {
        false => {
            format!("robot {k} stops and leaves the floor: the world dropped agent {k} (its process is gone)")
        }
        true => format!("robot {k} moves again: agent {k} is back"),
    }
}

/// The robot and its state of a [`liveness_text`] line; `None` for any other line.
pub fn parse_liveness(text: &str) -> Option<(usize, bool)> {
    let rest = text.strip_prefix("robot ")?;
    let (k, rest) = rest.split_once(' ')?;
    let k: usize = k.parse().ok()?;
    [false, true]
        .into_iter()
        .find(|&alive| liveness_text(k, alive) == format!("robot {k} {rest}"))
        .map(|a| (k, a))
}

/// A log line on a topic: `name` says who it is about (`agent-2`, `world`, `harness`).
pub fn log(t: SimTime, level: Level, name: &str, message: String) -> Log {
    Log {
        timestamp: Some(timestamp(t)),
        level: level as i32,
        message,
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

/// One coordination sample as a log line: who sent it, to whom, what.
pub fn coordination_text(sender: u32, receivers: AgentSet, msg: &bus::wire::Coordination) -> String {
    use bus::wire::Coordination as C;
    let to = receivers_text(receivers);
    let what = match *msg {
        C::Heartbeat { tick } => format!("heartbeat (tick {tick})"),
        C::Announce { task, attempt, offer } => {
            format!("announces target {task} (attempt {attempt}, own offer {offer:.2})")
        }
        C::Offer { task, round, offer, .. } => format!("offers {offer:.2} for target {task} (round {round})"),
        C::Ack { task, round, .. } => format!("awards target {task} (round {round})"),
        C::NotYou { task, winner, round, winner_offer } => {
            format!("not you: target {task} went to agent {winner} at {winner_offer:.2} (round {round})")
        }
        C::Complete { task, count, waiting_time, .. } => {
            format!("completed target {task} (waited {waiting_time:.1} s, {count} arc updates)")
        }
        C::BidRequest { task, bid } => format!("requests bids for target {task} (own bid {bid:.2})"),
        C::Bid { task, value } => format!("bids {value:.2} for target {task}"),
        C::TargetReached { vertex } => format!("reached vertex {vertex}"),
        C::Interference { other, vertex } => format!("interferes with agent {other} near vertex {vertex}"),
        C::CompleteMore { task, part, count, .. } => {
            format!("completed target {task}, part {part} ({count} more arc updates)")
        }
    };
    format!("agent {sender} -> {to}: {what}")
}

/// A sample's receivers as words: one agent, everyone, or how many.
pub fn receivers_text(receivers: AgentSet) -> String {
    match receivers.single() {
        Some(agent) => format!("agent {agent}"),
        None if receivers == AgentSet::FULL => "everyone".into(),
        None => format!("{} agents", receivers.len()),
    }
}

/// Every vertex coloured by its idleness at `t` (time since its last visit, or since the start),
/// green at 0 to red at `scale` seconds and beyond, the value in each entity's metadata.
pub fn idleness_scene(graph: &PatrolGraph, t: SimTime, last_visit: &[f64], scale: f64) -> SceneUpdate {
    let now = t.as_secs_f64();
    let entities = graph
        .vertices
        .iter()
        .zip(last_visit)
        .map(|(v, &last)| {
            let idle = (now - last).max(0.0);
            let f = if scale > 0.0 { (idle / scale).clamp(0.0, 1.0) } else { 0.0 };
            SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: MAP_FRAME.into(),
                id: format!("idleness-{}", v.id),
                metadata: vec![KeyValuePair { key: "idleness_s".into(), value: format!("{idle:.1}") }],
                spheres: vec![SpherePrimitive {
                    pose: Some(pose_2d(v.position_m[0], v.position_m[1], 0.0).with_z(0.05)),
                    size: Some(Vector3 { x: 0.6, y: 0.6, z: 0.05 }),
                    color: Some(colour(f, 1.0 - f, 0.1, 0.8)),
                }],
                ..Default::default()
            }
        })
        .collect();
    SceneUpdate { deletions: Vec::new(), entities }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::time::SimDuration;

    #[test]
    fn timestamps_are_sim_time() {
        let t = SimTime(1_234_567_891);
        let ts = timestamp(t);
        assert_eq!((ts.sec(), ts.nsec()), (1234, 567_891_000));
        assert_eq!(log_time(t), 1_234_567_891_000);
    }

    #[test]
    fn yaw_is_a_unit_rotation_about_z() {
        let q = yaw(std::f64::consts::FRAC_PI_2);
        assert!((q.z - 0.5f64.sqrt()).abs() < 1e-12 && (q.w - 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!((q.x, q.y), (0.0, 0.0));
    }

    #[test]
    fn transforms_are_refilled_in_place() {
        let mut msg = team_transforms(2);
        let poses = [
            bus::wire::RobotPose { x: 1.0, y: 2.0, theta: 0.0, ..Default::default() },
            bus::wire::RobotPose { x: 3.0, y: 4.0, theta: std::f64::consts::PI, ..Default::default() },
        ];
        set_poses(&mut msg, SimTime(500_000), &poses);
        let tf = &msg.transforms[1];
        assert_eq!((tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()), ("map", "robot_1"));
        let tr = tf.translation.unwrap();
        assert_eq!((tr.x, tr.y), (3.0, 4.0));
        assert!((tf.rotation.unwrap().z - 1.0).abs() < 1e-12);
        assert_eq!(tf.timestamp.unwrap().nsec(), 500_000_000);
    }

    fn tiny_map() -> OccupancyMap {
        OccupancyMap {
            width: 3,
            height: 2,
            resolution: 0.5,
            origin: [-1.0, 2.0],
            cells: vec![Cell::Free, Cell::Occupied, Cell::Unknown, Cell::Free, Cell::Free, Cell::Occupied],
            yaml_file: Default::default(),
            image_file: Default::default(),
        }
    }

    #[test]
    fn the_map_grid_keeps_rows_bottom_up_in_occupancy_values() {
        let g = map_grid(&tiny_map());
        assert_eq!((g.column_count, g.row_stride, g.cell_stride), (3, 3, 1));
        assert_eq!(&g.data[..], &[0, 100, 255, 0, 0, 100]);
        let p = g.pose.unwrap().position.unwrap();
        assert_eq!((p.x, p.y), (-1.0, 2.0));
        assert_eq!(g.cell_size.unwrap().x, 0.5);
    }

    fn wall() -> MovingWallSpec {
        MovingWallSpec {
            name: "door".into(),
            size: [1.0, 0.2],
            open: [0.0, 0.0],
            closed: [2.0, 0.0],
            initially_closed: false,
            toggle_at: vec![SimDuration::from_secs(10)],
            move_time: SimDuration::from_secs(2),
        }
    }

    #[test]
    fn walls_open_and_close_in_time() {
        let w = [wall()];
        let at = |s: u64| {
            let u = walls_scene(&w, SimTime(s * 1_000_000));
            let e = &u.entities[0];
            (e.cubes[0].pose.unwrap().position.unwrap().x, e.metadata[0].value.clone())
        };
        assert_eq!(at(0), (0.0, "false".into()));
        assert_eq!(at(11), (1.0, "false".into()), "half way through its move");
        assert_eq!(at(12), (2.0, "true".into()));
        assert!(!walls_changed(&w, SimTime(1_000_000), SimTime(9_000_000)));
        assert!(walls_changed(&w, SimTime(9_900_000), SimTime(10_500_000)));
    }

    #[test]
    fn liveness_lines_read_back() {
        assert_eq!(parse_liveness(&liveness_text(3, false)), Some((3, false)));
        assert_eq!(parse_liveness(&liveness_text(12, true)), Some((12, true)));
        assert_eq!(parse_liveness("robot 3 visits target 4"), None);
    }

    #[test]
    fn people_are_refilled_in_place_and_hidden_while_resting() {
        let mut msg = people_scene(2);
        let people = [
            bus::wire::PersonPose { x: 1.0, y: 2.0, radius: 0.25, walking: true },
            bus::wire::PersonPose { x: 3.0, y: 4.0, radius: 0.25, walking: false },
        ];
        set_people(&mut msg, SimTime(300_000), &people);
        let (a, b) = (&msg.entities[0], &msg.entities[1]);
        assert_eq!((a.id.as_str(), a.metadata[0].value.as_str()), ("person-0", "true"));
        assert_eq!(b.metadata[0].value, "false");
        let c = &a.cylinders[0];
        assert_eq!(c.pose.unwrap().position.unwrap().x, 1.0);
        assert_eq!(c.size.unwrap().x, 0.5);
        assert!(c.color.unwrap().a > 0.5 && b.cylinders[0].color.unwrap().a == 0.0);
        assert_eq!(a.timestamp.unwrap().nsec(), 300_000_000);
    }

    #[test]
    fn coordination_lines_name_sender_receiver_and_content() {
        let offer = bus::wire::Coordination::Offer { task: 5, to: 0, round: 2, offer: 12.5 };
        assert_eq!(
            coordination_text(3, AgentSet::one(0), &offer),
            "agent 3 -> agent 0: offers 12.50 for target 5 (round 2)"
        );
        let announce = bus::wire::Coordination::Announce { task: 7, attempt: 1, offer: 3.0 };
        assert!(
            coordination_text(1, [0, 2, 3].into_iter().collect(), &announce)
                .starts_with("agent 1 -> 3 agents: announces target 7")
        );
        assert!(coordination_text(1, AgentSet::FULL, &announce).starts_with("agent 1 -> everyone: "));
    }

    #[test]
    fn a_scan_spans_its_beams_in_the_map_frame() {
        let mut s =
            bus::wire::LaserScan { count: 3, angle_min: -1.0, angle_increment: 0.5, ..Default::default() };
        s.ranges[..3].copy_from_slice(&[1.0, 2.0, 3.0]);
        s.sensor_x = 4.0;
        let m = laser_scan(&s, SimTime(0));
        assert_eq!(m.ranges, vec![1.0, 2.0, 3.0]);
        assert_eq!((m.start_angle, m.end_angle), (-1.0, 0.0));
        assert_eq!(m.pose.unwrap().position.unwrap().x, 4.0);
    }
}
