//! The scenario file (TOML): floor plan, patrol graph, team, sensors, dynamics, duration, seed.
//!
//! [`load`] reads the TOML, then every file it names (map yaml + image, patrol graph, robot
//! URDFs), and validates the whole: every error names the file and the line or field
//! (`robots[2].max_velocity`, or the line inside the referenced map/graph/URDF file).
//! Paths inside a scenario are relative to the scenario file's folder.
//!
//! ```toml
//! name = "grid-test"
//! duration = "5m"           # s / m / h suffixes, sim time
//! seed = 7
//! map = "../maps/grid/grid.yaml"
//! graph = "../maps/grid/grid.graph"
//! [rates]                   # optional: physics_hz = 50, control_hz = 10
//! [monitor]                 # optional: visit_radius = 0.5 (m), timeseries_period = "180s",
//!                           # visits = "goal" (default) or "passed"
//! [sensors.laser]           # optional: beams, fov_deg, range, noise_std, rate_hz
//! [sensors.depth]           # optional (Xtion-like defaults: 58 deg, 3.5 m)
//! [odometry]                # optional: linear_noise, angular_noise (std per metre / radian)
//! [[robots]]                # one table per robot, in team order
//! name = "Robot_0"
//! urdf = "../robots/robot_0.urdf"
//! max_velocity = 0.4        # m/s
//! max_acceleration = 0.5    # m/s^2
//! mass = 0.10               # capability (paper units); default: the URDF's total mass
//! sensor = "laser"          # or "depth"
//! start_vertex = 0          # or start = [x, y] in metres; neither: spread over the graph
//! [[walls]]                 # moving walls (kinematic boxes)
//! name = "door"; size = [0.3, 2.0]; open = [x, y]; closed = [x, y]
//! initially_closed = false; toggle_at = ["10m", "20m"]; move_time = "3s"
//! [people]                  # walking people: count, speed, radius, walk = "60s", rest = "120s"
//! [faults]                  # optional fault model: scenario::faults::FaultConfig (rules = [...])
//! [methods.saude]           # optional method parameters, section.key as `run --set` takes them
//! window = "1.5s"           # (sections saude, dtap, dtas, dtag, interference; see docs/fidelity.md)
//! [experiment]              # optional, read by patrolbench: methods, agents, trials, duration...
//! ```

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use crate::error::ScenarioError;
use crate::faults::FaultConfig;
use crate::graph::{self, PatrolGraph};
use crate::map::{self, OccupancyMap};
use crate::robot::{self, Capabilities, RobotDescription};
use crate::source::{FileSource, FsSource, resolve};
use crate::time::{SimDuration, parse_duration};

/// Which range sensor a robot carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorKind {
    Laser,
    Depth,
}

/// Simulation rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    pub physics_hz: u32,
    pub control_hz: u32,
}

impl Rates {
    pub fn physics_dt(&self) -> SimDuration {
        SimDuration(1_000_000 / self.physics_hz as u64)
    }
    pub fn control_period(&self) -> SimDuration {
        SimDuration(1_000_000 / self.control_hz as u64)
    }
}

/// Which visits the monitor counts (`[monitor] visits`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VisitCounting {
    /// Only a robot reaching the vertex it chose as its goal (the reference monitor hears
    /// TARGET_REACHED for the goal and nothing for vertices passed on the way).
    #[default]
    Goal,
    /// Every vertex a robot passes (comes within `visit_radius` of), goal or not.
    Passed,
}

impl VisitCounting {
    pub fn name(self) -> &'static str {
        match self {
            VisitCounting::Goal => "goal",
            VisitCounting::Passed => "passed",
        }
    }
}

/// One method parameter set by the scenario: `name` is `section.key` (e.g. `saude.window`),
/// `value` its text form, `line` where the file sets it (0 if not found).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MethodSetting {
    pub name: String,
    pub value: String,
    pub line: usize,
}

/// The monitor's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonitorSpec {
    /// A target is visited when a robot centre comes within this distance of its vertex (m).
    pub visit_radius: f64,
    pub timeseries_period: SimDuration,
    pub visits: VisitCounting,
}

