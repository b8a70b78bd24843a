//! The simulation clock, independent of the transport: which agents are live, and when the next
//! physics tick may start.
//!
//! - Lockstep: ticks that are not control ticks run at once; at a control tick the world
//!   publishes the tick's observations and tick k+1 starts only when every live agent has
//!   reported "done" for control tick k. Deterministic whatever the OS scheduling.
//! - Realtime(factor): tick k starts at wall time `start + k * dt / factor`; agents are not
//!   waited for.
//!
//! An agent is dropped (and never waited for again) when it exits or when nothing was heard
//! from it (tick done, heartbeat) for `heartbeat_timeout` of wall time; an agent never heard
//! from yet gets the longer [`STARTUP_TIMEOUT`] (dozens of processes start slowly on 2 cores).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use scenario::SimTime;
use scenario::time::SimDuration;

pub use scenario::time::ClockMode;

/// What the process loop should do before starting the next tick.
#[derive(Clone, Debug, PartialEq)]
pub enum Gate {
    /// Start the next tick now.
    Go,
    /// Lockstep: this many live agents have not finished the current control tick (see
    /// [`Clock::missing_agents`]).
    WaitForAgents(usize),
    /// Realtime: sleep until this instant.
    WaitUntil(Instant),
}

#[derive(Clone, Debug)]
struct AgentState {
    /// Last (physics) tick number the agent reported done.
    done: Option<u64>,
    last_heard: Instant,
    heard: bool,
}

/// How long an agent that was never heard from may take to show up (wall time).
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

/// The clock: current tick, control cadence, live agents.
pub struct Clock {
    mode: ClockMode,
    dt: SimDuration,
    ticks_per_control: u64,
    tick: u64,
    agents: BTreeMap<u32, AgentState>,
    dropped: Vec<u32>,
    heartbeat_timeout: Duration,
    /// How long an agent never heard from may take to show up ([`Clock::with_startup_timeout`]).
    startup_timeout: Duration,
    start: Option<Instant>,
    /// Lockstep: the tick the world last gated and the wall time it first did (when it asked
    /// the agents for that tick).
    asked: Option<(u64, Instant)>,
}

impl Clock {
    pub fn new(
        mode: ClockMode,
        dt: SimDuration,
        control_period: SimDuration,
        heartbeat_timeout: Duration,
    ) -> Clock {
        let ticks_per_control = (control_period.micros() / dt.micros().max(1)).max(1);
        Clock {
            mode,
            dt,
            ticks_per_control,
            tick: 0,
            agents: BTreeMap::new(),
            dropped: Vec::new(),
            heartbeat_timeout,
            startup_timeout: STARTUP_TIMEOUT,
            start: None,
            asked: None,
        }
    }

    /// Give agents never heard from `timeout` to show up instead of [`STARTUP_TIMEOUT`] (a
    /// large team starts slowly: [`bus::services::startup_allowance`]).
    pub fn with_startup_timeout(mut self, timeout: Duration) -> Clock {
        self.startup_timeout = timeout;
        self
    }

    pub fn mode(&self) -> ClockMode {
        self.mode
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn now(&self) -> SimTime {
        SimTime(self.tick * self.dt.micros())
    }
    /// Control ticks are every `ticks_per_control` physics ticks, starting at tick 0.
    pub fn is_control_tick(&self) -> bool {
        self.tick.is_multiple_of(self.ticks_per_control)
    }
    /// Index of the current control tick (valid when `is_control_tick`).
    pub fn control_index(&self) -> u64 {
        self.tick / self.ticks_per_control
    }

    pub fn register(&mut self, agent: u32, wall: Instant) {
        self.agents.insert(agent, AgentState { done: None, last_heard: wall, heard: false });
    }

    /// The agent finished the control tick with (physics) tick number `tick`.
    pub fn tick_done(&mut self, agent: u32, tick: u64, wall: Instant) {
        if let Some(a) = self.agents.get_mut(&agent) {
            a.done = Some(a.done.map_or(tick, |d| d.max(tick)));
            a.last_heard = wall;
            a.heard = true;
        }
    }

    /// Any sign of life from the agent.
    pub fn heard_from(&mut self, agent: u32, wall: Instant) {
        if let Some(a) = self.agents.get_mut(&agent) {
            a.last_heard = wall;
            a.heard = true;
        }
    }

    /// The agent's process exited (or was killed): stop waiting for it.
    pub fn exited(&mut self, agent: u32) {
        if self.agents.remove(&agent).is_some() {
            self.dropped.push(agent);
        }
    }

    /// Physics ticks per control tick.
    pub fn ticks_per_control(&self) -> u64 {
        self.ticks_per_control
    }

    /// Agents dropped since the last call (exited or timed out), in the order noticed.
    pub fn take_dropped(&mut self) -> Vec<u32> {
        std::mem::take(&mut self.dropped)
    }

    pub fn is_live(&self, agent: u32) -> bool {
        self.agents.contains_key(&agent)
    }

    pub fn live_agents(&self) -> impl Iterator<Item = u32> + '_ {
        self.agents.keys().copied()
    }

