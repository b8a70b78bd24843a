//! The patrol monitor: visits, waiting times (intervals between visits of a target),
//! interferences, the 180 s time series and the world's part of `summary.json`.
//!
//! Rules (documented choices):
//! - which visits count is `[monitor] visits` ([`VisitCounting`]):
//!   - `goal` (the default, the reference monitor's rule: it hears TARGET_REACHED for the vertex
//!     a robot chose as its goal, nothing for vertices passed on the way): a visit when a robot
//!     is within `visit_radius` of the vertex its latest command names as its goal, once per
//!     goal (a new goal, even the same vertex again after another, can count again);
//!   - `passed`: a visit whenever a robot centre *enters* the disc of radius `visit_radius`
//!     around any vertex; staying inside is one visit;
//!   - in both, at time 0 a robot counts the vertex it starts on (the reference's agents report
//!     their start vertex as reached when they begin): in `goal`, the nearest vertex within
//!     `visit_radius`; in `passed`, every vertex whose disc it starts in;
//!   - every robot's visit counts, even if another robot is already there; each row of
//!     `visits.csv` says which kind it is (`start`, `goal`, or `passed`: a vertex that was not
//!     the robot's goal);
//! - the interval of a visit is the time since the previous visit of that target by any robot;
//!   a target's first visit has no interval (the patrolling simulator's rule);
//! - interferences are the ones the agents' bodies report (`allocation::interference`, one rule
//!   for every method, applied where the robot stops for it): each agent's command carries its
//!   cumulative count, and the monitor sums the increments (a restarted agent counts from 0);
//! - `robots_inside_walls` counts samples (robot, physics tick) with the robot's centre on a
//!   blocked cell of the map: physics should keep it at 0.

use std::fmt::Write as _;

use scenario::SimTime;
use scenario::map::OccupancyMap;
use scenario::spec::{MonitorSpec, VisitCounting};
use scenario::stats::{Summary, median};
use scenario::time::SimDuration;
use serde_json::{Value, json};

pub use scenario::visit::{Visit, VisitKind};

/// One row of the time series.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeseriesRow {
    pub time: SimTime,
    /// Intervals (s) that ended in this window; `None` when none did.
    pub window: Option<Summary>,
    pub idleness_mean: f64,
    pub idleness_max: f64,
    pub total_visits: u64,
    pub interferences: u64,
}

/// Watches robot positions and records visits and interferences.
pub struct Monitor {
    targets: Vec<[f64; 2]>,
    radius2: f64,
    period: SimDuration,
    counting: VisitCounting,
    robots: usize,
    /// robot-major: inside[r * targets + t] (`passed` counting)
    inside: Vec<bool>,
    /// Each robot's goal at the last observation, and whether that goal was counted yet.
    goal: Vec<Option<u32>>,
    goal_counted: Vec<bool>,
    /// No observation yet: the next one is the start (time 0).
    at_start: bool,
    last_visit: Vec<Option<SimTime>>,
    visits_per_target: Vec<u64>,
    intervals_per_target: Vec<Vec<f64>>,
    visits: Vec<Visit>,
    interferences: u64,
    /// Each robot's last reported cumulative interference count.
    interferences_reported: Vec<u32>,
    window: Vec<f64>,
    next_row: SimTime,
    rows: Vec<TimeseriesRow>,
    robots_inside_walls: u64,
    last_observed: SimTime,
}

impl Monitor {
    pub fn new(targets: Vec<[f64; 2]>, robots: usize, spec: &MonitorSpec) -> Monitor {
        let n = targets.len();
        let period = spec.timeseries_period;
        Monitor {
            radius2: spec.visit_radius * spec.visit_radius,
            period,
            counting: spec.visits,
            robots,
            inside: vec![false; robots * n],
            goal: vec![None; robots],
            goal_counted: vec![false; robots],
            at_start: true,
            last_visit: vec![None; n],
            visits_per_target: vec![0; n],
            intervals_per_target: vec![Vec::new(); n],
            visits: Vec::new(),
            interferences: 0,
            interferences_reported: vec![0; robots],
            window: Vec::new(),
            next_row: SimTime::ZERO + period,
            rows: Vec::new(),
            robots_inside_walls: 0,
            last_observed: SimTime::ZERO,
            targets,
        }
    }

