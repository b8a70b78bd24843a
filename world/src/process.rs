//! The world's process loop over the bus: the lockstep / realtime clock protocol with the agent
//! processes.
//!
//! Protocol (agent ids `0..team`; the world is [`bus::wire::WORLD`]):
//! - at every physics tick the scans due at that tick (staggered over the robots) are written
//!   straight into loaned shared memory on `scan/<agent>`;
//! - at every control tick the world publishes [`RobotPoses`] (true poses and twists: the
//!   agents' localisation) and a [`ClockTick`] with `is_control_tick = true`, then wakes every
//!   live agent once;
//! - lockstep: the world waits until every live agent has sent [`TickDone`] with that tick
//!   number (agents wake the world after sending it), then applies the newest
//!   [`VelocityCommand`] of each agent to the following physics ticks; realtime: it paces ticks
//!   by the wall clock and applies commands as they come;
//! - an agent is dropped (its robot stops, leaves the monitor and is taken off the floor) when its
//!   node is gone after it was heard from, or when nothing came from it for the heartbeat
//!   timeout (wall time); dropped agents are still woken at control ticks, and one that
//!   answers again with a live node (the harness restarted it) rejoins;
//! - while it waits, it publishes the same tick again every 200 ms (wall time) and wakes the
//!   missing agents, so an agent that started late or missed a wake-up still gets it: agents
//!   must ignore a tick number they already answered;
//! - at the end the world publishes a final [`ClockTick`] (`is_final = true`), wakes everyone
//!   and writes its result files.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use bus::wire::{
    ALL_AGENTS, ClockTick, MAX_ROBOTS, MAX_SCAN_RANGES, NO_GOAL, RobotPose, RobotPoses, TickDone,
    VelocityCommand as WireCommand, WORLD, agent_bit,
};
use bus::{BusNode, WaitOutcome};
use scenario::spec::Scenario;

use crate::clock::{Clock, ClockMode, Gate};
use crate::world::{VelocityCommand, World};

/// While waiting for agents at a control tick, publish the tick again this often (wall time).
const REPUBLISH_AFTER: Duration = Duration::from_millis(200);
/// A dropped agent is woken at every this many control ticks, in case it was restarted.
const DROPPED_WAKE_EVERY: u64 = 10;
/// How long the world waits for the agents to see its final tick before it exits (wall time).
const FINAL_TICK_GRACE: Duration = Duration::from_secs(3);

/// Options of a bus-driven run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub run_id: u64,
    pub team: usize,
    pub seed: u64,
    pub clock: ClockMode,
    pub duration: Option<scenario::time::SimDuration>,
    /// Wall time without any sign of life after which an agent is dropped.
    pub heartbeat_timeout: Duration,
    /// Also publish every control tick's poses for an observer (the trial recorder), see
    /// [`bus::services::OBSERVER_POSES`].
    pub observer_feed: bool,
}

/// How a bus-driven run ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunOutcome {
    /// SIGINT/SIGTERM stopped the run before its end.
    pub interrupted: bool,
    /// Agents dropped during the run, with the sim time (us) they were dropped at.
    pub dropped: Vec<(u32, u64)>,
    /// Dropped agents that came back (a restarted process), with the sim time (us).
    pub rejoined: Vec<(u32, u64)>,
}

