//! What a latency agent measured, as it writes it (`latency-agent-<id>.json`) and the harness
//! reads it back ([`super::drive`], [`super::merge`]), and the clock every record is stamped
//! with.

use serde::{Deserialize, Serialize};

/// CLOCK_MONOTONIC in nanoseconds: the one clock every process of a latency run shares.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid, exclusive pointer, and
    // CLOCK_MONOTONIC is always available on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// One negotiation as its announcer saw it (times: CLOCK_MONOTONIC ns).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnnounceRecord {
    pub round: u32,
    pub announced_ns: u64,
    /// When the announcer had published the announce and woken every receiver (diagnostic:
    /// one notification per receiver, so this grows with the team).
    pub woken_ns: u64,
    /// Receipt time of each offer, in arrival order.
    pub offers_ns: Vec<u64>,
    /// Other agents that answered (offer or "no offer") before the decision.
    pub answered: u32,
    /// False when the decision came from the wall-clock fallback (answers lost).
    pub all_answered: bool,
    pub winner: Option<u32>,
}

/// A time stamp of one round.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoundTime {
    pub round: u32,
    pub ns: u64,
}

/// Everything one latency agent measured (`latency-agent-<id>.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentLatencyRecords {
    pub agent: u32,
    pub announces: Vec<AnnounceRecord>,
    /// Rounds this agent won: first ack receipt.
    pub acks: Vec<RoundTime>,
    /// Task-complete handling: receipt (sample taken from shared memory) to updated distances.
    pub path_updates: Vec<RoundTime>,
    /// Announce handling as a responder: receipt to offer (or "no offer") sent and the
    /// announcer woken (diagnostic: the CPU each responder needs per negotiation).
    #[serde(default)]
    pub replies: Vec<RoundTime>,
    pub offers_sent: u64,
    pub no_offer_sent: u64,
    /// SAUDE messages outside the measured negotiation that were not sent.
    pub suppressed: u64,
    /// Late messages of an earlier round, dropped.
    pub stale: u64,
    /// Samples lost to a full queue (must be 0).
    pub overflowed: u64,
    pub faults: serde_json::Value,
}
