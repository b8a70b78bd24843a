//! A small agent-like child process for the bus's multi-process tests and the raw baseline.
//!
//! Roles:
//! - `bus-peer agent --run R --me ID [--team N]`: lockstep agent opening every endpoint an agent
//!   process has: on every clock tick it drains its coordination inbox at the tick's sim time,
//!   reads the newest pose and its scan, (with `--team N`) opens its direct coordination lanes
//!   to the other N-1 agents and broadcasts one announce to them, replies tick-done and wakes
//!   the world; on the final tick (or SIGTERM) it
//!   prints one `stats ...` line and exits 0.
//! - `bus-peer pong --run R [--spin]`: the raw ping-pong echo peer.
//! - `bus-peer fanout-leaf --run R --leaves N [--spin]`: one raw fan-out leaf.
//! - `bus-peer notifier --run R --me ID --target T --for-ms MS`: wakes participant T in a tight loop
//!   for MS milliseconds (the lost-wake-up stress test), then exits.
//! - `bus-peer cleanup [--run R]`: remove what dead processes left of run R (or of every run
//!   without a live process) and list what is left.

use std::process::ExitCode;
use std::time::Duration;

use bus::faults::{FaultInjector, FaultModel, MessageKind};
use bus::raw::{RawOptions, run_fanout_leaf, run_pong};
use bus::wire::{
    AgentSet, ClockTick, Coordination, IdlenessBroadcast, MAX_AGENTS, Payload, RobotPoses, TickDone,
    VelocityCommand, WORLD, agent_bit,
};
use bus::{BusError, BusNode, WaitOutcome, WakeHint};
use scenario::time::SimTime;

const USAGE: &str = "usage: bus-peer agent --run R --me ID [--team N] | pong --run R [--spin] | fanout-leaf --run R --leaves N [--spin] | notifier --run R --me ID --target T --for-ms MS | presence-pong --run R --me ID --target T | cleanup [--run R]";

struct Args {
    role: String,
    run: Option<u64>,
    me: u32,
    leaves: usize,
    team: u32,
    spin: bool,
    target: u32,
    for_ms: u64,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let role = it.next().ok_or(USAGE)?;
    let mut args = Args { role, run: None, me: 0, leaves: 1, team: 0, spin: false, target: 0, for_ms: 0 };
    while let Some(flag) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match flag.as_str() {
            "--run" => args.run = Some(value("--run")?.parse().map_err(|_| "--run: not a number")?),
            "--me" => args.me = value("--me")?.parse().map_err(|_| "--me: not a number")?,
            "--leaves" => args.leaves = value("--leaves")?.parse().map_err(|_| "--leaves: not a number")?,
            "--team" => args.team = value("--team")?.parse().map_err(|_| "--team: not a number")?,
            "--target" => args.target = value("--target")?.parse().map_err(|_| "--target: not a number")?,
            "--for-ms" => args.for_ms = value("--for-ms")?.parse().map_err(|_| "--for-ms: not a number")?,
            "--spin" => args.spin = true,
            other => return Err(format!("unknown option '{other}'\n{USAGE}")),
        }
    }
    if args.run.is_none() && args.role != "cleanup" {
        return Err(format!("--run is required\n{USAGE}"));
    }
    Ok(args)
}

#[derive(Default)]
struct Stats {
    per_kind: [u64; MessageKind::COUNT],
    received: u64,
    early: u64,
    min_lag_us: u64,
    max_late_us: u64,
    ticks: u64,
    poses: u64,
    scans: u64,
    overflowed: u64,
    /// FNV-1a digest of every released message, in release order (determinism checks).
    digest: u64,
}

impl Stats {
    fn line(&self, why: &str) -> String {
        let kinds: Vec<String> = MessageKind::ALL
            .iter()
            .filter(|k| self.per_kind[k.index()] > 0)
            .map(|k| format!("{}:{}", k.name(), self.per_kind[k.index()]))
            .collect();
        format!(
            "stats end={why} received={} early={} min_lag_us={} max_late_us={} ticks={} poses={} scans={} overflowed={} digest={} kinds={}",
            self.received,
            self.early,
            if self.received == 0 { 0 } else { self.min_lag_us },
            self.max_late_us,
            self.ticks,
            self.poses,
            self.scans,
            self.overflowed,
            self.digest,
            kinds.join(",")
        )
    }
}

