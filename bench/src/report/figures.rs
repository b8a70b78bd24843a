//! The paper-style figures as SVG strings (plotters' SVG backend with its built-in font metrics:
//! no system fonts). Same input, same bytes: no randomness, no clock, fixed colours per method.
//!
//! - bar graph: x = method, bars = mean / std dev / max waiting time; the cyclic bound as a
//!   dashed horizontal line;
//! - histogram: waiting-time frequency, the same bins for every method, bars side by side;
//! - temporal scatter: target id vs waiting time (top) and visit time vs waiting time (bottom),
//!   one colour per method; methods are offset slightly along x (fixed, not random) so they do
//!   not hide each other. Above 5000 points per method a fixed stride keeps every k-th sample;
//! - critical-difference diagram: methods placed by LS-mean % on x, lines joining the members of
//!   each Tukey group.
//!
//! A method without figures (a failed trial, see `super::analysis::MethodStatus`) keeps its
//! place and colour: "failed" where its bars would be, "DTAG: failed" in the legends, and a line
//! under the critical-difference diagram saying it was left out.

use super::analysis::{MethodResult, TeamResult, display_name};
use crate::results::method_order;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A figure could not be drawn (plotters' error text).
#[derive(Clone, Debug, PartialEq)]
pub struct FigureError(pub String);

impl std::fmt::Display for FigureError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "drawing a figure: {}", self.0)
    }
}

impl std::error::Error for FigureError {}

fn fe<E: std::fmt::Display>(e: E) -> FigureError {
    FigureError(e.to_string())
}

/// A bar of the bar graph: its legend name and how to read it from a method's result.
type Metric = (&'static str, fn(&MethodResult) -> f64);

const WIDTH: u32 = 900;
const HEIGHT: u32 = 520;
/// Most scatter points drawn per method (keeps SVGs of long runs to a few MB).
pub const MAX_SCATTER_POINTS: usize = 5000;

/// Colour of a method, fixed by its place in the paper's order.
pub fn method_colour(method: &str) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    let (i, name) = method_order(method);
    let extra = name.bytes().fold(0usize, |a, b| a.wrapping_mul(31).wrapping_add(b as usize));
    if i < 4 { PALETTE[i] } else { PALETTE[4 + extra % 4] }
}

/// A method's name in a legend or on an axis: "DTAG", or "DTAG: failed" without figures.
fn legend_name(m: &MethodResult) -> String {
    if m.status.is_ok() {
        display_name(&m.method)
    } else {
        format!("{}: {}", display_name(&m.method), m.status.label())
    }
}

const METRIC_COLOURS: [RGBColor; 3] = [RGBColor(70, 130, 180), RGBColor(244, 164, 96), RGBColor(178, 34, 34)];

fn render(
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<(), FigureError>,
) -> Result<String, FigureError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(fe)?;
        draw(&root)?;
        root.present().map_err(fe)?;
    }
    Ok(svg)
}

/// Upper end of an axis showing values up to `max` (10 % headroom, at least 1).
fn axis_top(max: f64) -> f64 {
    if max.is_finite() && max > 0.0 { max * 1.1 } else { 1.0 }
}

/// A "nice" step (1, 2 or 5 times a power of ten) close to `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let n = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    };
    n * p
}

fn title(team: &TeamResult, what: &str) -> String {
    format!("{what}, {} robots", team.agents)
}

