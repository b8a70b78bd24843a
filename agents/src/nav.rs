//! Navigation of one robot along the patrol graph: a path follower that respects the robot's own
//! velocity and acceleration limits, reactive avoidance of what its own range sensor sees, and
//! detection of a blocked arc.
//!
//! Pure logic: pose, scan and waypoints in, a unicycle velocity command (v, omega) and events out.
//! The agent process feeds it at the control rate; tests drive it with synthetic scans.
//!
//! "In the way" means in the path the robot's disc sweeps toward a direction (not any obstacle
//! in a cone): a corridor one robot wide is driveable, and a waypoint in front of a wall (a dead
//! end's vertex) is approached straight rather than steered away from.
//!
//! No progress: a robot that makes no progress toward its next waypoint for `stuck_after` first
//! recovers (turns in place to face the waypoint, backs up a little, asks for a new plan:
//! [`NavEvent::Replan`]); if the next window passes without progress too, while its sensor sees
//! an obstacle in its path closer than `blocked_range`, it reports the arc as blocked. The agent
//! turns that into an observation with a high cost, so the planner routes around it and the
//! information spreads with the next task-complete message. Giving way to a robot with right of
//! way is not "no progress"; a robot ahead that has to give way itself is an obstacle like any
//! other; standing still for the interference rule's pause ([`Navigator::hold`]) pauses the
//! window without restarting it.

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
    /// No progress for this long (s) with an obstacle ahead means the arc is blocked.
    pub stuck_after: f64,
    /// Progress smaller than this (m) over `stuck_after` counts as none.
    pub min_progress: f64,
    /// An obstacle closer than this (m, from the centre) ahead is what makes "no progress" a block.
    pub blocked_range: f64,
    /// Recover (turn, back up, re-plan) once before reporting a block. Off: report at once, as
    /// a navigator without recovery behaviours would.
    pub recovery: bool,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            waypoint_tolerance: 0.25,
            turn_gain: 2.0,
            slow_clearance: 0.6,
            stop_clearance: 0.12,
            stuck_after: 8.0,
            min_progress: 0.15,
            blocked_range: 1.2,
            recovery: true,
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
    /// It has right of way and no room to give way itself (it comes out of a dead end): this
    /// robot backs off out of its way whenever close, and never goes on regardless.
    pub must_clear: bool,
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
    /// Recovery from no progress toward the waypoint with this index is done: plan the way on
    /// from where the robot is now (the route is kept if nobody does).
    Replan(usize),
}