fn agent(run: u64, me: u32, team: u32) -> Result<(), BusError> {
    // Without `--team`, the services are sized for the largest team, as the tests' own nodes.
    let bus = match team {
        0 => BusNode::open(run, me)?,
        n => BusNode::open_in_team(run, n as usize, me)?,
    };
    let mut clock = bus.subscriber::<ClockTick>()?;
    let mut done = bus.publisher::<TickDone>()?;
    let mut coord_out = bus.lane_publisher::<Coordination>()?;
    let mut poses = bus.subscriber::<RobotPoses>()?;
    let mut scan = bus.scan_subscriber(me)?;
    let _commands = bus.publisher::<VelocityCommand>()?;
    let _idleness_out = bus.publisher::<IdlenessBroadcast>()?;
    let mut injector = FaultInjector::new(&FaultModel::none(), 1, me);
    let team_mask = if team == 0 { AgentSet::first(MAX_AGENTS) } else { AgentSet::first(team as usize) };
    let mut inbox = bus.lane_inbox::<Coordination>(team_mask)?;
    let _idleness_in = bus.inbox::<IdlenessBroadcast>()?;
    let others = if team == 0 { AgentSet::EMPTY } else { team_mask.without(agent_bit(me)) };
    coord_out.open_direct(&bus, others)?;
    let mut waiter = bus.waiter(false)?;
    let mut wakers = bus.wakers();
    wakers.prepare(&bus, WORLD)?;
    let mut stats = Stats { min_lag_us: u64::MAX, digest: 0xcbf2_9ce4_8422_2325, ..Stats::default() };
    println!("ready");
    loop {
        // The first tick comes once the whole team has started: a 64-agent team of these on two
        // loaded CPUs takes tens of seconds to open its endpoints.
        let patience = Duration::from_secs(if stats.ticks == 0 { 120 } else { 20 });
        match waiter.wait(patience)? {
            WaitOutcome::Shutdown => {
                println!("{}", stats.line("shutdown"));
                return Ok(());
            }
            WaitOutcome::Timeout => {
                println!("{}", stats.line("timeout"));
                return Err(BusError::new("agent", format!("no clock tick for {} s", patience.as_secs())));
            }
            WaitOutcome::Woken => {}
        }
        while let Some(sample) = clock.receive()? {
            let tick = sample.payload().payload;
            let now = SimTime(tick.sim_time_us);
            inbox.drain_ready(now, WakeHint::EVERYTHING, |m| {
                stats.received += 1;
                stats.per_kind[m.payload.kind().index()] += 1;
                let h = &m.header;
                let fields = [u64::from(h.sender), h.seq, h.deliver_at_us, u64::from(h.copy), now.micros()];
                for byte in fields.iter().flat_map(|f| f.to_le_bytes()) {
                    stats.digest = (stats.digest ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
                }
                if h.deliver_at_us > now.micros() {
                    stats.early += 1;
                }
                stats.min_lag_us = stats.min_lag_us.min(now.micros().saturating_sub(h.sent_at_us));
                stats.max_late_us = stats.max_late_us.max(now.micros().saturating_sub(h.deliver_at_us));
            })?;
            stats.ticks += 1;
            stats.overflowed = inbox.overflowed();
            if poses.latest()?.is_some() {
                stats.poses += 1;
            }
            if scan.latest()?.is_some_and(|s| s.payload().payload.agent == me) {
                stats.scans += 1;
            }
            if !others.is_empty() && !tick.is_final {
                let announce = Coordination::Announce { task: me, attempt: tick.tick as u32, offer: 1.0 };
                let next = SimTime(now.micros() + 1);
                coord_out.send_with_faults(&mut injector, &announce, others, now, next)?;
            }
            done.send(&TickDone { agent: me, tick: tick.tick }, AgentSet::EMPTY, now, now)?;
            wakers.wake(&bus, WORLD)?;
            if tick.is_final {
                println!("{}", stats.line("final"));
                return Ok(());
            }
        }
    }
}

/// Wake `target` as fast as possible for `for_ms` milliseconds.
fn notifier(run: u64, me: u32, target: u32, for_ms: u64) -> Result<(), BusError> {
    let bus = BusNode::open(run, me)?;
    let mut wakers = bus.wakers();
    wakers.prepare(&bus, target)?;
    println!("ready");
    let end = std::time::Instant::now() + Duration::from_millis(for_ms);
    while std::time::Instant::now() < end {
        wakers.wake(&bus, target)?;
        std::thread::yield_now();
    }
    Ok(())
}

/// Echo every clock tick from `target` as a tick-done, through the run's presence table (a
/// wake-up only when the pinger sleeps), until the final tick or 10 s of silence; prints how
/// many replies found the pinger awake (`skipped N`).
fn presence_pong(run: u64, me: u32, target: u32) -> Result<(), BusError> {
    let bus = BusNode::open(run, me)?;
    let presence = bus.presence()?;
    let mut waiter = bus.waiter(false)?;
    waiter.take_part(presence.clone(), me);
    let mut wakers = bus.wakers();
    wakers.use_presence(presence.clone());
    let mut skipped = 0u64;
    wakers.prepare(&bus, target)?;
    let mut ticks = bus.subscriber::<ClockTick>()?;
    let mut done = bus.publisher::<TickDone>()?;
    println!("ready");
    let mut spin = 0u64;
    loop {
        if waiter.wait_coarse(Duration::from_secs(10))? != WaitOutcome::Woken {
            return Err(BusError::new("presence-pong", "no tick for 10 s"));
        }
        while let Some(s) = ticks.receive()? {
            let tick = s.payload().payload;
            if tick.is_final {
                println!("skipped {skipped}");
                return Ok(());
            }
            // Uneven work before the reply, so that the pinger is sometimes still awake.
            busy_pause(&mut spin);
            let now = SimTime(tick.sim_time_us);
            done.send(&TickDone { agent: me, tick: tick.tick }, AgentSet::EMPTY, now, now)?;
            skipped += u64::from(!presence.post(target, WakeHint::NONE));
            wakers.wake(&bus, target)?;
            // And after it, so that the next tick is often posted while the pong is still
            // awake, before its next wait: taken at that wait's entry, before any system call.
            busy_pause(&mut spin);
        }
    }
}

/// Busy for 0-20 us, drawn from the LCG state `spin` (deterministic, no allocation).
fn busy_pause(spin: &mut u64) {
    *spin = spin.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let until = std::time::Instant::now() + Duration::from_nanos((*spin >> 33) % 20_000);
    while std::time::Instant::now() < until {}
}

fn cleanup(run: Option<u64>) -> Result<(), BusError> {
    match run {
        Some(run) => {
            let report = bus::cleanup::cleanup_dead_nodes(run)?;
            println!("run {run}: {report:?}");
            for path in bus::cleanup::remove_run(run)? {
                println!("left: {}", path.display());
            }
        }
        None => println!("{:?}", bus::cleanup::cleanup_stale_runs()?),
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bus-peer: {e}");
            return ExitCode::from(2);
        }
    };
    let run = args.run.unwrap_or(0);
    let options = RawOptions { run_id: run, iterations: 0, warmup: 0, spin: args.spin };
    let result = match args.role.as_str() {
        "agent" => agent(run, args.me, args.team),
        "cleanup" => cleanup(args.run),
        "notifier" => notifier(run, args.me, args.target, args.for_ms),
        "presence-pong" => presence_pong(run, args.me, args.target),
        "pong" => run_pong(&options),
        "fanout-leaf" => run_fanout_leaf(&options, args.leaves),
        other => {
            eprintln!("bus-peer: unknown role '{other}'\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bus-peer: {e}");
            ExitCode::FAILURE
        }
    }
}