/// A planar range sensor: a laser, or a depth camera reduced to one row of beams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeSensorSpec {
    pub beams: u32,
    /// Field of view (rad), centred on the robot's heading.
    pub fov: f64,
    /// Maximum range (m); beams that hit nothing report this.
    pub range: f64,
    /// Standard deviation of the additive gaussian range noise (m).
    pub noise_std: f64,
    pub rate_hz: u32,
}

/// Odometry noise: gaussian, std proportional to the motion increment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometrySpec {
    /// Std of the distance error per metre travelled.
    pub linear_noise: f64,
    /// Std of the heading error per radian turned.
    pub angular_noise: f64,
}

/// One robot of the team, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    pub name: String,
    pub description: RobotDescription,
    pub capabilities: Capabilities,
    pub sensor: SensorKind,
    /// Start position (m, map frame) as given (`start`, or `start_vertex`'s position); `None`
    /// when neither was given: [`crate::starts`] then picks one.
    pub start: Option<[f64; 2]>,
    pub start_heading: f64,
    /// The vertex the start was given as, if it was.
    pub start_vertex: Option<u32>,
}

/// A moving wall: an axis-aligned box that slides between an open and a closed position.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingWallSpec {
    pub name: String,
    /// Full size (m).
    pub size: [f64; 2],
    pub open: [f64; 2],
    pub closed: [f64; 2],
    pub initially_closed: bool,
    /// Times at which the wall starts moving to its other position.
    pub toggle_at: Vec<SimDuration>,
    /// How long a move takes.
    pub move_time: SimDuration,
}

impl MovingWallSpec {
    /// Centre of the wall at t = 0: its closed position if it starts closed, else its open one
    /// (a toggle at 0 only starts a move from there).
    pub fn centre_at_start(&self) -> [f64; 2] {
        if self.initially_closed { self.closed } else { self.open }
    }

    /// Centre of the wall at sim time `t` and whether it is fully closed then (a pure function
    /// of `t`: the world moves the wall by it, the recorder draws it by it).
    pub fn state_at(&self, t: crate::SimTime) -> ([f64; 2], bool) {
        let mut closed = self.initially_closed;
        for &toggle in &self.toggle_at {
            let start = crate::SimTime::ZERO + toggle;
            if t < start {
                break;
            }
            let end = start + self.move_time;
            if t < end && self.move_time.micros() > 0 {
                let (from, to) = if closed { (self.closed, self.open) } else { (self.open, self.closed) };
                let f = (t - start).micros() as f64 / self.move_time.micros() as f64;
                return ([from[0] + (to[0] - from[0]) * f, from[1] + (to[1] - from[1]) * f], false);
            }
            closed = !closed;
        }
        (if closed { self.closed } else { self.open }, closed)
    }
}

/// Walking people (moving disc obstacles on seeded paths along the patrol graph).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeopleSpec {
    pub count: u32,
    pub speed: f64,
    pub radius: f64,
    /// Each person walks for `walk`, then is out of the building for `rest`, and so on.
    pub walk: SimDuration,
    pub rest: SimDuration,
}

/// A loaded, validated scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub file: PathBuf,
    pub duration: SimDuration,
    pub seed: u64,
    pub map: OccupancyMap,
    pub graph: PatrolGraph,
    pub graph_file: PathBuf,
    pub rates: Rates,
    pub monitor: MonitorSpec,
    pub laser: RangeSensorSpec,
    pub depth: RangeSensorSpec,
    pub odometry: OdometrySpec,
    pub robots: Vec<RobotSpec>,
    pub walls: Vec<MovingWallSpec>,
    pub people: PeopleSpec,
    /// The `[faults]` table (validated with [`FaultConfig::validate`]); `None` = no faults.
    pub faults: Option<FaultConfig>,
    /// The `[methods.<section>]` settings in file order of sections and keys.
    pub method_settings: Vec<MethodSetting>,
    /// The TOML text, so later checks ([`crate::check`]) can name the line of a field.
    pub(crate) text: String,
}

impl Scenario {
    /// The description robot `k` of a team uses: the robot list repeats for teams larger than
    /// it (robot k uses entry k mod n; [`crate::starts`] spreads the extra robots over the graph).
    pub fn robot_for(&self, k: usize) -> &RobotSpec {
        &self.robots[k % self.robots.len()]
    }

