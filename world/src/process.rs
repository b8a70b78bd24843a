//! The world's process loop over the bus: the lockstep / realtime clock protocol with the agent
//! processes.
//!
//! Protocol (agent ids `0..team`; the world is [`bus::wire::WORLD`]):
//! - at every physics tick the scans due at that tick (staggered over the robots) are written
//!   straight into loaned shared memory on `scan/<agent>`;
//! - at every control tick the world publishes [`RobotPoses`] (true poses and twists: the
//!   agents' localisation) and a [`ClockTick`] with `is_control_tick = true`, then wakes every
//!   live agent once: it rings the run's clock bell (one system call for the agents that wait on
//!   it, [`bus::presence`]) and notifies the others (agents behind a bridge);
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

use bus::presence::Presence;
use bus::relay::Relay;
use bus::wire::LaserScan;
use bus::wire::{
    ALL_AGENTS, ClockTick, Coordination, IdlenessBroadcast, MAX_PEOPLE, MAX_ROBOTS, MAX_SCAN_RANGES, NO_GOAL,
    ParticipantId, PeoplePoses, PersonPose, RobotPose, RobotPoses, TickDone, VelocityCommand as WireCommand,
    WORLD, agent_bit,
};
use bus::{BusNode, Publisher, Subscriber, WaitOutcome, Waiter, Wakers};
use scenario::spec::Scenario;

use crate::clock::{Clock, ClockMode, Gate};
use crate::observer::ObserverFeed;
use crate::timing::Phase;
use crate::world::{VelocityCommand, World};

/// While waiting for agents, look for exited ones this often at least (wall time).
const LIVENESS_CHECK_EVERY: Duration = Duration::from_millis(250);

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
    /// Threads taking the range scans (1 or 2; see [`World::set_scan_threads`]).
    pub scan_threads: usize,
    /// Relay the agents' broadcasts once per control tick ([`bus::relay`]; lockstep, every agent
    /// on this host, and the agents told so too).
    pub relay: bool,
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
    /// Broadcast samples the world relayed ([`RunOptions::relay`]).
    pub relayed: u64,
    /// Broadcast samples that did not fit on a relay board (none in a healthy run).
    pub relay_dropped: u64,
}

/// Run `scenario` with agent processes over the bus; returns the world (for its results).
pub fn run_with_agents(scenario: &Scenario, opts: &RunOptions) -> Result<(World, RunOutcome), String> {
    if opts.team > MAX_ROBOTS {
        return Err(format!("--agents {}: the bus carries at most {MAX_ROBOTS} robots", opts.team));
    }
    let mut world = World::new(scenario, opts.team, opts.seed).map_err(|e| e.to_string())?;
    world.set_scan_threads(opts.scan_threads).map_err(|e| format!("cannot start the scan thread: {e}"))?;
    let ports = Ports::open(opts, scenario.people.count > 0)?;
    let mut run = Session::new(scenario, opts, world, ports);
    run.world.timing_mut().start();
    while run.world.time() < run.end {
        run.publish_scans()?;
        run.world.timing_mut().lap(Phase::Sensors);
        let control = run.clock.is_control_tick();
        let tick = run.publish_control_tick()?;
        run.world.timing_mut().lap(Phase::Publishing);
        run.wait_for_gate(&tick)?;
        run.world.timing_mut().lap(Phase::Waiting);
        if run.outcome.interrupted {
            break;
        }
        if control {
            run.outcome.relayed += run.ports.relay_broadcasts()?;
            run.world.timing_mut().lap(Phase::Publishing);
        }
        run.world.step_physics(&run.commands);
        run.clock.advance();
        run.world.timing_mut().lap(Phase::Physics);
        run.world.timing_mut().count_tick(control);
    }
    run.world.timing_mut().stop();
    run.finish()
}

