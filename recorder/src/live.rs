//! The recorder's bus side: one node (participant [`bus::wire::RECORDER`]) that subscribes to
//! the trial's streams and writes them as they come.
//!
//! It never takes part in the lockstep: the world's clock does not wait for it, and it wakes
//! on its own every [`POLL`] to drain its queues. Poses come from the world's observer queue
//! (2048 control ticks deep, [`bus::services::OBSERVER_POSES`]); the one thing it sends is how
//! many of them it has read ([`bus::services::OBSERVER_ACK`]), so that the world never gets a
//! whole queue ahead of it and no pose is lost. Coordination queues hold 256 samples per
//! receiver; every sample a full queue dropped shows as a gap in tick numbers or per-lane
//! sequence numbers and is counted ([`crate::Missed`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::time::Duration;

use bus::wire::{
    ALL_AGENTS, ClockTick, Coordination, Envelope, Header, IdlenessBroadcast, LaserScan, MAX_PARTICIPANTS,
    MAX_PEOPLE, PeoplePoses, RECORDER, RobotPoses,
};
use bus::{BusError, BusNode, Publisher, Subscriber};
use foxglove::messages::log::Level;
use scenario::SimTime;

use crate::convert;
use crate::{Missed, RecordMode, RecordSetup, Writer};

/// How often the recorder drains its queues (wall time). At the lockstep rate of a 4-robot team
/// (about 2600 control ticks a second here) that is ~5 ticks a poll, against a 2048-tick queue.
pub const POLL: Duration = Duration::from_millis(2);

/// Largest team whose direct lanes (the unicast offers, awards and bids) the recorder reads.
/// Each lane connects the recorder to every team mate's publisher on it, one open file per
/// connection: team^2 files in the harness (16,384 at 128 agents, over a 20,000-file limit with
/// everything else a run opens). Above it only the broadcasts are recorded, and the recording
/// says so (`recording.json` `direct_lanes`, a line on `/events`).
pub const DIRECT_LANES_UP_TO: usize = 64;

/// Whether a recorder of a team of `team` reads the agents' direct lanes.
pub fn reads_direct_lanes(team: usize) -> bool {
    team <= DIRECT_LANES_UP_TO
}

/// The bus side of a recorder.
struct Ears {
    _node: BusNode,
    poses: Subscriber<RobotPoses>,
    /// How many observer samples it has read, told to the world ([`bus::services::OBSERVER_ACK`]).
    progress: Publisher<ClockTick>,
    poses_read: u64,
    /// Only for a scenario with people.
    people: Option<Subscriber<PeoplePoses>>,
    clock: Subscriber<ClockTick>,
    /// The shared coordination service, then each agent's direct lane.
    coordination: Vec<Subscriber<Coordination>>,
    idleness: Subscriber<IdlenessBroadcast>,
    scans: Vec<Subscriber<LaserScan>>,
}

impl Ears {
    fn open(setup: &RecordSetup) -> Result<Ears, BusError> {
        // The harness handles SIGINT/SIGTERM itself; this node leaves them alone.
        let node = BusNode::open_with_own_signals(setup.run_id, setup.team, RECORDER)?;
        let mut coordination = vec![node.subscriber::<Coordination>()?];
        if reads_direct_lanes(setup.team) {
            for a in 0..setup.team as u32 {
                coordination.extend(node.direct_subscriber::<Coordination>(a)?);
            }
        }
        let scans = match setup.mode {
            RecordMode::Full => {
                (0..setup.team as u32).map(|a| node.scan_subscriber(a)).collect::<Result<_, _>>()?
            }
            _ => Vec::new(),
        };
        let people = match setup.scenario.people.count {
            0 => None,
            _ => Some(node.observer_people_subscriber()?),
        };
        Ok(Ears {
            poses: node.observer_poses_subscriber()?,
            progress: node.observer_ack_publisher()?,
            poses_read: 0,
            people,
            clock: node.subscriber()?,
            coordination,
            idleness: node.subscriber()?,
            scans,
            _node: node,
        })
    }
}

