//! The robot body's own health: how far it drove, how long it was idle (and why), and whether it
//! is stuck, so that no robot stops silently.
//!
//! Stuck: the robot holds a goal (and is not waiting out an interference) but has neither
//! reached a vertex nor moved `progress_m` away from where it was for `report_after`, while its
//! sensor sees free space around it (a robot walled in by others or by closed doors is waiting,
//! not failing). The agent warns once per stuck spell, and gives up (exits with its own status)
//! when a spell lasts `give_up_after`. A robot that drives back and forth on a closed route
//! (trying an arc found blocked) reaches vertices and is not stuck.

use std::fmt;

use glam::DVec2;
use scenario::time::{SimDuration, SimTime};

use crate::nav::ScanView;

/// When a robot counts as stuck.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StuckRule {
    /// No progress for this long is reported (a warning).
    pub report_after: SimDuration,
    /// A stuck spell this long makes the agent give up.
    pub give_up_after: SimDuration,
    /// Moving this far (m, straight line) from where the window started is progress.
    pub progress_m: f64,
    /// Free space around: some scan direction free this far (m) beyond the robot's radius.
    pub free_space_m: f64,
}

impl Default for StuckRule {
    fn default() -> Self {
        StuckRule {
            report_after: SimDuration::from_secs(60),
            give_up_after: SimDuration::from_secs(300),
            // a robot's own length or so: recovery manoeuvres (turn, back up 0.2 m) stay below it
            progress_m: 0.5,
            free_space_m: 0.3,
        }
    }
}

/// Why a robot holds no goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IdleReason {
    /// The strategy gave no goal yet.
    NoGoal,
    /// It reached its goal and the strategy chose no next one.
    Arrived(u32),
    /// Its route to this goal ended short (no path in the agent's graph).
    NoPath(u32),
    /// It found this arc blocked and the strategy chose no new goal.
    Blocked(u32, u32),
    /// The strategy dropped its goal.
    Dropped,
    /// The strategy dropped its goal on an interference (it waits, then resumes).
    Interference,
}

impl fmt::Display for IdleReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            IdleReason::NoGoal => write!(f, "the strategy has given no goal"),
            IdleReason::Arrived(v) => write!(f, "reached vertex {v} and the strategy chose no next goal"),
            IdleReason::NoPath(v) => write!(f, "no path to vertex {v} in the agent's graph"),
            IdleReason::Blocked(a, b) => {
                write!(f, "found arc {a} -> {b} blocked and the strategy chose no new goal")
            }
            IdleReason::Dropped => write!(f, "the strategy dropped its goal"),
            IdleReason::Interference => write!(f, "waiting out an interference"),
        }
    }
}

/// What the body did in one control tick, as the watchdog judges it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Where the robot is.
    pub position: DVec2,
    /// It holds a goal.
    pub has_goal: bool,
    /// It stands still on purpose (e.g. an interference pause).
    pub waiting: bool,
    /// It reached a vertex this tick.
    pub progressed: bool,
    /// Its scan sees free space around it ([`free_space`]).
    pub free_space: bool,
}

/// What the watchdog found this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Finding {
    Fine,
    /// An idle spell reached `IDLE_NOTE_AFTER` (reported once per spell).
    Idle {
        since: SimTime,
        reason: IdleReason,
    },
    /// A stuck spell began (no progress since `since`).
    Stuck {
        since: SimTime,
    },
    /// A stuck spell ended after this long (s).
    Unstuck {
        after_s: f64,
    },
    /// The stuck spell since `since` lasted `give_up_after`.
    GiveUp {
        since: SimTime,
    },
}

/// An idle spell is reported once it lasted this long: a goal handed over within a second (a
/// negotiation, the next target chosen on arrival) is not idleness worth a log line.
const IDLE_NOTE_AFTER: SimDuration = SimDuration::from_secs(1);

/// One robot's health over the run.
#[derive(Clone, Debug)]
pub struct Watchdog {
    rule: StuckRule,
    last: Option<DVec2>,
    /// Where and when the current progress window started (None while not driving).
    anchor: Option<(DVec2, SimTime)>,
    /// Start of the stuck spell being reported.
    stuck_since: Option<SimTime>,
    idle_since: Option<SimTime>,
    idle_noted: bool,
    pub idle_reason: IdleReason,
    pub distance_m: f64,
    pub idle_s: f64,
    pub stuck_s: f64,
}

impl Watchdog {
    pub fn new(rule: StuckRule) -> Self {
        Watchdog {
            rule,
            last: None,
            anchor: None,
            stuck_since: None,
            idle_since: None,
            idle_noted: false,
            idle_reason: IdleReason::NoGoal,
            distance_m: 0.0,
            idle_s: 0.0,
            stuck_s: 0.0,
        }
    }

