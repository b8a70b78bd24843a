//! What a latency run writes from its rows ([`super::rows`]): the terminal table,
//! `latency.json`, one `.hgrm` percentile file per metric and team size, and `latency.svg`.

use std::fmt::Write as _;

use hdrhistogram::Histogram;
use serde::Serialize;

use super::config::{LatencyConfig, LatencyError, err};
use super::measure::{BlockRatios, LatencyMeasurement, TeamMeasurement};
use super::rows::Row;
use super::{figure, merge};

/// The targets on a 2-core machine: (metric, team, raw metric, ratio bound on p50). The
/// negotiation round trip is announce -> offer back: a request and its reply, the same two
/// one-way hops as the raw ping-pong (announce -> ack adds the award, a third hop).
pub const TARGETS: [(&str, u32, &str, f64); 2] =
    [("announce_to_first_offer", 2, "raw_pingpong", 1.3), ("announce_to_all_offers", 24, "raw_fanout", 1.5)];

/// The histogram behind each row, in row order.
fn histograms(m: &LatencyMeasurement) -> Vec<(u32, &'static str, &Histogram<u64>)> {
    let mut out = Vec::new();
    for t in &m.teams {
        out.push((t.agents, "raw_pingpong", &t.pingpong));
        out.push((t.agents, "raw_fanout", &t.fanout));
        out.push((t.agents, "announce_to_first_offer", &t.merged.first_offer));
        out.push((t.agents, "announce_to_all_offers", &t.merged.all_offers));
        out.push((t.agents, "announce_to_ack", &t.merged.ack));
        out.push((t.agents, "path_update", &t.merged.path_update));
    }
    out
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.digits$}"))
}

/// Width the terminal table and its notes never exceed.
pub const TABLE_COLUMNS: usize = 100;

/// The terminal table (microseconds), the counters per team and the targets.
pub fn table(rows: &[Row], m: &LatencyMeasurement) -> String {
    let mut s = rows_table(rows);
    let mut notes = String::new();
    for t in &m.teams {
        team_lines(&mut notes, t);
    }
    target_lines(&mut notes, rows);
    for line in notes.lines() {
        s.push_str(&wrap(line, TABLE_COLUMNS));
    }
    s
}

/// The rows as two tables of at most [`TABLE_COLUMNS`] columns with plain headings: the
/// percentiles, then each metric beside the raw transport figure it compares with.
pub fn rows_table(rows: &[Row]) -> String {
    let mut s = String::new();
    let metric = rows.iter().map(|r| r.metric.len()).chain([6]).max().unwrap_or(6).min(31);
    let cpus = rows.iter().map(|r| r.cpus.len()).chain([4]).max().unwrap_or(4).min(9);
    let _ = writeln!(s, "Latency in microseconds (team = agents, cpus = the CPUs the processes ran on)");
    let _ = writeln!(
        s,
        "{:<metric$} {:>4} {:<cpus$} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "metric", "team", "cpus", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<metric$} {:>4} {:<cpus$} {:>7} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
            r.metric, r.agents, r.cpus, r.count, r.p50_us, r.p90_us, r.p99_us, r.p999_us, r.max_us
        );
    }
    let compared: Vec<&Row> = rows.iter().filter(|r| r.raw_metric.is_some()).collect();
    if !compared.is_empty() {
        let _ = writeln!(s, "\nCompared with the raw transport (ratio = ours / raw)");
        let _ = writeln!(
            s,
            "{:<metric$} {:>4} {:<12} {:>8} {:>8} {:>9} {:>9}",
            "metric", "team", "raw metric", "raw p50", "raw p99", "p50 ratio", "p99 ratio"
        );
        for r in compared {
            let _ = writeln!(
                s,
                "{:<metric$} {:>4} {:<12} {:>8} {:>8} {:>9} {:>9}",
                r.metric,
                r.agents,
                r.raw_metric.as_deref().unwrap_or("-"),
                opt(r.raw_p50_us, 1),
                opt(r.raw_p99_us, 1),
                opt(r.ratio_p50, 2),
                opt(r.ratio_p99, 2)
            );
        }
    }
    s
}

/// One line wrapped at word boundaries to `width` columns, continuation lines indented.
fn wrap(line: &str, width: usize) -> String {
    let mut out = String::new();
    let (mut current, mut fresh) = (String::new(), true);
    for word in line.split(' ') {
        if !fresh && current.chars().count() + 1 + word.chars().count() > width {
            out.push_str(&current);
            out.push('\n');
            (current, fresh) = (String::from("   "), true);
        }
        if !fresh {
            current.push(' ');
        }
        current.push_str(word);
        fresh = false;
    }
    out.push_str(&current);
    out.push('\n');
    out
}

