//! The interference rule of the patrolling simulator's agent base class, applied by the robot's
//! body (the agent process and the in-process simulation) to every method alike: when a robot
//! with a lower id is within `distance_m`, checked at most every `check_every`, the robot
//! reports interference, stops for `pause` and then resumes its goal.

use scenario::time::{SimDuration, SimTime};

use crate::message::AgentId;

/// The rule's parameters (reference values by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InterferenceRule {
    /// A lower-id robot closer than this (m) interferes.
    pub distance_m: f64,
    /// Least time between two checks of one robot.
    pub check_every: SimDuration,
    /// How long the robot stops after reporting.
    pub pause: SimDuration,
    /// Off: no robot ever checks (an ablation switch; the reference always checks).
    pub enabled: bool,
}

impl Default for InterferenceRule {
    fn default() -> Self {
        InterferenceRule {
            distance_m: 2.0,
            check_every: SimDuration::from_secs(10),
            pause: SimDuration::from_secs(3),
            enabled: true,
        }
    }
}

crate::params!(InterferenceRule {
    distance_m: "m", "a lower-id robot closer than this interferes";
    check_every: "s", "least time between two checks of one robot";
    pause: "s", "how long the robot stops after reporting";
    enabled: "", "whether robots check at all";
});

/// One robot's state under the rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InterferenceWatch {
    last_check: Option<SimTime>,
    paused_until: Option<SimTime>,
}

impl InterferenceWatch {
    /// Run the check at `now` if one is due: `others` are the other robots' ids and positions.
    /// Returns true when the robot interferes now (it must report and stop; [`Self::paused`]
    /// then holds for `pause`).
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
        if self.last_check.is_some_and(|t| now.saturating_since(t) < rule.check_every) {
            return false;
        }
        self.last_check = Some(now);
        let close = others.into_iter().any(|(id, p)| {
            id < me && ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt() < rule.distance_m
        });
        if close {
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
        // Robot 1 at the origin, robot 0 1.5 m away: interference at t = 0, paused to t = 3.
        assert!(w.check(&rule, t(0.0), 1, [0.0, 0.0], [(0, [1.5, 0.0])]));
        assert!(w.paused(t(2.9)));
        assert!(!w.paused(t(3.0)));
        // The next check is due 10 s after the last one.
        assert!(!w.check(&rule, t(9.0), 1, [0.0, 0.0], [(0, [1.5, 0.0])]));
        assert!(w.check(&rule, t(10.0), 1, [0.0, 0.0], [(0, [1.5, 0.0])]));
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
