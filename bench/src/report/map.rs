//! The map figure: the floor plan (occupied cells of the occupancy grid), the patrol graph with
//! every vertex coloured by its waiting time (one panel by the mean, one by the max), every
//! robot's trajectory in its own colour (the recording's palette, as in the replay page and
//! Foxglove), a colour scale and a legend. Per trial (`trials/<trial>/map.svg`, two panels) and
//! per team size (`figures/map-<N>r.svg`, one column per method, one colour scale for all, so the
//! colours compare across methods).
//!
//! Waiting times come from the trial's visits (`visits.csv`); trajectories from its recording
//! (`run.mcap`), thinned to a point every [`TRACK_STEP_M`]. A vertex with fewer than two visits
//! has no waiting time and is drawn hollow.

use super::figures::{CAPTION, FigureError, SUBCAPTION, TEXT, WIDTH, fe, render, whole, whole_ticks};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use scenario::graph::PatrolGraph;
use scenario::map::{Cell, OccupancyMap};

/// A trajectory keeps a point once the robot is this far (m) from the last one kept: a few
/// pixels at the figure's scale, so a 30-minute track stays a few thousand points.
pub const TRACK_STEP_M: f64 = 0.2;
/// Robots named one by one in the legend; a larger team gets one line saying so.
const LEGEND_ROBOTS: usize = 8;
const BAR_W: u32 = 120;
const FLOOR: RGBColor = RGBColor(90, 90, 90);
const EDGE: RGBColor = RGBColor(190, 190, 190);

/// The static part of every panel: occupied blocks of the map, the graph's edges and vertices.
pub struct Floor {
    /// Map extent: x0, x1, y0, y1 (m).
    pub extent: [f64; 4],
    /// Occupied runs, (x0, x1, y0, y1) in metres, at the resolution they were built for.
    runs: Vec<[f64; 4]>,
    edges: Vec<([f64; 2], [f64; 2])>,
    vertices: Vec<[f64; 2]>,
}

/// Occupied runs of `map` in blocks of `block` x `block` cells (a block is occupied if any of
/// its cells is): per block row, bottom first, `(row, first col, past-last col)` in blocks.
pub fn occupied_runs(map: &OccupancyMap, block: u32) -> Vec<(u32, u32, u32)> {
    let block = block.max(1);
    let (cols, rows) = (map.width.div_ceil(block), map.height.div_ceil(block));
    let mut out = Vec::new();
    let mut occupied = vec![false; cols as usize];
    for br in 0..rows {
        occupied.iter_mut().for_each(|o| *o = false);
        for row in br * block..((br + 1) * block).min(map.height) {
            let line = &map.cells[(row * map.width) as usize..((row + 1) * map.width) as usize];
            for (col, c) in line.iter().enumerate() {
                if *c == Cell::Occupied {
                    occupied[col / block as usize] = true;
                }
            }
        }
        let mut start = None;
        for (bc, &o) in occupied.iter().chain([&false]).enumerate() {
            match (o, start) {
                (true, None) => start = Some(bc as u32),
                (false, Some(s)) => {
                    out.push((br, s, bc as u32));
                    start = None;
                }
                _ => {}
            }
        }
    }
    out
}

impl Floor {
    /// The floor of `map` and `graph`, its occupied cells merged into blocks of about 1.5 px
    /// when drawn `width_px` wide (finer blocks only add SVG bytes, not detail).
    pub fn new(map: &OccupancyMap, graph: &PatrolGraph, width_px: u32) -> Floor {
        let block = ((1.5 * map.width as f64 / width_px.max(1) as f64).floor() as u32).max(1);
        let b = block as f64 * map.resolution;
        let [ox, oy] = map.origin;
        let runs = occupied_runs(map, block)
            .into_iter()
            .map(|(r, c0, c1)| {
                [ox + c0 as f64 * b, ox + c1 as f64 * b, oy + r as f64 * b, oy + (r + 1) as f64 * b]
            })
            .collect();
        let mut edges = Vec::new();
        for v in &graph.vertices {
            for a in &v.arcs {
                // Both directions of an edge draw one segment.
                if a.to > v.id
                    && let Some(to) = graph.vertices.get(a.to as usize)
                {
                    edges.push((v.position_m, to.position_m));
                }
            }
        }
        let w = map.width as f64 * map.resolution;
        let h = map.height as f64 * map.resolution;
        Floor {
            extent: [ox, ox + w, oy, oy + h],
            runs,
            edges,
            vertices: graph.vertices.iter().map(|v| v.position_m).collect(),
        }
    }

