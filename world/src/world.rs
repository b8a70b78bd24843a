//! [`World`]: a scenario turned into a running simulation, driven one physics tick at a time.
//!
//! The process loop (or a test) calls [`World::step_physics`] at the physics rate with the
//! robots' latest velocity commands, then [`World::take_due_scans`]: the scans of the robots
//! whose sensors fire this tick (robots are staggered across ticks so the scan load per tick is
//! flat; [`World::scan_due`]), on two threads when asked ([`World::set_scan_threads`],
//! [`crate::due_scans`]). The monitor observes every tick.
//!
//! Choices: a command is (forward speed, turn rate) for a differential-drive base; forward speed
//! is clamped to the robot's max velocity and reaches it under the robot's max acceleration;
//! turn rate is clamped to [`MAX_TURN_RATE`] (Table 2 gives no angular capability). A team
//! larger than the scenario's robot list repeats the list (robot k uses description k mod n);
//! where each robot starts is [`scenario::starts::plan`]'s (spread over the graph when not
//! given, moved clear of walls and of robots already placed).

use std::fmt;
use std::path::Path;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use scenario::SimTime;
use scenario::map::OccupancyMap;
use scenario::spec::{MovingWallSpec, OdometrySpec, RangeSensorSpec, Scenario, SensorKind};
use scenario::time::SimDuration;

use crate::due_scans::{DueScans, ScanOf, Sensors};
use crate::monitor::Monitor;
use crate::people::People;
use crate::physics::Physics;
use crate::scan::{BeamTable, Disc, DynamicScene, StaticIndex, Viewpoint};
use crate::sightlines::straight_arcs;
use crate::timing::PhaseTimers;
use crate::walls::{Rect, merge_blocked_cells};

/// The [`Sensors`] of a world, borrowing only the fields they read (a macro, so that the rest
/// of the world stays free to borrow mutably).
macro_rules! sensors_of {
    ($world:expr) => {
        Sensors {
            index: &$world.index,
            scene: DynamicScene { rects: &$world.dyn_rects, discs: &$world.dyn_discs },
            laser: &$world.laser,
            depth: &$world.depth,
        }
    };
}

/// Highest turn rate a robot may be commanded (rad/s): a Kobuki base turns at up to ~3 rad/s;
/// we use a gentler 2 rad/s.
pub const MAX_TURN_RATE: f64 = 2.0;

/// Threads taking the range scans unless told otherwise ([`World::set_scan_threads`]).
pub const DEFAULT_SCAN_THREADS: usize = 2;

/// Bucket size of the static wall index used by the fast scan (m).
const INDEX_CELL: f32 = 1.0;
/// x (m) of the spot far outside any map where a dead robot's body is parked.
const PARKED_X: f64 = -1000.0;

/// A velocity command for one robot: forward speed (m/s) and turn rate (rad/s, counter-clockwise),
/// and the vertex it is driving to, if any (the monitor counts goal visits from it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VelocityCommand {
    pub linear: f64,
    pub angular: f64,
    pub goal: Option<u32>,
    /// The agent's cumulative interference count (its body applies the rule).
    pub interferences: u32,
}

/// A planar pose in the map frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// Noisy odometry: the integrated pose estimate and the measured velocities.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Odometry {
    pub pose: Pose2,
    pub linear: f64,
    pub angular: f64,
}

/// What a scan was taken with (the beams go into the caller's buffer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanInfo {
    pub time: SimTime,
    pub robot: u32,
    pub sensor: SensorKind,
    /// True pose of the sensor when the scan was taken.
    pub pose: Pose2,
    /// Beam 0's angle relative to the heading, the angle between beams (rad), max range (m).
    pub angle_min: f32,
    pub angle_step: f32,
    pub range_max: f32,
    pub beams: u32,
}

/// Why a world could not be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WorldError(pub String);

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for WorldError {}

/// One robot's simulation state.
#[derive(Clone, Debug)]
pub struct RobotState {
    pub name: String,
    /// Index into the scenario's robot list.
    pub template: usize,
    pub radius: f64,
    pub max_velocity: f64,
    pub max_acceleration: f64,
    pub mass: f64,
    pub sensor: SensorKind,
    pub alive: bool,
    /// Forward speed and turn rate currently applied (after limits).
    speed: f64,
    turn: f64,
    last_true: Pose2,
    odom: Odometry,
}

struct MovingWall {
    spec: MovingWallSpec,
    handle: rapier2d::prelude::RigidBodyHandle,
}

impl MovingWall {
    /// Centre of the wall at time `t` and whether it is fully closed then (pure function of t).
    fn state_at(&self, t: SimTime) -> ([f64; 2], bool) {
        self.spec.state_at(t)
    }
}

