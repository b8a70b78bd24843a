//! The Table-3-shaped table (rows Mean / std dev / Max, one column per method, plus the cyclic
//! reference bound, plus the paper's values for the Cumberland experiment), as terminal text. A
//! method without figures (a failed trial) shows "failed" in its column, and why below.

use super::analysis::{
    MethodStatus, Pooled, display_name, method_status, methods_of, paper_order_lines, paper_team, table_entry,
};
use crate::results::Summary;
use std::fmt::Write;

/// Width of a method's column ("no results" and a space).
const COLUMN: usize = 12;

/// A row of the table: its label and how to read it from pooled statistics.
type Row = (&'static str, fn(&Pooled) -> f64);

/// Formats a waiting time (s) with one decimal as the paper does; `-` when there is none.
pub fn secs(v: f64) -> String {
    if v.is_finite() { format!("{v:.1}") } else { "-".to_string() }
}

/// The label of a team, e.g. "4 robots".
pub fn team_label(agents: u32) -> String {
    if agents == 1 { "1 robot".to_string() } else { format!("{agents} robots") }
}

/// A human summary of how many trials each method has, e.g. "3 trials per method".
pub fn trials_note(counts: &[(String, usize)]) -> String {
    match counts.first() {
        Some((_, n)) if counts.iter().all(|(_, c)| c == n) => {
            format!("{n} trial{} per method", if *n == 1 { "" } else { "s" })
        }
        _ => counts.iter().map(|(m, c)| format!("{} {c}", display_name(m))).collect::<Vec<_>>().join(", "),
    }
}

/// The table for every team size of the run, for the terminal.
pub fn table3_text(summary: &Summary) -> String {
    let mut out = String::new();
    for agents in summary.team_sizes() {
        let methods = methods_of(summary, agents);
        let entries: Vec<(String, usize, Pooled, MethodStatus)> = methods
            .iter()
            .map(|m| {
                let (n, p) = table_entry(summary, agents, m);
                (m.clone(), n, p, method_status(summary, agents, m))
            })
            .collect();
        let counts: Vec<(String, usize)> = entries.iter().map(|(m, n, ..)| (m.clone(), *n)).collect();
        let _ = writeln!(
            out,
            "{} ({}; waiting time in seconds of simulated time)",
            team_label(agents),
            trials_note(&counts)
        );
        let bound = summary.bound_for(agents);
        let _ = write!(out, "{:<10}", "");
        for (m, ..) in &entries {
            let _ = write!(out, "{:>COLUMN$}", display_name(m));
        }
        if bound.is_some() {
            let _ = write!(out, "{:>14}", "cyclic bound");
        }
        out.push('\n');
        let rows: [Row; 3] = [("Mean", |p| p.mean), ("std dev", |p| p.std), ("Max", |p| p.max)];
        for (i, (label, get)) in rows.iter().enumerate() {
            let _ = write!(out, "{label:<10}");
            for (_, _, p, status) in &entries {
                let cell = if status.is_ok() { secs(get(p)) } else { status.label().to_string() };
                let _ = write!(out, "{cell:>COLUMN$}");
            }
            if let Some(b) = bound {
                let v = if i == 1 { 0.0 } else { b.worst_idleness_s };
                let _ = write!(out, "{:>14}", secs(v));
            }
            out.push('\n');
        }
        if let Some(b) = bound {
            let _ = writeln!(
                out,
                "cyclic bound: L / sum(v) = {:.1} m / {:.2} m/s, the cyclic strategy's wait at every target (compare with Max)",
                b.tour_length_m,
                b.speeds.iter().sum::<f64>()
            );
        }
        for (m, _, _, status) in entries.iter().filter(|e| !e.3.is_ok()) {
            let _ = writeln!(out, "{}: {} (left out of every statistic)", display_name(m), status.describe());
            for t in summary.trials.iter().filter(|t| t.agents == agents && &t.method == m) {
                if let Some(f) = &t.failure {
                    let _ = writeln!(out, "  trial {} ({}): {}", t.trial, t.status.name(), f.line());
                }
            }
        }
        if let Some(paper) = paper_team(summary, agents) {
            let _ = writeln!(out, "paper, Table 3 ({} virtual robots, Cumberland):", agents);
            let _ = write!(out, "{:<10}", "");
            for (m, ..) in &paper.columns {
                let _ = write!(out, "{:>COLUMN$}", display_name(m));
            }
            out.push('\n');
            for (i, label) in ["Mean", "std dev", "Max"].iter().enumerate() {
                let _ = write!(out, "{label:<10}");
                for (_, mean, std, max) in &paper.columns {
                    let _ = write!(out, "{:>COLUMN$}", secs([*mean, *std, *max][i]));
                }
                out.push('\n');
            }
            let ours: Vec<(String, Pooled)> = entries.iter().map(|(m, _, p, _)| (m.clone(), *p)).collect();
            for line in paper_order_lines(&ours, paper) {
                let _ = writeln!(out, "  {line}");
            }
        }
        out.push('\n');
    }
    out
}
