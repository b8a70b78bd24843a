//! The rows of a latency run: one per metric and team size, each beside its raw transport
//! figure (times in microseconds), as `latency.json`, the table and the figure show them.

use hdrhistogram::Histogram;
use serde::Serialize;

use super::hist::{quantile_us, ratio_p50};
use super::measure::LatencyMeasurement;
use super::placement;

/// One row of `latency.json` (and of the table). Times in microseconds.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Row {
    pub agents: u32,
    pub metric: String,
    /// The CPUs the measurement ran on (`--cpus`), e.g. "0" or "0,1".
    pub cpus: String,
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_metric: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_p50_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_p99_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_p50: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_p99: Option<f64>,
}

fn row(
    agents: u32,
    metric: &str,
    cpus: &[usize],
    h: &Histogram<u64>,
    raw: Option<(&str, &Histogram<u64>)>,
) -> Row {
    let mut r = Row {
        agents,
        metric: metric.to_string(),
        cpus: placement::list(cpus),
        count: h.len(),
        p50_us: quantile_us(h, 0.5),
        p90_us: quantile_us(h, 0.9),
        p99_us: quantile_us(h, 0.99),
        p999_us: quantile_us(h, 0.999),
        max_us: if h.is_empty() { 0.0 } else { h.max() as f64 / 1000.0 },
        raw_metric: None,
        raw_p50_us: None,
        raw_p99_us: None,
        ratio_p50: None,
        ratio_p99: None,
    };
    if let Some((name, raw)) = raw.filter(|(_, raw)| !raw.is_empty() && !h.is_empty()) {
        let (p50, p99) = (quantile_us(raw, 0.5), quantile_us(raw, 0.99));
        r.raw_metric = Some(name.to_string());
        r.raw_p50_us = Some(p50);
        r.raw_p99_us = Some(p99);
        r.ratio_p50 = ratio_p50(h, raw);
        r.ratio_p99 = Some(r.p99_us / p99);
    }
    r
}

/// Rows per team: the raw ping-pong and fan-out measured beside it, then the four negotiation
/// metrics.
/// Round trips (first offer, ack) compare with the ping-pong; all offers with the fan-out.
pub fn rows(m: &LatencyMeasurement) -> Vec<Row> {
    let mut rows = Vec::new();
    for t in &m.teams {
        let (n, team) = (t.agents, t.team_cpus.as_slice());
        let pp = Some(("raw_pingpong", &t.pingpong));
        let fan = Some(("raw_fanout", &t.fanout));
        rows.push(row(n, "raw_pingpong", &t.pingpong_cpus, &t.pingpong, None));
        rows.push(row(n, "raw_fanout", team, &t.fanout, None));
        rows.push(row(n, "announce_to_first_offer", team, &t.merged.first_offer, pp));
        rows.push(row(n, "announce_to_all_offers", team, &t.merged.all_offers, fan));
        rows.push(row(n, "announce_to_ack", team, &t.merged.ack, pp));
        rows.push(row(n, "path_update", team, &t.merged.path_update, None));
        if let Some(b) = &t.bridged {
            let cpus = t.bridged_cpus.as_slice();
            rows.push(row(n, "bridged_announce_to_first_offer", cpus, &b.first_offer, pp));
            rows.push(row(n, "bridged_announce_to_all_offers", cpus, &b.all_offers, fan));
            rows.push(row(n, "bridged_announce_to_ack", cpus, &b.ack, pp));
        }
    }
    rows
}
