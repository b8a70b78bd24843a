//! A visit of a target by a robot: what the world's monitor records and writes to
//! `visits.csv`, what the in-process simulation's monitor records, and what the harness reads
//! back from `visits.csv`. One type for all three, so a column means the same everywhere.

use crate::time::{SimDuration, SimTime};

/// Why a visit counted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VisitKind {
    /// The vertex the robot started on, at time 0.
    Start,
    /// The robot reached the vertex it had chosen as its goal.
    Goal,
    /// The robot passed a vertex that was not its goal (counted under `visits = "passed"` only).
    Passed,
}

impl VisitKind {
    /// The `kind` column's word.
    pub fn name(self) -> &'static str {
        match self {
            VisitKind::Start => "start",
            VisitKind::Goal => "goal",
            VisitKind::Passed => "passed",
        }
    }

    /// The kind a `kind` column's word names.
    pub fn from_name(name: &str) -> Option<VisitKind> {
        [VisitKind::Start, VisitKind::Goal, VisitKind::Passed].into_iter().find(|k| k.name() == name)
    }
}

/// One visit of a target by a robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Visit {
    pub time: SimTime,
    pub robot: u32,
    pub target: u32,
    /// Time since the previous visit of this target; `None` on its first visit.
    pub interval: Option<SimDuration>,
    /// The world's cumulative interference count at the time of the visit (0 where nothing
    /// counts interferences: the in-process simulation).
    pub interferences: u64,
    pub kind: VisitKind,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_names_read_back() {
        for k in [VisitKind::Start, VisitKind::Goal, VisitKind::Passed] {
            assert_eq!(VisitKind::from_name(k.name()), Some(k));
        }
        assert_eq!(VisitKind::from_name("Goal"), None);
    }
}
