//! `scale.json`, the terminal table and `scale.svg` of a sweep. A measurement that did not end
//! ok shows "failed" (or "no results") in the table, `null` in the JSON and no point in the
//! figure: never a number.

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::measure::{FullFigures, Measured, WorldFigures};

/// `scale.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScaleSummary {
    pub schema_version: u32,
    pub patrolbench_version: String,
    pub created_by: String,
    pub scenario: String,
    pub method: String,
    pub clock: String,
    /// Measurements per team size (`--repeat`).
    #[serde(default = "one")]
    pub repeat: usize,
    /// How the full runs' broadcasts travelled: "relayed" or "direct" (`run --broadcasts`).
    #[serde(default = "direct")]
    pub broadcasts: String,
    pub duration_seconds: f64,
    /// The largest team the sweep accepts (`bus::wire::MAX_TEAM`).
    pub max_team: usize,
    /// Ctrl-C or SIGTERM stopped the sweep: `rows` are the team sizes that finished.
    pub interrupted: bool,
    pub rows: Vec<ScaleRow>,
}

/// A `scale.json` written before `repeat` was recorded measured once.
fn one() -> usize {
    1
}

/// What a `scale.json` written before `broadcasts` was recorded used.
fn direct() -> String {
    "direct".into()
}

/// One team size: the full run, the world alone, and their ratio, of the repeat with the median
/// ratio; every repeat in `repeats`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScaleRow {
    pub agents: usize,
    /// The trial's seed (as `run` derives it), used by every measurement of the row.
    pub seed: u64,
    pub full: Measured<FullFigures>,
    pub world_alone: Measured<WorldFigures>,
    /// The full run's real-time factor over the world alone's: what the agent processes and
    /// the lockstep cost (1 = none). Null unless both ended ok.
    pub overhead_ratio: Option<f64>,
    /// Every pair measured (`scale --repeat`), in the order run.
    #[serde(default)]
    pub repeats: Vec<ScalePair>,
}

/// One measurement of a team size: the world alone, then right after it the full run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScalePair {
    pub full: Measured<FullFigures>,
    pub world_alone: Measured<WorldFigures>,
    /// As [`ScaleRow::overhead_ratio`].
    pub overhead_ratio: Option<f64>,
}

impl ScalePair {
    pub fn new(full: Measured<FullFigures>, world_alone: Measured<WorldFigures>) -> Self {
        let overhead_ratio = match (full.ok(), world_alone.ok()) {
            (Some(f), Some(w)) => Some(f.world.realtime_factor / w.realtime_factor.max(1e-9)),
            _ => None,
        };
        ScalePair { full, world_alone, overhead_ratio }
    }

    fn failed(&self) -> bool {
        use crate::status::TrialStatus::Failed;
        self.full.status == Failed || self.world_alone.status == Failed
    }
}

impl ScaleRow {
    /// The row of `repeats` (at least one): its figures are the repeat's with the median ratio
    /// (the lower middle one of an even count) among those that ended ok, or the first
    /// repeat's when none did. Each pair's ratio compares two runs under the same load, so
    /// the median pair is the one least moved by the machine's drift between pairs.
    pub fn new(agents: usize, seed: u64, repeats: Vec<ScalePair>) -> Self {
        let mut ok: Vec<(f64, usize)> =
            repeats.iter().enumerate().filter_map(|(i, p)| p.overhead_ratio.map(|r| (r, i))).collect();
        ok.sort_by(|a, b| a.0.total_cmp(&b.0));
        let pick = ok.get(ok.len().saturating_sub(1) / 2).map_or(0, |&(_, i)| i);
        let median = repeats[pick].clone();
        ScaleRow {
            agents,
            seed,
            full: median.full,
            world_alone: median.world_alone,
            overhead_ratio: median.overhead_ratio,
            repeats,
        }
    }

    /// Whether any measurement failed (the sweep exits 3).
    pub fn failed(&self) -> bool {
        use crate::status::TrialStatus::Failed;
        self.full.status == Failed
            || self.world_alone.status == Failed
            || self.repeats.iter().any(ScalePair::failed)
    }

