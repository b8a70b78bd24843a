//! The patrol monitor: visits, waiting times (intervals between visits of a target),
//! interferences, the 180 s time series and the world's part of `summary.json`.
//!
//! Rules (documented choices):
//! - a target is visited when a robot centre *enters* the disc of radius `visit_radius` around
//!   its vertex (also at time 0 if it starts inside); staying inside is one visit; every robot
//!   entering counts, even if another robot is already there;
//! - the interval of a visit is the time since the previous visit of that target by any robot;
//!   a target's first visit has no interval (the patrolling simulator's rule);
//! - an interference is counted for robot i when a robot with a lower id is within 2 m of it,
//!   at most once every 10 s per robot (the rule the baselines use, applied by the monitor so
//!   the count is the same whatever method runs);
//! - `robots_inside_walls` counts samples (robot, physics tick) with the robot's centre on a
//!   blocked cell of the map: physics should keep it at 0.

use std::fmt::Write as _;

use scenario::SimTime;
use scenario::map::OccupancyMap;
use scenario::time::SimDuration;
use serde_json::{Value, json};

/// Interference rule parameters (baselines.md).
pub const INTERFERENCE_DISTANCE: f64 = 2.0;
pub const INTERFERENCE_MIN_GAP: SimDuration = SimDuration::from_secs(10);

/// One visit of a target by a robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Visit {
    pub time: SimTime,
    pub robot: u32,
    pub target: u32,
    /// Time since the previous visit of this target; `None` on its first visit.
    pub interval: Option<SimDuration>,
    /// Cumulative interference count at the time of the visit.
    pub interferences: u64,
}

/// One row of the time series.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeseriesRow {
    pub time: SimTime,
    /// Intervals (s) that ended in this window.
    pub window: Stats,
    pub idleness_mean: f64,
    pub idleness_max: f64,
    pub total_visits: u64,
    pub interferences: u64,
}

