//! What the report shows, computed from a run's files: per team size, the Table-3 statistics of
//! each method, the waiting-time samples for the histogram and scatter, and the ANOVA + Tukey
//! summary over the 3-minute global waiting-time samples.
//!
//! Choices (see docs/fidelity.md, "Statistics"):
//! - Table 3 pools every interval of every trial of a method (the paper shows its "most
//!   significant trial", which it does not define); pooled mean and population std are combined
//!   exactly from the per-trial statistics of `summary.json`, max is the largest.
//! - The ANOVA's observations are the `window_mean_s` values of `timeseries.csv` (the mean waiting
//!   time of the intervals completed in each 180 s window, the paper's "global waiting time of all
//!   targets recorded every 3 min"), all trials of a method pooled into one group; windows with no
//!   completed interval carry no sample and are skipped. Tukey uses alpha = 0.05.
//! - A method of a team with a failed trial shows "failed" (one with a trial that has no
//!   results by design, "no results") instead of figures, and is left out of the ANOVA, the
//!   Tukey tables and the ranks, even if its other trials ended ok: its figures would pool fewer
//!   trials than the other methods', breaking the design where trial k of every method meets
//!   the same world.

use crate::bound::CyclicBound;
use crate::results::{RunData, Summary, TrialStatus, WaitingStats, method_order};
use crate::stats::{Group, TukeyHsd, tukey_hsd};

/// Significance level of the Tukey test.
pub const ALPHA: f64 = 0.05;

/// Waiting-time statistics pooled over trials.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pooled {
    pub count: u64,
    pub mean: f64,
    pub std: f64,
    pub max: f64,
}

/// Pools per-trial statistics exactly: N = sum n_i, M = sum n_i m_i / N,
/// var = sum n_i (s_i^2 + (m_i - M)^2) / N (population variances), max = max of maxima.
pub fn pool(stats: &[&WaitingStats]) -> Pooled {
    let with: Vec<&&WaitingStats> = stats.iter().filter(|s| s.count > 0).collect();
    let n: u64 = with.iter().map(|s| s.count).sum();
    if n == 0 {
        return Pooled { count: 0, mean: f64::NAN, std: f64::NAN, max: f64::NAN };
    }
    let nf = n as f64;
    let mean = with.iter().map(|s| s.count as f64 * s.mean).sum::<f64>() / nf;
    let var = with
        .iter()
        .map(|s| s.count as f64 * (s.std * s.std + (s.mean - mean) * (s.mean - mean)))
        .sum::<f64>()
        / nf;
    let max = with.iter().map(|s| s.max).fold(f64::NEG_INFINITY, f64::max);
    Pooled { count: n, mean, std: var.max(0.0).sqrt(), max }
}

/// Whether a method of a team has figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodStatus {
    Ok,
    /// `failed` of its `trials` failed.
    Failed {
        failed: usize,
        trials: usize,
    },
    /// A trial had no results by design (the world was killed on purpose).
    NoResults,
}

impl MethodStatus {
    pub fn is_ok(self) -> bool {
        self == MethodStatus::Ok
    }

    /// What the tables and figures show instead of figures ("" when ok).
    pub fn label(self) -> &'static str {
        match self {
            MethodStatus::Ok => "",
            MethodStatus::Failed { .. } => "failed",
            MethodStatus::NoResults => "no results",
        }
    }

    /// e.g. "failed: 1 of 3 trials".
    pub fn describe(self) -> String {
        match self {
            MethodStatus::Ok => "ok".into(),
            MethodStatus::Failed { failed, trials } => format!("failed: {failed} of {trials} trials"),
            MethodStatus::NoResults => "no results: the world was killed on purpose".into(),
        }
    }
}

/// Whether `method` of a team of `agents` has figures (see the module doc).
pub fn method_status(summary: &Summary, agents: u32, method: &str) -> MethodStatus {
    let statuses: Vec<TrialStatus> = summary
        .trials
        .iter()
        .filter(|t| t.agents == agents && t.method == method)
        .map(|t| t.status)
        .collect();
    let failed = statuses.iter().filter(|s| **s == TrialStatus::Failed).count();
    if failed > 0 {
        MethodStatus::Failed { failed, trials: statuses.len() }
    } else if statuses.contains(&TrialStatus::NoResults) {
        MethodStatus::NoResults
    } else {
        MethodStatus::Ok
    }
}

/// One method within one team size.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodResult {
    pub method: String,
    pub trials: usize,
    /// Not ok: the table is empty (NaN) and there are no samples.
    pub status: MethodStatus,
    pub table: Pooled,
    /// Each trial's own statistics (empty unless ok), for error bars across trials.
    pub per_trial: Vec<Pooled>,
    /// Every interval (waiting time), s, with its target id and visit time, all trials.
    pub samples: Vec<Sample>,
    /// The 3-minute global waiting-time samples (ANOVA observations).
    pub window_means: Vec<f64>,
}

/// One waiting-time sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub target: u32,
    pub time_s: f64,
    pub waiting_s: f64,
}

