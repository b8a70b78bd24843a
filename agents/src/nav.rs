//! Navigation of one robot along the patrol graph: a path follower that respects the robot's own
//! velocity and acceleration limits, reactive avoidance of what its own range sensor sees, and
//! detection of a blocked arc.
//!
//! Pure logic: pose, scan and waypoints in, a unicycle velocity command (v, omega) and events out.
//! The agent process feeds it at the control rate; tests drive it with synthetic scans.
//!
//! Blocked arcs: a robot that makes no progress toward its next waypoint for `stuck_after` while
//! its sensor sees an obstacle ahead closer than `blocked_range` reports the arc as blocked. The
//! agent turns that into an observation with a high cost, so the planner routes around it and the
//! information spreads with the next task-complete message.

use glam::DVec2;

/// The robot's own motion limits (its capabilities).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Max linear velocity, m/s.
    pub max_velocity: f64,
    /// Max linear acceleration, m/s^2.
    pub max_acceleration: f64,
    /// Max angular velocity, rad/s.
    pub max_turn_rate: f64,
    /// Footprint radius, m.
    pub radius: f64,
}

/// Tuning of the follower and the blockage detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavParams {
    /// A waypoint counts as reached within this distance (m).
    pub waypoint_tolerance: f64,
    /// Proportional gain from heading error (rad) to turn rate (rad/s).
    pub turn_gain: f64,
    /// Clearance (m, from the robot's edge) below which the robot slows down.
    pub slow_clearance: f64,
    /// Clearance (m, from the robot's edge) below which it does not drive forward.
    pub stop_clearance: f64,
    /// Half-width of the cone (rad) ahead that counts as "in the way".
    pub forward_cone: f64,
    /// No progress for this long (s) with an obstacle ahead means the arc is blocked.
    pub stuck_after: f64,
    /// Progress smaller than this (m) over `stuck_after` counts as none.
    pub min_progress: f64,
    /// An obstacle closer than this (m, from the centre) ahead is what makes "no progress" a block.
    pub blocked_range: f64,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            waypoint_tolerance: 0.25,
            turn_gain: 2.0,
            slow_clearance: 0.6,
            stop_clearance: 0.12,
            forward_cone: 0.45,
            stuck_after: 8.0,
            min_progress: 0.15,
            blocked_range: 1.2,
        }
    }
}

/// A planar pose.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    pub position: DVec2,
    pub heading: f64,
}

/// A range scan in the robot's frame: beam i points at `angle_min + i * angle_increment`.
#[derive(Clone, Copy, Debug)]
pub struct ScanView<'a> {
    pub ranges: &'a [f32],
    pub angle_min: f32,
    pub angle_increment: f32,
    pub range_max: f32,
}

/// A velocity command for a unicycle (differential-drive) base.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Linear velocity along the heading, m/s.
    pub velocity: f64,
    /// Turn rate, rad/s (counter-clockwise positive).
    pub turn_rate: f64,
}

/// The nearest other robot in front of this one, as the navigator's traffic rules see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Traffic {
    /// Centre-to-centre distance (m).
    pub distance: f64,
    /// Its bearing in this robot's frame (rad).
    pub bearing: f64,
    /// True when it has right of way (the rule: the lower robot id goes first).
    pub has_priority: bool,
}

/// What happened during one control step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NavEvent {
    /// Nothing of note.
    None,
    /// The waypoint with this index in the current route was reached.
    Reached(usize),
    /// No progress toward the waypoint with this index, with an obstacle ahead: the arc into it is
    /// blocked.
    Blocked(usize),
}

/// Follows a route of waypoints (the patrol-graph vertices of a shortest path).
#[derive(Clone, Debug)]
pub struct Navigator {
    limits: Limits,
    params: NavParams,
    route: Vec<DVec2>,
    next: usize,
    velocity: f64,
    /// Distance to the current waypoint at the start of the progress window, and the window's age.
    progress_ref: f64,
    progress_age: f64,
    /// How long this robot has been giving way without interruption (s).
    yielding_for: f64,
    /// While positive, it ignores its duty to give way (breaks a standoff that lasted too long).
    defiant_for: f64,
}