/// Bar graph of mean / std dev / max waiting time per method, with the cyclic bound.
pub fn bar_chart(team: &TeamResult) -> Result<String, FigureError> {
    let n = team.methods.len().max(1);
    let mut top: f64 = team.methods.iter().map(|m| m.table.max).filter(|v| v.is_finite()).fold(0.0, f64::max);
    if let Some(b) = &team.bound {
        top = top.max(b.worst_idleness_s);
    }
    let names: Vec<String> = team.methods.iter().map(legend_name).collect();
    render((WIDTH, HEIGHT), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title(team, "Waiting time metrics"), ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            // Extra headroom keeps the legend clear of the tallest bar.
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..axis_top(top) * 1.2)
            .map_err(fe)?;
        let label = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&label)
            .y_desc("waiting time (s)")
            .draw()
            .map_err(fe)?;
        let metrics: [Metric; 3] =
            [("Mean", |m| m.table.mean), ("std dev", |m| m.table.std), ("Max", |m| m.table.max)];
        for (k, (name, get)) in metrics.iter().enumerate() {
            let colour = METRIC_COLOURS[k];
            chart
                .draw_series(team.methods.iter().enumerate().filter_map(|(i, m)| {
                    let v = get(m);
                    let x0 = i as f64 - 0.36 + k as f64 * 0.24;
                    v.is_finite().then(|| Rectangle::new([(x0, 0.0), (x0 + 0.22, v)], colour.filled()))
                }))
                .map_err(fe)?
                .label(*name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        }
        // Where a method without figures would have its bars.
        let top = axis_top(top) * 1.2;
        chart
            .draw_series(team.methods.iter().enumerate().filter(|(_, m)| !m.status.is_ok()).map(|(i, m)| {
                Text::new(
                    m.status.label().to_string(),
                    (i as f64, top * 0.05),
                    ("sans-serif", 18).into_font().color(&RED).pos(Pos::new(HPos::Center, VPos::Bottom)),
                )
            }))
            .map_err(fe)?;
        if let Some(b) = &team.bound {
            let y = b.worst_idleness_s;
            chart
                .draw_series(DashedLineSeries::new(
                    [(-0.5, y), (n as f64 - 0.5, y)],
                    8,
                    5,
                    BLACK.stroke_width(2),
                ))
                .map_err(fe)?
                .label(format!("cyclic bound L/sum(v) = {y:.1} s"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(fe)
    })
}

/// Bin width and count shared by every method of a team.
pub fn histogram_bins(team: &TeamResult) -> (f64, usize) {
    let max = team.methods.iter().flat_map(|m| m.samples.iter().map(|s| s.waiting_s)).fold(0.0, f64::max);
    let width = nice_step(max / 20.0);
    let bins = ((max / width).floor() as usize + 1).max(1);
    (width, bins)
}

/// Waiting-time histogram, same bins for every method, bars side by side within a bin.
pub fn histogram(team: &TeamResult) -> Result<String, FigureError> {
    let (width, bins) = histogram_bins(team);
    let m = team.methods.len().max(1);
    let counts: Vec<Vec<u64>> = team
        .methods
        .iter()
        .map(|meth| {
            let mut c = vec![0u64; bins];
            for s in &meth.samples {
                let b = ((s.waiting_s / width).floor() as usize).min(bins - 1);
                c[b] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(0) as f64;
    let x_max = bins as f64 * width;
    render((WIDTH, HEIGHT), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title(team, "Waiting time histogram"), ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x_max, 0f64..axis_top(top))
            .map_err(fe)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc(format!("waiting time (s), bins of {width} s"))
            .y_desc("frequency (visits)")
            .draw()
            .map_err(fe)?;
        for (j, meth) in team.methods.iter().enumerate() {
            let colour = method_colour(&meth.method);
            let c = &counts[j];
            chart
                .draw_series(c.iter().enumerate().filter(|(_, n)| **n > 0).map(|(b, n)| {
                    let x0 = b as f64 * width + j as f64 * width / m as f64;
                    Rectangle::new([(x0, 0.0), (x0 + width / m as f64, *n as f64)], colour.filled())
                }))
                .map_err(fe)?
                .label(legend_name(meth))
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        }
        if let Some(b) = &team.bound {
            let x = b.worst_idleness_s.min(x_max);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, 0.0), (x, axis_top(top))],
                    8,
                    5,
                    BLACK.stroke_width(2),
                ))
                .map_err(fe)?
                .label(format!("cyclic bound {:.1} s", b.worst_idleness_s))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(fe)
    })
}

