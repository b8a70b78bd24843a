//! Measurements inside one agent process, written to `agent-<id>.json` at the end of a run:
//! negotiation round trips (wall clock and sim time), shortest-path update latency, message
//! counts and protocol events.

use std::collections::BTreeMap;
use std::time::Instant;

use allocation::ProtocolEvent;
use allocation::message::Outcome;
use bus::faults::MessageKind;
use hdrhistogram::Histogram;
use scenario::time::SimTime;
use serde::{Deserialize, Serialize};

/// Percentiles of one histogram, in microseconds.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Percentiles {
    pub count: u64,
    pub p50_us: u64,
    pub p90_us: u64,
    pub p99_us: u64,
    pub p999_us: u64,
    pub max_us: u64,
    pub mean_us: f64,
}

impl Percentiles {
    pub fn of(h: &Histogram<u32>) -> Self {
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            p50_us: h.value_at_quantile(0.5),
            p90_us: h.value_at_quantile(0.9),
            p99_us: h.value_at_quantile(0.99),
            p999_us: h.value_at_quantile(0.999),
            max_us: h.max(),
            mean_us: h.mean(),
        }
    }
}

fn histogram() -> Histogram<u32> {
    // 1 us .. 1 h, 3 significant digits; 32-bit counts (a run records far fewer than 4e9 samples
    // per histogram) halve its 180 KiB of buckets
    Histogram::new_with_bounds(1, 3_600_000_000, 3).expect("static histogram bounds are valid")
}

/// Protocol counters of one agent.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct TaskCounts {
    pub negotiations: u64,
    pub won: u64,
    pub lost: u64,
    pub allocated: u64,
    pub self_allocated_after_lost_ack: u64,
    pub taken_over: u64,
    pub duplicates_detected: u64,
    pub interrupted: u64,
    pub retransmissions: u64,
    pub targets_reached: u64,
    pub blocked_arcs: u64,
    /// Interferences this agent reported (the rule of `allocation::interference`, every method).
    #[serde(default)]
    pub interferences: u64,
}

/// Everything an agent measures.
pub struct AgentMetrics {
    open_negotiations: BTreeMap<u32, (Instant, SimTime)>,
    pub negotiation_wall: Histogram<u32>,
    pub negotiation_sim: Histogram<u32>,
    pub path_update: Histogram<u32>,
    pub tasks: TaskCounts,
}

impl Default for AgentMetrics {
    fn default() -> Self {
        Self::new()
    }
}

impl AgentMetrics {
    pub fn new() -> Self {
        AgentMetrics {
            open_negotiations: BTreeMap::new(),
            negotiation_wall: histogram(),
            negotiation_sim: histogram(),
            path_update: histogram(),
            tasks: TaskCounts::default(),
        }
    }

    /// Record one protocol event at wall time `wall` and sim time `now`.
    pub fn record(&mut self, event: &ProtocolEvent, wall: Instant, now: SimTime) {
        match *event {
            ProtocolEvent::NegotiationStarted { task } => {
                self.tasks.negotiations += 1;
                self.open_negotiations.insert(task, (wall, now));
            }
            ProtocolEvent::NegotiationDecided { task, outcome } => {
                if let Some((w0, s0)) = self.open_negotiations.remove(&task) {
                    let _ = self.negotiation_wall.record(wall.duration_since(w0).as_micros().max(1) as u64);
                    let _ = self.negotiation_sim.record(now.saturating_since(s0).micros().max(1));
                }
                match outcome {
                    Outcome::SelfAllocated => self.tasks.won += 1,
                    Outcome::Awarded { .. } => self.tasks.lost += 1,
                }
            }
            ProtocolEvent::Allocated { .. } => self.tasks.allocated += 1,
            ProtocolEvent::SelfAllocatedAfterLostAck { .. } => self.tasks.self_allocated_after_lost_ack += 1,
            ProtocolEvent::TakenOver { .. } => self.tasks.taken_over += 1,
            ProtocolEvent::Retransmission { .. } => self.tasks.retransmissions += 1,
            ProtocolEvent::DuplicateDetected { .. } => self.tasks.duplicates_detected += 1,
            ProtocolEvent::Interrupted { .. } => self.tasks.interrupted += 1,
        }
    }

