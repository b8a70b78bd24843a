//! What an agent writes in its log: one line per noteworthy event (never one per tick), built by
//! the core as plain values and printed by the process shell.

use std::fmt;

use scenario::time::SimTime;

use crate::nav::Pose;
use crate::watchdog::IdleReason;

/// A line for the agent's log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Note {
    /// Navigation found the arc `from -> to` blocked.
    ArcBlocked { from: u32, to: u32, at: SimTime, pose: Pose },
    /// The robot cannot get out of the dead-end vertex `vertex` by its only exit toward `toward`:
    /// it keeps recovering rather than mark that exit blocked.
    DeadEnd { vertex: u32, toward: u32, at: SimTime, pose: Pose },
    /// The robot has held no goal since `since`.
    Idle { since: SimTime, reason: IdleReason, pose: Pose },
    /// No progress toward `goal` since `since` (a warning).
    Stuck { since: SimTime, at: SimTime, goal: Option<u32>, pose: Pose },
    /// Moving again after a stuck spell of this many seconds.
    Unstuck { at: SimTime, after_s: f64 },
    /// No progress toward `goal` since `since`, for too long: the agent gives up.
    GiveUp { since: SimTime, at: SimTime, goal: Option<u32>, pose: Pose },
}

impl Note {
    /// Whether the line is a warning (also for stderr, which the harness shows).
    pub fn is_warning(&self) -> bool {
        matches!(
            self,
            Note::ArcBlocked { .. } | Note::DeadEnd { .. } | Note::Stuck { .. } | Note::GiveUp { .. }
        )
    }
}

/// `(x, y)` of a pose, two decimals.
struct Near(Pose);

impl fmt::Display for Near {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "near ({:.2}, {:.2})", self.0.position.x, self.0.position.y)
    }
}

/// "vertex 7" or "no goal".
struct Goal(Option<u32>);

impl fmt::Display for Goal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(v) => write!(f, "vertex {v}"),
            None => write!(f, "no goal"),
        }
    }
}

impl fmt::Display for Note {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Note::ArcBlocked { from, to, at, pose } => {
                write!(f, "arc {from} -> {to} blocked at t={at} {} heading {:.2}", Near(pose), pose.heading)
            }
            Note::DeadEnd { vertex, toward, at, pose } => write!(
                f,
                "cannot leave dead-end vertex {vertex} toward {toward} at t={at} {}: recovering (turn, back up, \
                 re-plan) instead of marking its only exit blocked",
                Near(pose)
            ),
            Note::Idle { since, reason, pose } => write!(f, "idle since t={since} {}: {reason}", Near(pose)),
            Note::Stuck { since, at, goal, pose } => write!(
                f,
                "warning: stuck: no progress toward {} since t={since} ({:.0} s) {} with free space around",
                Goal(goal),
                at.saturating_since(since).as_secs_f64(),
                Near(pose)
            ),
            Note::Unstuck { at, after_s } => write!(f, "moving again at t={at} after {after_s:.0} s stuck"),
            Note::GiveUp { since, at, goal, pose } => write!(
                f,
                "stuck: no progress toward {} for {:.0} s (since t={since}) {} with free space around: giving up",
                Goal(goal),
                at.saturating_since(since).as_secs_f64(),
                Near(pose)
            ),
        }
    }
}