    /// One control tick of `dt` seconds at `now`, in which the body did what `seen` says.
    pub fn observe(&mut self, now: SimTime, dt: f64, seen: Observation) -> Finding {
        let Observation { position, has_goal, waiting, progressed, free_space } = seen;
        if let Some(l) = self.last {
            self.distance_m += (position - l).length();
        }
        self.last = Some(position);
        if !has_goal {
            self.idle_s += dt;
            self.anchor = None;
            let since = *self.idle_since.get_or_insert(now);
            let ended = self.end_spell(now);
            if ended == Finding::Fine && !self.idle_noted && now.saturating_since(since) >= IDLE_NOTE_AFTER {
                self.idle_noted = true;
                return Finding::Idle { since, reason: self.idle_reason };
            }
            return ended;
        }
        self.idle_since = None;
        self.idle_noted = false;
        let moved = self.anchor.is_some_and(|(p, _)| (position - p).length() >= self.rule.progress_m);
        if waiting || progressed || moved || self.anchor.is_none() {
            self.anchor = Some((position, now));
            return self.end_spell(now);
        }
        let (_, since) = self.anchor.expect("set above");
        let still = now.saturating_since(since);
        match self.stuck_since {
            None if still >= self.rule.report_after && free_space => {
                self.stuck_since = Some(since);
                self.stuck_s += still.as_secs_f64();
                Finding::Stuck { since }
            }
            Some(s) => {
                self.stuck_s += dt;
                if still >= self.rule.give_up_after { Finding::GiveUp { since: s } } else { Finding::Fine }
            }
            None => Finding::Fine,
        }
    }

    fn end_spell(&mut self, now: SimTime) -> Finding {
        match self.stuck_since.take() {
            Some(s) => Finding::Unstuck { after_s: now.saturating_since(s).as_secs_f64() },
            None => Finding::Fine,
        }
    }
}

/// Whether the scan sees free space around the robot: some direction free `free_m` beyond its
/// `radius` (a direction with no return counts as free). Without a scan the robot cannot tell:
/// true.
pub fn free_space(scan: Option<ScanView<'_>>, radius: f64, free_m: f64) -> bool {
    scan.is_none_or(|s| s.ranges.iter().any(|&r| !r.is_finite() || r as f64 >= radius + free_m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: f64) -> SimTime {
        SimTime::from_secs_f64(s)
    }

    /// A tick's observation: at `position`, with or without a goal, waiting, progressed, free.
    fn seen(
        position: DVec2,
        has_goal: bool,
        waiting: bool,
        progressed: bool,
        free_space: bool,
    ) -> Observation {
        Observation { position, has_goal, waiting, progressed, free_space }
    }

    #[test]
    fn no_progress_with_a_goal_is_stuck_after_a_minute_and_gives_up_after_five() {
        let mut w = Watchdog::new(StuckRule::default());
        let p = DVec2::new(1.0, 1.0);
        let mut found = Vec::new();
        for k in 0..=3100 {
            let f = w.observe(t(k as f64 * 0.1), 0.1, seen(p, true, false, false, true));
            if f != Finding::Fine {
                found.push((k, f));
            }
        }
        assert_eq!(found[0], (600, Finding::Stuck { since: t(0.0) }));
        assert_eq!(found[1], (3000, Finding::GiveUp { since: t(0.0) }));
        assert!((w.stuck_s - 310.0).abs() < 0.2, "{}", w.stuck_s);
    }

    #[test]
    fn moving_reaching_vertices_waiting_or_walled_in_is_not_stuck() {
        let rule = StuckRule::default();
        // back and forth over 1 m
        let mut w = Watchdog::new(rule);
        for k in 0..2000 {
            let x = if (k / 50) % 2 == 0 { (k % 50) as f64 * 0.02 } else { 1.0 - (k % 50) as f64 * 0.02 };
            assert_eq!(
                w.observe(t(k as f64 * 0.1), 0.1, seen(DVec2::new(x, 0.0), true, false, false, true)),
                Finding::Fine
            );
        }
        assert!((w.distance_m - 40.0).abs() < 1.5, "{}", w.distance_m);
        // reaching a vertex every 30 s while barely moving, waiting, walled in
        for (progress_every, waiting, free) in
            [(300, false, true), (usize::MAX, true, true), (usize::MAX, false, false)]
        {
            let mut w = Watchdog::new(rule);
            for k in 0..4000 {
                let f = w.observe(
                    t(k as f64 * 0.1),
                    0.1,
                    seen(DVec2::ZERO, true, waiting, k % progress_every == 0, free),
                );
                assert_eq!(f, Finding::Fine, "{progress_every} {waiting} {free}");
            }
            assert_eq!(w.stuck_s, 0.0);
        }
    }

    #[test]
    fn an_idle_spell_is_reported_once_with_its_reason() {
        let mut w = Watchdog::new(StuckRule::default());
        w.idle_reason = IdleReason::Arrived(4);
        let found: Vec<_> = (0..100)
            .map(|k| w.observe(t(k as f64 * 0.1), 0.1, seen(DVec2::ZERO, false, false, false, true)))
            .filter(|f| *f != Finding::Fine)
            .collect();
        assert_eq!(found, vec![Finding::Idle { since: t(0.0), reason: IdleReason::Arrived(4) }]);
        assert!((w.idle_s - 10.0).abs() < 1e-9);
    }
}