/// A running simulation.
pub struct World {
    name: String,
    duration: SimDuration,
    seed: u64,
    dt: SimDuration,
    tick: u64,
    physics: Physics,
    index: Arc<StaticIndex>,
    laser: Arc<(RangeSensorSpec, BeamTable)>,
    depth: Arc<(RangeSensorSpec, BeamTable)>,
    odometry: OdometrySpec,
    robots: Vec<RobotState>,
    walls: Vec<MovingWall>,
    people: People,
    people_arcs: Vec<Vec<u32>>,
    vertices: Vec<[f64; 2]>,
    monitor: Monitor,
    map: OccupancyMap,
    /// Each robot's noise stream and scan buffers, and the scan helper thread if any.
    scans: DueScans,
    // reusable buffers (no allocation per tick)
    scene_tick: Option<u64>,
    dyn_rects: Vec<Rect>,
    dyn_discs: Vec<Disc>,
    positions: Vec<[f64; 2]>,
    /// Each robot's goal as its latest command gave it.
    goals: Vec<Option<u32>>,
    alive: Vec<bool>,
    /// Where a dead robot stood before it was parked off the map (see `set_robot_alive`).
    parked_at: Vec<Option<[f64; 2]>>,
    people_changes: Vec<(usize, bool)>,
    /// Where the driving loop spent its time (it laps the timers; `world-timing.json` has them).
    timing: PhaseTimers,
}

