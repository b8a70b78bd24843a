//! Acceptance tests of the bus with real child processes (`bus-peer agent`): injected loss,
//! latency, the acknowledgement-only filter, crash cleanup, SIGTERM, 64- and 72-agent teams, and the
//! raw ping-pong baseline. Every test uses its own run id (pid + counter), so tests running in
//! parallel, and other users of the machine, never see each other.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use bus::cleanup::{cleanup_dead_nodes, node_counts, remove_run, run_leftovers};
use bus::faults::{FaultConfig, FaultInjector, FaultModel, MessageKind};
use bus::wire::*;
use bus::{BusNode, COARSE_PERIOD, Publisher, Subscriber, WaitOutcome, Waiter, WakeHint, Wakers};
use scenario::time::SimTime;

const TICK_US: u64 = 100_000;
const PEER: &str = env!("CARGO_BIN_EXE_bus-peer");

fn unique_run() -> u64 {
    static COUNTER: AtomicU64 = AtomicU64::new(1);
    (u64::from(std::process::id()) << 12) | COUNTER.fetch_add(1, Ordering::Relaxed)
}

/// A `bus-peer agent` child process.
struct Agent {
    child: Child,
    stdout: BufReader<ChildStdout>,
}

impl Agent {
    fn spawn(run: u64, me: u32) -> Agent {
        let mut child = Command::new(PEER)
            .args(["agent", "--run", &run.to_string(), "--me", &me.to_string()])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn bus-peer");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
        let mut line = String::new();
        stdout.read_line(&mut line).expect("read ready line");
        assert_eq!(line.trim(), "ready", "agent {me} did not start");
        Agent { child, stdout }
    }

    /// Wait for the agent to exit and parse its `stats` line.
    fn finish(mut self) -> Stats {
        let mut stats = None;
        for line in (&mut self.stdout).lines() {
            let line = line.expect("read agent output");
            if line.starts_with("stats ") {
                stats = Some(Stats::parse(&line));
            }
        }
        let status = self.child.wait().expect("wait agent");
        assert!(status.success(), "agent exited with {status}");
        stats.expect("agent printed no stats line")
    }
}

#[derive(Debug)]
struct Stats {
    end: String,
    received: u64,
    early: u64,
    min_lag_us: u64,
    max_late_us: u64,
    poses: u64,
    scans: u64,
    overflowed: u64,
    digest: u64,
    kinds: BTreeMap<String, u64>,
}

impl Stats {
    fn parse(line: &str) -> Stats {
        let fields: BTreeMap<&str, &str> =
            line.split_whitespace().skip(1).filter_map(|kv| kv.split_once('=')).collect();
        let num = |k: &str| fields[k].parse::<u64>().unwrap_or_else(|_| panic!("field {k} in {line}"));
        let kinds = fields["kinds"]
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|kv| {
                let (k, v) = kv.split_once(':').expect("kind:count");
                (k.to_string(), v.parse().expect("count"))
            })
            .collect();
        Stats {
            end: fields["end"].to_string(),
            received: num("received"),
            early: num("early"),
            min_lag_us: num("min_lag_us"),
            max_late_us: num("max_late_us"),
            poses: num("poses"),
            scans: num("scans"),
            overflowed: num("overflowed"),
            digest: num("digest"),
            kinds,
        }
    }
}

/// The test process plays the world: it owns the clock and waits for every agent's tick-done.
struct World {
    bus: BusNode,
    clock: Publisher<ClockTick>,
    done: Subscriber<TickDone>,
    coord: Publisher<Coordination>,
    waiter: Waiter,
    wakers: Wakers,
    tick: u64,
}

impl World {
    fn new(run: u64) -> World {
        World::of(BusNode::open(run, WORLD).expect("world node"))
    }

    /// The world of a run whose services are sized for a team of `team`.
    fn in_team(run: u64, team: usize) -> World {
        World::of(BusNode::open_in_team(run, team, WORLD).expect("world node"))
    }

    fn of(bus: BusNode) -> World {
        World {
            clock: bus.publisher().expect("clock"),
            done: bus.subscriber().expect("tick-done"),
            coord: bus.publisher().expect("coordination"),
            waiter: bus.waiter(false).expect("waiter"),
            wakers: bus.wakers(),
            bus,
            tick: 0,
        }
    }

    fn now(&self) -> SimTime {
        SimTime(self.tick * TICK_US)
    }

    fn next(&self) -> SimTime {
        SimTime((self.tick + 1) * TICK_US)
    }

    /// Publish the next tick, wake the agents once each, and wait until all finished it.
    fn step(&mut self, agents: &[u32], is_final: bool) {
        self.tick += 1;
        let now = self.now();
        let tick = ClockTick { tick: self.tick, sim_time_us: now.micros(), is_control_tick: true, is_final };
        self.clock.send(&tick, ALL_AGENTS, now, now).expect("send tick");
        for &a in agents {
            self.wakers.wake(&self.bus, a).expect("wake agent");
        }
        let mut missing: Vec<u32> = agents.to_vec();
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            while let Some(s) = self.done.receive().expect("receive tick-done") {
                let d = s.payload().payload;
                if d.tick == self.tick {
                    missing.retain(|&a| a != d.agent);
                }
            }
            if missing.is_empty() {
                return;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            assert!(!left.is_zero(), "agents {missing:?} never finished tick {}", self.tick);
            assert_ne!(self.waiter.wait(left).expect("wait"), WaitOutcome::Shutdown);
        }
    }

    fn send(&mut self, injector: &mut FaultInjector, msg: &Coordination, to: AgentSet) {
        let (now, next) = (self.now(), self.next());
        self.coord.send_with_faults(injector, msg, to, now, next).expect("send with faults");
    }
}

fn model(config: FaultConfig) -> FaultModel {
    config.validate().expect("valid fault config")
}

fn assert_run_left_nothing(run: u64) {
    let left = remove_run(run).expect("remove run");
    assert!(left.is_empty(), "run {run} left {left:?}");
}

#[test]
fn ten_thousand_messages_with_30_percent_loss_arrive_exactly_as_counted() {
    let run = unique_run();
    let agent = Agent::spawn(run, 1);
    let mut world = World::new(run);
    world.step(&[1], false);
    let mut injector =
        FaultInjector::new(&model(FaultConfig::from_options(Some(0.3), None, None).unwrap()), 11, WORLD);
    // 50 a tick from one sender: within its queue to the receiver (64 deep).
    for batch in 0..200u32 {
        for i in 0..50u32 {
            let offer = Coordination::Offer { task: batch * 50 + i, to: 1, round: 0, offer: f64::from(i) };
            world.send(&mut injector, &offer, agent_bit(1));
        }
        world.step(&[1], false);
    }
    world.step(&[1], true);
    let stats = agent.finish();

    let c = injector.counters().total;
    assert_eq!(c.sent, 10_000);
    assert!((2_700..3_300).contains(&c.dropped), "dropped {}", c.dropped);
    assert_eq!(stats.received, c.sent - c.dropped, "receiver count must be sent - dropped");
    assert_eq!(stats.kinds["offer"], c.sent - c.dropped);
    assert_eq!(injector.counters().kind(MessageKind::Offer).dropped, c.dropped);
    assert_eq!(world.coord.counters().sent(MessageKind::Offer), 10_000);
    assert_eq!(world.coord.counters().samples(MessageKind::Offer), c.sent - c.dropped);
    assert_eq!(stats.early, 0);
    assert_eq!(stats.overflowed, 0, "no sample may be lost to a full queue");
    drop(world);
    assert_run_left_nothing(run);
}

