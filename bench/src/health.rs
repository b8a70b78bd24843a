//! Protocol health of one trial, computed by the harness from what the processes wrote:
//! duplicate allocations (two or more robots holding one target at the same time, found by
//! overlapping the agents' goal logs) and the longest time any target waited for a visit.
//!
//! Interpretation (docs/results-format.md): a robot "holds" a target from the sim time its goal
//! became that target until its goal changed (reached, re-allocated, interrupted) or its process
//! stopped. Intervals that merely touch (one robot leaves a target as another takes it in the
//! same tick) are not a duplicate. A SIGKILLed agent writes no report, so its goals before the
//! kill are not seen; its restarted successor's are.

use agents::metrics::AgentReport;
use serde::{Deserialize, Serialize};

/// One duplicate allocation: from `from_s` until `until_s` (sim seconds) two or more of
/// `agents` held `target`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DuplicateAllocation {
    pub target: u32,
    pub agents: Vec<u32>,
    pub from_s: f64,
    pub until_s: f64,
}

impl DuplicateAllocation {
    pub fn duration_s(&self) -> f64 {
        self.until_s - self.from_s
    }
}

/// A span of sim time during which `agent` held `target`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Holding {
    pub agent: u32,
    pub target: u32,
    pub from_s: f64,
    pub until_s: f64,
}

/// The holdings of every agent, from their goal logs; each agent's last goal lasts until the
/// sim time its report ends.
pub fn holdings(reports: &[AgentReport]) -> Vec<Holding> {
    let mut out = Vec::new();
    for r in reports {
        for (i, change) in r.goals.iter().enumerate() {
            let Some(target) = change.goal else { continue };
            let until_s = r.goals.get(i + 1).map_or(r.sim_seconds, |next| next.at_s);
            if until_s > change.at_s {
                out.push(Holding { agent: r.agent, target, from_s: change.at_s, until_s });
            }
        }
    }
    out
}

/// Every maximal span during which two or more agents held the same target, ordered by start
/// time then target.
pub fn duplicate_allocations(holdings: &[Holding]) -> Vec<DuplicateAllocation> {
    let mut targets: Vec<u32> = holdings.iter().map(|h| h.target).collect();
    targets.sort_unstable();
    targets.dedup();
    let mut out = Vec::new();
    for target in targets {
        // (time, +1 start / -1 end, agent); ends sort before starts at equal times so touching
        // intervals do not count as overlap.
        let mut events: Vec<(f64, i32, u32)> = holdings
            .iter()
            .filter(|h| h.target == target)
            .flat_map(|h| [(h.from_s, 1, h.agent), (h.until_s, -1, h.agent)])
            .collect();
        events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut holders: Vec<u32> = Vec::new();
        let mut open: Option<DuplicateAllocation> = None;
        for (t, delta, agent) in events {
            if delta > 0 {
                holders.push(agent);
            } else if let Some(i) = holders.iter().position(|&a| a == agent) {
                holders.swap_remove(i);
            }
            match (&mut open, holders.len() >= 2) {
                (None, true) => {
                    let mut agents = holders.clone();
                    agents.sort_unstable();
                    open = Some(DuplicateAllocation { target, agents, from_s: t, until_s: t });
                }
                (Some(d), true) => {
                    for &a in &holders {
                        if !d.agents.contains(&a) {
                            d.agents.push(a);
                            d.agents.sort_unstable();
                        }
                    }
                }
                (Some(_), false) => {
                    let mut d = open.take().expect("matched Some");
                    d.until_s = t;
                    if d.duration_s() > 0.0 {
                        out.push(d);
                    }
                }
                (None, false) => {}
            }
        }
    }
    out.sort_by(|a, b| a.from_s.total_cmp(&b.from_s).then(a.target.cmp(&b.target)));
    out
}

/// The longest time any of `targets` went unvisited during `[0, end_s]`: gaps between
/// consecutive visits, from the start to the first visit, and from the last visit to the end
/// (a never-visited target waited the whole trial). `visits` are `(time_s, target)`.
pub fn longest_wait(visits: impl Iterator<Item = (f64, u32)>, targets: &[u32], end_s: f64) -> f64 {
    let mut last: std::collections::BTreeMap<u32, f64> = targets.iter().map(|&t| (t, 0.0)).collect();
    let mut longest: f64 = 0.0;
    for (time, target) in visits {
        if let Some(prev) = last.get_mut(&target) {
            longest = longest.max(time - *prev);
            *prev = time;
        }
    }
    for &prev in last.values() {
        longest = longest.max(end_s - prev);
    }
    longest
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(agent: u32, target: u32, from_s: f64, until_s: f64) -> Holding {
        Holding { agent, target, from_s, until_s }
    }

    #[test]
    fn overlapping_holdings_of_one_target_are_one_duplicate() {
        let d = duplicate_allocations(&[
            h(0, 5, 0.0, 10.0),
            h(1, 5, 4.0, 12.0),
            h(2, 5, 6.0, 8.0),
            h(1, 6, 0.0, 3.0),
        ]);
        assert_eq!(
            d,
            vec![DuplicateAllocation { target: 5, agents: vec![0, 1, 2], from_s: 4.0, until_s: 10.0 }]
        );
    }

    #[test]
    fn touching_or_sequential_holdings_are_not_duplicates() {
        assert!(
            duplicate_allocations(&[h(0, 5, 0.0, 10.0), h(1, 5, 10.0, 20.0), h(0, 5, 20.0, 30.0)]).is_empty()
        );
    }

    #[test]
    fn two_separate_overlaps_are_two_duplicates() {
        let d = duplicate_allocations(&[h(0, 1, 0.0, 5.0), h(1, 1, 2.0, 3.0), h(1, 1, 4.0, 6.0)]);
        assert_eq!(d.len(), 2);
        assert_eq!((d[0].from_s, d[0].until_s, d[1].from_s, d[1].until_s), (2.0, 3.0, 4.0, 5.0));
    }

    #[test]
    fn longest_wait_counts_the_start_the_end_and_unvisited_targets() {
        let visits = [(10.0, 1), (50.0, 1), (95.0, 1), (30.0, 2)];
        assert_eq!(longest_wait(visits.iter().copied(), &[1, 2], 100.0), 70.0);
        assert_eq!(longest_wait(visits.iter().copied(), &[1, 2, 3], 100.0), 100.0);
        assert_eq!(longest_wait(visits.iter().copied(), &[1], 100.0), 45.0);
    }
}