impl Navigator {
    pub fn new(limits: Limits, params: NavParams) -> Self {
        Navigator {
            limits,
            params,
            route: Vec::new(),
            next: 0,
            velocity: 0.0,
            progress_ref: f64::MAX,
            progress_age: 0.0,
            yielding_for: 0.0,
            defiant_for: 0.0,
        }
    }

    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// Replace the route (keeps the current speed: the robot does not stop to re-plan).
    pub fn set_route(&mut self, waypoints: impl IntoIterator<Item = DVec2>) {
        self.route.clear();
        self.route.extend(waypoints);
        self.next = 0;
        self.reset_progress();
    }

    /// The index of the waypoint being driven to, if any.
    pub fn next_waypoint(&self) -> Option<usize> {
        (self.next < self.route.len()).then_some(self.next)
    }

    pub fn is_idle(&self) -> bool {
        self.next >= self.route.len()
    }

    fn reset_progress(&mut self) {
        self.progress_ref = f64::MAX;
        self.progress_age = 0.0;
    }

    /// One control step of `dt` seconds with no other robot around.
    pub fn step(&mut self, pose: Pose, scan: Option<ScanView<'_>>, dt: f64) -> (Command, NavEvent) {
        self.step_in_traffic(pose, scan, None, dt)
    }

    /// One control step of `dt` seconds; `traffic` is the nearest other robot ahead, if any.
    ///
    /// Traffic rules (robots meeting in a corridor would otherwise face each other forever):
    /// every robot keeps to the right of an oncoming one; the one without right of way (the
    /// higher id) stops when close and backs off when very close; a robot that has given way
    /// for `MAX_YIELD_S` goes on regardless for a while. Waiting for a robot is never reported
    /// as a blocked arc.
    pub fn step_in_traffic(
        &mut self,
        pose: Pose,
        scan: Option<ScanView<'_>>,
        traffic: Option<Traffic>,
        dt: f64,
    ) -> (Command, NavEvent) {
        let Some(target) = self.route.get(self.next).copied() else {
            return (self.brake(dt), NavEvent::None);
        };
        let to_target = target - pose.position;
        let distance = to_target.length();
        if distance <= self.params.waypoint_tolerance {
            let reached = self.next;
            self.next += 1;
            self.reset_progress();
            let command = if self.is_idle() { self.brake(dt) } else { self.drive(pose, scan, traffic, dt) };
            return (command, NavEvent::Reached(reached));
        }

        // Progress window: no meaningful approach for `stuck_after` seconds with an obstacle ahead
        // means the arc is blocked; without an obstacle (e.g. turning on the spot) it does not.
        if self.progress_ref == f64::MAX {
            self.progress_ref = distance;
        }
        self.progress_age += dt;
        let mut event = NavEvent::None;
        let robot_in_the_way = traffic.is_some_and(|t| t.distance < TRAFFIC_RANGE_M);
        if self.progress_ref - distance >= self.params.min_progress || robot_in_the_way {
            self.progress_ref = distance;
            self.progress_age = 0.0;
        } else if self.progress_age >= self.params.stuck_after {
            let bearing = wrap_angle(to_target.y.atan2(to_target.x) - pose.heading);
            let ahead =
                scan.map_or(f64::INFINITY, |s| clearance_towards(s, bearing, self.params.forward_cone));
            // An obstacle toward the waypoint, or twice the window without progress at all
            // (e.g. sliding along a wall with the waypoint out of the sensor's view).
            if ahead < self.params.blocked_range.min(distance)
                || self.progress_age >= 2.0 * self.params.stuck_after
            {
                event = NavEvent::Blocked(self.next);
                self.progress_ref = distance;
                self.progress_age = 0.0;
            }
        }
        (self.drive(pose, scan, traffic, dt), event)
    }

    fn brake(&mut self, dt: f64) -> Command {
        self.velocity = approach(self.velocity, 0.0, self.limits.max_acceleration * dt);
        Command { velocity: self.velocity, turn_rate: 0.0 }
    }

