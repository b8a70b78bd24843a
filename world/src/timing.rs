//! Where the world's tick loop spends its time: wall time per phase (physics, sensors,
//! publishing, waiting for agents, the scripted driver), tick counts, and the CPU time of the
//! loop's thread, written beside `world.json` as `world-timing.json` (wall-clock dependent, like
//! `harness.json`'s `process_usage`, so kept out of `world.json`).
//!
//! Phases are wall time read from the monotonic clock (a vDSO call, tens of ns), not CPU time:
//! the world forbids unsafe code, std has no per-thread CPU clock, and a CPU-clock syscall at
//! every phase boundary would cost about 1 % of a tick. The busy phases are CPU on a core that
//! is not taken away; `waiting` is time blocked on or polling for agents. The loop's own CPU
//! comes from `/proc/thread-self/schedstat`, read once before and once after the loop.

use std::time::Instant;

/// A phase of the tick loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// `World::step_physics`: commands, walls, people, the rapier step, odometry, the monitor.
    Physics,
    /// Computing the due scans, including writing each into its loaned shared-memory sample
    /// and sending it (a scan's loan and send are a small part of its cost and wake nobody).
    Sensors,
    /// The control tick's poses and clock tick, and waking every agent.
    Publishing,
    /// Lockstep: until every live agent has answered the control tick (receiving tick-dones
    /// and commands, republishing to late agents, blocking on the waiter).
    Waiting,
    /// The built-in scripted driver's commands (`--scripted` only).
    Driver,
}

const PHASES: [Phase; 5] = [Phase::Physics, Phase::Sensors, Phase::Publishing, Phase::Waiting, Phase::Driver];

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Physics => "physics",
            Phase::Sensors => "sensors",
            Phase::Publishing => "publishing",
            Phase::Waiting => "waiting",
            Phase::Driver => "driver",
        }
    }
}

/// Accumulated phase times of one run of the tick loop; [`PhaseTimers::lap`] allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct PhaseTimers {
    started: Option<Instant>,
    last: Option<Instant>,
    /// Seconds per phase, in the order of `PHASES`.
    seconds: [f64; 5],
    loop_seconds: f64,
    physics_ticks: u64,
    control_ticks: u64,
    cpu_at_start: Option<f64>,
    loop_cpu_seconds: Option<f64>,
}

impl PhaseTimers {
    /// The loop starts now.
    pub fn start(&mut self) {
        let now = Instant::now();
        self.started = Some(now);
        self.last = Some(now);
        self.cpu_at_start = thread_cpu_seconds();
    }

    /// The time since the previous lap (or the start) was spent in `phase`.
    pub fn lap(&mut self, phase: Phase) {
        let now = Instant::now();
        if let Some(last) = self.last {
            self.seconds[phase as usize] += now.duration_since(last).as_secs_f64();
        }
        self.last = Some(now);
    }

    /// One physics tick done; `control` when it was a control tick.
    pub fn count_tick(&mut self, control: bool) {
        self.physics_ticks += 1;
        self.control_ticks += u64::from(control);
    }

    /// The loop ended now.
    pub fn stop(&mut self) {
        if let Some(started) = self.started {
            self.loop_seconds = started.elapsed().as_secs_f64();
        }
        self.loop_cpu_seconds = match (self.cpu_at_start, thread_cpu_seconds()) {
            (Some(a), Some(b)) => Some((b - a).max(0.0)),
            _ => None,
        };
    }

    /// Wall seconds spent in `phase`.
    pub fn seconds(&self, phase: Phase) -> f64 {
        self.seconds[phase as usize]
    }

    /// Wall seconds of the whole loop (start to stop).
    pub fn loop_seconds(&self) -> f64 {
        self.loop_seconds
    }

    pub fn physics_ticks(&self) -> u64 {
        self.physics_ticks
    }

    /// The `world-timing.json` object.
    pub fn to_json(&self) -> serde_json::Value {
        let mut phases = serde_json::Map::new();
        for p in PHASES {
            phases.insert(p.name().into(), self.seconds(p).into());
        }
        serde_json::json!({
            "loop_wall_seconds": self.loop_seconds,
            "loop_cpu_seconds": self.loop_cpu_seconds,
            "physics_ticks": self.physics_ticks,
            "control_ticks": self.control_ticks,
            "phase_wall_seconds": phases,
        })
    }
}

/// CPU time (s) of the calling thread so far, from `/proc/thread-self/schedstat` (its first
/// field, nanoseconds on the CPU); None where that file does not exist.
fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laps_go_to_their_phase_and_sum_to_the_loop() {
        let mut t = PhaseTimers::default();
        t.start();
        std::thread::sleep(std::time::Duration::from_millis(20));
        t.lap(Phase::Waiting);
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        t.lap(Phase::Physics);
        t.count_tick(true);
        t.count_tick(false);
        t.stop();
        assert!(t.seconds(Phase::Waiting) >= 0.019, "{:?}", t);
        assert!(t.seconds(Phase::Physics) > 0.0 && t.seconds(Phase::Sensors) == 0.0, "{:?}", t);
        let sum: f64 = PHASES.iter().map(|p| t.seconds(*p)).sum();
        assert!(sum <= t.loop_seconds() + 1e-9 && sum > 0.9 * t.loop_seconds(), "{:?}", t);
        let j = t.to_json();
        assert_eq!(j["physics_ticks"], 2);
        assert_eq!(j["control_ticks"], 1);
        // the sleep used no CPU, the loop some
        let cpu = j["loop_cpu_seconds"].as_f64().expect("schedstat on Linux");
        assert!(cpu > 0.0 && cpu < t.loop_seconds(), "{j}");
        assert_eq!(j["phase_wall_seconds"]["waiting"].as_f64(), Some(t.seconds(Phase::Waiting)));
    }
}