#[test]
fn injected_latency_holds_every_message_until_its_delivery_time() {
    let run = unique_run();
    let agent = Agent::spawn(run, 2);
    let mut world = World::new(run);
    world.step(&[2], false);
    let config = FaultConfig::from_options(None, None, Some("250ms:50ms")).unwrap();
    let mut injector = FaultInjector::new(&model(config), 5, WORLD);
    for t in 0..40u32 {
        for i in 0..20u32 {
            world.send(&mut injector, &Coordination::Bid { task: t * 20 + i, value: 1.0 }, agent_bit(2));
        }
        world.step(&[2], false);
    }
    for _ in 0..5 {
        world.step(&[2], false); // flush: the longest delay is 300 ms = 3 ticks
    }
    world.step(&[2], true);
    let stats = agent.finish();

    assert_eq!(stats.received, 800, "no loss configured: everything arrives");
    assert_eq!(injector.counters().total.delayed, 800);
    assert_eq!(stats.early, 0, "a message was released before its delivery time");
    // Sent at tick t, earliest at t+1 (100 ms), plus at least 250 - 50 ms of injected latency.
    assert!(stats.min_lag_us >= 300_000, "min lag {} us", stats.min_lag_us);
    // And released at the first tick at or after its delivery time, not later.
    assert!(stats.max_late_us < TICK_US, "max late {} us", stats.max_late_us);
    drop(world);
    assert_run_left_nothing(run);
}

#[test]
fn ack_only_loss_drops_acknowledgements_and_nothing_else() {
    let run = unique_run();
    let agent = Agent::spawn(run, 3);
    let mut world = World::new(run);
    world.step(&[3], false);
    let config = FaultConfig::from_options(None, Some(1.0), None).unwrap();
    let mut injector = FaultInjector::new(&model(config), 3, WORLD);
    let messages = [
        Coordination::Announce { task: 1, attempt: 0, offer: 3.0 },
        Coordination::Offer { task: 1, to: 3, round: 0, offer: 2.0 },
        Coordination::Ack { task: 1, to: 3, round: 0 },
        Coordination::NotYou { task: 1, winner: 0, round: 0, winner_offer: 2.0 },
        Coordination::complete(1, 5, 12.0, &[WireArc { arc: 4, a: 1, b: 2, last: 2, phi: 2 }]),
    ];
    // 50 samples a tick from one sender: within one queue (a sender-receiver pair's, 64 deep).
    for _ in 0..20 {
        for m in &messages {
            for _ in 0..10 {
                world.send(&mut injector, m, agent_bit(3));
            }
        }
        world.step(&[3], false);
    }
    world.step(&[3], true);
    let stats = agent.finish();

    assert_eq!(stats.kinds.get("ack"), None, "acknowledgements must all be lost");
    for kind in ["announce", "offer", "not-you", "complete"] {
        assert_eq!(stats.kinds.get(kind), Some(&200), "{kind}");
    }
    assert_eq!(injector.counters().kind(MessageKind::Ack).dropped, 200);
    assert_eq!(injector.counters().total.dropped, 200);
    drop(world);
    assert_run_left_nothing(run);
}

#[test]
fn a_sigkilled_child_never_blocks_a_sender_and_the_run_restarts_cleanly_after_cleanup() {
    let run = unique_run();
    let mut agent = Agent::spawn(run, 4);
    let mut world = World::new(run);
    world.step(&[4], false);
    agent.child.kill().expect("SIGKILL the agent");
    agent.child.wait().expect("reap");
    assert_eq!(node_counts(run).expect("list nodes"), (1, 1), "the world alive, the agent dead");
    assert!(bus::cleanup::participant_alive(run, WORLD));
    assert!(!bus::cleanup::participant_alive(run, 4));

    // The dead subscriber's queue fills up: safe overflow means the sender still never blocks.
    let mut injector = FaultInjector::new(&FaultModel::none(), 1, WORLD);
    let start = Instant::now();
    for i in 0..5_000u32 {
        world.send(&mut injector, &Coordination::TargetReached { vertex: i }, agent_bit(4));
    }
    assert!(start.elapsed() < Duration::from_secs(5), "sending to a dead subscriber blocked");
    drop(world);

    // iceoryx2 may already have removed the dead subscriber while we sent; either way, after
    // cleanup nothing of the crashed process is left.
    let report = cleanup_dead_nodes(run).expect("cleanup");
    assert_eq!((report.alive, report.failed), (0, 0), "{report:?} {:#?}", run_leftovers(run));
    assert_eq!(node_counts(run).expect("list nodes"), (0, 0), "no node, dead or alive, is left");

    // Same run id, same agent id: a fresh start works.
    let agent = Agent::spawn(run, 4);
    let mut world = World::new(run);
    let mut injector = FaultInjector::new(&FaultModel::none(), 1, WORLD);
    world.step(&[4], false);
    for i in 0..50u32 {
        world.send(&mut injector, &Coordination::TargetReached { vertex: i }, agent_bit(4));
    }
    world.step(&[4], false);
    world.step(&[4], true);
    let stats = agent.finish();
    assert_eq!(stats.received, 50, "nothing of the crashed run may leak into the new one");
    drop(world);
    assert_run_left_nothing(run);
}

/// The node folders (`<iceoryx2 root>/nodes/<node id>/`) that hold files of run `run`.
fn node_folders_of(run: u64) -> BTreeSet<std::path::PathBuf> {
    run_leftovers(run)
        .iter()
        .filter_map(|p| p.parent())
        .filter(|d| d.parent().and_then(|n| n.file_name()).is_some_and(|n| n == "nodes"))
        .map(|d| d.to_path_buf())
        .collect()
}

#[test]
fn a_run_whose_processes_were_all_killed_is_removed_with_its_node_folders() {
    let run = unique_run();
    let mut agents = [Agent::spawn(run, 1), Agent::spawn(run, 2)];
    let folders = node_folders_of(run);
    assert_eq!(folders.len(), 2, "one node folder per agent: {folders:?}");
    for agent in &mut agents {
        agent.child.kill().expect("SIGKILL the agent");
        agent.child.wait().expect("reap");
    }
    assert_run_left_nothing(run);
    let kept: Vec<_> = folders.iter().filter(|d| d.exists()).collect();
    assert!(kept.is_empty(), "node folders left behind: {kept:?}");
}

#[test]
fn sigterm_makes_a_child_exit_cleanly_without_leaving_a_dead_node() {
    let run = unique_run();
    let agent = Agent::spawn(run, 5);
    let mut world = World::new(run);
    world.step(&[5], false);
    let pid = agent.child.id() as libc::pid_t;
    // SAFETY: kill(2) touches no memory of ours; the pid is our child, not reaped yet, so it
    // cannot name another process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let stats = agent.finish();
    assert_eq!(stats.end, "shutdown");
    let report = cleanup_dead_nodes(run).expect("cleanup");
    assert_eq!(report.cleaned, 0, "a SIGTERMed agent must not leave a dead node");
    drop(world);
    assert_run_left_nothing(run);
}