    fn drive(
        &mut self,
        pose: Pose,
        scan: Option<ScanView<'_>>,
        traffic: Option<Traffic>,
        dt: f64,
    ) -> Command {
        let target = self.route[self.next];
        let to_target = target - pose.position;
        let mut bearing = wrap_angle(to_target.y.atan2(to_target.x) - pose.heading);

        // Reactive avoidance: if the way toward the waypoint is obstructed, steer toward the
        // freest nearby direction, preferring directions close to the waypoint's bearing.
        let mut clearance = f64::INFINITY;
        if let Some(scan) = scan {
            clearance = clearance_towards(scan, 0.0, self.params.forward_cone) - self.limits.radius;
            let toward_goal = clearance_towards(scan, bearing, self.params.forward_cone) - self.limits.radius;
            if toward_goal < self.params.slow_clearance {
                bearing = best_heading(scan, bearing, self.limits.radius, self.params);
            }
        }

        // Speed: slow down for large heading errors, for obstacles ahead, and to stop at the final
        // waypoint; never exceed the robot's own limits.
        let alignment = bearing.cos().max(0.0).powi(3);
        let remaining: f64 = self.remaining_length(pose.position);
        let stop_speed = (2.0 * self.limits.max_acceleration * remaining).sqrt();
        let obstacle_factor = if clearance <= self.params.stop_clearance {
            0.0
        } else if clearance < self.params.slow_clearance {
            (clearance - self.params.stop_clearance)
                / (self.params.slow_clearance - self.params.stop_clearance)
        } else {
            1.0
        };
        let mut desired = self.limits.max_velocity.min(stop_speed) * alignment * obstacle_factor;

        // Traffic rules: keep right of an oncoming robot; give way when it has priority.
        self.defiant_for = (self.defiant_for - dt).max(0.0);
        let mut yielding = false;
        if let Some(t) = traffic.filter(|t| t.distance < TRAFFIC_RANGE_M) {
            let closeness = 1.0 - t.distance / TRAFFIC_RANGE_M;
            bearing = wrap_angle(bearing - KEEP_RIGHT_RAD * closeness);
            if t.has_priority && self.defiant_for <= 0.0 && t.distance < GIVE_WAY_M {
                yielding = true;
                desired =
                    if t.distance < BACK_OFF_M { -self.limits.max_velocity.min(BACK_OFF_SPEED) } else { 0.0 };
            }
        }
        if yielding {
            self.yielding_for += dt;
            if self.yielding_for > MAX_YIELD_S {
                self.defiant_for = DEFIANT_S;
                self.yielding_for = 0.0;
            }
        } else {
            self.yielding_for = 0.0;
        }
        self.velocity = approach(self.velocity, desired, self.limits.max_acceleration * dt);
        let turn_rate =
            (self.params.turn_gain * bearing).clamp(-self.limits.max_turn_rate, self.limits.max_turn_rate);
        Command { velocity: self.velocity, turn_rate }
    }

    /// Length of the rest of the route from `position`.
    fn remaining_length(&self, position: DVec2) -> f64 {
        self.length_to(self.route.len().saturating_sub(1), position)
    }

    /// Length of the route from `position` through the waypoints still ahead up to waypoint
    /// `last` (0 when `last` is behind).
    pub fn length_to(&self, last: usize, position: DVec2) -> f64 {
        let mut length = 0.0;
        let mut from = position;
        for &w in self.route.get(self.next..=last).unwrap_or(&[]) {
            length += (w - from).length();
            from = w;
        }
        length
    }

    /// Stand still for one step of `dt` seconds (braking within the acceleration limit) while
    /// keeping the route; the standstill does not count against progress.
    pub fn hold(&mut self, dt: f64) -> Command {
        self.reset_progress();
        self.brake(dt)
    }

    /// Drop the route and brake.
    pub fn clear_route(&mut self) {
        self.route.clear();
        self.next = 0;
        self.reset_progress();
    }
}