/// Every k-th sample so that at most [`MAX_SCATTER_POINTS`] remain.
fn thinned(meth: &MethodResult) -> impl Iterator<Item = &super::analysis::Sample> {
    let stride = meth.samples.len().div_ceil(MAX_SCATTER_POINTS).max(1);
    meth.samples.iter().step_by(stride)
}

/// Temporal scatter: target id vs waiting time (top), visit time vs waiting time (bottom).
pub fn scatter(team: &TeamResult) -> Result<String, FigureError> {
    let m = team.methods.len().max(1);
    let all = || team.methods.iter().flat_map(|m| m.samples.iter());
    let y_top = axis_top(all().map(|s| s.waiting_s).fold(0.0, f64::max));
    let max_target = all().map(|s| s.target).max().unwrap_or(0).max(team.targets.saturating_sub(1)) as f64;
    let t_max = axis_top(all().map(|s| s.time_s / 60.0).fold(0.0, f64::max));
    render((WIDTH, HEIGHT * 2 - 80), |root| {
        let (upper, lower) = root.split_vertically(HEIGHT);
        let mut chart = ChartBuilder::on(&upper)
            .caption(title(team, "Temporal scatter: waiting time per target"), ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..(max_target + 0.5), 0f64..y_top)
            .map_err(fe)?;
        let ids = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 { format!("{i:.0}") } else { String::new() }
        };
        chart
            .configure_mesh()
            .x_labels((max_target as usize + 2).min(41))
            .x_label_formatter(&ids)
            .x_desc("target id")
            .y_desc("waiting time (s)")
            .draw()
            .map_err(fe)?;
        for (j, meth) in team.methods.iter().enumerate() {
            let colour = method_colour(&meth.method);
            let dx = (j as f64 - (m as f64 - 1.0) / 2.0) * (0.6 / m as f64);
            chart
                .draw_series(
                    thinned(meth).map(|s| {
                        Circle::new((s.target as f64 + dx, s.waiting_s), 2, colour.mix(0.7).filled())
                    }),
                )
                .map_err(fe)?
                .label(legend_name(meth))
                .legend(move |(x, y)| Circle::new((x + 6, y), 4, colour.filled()));
        }
        if let Some(b) = &team.bound {
            let y = b.worst_idleness_s;
            chart
                .draw_series(DashedLineSeries::new(
                    [(-0.5, y), (max_target + 0.5, y)],
                    8,
                    5,
                    BLACK.stroke_width(2),
                ))
                .map_err(fe)?
                .label(format!("cyclic bound {y:.1} s"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(fe)?;

        let mut chart = ChartBuilder::on(&lower)
            .caption("waiting time over the run", ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..t_max, 0f64..y_top)
            .map_err(fe)?;
        chart
            .configure_mesh()
            .x_desc("visit time (min of simulated time)")
            .y_desc("waiting time (s)")
            .draw()
            .map_err(fe)?;
        for meth in &team.methods {
            let colour = method_colour(&meth.method);
            chart
                .draw_series(
                    thinned(meth)
                        .map(|s| Circle::new((s.time_s / 60.0, s.waiting_s), 2, colour.mix(0.7).filled())),
                )
                .map_err(fe)?;
        }
        Ok(())
    })
}

/// The ANOVA-Tukey critical-difference diagram (or a panel saying why there is none).
pub fn cd_diagram(team: &TeamResult) -> Result<String, FigureError> {
    let note = if team.left_out.is_empty() { 0 } else { 28 };
    render((WIDTH, 360 + note), |whole| {
        let (area, below) = whole.split_vertically(360);
        let root = &area;
        if note > 0 {
            below
                .draw(&Text::new(
                    format!("left out (no figures): {}", team.left_out.join("; ")),
                    (20, 4),
                    ("sans-serif", 15).into_font().color(&RED),
                ))
                .map_err(fe)?;
        }
        match &team.tukey {
            Ok(t) => cd_chart(root, team, t),
            Err(why) => root
                .draw(&Text::new(
                    format!("ANOVA with Tukey, {} robots: not computed ({why})", team.agents),
                    (20, 40),
                    ("sans-serif", 18).into_font(),
                ))
                .map_err(fe),
        }
    })
}

/// The diagram itself: methods on the LS-mean axis, one bar per Tukey group.
fn cd_chart(
    root: &DrawingArea<SVGBackend, Shift>,
    team: &TeamResult,
    t: &crate::stats::TukeyHsd,
) -> Result<(), FigureError> {
    let pcts: Vec<f64> = t.ranked.iter().map(|r| r.ls_mean_percent).filter(|v| v.is_finite()).collect();
    let lo = pcts.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = pcts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 100.0) };
    let pad = ((hi - lo) * 0.15).max(1.0);
    let n_groups = t.groups.len() as f64;
    let caption = format!(
        "ANOVA with Tukey, {} robots: F({}, {}) = {:.2}, p = {}",
        team.agents,
        t.anova.df_between,
        t.anova.df_within,
        t.anova.f,
        super::html::p_value(t.anova.p)
    );
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 20))
        .margin(20)
        .x_label_area_size(45)
        .y_label_area_size(10)
        .build_cartesian_2d((lo - pad)..(hi + pad), (-n_groups - 1.0)..3.0)
        .map_err(fe)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .disable_x_mesh()
        .y_labels(0)
        .x_desc("LS mean of the 3-minute global waiting time, % of the total of LS means (lower is better)")
        .draw()
        .map_err(fe)?;
    // The axis the methods sit on.
    chart
        .draw_series(LineSeries::new([(lo - pad, 0.0), (hi + pad, 0.0)], BLACK.stroke_width(1)))
        .map_err(fe)?;
    for (i, r) in t.ranked.iter().enumerate() {
        if !r.ls_mean_percent.is_finite() {
            continue;
        }
        let colour = method_colour(&r.name);
        let x = r.ls_mean_percent;
        let label_y = if i % 2 == 0 { 1.2 } else { 2.2 };
        chart
            .draw_series(LineSeries::new([(x, 0.0), (x, label_y - 0.2)], colour.stroke_width(2)))
            .map_err(fe)?;
        chart.draw_series([Circle::new((x, 0.0), 5, colour.filled())]).map_err(fe)?;
        // Labels right of centre end at their method so they stay inside the figure.
        let h = if x > 0.5 * (lo + hi) { HPos::Right } else { HPos::Left };
        chart
            .draw_series([Text::new(
                format!("{} #{} {} ({:.1}%)", display_name(&r.name), r.rank, r.letters, x),
                (x, label_y),
                ("sans-serif", 15).into_font().color(&colour).pos(Pos::new(h, VPos::Bottom)),
            )])
            .map_err(fe)?;
    }
    // One line per group of methods with no significant difference between them.
    for (g, members) in t.groups.iter().enumerate() {
        let xs: Vec<f64> = members
            .iter()
            .filter_map(|m| t.ranked.iter().find(|r| &r.name == m).map(|r| r.ls_mean_percent))
            .filter(|v| v.is_finite())
            .collect();
        let (a, b) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        if !a.is_finite() {
            continue;
        }
        let y = -(g as f64) - 1.0;
        let (a, b) = if members.len() == 1 { (a - pad * 0.05, b + pad * 0.05) } else { (a, b) };
        chart.draw_series(LineSeries::new([(a, y), (b, y)], BLACK.stroke_width(4))).map_err(fe)?;
        chart
            .draw_series([Text::new(
                format!("group {}", super::super::stats::tukey::letter_of(g)),
                (b + pad * 0.08, y + 0.15),
                ("sans-serif", 13).into_font(),
            )])
            .map_err(fe)?;
    }
    Ok(())
}
