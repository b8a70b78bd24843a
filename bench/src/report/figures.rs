//! The paper-style figures as SVG strings (plotters' SVG backend with its built-in font metrics:
//! no system fonts). Same input, same bytes: no randomness, no clock. Every figure is 900 px
//! wide with text of at least 12 px there, one colour per method ([`method_colour`]) and
//! nothing else coloured, and whole-number ticks on axes of counts and seconds.
//!
//! - bar graph: x = method, bars = mean / std dev / max waiting time in the method's colour,
//!   whiskers across trials when there are several; the cyclic bound as a dashed line;
//! - histogram: waiting-time frequency, the same bins for every method, bars side by side;
//! - temporal scatter: target id vs waiting time (top) and visit time vs waiting time (bottom,
//!   with wall moves, kills and partitions marked); methods are offset slightly along x
//!   (fixed, not random) so they do not hide each other. Above 5000 points per method a fixed
//!   stride keeps every k-th sample;
//! - critical-difference diagram: methods placed by LS-mean % on x, labels in rows that keep
//!   them apart ([`cd_rows`]), lines joining the members of each Tukey group.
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

pub(super) fn fe<E: std::fmt::Display>(e: E) -> FigureError {
    FigureError(e.to_string())
}

/// A bar of the bar graph: its legend name and how to read it from a method's result.
type Metric = (&'static str, fn(&MethodResult) -> f64);

pub(super) const WIDTH: u32 = 900;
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

/// Font sizes as plotters takes them: its SVG backend writes `font-size` at 1 / 1.24 of the
/// size asked for, so 16 is 12.9 px, above the 12 px a printed figure needs at 900 px wide.
pub(super) const TEXT: u32 = 16;
pub(super) const CAPTION: u32 = 24;
pub(super) const SUBCAPTION: u32 = 20;

/// Tick labels, axis descriptions and legends of every chart, at [`TEXT`].
fn mesh_font() -> TextStyle<'static> {
    ("sans-serif", TEXT).into_font().into()
}

/// A tick label that is a whole number ("120"), else the number as it is: the axes of counts
/// and seconds get whole-number steps from [`whole_ticks`], so only those show.
pub(super) fn whole(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 { format!("{:.0}", v.round()) } else { format!("{v}") }
}

/// How many ticks to ask plotters for on an axis from 0 to `top` so that its step is a whole
/// number (a 1-2-5 step of at least 1): plotters picks the finest 1-2-5 step that gives at
/// most this many ticks, which is then that step.
pub fn whole_ticks(top: f64) -> usize {
    let step = nice_step(top / 8.0).max(1.0);
    (top / step).floor() as usize + 1
}

/// Greys for what is not a method (bounds, events, error bars): every other colour of every
/// figure is a method's ([`method_colour`]).
const GREY: RGBColor = RGBColor(110, 110, 110);

