//! `patrolbench run --sweep FAULT=L1,L2,...`: one experiment per fault level, each in its own
//! sub-folder (`<out>/<fault>-<level>/`), then `sweep.json`, a terminal table and
//! `sweep.svg` (waiting time mean / max and duplicate allocations against the fault level).
//! A method parameter sweeps the same way (`--sweep saude.utility_cost_weight=0.5,1,2`): each
//! level is a `--set` of that parameter.

use plotters::prelude::*;
use serde::Serialize;

use crate::results::model::Summary;

/// The faults a sweep can vary; each level is a probability.
pub const SWEEPABLE: &[&str] = &["ack-loss", "loss", "duplicate", "reorder", "burst-loss"];

/// A parsed `--sweep` option.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub fault: String,
    pub levels: Vec<f64>,
}

impl Sweep {
    /// `FAULT=L1,L2,...`; every level a probability in [0, 1] (below 1 for burst-loss).
    pub fn parse(text: &str) -> Result<Sweep, String> {
        let (fault, levels) = text
            .split_once('=')
            .ok_or_else(|| format!("--sweep {text}: expected FAULT=L1,L2,..., e.g. ack-loss=0,0.5"))?;
        let fault = fault.trim();
        if is_method_parameter(fault) {
            let levels = levels
                .split(',')
                .map(|l| {
                    l.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| format!("--sweep {text}: level '{l}' is not a number"))
                })
                .collect::<Result<Vec<_>, _>>()?;
            return Ok(Sweep { fault: fault.to_string(), levels });
        }
        if !SWEEPABLE.contains(&fault) {
            return Err(format!(
                "--sweep {text}: '{fault}' cannot be swept (one of {}, or a method parameter \
                 SECTION.KEY)",
                SWEEPABLE.join(", ")
            ));
        }
        let levels = levels
            .split(',')
            .map(|l| {
                let x: f64 =
                    l.trim().parse().map_err(|_| format!("--sweep {text}: level '{l}' is not a number"))?;
                let top_ok = if fault == "burst-loss" { x < 1.0 } else { x <= 1.0 };
                if x >= 0.0 && top_ok {
                    Ok(x)
                } else {
                    Err(format!("--sweep {text}: level {x} is not a probability in [0, 1]"))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Sweep { fault: fault.to_string(), levels })
    }

    /// Whether the sweep varies a method parameter (applied as `--set NAME=LEVEL`).
    pub fn is_method_parameter(&self) -> bool {
        is_method_parameter(&self.fault)
    }

    /// The sub-folder name of one level.
    pub fn folder(&self, level: f64) -> String {
        format!("{}-{level}", self.fault)
    }
}

/// `SECTION.KEY`: a method parameter rather than a fault (the sections of `MethodParams`).
fn is_method_parameter(name: &str) -> bool {
    name.split_once('.').is_some_and(|(s, _)| allocation::method_params::SECTIONS.contains(&s))
}

/// One level's outcome, over every trial of its run.
#[derive(Clone, Debug, Serialize)]
pub struct SweepPoint {
    pub level: f64,
    pub dir: String,
    pub trials: usize,
    /// Trials that failed or have no results: the level then has no figures.
    pub failed_trials: usize,
    /// Mean over trials of each trial's mean waiting time (s).
    pub waiting_mean_s: f64,
    /// Largest waiting time of any trial (s).
    pub waiting_max_s: f64,
    /// Longest wait of any target, counting never-visited ones (s).
    pub longest_wait_s: f64,
    /// Duplicate allocations, summed over trials.
    pub duplicate_allocations: u64,
    pub duplicate_longest_s: f64,
    pub retransmissions: u64,
    pub targets_never_visited: usize,
}

/// `sweep.json`.
#[derive(Clone, Debug, Serialize)]
pub struct SweepSummary {
    pub fault: String,
    pub points: Vec<SweepPoint>,
}

fn max_of(it: impl Iterator<Item = f64>) -> f64 {
    it.filter(|x| x.is_finite()).fold(f64::NAN, f64::max)
}

/// Summarise one level's run. A level with a trial that did not end ok has no figures (NaN,
/// `null` in sweep.json), as its method has none in the level's own report.
pub fn point(level: f64, dir: String, s: &Summary) -> SweepPoint {
    let n = s.trials.len();
    if s.trials_without_results().next().is_some() {
        return SweepPoint {
            level,
            dir,
            trials: n,
            failed_trials: s.trials_without_results().count(),
            waiting_mean_s: f64::NAN,
            waiting_max_s: f64::NAN,
            longest_wait_s: f64::NAN,
            duplicate_allocations: 0,
            duplicate_longest_s: f64::NAN,
            retransmissions: 0,
            targets_never_visited: 0,
        };
    }
    let means: Vec<f64> = s.trials.iter().map(|t| t.waiting.mean).filter(|x| x.is_finite()).collect();
    SweepPoint {
        level,
        dir,
        trials: n,
        failed_trials: 0,
        waiting_mean_s: if means.is_empty() {
            f64::NAN
        } else {
            means.iter().sum::<f64>() / means.len() as f64
        },
        waiting_max_s: max_of(s.trials.iter().map(|t| t.waiting.max)),
        longest_wait_s: max_of(s.trials.iter().filter_map(|t| t.protocol.longest_wait_s)),
        duplicate_allocations: s.trials.iter().filter_map(|t| t.protocol.duplicate_allocations).sum(),
        duplicate_longest_s: max_of(s.trials.iter().filter_map(|t| t.protocol.duplicate_longest_s)),
        retransmissions: s.trials.iter().filter_map(|t| t.protocol.retransmissions).sum(),
        targets_never_visited: s.trials.iter().map(|t| t.targets_never_visited.len()).sum(),
    }
}

/// The terminal table.
pub fn table(sweep: &SweepSummary) -> String {
    let mut out = format!(
        "sweep of {} (waiting time in seconds of simulated time)\n{:>8} {:>10} {:>10} {:>12} {:>11} {:>13} {:>9}\n",
        sweep.fault,
        "level",
        "wait mean",
        "wait max",
        "longest wait",
        "duplicates",
        "longest dup.",
        "retrans."
    );
    for p in &sweep.points {
        if p.failed_trials > 0 {
            out.push_str(&format!(
                "{:>8} failed: {} of {} trials without results\n",
                p.level, p.failed_trials, p.trials
            ));
            continue;
        }
        out.push_str(&format!(
            "{:>8} {:>10.1} {:>10.1} {:>12.1} {:>11} {:>13.1} {:>9}\n",
            p.level,
            p.waiting_mean_s,
            p.waiting_max_s,
            p.longest_wait_s,
            p.duplicate_allocations,
            p.duplicate_longest_s,
            p.retransmissions
        ));
    }
    out
}

/// The figure: waiting time mean and max (left axis) and duplicate allocations (right axis)
/// against the fault level.
pub fn figure(sweep: &SweepSummary) -> Result<String, String> {
    let fe = |e: &dyn std::fmt::Display| e.to_string();
    let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
    let x_max = sweep.points.iter().map(|p| p.level).fold(0.0, f64::max).max(0.01) * 1.05;
    // A level without figures is left out of the lines (the table says "failed").
    let with_figures = || sweep.points.iter().filter(|p| p.failed_trials == 0);
    let y_max = sweep.points.iter().map(|p| finite(p.waiting_max_s)).fold(1.0, f64::max) * 1.1;
    let d_max = sweep.points.iter().map(|p| p.duplicate_allocations as f64).fold(1.0, f64::max) * 1.1;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fe(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("Waiting time and duplicate allocations vs {}", sweep.fault), ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .right_y_label_area_size(60)
            .build_cartesian_2d(0f64..x_max, 0f64..y_max)
            .map_err(|e| fe(&e))?
            .set_secondary_coord(0f64..x_max, 0f64..d_max);
        chart
            .configure_mesh()
            .x_desc(format!("{} (probability)", sweep.fault))
            .y_desc("waiting time (s)")
            .draw()
            .map_err(|e| fe(&e))?;
        chart.configure_secondary_axes().y_desc("duplicate allocations").draw().map_err(|e| fe(&e))?;
        let series = [
            (
                "waiting mean",
                RGBColor(70, 130, 180),
                with_figures().map(|p| (p.level, finite(p.waiting_mean_s))).collect::<Vec<_>>(),
            ),
            (
                "waiting max",
                RGBColor(178, 34, 34),
                with_figures().map(|p| (p.level, finite(p.waiting_max_s))).collect(),
            ),
        ];
        for (name, colour, pts) in series {
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(|e| fe(&e))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
                .map_err(|e| fe(&e))?;
        }
        let dup: Vec<(f64, f64)> =
            with_figures().map(|p| (p.level, p.duplicate_allocations as f64)).collect();
        let green = RGBColor(44, 160, 44);
        chart
            .draw_secondary_series(LineSeries::new(dup.clone(), green.stroke_width(2)))
            .map_err(|e| fe(&e))?
            .label("duplicate allocations (right axis)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], green.stroke_width(2)));
        chart
            .draw_secondary_series(dup.into_iter().map(|p| Cross::new(p, 5, green.stroke_width(2))))
            .map_err(|e| fe(&e))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| fe(&e))?;
        root.present().map_err(|e| fe(&e))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::TrialStatus;

    #[test]
    fn sweeps_parse_and_reject_bad_levels() {
        let s = Sweep::parse("ack-loss=0,0.1,0.5").unwrap();
        assert_eq!(s.levels, vec![0.0, 0.1, 0.5]);
        assert_eq!(s.folder(0.1), "ack-loss-0.1");
        assert!(Sweep::parse("gremlins=0,1").unwrap_err().contains("gremlins"));
        assert!(Sweep::parse("loss=0,3").unwrap_err().contains("3"));
        assert!(Sweep::parse("burst-loss=1").is_err());
        assert!(Sweep::parse("loss").unwrap_err().contains("FAULT="));
        // a method parameter: any finite number, each level a --set
        let s = Sweep::parse("saude.utility_cost_weight=0.5,2,5").unwrap();
        assert!(s.is_method_parameter());
        assert_eq!(s.levels, vec![0.5, 2.0, 5.0]);
        assert_eq!(s.folder(2.0), "saude.utility_cost_weight-2");
        assert!(Sweep::parse("sauda.window=1").unwrap_err().contains("method parameter"));
        assert!(Sweep::parse("saude.window=soon").unwrap_err().contains("not a number"));
    }

    #[test]
    fn the_figure_draws_every_level() {
        let p = |level: f64, dup: u64| SweepPoint {
            level,
            dir: String::new(),
            trials: 1,
            failed_trials: 0,
            waiting_mean_s: 100.0 + level * 50.0,
            waiting_max_s: 400.0,
            longest_wait_s: 500.0,
            duplicate_allocations: dup,
            duplicate_longest_s: 10.0,
            retransmissions: 3,
            targets_never_visited: 0,
        };
        let s = SweepSummary { fault: "ack-loss".into(), points: vec![p(0.0, 0), p(0.5, 3), p(0.9, 7)] };
        let svg = figure(&s).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("duplicate allocations"), "{}", &svg[..200]);
        assert!(table(&s).lines().count() == 5, "{}", table(&s));
    }

    #[test]
    fn a_level_with_a_failed_trial_has_no_figures() {
        let ok = |level: f64| point(level, String::new(), &summary_with(TrialStatus::Ok));
        let failed = point(0.5, String::new(), &summary_with(TrialStatus::Failed));
        assert_eq!(failed.failed_trials, 1);
        assert!(failed.waiting_mean_s.is_nan() && failed.longest_wait_s.is_nan(), "{failed:?}");
        assert_eq!(ok(0.0).failed_trials, 0);
        assert_eq!(ok(0.0).waiting_mean_s, 120.0);
        let s = SweepSummary { fault: "loss".into(), points: vec![ok(0.0), failed, ok(0.9)] };
        assert!(table(&s).contains("     0.5 failed: 1 of 1 trials without results"), "{}", table(&s));
        // mean and max of the two levels with figures only
        assert_eq!(figure(&s).unwrap().matches("<circle").count(), 4);
    }

    fn summary_with(status: TrialStatus) -> Summary {
        let text = r#"{"schema_version":1,"patrolbench_version":"0","scenario":{"name":"s","file":"f","duration_seconds":60,"clock":"lockstep"},
            "created_by":"t","trials":[{"method":"saude","agents":2,"trial":1,"seed":1,"dir":"trials/saude-2r-t1","sim_seconds":60,
            "wall_seconds":1,"targets":4,"targets_never_visited":[],"waiting":{"mean":120,"std":1,"max":300,"count":9},"per_target":[],
            "worst_idleness":1,"average_idleness":1,"complete_cycles":1,"total_visits":9,"interferences":0,"interference_rate_per_min":0,
            "robots_inside_walls":0,"robot_speeds":[0.4,0.4],"faults":{"sent":0,"dropped":0,"delayed":0,"duplicated":0},
            "processes":{"started":3,"exited_ok":3,"died":0}}]}"#;
        let mut s: Summary = serde_json::from_str(text).unwrap();
        s.trials[0].status = status;
        s
    }
}