    fn aspect(&self) -> f64 {
        let [x0, x1, y0, y1] = self.extent;
        ((y1 - y0) / (x1 - x0).max(1e-9)).clamp(0.1, 4.0)
    }
}

/// One panel of the figure.
pub struct Panel<'a> {
    pub title: String,
    /// The method's colour (black for a trial's own figure).
    pub colour: RGBColor,
    /// Per vertex (graph order) its waiting time, s; `None`: fewer than two visits.
    pub values: Vec<Option<f64>>,
    /// Every robot's trajectory, robot k first.
    pub tracks: &'a [Vec<[f64; 2]>],
}

/// Per vertex the mean and the max of `intervals` (target, waiting time s) over `n` vertices.
pub fn vertex_waiting(
    n: usize,
    intervals: impl Iterator<Item = (u32, f64)>,
) -> (Vec<Option<f64>>, Vec<Option<f64>>) {
    let mut sum = vec![(0.0, 0u64, f64::NEG_INFINITY); n];
    for (v, w) in intervals {
        if let Some(s) = sum.get_mut(v as usize) {
            *s = (s.0 + w, s.1 + 1, s.2.max(w));
        }
    }
    let mean = sum.iter().map(|&(t, c, _)| (c > 0).then(|| t / c as f64)).collect();
    let max = sum.iter().map(|&(_, c, m)| (c > 0).then_some(m)).collect();
    (mean, max)
}

/// A trajectory thinned to a point every [`TRACK_STEP_M`] (its first and last point kept).
pub fn thin_track(points: impl Iterator<Item = [f64; 2]>) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    let mut last = None;
    for p in points {
        last = Some(p);
        match out.last() {
            Some(q) if (p[0] - q[0]).hypot(p[1] - q[1]) < TRACK_STEP_M => {}
            _ => out.push(p),
        }
    }
    if let (Some(p), Some(q)) = (last, out.last())
        && p != *q
    {
        out.push(p);
    }
    out
}

/// Robot `k`'s colour: the recording's palette ([`recorder::convert::robot_colour`]).
pub fn robot_colour(k: usize) -> RGBColor {
    let c = recorder::convert::robot_colour(k);
    let byte = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    RGBColor(byte(c.r), byte(c.g), byte(c.b))
}

/// The colour of a waiting time `f` of the scale (0..1): light yellow to orange to dark red.
pub fn scale_colour(f: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 3] =
        [(0.0, [255.0, 237.0, 160.0]), (0.5, [253.0, 141.0, 60.0]), (1.0, [189.0, 0.0, 38.0])];
    let f = if f.is_finite() { f.clamp(0.0, 1.0) } else { 0.0 };
    let (a, b) = if f <= 0.5 { (STOPS[0], STOPS[1]) } else { (STOPS[1], STOPS[2]) };
    let u = (f - a.0) / (b.0 - a.0);
    let mix = |i: usize| (a.1[i] + (b.1[i] - a.1[i]) * u).round() as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

/// Panel width (px) of a figure with `columns` columns.
pub fn panel_width(columns: usize) -> u32 {
    (WIDTH - BAR_W) / columns.max(1) as u32
}