    /// The smallest and largest ratio over the repeats that ended ok.
    pub fn ratio_range(&self) -> Option<(f64, f64)> {
        let mut ratios = self.repeats.iter().filter_map(|p| p.overhead_ratio);
        let first = ratios.next()?;
        Some(ratios.fold((first, first), |(lo, hi), r| (lo.min(r), hi.max(r))))
    }
}

fn cell<T>(m: &Measured<T>, f: impl Fn(&T) -> String) -> String {
    match m.ok() {
        Some(x) => f(x),
        None => m.status.name().to_string(),
    }
}

/// The terminal table.
pub fn table(s: &ScaleSummary) -> String {
    let mut out = format!(
        "scale: {} agents, {} s of sim time each, lockstep, broadcasts {}, {}\n",
        s.method, s.duration_seconds, s.broadcasts, s.scenario
    );
    out.push_str(&format!(
        "{:>6} {:>9} {:>9} {:>7} {:>15} {:>10} {:>35} {:>13} {:>8}{}\n",
        "agents",
        "full RTF",
        "world RTF",
        "ratio",
        "agent RSS MiB",
        "agent CPU",
        "world ms/ctrl tick: cpu (p/s/pub/w)",
        "alone ms cpu",
        "visited",
        if s.repeat > 1 { format!(" {:>12}", "ratio range") } else { String::new() }
    ));
    for r in &s.rows {
        let ratio = r.overhead_ratio.map_or_else(|| "-".into(), |x| format!("{x:.2}"));
        let t = |f: &FullFigures| {
            let t = &f.world.world_per_control_tick_ms;
            format!("{:.2} ({:.2}/{:.2}/{:.2}/{:.2})", t.cpu, t.physics, t.sensors, t.publishing, t.waiting)
        };
        let range = match (s.repeat > 1, r.ratio_range()) {
            (false, _) => String::new(),
            (true, Some((lo, hi))) => format!(" {:>12}", format!("{lo:.2}-{hi:.2}")),
            (true, None) => format!(" {:>12}", "-"),
        };
        out.push_str(&format!(
            "{:>6} {:>9} {:>9} {:>7} {:>15} {:>10} {:>35} {:>13} {:>8}{range}\n",
            r.agents,
            cell(&r.full, |f| format!("{:.1}x", f.world.realtime_factor)),
            cell(&r.world_alone, |w| format!("{:.1}x", w.realtime_factor)),
            ratio,
            cell(&r.full, |f| format!("{:.1} / {:.1}", f.agent_peak_rss_mib.max, f.agent_peak_rss_mib.mean)),
            cell(&r.full, |f| format!("{:.2} s", f.agent_cpu_seconds.mean)),
            cell(&r.full, t),
            cell(&r.world_alone, |w| format!("{:.2}", w.world_per_control_tick_ms.cpu)),
            cell(&r.full, |f| (if f.world.all_targets_visited { "all" } else { "NOT all" }).to_string()),
        ));
    }
    out.push_str(
        "RTF: sim s per wall s of the world's tick loop; ratio = full / world alone; RSS max / mean \
         over agents; agent CPU: mean user+sys per agent process;\nworld ms per control tick: CPU of \
         its loop, then wall time in physics / sensors / publishing / waiting for agents\n",
    );
    if s.repeat > 1 {
        out.push_str(&format!(
            "each row: of {} measurements, the one with the median ratio; ratio range: all that ended ok\n",
            s.repeat
        ));
    }
    out
}

/// The figure: both real-time factors and their ratio against the team size (left), the full
/// run's world time per control tick by phase (right).
pub fn figure(s: &ScaleSummary) -> Result<String, String> {
    let fe = |e: &dyn std::fmt::Display| e.to_string();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fe(&e))?;
        let (left, right) = root.split_horizontally(640);
        speed_chart(s, &left).map_err(|e| fe(&e))?;
        phase_chart(s, &right).map_err(|e| fe(&e))?;
        root.present().map_err(|e| fe(&e))?;
    }
    Ok(svg)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;
/// One phase's milliseconds of a control tick.
type PhaseValue = fn(&super::measure::PerControlTick) -> f64;