/// Run `scenario` with agent processes over the bus; returns the world (for its results).
pub fn run_with_agents(scenario: &Scenario, opts: &RunOptions) -> Result<(World, RunOutcome), String> {
    if opts.team > MAX_ROBOTS {
        return Err(format!("--agents {}: the bus carries at most {MAX_ROBOTS} robots", opts.team));
    }
    let mut world = World::new(scenario, opts.team, opts.seed).map_err(|e| e.to_string())?;
    let bus = BusNode::open(opts.run_id, WORLD).map_err(err("open the world's bus node"))?;
    let mut clock_pub = bus.publisher::<ClockTick>().map_err(err("clock publisher"))?;
    let mut poses_pub = bus.publisher::<RobotPoses>().map_err(err("poses publisher"))?;
    let mut observer_pub = match opts.observer_feed {
        true => Some(bus.observer_poses_publisher().map_err(err("observer poses publisher"))?),
        false => None,
    };
    let mut scan_pubs = (0..opts.team as u32)
        .map(|a| bus.scan_publisher(a))
        .collect::<Result<Vec<_>, _>>()
        .map_err(err("scan publishers"))?;
    let mut done_sub = bus.subscriber::<TickDone>().map_err(err("tick-done subscriber"))?;
    let mut cmd_sub = bus.subscriber::<WireCommand>().map_err(err("command subscriber"))?;
    let mut waiter = bus.waiter(false).map_err(err("waiter"))?;
    let mut wakers = bus.wakers();

    let mut clock = Clock::new(
        opts.clock,
        scenario.rates.physics_dt(),
        scenario.rates.control_period(),
        opts.heartbeat_timeout,
    );
    let start = Instant::now();
    for a in 0..opts.team as u32 {
        clock.register(a, start);
    }
    let end = scenario::SimTime::ZERO + opts.duration.unwrap_or(scenario.duration);
    let mut commands = vec![VelocityCommand::default(); opts.team];
    let mut heard: BTreeSet<u32> = BTreeSet::new();
    let mut outcome = RunOutcome { interrupted: false, dropped: Vec::new(), rejoined: Vec::new() };
    let mut poses = Box::<RobotPoses>::default();
    let mut last_liveness_check = Instant::now();

    while world.time() < end {
        let now = world.time();
        // scans due at this tick, straight into shared memory
        for (r, publisher) in scan_pubs.iter_mut().enumerate() {
            if world.robots()[r].alive && world.scan_due(r) {
                let mut loan =
                    publisher.loan(agent_bit(r as u32), now, now).map_err(err("loan a scan sample"))?;
                let p = loan.payload_mut();
                let beams = (world.sensor_spec(r).beams as usize).min(MAX_SCAN_RANGES);
                let info = world.scan(r, &mut p.ranges[..beams]);
                p.tick = world.tick();
                p.agent = r as u32;
                p.count = beams as u32;
                p.angle_min = info.angle_min;
                p.angle_increment = info.angle_step;
                p.range_max = info.range_max;
                p.sensor_x = info.pose.x;
                p.sensor_y = info.pose.y;
                p.sensor_theta = info.pose.theta;
                loan.send().map_err(err("send a scan"))?;
            }
        }
        let control = clock.is_control_tick();
        let tick = ClockTick {
            tick: world.tick(),
            sim_time_us: now.micros(),
            is_control_tick: true,
            is_final: false,
        };
        if control {
            fill_poses(&world, &mut poses);
            poses_pub.send(&poses, ALL_AGENTS, now, now).map_err(err("send poses"))?;
            if let Some(observer) = observer_pub.as_mut() {
                observer.send(&poses, 0, now, now).map_err(err("send observer poses"))?;
            }
            clock_pub.send(&tick, ALL_AGENTS, now, now).map_err(err("send clock tick"))?;
            for a in 0..opts.team as u32 {
                if clock.is_live(a) {
                    wakers.wake(&bus, a).map_err(err("wake an agent"))?;
                } else if (world.tick() / clock.ticks_per_control()).is_multiple_of(DROPPED_WAKE_EVERY) {
                    // a dropped agent may have been restarted: let it hear the clock now and
                    // then (notifying a dead process's listener is slow: not every tick)
                    let _ = wakers.wake(&bus, a);
                }
            }
        }
        let mut last_publish = Instant::now();
        // wait until the tick may go on, collecting tick-done and commands meanwhile
        loop {
            let wall = Instant::now();
            while let Some(s) = done_sub.receive().map_err(err("receive tick-done"))? {
                let d = s.payload().payload;
                rejoin_if_restarted(d.agent, &mut clock, &mut world, &mut outcome, opts, wall);
                heard.insert(d.agent);
                clock.tick_done(d.agent, d.tick, wall);
            }
            while let Some(s) = cmd_sub.receive().map_err(err("receive a command"))? {
                let c = s.payload().payload;
                rejoin_if_restarted(c.agent, &mut clock, &mut world, &mut outcome, opts, wall);
                if let Some(slot) = commands.get_mut(c.agent as usize) {
                    let goal = (c.goal != NO_GOAL).then_some(c.goal);
                    *slot = VelocityCommand {
                        linear: c.vx,
                        angular: c.omega,
                        goal,
                        interferences: c.interferences,
                    };
                    heard.insert(c.agent);
                    clock.heard_from(c.agent, wall);
                }
            }
            let gate = clock.gate(wall);
            let waiting = matches!(gate, Gate::WaitForAgents(_));
            // An agent that started late (or missed its wake-up) gets the tick again; agents
            // ignore a tick number they already answered.
            if waiting && wall.duration_since(last_publish) > REPUBLISH_AFTER {
                last_publish = wall;
                poses_pub.send(&poses, ALL_AGENTS, now, now).map_err(err("send poses"))?;
                clock_pub.send(&tick, ALL_AGENTS, now, now).map_err(err("send clock tick"))?;
                for a in clock.missing_agents() {
                    wakers.wake(&bus, a).map_err(err("wake an agent"))?;
                }
            }
            if waiting && wall.duration_since(last_liveness_check) > Duration::from_millis(250) {
                last_liveness_check = wall;
                // an agent we heard from whose node is gone has exited
                loop {
                    let gone = clock
                        .missing_agents()
                        .find(|a| heard.contains(a) && !bus::cleanup::participant_alive(opts.run_id, *a));
                    match gone {
                        Some(a) => clock.exited(a),
                        None => break,
                    }
                }
            }
            for a in clock.take_dropped() {
                world.set_robot_alive(a as usize, false);
                commands[a as usize] = VelocityCommand::default();
                outcome.dropped.push((a, world.time().micros()));
                eprintln!(
                    "world: agent {a} is gone at {}: its robot stops; the run goes on without it",
                    world.time()
                );
                // A dead process's ports slow every publisher that still delivers to them until
                // iceoryx2 cleans its node up: do it now (the harness does too).
                let _ = bus::cleanup::cleanup_dead_nodes(opts.run_id);
            }
            let timeout = match clock.gate(Instant::now()) {
                Gate::Go => break,
                Gate::WaitForAgents(_) => Duration::from_millis(100),
                Gate::WaitUntil(t) => t.saturating_duration_since(Instant::now()),
            };
            match waiter.wait(timeout).map_err(err("wait"))? {
                WaitOutcome::Shutdown => {
                    outcome.interrupted = true;
                    break;
                }
                WaitOutcome::Woken | WaitOutcome::Timeout => {}
            }
        }
        if outcome.interrupted {
            break;
        }
        world.step_physics(&commands);
        clock.advance();
    }
    let now = world.time();
    let tick =
        ClockTick { tick: world.tick(), sim_time_us: now.micros(), is_control_tick: true, is_final: true };
    clock_pub.send(&tick, ALL_AGENTS, now, now).map_err(err("send the final clock tick"))?;
    let mut waiting_for: BTreeSet<u32> = clock.live_agents().collect();
    for &a in &waiting_for {
        let _ = wakers.wake(&bus, a);
    }
    // Stay until every live agent has seen the final tick (it answers with a tick-done): a
    // publisher that goes away takes its undelivered samples with it.
    let deadline = Instant::now() + FINAL_TICK_GRACE;
    while !waiting_for.is_empty() && Instant::now() < deadline && !outcome.interrupted {
        while let Some(s) = done_sub.receive().map_err(err("receive tick-done"))? {
            let d = s.payload().payload;
            if d.tick >= tick.tick {
                waiting_for.remove(&d.agent);
            }
        }
        waiting_for.retain(|&a| bus::cleanup::participant_alive(opts.run_id, a));
        if let WaitOutcome::Shutdown = waiter.wait(Duration::from_millis(50)).map_err(err("wait"))? {
            break;
        }
    }
    Ok((world, outcome))
}