impl World {
    /// Build the world for a team of `team_size` robots; `seed` drives every random draw.
    pub fn new(scenario: &Scenario, team_size: usize, seed: u64) -> Result<World, WorldError> {
        if team_size == 0 {
            return Err(WorldError("the team needs at least one robot".into()));
        }
        let dt = scenario.rates.physics_dt();
        let rects = merge_blocked_cells(&scenario.map);
        let mut physics = Physics::new(dt.as_secs_f64() as f32, &rects);
        let index = StaticIndex::new(rects, INDEX_CELL);
        let vertices: Vec<[f64; 2]> = scenario.graph.vertices.iter().map(|v| v.position_m).collect();
        let n = scenario.robots.len();
        let starts = scenario::starts::plan(scenario, team_size).map_err(|e| WorldError(e.to_string()))?;
        let mut robots = Vec::with_capacity(team_size);
        for (k, start) in starts.poses.iter().enumerate() {
            let t = scenario.robot_for(k);
            let radius = t.description.radius_m;
            physics.add_robot(start.position, start.heading, radius, t.description.mass_kg);
            let pose = Pose2 { x: start.position[0], y: start.position[1], theta: start.heading };
            robots.push(RobotState {
                name: if k < n { t.name.clone() } else { format!("Robot_{k}") },
                template: k % n,
                radius,
                max_velocity: t.capabilities.max_velocity,
                max_acceleration: t.capabilities.max_acceleration,
                mass: t.capabilities.mass,
                sensor: t.sensor,
                alive: true,
                speed: 0.0,
                turn: 0.0,
                last_true: pose,
                odom: Odometry { pose, linear: 0.0, angular: 0.0 },
            });
        }
        let mut walls = Vec::with_capacity(scenario.walls.len());
        for w in &scenario.walls {
            let mut wall = MovingWall { spec: w.clone(), handle: Default::default() };
            let (centre, _) = wall.state_at(SimTime::ZERO);
            wall.handle = physics.add_moving_wall(Rect::from_centre(centre, w.size));
            walls.push(wall);
        }
        let people_arcs = straight_arcs(&scenario.graph, &scenario.map, scenario.people.radius);
        let people = People::new(scenario.people, seed, &people_arcs, &vertices);
        for p in &people.persons {
            let h = physics.add_person(p.position, p.radius);
            physics.set_enabled(h, false);
        }
        let noise = (0..team_size)
            .map(|k| {
                let mut r = ChaCha8Rng::seed_from_u64(seed);
                r.set_stream(1 + k as u64);
                r
            })
            .collect();
        let mut monitor = Monitor::new(vertices.clone(), team_size, &scenario.monitor);
        let positions: Vec<[f64; 2]> = starts.poses.iter().map(|p| p.position).collect();
        let alive = vec![true; team_size];
        let goals = vec![None; team_size];
        monitor.observe(SimTime::ZERO, &positions, &alive, &goals, &scenario.map);
        let beams = |s: &RangeSensorSpec| BeamTable::new(s.beams as usize, s.fov as f32, s.range as f32);
        Ok(World {
            name: scenario.name.clone(),
            duration: scenario.duration,
            seed,
            dt,
            tick: 0,
            physics,
            index: Arc::new(index),
            laser: Arc::new((scenario.laser, beams(&scenario.laser))),
            depth: Arc::new((scenario.depth, beams(&scenario.depth))),
            odometry: scenario.odometry,
            robots,
            walls,
            people,
            people_arcs,
            vertices,
            monitor,
            map: scenario.map.clone(),
            scans: DueScans::new(noise, scenario.laser.beams.max(scenario.depth.beams) as usize),
            scene_tick: None,
            dyn_rects: Vec::new(),
            dyn_discs: Vec::new(),
            positions,
            goals,
            parked_at: vec![None; team_size],
            alive,
            people_changes: Vec::new(),
            timing: PhaseTimers::default(),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn time(&self) -> SimTime {
        SimTime(self.tick * self.dt.micros())
    }
    pub fn dt(&self) -> SimDuration {
        self.dt
    }
    pub fn duration(&self) -> SimDuration {
        self.duration
    }
    /// True once the scenario's duration has been simulated.
    pub fn finished(&self) -> bool {
        self.time() >= SimTime::ZERO + self.duration
    }
    pub fn robots(&self) -> &[RobotState] {
        &self.robots
    }
    pub fn monitor(&self) -> &Monitor {
        &self.monitor
    }
    pub fn map(&self) -> &OccupancyMap {
        &self.map
    }
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }
    pub fn physics(&self) -> &Physics {
        &self.physics
    }
    /// The tick loop's phase timers.
    pub fn timing(&self) -> &PhaseTimers {
        &self.timing
    }
    pub fn timing_mut(&mut self) -> &mut PhaseTimers {
        &mut self.timing
    }
    /// Number of static wall colliders (after rectangle merging).
    pub fn static_wall_count(&self) -> usize {
        self.index.rects().len()
    }

    /// The robot's agent died: it stops, leaves the monitor and is taken off the floor (its body
    /// no longer collides and no sensor sees it), as a failed robot would be carried away; a
    /// dead robot parked on a target vertex would otherwise make that target unreachable for the
    /// rest of the team. A restarted agent's robot comes back where it stopped.
    pub fn set_robot_alive(&mut self, robot: usize, alive: bool) {
        self.robots[robot].alive = alive;
        self.alive[robot] = alive;
        // Park the body far outside the map while dead, out of every collision and every scan
        // (the fast scan keeps one disc per robot, found by index, so the disc stays but moves),
        // and put it back where it stopped when the agent rejoins.
        let handle = self.physics.robots[robot];
        let (p, _) = self.physics.pose(handle);
        if !alive && p[0] > PARKED_X / 2.0 {
            self.physics.place(handle, [PARKED_X - 10.0 * robot as f64, p[1]]);
            self.parked_at[robot] = Some(p);
        } else if alive && let Some(back) = self.parked_at[robot].take() {
            self.physics.place(handle, back);
        }
        self.scene_tick = None;
    }

    /// True pose of a robot.
    /// (A dead robot's is where it stopped, not where its body is parked.)
    pub fn robot_pose(&self, robot: usize) -> Pose2 {
        let (p, theta) = self.physics.pose(self.physics.robots[robot]);
        let p = self.parked_at[robot].unwrap_or(p);
        Pose2 { x: p[0], y: p[1], theta }
    }

    /// Noisy odometry of a robot (starts at the true start pose).
    pub fn odometry(&self, robot: usize) -> Odometry {
        self.robots[robot].odom
    }

    /// Centre of moving wall `i` now, and whether it is fully closed.
    pub fn wall_state(&self, i: usize) -> ([f64; 2], bool) {
        self.walls[i].state_at(self.time())
    }

    /// Every person, walking or resting (index = person number).
    pub fn persons(&self) -> &[crate::people::Person] {
        &self.people.persons
    }

    /// Positions of the people currently in the building.
    pub fn people_positions(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.people.persons.iter().filter(|p| p.walking).map(|p| p.position)
    }

    /// Advance one physics tick with the robots' current commands (missing entries = stop).
    pub fn step_physics(&mut self, commands: &[VelocityCommand]) {
        let dt = self.dt.as_secs_f64();
        for (i, r) in self.robots.iter_mut().enumerate() {
            let cmd = if r.alive {
                commands.get(i).copied().unwrap_or_default()
            } else {
                VelocityCommand::default()
            };
            self.goals[i] = cmd.goal;
            if r.alive {
                self.monitor.report_interferences(i, cmd.interferences);
            }
            let want = finite(cmd.linear).clamp(-r.max_velocity, r.max_velocity);
            let dv = r.max_acceleration * dt;
            r.speed += (want - r.speed).clamp(-dv, dv);
            r.turn = finite(cmd.angular).clamp(-MAX_TURN_RATE, MAX_TURN_RATE);
            self.physics.drive(i, r.speed, r.turn);
        }
        let next = SimTime((self.tick + 1) * self.dt.micros());
        for w in &self.walls {
            let (c, _) = w.state_at(next);
            self.physics.set_kinematic_target(w.handle, c);
        }
        self.people.step(next, self.dt, &self.people_arcs, &self.vertices, &mut self.people_changes);
        for &(k, entered) in &self.people_changes {
            let h = self.physics.people[k];
            if entered {
                self.physics.place(h, self.people.persons[k].position);
            }
            self.physics.set_enabled(h, entered);
        }
        for (k, p) in self.people.persons.iter().enumerate() {
            if p.walking {
                self.physics.set_kinematic_target(self.physics.people[k], p.position);
            }
        }
        self.physics.step();
        self.tick += 1;
        self.update_odometry();
        for i in 0..self.robots.len() {
            let (p, _) = self.physics.pose(self.physics.robots[i]);
            self.positions[i] = p;
        }
        let now = self.time();
        self.monitor.observe(now, &self.positions, &self.alive, &self.goals, &self.map);
    }

    fn update_odometry(&mut self) {
        let dt = self.dt.as_secs_f64();
        let (lin_noise, ang_noise) = (self.odometry.linear_noise, self.odometry.angular_noise);
        for i in 0..self.robots.len() {
            if !self.robots[i].alive {
                // parked off the map (or stopped): no odometry; it resumes from where it stopped
                continue;
            }
            let (p, theta) = self.physics.pose(self.physics.robots[i]);
            let r = &mut self.robots[i];
            let prev = r.last_true;
            let (dx, dy) = (p[0] - prev.x, p[1] - prev.y);
            // the step's displacement in the robot's previous frame (rapier moves the body along
            // the velocity set at the start of the step) and its turn
            let (s0, c0) = prev.theta.sin_cos();
            let trans = dx * c0 + dy * s0;
            let lateral = -dx * s0 + dy * c0;
            let rot = wrap_pi(theta - prev.theta);
            let rng = self.scans.noise(i);
            let n1: f64 = StandardNormal.sample(rng);
            let n2: f64 = StandardNormal.sample(rng);
            let trans_m = trans + n1 * lin_noise * trans.abs();
            let rot_m = rot + n2 * ang_noise * rot.abs();
            let o = &mut r.odom;
            let (s, c) = o.pose.theta.sin_cos();
            o.pose.x += trans_m * c - lateral * s;
            o.pose.y += trans_m * s + lateral * c;
            o.pose.theta = wrap_pi(o.pose.theta + rot_m);
            o.linear = trans_m / dt;
            o.angular = rot_m / dt;
            r.last_true = Pose2 { x: p[0], y: p[1], theta };
        }
    }

    /// The range sensor spec of a robot.
    pub fn sensor_spec(&self, robot: usize) -> &RangeSensorSpec {
        match self.robots[robot].sensor {
            SensorKind::Laser => &self.laser.0,
            SensorKind::Depth => &self.depth.0,
        }
    }

    fn beams(&self, robot: usize) -> &BeamTable {
        match self.robots[robot].sensor {
            SensorKind::Laser => &self.laser.1,
            SensorKind::Depth => &self.depth.1,
        }
    }

    /// Physics ticks between two scans of this robot's sensor.
    pub fn scan_period_ticks(&self, robot: usize) -> u64 {
        let hz = self.sensor_spec(robot).rate_hz as u64;
        (1_000_000 / self.dt.micros() / hz).max(1)
    }

    /// Does this robot's sensor fire at the current tick? Robot i fires when
    /// `tick % period == i % period`, spreading the team evenly over the ticks of a period.
    pub fn scan_due(&self, robot: usize) -> bool {
        let p = self.scan_period_ticks(robot);
        self.tick % p == robot as u64 % p
    }

    fn refresh_scene(&mut self) {
        if self.scene_tick == Some(self.tick) {
            return;
        }
        self.dyn_rects.clear();
        for w in &self.walls {
            let (c, _) = self.physics.pose(w.handle);
            self.dyn_rects.push(Rect::from_centre(c, w.spec.size));
        }
        self.dyn_discs.clear();
        // Every robot keeps its disc (scans find their own by index); a dead one's is parked off
        // the map.
        for (i, r) in self.robots.iter().enumerate() {
            let p = self.positions[i];
            self.dyn_discs.push(Disc { centre: [p[0] as f32, p[1] as f32], radius: r.radius as f32 });
        }
        for p in self.people.persons.iter().filter(|p| p.walking) {
            self.dyn_discs
                .push(Disc { centre: [p.position[0] as f32, p.position[1] as f32], radius: p.radius as f32 });
        }
        self.scene_tick = Some(self.tick);
    }

    /// Take robot `robot`'s range scan now into `out` (at least `beams` long), with gaussian
    /// noise on every beam that hits something (clamped to [0, range]).
    pub fn scan(&mut self, robot: usize, out: &mut [f32]) -> ScanInfo {
        self.refresh_scene();
        let scan = self.scan_of(robot);
        self.scans.one(&sensors_of!(self), scan, out);
        self.scan_info(robot)
    }

    /// The noiseless fast scan (what [`World::scan`] adds noise to).
    pub fn scan_exact(&mut self, robot: usize, out: &mut [f32]) {
        self.refresh_scene();
        let scan = self.scan_of(robot);
        self.scans.one_exact(&sensors_of!(self), scan, out);
    }

    /// Use `threads` (1 or 2) for [`World::take_due_scans`]: with 2, a helper thread takes
    /// about half of a tick's scans. The ranges are the same bit for bit either way.
    pub fn set_scan_threads(&mut self, threads: usize) -> std::io::Result<()> {
        let statics = (threads > 1)
            .then(|| (Arc::clone(&self.index), Arc::clone(&self.laser), Arc::clone(&self.depth)));
        self.scans.use_helper(statics)
    }

    /// Take the scan (as [`World::scan`]) of every live robot whose sensor fires at this tick;
    /// which robots: [`World::due_scans`], their ranges: [`World::last_scan`].
    pub fn take_due_scans(&mut self) {
        self.refresh_scene();
        self.scans.clear();
        for r in 0..self.robots.len() {
            if self.robots[r].alive && self.scan_due(r) {
                let scan = self.scan_of(r);
                self.scans.add(scan);
            }
        }
        self.scans.take(&sensors_of!(self));
    }

    /// The robots [`World::take_due_scans`] scanned, in index order.
    pub fn due_scans(&self) -> impl Iterator<Item = usize> + '_ {
        self.scans.robots()
    }

    /// The ranges of `robot`'s scan taken by [`World::take_due_scans`] (its sensor's beams).
    pub fn last_scan(&self, robot: usize) -> &[f32] {
        &self.scans.ranges(robot)[..self.sensor_spec(robot).beams as usize]
    }

    /// `robot`'s scan now: its sensor, looking from its pose.
    fn scan_of(&self, robot: usize) -> ScanOf {
        let pose = self.robot_pose(robot);
        let from = Viewpoint {
            origin: [pose.x as f32, pose.y as f32],
            heading: pose.theta as f32,
            own_disc: Some(robot),
        };
        ScanOf { robot, kind: self.robots[robot].sensor, from }
    }

    /// The same scan by rapier ray casts (the correctness oracle; slower).
    pub fn scan_oracle(&self, robot: usize, out: &mut [f32]) {
        self.physics.oracle_scan(robot, self.beams(robot), out);
    }

    /// The sensor, pose and beam layout of `robot`'s scan taken at this tick.
    pub fn scan_info(&self, robot: usize) -> ScanInfo {
        let b = self.beams(robot);
        ScanInfo {
            time: self.time(),
            robot: robot as u32,
            sensor: self.robots[robot].sensor,
            pose: self.robot_pose(robot),
            angle_min: b.start,
            angle_step: b.step,
            range_max: b.range,
            beams: b.beams as u32,
        }
    }

    /// Write `visits.csv`, `timeseries.csv`, `world.json` and `world-timing.json` into `dir`.
    pub fn write_results(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("visits.csv"), self.monitor.visits_csv())?;
        std::fs::write(dir.join("timeseries.csv"), self.monitor.timeseries_csv())?;
        let mut j = self.monitor.summary_json(self.time().as_secs_f64());
        j["scenario"] = self.name.clone().into();
        j["seed"] = self.seed.into();
        j["team"] = self.robots.iter().map(|r| r.name.clone()).collect::<Vec<_>>().into();
        let text = serde_json::to_string_pretty(&j).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("world.json"), text + "\n")?;
        // Wall-clock dependent: kept out of world.json, which is byte-identical for a seed.
        let timing = serde_json::to_string_pretty(&self.timing.to_json()).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("world-timing.json"), timing + "\n")
    }
}

fn finite(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}