/// Gap counting on one lane: the last per-lane sequence number seen of each sender.
struct Lanes {
    last: Vec<u64>,
}

impl Lanes {
    fn new() -> Self {
        Lanes { last: vec![0; MAX_PARTICIPANTS] }
    }

    /// Samples of `h`'s sender on this lane that never arrived before `h`. A restarted process
    /// numbers its lane from 1 again.
    fn missed_before(&mut self, h: &Header) -> u64 {
        let Some(last) = self.last.get_mut(h.sender as usize) else { return 0 };
        let missed = if h.lane_seq > *last { h.lane_seq - *last - 1 } else { h.lane_seq.saturating_sub(1) };
        *last = h.lane_seq;
        missed
    }
}

/// One sample for `/coordination`.
// Entries of a batch reused poll after poll: same-size values, no box (no allocation) per sample.
#[allow(clippy::large_enum_variant)]
enum Heard {
    Coordination(Envelope<Coordination>),
    /// An idleness table: receivers, vertices in it, the sender's next vertex.
    Idleness(bus::wire::AgentSet, u16, u32),
}

/// What the recorder tracks between polls (allocated once).
struct State {
    missed: Missed,
    /// Next control tick expected on the poses queue.
    next_tick: Option<u64>,
    /// Next control tick expected on the people queue.
    next_people_tick: Option<u64>,
    people: foxglove::messages::SceneUpdate,
    ticks_per_control: u64,
    dt_us: u64,
    alive: Vec<bool>,
    /// Sim time of the newest wall scene written.
    walls_at: SimTime,
    transforms: foxglove::messages::FrameTransforms,
    coordination_lanes: Vec<Lanes>,
    idleness_lanes: Lanes,
    /// Coordination and idleness samples of one poll, written in (sent time, sender, seq)
    /// order: the queues are read one after the other, the topic is one.
    batch: Vec<(u64, u32, u64, Heard)>,
    /// Sim time (us) from which each robot's next scan is recorded; the scan period (us).
    next_scan: Vec<u64>,
    scan_period_us: u64,
    final_seen: bool,
}

/// The recorder thread: subscribe, tell `ready`, record until `stop`, return the open file.
pub(crate) fn run(
    setup: &RecordSetup,
    stop: &AtomicBool,
    ready: Sender<Result<(), String>>,
) -> Result<(Writer, Missed), String> {
    let opened = Ears::open(setup).map_err(|e| format!("recorder: {e}")).and_then(|ears| {
        let writer = Writer::create(setup)?;
        Ok((ears, writer))
    });
    let (mut ears, mut writer) = match opened {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e.clone()));
            return Err(e);
        }
    };
    write_static(&mut writer, setup);
    let sc = &setup.scenario;
    let dt_us = sc.rates.physics_dt().micros().max(1);
    let mut st = State {
        missed: Missed::default(),
        next_tick: None,
        next_people_tick: None,
        people: convert::people_scene((sc.people.count as usize).min(MAX_PEOPLE)),
        ticks_per_control: (sc.rates.control_period().micros() / dt_us).max(1),
        dt_us,
        alive: vec![true; setup.team],
        walls_at: SimTime::ZERO,
        transforms: convert::team_transforms(setup.team),
        coordination_lanes: (0..ears.coordination.len()).map(|_| Lanes::new()).collect(),
        idleness_lanes: Lanes::new(),
        batch: Vec::with_capacity(1024),
        next_scan: vec![0; setup.team],
        scan_period_us: (1e6 / setup.scan_hz.max(1e-3)) as u64,
        final_seen: false,
    };
    loop {
        // Read the flag before draining: whatever was published before the harness set it is
        // drained by this last pass.
        let stopping = stop.load(Ordering::SeqCst);
        drain(&mut ears, &mut writer, &mut st, setup).map_err(|e| format!("recorder: {e}"))?;
        if stopping {
            break;
        }
        std::thread::sleep(POLL);
    }
    Ok((writer, st.missed))
}