    pub fn range_sensor(&self, kind: SensorKind) -> &RangeSensorSpec {
        match kind {
            SensorKind::Laser => &self.laser,
            SensorKind::Depth => &self.depth,
        }
    }
}

// ---- the file as written ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    duration: String,
    #[serde(default)]
    seed: u64,
    map: String,
    graph: String,
    #[serde(default)]
    rates: RawRates,
    #[serde(default)]
    monitor: RawMonitor,
    #[serde(default)]
    sensors: RawSensors,
    #[serde(default)]
    odometry: RawOdometry,
    robots: Vec<RawRobot>,
    #[serde(default)]
    walls: Vec<RawWall>,
    #[serde(default)]
    people: RawPeople,
    #[serde(default)]
    faults: Option<FaultConfig>,
    /// `[methods.<section>]` tables: checked by the allocation core, which knows the keys.
    #[serde(default)]
    methods: std::collections::BTreeMap<String, std::collections::BTreeMap<String, toml::Value>>,
    /// The harness's `[experiment]` table (methods, team sizes, trials...): read and checked by
    /// `patrolbench`, not by the world or the agents.
    #[serde(default)]
    #[allow(dead_code)]
    experiment: Option<toml::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawRates {
    physics_hz: u32,
    control_hz: u32,
}
impl Default for RawRates {
    fn default() -> Self {
        RawRates { physics_hz: 50, control_hz: 10 }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawMonitor {
    visit_radius: f64,
    timeseries_period: String,
    visits: VisitCounting,
}
impl Default for RawMonitor {
    fn default() -> Self {
        RawMonitor { visit_radius: 0.5, timeseries_period: "180s".into(), visits: VisitCounting::Goal }
    }
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSensors {
    #[serde(default)]
    laser: Option<RawRange>,
    #[serde(default)]
    depth: Option<RawRange>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RawRange {
    beams: Option<u32>,
    fov_deg: Option<f64>,
    range: Option<f64>,
    noise_std: Option<f64>,
    rate_hz: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawOdometry {
    linear_noise: f64,
    angular_noise: f64,
}
impl Default for RawOdometry {
    fn default() -> Self {
        RawOdometry { linear_noise: 0.01, angular_noise: 0.02 }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: String,
    urdf: String,
    max_velocity: f64,
    max_acceleration: f64,
    mass: Option<f64>,
    #[serde(default = "default_sensor")]
    sensor: SensorKind,
    start_vertex: Option<u32>,
    start: Option<[f64; 2]>,
    #[serde(default)]
    start_heading_deg: f64,
}
fn default_sensor() -> SensorKind {
    SensorKind::Laser
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    name: String,
    size: [f64; 2],
    open: [f64; 2],
    closed: [f64; 2],
    #[serde(default)]
    initially_closed: bool,
    #[serde(default)]
    toggle_at: Vec<String>,
    #[serde(default = "default_move_time")]
    move_time: String,
}
fn default_move_time() -> String {
    "3s".into()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawPeople {
    count: u32,
    speed: f64,
    radius: f64,
    walk: String,
    rest: String,
}
impl Default for RawPeople {
    fn default() -> Self {
        RawPeople { count: 0, speed: 0.7, radius: 0.25, walk: "60s".into(), rest: "120s".into() }
    }
}

/// Load and validate a scenario file from disk.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    load_from(&FsSource, path)
}

/// Load and validate a scenario through a [`FileSource`].
pub fn load_from(source: &dyn FileSource, path: &Path) -> Result<Scenario, ScenarioError> {
    let file = path.to_path_buf();
    let e0 = |message: String| ScenarioError { file: file.clone(), line: 0, field: None, message };
    let bytes = source.read(path).map_err(|e| e0(format!("cannot read scenario: {e}")))?;
    let text = String::from_utf8(bytes).map_err(|_| e0("scenario file is not UTF-8 text".into()))?;
    parse(source, &text, path)
}

/// Parse and validate scenario text; files it names are read through `source`, relative to `path`.
pub fn parse(source: &dyn FileSource, text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    let raw: RawScenario = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| text[..s.start.min(text.len())].lines().count().max(1));
        ScenarioError { file: path.to_path_buf(), line, field: None, message: e.message().trim().to_string() }
    })?;
    Validator { file: path, text }.build(source, raw)
}

struct Validator<'a> {
    file: &'a Path,
    text: &'a str,
}

impl Validator<'_> {
    fn err(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        let line = locate_field(self.text, field);
        ScenarioError {
            file: self.file.to_path_buf(),
            line,
            field: Some(field.to_string()),
            message: message.into(),
        }
    }

    fn duration(&self, field: &str, text: &str) -> Result<SimDuration, ScenarioError> {
        parse_duration(text).map_err(|m| self.err(field, m))
    }

    fn positive(&self, field: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be a positive number, found {v}")))
        }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be a non-negative number, found {v}")))
        }
    }

    fn rate(&self, field: &str, hz: u32) -> Result<u32, ScenarioError> {
        if hz == 0 || 1_000_000 % hz != 0 {
            return Err(self.err(
                field,
                format!("must be a positive rate dividing 1000000 (sim time is in microseconds), found {hz}"),
            ));
        }
        Ok(hz)
    }

    fn range_sensor(
        &self,
        field: &str,
        raw: Option<RawRange>,
        default: RangeSensorSpec,
    ) -> Result<RangeSensorSpec, ScenarioError> {
        let Some(r) = raw else { return Ok(default) };
        let beams = r.beams.unwrap_or(default.beams);
        // 1024 = the most ranges one laser-scan sample on the bus carries
        if beams == 0 || beams > 1024 {
            return Err(self.err(&format!("{field}.beams"), format!("must be in 1..=1024, found {beams}")));
        }
        let fov_deg = r.fov_deg.unwrap_or(default.fov.to_degrees());
        if !(fov_deg > 0.0 && fov_deg <= 360.0) {
            return Err(
                self.err(&format!("{field}.fov_deg"), format!("must be in (0, 360], found {fov_deg}"))
            );
        }
        Ok(RangeSensorSpec {
            beams,
            fov: fov_deg.to_radians(),
            range: self.positive(&format!("{field}.range"), r.range.unwrap_or(default.range))?,
            noise_std: self
                .non_negative(&format!("{field}.noise_std"), r.noise_std.unwrap_or(default.noise_std))?,
            rate_hz: self.rate(&format!("{field}.rate_hz"), r.rate_hz.unwrap_or(default.rate_hz))?,
        })
    }

    fn point_on_map(&self, field: &str, p: [f64; 2], map: &OccupancyMap) -> Result<(), ScenarioError> {
        if !p.iter().all(|v| v.is_finite()) || map.cell_at(p[0], p[1]).is_none() {
            let [w, h] = map.size_m();
            return Err(
                self.err(field, format!("({}, {}) is outside the map ({w:.2} x {h:.2} m)", p[0], p[1]))
            );
        }
        Ok(())
    }

    fn build(&self, source: &dyn FileSource, raw: RawScenario) -> Result<Scenario, ScenarioError> {
        if raw.name.trim().is_empty() {
            return Err(self.err("name", "must not be empty"));
        }
        let duration = self.duration("duration", &raw.duration)?;
        if duration == SimDuration::ZERO {
            return Err(self.err("duration", "must be longer than 0"));
        }
        let physics_hz = self.rate("rates.physics_hz", raw.rates.physics_hz)?;
        let control_hz = self.rate("rates.control_hz", raw.rates.control_hz)?;
        if control_hz > physics_hz || physics_hz % control_hz != 0 {
            return Err(self.err(
                "rates.control_hz",
                format!("must divide the physics rate {physics_hz} Hz (control ticks fall on physics ticks), found {control_hz}"),
            ));
        }
        let rates = Rates { physics_hz, control_hz };

        let map_file = resolve(self.file, &raw.map);
        let map = map::load_from(source, &map_file).map_err(|e| self.referenced("map", e))?;
        let graph_file = resolve(self.file, &raw.graph);
        let graph = read_graph(source, &graph_file).map_err(|e| self.referenced("graph", e))?;
        self.check_graph_against_map(&graph, &graph_file, &map)?;

        let monitor = MonitorSpec {
            visit_radius: self.positive("monitor.visit_radius", raw.monitor.visit_radius)?,
            timeseries_period: self.duration("monitor.timeseries_period", &raw.monitor.timeseries_period)?,
            visits: raw.monitor.visits,
        };
        if monitor.timeseries_period == SimDuration::ZERO {
            return Err(self.err("monitor.timeseries_period", "must be longer than 0"));
        }
        let laser_default = RangeSensorSpec {
            beams: 360,
            fov: 270f64.to_radians(),
            range: 10.0,
            noise_std: 0.01,
            rate_hz: 10,
        };
        let depth_default =
            RangeSensorSpec { beams: 64, fov: 58f64.to_radians(), range: 3.5, noise_std: 0.01, rate_hz: 10 };
        let laser = self.range_sensor("sensors.laser", raw.sensors.laser, laser_default)?;
        let depth = self.range_sensor("sensors.depth", raw.sensors.depth, depth_default)?;
        for (f, hz) in [("sensors.laser.rate_hz", laser.rate_hz), ("sensors.depth.rate_hz", depth.rate_hz)] {
            if hz > physics_hz || physics_hz % hz != 0 {
                return Err(self.err(f, format!("must divide the physics rate {physics_hz} Hz, found {hz}")));
            }
        }
        let odometry = OdometrySpec {
            linear_noise: self.non_negative("odometry.linear_noise", raw.odometry.linear_noise)?,
            angular_noise: self.non_negative("odometry.angular_noise", raw.odometry.angular_noise)?,
        };

        if raw.robots.is_empty() {
            return Err(self.err("robots", "the scenario needs at least one [[robots]] entry"));
        }
        let mut robots = Vec::with_capacity(raw.robots.len());
        for (i, r) in raw.robots.iter().enumerate() {
            robots.push(self.robot(source, i, r, &map, &graph)?);
            if let Some(j) = robots[..i].iter().position(|o: &RobotSpec| o.name == r.name) {
                return Err(self.err(
                    &format!("robots[{i}].name"),
                    format!("'{}' is also the name of robots[{j}]", r.name),
                ));
            }
        }
        let walls = raw
            .walls
            .iter()
            .enumerate()
            .map(|(i, w)| self.wall(i, w, &map))
            .collect::<Result<Vec<_>, _>>()?;
        let people = PeopleSpec {
            count: raw.people.count,
            speed: self.positive("people.speed", raw.people.speed)?,
            radius: self.positive("people.radius", raw.people.radius)?,
            walk: self.duration("people.walk", &raw.people.walk)?,
            rest: self.duration("people.rest", &raw.people.rest)?,
        };
        if people.count > 1000 {
            return Err(self.err("people.count", format!("at most 1000 people, found {}", people.count)));
        }
        if people.count > 0 && people.walk == SimDuration::ZERO {
            return Err(self.err("people.walk", "must be longer than 0 when people.count > 0"));
        }
        if let Some(f) = &raw.faults {
            f.validate().map_err(|e| self.err(e.field.as_deref().unwrap_or("faults"), e.message))?;
        }
        Ok(Scenario {
            name: raw.name,
            description: raw.description,
            file: self.file.to_path_buf(),
            duration,
            seed: raw.seed,
            map,
            graph,
            graph_file,
            rates,
            monitor,
            laser,
            depth,
            odometry,
            robots,
            walls,
            people,
            faults: raw.faults,
            method_settings: self.method_settings(&raw.methods)?,
            text: self.text.to_string(),
        })
    }

    fn method_settings(
        &self,
        tables: &std::collections::BTreeMap<String, std::collections::BTreeMap<String, toml::Value>>,
    ) -> Result<Vec<MethodSetting>, ScenarioError> {
        let mut settings = Vec::new();
        for (section, keys) in tables {
            for (key, value) in keys {
                let field = format!("methods.{section}.{key}");
                let value = match value {
                    toml::Value::String(s) => s.clone(),
                    toml::Value::Integer(i) => i.to_string(),
                    toml::Value::Float(f) => f.to_string(),
                    toml::Value::Boolean(b) => b.to_string(),
                    _ => return Err(self.err(&field, "must be a number, true/false or a string")),
                };
                settings.push(MethodSetting {
                    name: format!("{section}.{key}"),
                    value,
                    line: locate_field(self.text, &field),
                });
            }
        }
        Ok(settings)
    }

    /// Wrap an error found in a referenced file with the scenario field that named it.
    fn referenced(&self, field: &str, mut e: ScenarioError) -> ScenarioError {
        e.message = format!("{} (named by {} field '{field}')", e.message, self.file.display());
        e
    }

    fn check_graph_against_map(
        &self,
        g: &PatrolGraph,
        file: &Path,
        map: &OccupancyMap,
    ) -> Result<(), ScenarioError> {
        let e = |message: String| ScenarioError { file: file.to_path_buf(), line: 1, field: None, message };
        if g.width_px != map.width || g.height_px != map.height {
            return Err(e(format!(
                "graph header says the image is {} x {} px but the map image {} is {} x {} px",
                g.width_px,
                g.height_px,
                map.image_file.display(),
                map.width,
                map.height
            )));
        }
        if (g.resolution - map.resolution).abs() > 1e-9 {
            return Err(e(format!(
                "graph resolution {} differs from the map resolution {}",
                g.resolution, map.resolution
            )));
        }
        for v in &g.vertices {
            let [x, y] = v.position_m;
            let at = |message: String| ScenarioError {
                file: file.to_path_buf(),
                line: v.line,
                field: None,
                message: format!(
                    "vertex {} at ({}, {}) px = ({x:.3}, {y:.3}) m {message}",
                    v.id, v.x_px, v.y_px
                ),
            };
            if map.cell_at(x, y).is_none() {
                let [w, h] = map.size_m();
                let [ox, oy] = map.origin;
                return Err(at(format!(
                    "lies outside the map {} (x {ox:.3} .. {:.3} m, y {oy:.3} .. {:.3} m)",
                    map.yaml_file.display(),
                    ox + w,
                    oy + h
                )));
            }
            if map.blocked_at(x, y) {
                return Err(at("lies on a wall of the map".into()));
            }
        }
        Ok(())
    }

    fn robot(
        &self,
        source: &dyn FileSource,
        i: usize,
        r: &RawRobot,
        map: &OccupancyMap,
        graph: &PatrolGraph,
    ) -> Result<RobotSpec, ScenarioError> {
        let f = |name: &str| format!("robots[{i}].{name}");
        if r.name.trim().is_empty() {
            return Err(self.err(&f("name"), "must not be empty"));
        }
        let urdf = resolve(self.file, &r.urdf);
        let description = robot::load_from(source, &urdf).map_err(|e| self.referenced(&f("urdf"), e))?;
        let max_velocity = self.positive(&f("max_velocity"), r.max_velocity)?;
        let max_acceleration = self.positive(&f("max_acceleration"), r.max_acceleration)?;
        let mass = self.positive(&f("mass"), r.mass.unwrap_or(description.mass_kg))?;
        let (start, start_vertex) = match (r.start_vertex, r.start) {
            (Some(_), Some(_)) => {
                return Err(self.err(&f("start"), "give either start_vertex or start, not both"));
            }
            (None, None) => (None, None),
            (Some(v), None) => {
                let vertex = graph.vertices.get(v as usize).ok_or_else(|| {
                    self.err(
                        &f("start_vertex"),
                        format!("unknown vertex {v}: the graph has vertices 0..{}", graph.vertex_count() - 1),
                    )
                })?;
                (Some(vertex.position_m), Some(v))
            }
            (None, Some(p)) => {
                self.point_on_map(&f("start"), p, map)?;
                if map.blocked_at(p[0], p[1]) {
                    return Err(
                        self.err(&f("start"), format!("({}, {}) lies on a wall of the map", p[0], p[1]))
                    );
                }
                (Some(p), None)
            }
        };
        if !r.start_heading_deg.is_finite() {
            return Err(self.err(&f("start_heading_deg"), "must be a finite number"));
        }
        Ok(RobotSpec {
            name: r.name.clone(),
            description,
            capabilities: Capabilities { max_velocity, max_acceleration, mass },
            sensor: r.sensor,
            start,
            start_heading: r.start_heading_deg.to_radians(),
            start_vertex,
        })
    }

    fn wall(&self, i: usize, w: &RawWall, map: &OccupancyMap) -> Result<MovingWallSpec, ScenarioError> {
        let f = |name: &str| format!("walls[{i}].{name}");
        for (k, v) in w.size.iter().enumerate() {
            self.positive(&format!("{}[{k}]", f("size")), *v)?;
        }
        self.point_on_map(&f("open"), w.open, map)?;
        self.point_on_map(&f("closed"), w.closed, map)?;
        let mut toggle_at = Vec::with_capacity(w.toggle_at.len());
        for (k, t) in w.toggle_at.iter().enumerate() {
            let d = self.duration(&format!("{}[{k}]", f("toggle_at")), t)?;
            if toggle_at.last().is_some_and(|p| *p >= d) {
                return Err(self.err(&f("toggle_at"), "times must be strictly increasing"));
            }
            toggle_at.push(d);
        }
        let move_time = self.duration(&f("move_time"), &w.move_time)?;
        if toggle_at.windows(2).any(|p| p[1].micros() - p[0].micros() < move_time.micros()) {
            return Err(
                self.err(&f("toggle_at"), format!("toggles must be at least move_time ({move_time}) apart"))
            );
        }
        Ok(MovingWallSpec {
            name: w.name.clone(),
            size: w.size,
            open: w.open,
            closed: w.closed,
            initially_closed: w.initially_closed,
            toggle_at,
            move_time,
        })
    }
}