/// Everything shown for one team size.
#[derive(Clone, Debug, PartialEq)]
pub struct TeamResult {
    pub agents: u32,
    /// Number of targets of the graph (from the trials' world summaries).
    pub targets: u32,
    /// In the paper's method order.
    pub methods: Vec<MethodResult>,
    pub bound: Option<CyclicBound>,
    /// The ANOVA + Tukey summary, or why it could not be computed.
    pub tukey: Result<TukeyHsd, String>,
    /// Methods left out of the ANOVA, Tukey and ranks, and why ("DTAG: failed: 1 of 1 trials").
    pub left_out: Vec<String>,
    /// The paper's Table 3 column values for this team, when the run is the Cumberland
    /// virtual experiment with 2, 4 or 6 robots.
    pub paper: Option<&'static PaperTeam>,
    /// Wall moves, kills and partitions, marked on every time axis.
    pub events: Vec<super::context::TimeEvent>,
}

/// The paper's Table 3 values for one team size (seconds).
#[derive(Debug, PartialEq)]
pub struct PaperTeam {
    pub agents: u32,
    /// (method, mean, std dev, max), in the paper's column order.
    pub columns: [(&'static str, f64, f64, f64); 4],
}

/// Elgibreen & al. 2019, Table 3: waiting time metrics with two, four and six virtual robots
/// on the Cumberland map.
pub const PAPER_TABLE3: [PaperTeam; 3] = [
    PaperTeam {
        agents: 2,
        columns: [
            ("saude", 270.5, 173.1, 582.9),
            ("dtap", 357.5, 143.2, 733.1),
            ("dtas", 291.7, 203.7, 1134.4),
            ("dtag", 351.4, 141.6, 565.9),
        ],
    },
    PaperTeam {
        agents: 4,
        columns: [
            ("saude", 121.6, 77.6, 396.0),
            ("dtap", 153.8, 72.7, 450.5),
            ("dtas", 403.0, 412.3, 1218.8),
            ("dtag", 149.7, 89.2, 520.8),
        ],
    },
    PaperTeam {
        agents: 6,
        columns: [
            ("saude", 93.2, 103.7, 776.1),
            ("dtap", 100.6, 55.9, 307.2),
            ("dtas", 147.2, 110.6, 1284.1),
            ("dtag", 96.6, 63.8, 350.5),
        ],
    },
];

/// True when the run is on the Cumberland map (the paper's virtual experiment).
pub fn is_cumberland(summary: &Summary) -> bool {
    let s = &summary.scenario;
    [&s.name, &s.file].into_iter().any(|t| {
        let t = t.to_ascii_lowercase();
        t.contains("cumberland") || t.contains("paper-virtual")
    })
}

/// True when the run is the paper's virtual experiment: Cumberland, 30 simulated minutes, and
/// no fault of any kind seen in any trial (no message dropped, delayed, duplicated, reordered
/// or cut off, no process killed). Only then are the paper's columns beside ours.
pub fn is_paper_experiment(summary: &Summary) -> bool {
    let clean = |t: &crate::results::TrialSummary| {
        let f = &t.faults;
        f.dropped + f.delayed + f.duplicated + f.reordered.unwrap_or(0) + f.partitioned.unwrap_or(0) == 0
            && f.crashes.unwrap_or(0) == 0
            && !t.processes.deaths.iter().any(|d| d.injected)
    };
    is_cumberland(summary)
        && (summary.scenario.duration_seconds - 1800.0).abs() < 1e-6
        && summary.trials.iter().all(clean)
}

/// The paper's Table 3 column for this run and team size, if it applies.
pub fn paper_team(summary: &Summary, agents: u32) -> Option<&'static PaperTeam> {
    if !is_paper_experiment(summary) {
        return None;
    }
    PAPER_TABLE3.iter().find(|p| p.agents == agents)
}

/// Methods of one team size, in the paper's order.
pub fn methods_of(summary: &Summary, agents: u32) -> Vec<String> {
    let mut m: Vec<String> =
        summary.trials.iter().filter(|t| t.agents == agents).map(|t| t.method.clone()).collect();
    m.sort_by_key(|a| method_order(a));
    m.dedup();
    m
}

/// The Table-3 statistics of one method and team, pooled over its trials (empty, NaN, unless
/// the method is ok: see [`method_status`]).
pub fn table_entry(summary: &Summary, agents: u32, method: &str) -> (usize, Pooled) {
    let trials: Vec<&crate::results::TrialSummary> =
        summary.trials.iter().filter(|t| t.agents == agents && t.method == method).collect();
    if !method_status(summary, agents, method).is_ok() {
        return (trials.len(), pool(&[]));
    }
    let stats: Vec<&WaitingStats> = trials.iter().map(|t| &t.waiting).collect();
    (stats.len(), pool(&stats))
}

/// Analyses every team size of a run.
pub fn analyse(run: &RunData) -> Vec<TeamResult> {
    let summary = &run.summary;
    summary.team_sizes().into_iter().map(|agents| analyse_team(run, agents)).collect()
}

fn analyse_team(run: &RunData, agents: u32) -> TeamResult {
    let summary = &run.summary;
    let methods: Vec<MethodResult> =
        methods_of(summary, agents).into_iter().map(|method| method_result(run, agents, method)).collect();
    let groups: Vec<Group> = methods
        .iter()
        .filter(|m| m.status.is_ok() && !m.window_means.is_empty())
        .map(|m| Group { name: m.method.clone(), values: m.window_means.clone() })
        .collect();
    let left_out = methods
        .iter()
        .filter(|m| !m.status.is_ok())
        .map(|m| format!("{}: {}", display_name(&m.method), m.status.describe()))
        .collect();
    let tukey = tukey_hsd(&groups, ALPHA).map_err(|e| e.to_string());
    TeamResult {
        agents,
        targets: summary.trials.iter().find(|t| t.agents == agents).map_or(0, |t| t.targets),
        methods,
        bound: summary.bound_for(agents).cloned(),
        tukey,
        left_out,
        paper: paper_team(summary, agents),
        events: Vec::new(),
    }
}

/// One method's table, samples and ANOVA observations; none unless it is ok (the run's CSVs
/// hold no row of a failed trial anyway).
fn method_result(run: &RunData, agents: u32, method: String) -> MethodResult {
    let summary = &run.summary;
    let status = method_status(summary, agents, &method);
    let (trials, table) = table_entry(summary, agents, &method);
    let mine = |k: &crate::results::TrialKey| status.is_ok() && k.agents == agents && k.method == method;
    let samples = run
        .visits
        .iter()
        .filter(|(k, _)| mine(k))
        .filter_map(|(_, v)| {
            v.interval.map(|w| Sample {
                target: v.target,
                time_s: crate::results::csv::seconds(v.time.micros()),
                waiting_s: crate::results::csv::seconds(w.micros()),
            })
        })
        .collect();
    let window_means =
        run.windows.iter().filter(|(k, _)| mine(k)).filter_map(|(_, w)| w.window_mean_s).collect();
    let per_trial = summary
        .trials
        .iter()
        .filter(|t| status.is_ok() && t.agents == agents && t.method == method)
        .map(|t| pool(&[&t.waiting]))
        .collect();
    MethodResult { method, trials, status, table, per_trial, samples, window_means }
}

/// Display name of a method: upper case, as in the paper.
pub fn display_name(method: &str) -> String {
    method.to_ascii_uppercase()
}

/// A Table-3 row: label, how to read it from our statistics, index in the paper's triple.
type StatRow = (&'static str, fn(&Pooled) -> f64, usize);

/// Methods ordered by a value, lowest first, joined as "SAUDE < DTAS < DTAG" (ties by name;
/// methods without a value are left out).
pub fn order_by<'a>(values: impl IntoIterator<Item = (&'a str, f64)>) -> String {
    let mut v: Vec<(&str, f64)> = values.into_iter().filter(|(_, x)| x.is_finite()).collect();
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(b.0)));
    v.iter().map(|(m, _)| display_name(m)).collect::<Vec<_>>().join(" < ")
}