/// The world's ends of the bus.
/// (Fields drop in order: the node goes last.)
struct Ports {
    wakers: Wakers,
    waiter: Waiter,
    cmd_sub: Subscriber<WireCommand>,
    done_sub: Subscriber<TickDone>,
    /// One per agent, index = agent id.
    scan_pubs: Vec<Publisher<LaserScan>>,
    poses_pub: Publisher<RobotPoses>,
    /// Every control tick's poses for the trial recorder (`--observer-feed`).
    observer: Option<ObserverFeed>,
    /// Every control tick's people for the trial recorder (observer feed and people), sent
    /// right after the observer poses: the recorder's progress on those bounds this queue too.
    people_pub: Option<Publisher<PeoplePoses>>,
    clock_pub: Publisher<ClockTick>,
    /// The run's presence table, for its clock bell.
    presence: Presence,
    /// The relays of the agents' broadcasts, when the run relays them.
    relays: Option<(Relay<Coordination>, Relay<IdlenessBroadcast>)>,
    bus: BusNode,
}

impl Ports {
    fn open(opts: &RunOptions, people: bool) -> Result<Ports, String> {
        let bus =
            BusNode::open_in_team(opts.run_id, opts.team, WORLD).map_err(err("open the world's bus node"))?;
        let clock_pub = bus.publisher::<ClockTick>().map_err(err("clock publisher"))?;
        let poses_pub = bus.publisher::<RobotPoses>().map_err(err("poses publisher"))?;
        let observer = match opts.observer_feed {
            true => Some(ObserverFeed::open(&bus).map_err(err("observer feed"))?),
            false => None,
        };
        let people_pub = match opts.observer_feed && people {
            true => Some(bus.observer_people_publisher().map_err(err("observer people publisher"))?),
            false => None,
        };
        let scan_pubs = (0..opts.team as u32)
            .map(|a| bus.scan_publisher(a))
            .collect::<Result<Vec<_>, _>>()
            .map_err(err("scan publishers"))?;
        let done_sub = bus.subscriber::<TickDone>().map_err(err("tick-done subscriber"))?;
        let cmd_sub = bus.subscriber::<WireCommand>().map_err(err("command subscriber"))?;
        let waiter = bus.waiter(false).map_err(err("waiter"))?;
        let wakers = bus.wakers();
        let presence = Presence::open(opts.run_id).map_err(err("presence table"))?;
        let relays = match opts.relay {
            true => Some((
                bus.relay().map_err(err("coordination relay"))?,
                bus.relay().map_err(err("idleness relay"))?,
            )),
            false => None,
        };
        Ok(Ports {
            presence,
            relays,
            wakers,
            waiter,
            cmd_sub,
            done_sub,
            scan_pubs,
            poses_pub,
            observer,
            people_pub,
            clock_pub,
            bus,
        })
    }

    /// Put what the agents broadcast during the control tick that just ended (every live agent
    /// answered it) on the relay boards, before the next tick is published ([`bus::relay`]).
    fn relay_broadcasts(&mut self) -> Result<u64, String> {
        let Some((coordination, idleness)) = &mut self.relays else { return Ok(0) };
        let n = coordination.forward().map_err(err("relay coordination"))?
            + idleness.forward().map_err(err("relay idleness"))?;
        Ok(n as u64)
    }

    /// Wake `agent` for a clock tick just published and rung: only an agent that does not wait
    /// on the bell needs its listener notified.
    fn notify_unless_on_the_bell(&mut self, agent: ParticipantId) -> Result<(), bus::BusError> {
        match self.presence.listens_to_bell(agent) {
            true => Ok(()),
            false => self.wakers.wake(&self.bus, agent),
        }
    }
}