    /// Observe the robots' positions at `now` (call after every physics step, and once at 0)
    /// with each robot's current goal. `alive[r]` false removes robot r from visits and
    /// interferences.
    pub fn observe(
        &mut self,
        now: SimTime,
        positions: &[[f64; 2]],
        alive: &[bool],
        goals: &[Option<u32>],
        map: &OccupancyMap,
    ) {
        // time-series rows due before this observation
        while self.next_row <= now {
            let t = self.next_row;
            self.push_row(t);
            self.next_row += self.period;
        }
        self.last_observed = now;
        let at_start = std::mem::replace(&mut self.at_start, false);
        for (r, p) in positions.iter().enumerate().take(self.robots) {
            if !alive[r] {
                continue;
            }
            if map.blocked_at(p[0], p[1]) {
                self.robots_inside_walls += 1;
            }
            let goal = goals.get(r).copied().flatten().filter(|&g| (g as usize) < self.targets.len());
            if self.goal[r] != goal {
                self.goal[r] = goal;
                self.goal_counted[r] = false;
            }
            match self.counting {
                VisitCounting::Passed => self.count_passed(now, r, *p, goal, at_start),
                VisitCounting::Goal => self.count_goal(now, r, *p, goal, at_start),
            }
        }
    }

    /// Robot `r`'s agent reports `cumulative` interferences so far (from its command); a count
    /// lower than the last one is a restarted agent counting again from 0.
    pub fn report_interferences(&mut self, r: usize, cumulative: u32) {
        let Some(last) = self.interferences_reported.get_mut(r) else { return };
        let new = if cumulative >= *last { cumulative - *last } else { cumulative };
        self.interferences += u64::from(new);
        *last = cumulative;
    }

    fn within(&self, p: [f64; 2], target: usize) -> bool {
        let v = self.targets[target];
        (p[0] - v[0]).powi(2) + (p[1] - v[1]).powi(2) <= self.radius2
    }

    /// `passed`: every disc the robot enters.
    fn count_passed(&mut self, now: SimTime, r: usize, p: [f64; 2], goal: Option<u32>, at_start: bool) {
        let n = self.targets.len();
        for t in 0..n {
            let now_inside = self.within(p, t);
            let was = std::mem::replace(&mut self.inside[r * n + t], now_inside);
            if now_inside && !was {
                let kind = if at_start {
                    VisitKind::Start
                } else if goal == Some(t as u32) {
                    self.goal_counted[r] = true;
                    VisitKind::Goal
                } else {
                    VisitKind::Passed
                };
                self.record_visit(now, r as u32, t as u32, kind);
            }
        }
    }

    /// `goal`: the start vertex at time 0, then each goal once, when the robot is within reach.
    fn count_goal(&mut self, now: SimTime, r: usize, p: [f64; 2], goal: Option<u32>, at_start: bool) {
        if at_start {
            let d2 = |t: usize| (p[0] - self.targets[t][0]).powi(2) + (p[1] - self.targets[t][1]).powi(2);
            let nearest = (0..self.targets.len()).min_by(|&a, &b| d2(a).total_cmp(&d2(b)));
            if let Some(t) = nearest.filter(|&t| self.within(p, t)) {
                self.record_visit(now, r as u32, t as u32, VisitKind::Start);
            }
            return;
        }
        if let Some(g) = goal
            && !self.goal_counted[r]
            && self.within(p, g as usize)
        {
            self.goal_counted[r] = true;
            self.record_visit(now, r as u32, g, VisitKind::Goal);
        }
    }

    fn record_visit(&mut self, now: SimTime, robot: u32, target: u32, kind: VisitKind) {
        let t = target as usize;
        let interval = self.last_visit[t].map(|prev| now.saturating_since(prev));
        if let Some(i) = interval {
            self.intervals_per_target[t].push(i.as_secs_f64());
            self.window.push(i.as_secs_f64());
        }
        self.last_visit[t] = Some(now);
        self.visits_per_target[t] += 1;
        self.visits.push(Visit {
            time: now,
            robot,
            target,
            interval,
            interferences: self.interferences,
            kind,
        });
    }