    pub fn record_path_update(&mut self, micros: u64) {
        let _ = self.path_update.record(micros.max(1));
    }
}

/// One arc event of a run: driven (an observation) or found blocked, and when (sim seconds).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct ArcEvent {
    pub from: u32,
    pub to: u32,
    pub at_s: f64,
}

/// The agent's goal (the target vertex it is driving to) changed at `at_s` (sim seconds);
/// `goal: None` means it holds no target from then on. The harness finds duplicate allocations
/// (two robots holding one target at once) from these logs.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct GoalChange {
    pub at_s: f64,
    pub goal: Option<u32>,
}

/// The goal log of one agent: one entry per change (nothing is pushed while the goal stays).
#[derive(Clone, Debug, Default)]
pub struct GoalLog {
    current: Option<u32>,
    pub changes: Vec<GoalChange>,
}

impl GoalLog {
    /// Note the goal held at sim time `now`; records an entry only when it differs.
    pub fn note(&mut self, now: SimTime, goal: Option<u32>) {
        if goal != self.current {
            self.current = goal;
            self.changes.push(GoalChange { at_s: now.as_secs_f64(), goal });
        }
    }
}

/// Message counts per kind name.
pub type KindCounts = BTreeMap<String, u64>;

/// Message counts per kind, counted without allocating (once per message received), turned
/// into [`KindCounts`] for the report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KindTally([u64; MessageKind::COUNT]);

impl KindTally {
    pub fn add(&mut self, kind: MessageKind) {
        self.0[kind as usize] += 1;
    }

    /// The kinds counted at least once, by name.
    pub fn counts(&self) -> KindCounts {
        MessageKind::ALL
            .iter()
            .filter(|&&k| self.0[k as usize] > 0)
            .map(|&k| (k.name().to_string(), self.0[k as usize]))
            .collect()
    }
}

/// The JSON report of one agent (`agent-<id>.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AgentReport {
    pub agent: u32,
    pub method: String,
    pub robot: String,
    pub restarted: bool,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub ticks: u64,
    pub tasks: TaskCounts,
    pub messages_sent: KindCounts,
    /// Samples published for them (a message is one per distinct delivery time and copy, times
    /// its fragments).
    #[serde(default)]
    pub samples_sent: KindCounts,
    pub messages_received: KindCounts,
    /// Messages addressed to this agent that were not yet due when it stopped.
    #[serde(default)]
    pub messages_in_flight_at_exit: KindCounts,
    /// Messages addressed to this agent that arrived without all their fragments (one was lost
    /// to a full queue) and were discarded whole.
    #[serde(default)]
    pub messages_discarded_incomplete: u64,
    /// Samples this agent's inboxes lost because their shared-memory queues were full.
    #[serde(default)]
    pub samples_overflowed: u64,
    /// Faults injected on this agent's sends: sent, dropped, delayed, duplicated (per kind too).
    pub faults: serde_json::Value,
    pub negotiation_wall: Percentiles,
    pub negotiation_sim: Percentiles,
    pub path_update: Percentiles,
    /// Every arc this agent drove to its end (its observations), in order.
    #[serde(default)]
    pub arcs_driven: Vec<ArcEvent>,
    /// Arcs this agent found blocked.
    #[serde(default)]
    pub arcs_blocked: Vec<ArcEvent>,
    /// Arcs whose cost this agent learned to be more than twice the map's, by its own
    /// observation or from another agent's task-complete message (first time learned).
    #[serde(default)]
    pub arcs_raised: Vec<ArcEvent>,
    /// Every change of the agent's goal, in order (see [`GoalChange`]).
    #[serde(default)]
    pub goals: Vec<GoalChange>,
    /// Distance the robot drove (m, its pose integrated per control tick).
    #[serde(default)]
    pub distance_m: f64,
    /// Sim time the robot held no goal (s).
    #[serde(default)]
    pub idle_s: f64,
    /// Sim time in stuck spells (s): no progress for at least a minute with a goal and free
    /// space around, each spell counted from its start.
    #[serde(default)]
    pub stuck_s: f64,
    /// Why the agent gave up, when it did (its robot was stuck too long).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gave_up: Option<String>,
    /// Why the agent stopped: "final tick", "world gone", "shutdown signal", "stuck".
    pub exit_reason: String,
}
