//! Patrol monitor: waiting times (intervals between successive visits of a target) and their
//! statistics, as shared/docs/baselines.md defines them. The first visit of a target is not an
//! interval.

use scenario::time::{SimDuration, SimTime};

use crate::message::AgentId;

pub use scenario::stats::Summary;
pub use scenario::visit::{Visit, VisitKind};

/// Records the visits of the in-process simulation: every visit is a goal reached (the
/// simulation has no start row and counts no interferences).
#[derive(Clone, Debug)]
pub struct Monitor {
    last_visit: Vec<Option<SimTime>>,
    visits: Vec<Visit>,
    intervals: Vec<f64>,
}

impl Monitor {
    pub fn new(targets: usize) -> Self {
        Monitor { last_visit: vec![None; targets], visits: Vec::new(), intervals: Vec::new() }
    }

    pub fn record(&mut self, time: SimTime, robot: AgentId, target: u32) -> Visit {
        let last = &mut self.last_visit[target as usize];
        let interval: Option<SimDuration> = last.map(|t| time.saturating_since(t));
        *last = Some(time);
        if let Some(i) = interval {
            self.intervals.push(i.as_secs_f64());
        }
        let v = Visit { time, robot, target, interval, interferences: 0, kind: VisitKind::Goal };
        self.visits.push(v);
        v
    }

    pub fn visits(&self) -> &[Visit] {
        &self.visits
    }

    /// All waiting-time samples, seconds.
    pub fn intervals(&self) -> &[f64] {
        &self.intervals
    }

    /// The waiting times' summary; `None` before any target was visited twice.
    pub fn waiting(&self) -> Option<Summary> {
        Summary::of(&self.intervals)
    }

    pub fn never_visited(&self) -> Vec<u32> {
        (0..self.last_visit.len() as u32).filter(|&v| self.last_visit[v as usize].is_none()).collect()
    }

    /// Per-target summaries of intervals (`None` for a target visited less than twice).
    pub fn per_target(&self) -> Vec<Option<Summary>> {
        let mut per: Vec<Vec<f64>> = vec![Vec::new(); self.last_visit.len()];
        for v in &self.visits {
            if let Some(i) = v.interval {
                per[v.target as usize].push(i.as_secs_f64());
            }
        }
        per.iter().map(|xs| Summary::of(xs)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_and_summary_by_hand() {
        let mut m = Monitor::new(3);
        let t = SimTime::from_secs_f64;
        m.record(t(0.0), 0, 0);
        m.record(t(10.0), 1, 0);
        m.record(t(30.0), 0, 0);
        m.record(t(5.0), 0, 1);
        assert_eq!(m.intervals(), &[10.0, 20.0]);
        let s = m.waiting().unwrap();
        assert_eq!((s.count, s.mean, s.std, s.max, s.min), (2, 15.0, 5.0, 20.0, 10.0));
        assert_eq!(m.never_visited(), vec![2]);
        assert_eq!(m.per_target()[0].map(|s| s.mean), Some(15.0));
        assert_eq!(m.per_target()[2], None);
    }
}