/// The topics that do not change: map, patrol graph, robot bodies, walls at t = 0.
fn write_static(w: &mut Writer, setup: &RecordSetup) {
    let sc = &setup.scenario;
    let zero = convert::log_time(SimTime::ZERO);
    w.map.log(&convert::map_grid(&sc.map), zero);
    w.graph.log(&convert::graph_scene(&sc.graph), zero);
    let robots: Vec<(String, f64)> = (0..setup.team)
        .map(|k| {
            let r = sc.robot_for(k);
            (r.name.clone(), r.description.radius_m)
        })
        .collect();
    w.robots.log(&convert::robots_scene(&robots), zero);
    w.walls.log(&convert::walls_scene(&sc.walls, SimTime::ZERO), zero);
    let text = format!(
        "recording ({} mode): scenario '{}', a team of {}, run {}",
        setup.mode.name(),
        sc.name,
        setup.team,
        setup.run_id
    );
    w.events.log(&convert::log(SimTime::ZERO, Level::Info, "recorder", text), zero);
    if !reads_direct_lanes(setup.team) {
        let text = format!(
            "a team above {DIRECT_LANES_UP_TO}: only broadcast coordination is recorded (no offers, awards or bids)"
        );
        w.events.log(&convert::log(SimTime::ZERO, Level::Warning, "recorder", text), zero);
    }
    let people = sc.people.count as usize;
    if people > MAX_PEOPLE {
        let text =
            format!("people: the first {MAX_PEOPLE} of {people} are recorded (the observer feed's limit)");
        w.events.log(&convert::log(SimTime::ZERO, Level::Warning, "recorder", text), zero);
    }
}

fn drain(ears: &mut Ears, w: &mut Writer, st: &mut State, setup: &RecordSetup) -> Result<(), BusError> {
    let read_before = ears.poses_read;
    while let Some(s) = ears.poses.receive()? {
        on_poses(w, st, setup, &s.payload().payload);
        ears.poses_read += 1;
    }
    // People are published right after each tick's poses, so they are drained before the
    // progress is told: the world's wait on the poses bounds the people queue too.
    if let Some(sub) = ears.people.as_mut() {
        while let Some(s) = sub.receive()? {
            on_people(w, st, &s.payload().payload);
        }
    }
    if ears.poses_read != read_before {
        let progress = ClockTick { tick: ears.poses_read, ..ClockTick::default() };
        ears.progress.send(&progress, ALL_AGENTS, SimTime::ZERO, SimTime::ZERO)?;
    }
    while let Some(s) = ears.clock.receive()? {
        st.final_seen |= s.payload().payload.is_final;
    }
    st.batch.clear();
    for (sub, lanes) in ears.coordination.iter_mut().zip(&mut st.coordination_lanes) {
        while let Some(s) = sub.receive()? {
            let env = s.payload();
            st.missed.coordination += lanes.missed_before(&env.header);
            let h = &env.header;
            st.batch.push((h.sent_at_us, h.sender, h.seq, Heard::Coordination(*env)));
        }
    }
    while let Some(s) = ears.idleness.receive()? {
        let env = s.payload();
        let h = &env.header;
        st.missed.idleness += st.idleness_lanes.missed_before(h);
        let heard = Heard::Idleness(h.receivers, env.payload.count, env.payload.next);
        st.batch.push((h.sent_at_us, h.sender, h.seq, heard));
    }
    st.batch.sort_unstable_by_key(|(t, sender, seq, _)| (*t, *sender, *seq));
    for (t, sender, _, heard) in &st.batch {
        let text = match heard {
            Heard::Coordination(env) => {
                convert::coordination_text(*sender, env.header.receivers, &env.payload)
            }
            Heard::Idleness(receivers, count, next) => format!(
                "agent {sender} -> {}: idleness of {count} vertices, next vertex {next}",
                convert::receivers_text(*receivers)
            ),
        };
        let name = format!("agent-{sender}");
        w.coordination.log(&convert::log(SimTime(*t), Level::Info, &name, text), *t * 1000);
    }
    for (k, sub) in ears.scans.iter_mut().enumerate() {
        while let Some(s) = sub.receive()? {
            on_scan(w, st, k, &s.payload().payload, s.payload().header.sent_at_us);
        }
    }
    Ok(())
}

