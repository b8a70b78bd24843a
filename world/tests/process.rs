//! The world binary over the bus with stand-in agents (threads of this test, one bus node each):
//! the lockstep protocol runs to the end, scans and poses arrive, a dead agent is dropped and
//! the world goes on, and two runs with the same seed write identical results.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread;
use std::time::Duration;

use bus::wire::{AgentSet, ClockTick, LaserScan, RobotPoses, TickDone, VelocityCommand, WORLD};
use bus::{BusNode, WaitOutcome};
use scenario::SimTime;

fn unique_run() -> u64 {
    static COUNTER: AtomicU64 = AtomicU64::new(1);
    (u64::from(std::process::id()) << 12) | 0x800 | COUNTER.fetch_add(1, Ordering::Relaxed)
}

#[derive(Debug, Default, Clone, Copy)]
struct AgentReport {
    control_ticks: u64,
    scans: u64,
    saw_final: bool,
    poses_seen: u64,
}

/// A stand-in agent: answers every control tick with a command (steer away from what the
/// front beams see, its goal the vertex it starts on in grid-test: 0 or 24) and a tick-done;
/// quits (dropping its node) at `die_at_s` if given.
fn agent(run: u64, me: u32, die_at_s: Option<f64>, pace: Duration) -> AgentReport {
    // The world's team (`--agents 2`): every process of a run sizes its services alike.
    let bus = BusNode::open_in_team(run, 2, me).unwrap();
    let mut clock = bus.subscriber::<ClockTick>().unwrap();
    let mut poses = bus.subscriber::<RobotPoses>().unwrap();
    let mut scans = bus.scan_subscriber(me).unwrap();
    let mut done = bus.publisher::<TickDone>().unwrap();
    let mut cmd = bus.publisher::<VelocityCommand>().unwrap();
    let mut waiter = bus.waiter(false).unwrap();
    let mut wakers = bus.wakers();
    let mut report = AgentReport::default();
    let mut front = 10.0f32;
    let mut last_tick = None;
    loop {
        match waiter.wait(Duration::from_secs(5)).unwrap() {
            WaitOutcome::Shutdown => return report,
            WaitOutcome::Timeout => {
                if !bus::cleanup::participant_alive(run, WORLD) {
                    return report;
                }
            }
            WaitOutcome::Woken => {}
        }
        while let Some(s) = scans.receive().unwrap() {
            let scan = &s.payload().payload;
            let r = scan.ranges();
            let mid = r.len() / 2;
            front =
                r[mid.saturating_sub(20)..(mid + 20).min(r.len())].iter().copied().fold(f32::MAX, f32::min);
            assert_eq!(scan.agent, me);
            report.scans += 1;
        }
        if poses.latest().unwrap().is_some() {
            report.poses_seen += 1;
        }
        while let Some(t) = clock.receive().unwrap() {
            let tick = t.payload().payload;
            let now = SimTime(tick.sim_time_us);
            if last_tick.is_some_and(|l| tick.tick <= l) && !tick.is_final {
                continue; // a repeat of a tick already answered
            }
            last_tick = Some(tick.tick);
            if tick.is_final {
                report.saw_final = true;
                done.send(&TickDone { agent: me, tick: tick.tick }, AgentSet::EMPTY, now, now).unwrap();
                wakers.wake(&bus, WORLD).unwrap();
                return report;
            }
            if die_at_s.is_some_and(|d| now.as_secs_f64() >= d) {
                return report; // dropping `bus` removes this agent's node
            }
            report.control_ticks += 1;
            thread::sleep(pace);
            let turn = if front < 1.0 { 1.5 } else { 0.0 };
            let goal = if me == 0 { 0 } else { 24 };
            let c = VelocityCommand { agent: me, vx: 0.4, omega: turn, goal, ..Default::default() };
            cmd.send(&c, AgentSet::EMPTY, now, now).unwrap();
            done.send(&TickDone { agent: me, tick: tick.tick }, AgentSet::EMPTY, now, now).unwrap();
            wakers.wake(&bus, WORLD).unwrap();
        }
    }
}

fn run_world(out: &Path, die: Option<f64>) -> (String, Vec<AgentReport>) {
    run_world_with(out, die, &["--duration", "30s"])
}

fn run_world_with(out: &Path, die: Option<f64>, extra: &[&str]) -> (String, Vec<AgentReport>) {
    let run = unique_run();
    let mut world = Command::new(env!("CARGO_BIN_EXE_world"))
        .args(extra)
        .args(["--embedded", "grid-test", "--agents", "2", "--heartbeat-timeout", "20s", "--run-id"])
        .arg(run.to_string())
        .arg("--out")
        .arg(out)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let a0 = thread::spawn(move || agent(run, 0, None, Duration::ZERO));
    let a1 = thread::spawn(move || agent(run, 1, die, Duration::ZERO));
    let status = world.wait().unwrap();
    let mut stdout = String::new();
    use std::io::Read;
    world.stdout.take().unwrap().read_to_string(&mut stdout).unwrap();
    let reports = vec![a0.join().unwrap(), a1.join().unwrap()];
    assert!(status.success(), "world exited with {status}: {stdout}");
    let left = bus::cleanup::remove_run(run).unwrap();
    assert!(left.is_empty(), "run {run} left {left:?}");
    (stdout, reports)
}