/// The recovery behaviour after a window without progress.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Recovery {
    None,
    /// Turning in place to face the waypoint, for at most this long (s).
    Turning(f64),
    /// Backing up, for at most this long (s).
    Backing(f64),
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
    recovery: Recovery,
    /// A recovery was tried for the current waypoint, when the robot was this far from it (m);
    /// only getting closer than that (by `min_progress`) earns another one.
    recovered_at: Option<f64>,
    /// This step's scan hits in the robot frame (reused buffer), and whether there is a scan.
    hits: Vec<DVec2>,
    scanned: bool,
    /// The hits near enough to matter to a swept-path check that only needs clearances below
    /// [`Navigator::near_cap`] exactly ([`Navigator::swept_near`]): all of them in the open.
    near: Vec<DVec2>,
    /// Unit vector of each beam of the sensor last seen, and that sensor's (angle_min,
    /// angle_increment, beams): computed once instead of one sin and cos per beam per step.
    beam_dirs: Vec<DVec2>,
    beam_dirs_of: (u32, u32, usize),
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
            recovery: Recovery::None,
            recovered_at: None,
            hits: Vec::with_capacity(1024),
            near: Vec::with_capacity(1024),
            beam_dirs: Vec::with_capacity(1024),
            beam_dirs_of: (0, 0, 0),
            scanned: false,
        }
    }

    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// Replace the route (keeps the current speed: the robot does not stop to re-plan).
    pub fn set_route(&mut self, waypoints: impl IntoIterator<Item = DVec2>) {
        self.replan_route(waypoints);
        self.recovered_at = None;
    }

    /// Replace the route after a [`NavEvent::Replan`]: the recovery already tried still counts,
    /// so that no progress on the new route either is reported as a block.
    pub fn replan_route(&mut self, waypoints: impl IntoIterator<Item = DVec2>) {
        self.route.clear();
        self.route.extend(waypoints);
        self.next = 0;
        self.recovery = Recovery::None;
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
    /// for `MAX_YIELD_S` goes on regardless for a while. Waiting for a robot with right of way
    /// is never reported as a blocked arc; a robot that has right of way waits for nobody, so
    /// one that cannot clear its way (held by the interference rule, pinned against a wall)
    /// blocks the arc like any obstacle.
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
        self.load_scan(scan);
        let to_target = target - pose.position;
        let distance = to_target.length();
        if distance <= self.params.waypoint_tolerance {
            let reached = self.next;
            self.next += 1;
            self.reset_progress();
            self.recovery = Recovery::None;
            self.recovered_at = None;
            let command = if self.is_idle() { self.brake(dt) } else { self.drive(pose, scan, traffic, dt) };
            return (command, NavEvent::Reached(reached));
        }
        let bearing = wrap_angle(to_target.y.atan2(to_target.x) - pose.heading);
        if self.recovery != Recovery::None {
            return self.recover(bearing, dt);
        }

        // Progress window: no meaningful approach for `stuck_after` seconds means recovery, then
        // (still none) a block if an obstacle is in the way; without one (e.g. turning on the
        // spot) it does not.
        if self.progress_ref == f64::MAX {
            self.progress_ref = distance;
        }
        self.progress_age += dt;
        let mut event = NavEvent::None;
        let giving_way = traffic.is_some_and(|t| t.has_priority && t.distance < TRAFFIC_RANGE_M);
        if self.progress_ref - distance >= self.params.min_progress || giving_way {
            self.progress_ref = distance;
            self.progress_age = 0.0;
            // backing up and driving back to where it was stuck is no progress
            if self.recovered_at.is_some_and(|d| distance <= d - self.params.min_progress) {
                self.recovered_at = None;
            }
        } else if self.progress_age >= self.params.stuck_after {
            if self.params.recovery && self.recovered_at.is_none() {
                self.recovered_at = Some(distance);
                self.recovery = Recovery::Turning(RECOVERY_TURN_S);
                self.reset_progress();
                return self.recover(bearing, dt);
            }
            let ahead = self.swept(bearing) + self.limits.radius;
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

    /// One step of the recovery: turn in place to face the waypoint (at `bearing`), then back up
    /// while the way behind is free, then ask for a new plan.
    fn recover(&mut self, bearing: f64, dt: f64) -> (Command, NavEvent) {
        let step = self.limits.max_acceleration * dt;
        match self.recovery {
            Recovery::Turning(left) => {
                let left = left - dt;
                self.recovery = if bearing.abs() < FACING_RAD || left <= 0.0 {
                    Recovery::Backing(BACKUP_S)
                } else {
                    Recovery::Turning(left)
                };
                self.velocity = approach(self.velocity, 0.0, step);
                let turn = if bearing.abs() < FACING_RAD {
                    0.0
                } else {
                    self.limits.max_turn_rate * bearing.signum()
                };
                (Command { velocity: self.velocity, turn_rate: turn }, NavEvent::None)
            }
            Recovery::Backing(left) => {
                let behind = self.swept(std::f64::consts::PI);
                let left = left - dt;
                if left <= 0.0 || behind < BACKUP_CLEARANCE_M {
                    self.recovery = Recovery::None;
                    self.reset_progress();
                    self.velocity = approach(self.velocity, 0.0, step);
                    return (
                        Command { velocity: self.velocity, turn_rate: 0.0 },
                        NavEvent::Replan(self.next),
                    );
                }
                self.recovery = Recovery::Backing(left);
                self.velocity = approach(self.velocity, -BACKUP_SPEED.min(self.limits.max_velocity), step);
                (Command { velocity: self.velocity, turn_rate: 0.0 }, NavEvent::None)
            }
            Recovery::None => (self.brake(dt), NavEvent::None),
        }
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

        // Reactive avoidance: if the way toward the waypoint is obstructed before the waypoint,
        // steer toward the freest nearby direction, preferring directions close to the
        // waypoint's bearing. An obstacle beyond the waypoint (the end wall of a dead end) is no
        // reason to steer away: the robot stops short of it anyway.
        // Only clearances below the slow-down clearance matter here: the near hits suffice.
        let clearance = self.swept_near(0.0, f64::NEG_INFINITY);
        if let Some(scan) = scan {
            let toward_goal = self.swept_near(bearing, f64::NEG_INFINITY);
            if toward_goal < self.params.slow_clearance && toward_goal < to_target.length() {
                bearing = best_heading(scan, &self.near, bearing, self.limits.radius, self.params);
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
            // Keep right only where there is room to: in a corridor one robot wide it would
            // steer into the wall, and the robots could not pass anyway.
            let right = wrap_angle(bearing - KEEP_RIGHT_RAD * closeness);
            if self.swept_near(right, self.params.slow_clearance) >= self.params.slow_clearance {
                bearing = right;
            }
            if t.has_priority && (self.defiant_for <= 0.0 || t.must_clear) && t.distance < GIVE_WAY_M {
                yielding = !t.must_clear;
                desired = if t.distance < BACK_OFF_M || t.must_clear {
                    -self.limits.max_velocity.min(BACK_OFF_SPEED)
                } else {
                    0.0
                };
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

    /// Keep this step's scan hits in the robot frame (the swept-path checks use them several
    /// times a step).
    fn load_scan(&mut self, scan: Option<ScanView<'_>>) {
        self.hits.clear();
        self.near.clear();
        let reach = self.near_reach();
        self.scanned = scan.is_some();
        if let Some(s) = scan {
            let sensor = (s.angle_min.to_bits(), s.angle_increment.to_bits(), s.ranges.len());
            if sensor != self.beam_dirs_of {
                self.beam_dirs_of = sensor;
                self.beam_dirs.clear();
                self.beam_dirs.extend((0..s.ranges.len()).map(|i| beam_direction(&s, i)));
            }
            for (&r, &dir) in s.ranges.iter().zip(&self.beam_dirs) {
                if r.is_finite() && r < s.range_max {
                    self.hits.push(dir * r as f64);
                    if (r as f64) < reach {
                        self.near.push(dir * r as f64);
                    }
                }
            }
        }
    }

    /// [`swept_clearance`] of this step's scan (infinity without one).
    fn swept(&self, direction: f64) -> f64 {
        if !self.scanned {
            return f64::INFINITY;
        }
        swept_through(&self.hits, direction, self.limits.radius, f64::NEG_INFINITY)
    }

    /// [`Navigator::swept`] where it is below [`Navigator::near_cap`], and at least that
    /// otherwise: only the near hits can give a clearance below it. With `give_up_below`, any
    /// value below that once one is found (for a caller that only asks whether it is).
    fn swept_near(&self, direction: f64, give_up_below: f64) -> f64 {
        if !self.scanned {
            return f64::INFINITY;
        }
        swept_through(&self.near, direction, self.limits.radius, give_up_below)
    }

    /// The clearance below which [`Navigator::swept_near`] is exact: what the speed and steering
    /// rules compare clearances with (the slow-down and stop clearances, the steering score's
    /// cap of [`HEADING_CLEARANCE_CAP`]).
    fn near_cap(&self) -> f64 {
        self.params.slow_clearance.max(self.params.stop_clearance).max(HEADING_CLEARANCE_CAP)
    }

    /// How far a hit can be and still give a swept clearance below [`Navigator::near_cap`]: a hit
    /// at range `d` within `half` of the path's line is at least `sqrt(d^2 - half^2)` along it,
    /// and the disc reaches at most its radius ahead (plus a millimetre for rounding).
    fn near_reach(&self) -> f64 {
        let half = self.limits.radius * HEAD_ON_FRACTION;
        ((self.near_cap() + self.limits.radius + 1e-3).powi(2) + half * half).sqrt()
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
    /// keeping the route; the standstill does not count against progress, and does not reset
    /// it either: the no-progress window goes on after it (a robot held every few seconds, e.g.
    /// by the interference rule's pauses, still finds its arc blocked).
    pub fn hold(&mut self, dt: f64) -> Command {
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
pub const TRAFFIC_RANGE_M: f64 = 1.6;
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

/// Recovery: the longest turn toward the waypoint (s), the heading error that counts as facing it
/// (rad), how long and how fast the robot then backs up (s, m/s), and the least free way behind
/// (m) it needs to.
const RECOVERY_TURN_S: f64 = 4.0;
const FACING_RAD: f64 = 0.15;
const BACKUP_S: f64 = 2.0;
const BACKUP_SPEED: f64 = 0.1;
const BACKUP_CLEARANCE_M: f64 = 0.05;

/// What is in the robot's way: obstacles within this fraction of its radius of the line it
/// drives along. The robots are frictionless discs: one that touches an obstacle further out
/// (a corridor's side wall it grazes, a corner it passes) slides along it rather than stops.
const HEAD_ON_FRACTION: f64 = 0.75;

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

/// How far the robot's disc of `radius` can move from its pose in `direction` (robot frame, rad)
/// before it runs into something the scan sees (m; infinity when nothing is in its way). Only
/// what lies head-on counts (within `HEAD_ON_FRACTION` of the radius of its line): a
/// corridor's side walls beside the robot are not in its way, even in a corridor one robot wide.
pub fn swept_clearance(scan: ScanView<'_>, direction: f64, radius: f64) -> f64 {
    let hits = scan
        .ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite() && **r < scan.range_max)
        .map(|(i, &r)| beam_direction(&scan, i) * r as f64);
    swept_through(hits, direction, radius, f64::NEG_INFINITY)
}

/// The unit vector of beam `i` of `scan`, in the robot frame.
fn beam_direction(scan: &ScanView<'_>, i: usize) -> DVec2 {
    let a = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
    DVec2::new(a.cos(), a.sin())
}

/// [`swept_clearance`] over scan hits given in the robot frame; returns early, with a value below
/// `give_up_below`, once one below it is found.
fn swept_through(
    hits: impl IntoIterator<Item = impl std::borrow::Borrow<DVec2>>,
    direction: f64,
    radius: f64,
    give_up_below: f64,
) -> f64 {
    let half = radius * HEAD_ON_FRACTION;
    let (sin_d, cos_d) = direction.sin_cos();
    let mut nearest = f64::INFINITY;
    for p in hits {
        let p = *p.borrow();
        // the hit point in a frame whose x axis is `direction`
        let x = p.x * cos_d + p.y * sin_d;
        let y = p.y * cos_d - p.x * sin_d;
        if x <= 0.0 || y.abs() >= half {
            continue;
        }
        nearest = nearest.min((x - (radius * radius - y * y).sqrt()).max(0.0));
        if nearest < give_up_below {
            break;
        }
    }
    nearest
}

/// Steering around an obstacle turns at most this far from the waypoint's bearing (rad, about
/// 70 degrees): going around a person or a robot needs less, and sliding along a wall that
/// closes the way (at 90 degrees) only delays finding the arc blocked.
const MAX_DEFLECTION_RAD: f64 = 1.22;

/// More clearance than this (m) does not make a steering direction better.
const HEADING_CLEARANCE_CAP: f64 = 2.0;

/// Among the scan's directions within [`MAX_DEFLECTION_RAD`] of `goal_bearing`, the one with
/// enough clearance closest to it; the goal bearing itself when nothing better is seen. `hits`
/// may leave out hits that cannot give a clearance below the slow-down clearance or
/// [`HEADING_CLEARANCE_CAP`] ([`Navigator::swept_near`]).
fn best_heading(scan: ScanView<'_>, hits: &[DVec2], goal_bearing: f64, radius: f64, p: NavParams) -> f64 {
    let mut best = goal_bearing;
    let mut best_score = f64::NEG_INFINITY;
    let n = scan.ranges.len();
    // candidate headings about every 2 degrees are plenty for steering
    let stride = ((0.035 / (scan.angle_increment as f64).max(1e-6)).round() as usize).max(1);
    for i in (0..n).step_by(stride) {
        let angle = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
        let off = wrap_angle(angle - goal_bearing).abs();
        if off > MAX_DEFLECTION_RAD {
            continue;
        }
        let free = swept_through(hits, angle, radius, p.slow_clearance);
        if free < p.slow_clearance {
            continue;
        }
        // prefer directions near the goal; more clearance helps up to a point
        let score = -off + 0.2 * free.min(HEADING_CLEARANCE_CAP);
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
        for _ in 0..600 {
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

    /// A 360-beam full-circle scan of the axis-aligned walls x = `wx` (ahead) and y = +-`wy`
    /// (a corridor), seen from the origin with heading 0.
    fn corridor_scan(wx: f64, wy: f64) -> Vec<f32> {
        (0..360)
            .map(|i| {
                let a = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 360.0;
                let (c, s) = (a.cos(), a.sin());
                let tx = if c > 1e-9 { wx / c } else { f64::INFINITY };
                let ty = if s.abs() > 1e-9 { wy / s.abs() } else { f64::INFINITY };
                tx.min(ty).min(9.0) as f32
            })
            .collect()
    }

    #[test]
    fn what_is_in_the_way_is_what_the_disc_runs_into_head_on() {
        let ranges = corridor_scan(2.0, 0.2);
        let scan = ScanView {
            ranges: &ranges,
            angle_min: -std::f32::consts::PI,
            angle_increment: std::f32::consts::TAU / 360.0,
            range_max: 10.0,
        };
        let r = 0.178;
        // A corridor 0.4 m wide: its side walls, 0.022 m beside the disc, are not in the way; the
        // end wall 2 m ahead is, at 2 - r (beam quantisation: within a few mm).
        let ahead = swept_clearance(scan, 0.0, r);
        assert!((ahead - (2.0 - r)).abs() < 0.01, "{ahead}");
        // Straight at the side wall it is 0.2 - r away; backwards nothing is in the way for 9 m.
        let side = swept_clearance(scan, std::f64::consts::FRAC_PI_2, r);
        assert!((side - (0.2 - r)).abs() < 0.01, "{side}");
        assert!(swept_clearance(scan, std::f64::consts::PI, r) > 8.0);
        // A cone-shaped test (the nearest range within 26 degrees of ahead) sees the side walls.
        let cone = (0..360)
            .filter(|&i| (-std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 360.0).abs() < 0.45)
            .map(|i| ranges[i] as f64)
            .fold(f64::INFINITY, f64::min);
        assert!(cone - r < 0.5, "{cone}");
    }

    #[test]
    fn a_waypoint_in_front_of_a_wall_is_approached_straight() {
        // the waypoint 0.4 m ahead, a wall 0.3 m beyond it, open to both sides
        let ranges = corridor_scan(0.7, 3.0);
        let scan = ScanView {
            ranges: &ranges,
            angle_min: -std::f32::consts::PI,
            angle_increment: std::f32::consts::TAU / 360.0,
            range_max: 10.0,
        };
        let mut nav = Navigator::new(limits(), NavParams::default());
        nav.set_route([DVec2::new(0.4, 0.0)]);
        let (c, _) = nav.step(Pose::default(), Some(scan), 0.1);
        assert!(c.turn_rate.abs() < 1e-6 && c.velocity > 0.0, "{c:?}");
        // a pillar (0.1 m radius) before a waypoint 1 m ahead, at 0.45 m, is steered around
        nav.set_route([DVec2::new(1.0, 0.0)]);
        let ranges: Vec<f32> = (0..360)
            .map(|i| {
                let a = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 360.0;
                let d = DVec2::new(a.cos(), a.sin());
                let m = DVec2::new(-0.45, 0.0);
                let (b, c) = (m.dot(d), m.length_squared() - 0.01);
                let disc = b * b - c;
                if disc >= 0.0 && -b - disc.sqrt() > 0.0 { (-b - disc.sqrt()) as f32 } else { 9.0 }
            })
            .collect();
        let scan = ScanView { ranges: &ranges, ..scan };
        let (c, _) = nav.step(Pose::default(), Some(scan), 0.1);
        assert!(c.turn_rate.abs() > 0.5, "{c:?}");
    }

    #[test]
    fn no_progress_first_recovers_then_reports_a_block() {
        // a wall 0.6 m ahead across everything, the waypoint 3 m ahead behind it
        let ranges = corridor_scan(0.6, 9.0);
        let scan = ScanView {
            ranges: &ranges,
            angle_min: -std::f32::consts::PI,
            angle_increment: std::f32::consts::TAU / 360.0,
            range_max: 10.0,
        };
        for recovery in [true, false] {
            let mut nav = Navigator::new(limits(), NavParams { recovery, ..NavParams::default() });
            nav.set_route([DVec2::new(3.0, 0.0)]);
            let mut events = Vec::new();
            let mut reversed = false;
            // the robot stays put (the scan is from the origin; it cannot get closer anyway)
            for k in 0..400 {
                let (c, e) = nav.step(Pose::default(), Some(scan), 0.1);
                reversed |= c.velocity < 0.0;
                if e != NavEvent::None {
                    events.push((k, e));
                }
                if matches!(e, NavEvent::Blocked(_)) {
                    break;
                }
            }
            let kinds: Vec<NavEvent> = events.iter().map(|e| e.1).collect();
            if recovery {
                assert_eq!(kinds, vec![NavEvent::Replan(0), NavEvent::Blocked(0)], "{events:?}");
                assert!(reversed, "it did not back up");
            } else {
                assert_eq!(kinds, vec![NavEvent::Blocked(0)], "{events:?}");
                assert_eq!(events[0].0, 80, "{events:?}");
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
