//! A tiny kinematic world for driving [`agents::core::AgentCore`] tick by tick without
//! processes: an occupancy map built in code, a disc robot with unicycle kinematics that does
//! not enter walls, a ray-cast laser, and a scripted strategy that records what the core tells
//! it.

#![allow(dead_code)] // each test binary uses a part

use std::cell::RefCell;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::Instant;

use agents::core::{AgentCore, Brain, CoreConfig, TickInput, TickOutput};
use agents::gridpath::GridPlanner;
use agents::nav::{Command, Limits, Pose, ScanView};
use allocation::graph::{CsrGraph, EdgeSpec, metres_to_cost};
use allocation::message::{ArcObservation, Position};
use allocation::paths::PairTable;
use allocation::{Message, Outbox, Strategy};
use glam::DVec2;
use scenario::map::{Cell, OccupancyMap};
use scenario::time::SimTime;

pub const RES: f64 = 0.05;
pub const DT: f64 = 0.1;

/// A map of `w` x `h` metres, free inside a one-cell wall around the border.
pub fn open_map(w: f64, h: f64) -> OccupancyMap {
    let (cw, ch) = ((w / RES).round() as u32, (h / RES).round() as u32);
    let mut cells = vec![Cell::Free; (cw * ch) as usize];
    for r in 0..ch {
        for c in 0..cw {
            if r == 0 || c == 0 || r == ch - 1 || c == cw - 1 {
                cells[(r * cw + c) as usize] = Cell::Occupied;
            }
        }
    }
    OccupancyMap {
        width: cw,
        height: ch,
        resolution: RES,
        origin: [0.0, 0.0],
        cells,
        yaml_file: PathBuf::from("test.yaml"),
        image_file: PathBuf::from("test.pgm"),
    }
}

/// Fill the rectangle [x0, x1] x [y0, y1] (metres) with wall.
pub fn wall(map: &mut OccupancyMap, x0: f64, y0: f64, x1: f64, y1: f64) {
    for r in 0..map.height {
        for c in 0..map.width {
            let (x, y) = ((c as f64 + 0.5) * RES, (r as f64 + 0.5) * RES);
            if x >= x0 && x <= x1 && y >= y0 && y <= y1 {
                map.cells[(r * map.width + c) as usize] = Cell::Occupied;
            }
        }
    }
}

/// A patrol graph over `positions` with the given undirected edges, costs their straight length.
pub fn graph(positions: &[[f64; 2]], edges: &[(u32, u32)]) -> CsrGraph {
    let specs: Vec<EdgeSpec> = edges
        .iter()
        .map(|&(a, b)| {
            let (p, q) = (positions[a as usize], positions[b as usize]);
            let c = metres_to_cost(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt());
            EdgeSpec { a, b, cost_ab: c, cost_ba: c }
        })
        .collect();
    CsrGraph::from_edges(positions.to_vec(), &specs).expect("test graph")
}

pub fn limits() -> Limits {
    Limits { max_velocity: 0.4, max_acceleration: 1.0, max_turn_rate: 2.0, radius: 0.2 }
}

/// What the scripted strategy was told, in order.
#[derive(Debug, Default)]
pub struct Log {
    pub positions: Vec<(SimTime, Position)>,
    pub interferences: Vec<SimTime>,
    pub interrupted: Vec<SimTime>,
    pub arrived: Vec<(SimTime, u32)>,
    pub observed: Vec<ArcObservation>,
}

/// A strategy that drives to a fixed list of goals in turn, records every call, gives its goal up
/// when interrupted (unless `silent_on_interrupt`: then it says nothing) and keeps it on
/// interference (as SAUDE does; with `drop_on_interference` it drops it for 3 s and takes it up
/// again, as the baselines do).
pub struct Scripted {
    pub silent_on_interrupt: bool,
    pub drop_on_interference: bool,
    paused_until: Option<SimTime>,
    at: u32,
    goals: VecDeque<u32>,
    goal: Option<u32>,
    pairs: PairTable,
    now: SimTime,
    pub log: Rc<RefCell<Log>>,
}

impl Scripted {
    pub fn new(graph: &CsrGraph, start: u32, goals: &[u32]) -> (Self, Rc<RefCell<Log>>) {
        let log = Rc::new(RefCell::new(Log::default()));
        let s = Scripted {
            silent_on_interrupt: false,
            drop_on_interference: false,
            paused_until: None,
            at: start,
            goals: goals.iter().copied().collect(),
            goal: None,
            pairs: PairTable::full(graph),
            now: SimTime::ZERO,
            log: log.clone(),
        };
        (s, log)
    }
}