#[test]
fn a_64_agent_team_of_processes_opens_all_its_endpoints_and_broadcasts() {
    team_of_processes(64);
}

/// Past the first word of the receiver mask.
#[test]
fn a_72_agent_team_of_processes_opens_all_its_endpoints_and_broadcasts() {
    team_of_processes(72);
}

/// `n` agent processes (`bus-peer agent --team n`) and a world, every service sized for the
/// team: three ticks of poses, scans and one announce per agent to every other agent per tick.
fn team_of_processes(n: u32) {
    let run = unique_run();
    let team: Vec<u32> = (0..n).collect();
    let mut world = World::in_team(run, n as usize);
    // As the harness does: the run's services exist before the team opens them.
    let services = bus::services::create_run_services(world.bus.node(), run, n as usize).expect("services");
    let mut poses = world.bus.publisher::<RobotPoses>().expect("poses");
    let commands = world.bus.subscriber::<VelocityCommand>().expect("commands");
    let mut scans: Vec<Publisher<LaserScan>> =
        team.iter().map(|&a| world.bus.scan_publisher(a).expect("scan publisher")).collect();
    let start = Instant::now();
    let agents: Vec<Agent> = team
        .iter()
        .map(|&me| {
            let mut child = Command::new(PEER)
                .args(["agent", "--run", &run.to_string(), "--me", &me.to_string(), "--team", &n.to_string()])
                .stdout(Stdio::piped())
                .spawn()
                .expect("spawn bus-peer");
            let stdout = BufReader::new(child.stdout.take().expect("stdout"));
            Agent { child, stdout }
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|mut a| {
            let mut line = String::new();
            a.stdout.read_line(&mut line).expect("ready line");
            assert_eq!(line.trim(), "ready", "an agent could not open its endpoints");
            a
        })
        .collect();
    eprintln!("{n} agent processes opened their endpoints in {:?}", start.elapsed());

    for t in 0..3 {
        let now = world.next();
        poses.send(&RobotPoses { count: n, ..RobotPoses::default() }, ALL_AGENTS, now, now).expect("poses");
        for (a, scan) in scans.iter_mut().enumerate() {
            // The world fills each scan in place in loaned shared memory.
            let mut loan = scan.loan(agent_bit(a as u32), now, now).expect("loan scan");
            let s = loan.payload_mut();
            s.agent = a as u32;
            s.count = 360;
            s.ranges[..360].fill(a as f32);
            loan.send().expect("send scan");
        }
        world.step(&team, t == 2);
    }
    let expected = 2 * u64::from(n - 1);
    for (me, agent) in agents.into_iter().enumerate() {
        let stats = agent.finish();
        // Ticks 1 and 2 broadcast one announce each to the n-1 others; ticks 2 and 3 drain them.
        assert_eq!(stats.kinds.get("announce"), Some(&expected), "agent {me}: {stats:?}");
        assert_eq!(stats.received, expected);
        assert_eq!((stats.poses, stats.scans), (3, 3), "agent {me}");
        assert_eq!(stats.overflowed, 0, "agent {me}");
    }
    drop((poses, scans, commands, services));
    drop(world);
    assert_run_left_nothing(run);
}

#[test]
fn duplicates_are_second_samples_and_release_order_is_deterministic() {
    let run = unique_run();
    let a = BusNode::open(run, 0).expect("a");
    let b = BusNode::open(run, 1).expect("b");
    let mut out_a = a.lane_publisher::<Coordination>().expect("out a");
    let mut out_b = b.lane_publisher::<Coordination>().expect("out b");
    let mut inbox = b.lane_inbox::<Coordination>(agent_bit(0) | agent_bit(1)).expect("inbox b");
    let dup: FaultConfig = toml::from_str("[[rules]]\nduplicate = 1.0\n").expect("toml");
    let mut inj_a = FaultInjector::new(&model(dup), 1, 0);
    let mut inj_b = FaultInjector::new(&FaultModel::none(), 1, 1);
    let t0 = SimTime(0);
    let t1 = SimTime(TICK_US);
    // b sends to itself first, then a; release order must still be (time, sender, seq, copy).
    out_b
        .send_with_faults(&mut inj_b, &Coordination::Bid { task: 9, value: 0.0 }, agent_bit(1), t0, t1)
        .unwrap();
    let r =
        out_a.send_with_faults(&mut inj_a, &Coordination::Bid { task: 7, value: 0.0 }, agent_bit(1), t0, t1);
    assert_eq!(r.unwrap().samples, 2, "a duplicate is a second sample");
    out_a
        .send_with_faults(&mut inj_a, &Coordination::Bid { task: 8, value: 0.0 }, agent_bit(1), t0, t1)
        .unwrap();
    let mut order = Vec::new();
    inbox
        .drain_ready(t1, WakeHint::EVERYTHING, |m| {
            if let Coordination::Bid { task, .. } = m.payload {
                order.push((m.header.sender, task, m.header.copy));
            }
        })
        .unwrap();
    assert_eq!(order, vec![(0, 7, 0), (0, 7, 1), (0, 8, 0), (0, 8, 1), (1, 9, 0)]);
    assert_eq!(inj_a.counters().total.duplicated, 2);
    drop((out_a, out_b, inbox, a, b));
    assert_run_left_nothing(run);
}

#[test]
fn raw_ping_pong_measures_round_trips_between_two_processes() {
    let run = unique_run();
    let mut peer = Command::new(PEER).args(["pong", "--run", &run.to_string()]).spawn().expect("spawn pong");
    let options = bus::raw::RawOptions { run_id: run, iterations: 300, warmup: 20, spin: false };
    let histogram = bus::raw::run_ping(&options).expect("ping");
    assert!(peer.wait().expect("wait pong").success());
    let p = bus::raw::Percentiles::from_nanos(&histogram);
    assert_eq!(p.count, 300);
    assert!(p.p50_us > 0.0 && p.p50_us <= p.p99_us && p.p99_us <= p.max_us);
    assert!(p.table().contains("p99.9"));
    assert_run_left_nothing(run);
}

#[test]
fn the_peer_binary_rejects_bad_arguments_with_a_message() {
    let out = Command::new(PEER).args(["agent", "--me", "x", "--run", "1"]).output().expect("run bus-peer");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--me: not a number"));
    let out = Command::new(PEER).args(["agent"]).output().expect("run bus-peer");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--run is required"));
}

#[test]
fn nothing_of_a_finished_run_is_left_in_shared_memory() {
    let run = unique_run();
    {
        let a = BusNode::open(run, 0).expect("node");
        let _p = a.lane_publisher::<Coordination>().expect("pub");
        let _i = a.lane_inbox::<Coordination>(agent_bit(1)).expect("inbox");
        let _w = a.waiter(false).expect("waiter");
        assert!(!run_leftovers(run).is_empty(), "a live run has entries under its prefix");
    }
    assert_run_left_nothing(run);
}

#[test]
fn a_waiter_wakes_on_notification_times_out_otherwise_in_both_modes() {
    let run = unique_run();
    let sleeper = BusNode::open(run, 7).expect("node");
    let waker = BusNode::open(run, 8).expect("node");
    let mut wakers = waker.wakers();
    for spin in [false, true] {
        let mut waiter = sleeper.waiter(spin).expect("waiter");
        assert_eq!(waiter.is_spinning(), spin);
        let start = Instant::now();
        assert_eq!(waiter.wait(Duration::from_millis(30)).expect("wait"), WaitOutcome::Timeout);
        assert!(start.elapsed() >= Duration::from_millis(30));
        // Several notifications before a wait are one wake-up (the listener is drained).
        for _ in 0..3 {
            wakers.wake(&waker, 7).expect("wake");
        }
        assert_eq!(waiter.wait(Duration::from_secs(5)).expect("wait"), WaitOutcome::Woken);
        assert_eq!(waiter.wait(Duration::from_millis(10)).expect("wait"), WaitOutcome::Timeout);
    }
    drop((wakers, sleeper, waker));
    assert_run_left_nothing(run);
}

/// A coarse wait (the latency agents': no timer armed per sleep) times out no earlier than asked
/// and at most about one period of its ticker later, and a wake-up from another participant
/// ends it while it sleeps as promptly as a precise wait: were only the ticker watched, a
/// wake-up would wait for the next tick (uniform over the 50 ms period, median 25 ms).
#[test]
fn a_coarse_wait_times_out_within_one_period_and_wakes_promptly() {
    let run = unique_run();
    let me = 42;
    let sleeper = BusNode::open(run, me).expect("node");
    let mut waiter = sleeper.waiter(false).expect("waiter");
    let timeout = Duration::from_millis(30);
    for _ in 0..3 {
        let start = Instant::now();
        assert_eq!(waiter.wait_coarse(timeout).expect("wait"), WaitOutcome::Timeout);
        let took = start.elapsed();
        assert!(took >= timeout, "a coarse timeout came early: {took:?}");
        assert!(took < timeout + COARSE_PERIOD + Duration::from_millis(100), "it came too late: {took:?}");
    }
    // A waker thread with its own node: each round it sleeps 30 ms (the waiter is asleep by
    // then), notes the time and wakes the waiter.
    let (go, rounds) = std::sync::mpsc::channel::<()>();
    let (sent, notified_at) = std::sync::mpsc::channel::<Instant>();
    let waker = std::thread::spawn(move || {
        let node = BusNode::open(run, me + 1).expect("waker node");
        let mut wakers = node.wakers();
        wakers.prepare(&node, me).expect("prepare");
        while rounds.recv().is_ok() {
            std::thread::sleep(Duration::from_millis(30));
            let at = Instant::now();
            wakers.wake(&node, me).expect("wake");
            sent.send(at).expect("send");
        }
    });
    let mut late: Vec<Duration> = (0..7)
        .map(|_| {
            go.send(()).expect("go");
            assert_eq!(waiter.wait_coarse(Duration::from_secs(5)).expect("wait"), WaitOutcome::Woken);
            let woken = Instant::now();
            woken.saturating_duration_since(notified_at.recv().expect("notified"))
        })
        .collect();
    drop(go);
    waker.join().expect("waker thread");
    late.sort();
    assert!(late[3] < Duration::from_millis(10), "coarse wake-ups came late: {late:?}");
    drop((waiter, sleeper));
    assert_run_left_nothing(run);
}

/// Start a bus-peer role that prints "ready" once its endpoints are open, and wait for that line;
/// the rest of its output.
fn spawn_ready_peer(args: &[&str]) -> (Child, BufReader<ChildStdout>) {
    let mut child = Command::new(PEER).args(args).stdout(Stdio::piped()).spawn().expect("spawn bus-peer");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("ready line");
    assert_eq!(line.trim(), "ready", "bus-peer {args:?} did not start");
    (child, out)
}

/// iceoryx2 0.10 skips a notify's socket write while the listener's state says "notified", and
/// a drain racing a notifier can leave that state set with the socket empty; a waiter that only
/// drained when its WaitSet fired then slept through every later wake-up (a lockstep world
/// advanced only on its timeouts). Four processes wake one waiter in tight loops: while they
/// run, no wait, precise or coarse, may sleep through its whole timeout.
#[test]
fn concurrent_wake_ups_from_four_processes_are_never_lost() {
    let run = unique_run();
    let me = 40;
    let sleeper = BusNode::open(run, me).expect("node");
    let mut waiter = sleeper.waiter(false).expect("waiter");
    let mut children: Vec<Child> = (0..4)
        .map(|i| {
            let (run, i, me) = (run.to_string(), i.to_string(), me.to_string());
            spawn_ready_peer(&["notifier", "--run", &run, "--me", &i, "--target", &me, "--for-ms", "1500"]).0
        })
        .collect();
    let (mut woken, mut lost) = (0u64, 0u64);
    let timeout = Duration::from_millis(300);
    while !children.is_empty() {
        let start = Instant::now();
        // Precise and coarse waits alike (they share the drain; only the sleep differs).
        let outcome = if woken % 2 == 0 { waiter.wait(timeout) } else { waiter.wait_coarse(timeout) };
        match outcome.expect("wait") {
            WaitOutcome::Woken => woken += 1,
            // (defensive: a wait that returns early without a wake-up proves nothing)
            WaitOutcome::Timeout if start.elapsed() < timeout => {}
            // Notifiers kept waking all along, yet the whole timeout passed: wake-ups were lost.
            WaitOutcome::Timeout => {
                lost += u64::from(children.iter_mut().all(|c| c.try_wait().is_ok_and(|s| s.is_none())))
            }
            WaitOutcome::Shutdown => panic!("shutdown"),
        }
        children.retain_mut(|c| match c.try_wait().expect("try_wait") {
            Some(status) => {
                assert!(status.success(), "notifier exited with {status}");
                false
            }
            None => true,
        });
    }
    assert_eq!(lost, 0, "{lost} waits timed out while four processes kept waking (woken {woken} times)");
    assert!(woken > 0);
    drop((waiter, sleeper));
    assert_run_left_nothing(run);
}

/// The presence table (`bus::presence`): two processes ping-pong 3 000 times, each posting to
/// the table instead of notifying when the other is awake, with uneven work on both sides so
/// that a reply lands before, during and after the other's decision to sleep. A lost wake-up
/// would leave a side asleep until its timeout: no wait may time out.
#[test]
fn wake_ups_skipped_for_awake_peers_are_never_lost() {
    let run = unique_run();
    let (me, peer) = (41u32, 42u32);
    let bus = BusNode::open(run, me).expect("node");
    let presence = bus.presence().expect("presence table");
    let mut waiter = bus.waiter(false).expect("waiter");
    waiter.take_part(presence.clone(), me);
    let mut wakers = bus.wakers();
    wakers.use_presence(presence.clone());
    let mut ticks = bus.publisher::<ClockTick>().expect("publisher");
    let mut replies = bus.subscriber::<TickDone>().expect("subscriber");
    let (run_arg, peer_arg, me_arg) = (run.to_string(), peer.to_string(), me.to_string());
    let (mut child, mut pong_out) =
        spawn_ready_peer(&["presence-pong", "--run", &run_arg, "--me", &peer_arg, "--target", &me_arg]);
    let mut lost_at = None;
    let mut skipped = 0u32;
    let mut spin = 7u64;
    'rounds: for i in 1..=3_000u64 {
        let now = SimTime(i);
        ticks
            .send(
                &ClockTick { tick: i, sim_time_us: i, is_control_tick: false, is_final: false },
                AgentSet::EMPTY,
                now,
                now,
            )
            .expect("send");
        skipped += u32::from(!presence.post(peer, WakeHint::NONE));
        wakers.wake(&bus, peer).expect("wake");
        spin = spin.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let until = Instant::now() + Duration::from_nanos((spin >> 33) % 20_000);
        while Instant::now() < until {}
        'reply: loop {
            while let Some(s) = replies.receive().expect("receive") {
                if s.payload().payload.tick == i {
                    break 'reply;
                }
            }
            match waiter.wait_coarse(Duration::from_millis(500)).expect("wait") {
                WaitOutcome::Woken => {}
                WaitOutcome::Timeout => {
                    lost_at = Some(i);
                    break 'rounds;
                }
                WaitOutcome::Shutdown => panic!("shutdown"),
            }
        }
    }
    if let Some(i) = lost_at {
        let _ = child.kill();
        let _ = child.wait();
        drop((waiter, wakers, presence, ticks, replies, bus));
        let _ = remove_run(run);
        panic!("round {i}: no reply within 500 ms: a wake-up was lost (pinger or pong slept through it)");
    }
    let now = SimTime(0);
    ticks
        .send(
            &ClockTick { tick: 0, sim_time_us: 0, is_control_tick: false, is_final: true },
            AgentSet::EMPTY,
            now,
            now,
        )
        .expect("send");
    wakers.wake(&bus, peer).expect("wake");
    let mut line = String::new();
    pong_out.read_line(&mut line).expect("the pong's count");
    assert!(child.wait().expect("wait pong").success(), "the pong saw every tick");
    // The skipping path was exercised: in some of the 6 000 wake-ups (both ways) the receiver
    // was awake. (How many depends on the scheduler: 39 to 1 311 in all, seen.)
    let pong_skipped: u32 =
        line.trim().strip_prefix("skipped ").and_then(|n| n.parse().ok()).expect("skipped N");
    assert!(skipped + pong_skipped >= 10, "only {skipped} + {pong_skipped} wake-ups found the peer awake");
    drop((waiter, wakers, presence, ticks, replies, bus));
    assert_run_left_nothing(run);
}