/// Best-effort 1-based line of a field path such as `duration`, `sensors.laser.beams` or
/// `robots[2].max_velocity` (the i-th `[[robots]]` table); 0 when not found.
pub(crate) fn locate_field(text: &str, field: &str) -> usize {
    let strip = |s: &str| s.split('[').next().unwrap_or(s).to_string();
    let index_of = |s: &str| {
        s.split_once('[').and_then(|(_, r)| r.trim_end_matches(']').split(']').next()?.parse::<usize>().ok())
    };
    let parts: Vec<&str> = field.split('.').collect();
    let key = strip(parts[parts.len() - 1]);
    let lines: Vec<&str> = text.lines().collect();
    let is_key =
        |l: &str| l.trim_start().strip_prefix(key.as_str()).is_some_and(|r| r.trim_start().starts_with('='));
    let (start, header) = if parts.len() == 1 {
        (0, None)
    } else {
        let table = parts[..parts.len() - 1].iter().map(|p| strip(p)).collect::<Vec<_>>().join(".");
        let found = match index_of(parts[parts.len() - 2]) {
            Some(i) => lines
                .iter()
                .enumerate()
                .filter(|(_, l)| l.trim() == format!("[[{table}]]"))
                .nth(i)
                .map(|(n, _)| n),
            None => lines.iter().position(|l| l.trim() == format!("[{table}]")),
        };
        match found {
            Some(n) => (n + 1, Some(n)),
            None => return 0,
        }
    };
    for (n, l) in lines.iter().enumerate().skip(start) {
        if l.trim_start().starts_with('[') {
            break;
        }
        if is_key(l) {
            return n + 1;
        }
    }
    header.map_or(0, |h| h + 1)
}