#[test]
fn lockstep_run_with_agents_then_a_dead_agent_is_dropped_deterministically() {
    let base = std::env::temp_dir().join(format!("world-process-{}", std::process::id()));
    let (out, reports) = run_world(&base.join("a"), None);
    assert!(out.contains("0 agents dropped"), "{out}");
    // the goal each agent sends reaches the monitor: it is where the robot is at the first
    // command, so a goal visit follows the start visit at once
    let visits = std::fs::read_to_string(base.join("a").join("visits.csv")).unwrap();
    let rows: Vec<Vec<&str>> = visits.lines().skip(1).map(|l| l.split(',').collect()).collect();
    for (robot, target) in [("0", "0"), ("1", "24")] {
        let kinds: Vec<&str> =
            rows.iter().filter(|r| r[1] == robot && r[2] == target).map(|r| r[5]).collect();
        assert_eq!(kinds, ["start", "goal"], "robot {robot}:\n{visits}");
    }
    for r in &reports {
        assert!(r.saw_final, "{r:?}");
        assert_eq!(r.control_ticks, 300, "30 s at 10 Hz: {r:?}");
        assert!(r.scans >= 250, "10 Hz scans: {r:?}");
        assert!(r.poses_seen > 0);
    }
    // agent 1 quits at 10 s: the world drops it and finishes the run
    let (out_b, rb) = run_world(&base.join("b"), Some(10.0));
    assert!(out_b.contains("1 agents dropped"), "{out_b}");
    assert!(rb[0].saw_final && rb[0].control_ticks == 300, "{rb:?}");
    assert_eq!(rb[1].control_ticks, 100);
    let (_, _) = run_world(&base.join("c"), Some(10.0));
    for f in ["visits.csv", "timeseries.csv", "world.json"] {
        let b = std::fs::read_to_string(base.join("b").join(f)).unwrap();
        let c = std::fs::read_to_string(base.join("c").join(f)).unwrap();
        assert_eq!(b, c, "{f} differs between two lockstep runs with the same seed");
    }
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn a_restarted_agent_rejoins_the_run() {
    let run = unique_run();
    let dir = std::env::temp_dir().join(format!("world-rejoin-{}", std::process::id()));
    let mut world = Command::new(env!("CARGO_BIN_EXE_world"))
        .args(["--embedded", "grid-test", "--agents", "2", "--duration", "30s", "--run-id"])
        .arg(run.to_string())
        .arg("--out")
        .arg(&dir)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // agent 0 answers slowly so the run lasts while agent 1 restarts
    let a0 = thread::spawn(move || agent(run, 0, None, Duration::from_millis(3)));
    let first = thread::spawn(move || agent(run, 1, Some(10.0), Duration::ZERO));
    // once the world has dropped agent 1, a new process (here: a new node) for agent 1 starts
    let mut stderr = String::new();
    let mut lines = std::io::BufReader::new(world.stderr.take().unwrap());
    let mut second = None;
    loop {
        let mut line = String::new();
        if std::io::BufRead::read_line(&mut lines, &mut line).unwrap() == 0 {
            break;
        }
        if line.contains("agent 1 is gone") && second.is_none() {
            second = Some(thread::spawn(move || agent(run, 1, None, Duration::ZERO)));
        }
        stderr.push_str(&line);
    }
    let status = world.wait().unwrap();
    let first = first.join().unwrap();
    let second = second.expect("agent 1 was never dropped").join().unwrap();
    let r0 = a0.join().unwrap();
    assert!(status.success(), "{stderr}");
    assert!(stderr.contains("agent 1 is gone at 10.000s"), "{stderr}");
    assert!(stderr.contains("agent 1 is back"), "{stderr}");
    assert_eq!(first.control_ticks, 100);
    assert!(second.saw_final && second.control_ticks > 0 && second.control_ticks < 200, "{second:?}");
    assert!(r0.saw_final && r0.control_ticks == 300, "{r0:?}");
    assert!(bus::cleanup::remove_run(run).unwrap().is_empty());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn realtime_run_follows_the_wall_clock_times_the_factor() {
    let dir = std::env::temp_dir().join(format!("world-realtime-{}", std::process::id()));
    let t0 = std::time::Instant::now();
    let (out, reports) = run_world_with(&dir, None, &["--duration", "3s", "--clock", "realtime:10"]);
    let wall = t0.elapsed().as_secs_f64();
    assert!(wall >= 0.3, "3 s at 10x real time cannot take {wall} s");
    assert!(wall < 5.0, "took {wall} s");
    assert!(out.contains("realtime:10"), "{out}");
    for r in &reports {
        assert!(r.saw_final, "{r:?}");
        assert!(r.control_ticks >= 15 && r.control_ticks <= 30, "{r:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn scan_sample_fits_the_wire() {
    // the largest configured scan must fit the wire's fixed array
    let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
    assert!((s.laser.beams as usize) <= LaserScan::default().ranges.len());
}