pub(super) fn render(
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

/// Bar graph of mean / std dev / max waiting time per method, with the cyclic bound. Each
/// method's bars are in its colour (mean solid, std dev light, max outlined); with several
/// trials a grey whisker spans the trials' own values.
pub fn bar_chart(team: &TeamResult) -> Result<String, FigureError> {
    let n = team.methods.len().max(1);
    let trial_max = |m: &MethodResult| m.per_trial.iter().map(|p| p.max).fold(m.table.max, f64::max);
    let mut top: f64 = team.methods.iter().map(trial_max).filter(|v| v.is_finite()).fold(0.0, f64::max);
    if let Some(b) = &team.bound {
        top = top.max(b.worst_idleness_s);
    }
    // Extra headroom keeps the legend clear of the tallest bar.
    let top = axis_top(top) * 1.45;
    let names: Vec<String> = team.methods.iter().map(legend_name).collect();
    render((WIDTH, HEIGHT), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title(team, "Waiting time metrics"), ("sans-serif", CAPTION))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0f64..top)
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
            .y_labels(whole_ticks(top))
            .y_label_formatter(&whole)
            .label_style(mesh_font())
            .axis_desc_style(mesh_font())
            .y_desc("waiting time (s)")
            .draw()
            .map_err(fe)?;
        let metrics: [Metric; 3] =
            [("Mean", |m| m.table.mean), ("std dev", |m| m.table.std), ("Max", |m| m.table.max)];
        let per_trial: [fn(&super::analysis::Pooled) -> f64; 3] = [|p| p.mean, |p| p.std, |p| p.max];
        for (k, (name, get)) in metrics.iter().enumerate() {
            let bar = |colour: RGBColor, x0: f64, v: f64| -> Vec<Rectangle<(f64, f64)>> {
                let corners = [(x0, 0.0), (x0 + 0.22, v)];
                match k {
                    0 => vec![Rectangle::new(corners, colour.filled())],
                    1 => vec![Rectangle::new(corners, colour.mix(0.45).filled())],
                    _ => vec![
                        Rectangle::new(corners, colour.mix(0.12).filled()),
                        Rectangle::new(corners, colour.stroke_width(2)),
                    ],
                }
            };
            chart
                .draw_series(team.methods.iter().enumerate().flat_map(|(i, m)| {
                    let v = get(m);
                    let x0 = i as f64 - 0.36 + k as f64 * 0.24;
                    if v.is_finite() { bar(method_colour(&m.method), x0, v) } else { Vec::new() }
                }))
                .map_err(fe)?
                .label(*name)
                .legend(move |(x, y)| {
                    let c = [(x, y - 6), (x + 14, y + 6)];
                    match k {
                        0 => Rectangle::new(c, GREY.filled()),
                        1 => Rectangle::new(c, GREY.mix(0.45).filled()),
                        _ => Rectangle::new(c, GREY.stroke_width(2)),
                    }
                });
            // The spread across trials: from the lowest to the highest trial's own value.
            let whiskers =
                team.methods.iter().enumerate().filter(|(_, m)| m.per_trial.len() >= 2).flat_map(|(i, m)| {
                    let vs = m.per_trial.iter().map(per_trial[k]).filter(|v| v.is_finite());
                    let (lo, hi) =
                        vs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                    let x = i as f64 - 0.36 + k as f64 * 0.24 + 0.11;
                    let cap = |y| PathElement::new([(x - 0.05, y), (x + 0.05, y)], BLACK.stroke_width(2));
                    let line = PathElement::new([(x, lo), (x, hi)], BLACK.stroke_width(2));
                    if lo.is_finite() { vec![line, cap(lo), cap(hi)] } else { Vec::new() }
                });
            let series = chart.draw_series(whiskers).map_err(fe)?;
            if k == 0 && team.methods.iter().any(|m| m.per_trial.len() >= 2) {
                series.label("range across trials").legend(|(x, y)| {
                    PathElement::new([(x + 7, y - 7), (x + 7, y + 7)], BLACK.stroke_width(2))
                });
            }
        }
        // Where a method without figures would have its bars.
        chart
            .draw_series(team.methods.iter().enumerate().filter(|(_, m)| !m.status.is_ok()).map(|(i, m)| {
                Text::new(
                    m.status.label().to_string(),
                    (i as f64, top * 0.05),
                    ("sans-serif", TEXT).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Bottom)),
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
            .label_font(mesh_font())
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
            .caption(title(team, "Waiting time histogram"), ("sans-serif", CAPTION))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x_max, 0f64..axis_top(top))
            .map_err(fe)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(whole_ticks(x_max))
            .x_label_formatter(&whole)
            .y_labels(whole_ticks(axis_top(top)))
            .y_label_formatter(&whole)
            .label_style(mesh_font())
            .axis_desc_style(mesh_font())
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
            .label_font(mesh_font())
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
    let last_event = team.events.iter().map(|e| e.time_s / 60.0).fold(0.0, f64::max);
    let t_max = axis_top(all().map(|s| s.time_s / 60.0).fold(last_event, f64::max));
    render((WIDTH, HEIGHT * 2 - 80), |root| {
        let (upper, lower) = root.split_vertically(HEIGHT);
        let mut chart = ChartBuilder::on(&upper)
            .caption(title(team, "Temporal scatter: waiting time per target"), ("sans-serif", CAPTION))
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
            .y_labels(whole_ticks(y_top))
            .y_label_formatter(&whole)
            .label_style(mesh_font())
            .axis_desc_style(mesh_font())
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
            .label_font(mesh_font())
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(fe)?;

        let mut chart = ChartBuilder::on(&lower)
            .caption("waiting time over the run", ("sans-serif", SUBCAPTION))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..t_max, 0f64..y_top)
            .map_err(fe)?;
        chart
            .configure_mesh()
            .x_labels(whole_ticks(t_max))
            .x_label_formatter(&whole)
            .y_labels(whole_ticks(y_top))
            .y_label_formatter(&whole)
            .label_style(mesh_font())
            .axis_desc_style(mesh_font())
            .x_desc("visit time (min of simulated time)")
            .y_desc("waiting time (s)")
            .draw()
            .map_err(fe)?;
        draw_events(&mut chart, &lower, &team.events, t_max, y_top)?;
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

/// For labels `(left, right)` in pixels, in drawing order: the row of each, the first row
/// whose labels all end `gap` pixels before it starts, so no two labels of a row overlap.
pub fn place_rows(spans: &[(i32, i32)], gap: i32) -> Vec<usize> {
    let mut rows: Vec<Vec<(i32, i32)>> = Vec::new();
    let mut out = Vec::with_capacity(spans.len());
    for &(a, b) in spans {
        let free = |row: &Vec<(i32, i32)>| row.iter().all(|&(c, d)| b + gap <= c || d + gap <= a);
        let r = rows.iter().position(free).unwrap_or(rows.len());
        if r == rows.len() {
            rows.push(Vec::new());
        }
        rows[r].push((a, b));
        out.push(r);
    }
    out
}

/// Text width as drawn: plotters' estimate with room for a browser's wider font.
fn text_width(area: &DrawingArea<SVGBackend, Shift>, text: &str, font: &TextStyle) -> i32 {
    let w = area.estimate_text_size(text, font).map_or(text.len() as u32 * 9, |(w, _)| w);
    (w as f64 * 1.2) as i32 + 4
}

type TimeChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Wall moves (grey dashes), kills (black) and partitions (grey dots) as vertical lines on a
/// time axis in minutes, labelled along the top in as many rows as keep the labels apart.
fn draw_events(
    chart: &mut TimeChart,
    area: &DrawingArea<SVGBackend, Shift>,
    events: &[super::context::TimeEvent],
    t_max: f64,
    y_top: f64,
) -> Result<(), FigureError> {
    use super::context::EventKind;
    // Events of a kind at the same moment share one line and one short label ("3 walls");
    // index.html lists each by name.
    let mut moments: Vec<(f64, EventKind, String, usize)> = Vec::new();
    for e in events {
        let t = e.time_s / 60.0;
        match moments.iter_mut().find(|(u, k, ..)| (u - t).abs() < 1e-9 && *k == e.kind) {
            Some((_, kind, label, n)) => {
                *n += 1;
                let what = match kind {
                    EventKind::Wall => "walls move",
                    EventKind::Kill => "kills",
                    EventKind::Partition => "partition changes",
                };
                *label = format!("{n} {what}");
            }
            None => moments.push((t, e.kind, e.label.clone(), 1)),
        }
    }
    let font: TextStyle = ("sans-serif", TEXT).into_font().into();
    let right_edge = chart.backend_coord(&(t_max, y_top)).0;
    let mut spans = Vec::new();
    let mut left_of = Vec::new();
    for (t, _, label, _) in &moments {
        let x = chart.backend_coord(&(*t, y_top)).0;
        let w = text_width(area, label, &font);
        let left = x + 3 + w > right_edge;
        left_of.push(left);
        spans.push(if left { (x - 3 - w, x - 3) } else { (x + 3, x + 3 + w) });
    }
    let rows = place_rows(&spans, 6);
    for (((t, kind, label, _), row), left) in moments.iter().zip(&rows).zip(&left_of) {
        let line = [(*t, 0.0), (*t, y_top)];
        match kind {
            EventKind::Wall => chart.draw_series(DashedLineSeries::new(line, 6, 4, GREY.stroke_width(2))),
            EventKind::Kill => chart.draw_series(DashedLineSeries::new(line, 1000, 1, BLACK.stroke_width(2))),
            EventKind::Partition => {
                chart.draw_series(DashedLineSeries::new(line, 2, 4, GREY.stroke_width(2)))
            }
        }
        .map_err(fe)?;
        let (dx, h) = if *left { (-3, HPos::Right) } else { (3, HPos::Left) };
        let y = 4 + *row as i32 * (TEXT as i32 + 4);
        chart
            .draw_series([EmptyElement::at((*t, y_top))
                + Text::new(label.clone(), (dx, y), font.clone().pos(Pos::new(h, VPos::Top)))])
            .map_err(fe)?;
    }
    Ok(())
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
                    ("sans-serif", TEXT).into_font().color(&BLACK),
                ))
                .map_err(fe)?;
        }
        match &team.tukey {
            Ok(t) => cd_chart(root, team, t),
            Err(why) => root
                .draw(&Text::new(
                    format!("ANOVA with Tukey, {} robots: not computed ({why})", team.agents),
                    (20, 40),
                    ("sans-serif", TEXT).into_font(),
                ))
                .map_err(fe),
        }
    })
}

