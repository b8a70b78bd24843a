//! Where the robots of a team start: one pure function used by the world to place its robots
//! and by [`crate::check`] to refuse impossible starts before any process runs.
//!
//! - A robot of the list with `start_vertex` or `start` asks for that spot. Every other robot
//!   (no start given, or a team member beyond the list, which repeats it) gets a vertex spread
//!   over the graph: the vertices in farthest-point order from the asked-for spots (each next
//!   vertex the one farthest, in a straight line, from every spot and vertex taken before it;
//!   ties to the lowest id), the j-th such robot in team order taking the j-th vertex, cycling
//!   when they outnumber the vertices.
//! - A spot must be free of walls at t = 0: its centre on a free map cell and outside every
//!   moving wall's box where that wall stands at t = 0 (closed or open). A robot asked to start
//!   inside one is an error; spread robots only get such free vertices.
//! - In team order, each robot is put at the nearest point (on rings 5 cm apart, up to 5 m out)
//!   where its disc touches no wall and no robot placed before it. A robot moved off its spot
//!   because another robot starts there gets a warning (the simulator would start both on it).

use crate::map::OccupancyMap;
use crate::spec::{Scenario, ScenarioError, locate_field};

/// Clearance kept between a start disc and any wall (m).
const WALL_CLEARANCE: f64 = 0.02;
/// Gap kept between two start discs (m).
const ROBOT_GAP: f64 = 0.05;
/// Distance between the rings searched around a spot (m), and how many rings.
const RING_STEP: f64 = 0.05;
const RINGS: usize = 100;
/// Squared distances (m²) closer than this are equal when spreading robots.
const EQUAL_M2: f64 = 1e-9;

/// One robot's start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartPose {
    /// Centre (m, map frame), clear of walls and of the robots before it.
    pub position: [f64; 2],
    pub heading: f64,
    /// The vertex it was asked to start on or spread to (`None` for a `start = [x, y]`).
    pub vertex: Option<u32>,
}

/// The starts of a whole team, and what is worth telling the user about them.
#[derive(Clone, Debug, PartialEq)]
pub struct TeamStarts {
    pub poses: Vec<StartPose>,
    pub warnings: Vec<String>,
}

/// What stands in a start's way at t = 0: the map and the moving walls where they stand then.
struct Obstacles<'a> {
    map: &'a OccupancyMap,
    /// (name, min corner, max corner, closed at t = 0) of every moving wall at t = 0.
    boxes: Vec<(&'a str, [f64; 2], [f64; 2], bool)>,
}

impl<'a> Obstacles<'a> {
    fn new(s: &'a Scenario) -> Self {
        let boxes = s
            .walls
            .iter()
            .map(|w| {
                let c = w.centre_at_start();
                let h = [w.size[0] / 2.0, w.size[1] / 2.0];
                (w.name.as_str(), [c[0] - h[0], c[1] - h[1]], [c[0] + h[0], c[1] + h[1]], w.initially_closed)
            })
            .collect();
        Obstacles { map: &s.map, boxes }
    }

    /// The moving wall whose box holds `p` at t = 0, with whether it is closed then.
    fn wall_at(&self, p: [f64; 2]) -> Option<(&'a str, bool)> {
        self.boxes
            .iter()
            .find(|(_, lo, hi, _)| p[0] >= lo[0] && p[0] <= hi[0] && p[1] >= lo[1] && p[1] <= hi[1])
            .map(|(name, _, _, closed)| (*name, *closed))
    }

    fn centre_free(&self, p: [f64; 2]) -> bool {
        !self.map.blocked_at(p[0], p[1]) && self.wall_at(p).is_none()
    }