/// Summary statistics of a sample (population std).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub count: u64,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(xs: &[f64]) -> Stats {
        if xs.is_empty() {
            return Stats::default();
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        Stats {
            count: xs.len() as u64,
            mean,
            std: var.sqrt(),
            min: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// Watches robot positions and records visits and interferences.
pub struct Monitor {
    targets: Vec<[f64; 2]>,
    radius2: f64,
    period: SimDuration,
    robots: usize,
    /// robot-major: inside[r * targets + t]
    inside: Vec<bool>,
    last_visit: Vec<Option<SimTime>>,
    visits_per_target: Vec<u64>,
    intervals_per_target: Vec<Vec<f64>>,
    visits: Vec<Visit>,
    interferences: u64,
    last_interference: Vec<Option<SimTime>>,
    window: Vec<f64>,
    next_row: SimTime,
    rows: Vec<TimeseriesRow>,
    robots_inside_walls: u64,
    last_observed: SimTime,
}

impl Monitor {
    pub fn new(targets: Vec<[f64; 2]>, robots: usize, visit_radius: f64, period: SimDuration) -> Monitor {
        let n = targets.len();
        Monitor {
            radius2: visit_radius * visit_radius,
            period,
            robots,
            inside: vec![false; robots * n],
            last_visit: vec![None; n],
            visits_per_target: vec![0; n],
            intervals_per_target: vec![Vec::new(); n],
            visits: Vec::new(),
            interferences: 0,
            last_interference: vec![None; robots],
            window: Vec::new(),
            next_row: SimTime::ZERO + period,
            rows: Vec::new(),
            robots_inside_walls: 0,
            last_observed: SimTime::ZERO,
            targets,
        }
    }

    /// Observe the robots' positions at `now` (call after every physics step, and once at 0).
    /// `alive[r]` false removes robot r from visits and interferences.
    pub fn observe(&mut self, now: SimTime, positions: &[[f64; 2]], alive: &[bool], map: &OccupancyMap) {
        // time-series rows due before this observation
        while self.next_row <= now {
            let t = self.next_row;
            self.push_row(t);
            self.next_row += self.period;
        }
        self.last_observed = now;
        let n = self.targets.len();
        for (r, p) in positions.iter().enumerate().take(self.robots) {
            if !alive[r] {
                continue;
            }
            if map.blocked_at(p[0], p[1]) {
                self.robots_inside_walls += 1;
            }
            for t in 0..n {
                let v = self.targets[t];
                let dx = p[0] - v[0];
                let dy = p[1] - v[1];
                let now_inside = dx * dx + dy * dy <= self.radius2;
                let was = std::mem::replace(&mut self.inside[r * n + t], now_inside);
                if now_inside && !was {
                    self.record_visit(now, r as u32, t as u32);
                }
            }
        }
        for i in 1..positions.len().min(self.robots) {
            if !alive[i]
                || self.last_interference[i].is_some_and(|t| now.saturating_since(t) < INTERFERENCE_MIN_GAP)
            {
                continue;
            }
            let p = positions[i];
            let close = (0..i).any(|j| {
                alive[j] && {
                    let dx = positions[j][0] - p[0];
                    let dy = positions[j][1] - p[1];
                    dx * dx + dy * dy <= INTERFERENCE_DISTANCE * INTERFERENCE_DISTANCE
                }
            });
            if close {
                self.interferences += 1;
                self.last_interference[i] = Some(now);
            }
        }
    }

    fn record_visit(&mut self, now: SimTime, robot: u32, target: u32) {
        let t = target as usize;
        let interval = self.last_visit[t].map(|prev| now.saturating_since(prev));
        if let Some(i) = interval {
            self.intervals_per_target[t].push(i.as_secs_f64());
            self.window.push(i.as_secs_f64());
        }
        self.last_visit[t] = Some(now);
        self.visits_per_target[t] += 1;
        self.visits.push(Visit { time: now, robot, target, interval, interferences: self.interferences });
    }

    fn push_row(&mut self, t: SimTime) {
        let idle: Vec<f64> = self
            .last_visit
            .iter()
            .map(|l| t.saturating_since(l.unwrap_or(SimTime::ZERO)).as_secs_f64())
            .collect();
        let idle_stats = Stats::of(&idle);
        self.rows.push(TimeseriesRow {
            time: t,
            window: Stats::of(&self.window),
            idleness_mean: idle_stats.mean,
            idleness_max: idle_stats.max,
            total_visits: self.visits.len() as u64,
            interferences: self.interferences,
        });
        self.window.clear();
    }

    pub fn visits(&self) -> &[Visit] {
        &self.visits
    }
    pub fn timeseries(&self) -> &[TimeseriesRow] {
        &self.rows
    }
    pub fn interferences(&self) -> u64 {
        self.interferences
    }
    pub fn robots_inside_walls(&self) -> u64 {
        self.robots_inside_walls
    }
    /// Instantaneous idleness of every target at `now` (time since its last visit, or since 0).
    pub fn idleness(&self, now: SimTime) -> impl Iterator<Item = SimDuration> + '_ {
        self.last_visit.iter().map(move |l| now.saturating_since(l.unwrap_or(SimTime::ZERO)))
    }

    /// `visits.csv`: `time_s,robot,target,interval_s,interferences`.
    pub fn visits_csv(&self) -> String {
        let mut s = String::from("time_s,robot,target,interval_s,interferences\n");
        for v in &self.visits {
            let interval = v.interval.map(|d| secs3(d.micros())).unwrap_or_default();
            let _ = writeln!(
                s,
                "{},{},{},{},{}",
                secs3(v.time.micros()),
                v.robot,
                v.target,
                interval,
                v.interferences
            );
        }
        s
    }

    /// `timeseries.csv`, one row per period.
    pub fn timeseries_csv(&self) -> String {
        let mut s = String::from(
            "time_s,window_intervals,window_min_s,window_mean_s,window_std_s,window_max_s,idleness_mean_s,idleness_max_s,total_visits,interferences\n",
        );
        for r in &self.rows {
            let w = &r.window;
            let f = |x: f64| if w.count == 0 { String::new() } else { format!("{x:.3}") };
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{:.3},{:.3},{},{}",
                secs3(r.time.micros()),
                w.count,
                f(w.min),
                f(w.mean),
                f(w.std),
                f(w.max),
                r.idleness_mean,
                r.idleness_max,
                r.total_visits,
                r.interferences
            );
        }
        s
    }

    /// The world's part of `summary.json`.
    pub fn summary_json(&self, sim_seconds: f64) -> Value {
        let all: Vec<f64> = self.intervals_per_target.iter().flatten().copied().collect();
        let st = Stats::of(&all);
        let opt = |present: bool, x: f64| if present { json!(round6(x)) } else { Value::Null };
        let mut sorted = all.clone();
        sorted.sort_by(f64::total_cmp);
        let median = if sorted.is_empty() {
            Value::Null
        } else if sorted.len() % 2 == 1 {
            json!(round6(sorted[sorted.len() / 2]))
        } else {
            json!(round6((sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2]) / 2.0))
        };
        let mut per_target = Vec::new();
        let mut target_means = Vec::new();
        for (t, iv) in self.intervals_per_target.iter().enumerate() {
            let s = Stats::of(iv);
            if s.count > 0 {
                target_means.push(s.mean);
            }
            per_target.push(json!({
                "target": t,
                "visits": self.visits_per_target[t],
                "mean": opt(s.count > 0, s.mean),
                "std": opt(s.count > 0, s.std),
                "max": opt(s.count > 0, s.max),
            }));
        }
        let means = Stats::of(&target_means);
        let never: Vec<u32> = self
            .visits_per_target
            .iter()
            .enumerate()
            .filter(|(_, v)| **v == 0)
            .map(|(t, _)| t as u32)
            .collect();
        let minutes = sim_seconds / 60.0;
        json!({
            "sim_seconds": round6(sim_seconds),
            "targets": self.targets.len(),
            "targets_never_visited": never,
            "total_visits": self.visits.len(),
            "waiting": {
                "mean": opt(st.count > 0, st.mean),
                "std": opt(st.count > 0, st.std),
                "max": opt(st.count > 0, st.max),
                "min": opt(st.count > 0, st.min),
                "count": st.count,
                "median": median,
            },
            "per_target": per_target,
            "worst_idleness": opt(means.count > 0, means.max),
            "average_idleness": opt(means.count > 0, means.mean),
            "complete_cycles": self.visits_per_target.iter().copied().min().unwrap_or(0),
            "interferences": self.interferences,
            "interference_rate_per_min": if minutes > 0.0 { round6(self.interferences as f64 / minutes) } else { 0.0 },
            "robots_inside_walls": self.robots_inside_walls,
        })
    }
}