/// The whole figure: `panels` in `columns` columns, a colour scale from 0 to `scale_max` s,
/// a legend of `team` robots.
pub fn map_figure(
    floor: &Floor,
    title: &str,
    panels: &[Panel],
    columns: usize,
    scale_max: f64,
    team: usize,
) -> Result<String, FigureError> {
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1) as u32;
    let panel_w = panel_width(columns);
    let map_w = panel_w - 12;
    let map_h = (map_w as f64 * floor.aspect()).round() as u32;
    let panel_h = map_h + 34;
    let (top, legend_h) = (44u32, 40u32);
    let height = top + rows * panel_h + legend_h;
    let scale_max = if scale_max.is_finite() && scale_max > 0.0 { scale_max } else { 1.0 };
    render((WIDTH, height), |root| {
        root.draw(&Text::new(
            title.to_string(),
            (WIDTH as i32 / 2, 10),
            ("sans-serif", CAPTION).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Top)),
        ))
        .map_err(fe)?;
        for (i, p) in panels.iter().enumerate() {
            let (c, r) = ((i % columns) as u32, (i / columns) as u32);
            let area = root.clone().shrink((c * panel_w, top + r * panel_h), (panel_w, panel_h));
            draw_panel(&area, floor, p, (map_w, map_h), scale_max)?;
        }
        let bar = root.clone().shrink((WIDTH - BAR_W, top), (BAR_W, (rows * panel_h).max(200)));
        colour_bar(&bar, scale_max)?;
        let legend = root.clone().shrink((0, top + rows * panel_h), (WIDTH, legend_h));
        draw_legend(&legend, team)
    })
}

fn draw_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    floor: &Floor,
    p: &Panel,
    (map_w, map_h): (u32, u32),
    scale_max: f64,
) -> Result<(), FigureError> {
    let (w, _) = area.dim_in_pixel();
    area.draw(&Text::new(
        p.title.clone(),
        (w as i32 / 2, 4),
        ("sans-serif", SUBCAPTION).into_font().color(&p.colour).pos(Pos::new(HPos::Center, VPos::Top)),
    ))
    .map_err(fe)?;
    let map_area = area.clone().shrink((6, 30), (map_w, map_h));
    let [x0, x1, y0, y1] = floor.extent;
    let mut chart = ChartBuilder::on(&map_area).build_cartesian_2d(x0..x1, y0..y1).map_err(fe)?;
    chart
        .draw_series([Rectangle::new([(x0, y0), (x1, y1)], RGBColor(160, 160, 160).stroke_width(1))])
        .map_err(fe)?;
    chart
        .draw_series(floor.runs.iter().map(|r| Rectangle::new([(r[0], r[3]), (r[1], r[2])], FLOOR.filled())))
        .map_err(fe)?;
    chart
        .draw_series(
            floor
                .edges
                .iter()
                .map(|(a, b)| PathElement::new([(a[0], a[1]), (b[0], b[1])], EDGE.stroke_width(2))),
        )
        .map_err(fe)?;
    for (k, track) in p.tracks.iter().enumerate() {
        let colour = robot_colour(k);
        chart
            .draw_series([PathElement::new(
                track.iter().map(|q| (q[0], q[1])).collect::<Vec<_>>(),
                colour.mix(0.8).stroke_width(1),
            )])
            .map_err(fe)?;
    }
    for (v, value) in floor.vertices.iter().zip(&p.values) {
        let at = (v[0], v[1]);
        match value {
            Some(x) => {
                let fill = scale_colour(x / scale_max);
                chart.draw_series([Circle::new(at, 5, fill.filled())]).map_err(fe)?;
                chart.draw_series([Circle::new(at, 5, BLACK.stroke_width(1))]).map_err(fe)?;
            }
            None => {
                chart.draw_series([Circle::new(at, 5, WHITE.filled())]).map_err(fe)?;
                chart.draw_series([Circle::new(at, 5, BLACK.stroke_width(1))]).map_err(fe)?;
            }
        }
    }
    Ok(())
}

