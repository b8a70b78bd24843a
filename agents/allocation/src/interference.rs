//! The interference rule of the patrolling simulator's agent base class, applied by the robot's
//! body (the agent process and the in-process simulation) to every method alike: while a robot
//! drives toward a goal, a robot with a lower id within `distance_m` makes it report
//! interference, stop for `pause` and then resume its goal; after an interference the rule is
//! quiet for `min_gap`.
//!
//! How a body uses it, once per control step and robot:
//! 1. if the robot has a goal and is not [`InterferenceWatch::paused`], call
//!    [`InterferenceWatch::check`] with every other live robot's id and position;
//! 2. when it returns true: count one interference, call `Strategy::on_interference` (the
//!    baselines send their type-12 report from it) and stop the robot;
//! 3. while [`InterferenceWatch::paused`] holds, keep the robot still (messages and ticks go on
//!    as usual); afterwards drive to the strategy's goal again.

use scenario::time::{SimDuration, SimTime};

use crate::message::AgentId;

/// The rule's parameters (reference values by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InterferenceRule {
    /// A lower-id robot this close (m) or closer interferes.
    pub distance_m: f64,
    /// No new interference of one robot within this time of its last one.
    pub min_gap: SimDuration,
    /// How long the robot stops after reporting.
    pub pause: SimDuration,
    /// Off: no robot ever checks (an ablation switch; the reference always checks).
    pub enabled: bool,
}

impl Default for InterferenceRule {
    fn default() -> Self {
        InterferenceRule {
            distance_m: 2.0,
            min_gap: SimDuration::from_secs(10),
            pause: SimDuration::from_secs(3),
            enabled: true,
        }
    }
}

crate::params!(InterferenceRule {
    distance_m: "m", "a lower-id robot this close or closer interferes";
    min_gap: "s", "least time between two interferences of one robot";
    pause: "s", "how long the robot stops after reporting";
    enabled: "", "whether robots check at all";
});

/// One robot's state under the rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InterferenceWatch {
    last_interference: Option<SimTime>,
    paused_until: Option<SimTime>,
}

impl InterferenceWatch {
    /// Check at `now` (every control step while the robot drives a goal: the reference checks
    /// on every navigation feedback): `others` are the other robots' ids and positions (m).
    /// Returns true when the robot interferes now; it must then report and stop, and
    /// [`Self::paused`] holds for `pause`.
    pub fn check(
        &mut self,
        rule: &InterferenceRule,
        now: SimTime,
        me: AgentId,
        at: [f64; 2],
        others: impl IntoIterator<Item = (AgentId, [f64; 2])>,
    ) -> bool {
        if !rule.enabled || self.paused(now) {
            return false;
        }
        // The reference's gap runs from the last interference, not from the last check.
        if self.last_interference.is_some_and(|t| now.saturating_since(t) < rule.min_gap) {
            return false;
        }
        let d2 = rule.distance_m * rule.distance_m;
        let close = others
            .into_iter()
            .any(|(id, p)| id < me && (p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2) <= d2);
        if close {
            self.last_interference = Some(now);
            self.paused_until = Some(now + rule.pause);
        }
        close
    }

    /// Whether the robot is stopped after an interference at `now`.
    pub fn paused(&self, now: SimTime) -> bool {
        self.paused_until.is_some_and(|t| now < t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: f64) -> SimTime {
        SimTime::from_secs_f64(s)
    }

    #[test]
    fn a_lower_id_within_two_metres_stops_the_robot_for_three_seconds() {
        let rule = InterferenceRule::default();
        let mut w = InterferenceWatch::default();
        // Robot 1 at the origin, robot 0 exactly 2 m away (the reference's test is <=):
        // interference at t = 0, paused to t = 3.
        assert!(w.check(&rule, t(0.0), 1, [0.0, 0.0], [(0, [2.0, 0.0])]));
        assert!(w.paused(t(2.9)));
        assert!(!w.paused(t(3.0)));
        // Quiet for 10 s after the interference, then the next one counts.
        assert!(!w.check(&rule, t(9.9), 1, [0.0, 0.0], [(0, [1.5, 0.0])]));
        assert!(w.check(&rule, t(10.0), 1, [0.0, 0.0], [(0, [1.5, 0.0])]));
    }

    #[test]
    fn checks_without_interference_do_not_start_the_gap() {
        let rule = InterferenceRule::default();
        let mut w = InterferenceWatch::default();
        // Nobody close at t = 0 and 1; robot 0 arrives at t = 2: interference at once.
        assert!(!w.check(&rule, t(0.0), 1, [0.0, 0.0], [(0, [5.0, 0.0])]));
        assert!(!w.check(&rule, t(1.0), 1, [0.0, 0.0], [(0, [3.0, 0.0])]));
        assert!(w.check(&rule, t(2.0), 1, [0.0, 0.0], [(0, [1.0, 0.0])]));
    }

    #[test]
    fn higher_ids_and_distant_robots_do_not_interfere() {
        let rule = InterferenceRule::default();
        let mut w = InterferenceWatch::default();
        assert!(!w.check(&rule, t(0.0), 1, [0.0, 0.0], [(2, [0.5, 0.0]), (0, [2.5, 0.0])]));
        let off = InterferenceRule { enabled: false, ..rule };
        assert!(!InterferenceWatch::default().check(&off, t(0.0), 1, [0.0, 0.0], [(0, [0.1, 0.0])]));
    }
}