/// Microseconds as decimal seconds with exactly 3 decimals (rounded half up), e.g. `12.346`.
pub fn secs3(micros: u64) -> String {
    let ms = (micros + 500) / 1000;
    format!("{}.{:03}", ms / 1000, ms % 1000)
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::map::Cell;
    use std::path::PathBuf;

    fn open_map() -> OccupancyMap {
        OccupancyMap {
            width: 20,
            height: 20,
            resolution: 1.0,
            origin: [0.0, 0.0],
            cells: vec![Cell::Free; 400],
            yaml_file: PathBuf::new(),
            image_file: PathBuf::new(),
        }
    }

    #[test]
    fn visits_intervals_and_series() {
        let map = open_map();
        let mut m = Monitor::new(vec![[2.0, 2.0], [10.0, 10.0]], 1, 0.5, SimDuration::from_secs(10));
        let t = |s: u64| SimTime(s * 1_000_000);
        m.observe(t(0), &[[2.0, 2.0]], &[true], &map); // starts on target 0: a visit at 0
        m.observe(t(1), &[[2.1, 2.0]], &[true], &map); // still inside: no new visit
        m.observe(t(5), &[[10.0, 10.2]], &[true], &map); // target 1, first visit
        m.observe(t(12), &[[2.0, 2.3]], &[true], &map); // target 0 again: interval 12 s
        assert_eq!(m.visits().len(), 3);
        assert_eq!(m.visits()[2].interval, Some(SimDuration::from_secs(12)));
        assert_eq!(m.visits()[1].interval, None);
        let csv = m.visits_csv();
        assert_eq!(csv.lines().nth(1), Some("0.000,0,0,,0"));
        assert_eq!(csv.lines().nth(3), Some("12.000,0,0,12.000,0"));
        m.observe(t(25), &[[5.0, 5.0]], &[true], &map);
        // rows at 10 s (no interval ended yet) and 20 s (the 12 s interval)
        let rows = m.timeseries();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].window.count, 0);
        assert_eq!(rows[1].window.count, 1);
        assert_eq!(rows[1].idleness_max, 15.0); // target 1 last visited at 5 s
        let j = m.summary_json(25.0);
        assert_eq!(j["waiting"]["count"], 1);
        assert_eq!(j["waiting"]["mean"], 12.0);
        assert_eq!(j["complete_cycles"], 1);
        assert_eq!(j["targets_never_visited"], json!([]));
    }

    #[test]
    fn interference_needs_a_lower_id_within_two_metres_and_waits_ten_seconds() {
        let map = open_map();
        let mut m = Monitor::new(vec![[19.0, 19.0]], 2, 0.5, SimDuration::from_secs(180));
        let pos = [[5.0, 5.0], [6.5, 5.0]];
        for s in 0..25 {
            m.observe(SimTime(s * 1_000_000), &pos, &[true, true], &map);
        }
        assert_eq!(m.interferences(), 3); // at 0, 10 and 20 s
    }

    #[test]
    fn secs3_rounds_deterministically() {
        assert_eq!(secs3(0), "0.000");
        assert_eq!(secs3(1_234_500), "1.235");
        assert_eq!(secs3(59_999_999), "60.000");
    }
}