/// Injected latencies and the realtime world's pacing rest on short waits ending on time. (A
/// socket receive timeout, iceoryx2's `timed_wait`, counts in scheduler ticks: 1 ms took 4 to
/// 8 ms here, never less.) The bound is on the fastest of 30 waits, not the median nor the
/// fastest quarter: on a loaded 2-core machine (test suites running beside this one) most good
/// waits took 3-4 ms (the process waits for a CPU after its timer fired; fastest quarter up to
/// 3.4 ms seen), while a tick-based wait is never under 4 ms, so the fastest one tells them
/// apart. Once in a suite run beside the integration tests even the fastest of 30 was over
/// 2.5 ms (the test took 6 s: the process starved for seconds), so a batch that misses is
/// measured again, up to five times; a tick-based wait misses in every batch.
#[test]
fn a_one_millisecond_wait_ends_after_about_one_millisecond() {
    let run = unique_run();
    let node = BusNode::open(run, 41).expect("node");
    let mut waiter = node.waiter(false).expect("waiter");
    let mut batches = Vec::new();
    for _ in 0..5 {
        let mut took: Vec<Duration> = (0..30)
            .map(|_| {
                let start = Instant::now();
                assert_eq!(waiter.wait(Duration::from_millis(1)).expect("wait"), WaitOutcome::Timeout);
                start.elapsed()
            })
            .collect();
        took.sort();
        assert!(took[0] >= Duration::from_millis(1), "a wait ended early: {took:?}");
        let fastest = took[0];
        batches.push(took);
        if fastest < Duration::from_micros(2500) {
            break;
        }
    }
    let best = batches.iter().map(|b| b[0]).min().expect("a batch");
    assert!(
        best < Duration::from_micros(2500),
        "the fastest wait of each batch took 2.5 ms or more: {batches:?}"
    );
    drop((waiter, node));
    assert_run_left_nothing(run);
}