    fn push_row(&mut self, t: SimTime) {
        let idle: Vec<f64> = self
            .last_visit
            .iter()
            .map(|l| t.saturating_since(l.unwrap_or(SimTime::ZERO)).as_secs_f64())
            .collect();
        // A graph has at least one vertex; 0 keeps the columns numeric if it had none.
        let (idleness_mean, idleness_max) = Summary::of(&idle).map_or((0.0, 0.0), |s| (s.mean, s.max));
        self.rows.push(TimeseriesRow {
            time: t,
            window: Summary::of(&self.window),
            idleness_mean,
            idleness_max,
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

    /// `visits.csv`: `time_s,robot,target,interval_s,interferences,kind`.
    pub fn visits_csv(&self) -> String {
        let mut s = String::from("time_s,robot,target,interval_s,interferences,kind\n");
        for v in &self.visits {
            let interval = v.interval.map(|d| secs3(d.micros())).unwrap_or_default();
            let _ = writeln!(
                s,
                "{},{},{},{},{},{}",
                secs3(v.time.micros()),
                v.robot,
                v.target,
                interval,
                v.interferences,
                v.kind.name()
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
            // An empty window has no statistics: its columns are left empty.
            let f = |x: fn(&Summary) -> f64| {
                r.window.as_ref().map(|w| format!("{:.3}", x(w))).unwrap_or_default()
            };
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{:.3},{:.3},{},{}",
                secs3(r.time.micros()),
                r.window.map_or(0, |w| w.count),
                f(|w| w.min),
                f(|w| w.mean),
                f(|w| w.std),
                f(|w| w.max),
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
        let st = Summary::of(&all);
        // A statistic of an empty sample is null.
        let opt = |x: Option<f64>| x.map_or(Value::Null, |x| json!(round6(x)));
        let mut per_target = Vec::new();
        let mut target_means = Vec::new();
        for (t, iv) in self.intervals_per_target.iter().enumerate() {
            let s = Summary::of(iv);
            if let Some(s) = s {
                target_means.push(s.mean);
            }
            per_target.push(json!({
                "target": t,
                "visits": self.visits_per_target[t],
                "mean": opt(s.map(|s| s.mean)),
                "std": opt(s.map(|s| s.std)),
                "max": opt(s.map(|s| s.max)),
            }));
        }
        let means = Summary::of(&target_means);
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
            "visits_counted": self.counting.name(),
            "targets": self.targets.len(),
            "targets_never_visited": never,
            "total_visits": self.visits.len(),
            "waiting": {
                "mean": opt(st.map(|s| s.mean)),
                "std": opt(st.map(|s| s.std)),
                "max": opt(st.map(|s| s.max)),
                "min": opt(st.map(|s| s.min)),
                "count": st.map_or(0, |s| s.count),
                "median": opt(median(&all)),
            },
            "per_target": per_target,
            "worst_idleness": opt(means.map(|s| s.max)),
            "average_idleness": opt(means.map(|s| s.mean)),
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

    fn spec(visits: VisitCounting, period_s: u64) -> MonitorSpec {
        MonitorSpec { visit_radius: 0.5, timeseries_period: SimDuration::from_secs(period_s), visits }
    }

    fn t(s: u64) -> SimTime {
        SimTime(s * 1_000_000)
    }

    #[test]
    fn visits_intervals_and_series() {
        let map = open_map();
        let mut m = Monitor::new(vec![[2.0, 2.0], [10.0, 10.0]], 1, &spec(VisitCounting::Passed, 10));
        let none = [None];
        m.observe(t(0), &[[2.0, 2.0]], &[true], &none, &map); // starts on target 0: a visit at 0
        m.observe(t(1), &[[2.1, 2.0]], &[true], &none, &map); // still inside: no new visit
        m.observe(t(5), &[[10.0, 10.2]], &[true], &none, &map); // target 1, first visit
        m.observe(t(12), &[[2.0, 2.3]], &[true], &[Some(0)], &map); // target 0 again: interval 12 s
        assert_eq!(m.visits().len(), 3);
        assert_eq!(m.visits()[2].interval, Some(SimDuration::from_secs(12)));
        assert_eq!(m.visits()[1].interval, None);
        let csv = m.visits_csv();
        assert_eq!(csv.lines().next(), Some("time_s,robot,target,interval_s,interferences,kind"));
        assert_eq!(csv.lines().nth(1), Some("0.000,0,0,,0,start"));
        assert_eq!(csv.lines().nth(2), Some("5.000,0,1,,0,passed"));
        assert_eq!(csv.lines().nth(3), Some("12.000,0,0,12.000,0,goal"));
        m.observe(t(25), &[[5.0, 5.0]], &[true], &none, &map);
        // rows at 10 s (no interval ended yet) and 20 s (the 12 s interval)
        let rows = m.timeseries();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].window, None);
        assert_eq!(rows[1].window.map(|w| w.count), Some(1));
        assert_eq!(rows[1].idleness_max, 15.0); // target 1 last visited at 5 s
        let j = m.summary_json(25.0);
        assert_eq!(j["waiting"]["count"], 1);
        assert_eq!(j["waiting"]["mean"], 12.0);
        assert_eq!(j["complete_cycles"], 1);
        assert_eq!(j["targets_never_visited"], json!([]));
    }

    /// A robot drives from (1, 5) along y = 5 through vertex A = (5, 5) to its goal B = (9, 5),
    /// one metre a second, with a start vertex S = (1, 5) under it.
    fn drive_through_a_to_b(counting: VisitCounting) -> Monitor {
        let map = open_map();
        let targets = vec![[1.0, 5.0], [5.0, 5.0], [9.0, 5.0]];
        let mut m = Monitor::new(targets, 1, &spec(counting, 180));
        m.observe(t(0), &[[1.0, 5.0]], &[true], &[None], &map);
        for s in 1..=10 {
            let x = (1 + s).min(9) as f64;
            m.observe(t(s), &[[x, 5.0]], &[true], &[Some(2)], &map);
        }
        m
    }

    #[test]
    fn goal_counting_counts_the_goal_only_and_passed_counts_every_vertex_on_the_way() {
        let kinds = |m: &Monitor| m.visits().iter().map(|v| (v.target, v.kind, v.time)).collect::<Vec<_>>();
        let goal = drive_through_a_to_b(VisitCounting::Goal);
        assert_eq!(kinds(&goal), vec![(0, VisitKind::Start, t(0)), (2, VisitKind::Goal, t(8))]);
        let passed = drive_through_a_to_b(VisitCounting::Passed);
        assert_eq!(
            kinds(&passed),
            vec![(0, VisitKind::Start, t(0)), (1, VisitKind::Passed, t(4)), (2, VisitKind::Goal, t(8))]
        );
        assert_eq!(goal.summary_json(10.0)["visits_counted"], "goal");
        assert_eq!(passed.summary_json(10.0)["visits_counted"], "passed");
    }

    #[test]
    fn a_goal_counts_once_until_the_robot_picks_another() {
        let map = open_map();
        let mut m = Monitor::new(vec![[5.0, 5.0], [15.0, 5.0]], 1, &spec(VisitCounting::Goal, 180));
        m.observe(t(0), &[[10.0, 5.0]], &[true], &[None], &map); // starts on no vertex: no visit
        m.observe(t(1), &[[5.0, 5.0]], &[true], &[Some(0)], &map); // reaches goal 0
        m.observe(t(2), &[[5.2, 5.0]], &[true], &[Some(0)], &map); // still goal 0: no new visit
        m.observe(t(3), &[[10.0, 5.0]], &[true], &[Some(1)], &map); // on its way to 1
        m.observe(t(4), &[[5.0, 5.0]], &[true], &[Some(0)], &map); // goal 0 again: counts
        m.observe(t(5), &[[5.0, 5.0]], &[true], &[None], &map); // no goal: nothing
        let got: Vec<_> = m.visits().iter().map(|v| (v.time, v.target, v.interval)).collect();
        assert_eq!(got, vec![(t(1), 0, None), (t(4), 0, Some(SimDuration::from_secs(3)))]);
    }

    #[test]
    fn interferences_are_the_sum_of_the_agents_reports_and_a_restart_counts_from_zero() {
        let mut m = Monitor::new(vec![[19.0, 19.0]], 2, &spec(VisitCounting::Goal, 180));
        m.report_interferences(0, 2);
        m.report_interferences(1, 1);
        m.report_interferences(0, 2); // the same cumulative count again: nothing new
        assert_eq!(m.interferences(), 3);
        m.report_interferences(0, 3);
        m.report_interferences(0, 1); // restarted: its count starts again
        assert_eq!(m.interferences(), 5);
        m.report_interferences(7, 9); // no such robot
        assert_eq!(m.interferences(), 5);
    }

    #[test]
    fn secs3_rounds_deterministically() {
        assert_eq!(secs3(0), "0.000");
        assert_eq!(secs3(1_234_500), "1.235");
        assert_eq!(secs3(59_999_999), "60.000");
    }
}