/// Rows for the diagram's labels: `spans[i]` is label i's pixel extent and `stems[i]` the x of
/// its method, whose stem rises from the axis to the label. Each label takes the lowest row
/// where it overlaps no label of that row, no stem crosses it, and its own stem crosses no
/// label below it (failing all rows, a new top row, where only its stem may cross). Labels
/// whose method lies under other labels' text are placed first, so they end up below them.
pub fn cd_rows(spans: &[(i32, i32)], stems: &[i32], gap: i32) -> Vec<usize> {
    let inside = |x: i32, (c, d): (i32, i32)| c - gap < x && x < d + gap;
    let under = |j: usize| (0..spans.len()).filter(|&i| i != j && inside(stems[j], spans[i])).count();
    let mut order: Vec<usize> = (0..spans.len()).collect();
    order.sort_by_key(|&j| (std::cmp::Reverse(under(j)), j));
    let mut rows: Vec<Option<usize>> = vec![None; spans.len()];
    for &j in &order {
        let (a, b) = spans[j];
        let fits = |r: usize| {
            rows.iter().enumerate().all(|(i, placed)| {
                let Some(ri) = *placed else { return true };
                let (c, d) = spans[i];
                let apart = ri != r || b + gap <= c || d + gap <= a;
                let my_stem_clear = ri >= r || !inside(stems[j], spans[i]);
                let their_stem_clear = ri <= r || !inside(stems[i], (a, b));
                apart && my_stem_clear && their_stem_clear
            })
        };
        let top = rows.iter().flatten().copied().max().map_or(0, |m| m + 1);
        rows[j] = Some((0..=top).find(|&r| fits(r)).unwrap_or(top));
    }
    rows.into_iter().map(|r| r.unwrap_or(0)).collect()
}

