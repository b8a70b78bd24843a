//! Patrol monitor: waiting times (intervals between successive visits of a target) and their
//! statistics, as shared/docs/baselines.md defines them. The first visit of a target is not an
//! interval.

use scenario::time::SimTime;

use crate::message::AgentId;

/// One visit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Visit {
    pub time: SimTime,
    pub robot: AgentId,
    pub target: u32,
    /// Seconds since the previous visit of this target (None for the first visit).
    pub interval_s: Option<f64>,
}

/// Mean, population standard deviation, min and max of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Summary {
    pub count: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Summary {
    pub fn of(xs: &[f64]) -> Summary {
        if xs.is_empty() {
            return Summary::default();
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let min = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Summary { count: xs.len(), mean, std, min, max }
    }
}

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
        let interval_s = last.map(|t| time.saturating_since(t).as_secs_f64());
        *last = Some(time);
        if let Some(i) = interval_s {
            self.intervals.push(i);
        }
        let v = Visit { time, robot, target, interval_s };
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

    pub fn waiting(&self) -> Summary {
        Summary::of(&self.intervals)
    }

    pub fn never_visited(&self) -> Vec<u32> {
        (0..self.last_visit.len() as u32).filter(|&v| self.last_visit[v as usize].is_none()).collect()
    }

    /// Per-target summaries of intervals.
    pub fn per_target(&self) -> Vec<Summary> {
        let mut per: Vec<Vec<f64>> = vec![Vec::new(); self.last_visit.len()];
        for v in &self.visits {
            if let Some(i) = v.interval_s {
                per[v.target as usize].push(i);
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
        let s = m.waiting();
        assert_eq!((s.count, s.mean, s.std, s.max, s.min), (2, 15.0, 5.0, 20.0, 10.0));
        assert_eq!(m.never_visited(), vec![2]);
        assert_eq!(m.per_target()[0].mean, 15.0);
    }
}