impl Strategy for Scripted {
    fn start(&mut self, _now: SimTime, out: &mut Outbox) {
        self.goal = self.goals.pop_front();
        out.go(self.goal);
    }
    fn on_message(&mut self, _now: SimTime, _msg: &Message, _out: &mut Outbox) {}
    fn on_tick(&mut self, now: SimTime, out: &mut Outbox) {
        self.now = now;
        if self.paused_until.is_some_and(|t| t <= now) {
            self.paused_until = None;
            out.go(self.goal);
        }
    }
    fn on_arrived(&mut self, now: SimTime, vertex: u32, out: &mut Outbox) {
        self.log.borrow_mut().arrived.push((now, vertex));
        self.goal = self.goals.pop_front();
        out.go(self.goal);
    }
    fn on_arc_observed(&mut self, arc: ArcObservation) {
        self.log.borrow_mut().observed.push(arc);
    }
    fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
        self.log.borrow_mut().positions.push((self.now, pos));
    }
    fn on_interrupted(&mut self, now: SimTime, out: &mut Outbox) {
        self.log.borrow_mut().interrupted.push(now);
        if !self.silent_on_interrupt {
            self.goal = None;
            out.go(None);
        }
    }
    fn on_interference(&mut self, now: SimTime, out: &mut Outbox) {
        self.log.borrow_mut().interferences.push(now);
        if self.drop_on_interference {
            self.paused_until = Some(now + scenario::time::SimDuration::from_secs(3));
            out.go(None);
        }
    }
    fn goal(&self) -> Option<u32> {
        self.goal
    }
    fn path_next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }
    fn position(&self) -> u32 {
        self.at
    }
    fn name(&self) -> &'static str {
        "scripted"
    }
}

/// A core for agent `agent` on `map` (the static map it plans on) with `strategy`.
pub fn new_core(agent: u32, map: &OccupancyMap, graph: CsrGraph, strategy: Box<dyn Strategy>) -> AgentCore {
    new_core_with(agent, map, graph, strategy, |_| {})
}

/// [`new_core`] with the configuration changed by `tune`.
pub fn new_core_with(
    agent: u32,
    map: &OccupancyMap,
    graph: CsrGraph,
    strategy: Box<dyn Strategy>,
    tune: impl FnOnce(&mut CoreConfig),
) -> AgentCore {
    let limits = limits();
    let brain =
        Brain { strategy, graph, limits, planner: GridPlanner::new(map, limits.radius, 0.05), router: None };
    let mut cfg = CoreConfig::new(agent, DT);
    tune(&mut cfg);
    AgentCore::new(brain, cfg)
}

/// The robot in the test world: unicycle kinematics, stopped by walls of `world` (which may
/// hold walls the agent's static map does not), a 270-degree laser.
pub struct Body {
    pub pose: Pose,
    pub world: OccupancyMap,
    pub radius: f64,
    ranges: Vec<f32>,
}

pub const BEAMS: usize = 271;
pub const RANGE_MAX: f32 = 8.0;

impl Body {
    pub fn new(world: OccupancyMap, at: [f64; 2], heading: f64) -> Self {
        Body {
            pose: Pose { position: DVec2::new(at[0], at[1]), heading },
            world,
            radius: limits().radius,
            ranges: vec![RANGE_MAX; BEAMS],
        }
    }

    /// Integrate one command over `DT`; a step into a wall or another robot (at `others`)
    /// slides along it (the part of the step along x or y that stays free is taken), like a ball
    /// in the physics world.
    pub fn advance(&mut self, c: Command, others: &[(u32, DVec2)]) {
        let heading = agents::nav::wrap_angle(self.pose.heading + c.turn_rate * DT);
        let step = DVec2::new(heading.cos(), heading.sin()) * c.velocity * DT;
        self.pose.heading = heading;
        let p0 = self.pose.position;
        let free = |p: DVec2| {
            self.world.disc_is_free(p.x, p.y, self.radius)
                && others.iter().all(|&(_, o)| (p - o).length() >= 2.0 * self.radius)
        };
        for p in [p0 + step, p0 + DVec2::new(step.x, 0.0), p0 + DVec2::new(0.0, step.y)] {
            if free(p) {
                self.pose.position = p;
                return;
            }
        }
    }

    /// The laser: walls of the world and the other robots' discs (at `others`).
    fn cast(&mut self, others: &[(u32, DVec2)]) {
        let inc = 270f64.to_radians() / (BEAMS - 1) as f64;
        let p = self.pose.position;
        for (i, r) in self.ranges.iter_mut().enumerate() {
            let a = self.pose.heading - 135f64.to_radians() + i as f64 * inc;
            let d = DVec2::new(a.cos(), a.sin());
            let mut t = 0.0;
            *r = RANGE_MAX;
            while t < RANGE_MAX as f64 {
                let q = p + d * t;
                if self.world.blocked_at(q.x, q.y) {
                    *r = t as f32;
                    break;
                }
                t += RES / 2.0;
            }
            for &(_, o) in others {
                // ray-disc intersection
                let m = p - o;
                let b = m.dot(d);
                let c = m.length_squared() - self.radius * self.radius;
                let disc = b * b - c;
                if disc >= 0.0 {
                    let hit = -b - disc.sqrt();
                    if hit > 0.0 && hit < *r as f64 {
                        *r = hit as f32;
                    }
                }
            }
        }
    }

    /// One control tick of `core` at `now` with the other robots at `others`; the robot then
    /// moves by the command.
    pub fn tick(
        &mut self,
        core: &mut AgentCore,
        now: SimTime,
        others: &[(u32, DVec2)],
        out: &mut TickOutput,
    ) {
        self.cast(others);
        let scan = ScanView {
            ranges: &self.ranges,
            angle_min: -135f32.to_radians(),
            angle_increment: 270f32.to_radians() / (BEAMS - 1) as f32,
            range_max: RANGE_MAX,
        };
        let input =
            TickInput { now, wall: Instant::now(), pose: self.pose, others, scan: Some(scan), messages: &[] };
        core.tick(&input, out);
        self.advance(out.command, others);
    }
}

/// Sim time of tick `k`.
pub fn at_tick(k: u64) -> SimTime {
    SimTime((k as f64 * DT * 1e6).round() as u64)
}