fn speed_chart(s: &ScaleSummary, area: &Area<'_>) -> DrawResult {
    let x_max = s.rows.iter().map(|r| r.agents).max().unwrap_or(1) as f64 * 1.08;
    let full: Vec<(f64, f64)> = s
        .rows
        .iter()
        .filter_map(|r| r.full.ok().map(|f| (r.agents as f64, f.world.realtime_factor)))
        .collect();
    let alone: Vec<(f64, f64)> = s
        .rows
        .iter()
        .filter_map(|r| r.world_alone.ok().map(|w| (r.agents as f64, w.realtime_factor)))
        .collect();
    let ratio: Vec<(f64, f64)> =
        s.rows.iter().filter_map(|r| r.overhead_ratio.map(|x| (r.agents as f64, x))).collect();
    let y_max = full.iter().chain(&alone).map(|p| p.1).fold(1.0, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption("Real-time factor: full run vs world alone", ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .right_y_label_area_size(50)
        .build_cartesian_2d(0f64..x_max, 0f64..y_max)?
        .set_secondary_coord(0f64..x_max, 0f64..1.05);
    chart.configure_mesh().x_desc("agents").y_desc("sim s per wall s").draw()?;
    chart.configure_secondary_axes().y_desc("ratio full / world alone").draw()?;
    for (name, colour, pts) in [
        ("full run (world + agent processes)", RGBColor(178, 34, 34), full),
        ("world alone, scripted robots", RGBColor(70, 130, 180), alone),
    ] {
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))?;
    }
    let green = RGBColor(44, 160, 44);
    chart
        .draw_secondary_series(LineSeries::new(ratio.clone(), green.stroke_width(2)))?
        .label("ratio (right axis)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], green.stroke_width(2)));
    chart.draw_secondary_series(ratio.into_iter().map(|p| Cross::new(p, 5, green.stroke_width(2))))?;
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    Ok(())
}

fn phase_chart(s: &ScaleSummary, area: &Area<'_>) -> DrawResult {
    let ok: Vec<(usize, &FullFigures)> =
        s.rows.iter().filter_map(|r| r.full.ok().map(|f| (r.agents, f))).collect();
    let n = s.rows.len().max(1);
    let y_max = ok
        .iter()
        .map(|(_, f)| {
            let t = &f.world.world_per_control_tick_ms;
            t.physics + t.sensors + t.publishing + t.waiting
        })
        .fold(0.1, f64::max)
        * 1.15;
    let labels: Vec<String> = s.rows.iter().map(|r| r.agents.to_string()).collect();
    let mut chart = ChartBuilder::on(area)
        .caption("Full run: world wall time per control tick", ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..n as f64, 0f64..y_max)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| labels.get(x.floor() as usize).cloned().unwrap_or_default())
        .x_desc("agents (a failed run has no bar)")
        .y_desc("ms")
        .draw()?;
    let phases: [(&str, RGBColor, PhaseValue); 4] = [
        ("physics", RGBColor(70, 130, 180), |t| t.physics),
        ("sensors", RGBColor(255, 165, 0), |t| t.sensors),
        ("publishing", RGBColor(44, 160, 44), |t| t.publishing),
        ("waiting for agents", RGBColor(178, 34, 34), |t| t.waiting),
    ];
    for (k, &(name, colour, value)) in phases.iter().enumerate() {
        let bars = s.rows.iter().enumerate().filter_map(|(i, r)| {
            let t = &r.full.ok()?.world.world_per_control_tick_ms;
            let below: f64 = phases[..k].iter().map(|p| (p.2)(t)).sum();
            let x = i as f64;
            Some(Rectangle::new([(x + 0.2, below), (x + 0.8, below + value(t))], colour.filled()))
        });
        chart
            .draw_series(bars)?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], colour.filled()));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scale::measure::{MaxMean, PerControlTick};
    use crate::status::TrialStatus;

    fn world(rtf: f64) -> WorldFigures {
        WorldFigures {
            sim_seconds: 30.0,
            loop_wall_seconds: 30.0 / rtf,
            realtime_factor: rtf,
            world_cpu_seconds: 1.0,
            world_peak_rss_mib: 14.0,
            world_per_control_tick_ms: PerControlTick { cpu: 1.25, physics: 0.5, ..Default::default() },
            targets: 3,
            targets_never_visited: vec![],
            all_targets_visited: true,
        }
    }

    fn full(status: TrialStatus, rtf: f64) -> Measured<FullFigures> {
        let figures = FullFigures {
            world: world(rtf),
            trial_wall_seconds: 2.0,
            realtime_factor_with_startup: 15.0,
            agent_peak_rss_mib: MaxMean { max: 18.0, mean: 17.0 },
            agent_cpu_seconds: MaxMean { max: 0.5, mean: 0.4 },
        };
        Measured { status, failure: None, dir: "run-6r".into(), figures: Some(figures) }
    }

    fn summary(rows: Vec<ScaleRow>) -> ScaleSummary {
        ScaleSummary {
            schema_version: 1,
            patrolbench_version: "test".into(),
            created_by: "test".into(),
            scenario: "cumberland".into(),
            method: "saude".into(),
            clock: "lockstep".into(),
            repeat: 1,
            broadcasts: "relayed".into(),
            duration_seconds: 30.0,
            max_team: 64,
            interrupted: false,
            rows,
        }
    }

    #[test]
    fn the_ratio_is_full_over_world_alone_and_a_failure_shows_no_number() {
        let alone =
            |status| Measured { status, failure: None, dir: "world-6r".into(), figures: Some(world(80.0)) };
        let pair = |full, alone| vec![ScalePair::new(full, alone)];
        let good = ScaleRow::new(6, 1, pair(full(TrialStatus::Ok, 20.0), alone(TrialStatus::Ok)));
        assert_eq!(good.overhead_ratio, Some(0.25));
        assert!(!good.failed());
        // figures present but the status is not ok: never shown (and the ratio is null)
        let bad = ScaleRow::new(12, 2, pair(full(TrialStatus::Failed, 123.4), alone(TrialStatus::Ok)));
        assert_eq!(bad.overhead_ratio, None);
        assert!(bad.failed());
        let s = summary(vec![good, bad]);
        let text = table(&s);
        let row12 = text.lines().find(|l| l.trim_start().starts_with("12 ")).unwrap();
        assert!(row12.contains("failed") && !row12.contains("123.4"), "{row12}");
        assert!(text.contains("20.0x") && text.contains("80.0x") && text.contains("0.25"), "{text}");
        let svg = figure(&s).unwrap();
        assert!(svg.contains("<svg") && svg.contains("world alone"));
    }

    #[test]
    fn a_row_of_repeats_shows_the_pair_with_the_median_ratio_and_fails_if_any_failed() {
        let alone =
            Measured { status: TrialStatus::Ok, failure: None, dir: "w".into(), figures: Some(world(100.0)) };
        let pairs = |rtfs: &[f64]| -> Vec<ScalePair> {
            rtfs.iter().map(|&r| ScalePair::new(full(TrialStatus::Ok, r), alone.clone())).collect()
        };
        let odd = ScaleRow::new(6, 1, pairs(&[40.0, 20.0, 30.0]));
        assert_eq!((odd.overhead_ratio, odd.ratio_range()), (Some(0.3), Some((0.2, 0.4))));
        let even = ScaleRow::new(6, 1, pairs(&[40.0, 20.0, 30.0, 10.0]));
        assert_eq!(even.overhead_ratio, Some(0.2), "the lower middle one");
        let mut mixed = pairs(&[40.0, 30.0]);
        mixed.insert(0, ScalePair::new(full(TrialStatus::Failed, 99.0), alone.clone()));
        let row = ScaleRow::new(6, 1, mixed);
        assert_eq!(row.overhead_ratio, Some(0.3), "the median of the repeats that ended ok");
        assert!(row.failed(), "a failed repeat fails the sweep");
        let mut s = summary(vec![odd]);
        s.repeat = 3;
        assert!(table(&s).contains("0.20-0.40"), "{}", table(&s));
    }
}