fn cd_builder<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<TimeChart<'a, 'b>, FigureError> {
    ChartBuilder::on(area)
        .caption(caption, ("sans-serif", SUBCAPTION))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(10)
        .build_cartesian_2d(x, y)
        .map_err(fe)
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
    let font: TextStyle = ("sans-serif", TEXT).into_font().into();
    // (x, text, colour, anchored at its right end): labels right of centre end at their method
    // so they stay inside the figure.
    let labels: Vec<(f64, String, RGBColor, bool)> = t
        .ranked
        .iter()
        .filter(|r| r.ls_mean_percent.is_finite())
        .map(|r| {
            let x = r.ls_mean_percent;
            let text = format!("{} #{} {} ({:.1}%)", display_name(&r.name), r.rank, r.letters, x);
            (x, text, method_colour(&r.name), x > 0.5 * (lo + hi))
        })
        .collect();
    // The x mapping does not depend on the y range: measure on a scratch chart of the same size.
    let (spans, stems) = {
        let mut scratch = String::new();
        let area = SVGBackend::with_string(&mut scratch, root.dim_in_pixel()).into_drawing_area();
        let probe = cd_builder(&area, &caption, (lo - pad)..(hi + pad), 0.0..1.0)?;
        let mut spans = Vec::new();
        let mut stems = Vec::new();
        for (x, text, _, right) in &labels {
            let px = probe.backend_coord(&(*x, 0.0)).0;
            let w = text_width(&area, text, &font);
            spans.push(if *right { (px - w, px) } else { (px, px + w) });
            stems.push(px);
        }
        (spans, stems)
    };
    let rows = cd_rows(&spans, &stems, 10);
    let n_rows = rows.iter().copied().max().map_or(1, |m| m + 1) as f64;
    let mut chart = cd_builder(root, &caption, (lo - pad)..(hi + pad), (-n_groups - 1.0)..(n_rows + 1.0))?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .disable_x_mesh()
        .y_labels(0)
        .label_style(mesh_font())
        .axis_desc_style(mesh_font())
        .x_desc("LS mean of the 3-minute global waiting time, % of the total of LS means (lower is better)")
        .draw()
        .map_err(fe)?;
    // The axis the methods sit on.
    chart
        .draw_series(LineSeries::new([(lo - pad, 0.0), (hi + pad, 0.0)], BLACK.stroke_width(1)))
        .map_err(fe)?;
    for ((x, text, colour, right), row) in labels.iter().zip(&rows) {
        let label_y = 1.0 + *row as f64;
        chart
            .draw_series(LineSeries::new([(*x, 0.0), (*x, label_y - 0.15)], colour.stroke_width(2)))
            .map_err(fe)?;
        chart.draw_series([Circle::new((*x, 0.0), 5, colour.filled())]).map_err(fe)?;
        let h = if *right { HPos::Right } else { HPos::Left };
        chart
            .draw_series([Text::new(
                text.clone(),
                (*x, label_y),
                font.clone().color(colour).pos(Pos::new(h, VPos::Bottom)),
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
                (b + pad * 0.08, y),
                ("sans-serif", TEXT).into_font().color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center)),
            )])
            .map_err(fe)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_ticks_give_a_whole_step() {
        // step = the 1-2-5 step near top / 8, at least 1: ticks = top / step + 1.
        assert_eq!(whole_ticks(7.7), 8);
        assert_eq!(whole_ticks(440.0), 5);
        assert_eq!(whole_ticks(2.0), 3);
        assert_eq!(whole(&120.0), "120");
        assert_eq!(whole(&2.5), "2.5");
    }

    #[test]
    fn labels_that_would_overlap_take_separate_rows() {
        assert_eq!(place_rows(&[(0, 100), (50, 150), (200, 300), (120, 190)], 6), vec![0, 1, 0, 0]);
        assert_eq!(place_rows(&[(0, 100), (104, 150)], 6), vec![0, 1], "the gap counts");
    }

    #[test]
    fn the_cd_labels_keep_clear_of_each_other_and_of_the_stems() {
        // Two methods 20 px apart, labels 100 px wide, both anchored left: the second's stem
        // lies under the first's text, so the second takes the bottom row and the first the
        // one above, clear of that stem.
        assert_eq!(cd_rows(&[(100, 200), (120, 220)], &[100, 120], 10), vec![1, 0]);
        // A label further right shares the bottom row.
        assert_eq!(cd_rows(&[(100, 200), (400, 500)], &[100, 400], 10), vec![0, 0]);
        // Three labels in a cluster: three rows, each stem clear of the labels above its own.
        let spans = [(100, 200), (120, 220), (140, 240)];
        let stems = [100, 120, 140];
        let rows = cd_rows(&spans, &stems, 10);
        assert_eq!(rows, vec![2, 1, 0]);
    }
}