    fn disc_free(&self, p: [f64; 2], radius: f64) -> bool {
        let r = radius + WALL_CLEARANCE;
        self.map.disc_is_free(p[0], p[1], r)
            && self.boxes.iter().all(|(_, lo, hi, _)| {
                let dx = (lo[0] - p[0]).max(0.0).max(p[0] - hi[0]);
                let dy = (lo[1] - p[1]).max(0.0).max(p[1] - hi[1]);
                dx * dx + dy * dy >= r * r
            })
    }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// The starts of a team of `team` robots of `s` (robot k uses `s.robot_for(k)`).
pub fn plan(s: &Scenario, team: usize) -> Result<TeamStarts, ScenarioError> {
    let obstacles = Obstacles::new(s);
    let n = s.robots.len();
    let asked: Vec<Option<[f64; 2]>> =
        (0..team).map(|k| if k < n { s.robots[k].start } else { None }).collect();
    for (k, p) in asked.iter().enumerate() {
        if let Some(p) = p {
            check_asked(s, &obstacles, k, *p)?;
        }
    }
    let spread = if asked.iter().any(Option::is_none) {
        spread_order(s, &obstacles, asked.iter().flatten().copied())
    } else {
        Vec::new()
    };
    let mut poses: Vec<StartPose> = Vec::with_capacity(team);
    let mut placed: Vec<([f64; 2], f64)> = Vec::with_capacity(team);
    let mut warnings = Vec::new();
    let mut spread_next = 0usize;
    let (mut shared, mut farthest) = (0usize, 0.0f64);
    for (k, asked) in asked.iter().enumerate() {
        let robot = s.robot_for(k);
        let (want, vertex) = match asked {
            Some(p) => (*p, robot.start_vertex),
            None => {
                let Some(&v) = spread.get(spread_next % spread.len().max(1)) else {
                    let message = format!("no vertex is free of walls at t = 0 to start robot {k} on");
                    return Err(error(s, "robots", message));
                };
                spread_next += 1;
                (s.graph.vertices[v as usize].position_m, Some(v))
            }
        };
        let radius = robot.description.radius_m;
        let got = place(&obstacles, want, radius, &placed).ok_or_else(|| {
            let message = format!(
                "no free spot within {:.0} m of ({:.3}, {:.3}) to start robot {k} ({}) at t = 0",
                RING_STEP * RINGS as f64,
                want[0],
                want[1],
                robot.name
            );
            error(s, &start_field(s, k), message)
        })?;
        if let Some(j) = placed.iter().position(|(q, r)| dist2(want, *q) < (radius + r + ROBOT_GAP).powi(2)) {
            let moved = dist2(want, got).sqrt();
            shared += 1;
            farthest = farthest.max(moved);
            if shared <= SHARED_SPOTS_LISTED {
                let spot =
                    vertex.map_or(format!("({:.3}, {:.3})", want[0], want[1]), |v| format!("vertex {v}"));
                warnings.push(format!(
                    "robots {j} and {k} would start on the same spot ({spot}): robot {k} starts {moved:.2} m from it, at ({:.3}, {:.3})",
                    got[0], got[1]
                ));
            }
        }
        placed.push((got, radius));
        poses.push(StartPose { position: got, heading: robot.start_heading, vertex });
    }
    if shared > SHARED_SPOTS_LISTED {
        warnings.push(format!(
            "{} more robots would start on a spot another robot has: each starts beside it, at most \
             {farthest:.2} m away",
            shared - SHARED_SPOTS_LISTED
        ));
    }
    Ok(TeamStarts { poses, warnings })
}

/// How many robots that share a start spot are named one by one; the rest are counted in one
/// warning (a large team on a small map would otherwise print a line per robot).
const SHARED_SPOTS_LISTED: usize = 3;

/// An asked-for spot must have its centre on a free cell, outside every wall at t = 0.
fn check_asked(s: &Scenario, obstacles: &Obstacles, k: usize, p: [f64; 2]) -> Result<(), ScenarioError> {
    let what = match s.robots[k].start_vertex {
        Some(v) => format!("vertex {v} at ({:.3}, {:.3}) m", p[0], p[1]),
        None => format!("({}, {})", p[0], p[1]),
    };
    if let Some((wall, closed)) = obstacles.wall_at(p) {
        let state = if closed { "closed" } else { "open" };
        return Err(error(
            s,
            &start_field(s, k),
            format!("{what} lies inside the moving wall '{wall}' where it stands at t = 0 ({state})"),
        ));
    }
    if !obstacles.centre_free(p) {
        return Err(error(s, &start_field(s, k), format!("{what} lies on a wall of the map")));
    }
    Ok(())
}

/// The field that gave robot k's start (or would have).
fn start_field(s: &Scenario, k: usize) -> String {
    let i = k % s.robots.len();
    let r = &s.robots[i];
    if r.start.is_some() && r.start_vertex.is_none() {
        format!("robots[{i}].start")
    } else {
        format!("robots[{i}].start_vertex")
    }
}

fn error(s: &Scenario, field: &str, message: String) -> ScenarioError {
    ScenarioError {
        file: s.file.clone(),
        line: locate_field(&s.text, field),
        field: Some(field.to_string()),
        message,
    }
}

/// The vertices free of walls at t = 0 in farthest-point order from `seeds`.
fn spread_order(s: &Scenario, obstacles: &Obstacles, seeds: impl Iterator<Item = [f64; 2]>) -> Vec<u32> {
    let candidates: Vec<(u32, [f64; 2])> = s
        .graph
        .vertices
        .iter()
        .filter(|v| obstacles.centre_free(v.position_m))
        .map(|v| (v.id, v.position_m))
        .collect();
    let mut nearest: Vec<f64> = vec![f64::INFINITY; candidates.len()];
    let take = |p: [f64; 2], nearest: &mut Vec<f64>| {
        for (d, (_, q)) in nearest.iter_mut().zip(&candidates) {
            *d = d.min(dist2(p, *q));
        }
    };
    for p in seeds {
        take(p, &mut nearest);
    }
    let mut taken = vec![false; candidates.len()];
    let mut order = Vec::with_capacity(candidates.len());
    for _ in 0..candidates.len() {
        // the farthest untaken candidate; the first (lowest id) among equals, where equal
        // means within rounding (grid maps have many equal distances)
        let mut best: Option<usize> = None;
        for i in (0..candidates.len()).filter(|&i| !taken[i]) {
            if best.is_none_or(|b| nearest[i] > nearest[b] + EQUAL_M2) {
                best = Some(i);
            }
        }
        let Some(i) = best else { break };
        taken[i] = true;
        order.push(candidates[i].0);
        take(candidates[i].1, &mut nearest);
    }
    order
}

/// The nearest point to `want` where a disc of `radius` is clear of walls and of `placed`.
fn place(obstacles: &Obstacles, want: [f64; 2], radius: f64, placed: &[([f64; 2], f64)]) -> Option<[f64; 2]> {
    let ok = |p: [f64; 2]| {
        obstacles.disc_free(p, radius)
            && placed.iter().all(|(q, r)| dist2(p, *q) >= (radius + r + ROBOT_GAP).powi(2))
    };
    if ok(want) {
        return Some(want);
    }
    for ring in 1..=RINGS {
        let d = ring as f64 * RING_STEP;
        let steps = ring * 8;
        for step in 0..steps {
            let a = step as f64 / steps as f64 * std::f64::consts::TAU;
            let p = [want[0] + d * a.cos(), want[1] + d * a.sin()];
            if ok(p) {
                return Some(p);
            }
        }
    }
    None
}