fn colour_bar(area: &DrawingArea<SVGBackend, Shift>, scale_max: f64) -> Result<(), FigureError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(10)
        .margin_bottom(10)
        .margin_right(8)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..1f64, 0f64..scale_max)
        .map_err(fe)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(whole_ticks(scale_max))
        .y_label_formatter(&whole)
        .label_style(("sans-serif", TEXT).into_font())
        .axis_desc_style(("sans-serif", TEXT).into_font())
        .y_desc("waiting time (s)")
        .draw()
        .map_err(fe)?;
    const STEPS: usize = 64;
    chart
        .draw_series((0..STEPS).map(|i| {
            let (a, b) = (i as f64 / STEPS as f64, (i + 1) as f64 / STEPS as f64);
            Rectangle::new([(0.0, a * scale_max), (1.0, b * scale_max)], scale_colour((a + b) / 2.0).filled())
        }))
        .map_err(fe)?;
    Ok(())
}

fn draw_legend(area: &DrawingArea<SVGBackend, Shift>, team: usize) -> Result<(), FigureError> {
    let font: TextStyle = ("sans-serif", TEXT).into_font().into();
    let mut x = 10i32;
    let y = 12i32;
    let mut item =
        |label: String, mark: &dyn Fn(i32) -> Result<(), FigureError>| -> Result<(), FigureError> {
            mark(x)?;
            area.draw(&Text::new(
                label.clone(),
                (x + 22, y),
                font.clone().pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(fe)?;
            let w = area.estimate_text_size(&label, &font).map_or(label.len() as u32 * 9, |(w, _)| w);
            x += 22 + (w as f64 * 1.2) as i32 + 18;
            Ok(())
        };
    for k in 0..team.min(LEGEND_ROBOTS) {
        let colour = robot_colour(k);
        item(format!("robot {k}"), &|x| {
            area.draw(&PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(3))).map_err(fe)
        })?;
    }
    if team > LEGEND_ROBOTS {
        item(format!("... {} robots in all", team), &|_| Ok(()))?;
    }
    item("fewer than 2 visits".into(), &|x| {
        area.draw(&Circle::new((x + 8, y), 5, BLACK.stroke_width(1))).map_err(fe)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn occupied_cells_merge_into_runs_per_block_row() {
        use Cell::{Free as F, Occupied as O};
        let map = OccupancyMap {
            width: 4,
            height: 2,
            resolution: 1.0,
            origin: [0.0, 0.0],
            cells: vec![O, O, F, O, F, F, F, F],
            yaml_file: Default::default(),
            image_file: Default::default(),
        };
        assert_eq!(occupied_runs(&map, 1), vec![(0, 0, 2), (0, 3, 4)]);
        assert_eq!(occupied_runs(&map, 2), vec![(0, 0, 2)], "a block is occupied if any cell is");
    }

    #[test]
    fn vertex_waiting_is_mean_and_max_per_vertex() {
        let (mean, max) = vertex_waiting(3, [(0, 10.0), (0, 30.0), (2, 5.0), (9, 1.0)].into_iter());
        assert_eq!(mean, vec![Some(20.0), None, Some(5.0)]);
        assert_eq!(max, vec![Some(30.0), None, Some(5.0)]);
    }

    #[test]
    fn tracks_thin_to_steps_and_keep_their_ends() {
        let line = (0..=100).map(|i| [i as f64 * 0.01, 0.0]);
        let t = thin_track(line);
        assert_eq!(t.first(), Some(&[0.0, 0.0]));
        assert_eq!(t.last(), Some(&[1.0, 0.0]));
        assert!(t.len() <= 7, "{} points", t.len());
        // A kept step is at least TRACK_STEP_M and at most one sample (0.01 m) more.
        assert!(t.windows(2).all(|w| w[1][0] - w[0][0] <= TRACK_STEP_M + 0.01 + 1e-9));
    }

    #[test]
    fn the_scale_runs_from_light_to_dark() {
        assert_eq!(scale_colour(0.0), RGBColor(255, 237, 160));
        assert_eq!(scale_colour(1.0), RGBColor(189, 0, 38));
        assert_eq!(scale_colour(7.0), scale_colour(1.0));
    }
}