/// A dropped agent whose node is alive again (the harness restarted it) rejoins the clock and
/// its robot moves again. Samples a dead process left in a queue do not count: its node is gone.
fn rejoin_if_restarted(
    agent: u32,
    clock: &mut Clock,
    world: &mut World,
    outcome: &mut RunOutcome,
    opts: &RunOptions,
    wall: Instant,
) {
    if (agent as usize) >= opts.team
        || clock.is_live(agent)
        || !bus::cleanup::participant_alive(opts.run_id, agent)
    {
        return;
    }
    clock.register(agent, wall);
    world.set_robot_alive(agent as usize, true);
    outcome.rejoined.push((agent, world.time().micros()));
    eprintln!("world: agent {agent} is back at {}: its robot moves again", world.time());
}

/// Turn a bus error into a message saying what the world was doing.
fn err(what: &'static str) -> impl Fn(bus::BusError) -> String {
    move |e| format!("{what}: {e}")
}

fn fill_poses(world: &World, poses: &mut RobotPoses) {
    let n = world.robots().len().min(MAX_ROBOTS);
    poses.tick = world.tick();
    poses.count = n as u32;
    for (r, slot) in poses.poses.iter_mut().enumerate().take(n) {
        let p = world.robot_pose(r);
        let (v, w) = world.physics().velocity(world.physics().robots[r]);
        *slot = RobotPose {
            x: p.x,
            y: p.y,
            theta: p.theta,
            vx: v[0],
            vy: v[1],
            omega: w,
            alive: world.robots()[r].alive,
        };
    }
}