/// The counters of one team and, with several blocks, each block's ratios and p50s.
fn team_lines(s: &mut String, t: &TeamMeasurement) {
    let c = &t.merged.counters;
    let _ = writeln!(
        s,
        "N={}: {} negotiations, {} all answered, {} with a winner, {} acks received, {} incomplete rounds, {} suppressed follow-on messages, {} stale, {} overflowed; announce published and {} receivers woken in {:.1} us, a responder's answer took {:.1} us (p50)",
        t.agents,
        c.negotiations,
        c.all_answered,
        c.with_winner,
        c.acks_received,
        c.incomplete,
        c.suppressed,
        c.stale,
        c.overflowed,
        t.agents - 1,
        c.announce_wake_p50_us,
        c.reply_p50_us
    );
    if t.block_ratios.len() > 1 {
        let list = |f: fn(&BlockRatios) -> Option<f64>| {
            t.block_ratios
                .iter()
                .map(|b| f(b).map_or("-".to_string(), |x| format!("{x:.2}")))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(
            s,
            "N={}: per block (p50 ratios): round trip / ping-pong {}; all offers / fan-out {}",
            t.agents,
            list(|b| b.round_trip),
            list(|b| b.all_offers)
        );
        let pairs = |ours: fn(&BlockRatios) -> f64, raw: fn(&BlockRatios) -> f64| {
            t.block_ratios
                .iter()
                .map(|b| format!("{:.2}/{:.2}", ours(b), raw(b)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(
            s,
            "N={}: per block (p50 us, ours/raw): round trip {}; all offers {}",
            t.agents,
            pairs(|b| b.round_trip_p50_us, |b| b.raw_pingpong_p50_us),
            pairs(|b| b.all_offers_p50_us, |b| b.raw_fanout_p50_us)
        );
    }
}

/// Each target's verdict, and the three-hop round trip beside the ping-pong.
fn target_lines(s: &mut String, rows: &[Row]) {
    for (metric, n, raw, bound) in TARGETS {
        if let Some(r) = rows.iter().find(|r| r.metric == metric && r.agents == n)
            && let Some(x) = r.ratio_p50
        {
            let verdict = if x <= bound { "met" } else { "MISSED" };
            let _ = writeln!(s, "target: {metric} N={n} within {bound}x {raw} at p50: {x:.2}x ({verdict})");
        }
    }
    if let Some(x) =
        rows.iter().find(|r| r.metric == "announce_to_ack" && r.agents == 2).and_then(|r| r.ratio_p50)
    {
        let _ = writeln!(s, "announce_to_ack N=2 (three one-way hops) is {x:.2}x raw_pingpong at p50");
    }
}

/// HdrHistogram's percentile-distribution text (`.hgrm`), values in microseconds.
pub fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = String::new();
    let _ =
        writeln!(s, "{:>12} {:>14} {:>10} {:>14}\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
    if h.is_empty() {
        return s;
    }
    for v in h.iter_quantiles(5) {
        let q = v.quantile_iterated_to();
        let value = v.value_iterated_to() as f64 / 1000.0;
        if q < 1.0 {
            let _ = writeln!(
                s,
                "{value:>12.3} {q:>14.12} {:>10} {:>14.2}",
                count_below(h, v.value_iterated_to()),
                1.0 / (1.0 - q)
            );
        } else {
            let _ = writeln!(s, "{value:>12.3} {q:>14.12} {:>10}", h.len());
        }
    }
    let _ = writeln!(
        s,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() / 1000.0,
        h.stdev() / 1000.0
    );
    let _ = writeln!(s, "#[Max     = {:>12.3}, Total count    = {:>12}]", h.max() as f64 / 1000.0, h.len());
    let _ = writeln!(s, "#[Buckets = {:>12}, SubBuckets     = {:>12}]", h.buckets(), h.distinct_values());
    s
}

fn count_below(h: &Histogram<u64>, value: u64) -> u64 {
    h.count_between(0, value)
}

/// Machine facts for the results.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    pub nproc: usize,
    pub cpu_model: String,
}

pub fn machine() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".to_string());
    Machine { nproc: std::thread::available_parallelism().map_or(1, |n| n.get()), cpu_model }
}

#[derive(Serialize)]
struct Options<'a> {
    agents: &'a [u32],
    rounds: u32,
    warmup: u32,
    blocks: u32,
    loss: Option<f64>,
    ack_loss: Option<f64>,
    latency: Option<&'a str>,
    spin: bool,
    all_reply: bool,
    announcers: super::plan::Announcers,
    seed: u64,
}

#[derive(Serialize)]
struct TeamCounters<'a> {
    agents: u32,
    #[serde(flatten)]
    counters: &'a merge::Counters,
    /// Per block: p50 round trip / raw ping-pong and all offers / raw fan-out.
    block_ratios: &'a [BlockRatios],
}