    /// Live agents that have not reported the current tick done (lockstep control ticks).
    pub fn missing_agents(&self) -> impl Iterator<Item = u32> + '_ {
        let k = self.tick;
        self.agents.iter().filter(move |(_, a)| a.done.is_none_or(|d| d < k)).map(|(id, _)| *id)
    }

    /// May the next tick start now? Drops agents that timed out.
    ///
    /// Lockstep: only an agent that owes the current control tick can time out, and its silence
    /// counts from when that tick was asked for: an agent that answered and waits while a large
    /// team is still starting (minutes at 128 agents) is not silent, it has nothing to say.
    pub fn gate(&mut self, wall: Instant) -> Gate {
        let timeout = self.heartbeat_timeout;
        let lockstep = self.mode == ClockMode::Lockstep;
        let asked_at = match self.asked {
            Some((tick, at)) if tick == self.tick => at,
            _ => {
                self.asked = Some((self.tick, wall));
                wall
            }
        };
        let tick = self.tick;
        // no allocation unless someone timed out
        while let Some(id) = self
            .agents
            .iter()
            .find(|(_, a)| {
                let owes = a.done.is_none_or(|d| d < tick);
                if lockstep && !owes {
                    return false;
                }
                let (since, limit) = if !a.heard {
                    (a.last_heard, timeout.max(self.startup_timeout))
                } else if lockstep {
                    (a.last_heard.max(asked_at), timeout)
                } else {
                    (a.last_heard, timeout)
                };
                wall.saturating_duration_since(since) > limit
            })
            .map(|(id, _)| *id)
        {
            self.exited(id);
        }
        match self.mode {
            ClockMode::Lockstep => {
                if !self.is_control_tick() {
                    return Gate::Go;
                }
                let missing = self.missing_agents().count();
                if missing == 0 { Gate::Go } else { Gate::WaitForAgents(missing) }
            }
            ClockMode::Realtime(factor) => {
                let start = *self.start.get_or_insert(wall);
                let next = self.tick + 1;
                let due = start + Duration::from_secs_f64(next as f64 * self.dt.as_secs_f64() / factor);
                if due <= wall { Gate::Go } else { Gate::WaitUntil(due) }
            }
        }
    }

    /// Move to the next tick (after the gate said Go and the tick was computed).
    pub fn advance(&mut self) {
        if self.start.is_none() {
            self.start = Some(Instant::now());
        }
        self.tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lockstep() -> Clock {
        Clock::new(
            ClockMode::Lockstep,
            SimDuration::from_millis(20),
            SimDuration::from_millis(100),
            Duration::from_secs(2),
        )
    }

    #[test]
    fn lockstep_waits_for_every_live_agent_at_control_ticks_only() {
        let t0 = Instant::now();
        let mut c = lockstep();
        c.register(0, t0);
        c.register(1, t0);
        assert_eq!(c.gate(t0), Gate::WaitForAgents(2));
        c.tick_done(1, 0, t0);
        assert_eq!(c.gate(t0), Gate::WaitForAgents(1));
        assert_eq!(c.missing_agents().collect::<Vec<_>>(), vec![0]);
        c.tick_done(0, 0, t0);
        assert_eq!(c.gate(t0), Gate::Go);
        for _ in 1..5 {
            c.advance();
            assert_eq!(c.gate(t0), Gate::Go, "tick {} is not a control tick", c.tick());
        }
        c.advance();
        assert!(c.is_control_tick());
        assert_eq!(c.gate(t0), Gate::WaitForAgents(2));
        c.tick_done(0, 5, t0);
        c.tick_done(1, 5, t0);
        assert_eq!(c.gate(t0), Gate::Go);
        assert_eq!(c.now(), SimTime(100_000));
    }

    #[test]
    fn dead_agents_are_dropped() {
        let t0 = Instant::now();
        let mut c = lockstep();
        c.register(0, t0);
        c.register(1, t0);
        c.exited(1);
        c.tick_done(0, 0, t0);
        assert_eq!(c.gate(t0), Gate::Go);
        assert_eq!(c.take_dropped(), vec![1]);
        // agent 0 goes silent: dropped after the heartbeat timeout
        for _ in 0..5 {
            c.advance();
        }
        c.heard_from(0, t0);
        assert_eq!(c.gate(t0 + Duration::from_secs(1)), Gate::WaitForAgents(1));
        // silent for more than the 2 s timeout since the tick was asked (at 1 s)
        assert_eq!(c.gate(t0 + Duration::from_secs(4)), Gate::Go);
        assert_eq!(c.take_dropped(), vec![0]);
    }

    #[test]
    fn an_agent_that_answered_is_not_dropped_while_others_start_and_has_the_timeout_to_answer_the_next() {
        let t0 = Instant::now();
        let mut c = lockstep().with_startup_timeout(Duration::from_secs(600));
        c.register(0, t0);
        c.register(1, t0);
        assert_eq!(c.gate(t0), Gate::WaitForAgents(2));
        c.tick_done(0, 0, t0);
        // agent 1 takes minutes to start; agent 0 answered tick 0 and says nothing meanwhile
        assert_eq!(c.gate(t0 + Duration::from_secs(300)), Gate::WaitForAgents(1));
        c.tick_done(1, 0, t0 + Duration::from_secs(300));
        assert_eq!(c.gate(t0 + Duration::from_secs(300)), Gate::Go);
        assert!(c.take_dropped().is_empty(), "nobody owed the tick for longer than the timeout");
        for _ in 0..5 {
            c.advance();
        }
        // tick 5 is asked at 300 s: agent 0's silence counts from then, not from t0
        let asked = t0 + Duration::from_secs(300);
        assert_eq!(c.gate(asked), Gate::WaitForAgents(2));
        c.tick_done(1, 5, asked);
        assert_eq!(c.gate(asked + Duration::from_secs(1)), Gate::WaitForAgents(1));
        assert!(c.take_dropped().is_empty());
        assert_eq!(c.gate(asked + Duration::from_secs(3)), Gate::Go);
        assert_eq!(c.take_dropped(), vec![0]);
    }

    #[test]
    fn agents_not_heard_from_yet_get_the_startup_timeout() {
        let t0 = Instant::now();
        let mut c = lockstep();
        c.register(0, t0);
        assert_eq!(c.gate(t0 + Duration::from_secs(30)), Gate::WaitForAgents(1));
        assert_eq!(c.gate(t0 + STARTUP_TIMEOUT + Duration::from_secs(1)), Gate::Go);
        assert_eq!(c.take_dropped(), vec![0]);
    }

    #[test]
    fn realtime_paces_by_the_factor_and_modes_parse() {
        let t0 = Instant::now();
        let mut c = Clock::new(
            ClockMode::Realtime(2.0),
            SimDuration::from_millis(20),
            SimDuration::from_millis(100),
            Duration::from_secs(2),
        );
        assert_eq!(c.gate(t0), Gate::WaitUntil(t0 + Duration::from_millis(10)));
        assert_eq!(c.gate(t0 + Duration::from_millis(11)), Gate::Go);
        assert_eq!("realtime:2.5".parse::<ClockMode>(), Ok(ClockMode::Realtime(2.5)));
        assert_eq!("lockstep".parse::<ClockMode>(), Ok(ClockMode::Lockstep));
        assert!("realtime:-1".parse::<ClockMode>().is_err());
        assert!("fast".parse::<ClockMode>().is_err());
    }
}
