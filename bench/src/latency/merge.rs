//! Merging the per-process records of one team, round by round, into latency histograms
//! (nanoseconds). Every stamp is CLOCK_MONOTONIC, so differences across processes are valid.

use super::records::AgentLatencyRecords;
use hdrhistogram::Histogram;
use serde::Serialize;

use super::hist::{add, histogram, quantile_us};

/// One team's merged figures and counters.
pub struct Merged {
    pub first_offer: Histogram<u64>,
    pub all_offers: Histogram<u64>,
    pub ack: Histogram<u64>,
    pub path_update: Histogram<u64>,
    /// Announce published and every receiver woken; a responder's answer (diagnostics).
    pub wake: Histogram<u64>,
    pub reply: Histogram<u64>,
    pub counters: Counters,
}

impl Merged {
    /// Pool another block's figures into these (histograms added, counters summed).
    pub fn absorb(&mut self, other: Merged) {
        for (mine, theirs) in [
            (&mut self.first_offer, &other.first_offer),
            (&mut self.all_offers, &other.all_offers),
            (&mut self.ack, &other.ack),
            (&mut self.path_update, &other.path_update),
            (&mut self.wake, &other.wake),
            (&mut self.reply, &other.reply),
        ] {
            add(mine, theirs);
        }
        let (c, o) = (&mut self.counters, &other.counters);
        c.negotiations += o.negotiations;
        c.all_answered += o.all_answered;
        c.with_winner += o.with_winner;
        c.acks_received += o.acks_received;
        c.offers += o.offers;
        c.incomplete += o.incomplete;
        c.suppressed += o.suppressed;
        c.stale += o.stale;
        c.overflowed += o.overflowed;
        self.update_medians();
    }

    fn update_medians(&mut self) {
        self.counters.reply_p50_us = quantile_us(&self.reply, 0.5);
        self.counters.announce_wake_p50_us = quantile_us(&self.wake, 0.5);
    }
}

/// What happened in the measured rounds (beside the figures).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Counters {
    pub negotiations: u64,
    /// Negotiations whose announcer heard every other agent before deciding.
    pub all_answered: u64,
    pub with_winner: u64,
    /// Winners that received the ack.
    pub acks_received: u64,
    pub offers: u64,
    /// Rounds that did not finish in time (lost messages, or no winner).
    pub incomplete: u32,
    pub suppressed: u64,
    pub stale: u64,
    pub overflowed: u64,
    /// Median time the announcer spent publishing the announce and waking every receiver (us).
    pub announce_wake_p50_us: f64,
    /// Median time a responder took from the announce's receipt to its answer sent (us).
    pub reply_p50_us: f64,
}

fn record(h: &mut Histogram<u64>, ns: u64) {
    h.saturating_record(ns.max(1));
}

/// Merge `agents`' records of rounds `warmup..`. "All offers" is the last offer's arrival; with
/// `all_reply` only negotiations where all `n - 1` others offered count.
pub fn merge(
    agents: &[AgentLatencyRecords],
    n: u32,
    warmup: u32,
    all_reply: bool,
    incomplete: u32,
) -> Merged {
    let mut m = Merged {
        first_offer: histogram(),
        all_offers: histogram(),
        ack: histogram(),
        path_update: histogram(),
        wake: histogram(),
        reply: histogram(),
        counters: Counters { incomplete, ..Counters::default() },
    };
    let c = &mut m.counters;
    for a in agents {
        c.suppressed += a.suppressed;
        c.stale += a.stale;
        c.overflowed += a.overflowed;
        for p in a.replies.iter().filter(|p| p.round >= warmup) {
            record(&mut m.reply, p.ns);
        }
        for p in a.path_updates.iter().filter(|p| p.round >= warmup) {
            record(&mut m.path_update, p.ns);
        }
        for rec in a.announces.iter().filter(|r| r.round >= warmup) {
            c.negotiations += 1;
            c.all_answered += rec.all_answered as u64;
            c.offers += rec.offers_ns.len() as u64;
            if rec.woken_ns > 0 {
                record(&mut m.wake, rec.woken_ns.saturating_sub(rec.announced_ns));
            }
            let first = rec.offers_ns.iter().min();
            let last = rec.offers_ns.iter().max();
            if let Some(&t) = first {
                record(&mut m.first_offer, t.saturating_sub(rec.announced_ns));
            }
            if let Some(&t) = last
                && (!all_reply || rec.offers_ns.len() as u32 == n - 1)
            {
                record(&mut m.all_offers, t.saturating_sub(rec.announced_ns));
            }
            if let Some(w) = rec.winner {
                c.with_winner += 1;
                let ack = agents
                    .iter()
                    .find(|x| x.agent == w)
                    .and_then(|x| x.acks.iter().find(|k| k.round == rec.round));
                if let Some(k) = ack {
                    c.acks_received += 1;
                    record(&mut m.ack, k.ns.saturating_sub(rec.announced_ns));
                }
            }
        }
    }
    m.update_medians();
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::latency::records::{AnnounceRecord, RoundTime};

    #[test]
    fn rounds_merge_across_processes_and_skip_the_warmup() {
        let announcer = AgentLatencyRecords {
            agent: 0,
            announces: vec![
                AnnounceRecord {
                    round: 0,
                    announced_ns: 0,
                    woken_ns: 0,
                    offers_ns: vec![5],
                    answered: 2,
                    all_answered: true,
                    winner: Some(1),
                },
                AnnounceRecord {
                    round: 1,
                    announced_ns: 1_000,
                    woken_ns: 2_000,
                    offers_ns: vec![31_000, 21_000],
                    answered: 2,
                    all_answered: true,
                    winner: Some(2),
                },
            ],
            ..Default::default()
        };
        let winner = AgentLatencyRecords {
            agent: 2,
            acks: vec![RoundTime { round: 1, ns: 41_000 }],
            path_updates: vec![RoundTime { round: 0, ns: 9 }, RoundTime { round: 1, ns: 7_000 }],
            ..Default::default()
        };
        let other = AgentLatencyRecords { agent: 1, ..Default::default() };
        let m = merge(&[announcer, other, winner], 3, 1, true, 0);
        assert_eq!(m.first_offer.len(), 1);
        assert_eq!(m.first_offer.max(), m.first_offer.highest_equivalent(20_000));
        assert_eq!(m.all_offers.max(), m.all_offers.highest_equivalent(30_000));
        assert_eq!(m.ack.max(), m.ack.highest_equivalent(40_000));
        assert_eq!(m.path_update.len(), 1);
        assert_eq!(m.counters.negotiations, 1);
        assert_eq!(m.counters.acks_received, 1);
    }
}