#[test]
fn raw_fan_out_waits_for_every_leaf_process() {
    let run = unique_run();
    let leaves = 3;
    let mut children: Vec<Child> = (0..leaves)
        .map(|_| {
            Command::new(PEER)
                .args(["fanout-leaf", "--run", &run.to_string(), "--leaves", &leaves.to_string()])
                .spawn()
                .expect("spawn leaf")
        })
        .collect();
    let options = bus::raw::RawOptions { run_id: run, iterations: 100, warmup: 10, spin: false };
    let histogram = bus::raw::run_fanout_root(&options, leaves).expect("fan-out");
    for c in children.iter_mut() {
        assert!(c.wait().expect("wait leaf").success());
    }
    assert_eq!(histogram.len(), 100);
    assert_run_left_nothing(run);
}

#[test]
fn an_inbox_counts_samples_lost_to_queue_overflow() {
    // On the sender's broadcast lane and on the receiver's direct lane alike.
    for direct in [false, true] {
        let run = unique_run();
        let a = BusNode::open(run, 0).expect("a");
        let b = BusNode::open(run, 1).expect("b");
        let mut out = a.lane_publisher::<Coordination>().expect("out");
        if direct {
            out.open_direct(&a, agent_bit(1)).expect("direct lane");
        }
        let mut inbox = b.lane_inbox::<Coordination>(agent_bit(0)).expect("inbox");
        let t = SimTime(0);
        out.send(&Coordination::Heartbeat { tick: 0 }, agent_bit(1), t, t).unwrap();
        assert_eq!(inbox.poll(WakeHint::EVERYTHING).unwrap(), 1);
        let spec = if direct { bus::services::COORDINATION_TO } else { bus::services::COORDINATION_LANE };
        let queue = spec.buffer_size.of(1) as u64;
        for i in 0..queue + 44 {
            out.send(&Coordination::Heartbeat { tick: i }, agent_bit(1), t, t).unwrap();
        }
        assert_eq!(inbox.poll(WakeHint::EVERYTHING).unwrap() as u64, queue);
        assert_eq!(
            inbox.overflowed(),
            44,
            "direct {direct}: the oldest samples beyond the queue were dropped"
        );
        drop((out, inbox, a, b));
        assert_run_left_nothing(run);
    }
}

/// Agent 0 publishing coordination, with direct lanes to agents 1 and 2, and their inboxes.
struct Trio {
    out: Publisher<Coordination>,
    inbox_b: bus::Inbox<Coordination>,
    inbox_c: bus::Inbox<Coordination>,
    injector: FaultInjector,
    /// Dropped last (after every port).
    nodes: [BusNode; 3],
}

impl Trio {
    fn open(run: u64) -> Trio {
        let nodes = [0, 1, 2].map(|me| BusNode::open(run, me).expect("node"));
        let mut out = nodes[0].lane_publisher::<Coordination>().expect("out");
        out.open_direct(&nodes[0], agent_bit(1) | agent_bit(2)).expect("direct lanes");
        let inbox_b = nodes[1].lane_inbox::<Coordination>(agent_bit(0)).expect("inbox b");
        let inbox_c = nodes[2].lane_inbox::<Coordination>(agent_bit(0)).expect("inbox c");
        let injector = FaultInjector::new(&FaultModel::none(), 1, 0);
        Trio { out, inbox_b, inbox_c, injector, nodes }
    }
}