fn read_graph(source: &dyn FileSource, path: &Path) -> Result<PatrolGraph, ScenarioError> {
    let e = |message: String| ScenarioError { file: path.to_path_buf(), line: 0, field: None, message };
    let bytes = source.read(path).map_err(|err| e(format!("cannot read patrol graph: {err}")))?;
    let text = String::from_utf8(bytes).map_err(|_| e("patrol graph is not UTF-8 text".into()))?;
    graph::parse(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embedded;

    fn grid_text() -> String {
        String::from_utf8(embedded::find("grid-test").unwrap().files[0].bytes.to_vec()).unwrap()
    }

    fn parse_grid(text: &str) -> Result<Scenario, ScenarioError> {
        let src = embedded::find("grid-test").unwrap();
        parse(src, text, Path::new("scenarios/grid-test.toml"))
    }

    #[test]
    fn embedded_scenarios_load() {
        let c = embedded::find("cumberland").unwrap().load().unwrap();
        assert_eq!(c.graph.vertex_count(), 40);
        assert_eq!(c.robots.len(), 6);
        assert_eq!(c.duration, SimDuration::from_secs(1800));
        let v: Vec<f64> = c.robots.iter().map(|r| r.capabilities.max_velocity).collect();
        assert_eq!(v, [0.4, 0.15, 0.4, 0.1, 0.4, 0.15]);
        let m: Vec<f64> = c.robots.iter().map(|r| r.capabilities.mass).collect();
        assert_eq!(m, [0.10, 0.01, 0.01, 0.20, 0.10, 0.01]);
        assert!(c.robots.iter().all(|r| (r.description.radius_m - 0.178).abs() < 1e-9));
        assert_eq!(c.walls.len(), 3);
        let g = embedded::find("grid-test").unwrap().load().unwrap();
        assert_eq!(g.graph.vertex_count(), 25);
        assert_eq!(g.robots[1].sensor, SensorKind::Depth);
        assert_eq!(g.robots[1].start, Some(g.graph.vertices[24].position_m));
        assert_eq!(g.monitor.visits, VisitCounting::Goal);
    }

    #[test]
    fn field_errors_point_at_the_right_table() {
        let e = parse_grid(&grid_text().replace("start_vertex = 24", "start_vertex = 99")).unwrap_err();
        let line = grid_text().lines().position(|l| l.contains("start_vertex = 24")).unwrap() + 1;
        assert_eq!(e.line, line, "{e}");
        let e = parse_grid(&grid_text().replace("speed = 0.7", "speed = -0.7")).unwrap_err();
        let line = grid_text().lines().position(|l| l.contains("speed = 0.7")).unwrap() + 1;
        assert_eq!((e.line, e.field.as_deref()), (line, Some("people.speed")), "{e}");
    }

    #[test]
    fn written_scenario_loads_from_disk() {
        let dir = std::env::temp_dir().join(format!("scenario-embedded-{}", std::process::id()));
        let toml = embedded::find("grid-test").unwrap().write_to(&dir).unwrap();
        let s = load(&toml).unwrap();
        assert_eq!(s.robots.len(), 2);
        assert!(dir.join("maps/SOURCES.md").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A table of malformed scenarios: each must give an error naming the file and the field or
    /// line, never a panic.
    #[test]
    fn malformed_scenarios_name_file_and_field() {
        let base = grid_text();
        let cases: Vec<(String, &str, &str)> = vec![
            (base.replace("duration = \"5m\"", "duration = \"five\""), "grid-test.toml", "duration"),
            (
                base.replace("max_velocity = 0.4", "max_velocity = -1"),
                "grid-test.toml",
                "robots[0].max_velocity",
            ),
            (base.replace("start_vertex = 24", "start_vertex = 99"), "grid-test.toml", "unknown vertex 99"),
            (base.replace("grid.graph", "missing.graph"), "missing.graph", "cannot read"),
            (base.replace("robot_1.urdf", "robot_9.urdf"), "robot_9.urdf", "cannot read"),
            (base.replace("map = ", "mapp = "), "grid-test.toml", "mapp"),
            (base.replace("[[walls]]", "[[walls]]\nbogus = 1"), "grid-test.toml", "bogus"),
            (
                base.replace("toggle_at = [\"60s\", \"180s\"]", "toggle_at = [\"180s\", \"60s\"]"),
                "grid-test.toml",
                "walls[0].toggle_at",
            ),
            (
                base.replace("closed = [7.2, 10.05]", "closed = [700.0, 10.05]"),
                "grid-test.toml",
                "walls[0].closed",
            ),
            (base.replace("seed = 7", "seed = \"x\""), "grid-test.toml", "grid-test.toml:6: invalid type"),
            (base.clone() + "\n[rates]\nphysics_hz = 7\n", "grid-test.toml", "rates.physics_hz"),
            (
                base.clone() + "\n[faults]\nrules = [{ duplicate = 3.0 }]\n",
                "grid-test.toml",
                "faults.rules[0]",
            ),
            (base.replace("start_vertex = 0", "start = [0.01, 0.01]"), "grid-test.toml", "robots[0].start"),
        ];
        for (text, file, needle) in cases {
            let e = parse_grid(&text).expect_err(needle).to_string();
            eprintln!("{e}");
            assert!(e.contains(file) && e.contains(needle), "expected '{file}' and '{needle}' in: {e}");
        }
    }
}
