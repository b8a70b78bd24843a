//! `latency.svg`: p50 and p99 of each negotiation metric and of the raw transport (ping-pong and
//! fan-out, measured beside each team) against team size (plotters' SVG backend, log-scaled
//! latency axis). Same rows, same bytes.

use plotters::prelude::*;

use super::rows::Row;
use crate::report::figures::FigureError;

const SERIES: [(&str, RGBColor); 6] = [
    ("announce_to_first_offer", RGBColor(31, 119, 180)),
    ("announce_to_all_offers", RGBColor(255, 127, 14)),
    ("announce_to_ack", RGBColor(44, 160, 44)),
    ("raw_fanout", RGBColor(127, 127, 127)),
    ("path_update", RGBColor(148, 103, 189)),
    ("raw_pingpong", RGBColor(0, 0, 0)),
];

fn fe<E: std::fmt::Display>(e: E) -> FigureError {
    FigureError(e.to_string())
}

/// The figure as an SVG string.
pub fn latency_vs_team(rows: &[Row]) -> Result<String, FigureError> {
    let teams: Vec<u32> = {
        let mut t: Vec<u32> = rows.iter().map(|r| r.agents).collect();
        t.sort_unstable();
        t.dedup();
        t
    };
    let values = rows.iter().filter(|r| r.count > 0).flat_map(|r| [r.p50_us, r.p99_us]);
    let (lo, hi) = values.fold((f64::INFINITY, 0f64), |(lo, hi), v| (lo.min(v.max(0.01)), hi.max(v)));
    let (lo, hi) = if hi > 0.0 { (lo / 2.0, hi * 2.0) } else { (0.1, 10.0) };
    let x_max = teams.iter().copied().max().unwrap_or(2) as f64 * 1.1 + 1.0;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(fe)?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Negotiation latency against team size (p50 solid, p99 dashed)", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..x_max, (lo..hi).log_scale())
            .map_err(fe)?;
        chart.configure_mesh().x_desc("agents").y_desc("latency (us)").draw().map_err(fe)?;
        for (name, colour) in SERIES {
            let pts = |p99: bool| -> Vec<(f64, f64)> {
                teams
                    .iter()
                    .filter_map(|&n| rows.iter().find(|r| r.metric == name && r.agents == n && r.count > 0))
                    .map(|r| (r.agents as f64, if p99 { r.p99_us } else { r.p50_us }))
                    .collect()
            };
            let p50 = pts(false);
            chart
                .draw_series(LineSeries::new(p50.clone(), colour.stroke_width(2)))
                .map_err(fe)?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(p50.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(fe)?;
            chart.draw_series(DashedLineSeries::new(pts(true), 6, 4, colour.stroke_width(1))).map_err(fe)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(fe)?;
        root.present().map_err(fe)?;
    }
    Ok(svg)
}