/// Robots closer than this (centre to centre, m) ahead are traffic.
const TRAFFIC_RANGE_M: f64 = 1.6;
/// A robot without right of way stops within this distance of one that has it (m).
const GIVE_WAY_M: f64 = 1.0;
/// ... and backs off within this one (m).
const BACK_OFF_M: f64 = 0.65;
const BACK_OFF_SPEED: f64 = 0.08;
/// Heading bias to the right when meeting a robot at distance 0 (rad).
const KEEP_RIGHT_RAD: f64 = 0.6;
/// Longest a robot gives way before it goes on regardless (s), and for how long it then does.
const MAX_YIELD_S: f64 = 20.0;
const DEFIANT_S: f64 = 8.0;

/// Move `value` toward `goal` by at most `step`.
fn approach(value: f64, goal: f64, step: f64) -> f64 {
    if value < goal { (value + step).min(goal) } else { (value - step).max(goal) }
}

/// Wrap an angle into (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    } else if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    a
}

/// The smallest range within `half_width` of `bearing` (robot frame), or infinity when the scan
/// does not cover that direction.
pub fn clearance_towards(scan: ScanView<'_>, bearing: f64, half_width: f64) -> f64 {
    let n = scan.ranges.len();
    let inc = scan.angle_increment as f64;
    if n == 0 || inc <= 0.0 {
        return f64::INFINITY;
    }
    // Beams are evenly spaced: the ones within the cone are a contiguous run of indices (two
    // runs when the cone wraps around a full-circle scan).
    let full_circle = inc * n as f64 >= std::f64::consts::TAU - 1e-9;
    let centre = wrap_angle(bearing - scan.angle_min as f64);
    let centre = if full_circle || centre >= -half_width { centre } else { centre + std::f64::consts::TAU };
    let lo = ((centre - half_width) / inc).ceil() as i64;
    let hi = ((centre + half_width) / inc).floor() as i64;
    let mut nearest = f64::INFINITY;
    for i in lo..=hi {
        let idx = if full_circle {
            i.rem_euclid(n as i64) as usize
        } else if i < 0 || i >= n as i64 {
            continue;
        } else {
            i as usize
        };
        let r = scan.ranges[idx];
        if r.is_finite() && r < scan.range_max {
            nearest = nearest.min(r as f64);
        }
    }
    nearest
}