/// "Mean: ours SAUDE < DTAG ..., paper SAUDE < DTAS ..." lines comparing the method order of
/// each Table-3 row with the paper's, for the methods both have.
pub fn paper_order_lines(team_methods: &[(String, Pooled)], paper: &PaperTeam) -> Vec<String> {
    let shared = |m: &str| team_methods.iter().any(|(t, _)| t == m);
    let rows: [StatRow; 3] = [("Mean", |p| p.mean, 0), ("std dev", |p| p.std, 1), ("Max", |p| p.max, 2)];
    rows.iter()
        .map(|(label, get, i)| {
            let ours = order_by(
                team_methods
                    .iter()
                    .filter(|(m, _)| paper.columns.iter().any(|c| c.0 == m))
                    .map(|(m, p)| (m.as_str(), get(p))),
            );
            let theirs =
                order_by(paper.columns.iter().filter(|c| shared(c.0)).map(|c| (c.0, [c.1, c.2, c.3][*i])));
            let verdict = if ours == theirs { "same order" } else { "different order" };
            format!("{label}: ours {ours}; paper {theirs} ({verdict})")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::{Summary, median};

    fn stats(v: &[f64]) -> WaitingStats {
        let d = Summary::of(v).unwrap();
        WaitingStats {
            mean: d.mean,
            std: d.std,
            max: d.max,
            min: d.min,
            count: d.count as u64,
            median: median(v).unwrap(),
        }
    }

    #[test]
    fn pooling_trials_equals_pooling_their_intervals() {
        let a = [10.0, 20.0, 30.0];
        let b = [100.0, 5.0];
        let pooled = pool(&[&stats(&a), &stats(&b)]);
        let all = Summary::of(&[10.0, 20.0, 30.0, 100.0, 5.0]).unwrap();
        assert_eq!(pooled.count, 5);
        assert!((pooled.mean - all.mean).abs() < 1e-12);
        assert!((pooled.std - all.std).abs() < 1e-12);
        assert_eq!(pooled.max, 100.0);
        assert!(pool(&[]).mean.is_nan());
    }
}
