//! The observer feed loses nothing: a recorder that is away while the world publishes more
//! control ticks than its queue holds still reads every one, in order, because the world waits
//! for its progress report; a recorder that never reads is given up on after the patience.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use bus::BusNode;
use bus::services::OBSERVER_POSES;
use bus::wire::{ALL_AGENTS, ClockTick, RECORDER, RobotPoses, WORLD};
use scenario::SimTime;
use world::observer::{ObserverFeed, PATIENCE};

fn unique_run() -> u64 {
    static COUNTER: AtomicU64 = AtomicU64::new(1);
    (u64::from(std::process::id()) << 12) | (0x900 + COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// The world's side on its own thread: `total` control ticks; returns how long it took.
fn publish(run: u64, total: u64) -> std::thread::JoinHandle<Duration> {
    std::thread::spawn(move || {
        let bus = BusNode::open_in_team(run, 1, WORLD).expect("world node");
        let mut feed = ObserverFeed::open(&bus).expect("observer feed");
        let started = Instant::now();
        let mut poses = RobotPoses::default();
        for tick in 0..total {
            poses.tick = tick;
            feed.send(&poses, SimTime(tick)).expect("send");
        }
        let took = started.elapsed();
        // the world's node lives on until its poses are read, as a running world's does
        std::thread::sleep(Duration::from_millis(500));
        took
    })
}

#[test]
fn a_recorder_that_falls_a_whole_queue_behind_still_reads_every_tick() {
    let run = unique_run();
    let node = BusNode::open_in_team(run, 1, RECORDER).expect("recorder node");
    let mut poses = node.observer_poses_subscriber().expect("observer subscriber");
    let mut progress = node.observer_ack_publisher().expect("progress publisher");
    let total = OBSERVER_POSES.buffer_size.of(1) as u64 * 2;
    let world = publish(run, total);
    std::thread::sleep(Duration::from_millis(300)); // descheduled: the queue fills up
    let (mut read, deadline) = (0, Instant::now() + Duration::from_secs(20));
    while read < total && Instant::now() < deadline {
        let before = read;
        while let Some(s) = poses.receive().expect("receive") {
            assert_eq!(s.payload().payload.tick, read, "ticks in order, none lost");
            read += 1;
        }
        if read != before {
            let p = ClockTick { tick: read, ..ClockTick::default() };
            progress.send(&p, ALL_AGENTS, SimTime::ZERO, SimTime::ZERO).expect("progress");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let took = world.join().expect("world thread");
    assert_eq!(read, total, "every control tick reached the recorder");
    assert!(took >= Duration::from_millis(250), "the world waited for the recorder: {took:?}");
    drop((poses, progress, node));
    let _ = bus::cleanup::remove_run(run);
}

#[test]
fn a_recorder_that_never_reads_holds_the_world_back_once_for_the_patience_only() {
    let run = unique_run();
    let node = BusNode::open_in_team(run, 1, RECORDER).expect("recorder node");
    let _poses = node.observer_poses_subscriber().expect("observer subscriber");
    let took = publish(run, OBSERVER_POSES.buffer_size.of(1) as u64 * 3).join().expect("world thread");
    assert!(took >= PATIENCE, "it waited: {took:?}");
    assert!(took < PATIENCE * 3, "once, not per tick: {took:?}");
    drop((_poses, node));
    let _ = bus::cleanup::remove_run(run);
}