#[test]
fn a_unicast_goes_on_the_receivers_direct_lane_only_and_keeps_the_delivery_order() {
    let run = unique_run();
    let Trio { mut out, mut inbox_b, mut inbox_c, mut injector, nodes } = Trio::open(run);
    let (t0, t1) = (SimTime(0), SimTime(TICK_US));
    let announce = Coordination::Announce { task: 4, attempt: 1, offer: 9.0 };
    let ack = Coordination::Ack { task: 4, to: 1, round: 1 };
    let sent = out.send_with_faults(&mut injector, &announce, agent_bit(1) | agent_bit(2), t0, t1).unwrap();
    assert_eq!(sent.hint, WakeHint::from_agent(0), "on the sender's own broadcast lane");
    let sent = out.send_with_faults(&mut injector, &ack, agent_bit(1), t0, t1).unwrap();
    assert_eq!((sent.hint, sent.delivered_to), (WakeHint::DIRECT, agent_bit(1)));
    // A poll limited to the broadcast queue leaves the unicast queued on the direct lane.
    assert_eq!(inbox_b.poll(WakeHint::from_agent(0)).unwrap(), 1);
    assert_eq!(inbox_b.poll(WakeHint::DIRECT).unwrap(), 1);
    let mut order = Vec::new();
    inbox_b.drain_ready(t1, WakeHint::EVERYTHING, |m| order.push((m.header.seq, m.payload))).unwrap();
    assert_eq!(order, vec![(1, announce), (2, ack)], "one sequence number across both lanes");
    // The other receiver never even sees the unicast: only the announce reaches its queues.
    assert_eq!(inbox_c.poll(WakeHint::EVERYTHING).unwrap(), 1);
    assert_eq!(inbox_c.counters().received(MessageKind::Ack), 0);
    assert_eq!((inbox_b.overflowed(), inbox_c.overflowed()), (0, 0));
    drop((out, inbox_b, inbox_c, nodes));
    assert_run_left_nothing(run);
}

#[test]
fn messages_of_every_size_arrive_intact_in_reused_shared_memory_and_batches() {
    // Samples and inbox slots are reused and only a message's used bytes are copied: a short
    // message written over a long one must still arrive as itself, through iceoryx2.
    let run = unique_run();
    let Trio { mut out, mut inbox_b, inbox_c, mut injector, nodes } = Trio::open(run);
    let arc = |i: u32| WireArc { arc: i, a: i as u64, b: 2 * i as u64, last: 3, phi: 4 };
    let long: Vec<WireArc> = (0..MAX_ARC_OBSERVATIONS as u32).map(|i| arc(i + 100)).collect();
    let messages = [
        Coordination::complete(1, 10, 1.5, &long),
        Coordination::Offer { task: 2, to: 1, round: 3, offer: 4.5 },
        Coordination::complete(3, 30, 2.5, &[arc(7), arc(8)]),
        Coordination::Heartbeat { tick: 5 },
        Coordination::complete(4, 40, 3.5, &long[..5]),
    ];
    let mut batch = bus::Batch::with_capacity(2);
    for round in 0..3u64 {
        let t = SimTime(round * TICK_US);
        for (k, m) in messages.iter().enumerate() {
            // Unicast and broadcast alternate: both lanes carry both sizes.
            let to = if k % 2 == 0 { agent_bit(1) | agent_bit(2) } else { agent_bit(1) };
            out.send_with_faults(&mut injector, m, to, t, t).unwrap();
        }
        batch.clear();
        inbox_b.drain_ready(t, WakeHint::EVERYTHING, |env| batch.push(env)).unwrap();
        let got: Vec<Coordination> = batch.as_slice().iter().map(|e| e.payload).collect();
        assert_eq!(got, messages, "round {round}");
        for env in batch.as_slice() {
            if let Coordination::Complete { count, arcs, task, .. } = env.payload {
                let want: &[WireArc] = match task {
                    1 => &long,
                    3 => &[arc(7), arc(8)],
                    _ => &long[..5],
                };
                assert_eq!(&arcs[..count as usize], want, "task {task}'s arcs");
            }
        }
    }
    assert_eq!(batch.len(), messages.len());
    drop((out, inbox_b, inbox_c, nodes));
    assert_run_left_nothing(run);
}

#[test]
fn an_armed_lane_carries_the_next_message_intact_and_an_idle_arm_leaves_nothing_behind() {
    let run = unique_run();
    let Trio { mut out, mut inbox_b, mut inbox_c, mut injector, nodes } = Trio::open(run);
    let (t0, t1) = (SimTime(0), SimTime(TICK_US));
    let everyone = agent_bit(1) | agent_bit(2);
    // Arming an armed lane loans nothing more: iceoryx2 would refuse the fifth loan.
    for _ in 0..10 {
        out.arm(everyone).expect("arm the broadcast lane");
        out.arm(agent_bit(1)).expect("arm the lane to b");
    }
    let announce = Coordination::Announce { task: 4, attempt: 1, offer: 9.0 };
    let ack = Coordination::Ack { task: 4, to: 1, round: 1 };
    for round in 0..50 {
        out.send_with_faults(&mut injector, &announce, everyone, t0, t1).unwrap();
        out.send_with_faults(&mut injector, &ack, agent_bit(1), t0, t1).unwrap();
        // Every other round the lanes are re-armed while idle, as the agents do.
        if round % 2 == 0 {
            out.arm(everyone).unwrap();
            out.arm(agent_bit(1)).unwrap();
        }
        let mut got_b = Vec::new();
        inbox_b.drain_ready(t1, WakeHint::EVERYTHING, |m| got_b.push((m.header.sender, m.payload))).unwrap();
        assert_eq!(got_b, vec![(0, announce), (0, ack)], "round {round}: b gets both, intact, in order");
        let mut got_c = Vec::new();
        inbox_c.drain_ready(t1, WakeHint::EVERYTHING, |m| got_c.push(m.payload)).unwrap();
        assert_eq!(got_c, vec![announce], "round {round}: c gets the announce only");
    }
    assert_eq!((inbox_b.overflowed(), inbox_c.overflowed()), (0, 0));
    // The lanes are armed when the publisher goes: its loans go back with it.
    drop((out, inbox_b, inbox_c, nodes));
    assert_run_left_nothing(run);
}

#[test]
fn a_wake_up_carries_the_lanes_the_notifiers_named() {
    let run = unique_run();
    let sleeper = BusNode::open(run, 3).expect("node");
    let waker = BusNode::open(run, 4).expect("node");
    let mut wakers = waker.wakers();
    let mut waiter = sleeper.waiter(false).expect("waiter");
    let wait = |waiter: &mut Waiter| {
        assert_eq!(waiter.wait(Duration::from_secs(5)).expect("wait"), WaitOutcome::Woken);
        waiter.hint()
    };
    wakers.wake_agents(&waker, agent_bit(3), WakeHint::DIRECT).expect("wake");
    assert_eq!(wait(&mut waiter), WakeHint::DIRECT);
    wakers.wake_agents(&waker, agent_bit(3), WakeHint::DIRECT).expect("wake");
    wakers.wake_agents(&waker, agent_bit(3), WakeHint::BROADCAST).expect("wake");
    let both = wait(&mut waiter);
    assert!(both.direct() && both.broadcast() && !both.everything());
    // A plain wake-up (the world's, the harness's) names nothing: poll everything.
    wakers.wake_agents(&waker, agent_bit(3), WakeHint::DIRECT).expect("wake");
    wakers.wake(&waker, 3).expect("wake");
    assert_eq!(wait(&mut waiter), WakeHint::EVERYTHING);
    assert_eq!(waiter.wait(Duration::from_millis(10)).expect("wait"), WaitOutcome::Timeout);
    assert_eq!(waiter.hint(), WakeHint::EVERYTHING);
    drop((wakers, waiter, sleeper, waker));
    assert_run_left_nothing(run);
}