/// A bus-driven run in progress: the world, its clock protocol's state and its ports.
struct Session<'a> {
    opts: &'a RunOptions,
    world: World,
    ports: Ports,
    clock: Clock,
    end: scenario::SimTime,
    /// The newest command of each agent, applied to every physics tick until the next.
    commands: Vec<VelocityCommand>,
    /// Agents heard from at least once (only those can be found gone).
    heard: BTreeSet<u32>,
    outcome: RunOutcome,
    poses: Box<RobotPoses>,
    /// Refilled at every control tick when the recorder hears people.
    people: Box<PeoplePoses>,
    last_liveness_check: Instant,
    /// How often to look for exited agents while waiting ([`LIVENESS_CHECK_EVERY`] or more).
    liveness_every: Duration,
}

impl<'a> Session<'a> {
    fn new(scenario: &Scenario, opts: &'a RunOptions, world: World, ports: Ports) -> Session<'a> {
        let mut clock = Clock::new(
            opts.clock,
            scenario.rates.physics_dt(),
            scenario.rates.control_period(),
            opts.heartbeat_timeout,
        )
        .with_startup_timeout(bus::services::startup_allowance(opts.team));
        let start = Instant::now();
        for a in 0..opts.team as u32 {
            clock.register(a, start);
        }
        Session {
            opts,
            world,
            ports,
            clock,
            end: scenario::SimTime::ZERO + opts.duration.unwrap_or(scenario.duration),
            commands: vec![VelocityCommand::default(); opts.team],
            heard: BTreeSet::new(),
            outcome: RunOutcome {
                interrupted: false,
                dropped: Vec::new(),
                rejoined: Vec::new(),
                relayed: 0,
                relay_dropped: 0,
            },
            poses: Box::<RobotPoses>::default(),
            people: Box::<PeoplePoses>::default(),
            last_liveness_check: Instant::now(),
            liveness_every: LIVENESS_CHECK_EVERY,
        }
    }

    /// The scans due at this tick (taken on the world's scan threads), copied into shared memory.
    fn publish_scans(&mut self) -> Result<(), String> {
        let world = &mut self.world;
        world.take_due_scans();
        let now = world.time();
        for r in world.due_scans() {
            let publisher = &mut self.ports.scan_pubs[r];
            let mut loan =
                publisher.loan(agent_bit(r as u32), now, now).map_err(err("loan a scan sample"))?;
            let p = loan.payload_mut();
            let ranges = world.last_scan(r);
            let beams = ranges.len().min(MAX_SCAN_RANGES);
            p.ranges[..beams].copy_from_slice(&ranges[..beams]);
            let info = world.scan_info(r);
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
        Ok(())
    }

    /// At a control tick: the poses and the clock tick, then every live agent woken (a dropped
    /// one now and then). Returns this tick (published or not, it is what the agents answer).
    fn publish_control_tick(&mut self) -> Result<ClockTick, String> {
        let now = self.world.time();
        let control = self.clock.is_control_tick();
        let tick = ClockTick {
            tick: self.world.tick(),
            sim_time_us: now.micros(),
            is_control_tick: true,
            is_final: false,
        };
        if control {
            let p = &mut self.ports;
            fill_poses(&self.world, &mut self.poses);
            p.poses_pub.send(&self.poses, ALL_AGENTS, now, now).map_err(err("send poses"))?;
            if let Some(observer) = p.observer.as_mut() {
                observer.send(&self.poses, now).map_err(err("send observer poses"))?;
            }
            if let Some(people) = p.people_pub.as_mut() {
                fill_people(&self.world, &mut self.people);
                people.send(&self.people, ALL_AGENTS, now, now).map_err(err("send observer people"))?;
            }
            p.clock_pub.send(&tick, ALL_AGENTS, now, now).map_err(err("send clock tick"))?;
            p.presence.ring();
            for a in 0..self.opts.team as u32 {
                if self.clock.is_live(a) {
                    p.notify_unless_on_the_bell(a).map_err(err("wake an agent"))?;
                } else if (self.world.tick() / self.clock.ticks_per_control())
                    .is_multiple_of(DROPPED_WAKE_EVERY)
                {
                    // a dropped agent may have been restarted: let it hear the clock now and
                    // then (notifying a dead process's listener is slow: not every tick)
                    let _ = p.notify_unless_on_the_bell(a);
                }
            }
        }
        Ok(tick)
    }

    /// Wait until the tick may go on (or a stop signal, which sets `outcome.interrupted`),
    /// collecting tick-done and commands meanwhile.
    fn wait_for_gate(&mut self, tick: &ClockTick) -> Result<(), String> {
        let mut last_publish = Instant::now();
        loop {
            let wall = Instant::now();
            self.collect(wall)?;
            let gate = self.clock.gate(wall);
            let waiting = matches!(gate, Gate::WaitForAgents(_));
            // An agent that started late (or missed its wake-up) gets the tick again; agents
            // ignore a tick number they already answered.
            if waiting && wall.duration_since(last_publish) > REPUBLISH_AFTER {
                last_publish = wall;
                self.republish(tick)?;
            }
            if waiting && wall.duration_since(self.last_liveness_check) > self.liveness_every {
                self.last_liveness_check = wall;
                self.find_exited();
            }
            self.drop_gone();
            let timeout = match self.clock.gate(Instant::now()) {
                Gate::Go => return Ok(()),
                Gate::WaitForAgents(_) => Duration::from_millis(100),
                Gate::WaitUntil(t) => t.saturating_duration_since(Instant::now()),
            };
            match self.ports.waiter.wait(timeout).map_err(err("wait"))? {
                WaitOutcome::Shutdown => {
                    self.outcome.interrupted = true;
                    return Ok(());
                }
                WaitOutcome::Woken | WaitOutcome::Timeout => {}
            }
        }
    }

    /// Take every tick-done and command queued (heard at `wall`).
    fn collect(&mut self, wall: Instant) -> Result<(), String> {
        while let Some(s) = self.ports.done_sub.receive().map_err(err("receive tick-done"))? {
            let d = s.payload().payload;
            self.rejoin_if_restarted(d.agent, wall);
            self.heard.insert(d.agent);
            self.clock.tick_done(d.agent, d.tick, wall);
        }
        while let Some(s) = self.ports.cmd_sub.receive().map_err(err("receive a command"))? {
            let c = s.payload().payload;
            self.rejoin_if_restarted(c.agent, wall);
            if let Some(slot) = self.commands.get_mut(c.agent as usize) {
                let goal = (c.goal != NO_GOAL).then_some(c.goal);
                *slot =
                    VelocityCommand { linear: c.vx, angular: c.omega, goal, interferences: c.interferences };
                self.heard.insert(c.agent);
                self.clock.heard_from(c.agent, wall);
            }
        }
        Ok(())
    }

    /// The same poses and tick again, and the agents that have not answered woken.
    fn republish(&mut self, tick: &ClockTick) -> Result<(), String> {
        let now = self.world.time();
        let p = &mut self.ports;
        p.poses_pub.send(&self.poses, ALL_AGENTS, now, now).map_err(err("send poses"))?;
        p.clock_pub.send(tick, ALL_AGENTS, now, now).map_err(err("send clock tick"))?;
        p.presence.ring();
        for a in self.clock.missing_agents() {
            p.notify_unless_on_the_bell(a).map_err(err("wake an agent"))?;
        }
        Ok(())
    }

    /// An agent we heard from whose node is gone has exited.
    fn find_exited(&mut self) {
        let started = Instant::now();
        let alive = bus::cleanup::alive_agents(self.opts.run_id, self.opts.team);
        loop {
            let gone = self.clock.missing_agents().find(|a| self.heard.contains(a) && !alive.contains(*a));
            match gone {
                Some(a) => self.clock.exited(a),
                None => break,
            }
        }
        // A listing's cost grows with the team: check at most 5 % of the time.
        self.liveness_every = LIVENESS_CHECK_EVERY.max(started.elapsed() * 20);
    }

    /// The robots of agents the clock dropped stop and leave the floor.
    fn drop_gone(&mut self) {
        for a in self.clock.take_dropped() {
            self.world.set_robot_alive(a as usize, false);
            self.commands[a as usize] = VelocityCommand::default();
            self.outcome.dropped.push((a, self.world.time().micros()));
            eprintln!(
                "world: agent {a} is gone at {}: its robot stops; the run goes on without it",
                self.world.time()
            );
            // A dead process's ports slow every publisher that still delivers to them until
            // iceoryx2 cleans its node up: do it now (the harness does too).
            let _ = bus::cleanup::cleanup_dead_nodes(self.opts.run_id);
        }
    }

    /// A dropped agent whose node is alive again (the harness restarted it) rejoins the clock
    /// and its robot moves again. Samples a dead process left in a queue do not count: its node
    /// is gone.
    fn rejoin_if_restarted(&mut self, agent: u32, wall: Instant) {
        if (agent as usize) >= self.opts.team
            || self.clock.is_live(agent)
            || !bus::cleanup::participant_alive(self.opts.run_id, agent)
        {
            return;
        }
        self.clock.register(agent, wall);
        self.world.set_robot_alive(agent as usize, true);
        self.outcome.rejoined.push((agent, self.world.time().micros()));
        eprintln!("world: agent {agent} is back at {}: its robot moves again", self.world.time());
    }

    /// The final tick, and a wait until every live agent has seen it (it answers with a
    /// tick-done): a publisher that goes away takes its undelivered samples with it.
    fn finish(mut self) -> Result<(World, RunOutcome), String> {
        let now = self.world.time();
        let tick = ClockTick {
            tick: self.world.tick(),
            sim_time_us: now.micros(),
            is_control_tick: true,
            is_final: true,
        };
        let p = &mut self.ports;
        // What the last control tick sent reaches the agents before they stop (they count it
        // as in flight).
        self.outcome.relayed += p.relay_broadcasts()?;
        if let Some((coordination, idleness)) = &p.relays {
            self.outcome.relay_dropped = coordination.dropped() + idleness.dropped();
        }
        p.clock_pub.send(&tick, ALL_AGENTS, now, now).map_err(err("send the final clock tick"))?;
        let mut waiting_for: BTreeSet<u32> = self.clock.live_agents().collect();
        p.presence.ring();
        for &a in &waiting_for {
            let _ = p.notify_unless_on_the_bell(a);
        }
        let deadline = Instant::now() + FINAL_TICK_GRACE;
        while !waiting_for.is_empty() && Instant::now() < deadline && !self.outcome.interrupted {
            while let Some(s) = p.done_sub.receive().map_err(err("receive tick-done"))? {
                let d = s.payload().payload;
                if d.tick >= tick.tick {
                    waiting_for.remove(&d.agent);
                }
            }
            let alive = bus::cleanup::alive_agents(self.opts.run_id, self.opts.team);
            waiting_for.retain(|&a| alive.contains(a));
            if let WaitOutcome::Shutdown = p.waiter.wait(Duration::from_millis(50)).map_err(err("wait"))? {
                break;
            }
        }
        let Session { world, ports, outcome, .. } = self;
        drop(ports);
        Ok((world, outcome))
    }
}

/// Turn a bus error into a message saying what the world was doing.
fn err(what: &'static str) -> impl Fn(bus::BusError) -> String {
    move |e| format!("{what}: {e}")
}

fn fill_people(world: &World, people: &mut PeoplePoses) {
    let persons = world.persons();
    let n = persons.len().min(MAX_PEOPLE);
    people.tick = world.tick();
    people.count = n as u32;
    for (slot, p) in people.people.iter_mut().zip(persons) {
        *slot = PersonPose { x: p.position[0], y: p.position[1], radius: p.radius, walking: p.walking };
    }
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
