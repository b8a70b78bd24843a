//! A scripted driver for tests, benchmarks and the binary's `--scripted` mode: each robot walks
//! the patrol graph along clear straight arcs, picking the next neighbour at random (seeded).
//! It is a deterministic source of velocity commands, not an allocation method.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::sightlines::straight_arcs;
use crate::world::{VelocityCommand, World};

/// Arrival distance at a vertex (m).
const ARRIVED: f64 = 0.25;
/// Give up on a goal after this long without arriving (s).
const PATIENCE_S: f64 = 60.0;

/// Per-robot graph walker.
pub struct ScriptedDriver {
    arcs: Vec<Vec<u32>>,
    goals: Vec<u32>,
    previous: Vec<u32>,
    since: Vec<f64>,
    rng: ChaCha8Rng,
}

impl ScriptedDriver {
    /// A driver for every robot of `world`, walking `graph` (the scenario's patrol graph).
    pub fn new(world: &World, graph: &scenario::graph::PatrolGraph, seed: u64) -> ScriptedDriver {
        let radius = world.robots().iter().map(|r| r.radius).fold(0.0, f64::max);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0x5343_5249_5054); // "SCRIPT"
        let n = world.robots().len();
        ScriptedDriver {
            arcs: straight_arcs(graph, world.map(), radius),
            goals: vec![u32::MAX; n],
            previous: vec![u32::MAX; n],
            since: vec![0.0; n],
            rng,
        }
    }

    /// Commands for every robot at the world's current state.
    pub fn commands(&mut self, world: &World, out: &mut Vec<VelocityCommand>) {
        let v = world.vertices();
        let dt = world.dt().as_secs_f64();
        out.clear();
        for i in 0..world.robots().len() {
            let pose = world.robot_pose(i);
            if self.goals[i] == u32::MAX {
                self.goals[i] = nearest(v, [pose.x, pose.y]);
            }
            let g = v[self.goals[i] as usize];
            let (dx, dy) = (g[0] - pose.x, g[1] - pose.y);
            let dist = (dx * dx + dy * dy).sqrt();
            self.since[i] += dt;
            if dist < ARRIVED || self.since[i] > PATIENCE_S {
                let here = self.goals[i];
                let arrived = dist < ARRIVED;
                let options = self.arcs.get(here as usize).map_or(&[][..], |a| a.as_slice());
                let next = if !arrived && self.previous[i] != u32::MAX {
                    self.previous[i] // stuck: go back where we came from
                } else if options.is_empty() {
                    here
                } else {
                    let fresh: Vec<u32> =
                        options.iter().copied().filter(|o| *o != self.previous[i]).collect();
                    let pick = if fresh.is_empty() { options } else { &fresh[..] };
                    pick[self.rng.random_range(0..pick.len())]
                };
                self.previous[i] = here;
                self.goals[i] = next;
                self.since[i] = 0.0;
            }
            let g = v[self.goals[i] as usize];
            let (dx, dy) = (g[0] - pose.x, g[1] - pose.y);
            let err = wrap_pi(dy.atan2(dx) - pose.theta);
            let max_v = world.robots()[i].max_velocity;
            let linear = if err.abs() > 0.6 { 0.0 } else { max_v * err.cos() };
            let angular = (2.5 * err).clamp(-2.0, 2.0);
            out.push(VelocityCommand { linear, angular, goal: Some(self.goals[i]), interferences: 0 });
        }
    }
}

fn nearest(v: &[[f64; 2]], p: [f64; 2]) -> u32 {
    let d = |q: &[f64; 2]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
    (0..v.len()).min_by(|a, b| d(&v[*a]).total_cmp(&d(&v[*b]))).unwrap_or(0) as u32
}

fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

/// Run a whole scenario in-process with the scripted driver: commands are recomputed at every
/// control tick (and held in between), every due scan is taken, the clock is lockstep with no
/// agents. Returns the finished world (call [`World::write_results`] on it).
pub fn run_in_process(
    scenario: &scenario::spec::Scenario,
    team_size: usize,
    seed: u64,
    duration: Option<scenario::time::SimDuration>,
) -> Result<World, crate::world::WorldError> {
    run_in_process_with(scenario, team_size, seed, duration, crate::world::DEFAULT_SCAN_THREADS)
}

/// [`run_in_process`] taking the scans on `scan_threads` threads (1 or 2).
pub fn run_in_process_with(
    scenario: &scenario::spec::Scenario,
    team_size: usize,
    seed: u64,
    duration: Option<scenario::time::SimDuration>,
    scan_threads: usize,
) -> Result<World, crate::world::WorldError> {
    use crate::clock::{Clock, ClockMode};
    use crate::timing::Phase;
    let mut world = World::new(scenario, team_size, seed)?;
    world
        .set_scan_threads(scan_threads)
        .map_err(|e| crate::world::WorldError(format!("cannot start the scan thread: {e}")))?;
    let mut driver = ScriptedDriver::new(&world, &scenario.graph, seed);
    let mut clock = Clock::new(
        ClockMode::Lockstep,
        scenario.rates.physics_dt(),
        scenario.rates.control_period(),
        std::time::Duration::from_secs(3600),
    );
    let end = scenario::SimTime::ZERO + duration.unwrap_or(scenario.duration);
    let mut commands = Vec::with_capacity(team_size);
    world.timing_mut().start();
    while world.time() < end {
        let control = clock.is_control_tick();
        if control {
            driver.commands(&world, &mut commands);
        }
        world.timing_mut().lap(Phase::Driver);
        world.step_physics(&commands);
        clock.advance();
        world.timing_mut().lap(Phase::Physics);
        world.take_due_scans();
        world.timing_mut().lap(Phase::Sensors);
        world.timing_mut().count_tick(control);
    }
    world.timing_mut().stop();
    Ok(world)
}