/// An agent's broadcasts go on its broadcast lane (agent id modulo the lane count): a receiver's poll
/// hinted with one sender reads that sender's lane only, the release order is the same whichever
/// lanes were polled first, and an inbox hears only the lanes of the agents it was opened for.
#[test]
fn an_agents_broadcast_goes_on_its_lane_and_a_hinted_poll_reads_only_the_named_senders_lanes() {
    let run = unique_run();
    // Agent `sharer` is on a's lane.
    let sharer = bus::services::BROADCAST_LANES;
    let nodes = [0, 1, 2, sharer].map(|me| BusNode::open(run, me).expect("node"));
    let mut out_a = nodes[0].lane_publisher::<Coordination>().expect("out a");
    let mut out_b = nodes[1].lane_publisher::<Coordination>().expect("out b");
    let mut out_i = nodes[3].lane_publisher::<Coordination>().expect("out i");
    let mut inbox = nodes[2].lane_inbox::<Coordination>(agent_bit(0) | agent_bit(1)).expect("inbox");
    let mut deaf_to_b = nodes[2].lane_inbox::<Coordination>(agent_bit(0)).expect("inbox for a only");
    let mut injector = FaultInjector::new(&FaultModel::none(), 1, 0);
    let (t0, t1) = (SimTime(0), SimTime(TICK_US));
    let everyone = agent_bit(0) | agent_bit(1) | agent_bit(2) | agent_bit(sharer);
    let from_a = Coordination::Announce { task: 1, attempt: 1, offer: 1.0 };
    let from_b = Coordination::Announce { task: 2, attempt: 1, offer: 2.0 };
    let sent = out_b.send_with_faults(&mut injector, &from_b, everyone & !agent_bit(1), t0, t1).unwrap();
    assert_eq!(sent.hint, WakeHint::from_agent(1));
    assert_eq!(sent.hint.senders(), agent_bit(1));
    out_a.send_with_faults(&mut injector, &from_a, everyone & !agent_bit(0), t0, t1).unwrap();
    // Neither the shared service nor the direct lane holds them; each sender's lane holds its own.
    assert_eq!(inbox.poll(WakeHint::BROADCAST.union(WakeHint::DIRECT)).unwrap(), 0);
    assert_eq!(inbox.poll(WakeHint::from_agent(0)).unwrap(), 1, "a's lane: a's announce only");
    assert_eq!(inbox.poll(WakeHint::from_agent(0)).unwrap(), 0);
    assert_eq!(inbox.poll(WakeHint::from_agent(1)).unwrap(), 1, "b's lane");
    let mut order = Vec::new();
    inbox.drain_ready(t1, WakeHint::EVERYTHING, |m| order.push(m.payload)).unwrap();
    assert_eq!(order, vec![from_a, from_b], "released by (time, sender), not by poll order");
    assert_eq!(
        deaf_to_b.poll(WakeHint::EVERYTHING).unwrap(),
        1,
        "an inbox opened for a alone hears a's lane alone"
    );
    assert_eq!(deaf_to_b.counters().received(MessageKind::TaskRequest), 1);
    // The sharer is heard on a's lane, by a poll for either sender.
    let from_i = Coordination::Announce { task: 3, attempt: 1, offer: 3.0 };
    out_i.send_with_faults(&mut injector, &from_i, everyone & !agent_bit(sharer), t0, t1).unwrap();
    out_a.send_with_faults(&mut injector, &from_a, everyone & !agent_bit(0), t1, t1).unwrap();
    assert_eq!(inbox.poll(WakeHint::from_agent(1)).unwrap(), 0, "b's lane is empty");
    assert_eq!(inbox.poll(WakeHint::from_agent(sharer)).unwrap(), 2, "one lane, both senders");
    let mut order = Vec::new();
    inbox.drain_ready(t1, WakeHint::EVERYTHING, |m| order.push((m.header.sender, m.payload))).unwrap();
    assert_eq!(order, vec![(0, from_a), (sharer, from_i)]);
    assert_eq!((inbox.overflowed(), deaf_to_b.overflowed()), (0, 0));
    drop((out_a, out_b, out_i, inbox, deaf_to_b, nodes));
    assert_run_left_nothing(run);
}

/// Which agents' broadcast lanes a wake-up names travels in the presence table (an event id
/// cannot hold 64 bits): a waiter taking part gets exactly the senders; without the table the
/// wake-up says "everything".
#[test]
fn a_wake_up_names_the_agents_whose_broadcast_lanes_were_posted() {
    let run = unique_run();
    let sleeper = BusNode::open(run, 3).expect("node");
    let senders = [4, 5, 6].map(|me| BusNode::open(run, me).expect("node"));
    let presence = sleeper.presence().expect("presence table");
    let wait = |waiter: &mut Waiter| {
        assert_eq!(waiter.wait(Duration::from_secs(5)).expect("wait"), WaitOutcome::Woken);
        waiter.hint()
    };
    {
        let mut waiter = sleeper.waiter(false).expect("waiter");
        let mut wakers: Vec<Wakers> = senders.iter().map(|n| n.wakers()).collect();
        for w in &mut wakers {
            w.use_presence(presence.clone());
        }
        waiter.take_part(presence.clone(), 3);
        for (i, (w, node)) in wakers.iter_mut().zip(&senders).enumerate().take(2) {
            w.wake_agents(node, agent_bit(3), WakeHint::from_agent(4 + i as u32)).expect("wake");
        }
        let hint = wait(&mut waiter);
        assert_eq!(hint.senders(), agent_bit(4) | agent_bit(5), "{hint:?}");
        assert!(!hint.everything() && !hint.broadcast() && !hint.direct());
        // Taken once: the next wake-up names only its own sender.
        wakers[2].wake_agents(&senders[2], agent_bit(3), WakeHint::from_agent(6)).expect("wake");
        assert_eq!(wait(&mut waiter).senders(), agent_bit(6));
        // It took the posts before draining its listener: the notifications they answered
        // wake it once more, naming no sender.
        assert_eq!(wait(&mut waiter).senders(), AgentSet::EMPTY);
        assert_eq!(waiter.wait(Duration::from_millis(10)).expect("wait"), WaitOutcome::Timeout);
    }
    // Neither side on the table: the event id cannot name the senders, so it asks for everything.
    let mut waiter = sleeper.waiter(false).expect("waiter");
    let mut wakers = senders[0].wakers();
    wakers.wake_agents(&senders[0], agent_bit(3), WakeHint::from_agent(4)).expect("wake");
    assert_eq!(wait(&mut waiter), WakeHint::EVERYTHING);
    drop((wakers, waiter, presence, sleeper, senders));
    assert_run_left_nothing(run);
}