#[derive(Serialize)]
struct Target {
    metric: &'static str,
    agents: u32,
    raw_metric: &'static str,
    bound_p50: f64,
    ratio_p50: Option<f64>,
    met: Option<bool>,
}

#[derive(Serialize)]
struct LatencyJson<'a> {
    rows: &'a [Row],
    machine: Machine,
    options: Options<'a>,
    teams: Vec<TeamCounters<'a>>,
    targets: Vec<Target>,
}

/// Write `latency.json`, the `.hgrm` files and `latency.svg` into the run folder.
pub fn write_all(cfg: &LatencyConfig, m: &LatencyMeasurement, rows: &[Row]) -> Result<(), LatencyError> {
    let write = |name: String, text: &str| {
        let p = cfg.out.join(&name);
        std::fs::write(&p, text).map_err(|e| err(format!("{}: {e}", p.display())))
    };
    let targets = TARGETS
        .iter()
        .map(|&(metric, agents, raw_metric, bound_p50)| {
            let ratio =
                rows.iter().find(|r| r.metric == metric && r.agents == agents).and_then(|r| r.ratio_p50);
            Target {
                metric,
                agents,
                raw_metric,
                bound_p50,
                ratio_p50: ratio,
                met: ratio.map(|x| x <= bound_p50),
            }
        })
        .collect();
    let json = LatencyJson {
        rows,
        machine: machine(),
        options: Options {
            agents: &cfg.teams,
            rounds: cfg.rounds,
            warmup: cfg.warmup,
            blocks: cfg.blocks,
            loss: cfg.loss,
            ack_loss: cfg.ack_loss,
            latency: cfg.latency.as_deref(),
            spin: cfg.spin,
            all_reply: cfg.all_reply,
            announcers: cfg.announcers,
            seed: cfg.seed,
        },
        teams: m
            .teams
            .iter()
            .map(|t| TeamCounters {
                agents: t.agents,
                counters: &t.merged.counters,
                block_ratios: &t.block_ratios,
            })
            .collect(),
        targets,
    };
    let text = serde_json::to_string_pretty(&json).map_err(|e| err(e.to_string()))?;
    write("latency.json".into(), &text)?;
    std::fs::create_dir_all(cfg.out.join("hgrm")).map_err(|e| err(e.to_string()))?;
    for (n, metric, h) in histograms(m) {
        write(format!("hgrm/{metric}-n{n}.hgrm"), &hgrm(h))?;
    }
    let svg = figure::latency_vs_team(rows).map_err(|e| err(e.to_string()))?;
    write("latency.svg".into(), &svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(metric: &str, raw: Option<&str>) -> Row {
        Row {
            agents: 48,
            metric: metric.into(),
            cpus: "0,1".into(),
            count: 1_234_567,
            p50_us: 99_999.9,
            p90_us: 99_999.9,
            p99_us: 99_999.9,
            p999_us: 99_999.9,
            max_us: 99_999.9,
            raw_metric: raw.map(String::from),
            raw_p50_us: raw.map(|_| 99_999.9),
            raw_p99_us: raw.map(|_| 99_999.9),
            ratio_p50: raw.map(|_| 123.45),
            ratio_p99: raw.map(|_| 123.45),
        }
    }

    #[test]
    fn the_latency_table_fits_100_columns_with_plain_headings() {
        let rows = [
            row("raw_pingpong", None),
            row("announce_to_all_offers", Some("raw_fanout")),
            row("bridged_announce_to_first_offer", Some("raw_pingpong")),
        ];
        let t = rows_table(&rows);
        for line in t.lines() {
            assert!(line.chars().count() <= TABLE_COLUMNS, "{} columns: {line}", line.chars().count());
        }
        let heads: Vec<&str> = t.lines().filter(|l| l.starts_with("metric")).collect();
        assert_eq!(heads.len(), 2, "{t}");
        assert!(
            heads[0]
                .split_whitespace()
                .eq(["metric", "team", "cpus", "count", "p50", "p90", "p99", "p99.9", "max"])
        );
        assert!(heads[1].contains("raw p50") && heads[1].contains("p50 ratio"), "{}", heads[1]);
        assert!(!t.contains("x p50") && !t.contains("(us)"), "{t}");
        assert!(t.contains("bridged_announce_to_first_offer   48 0,1"), "{t}");
    }

    #[test]
    fn long_notes_wrap_at_100_columns() {
        let line = "N=2: ".to_string() + &"word ".repeat(60);
        let wrapped = wrap(line.trim_end(), TABLE_COLUMNS);
        assert!(wrapped.lines().count() >= 3, "{wrapped}");
        assert!(wrapped.lines().all(|l| l.chars().count() <= TABLE_COLUMNS), "{wrapped}");
        assert_eq!(wrapped.split_whitespace().count(), 61, "no word lost");
        assert_eq!(wrap("short", 100), "short\n");
    }
}