/// One control tick's poses: transforms, a wall scene when a wall moved, and the robots the world
/// dropped or took back since the last tick.
fn on_poses(w: &mut Writer, st: &mut State, setup: &RecordSetup, poses: &RobotPoses) {
    let expected = st.next_tick.unwrap_or(0);
    if poses.tick < expected {
        return; // the world republishes a tick while it waits for a late agent
    }
    st.missed.poses += (poses.tick - expected) / st.ticks_per_control;
    st.next_tick = Some(poses.tick + st.ticks_per_control);
    let t = SimTime(poses.tick * st.dt_us);
    let ns = convert::log_time(t);
    convert::set_poses(&mut st.transforms, t, poses.as_slice());
    w.tf.log(&st.transforms, ns);
    let walls = &setup.scenario.walls;
    if convert::walls_changed(walls, st.walls_at, t) {
        st.walls_at = t;
        w.walls.log(&convert::walls_scene(walls, t), ns);
    }
    for (k, p) in poses.as_slice().iter().enumerate() {
        if let Some(was) = st.alive.get_mut(k)
            && *was != p.alive
        {
            *was = p.alive;
            let text = convert::liveness_text(k, p.alive);
            let level = if p.alive { Level::Info } else { Level::Warning };
            w.events.log(&convert::log(t, level, "world", text), ns);
        }
    }
}

/// One control tick's people, as a scene of every person (resting ones hidden).
fn on_people(w: &mut Writer, st: &mut State, people: &PeoplePoses) {
    let expected = st.next_people_tick.unwrap_or(0);
    if people.tick < expected {
        return; // republished while the world waits for a late agent
    }
    st.missed.people += (people.tick - expected) / st.ticks_per_control;
    st.next_people_tick = Some(people.tick + st.ticks_per_control);
    let t = SimTime(people.tick * st.dt_us);
    convert::set_people(&mut st.people, t, people.as_slice());
    w.people.log(&st.people, convert::log_time(t));
}

/// A range scan of robot `k`, kept if it is the first at or after the robot's next recording
/// time; a whole scan period that passed without one is counted as missed.
fn on_scan(w: &mut Writer, st: &mut State, k: usize, scan: &LaserScan, t_us: u64) {
    let (Some(due), Some(topic)) = (st.next_scan.get_mut(k), w.scans.get_mut(k)) else { return };
    if t_us < *due {
        return;
    }
    let period = st.scan_period_us.max(1);
    st.missed.scans += (t_us - *due) / period;
    *due = (t_us / period + 1) * period;
    let t = SimTime(t_us);
    topic.log(&convert::laser_scan(scan, t), convert::log_time(t));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_gaps_count_lost_samples_and_a_restart_starts_over() {
        let mut lanes = Lanes::new();
        let h = |sender, lane_seq| Header { sender, lane_seq, ..Header::default() };
        assert_eq!(lanes.missed_before(&h(2, 1)), 0);
        assert_eq!(lanes.missed_before(&h(2, 2)), 0);
        assert_eq!(lanes.missed_before(&h(2, 5)), 2, "3 and 4 never came");
        assert_eq!(lanes.missed_before(&h(3, 1)), 0, "senders are counted apart");
        assert_eq!(lanes.missed_before(&h(2, 1)), 0, "a restarted sender numbers from 1");
        assert_eq!(lanes.missed_before(&h(2, 3)), 1);
    }
}