/// One lockstep exchange with loss, jitter, duplication and reordering; returns the receiving
/// agent's digest of what it was handed, when.
fn faulty_exchange(seed: u64) -> u64 {
    let run = unique_run();
    let agent = Agent::spawn(run, 6);
    let mut world = World::new(run);
    world.step(&[6], false);
    let config: FaultConfig = toml::from_str(
        "[[rules]]\nloss = { model = \"gilbert-elliott\", p_good_to_bad = 0.1, p_bad_to_good = 0.3 }\n\
         latency = { fixed = \"150ms\", jitter = { model = \"normal\", std = \"80ms\" } }\n\
         duplicate = 0.05\nreorder = 0.1\n",
    )
    .expect("toml");
    let mut injector = FaultInjector::new(&model(config), seed, WORLD);
    for t in 0..30u32 {
        for i in 0..10u32 {
            world.send(&mut injector, &Coordination::TargetReached { vertex: t * 10 + i }, agent_bit(6));
        }
        world.step(&[6], false);
    }
    for _ in 0..8 {
        world.step(&[6], false);
    }
    world.step(&[6], true);
    let stats = agent.finish();
    let c = injector.counters().total;
    assert_eq!(stats.received, c.sent - c.dropped + c.duplicated);
    drop(world);
    assert_run_left_nothing(run);
    stats.digest
}

#[test]
fn the_same_seed_gives_the_same_deliveries_in_the_same_order_across_processes() {
    let a = faulty_exchange(21);
    assert_eq!(a, faulty_exchange(21), "same seed, same deliveries, however the OS schedules");
    assert_ne!(a, faulty_exchange(22), "another seed gives other faults");
}

#[test]
fn a_fragmented_message_meets_one_fault_plan_and_arrives_whole_or_not_at_all() {
    use bus::fragment::{Joined, Joiner, Parts, split_complete};
    let run = unique_run();
    let Trio { mut out, mut inbox_b, mut inbox_c, nodes, .. } = Trio::open(run);
    // Loss, duplicates and reordering delays, the same seed twice: one injector for the
    // fragmented sends, one for single samples of the same kinds.
    let faults = model(FaultConfig {
        rules: vec![bus::faults::FaultRule {
            loss: Some(bus::faults::LossModel::Bernoulli { p: 0.4 }),
            duplicate: 0.3,
            reorder: 0.2,
            ..Default::default()
        }],
    });
    let mut injector = FaultInjector::new(&faults, 9, 0);
    let mut single = FaultInjector::new(&faults, 9, 0);
    let arc = |i: usize| WireArc { arc: i as u32, a: i as u64, b: 2 * i as u64, last: 3, phi: 4 };
    let mut parts = Parts::with_capacity(1);
    let (mut joiner_b, mut joiner_c) = (Joiner::new(), Joiner::new());
    let mut whole = [0u64; 2];
    let everyone = agent_bit(1) | agent_bit(2);
    for k in 0..60u32 {
        let t = SimTime(u64::from(k) * TICK_US);
        split_complete(k, 7, 1.5, 100, arc, &mut parts);
        assert_eq!(parts.as_slice().len(), 4);
        let report = out.send_parts_with_faults(&mut injector, parts.as_slice(), everyone, t, t).unwrap();
        assert_eq!(report.samples % 4, 0, "every plan entry publishes every part");
        // The same fates as a one-sample message: one plan per message, the same draws.
        let small = Coordination::complete(k, 7, 1.5, &[arc(0)]);
        let expected = out.send_with_faults(&mut single, &small, everyone, t, t).unwrap();
        assert_eq!(report.delivered_to, expected.delivered_to, "message {k}");
        assert_eq!(report.samples, 4 * expected.samples, "message {k}");
        let later = SimTime(t.micros() + 10 * TICK_US);
        for (i, (inbox, joiner)) in
            [(&mut inbox_b, &mut joiner_b), (&mut inbox_c, &mut joiner_c)].into_iter().enumerate()
        {
            inbox
                .drain_ready(later, WakeHint::EVERYTHING, |env| {
                    if let Joined::Completion(c) = joiner.push(env)
                        && c.arcs.len() == 100
                    {
                        assert_eq!(c.arcs, &(0..100).map(arc).collect::<Vec<_>>()[..]);
                        whole[i] += 1;
                    }
                })
                .unwrap();
        }
    }
    let c = injector.counters().kind(MessageKind::TaskComplete);
    assert!(c.dropped > 0 && c.duplicated > 0, "{c:?}");
    // Each receiver got whole messages only: planned deliveries (sent - dropped + duplicated)
    // of the fragmented completions, counted across both receivers.
    let small = single.counters().kind(MessageKind::TaskComplete);
    assert_eq!((c.sent, c.dropped, c.duplicated), (small.sent, small.dropped, small.duplicated));
    assert_eq!(whole[0] + whole[1], c.sent - c.dropped + c.duplicated);
    assert_eq!((joiner_b.discarded(), joiner_c.discarded()), (0, 0));
    assert_eq!((inbox_b.overflowed(), inbox_c.overflowed()), (0, 0));
    drop((out, inbox_b, inbox_c, nodes));
    assert_run_left_nothing(run);
}

#[test]
fn the_relay_delivers_a_whole_tick_of_every_senders_fullest_burst_unchanged() {
    // Every sender fills the world's queue from it on the shared service (its depth) in one
    // tick; the relay holds all of it for every receiver, headers unchanged.
    let run = unique_run();
    let team = 6;
    let world = BusNode::open_in_team(run, team, bus::wire::WORLD).expect("world");
    let mut relay = world.relay::<Coordination>().expect("relay");
    let senders: Vec<_> =
        (0..team as u32 - 1).map(|a| BusNode::open_in_team(run, team, a).expect("agent")).collect();
    let mut outs: Vec<_> = senders.iter().map(|n| n.publisher::<Coordination>().expect("out")).collect();
    let receiver = BusNode::open_in_team(run, team, 5).expect("receiver");
    let mut inbox = receiver.relay_inbox::<Coordination>().expect("relay inbox");
    let burst = bus::services::COORDINATION.buffer_size.of(team) as u64;
    assert!(burst >= 64);
    let t = SimTime(0);
    for (a, out) in outs.iter_mut().enumerate() {
        for i in 0..burst {
            out.send(&Coordination::Heartbeat { tick: 1000 * a as u64 + i }, agent_bit(5), t, t).unwrap();
        }
    }
    let sent = burst * (team as u64 - 1);
    assert_eq!(relay.forward().unwrap() as u64, sent);
    assert_eq!(inbox.poll(WakeHint::EVERYTHING).unwrap() as u64, sent);
    assert_eq!(inbox.overflowed(), 0, "the relay dropped part of the tick");
    let mut seen = Vec::new();
    inbox
        .drain_ready(SimTime(1), WakeHint::NONE, |e| seen.push((e.header.sender, e.header.seq, e.payload)))
        .unwrap();
    assert_eq!(seen.len() as u64, sent);
    // (delivery, sender, seq) order, each sender's samples as it numbered them
    for w in seen.windows(2) {
        assert!((w[0].0, w[0].1) < (w[1].0, w[1].1));
    }
    assert!(matches!(seen[0].2, Coordination::Heartbeat { tick: 0 }));
    drop((inbox, outs, relay, senders, receiver, world));
    assert_run_left_nothing(run);
}