/// Among the scan's directions, the one with enough clearance closest to `goal_bearing`; the goal
/// bearing itself when nothing better is seen.
fn best_heading(scan: ScanView<'_>, goal_bearing: f64, radius: f64, p: NavParams) -> f64 {
    let mut best = goal_bearing;
    let mut best_score = f64::NEG_INFINITY;
    let n = scan.ranges.len();
    // candidate headings about every 2 degrees are plenty for steering
    let stride = ((0.035 / (scan.angle_increment as f64).max(1e-6)).round() as usize).max(1);
    for i in (0..n).step_by(stride) {
        let angle = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
        let free = clearance_towards(scan, angle, p.forward_cone * 0.5) - radius;
        if free < p.slow_clearance {
            continue;
        }
        // prefer directions near the goal; more clearance helps up to a point
        let score = -wrap_angle(angle - goal_bearing).abs() + 0.2 * free.min(2.0);
        if score > best_score {
            best_score = score;
            best = angle;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits { max_velocity: 0.4, max_acceleration: 1.0, max_turn_rate: 1.5, radius: 0.178 }
    }

    /// Integrate unicycle kinematics for tests.
    fn advance(pose: &mut Pose, c: Command, dt: f64) {
        pose.heading = wrap_angle(pose.heading + c.turn_rate * dt);
        pose.position += DVec2::new(pose.heading.cos(), pose.heading.sin()) * c.velocity * dt;
    }

    #[test]
    fn follows_a_route_within_limits_and_reports_each_waypoint() {
        let mut nav = Navigator::new(limits(), NavParams::default());
        nav.set_route([DVec2::new(2.0, 0.0), DVec2::new(2.0, 2.0)]);
        let mut pose = Pose::default();
        let dt = 0.1;
        let mut reached = Vec::new();
        let mut last_v = 0.0;
        for _ in 0..400 {
            let (c, e) = nav.step(pose, None, dt);
            assert!(c.velocity <= 0.4 + 1e-9 && c.velocity >= 0.0);
            assert!((c.velocity - last_v).abs() <= 1.0 * dt + 1e-9, "acceleration limit");
            assert!(c.turn_rate.abs() <= 1.5 + 1e-9);
            last_v = c.velocity;
            if let NavEvent::Reached(i) = e {
                reached.push(i);
            }
            advance(&mut pose, c, dt);
        }
        assert_eq!(reached, vec![0, 1]);
        assert!((pose.position - DVec2::new(2.0, 2.0)).length() < 0.3);
        assert!(nav.is_idle());
    }

    #[test]
    fn a_wall_across_the_way_is_reported_as_blocked_and_not_hit() {
        let mut nav = Navigator::new(limits(), NavParams::default());
        nav.set_route([DVec2::new(5.0, 0.0)]);
        let mut pose = Pose::default();
        let dt = 0.1;
        let wall_x = 1.5;
        let mut ranges = vec![0f32; 181];
        let mut blocked = false;
        for _ in 0..300 {
            // a wall spanning the whole corridor at x = wall_x, seen by a 180-degree laser
            for (i, r) in ranges.iter_mut().enumerate() {
                let a = -std::f64::consts::FRAC_PI_2 + i as f64 * std::f64::consts::PI / 180.0 + pose.heading;
                let c = a.cos();
                *r = if c > 1e-6 { ((wall_x - pose.position.x) / c).min(8.0) as f32 } else { 8.0 };
            }
            let scan = ScanView {
                ranges: &ranges,
                angle_min: -std::f32::consts::FRAC_PI_2,
                angle_increment: std::f32::consts::PI / 180.0,
                range_max: 8.0,
            };
            let (c, e) = nav.step(pose, Some(scan), dt);
            if e == NavEvent::Blocked(0) {
                blocked = true;
                break;
            }
            advance(&mut pose, c, dt);
            assert!(pose.position.x + 0.178 < wall_x, "robot touched the wall at {:?}", pose.position);
        }
        assert!(blocked, "the blocked arc was not detected; robot at {:?}", pose);
    }

    #[test]
    fn clearance_in_a_cone_matches_a_scan_of_every_beam() {
        let brute = |scan: ScanView<'_>, bearing: f64, half: f64| {
            let mut m = f64::INFINITY;
            for (i, &r) in scan.ranges.iter().enumerate() {
                let a = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
                if wrap_angle(a - bearing).abs() <= half && r < scan.range_max {
                    m = m.min(r as f64);
                }
            }
            m
        };
        for (fov_deg, beams) in [(270.0f32, 360usize), (360.0, 360), (58.0, 64)] {
            let inc = fov_deg.to_radians() / if fov_deg >= 360.0 { beams as f32 } else { (beams - 1) as f32 };
            let ranges: Vec<f32> = (0..beams).map(|i| 1.0 + ((i * 37) % 101) as f32 * 0.05).collect();
            let scan = ScanView {
                ranges: &ranges,
                angle_min: -fov_deg.to_radians() / 2.0,
                angle_increment: inc,
                range_max: 10.0,
            };
            for k in 0..200 {
                let bearing = -3.3 + k as f64 * 0.033;
                for half in [0.05, 0.225, 0.45, 1.0] {
                    let (a, b) = (clearance_towards(scan, bearing, half), brute(scan, bearing, half));
                    assert!(
                        a == b || (a - b).abs() < 1e-9 || (a.is_infinite() && b.is_infinite()),
                        "fov {fov_deg} bearing {bearing} half {half}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 10.0, std::f64::consts::PI, -std::f64::consts::PI] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12, "{a} -> {w}");
            let turns = (w - a) / std::f64::consts::TAU;
            assert!((turns - turns.round()).abs() < 1e-9, "{a} -> {w} is not a whole number of turns");
        }
    }
}
