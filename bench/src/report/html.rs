//! The self-contained `index.html` of a run: the experiment (scenario, map, team, faults and
//! the events marked on time axes), the Table-3 tables with the cyclic bound (and the paper's
//! values only for the paper's own experiment), the ANOVA/Tukey tables, every figure (relative
//! links to `figures/*.svg`), the reference tour, the status, fault and process counters per
//! trial, and a per-robot table (visits, distance, idle and stuck time). A method with a failed
//! trial shows "failed" instead of figures and is left out of the ANOVA and Tukey tables, which
//! say so; per team size the map figure, and per trial links to its replay page and map. No
//! scripts, no external resources.

use super::RobotVisits;
use super::analysis::{TeamResult, display_name};
use super::context::RunContext;
use super::pages::TrialPages;
use super::table::{secs, team_label, trials_note};
use crate::results::Summary;
use std::fmt::Write;

/// Escapes text for HTML element content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

fn num(v: f64, decimals: usize) -> String {
    if v.is_finite() { format!("{v:.decimals$}") } else { "-".into() }
}

/// A p value: 4 decimals, or scientific notation below 0.001.
pub fn p_value(p: f64) -> String {
    if !p.is_finite() {
        "-".into()
    } else if p >= 1e-3 {
        format!("{p:.4}")
    } else {
        format!("{p:.2e}")
    }
}

fn opt(v: Option<u64>) -> String {
    v.map_or_else(|| "-".into(), |v| v.to_string())
}

const STYLE: &str = "body{font-family:sans-serif;margin:2em;max-width:1200px;color:#222}\
table{border-collapse:collapse;margin:0.5em 0 1.5em}\
th,td{border:1px solid #bbb;padding:3px 8px;text-align:right}\
th{background:#eee}td.l,th.l{text-align:left}\
img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}\
.paper{color:#555;font-style:italic}.bad{color:#b00;font-weight:bold}\
code{background:#f4f4f4;padding:0 3px}pre{margin:0;font-size:90%}";

/// The figure file names of one team (relative to the run folder).
pub fn figure_names(agents: u32) -> [(String, &'static str); 4] {
    [
        (format!("figures/bars-{agents}r.svg"), "mean, std dev and max waiting time per method"),
        (format!("figures/histogram-{agents}r.svg"), "waiting-time histogram"),
        (format!("figures/scatter-{agents}r.svg"), "temporal scatter of waiting times"),
        (format!("figures/cd-{agents}r.svg"), "ANOVA with Tukey: critical-difference diagram"),
    ]
}

fn table3(out: &mut String, team: &TeamResult) {
    let counts: Vec<(String, usize)> = team.methods.iter().map(|m| (m.method.clone(), m.trials)).collect();
    let _ = writeln!(
        out,
        "<p>Waiting time (interval between visits of a target) in seconds of simulated time, every interval of every trial pooled ({}).</p>",
        esc(&trials_note(&counts))
    );
    out.push_str("<table><tr><th class=\"l\"></th>");
    for m in &team.methods {
        let _ = write!(out, "<th>{}</th>", esc(&display_name(&m.method)));
    }
    if team.bound.is_some() {
        out.push_str("<th>cyclic bound</th>");
    }
    if let Some(p) = team.paper {
        for (m, ..) in &p.columns {
            let _ = write!(out, "<th class=\"paper\">paper {}</th>", esc(&display_name(m)));
        }
    }
    out.push_str("</tr>\n");
    for (i, label) in ["Mean", "std dev", "Max"].iter().enumerate() {
        let _ = write!(out, "<tr><td class=\"l\">{label}</td>");
        for m in &team.methods {
            if m.status.is_ok() {
                let v = [m.table.mean, m.table.std, m.table.max][i];
                let _ = write!(out, "<td>{}</td>", secs(v));
            } else {
                let _ = write!(out, "<td class=\"bad\">{}</td>", m.status.label());
            }
        }
        if let Some(b) = &team.bound {
            let v = if i == 1 { 0.0 } else { b.worst_idleness_s };
            let _ = write!(out, "<td>{}</td>", secs(v));
        }
        if let Some(p) = team.paper {
            for (_, mean, std, max) in &p.columns {
                let _ = write!(out, "<td class=\"paper\">{}</td>", secs([*mean, *std, *max][i]));
            }
        }
        out.push_str("</tr>\n");
    }
    out.push_str("<tr><td class=\"l\">intervals</td>");
    for m in &team.methods {
        let _ = write!(out, "<td>{}</td>", m.table.count);
    }
    let blanks = usize::from(team.bound.is_some()) + team.paper.map_or(0, |p| p.columns.len());
    out.push_str(&"<td></td>".repeat(blanks));
    out.push_str("</tr></table>\n");
    if let Some(b) = &team.bound {
        let speeds: Vec<String> = b.speeds.iter().map(|v| format!("{v}")).collect();
        let _ = writeln!(
            out,
            "<p>Cyclic bound: tour of {:.1} m over the metric closure, team speeds [{}] m/s, L / sum(v) = {:.1} s: every target waits exactly this long when the team circulates evenly on the tour (Chevaleyre 2004), so it is the reference for the Max row (worst idleness). A method's per-visit Mean can fall below it, because often-visited targets contribute more intervals than neglected ones.</p>",
            b.tour_length_m,
            esc(&speeds.join(", ")),
            b.worst_idleness_s
        );
    }
    if let Some(p) = team.paper {
        let _ = writeln!(
            out,
            "<p class=\"paper\">Paper columns: Elgibreen et al. 2019, Table 3, {} virtual robots on the Cumberland map (their most significant trial).</p>",
            p.agents
        );
        let ours: Vec<(String, super::analysis::Pooled)> =
            team.methods.iter().map(|m| (m.method.clone(), m.table)).collect();
        out.push_str("<ul>");
        for line in super::analysis::paper_order_lines(&ours, p) {
            let _ = write!(out, "<li>{}</li>", esc(&line));
        }
        out.push_str("</ul>\n");
    }
}

fn tukey_tables(out: &mut String, team: &TeamResult) {
    if !team.left_out.is_empty() {
        let _ = writeln!(
            out,
            "<p class=\"bad\">Left out of the ANOVA, the Tukey tables and the ranks (no figures; see the trials below): {}.</p>",
            esc(&team.left_out.join("; "))
        );
    }
    let t = match &team.tukey {
        Ok(t) => t,
        Err(why) => {
            let _ = writeln!(out, "<p class=\"bad\">ANOVA / Tukey not computed: {}</p>", esc(why));
            return;
        }
    };
    let a = &t.anova;
    out.push_str("<p>One-way ANOVA over the 3-minute global waiting-time samples (<code>window_mean_s</code> of <code>timeseries.csv</code>, all trials of a method pooled), then Tukey's HSD at alpha = ");
    let _ = writeln!(out, "{}.</p>", t.alpha);
    out.push_str(
        "<table><tr><th class=\"l\">source</th><th>df</th><th>SS</th><th>MS</th><th>F</th><th>p</th></tr>\n",
    );
    let _ = writeln!(
        out,
        "<tr><td class=\"l\">method</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
        a.df_between,
        num(a.ss_between, 1),
        num(a.ms_between, 1),
        num(a.f, 3),
        p_value(a.p)
    );
    let _ = writeln!(
        out,
        "<tr><td class=\"l\">error</td><td>{}</td><td>{}</td><td>{}</td><td></td><td></td></tr></table>",
        a.df_within,
        num(a.ss_within, 1),
        num(a.ms_within, 1)
    );
    out.push_str("<table><tr><th>rank</th><th class=\"l\">method</th><th>samples</th><th>LS mean (s)</th><th>LS mean %</th><th class=\"l\">group</th></tr>\n");
    for r in &t.ranked {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            r.rank,
            esc(&display_name(&r.name)),
            r.n,
            num(r.mean, 1),
            num(r.ls_mean_percent, 1),
            esc(&r.letters)
        );
    }
    out.push_str("</table>\n");
    let _ = writeln!(
        out,
        "<p>Critical value q({}; {}, {}) = {}.</p>",
        1.0 - t.alpha,
        a.groups,
        a.df_within,
        num(t.q_critical, 3)
    );
    out.push_str("<table><tr><th class=\"l\">pair</th><th>difference (s)</th><th>95% CI</th><th>q</th><th>p adj</th><th class=\"l\">significant</th></tr>\n");
    for p in &t.pairs {
        let _ = writeln!(
            out,
            "<tr><td class=\"l\">{} - {}</td><td>{}</td><td>[{}, {}]</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            esc(&display_name(&p.a)),
            esc(&display_name(&p.b)),
            num(p.diff, 1),
            num(p.ci_low, 1),
            num(p.ci_high, 1),
            num(p.q, 3),
            p_value(p.p_adj),
            if p.significant { "yes" } else { "no" }
        );
    }
    out.push_str("</table>\n");
}

fn trials_table(out: &mut String, summary: &Summary, pages: &TrialPages) {
    out.push_str("<table><tr><th class=\"l\">view</th><th class=\"l\">method</th><th>robots</th><th>trial</th><th class=\"l\">status</th><th>seed</th><th>sim s</th><th>wall s</th>\
<th>mean</th><th>std</th><th>max</th><th>intervals</th><th class=\"l\">never visited</th>\
<th>sent</th><th>dropped</th><th>delayed</th><th>duplicated</th>\
<th>started</th><th>exited ok</th><th>died</th><th class=\"l\">deaths</th>\
<th>negotiations</th><th>dup. alloc.</th><th>retransm.</th><th>self-alloc.</th><th>takeovers</th></tr>\n");
    for t in &summary.trials {
        let never: Vec<String> = t.targets_never_visited.iter().map(|v| v.to_string()).collect();
        let deaths: Vec<String> = t
            .processes
            .deaths
            .iter()
            .map(|d| {
                let at = d.sim_seconds.map_or(String::new(), |s| format!(" at {s:.1} s"));
                format!("{}: {}{}{}", d.name, d.how, at, if d.injected { " (injected)" } else { "" })
            })
            .collect();
        let died_class = if t.processes.died > 0 { " class=\"bad\"" } else { "" };
        let status = match &t.failure {
            Some(f) => format!("<td class=\"l bad\">{}: {}</td>", t.status.name(), esc(&f.line())),
            None => format!("<td class=\"l\">{}</td>", t.status.name()),
        };
        let mut view = Vec::new();
        if pages.replays.contains(&t.dir) {
            view.push(format!("<a href=\"{}/replay.html\">replay</a>", esc(&t.dir)));
        }
        if pages.maps.contains(&t.dir) {
            view.push(format!("<a href=\"{}/map.svg\">map</a>", esc(&t.dir)));
        }
        let _ = write!(out, "<tr><td class=\"l\">{}</td>", view.join(" "));
        let _ = writeln!(
            out,
            "<td class=\"l\">{}</td><td>{}</td><td>{}</td>{status}<td>{}</td><td>{}</td><td>{}</td>\
<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td>\
<td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
<td>{}</td><td>{}</td><td{}>{}</td><td class=\"l\">{}</td>\
<td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&display_name(&t.method)),
            t.agents,
            t.trial,
            t.seed,
            num(t.sim_seconds, 0),
            num(t.wall_seconds, 1),
            secs(t.waiting.mean),
            secs(t.waiting.std),
            secs(t.waiting.max),
            t.waiting.count,
            esc(&never.join(" ")),
            t.faults.sent,
            t.faults.dropped,
            t.faults.delayed,
            t.faults.duplicated,
            t.processes.started,
            t.processes.exited_ok,
            died_class,
            t.processes.died,
            esc(&deaths.join("; ")),
            opt(t.protocol.negotiations),
            opt(t.protocol.duplicate_allocations),
            opt(t.protocol.retransmissions),
            opt(t.protocol.self_allocations),
            opt(t.protocol.takeovers),
        );
    }
    out.push_str("</table>\n");
}

fn latency_table(out: &mut String, summary: &Summary) {
    let rows: Vec<(&crate::results::TrialSummary, &str, &crate::results::LatencyPercentiles)> = summary
        .trials
        .iter()
        .flat_map(|t| {
            let sim = t.latency.iter().map(move |l| (t, "simulated", l));
            sim.chain(t.wall_clock.latency.iter().map(move |l| (t, "wall", l)))
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    out.push_str("<h2>Latency per trial (microseconds)</h2>\n<table><tr><th class=\"l\">method</th><th>robots</th><th>trial</th><th class=\"l\">clock</th><th class=\"l\">metric</th><th>count</th><th>p50</th><th>p99</th><th>p99.9</th><th>max</th></tr>\n");
    for (t, clock, l) in rows {
        let _ = writeln!(
            out,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td class=\"l\">{clock}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&display_name(&t.method)),
            t.agents,
            t.trial,
            esc(&l.metric),
            l.count,
            num(l.p50_us, 0),
            num(l.p99_us, 0),
            num(l.p999_us, 0),
            num(l.max_us, 0)
        );
    }
    out.push_str("</table>\n");
}

/// Whether the run was interrupted and which trials have no results, at the top of the page.
fn status_banner(out: &mut String, summary: &Summary) {
    if summary.interrupted {
        let _ = writeln!(
            out,
            "<p class=\"bad\">Interrupted (Ctrl-C or SIGTERM): {} trial(s) had finished and are shown; not finished: {}.</p>",
            summary.trials.len(),
            esc(&summary.unfinished_trials.join(", "))
        );
    }
    let without: Vec<String> = summary
        .trials_without_results()
        .map(|t| {
            let why = t.failure.as_ref().map_or_else(String::new, |f| f.line());
            format!("<li><code>{}</code> {}: {}</li>", esc(&t.dir), t.status.name(), esc(&why))
        })
        .collect();
    if !without.is_empty() {
        let _ = writeln!(
            out,
            "<p class=\"bad\">Trials without results (a failed trial is never a result: its method shows \"failed\" and is left out of every statistic):</p><ul>{}</ul>",
            without.concat()
        );
    }
}

/// What was run: the scenario, the map, the team of each size, the faults and kills, and
/// whether the paper's columns are shown.
fn experiment(out: &mut String, summary: &Summary, teams: &[TeamResult], context: &RunContext) {
    out.push_str("<h2>Experiment</h2>\n<table>");
    let row = |out: &mut String, what: &str, value: String| {
        let _ = writeln!(out, "<tr><th class=\"l\">{what}</th><td class=\"l\">{value}</td></tr>");
    };
    row(
        out,
        "scenario",
        format!(
            "{} (<a href=\"{}\"><code>{}</code></a>, the exact files this run ran)",
            esc(&summary.scenario.name),
            esc(&summary.scenario.file),
            esc(&summary.scenario.file)
        ),
    );
    row(
        out,
        "map",
        esc(context.map.as_deref().unwrap_or("not recorded (no scenario copy in the run folder)")),
    );
    for agents in summary.team_sizes() {
        let team: Vec<String> = (0..agents as usize)
            .map(|i| {
                let robot = if context.robots.is_empty() {
                    "?".to_string()
                } else {
                    context.robots[i % context.robots.len()].clone()
                };
                format!("{i}: {robot}")
            })
            .collect();
        row(out, &esc(&team_label(agents)), esc(&team.join("; ")));
    }
    let methods: Vec<String> = teams
        .iter()
        .flat_map(|t| t.methods.iter().map(|m| display_name(&m.method)))
        .fold(Vec::new(), |mut v, m| {
            if !v.contains(&m) {
                v.push(m);
            }
            v
        });
    row(out, "methods", esc(&methods.join(", ")));
    let faults = if context.faults.is_empty() { "none".to_string() } else { esc(&context.faults.join("\n")) };
    row(out, "faults", format!("<pre>{faults}</pre>"));
    let events: Vec<String> =
        context.events.iter().map(|e| format!("{} at {:.0} s", e.label, e.time_s)).collect();
    if !events.is_empty() {
        row(out, "marked on time axes", esc(&events.join("; ")));
    }
    let paper = teams.iter().any(|t| t.paper.is_some());
    row(
        out,
        "paper's columns",
        if paper {
            "shown: this is the paper's virtual experiment (Cumberland, 30 min, no faults)".into()
        } else {
            "not shown: this is not the paper's experiment (the paper's Table 3 is Cumberland, 30 min, no faults)".into()
        },
    );
    out.push_str("</table>\n");
}

/// Per trial, each robot's visits (goals reached), distance driven, idle and stuck time.
fn robots_table(out: &mut String, summary: &Summary, visits: &RobotVisits) {
    out.push_str("<h2>Robots per trial</h2>\n<table><tr><th class=\"l\">trial</th><th>robot</th><th>visits</th><th>distance (m)</th><th>idle (s)</th><th>stuck (s)</th><th class=\"l\">gave up</th></tr>\n");
    for t in &summary.trials {
        for r in &t.robots {
            let _ = writeln!(
                out,
                "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
                esc(&format!("{} {} t{}", display_name(&t.method), team_label(t.agents), t.trial)),
                r.agent,
                visits.get(&(t.dir.clone(), r.agent)).copied().unwrap_or(0),
                num(r.distance_m, 1),
                num(r.idle_s, 1),
                num(r.stuck_s, 1),
                esc(r.gave_up.as_deref().unwrap_or(""))
            );
        }
    }
    out.push_str("</table>\n");
}

/// The whole page.
pub fn index_html(
    summary: &Summary,
    teams: &[TeamResult],
    context: &RunContext,
    visits: &RobotVisits,
    pages: &TrialPages,
) -> String {
    let mut out = String::new();
    let name = &summary.scenario.name;
    let _ = writeln!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>patrolbench: {}</title><style>{STYLE}</style></head><body>",
        esc(name)
    );
    let _ = writeln!(out, "<h1>patrolbench run: {}</h1>", esc(name));
    let _ = writeln!(
        out,
        "<p>Scenario <code>{}</code>, {} targets, {} s of simulated time per trial, clock {}. Produced by <code>{}</code> (patrolbench {}, results schema {}). Raw data: <a href=\"summary.json\">summary.json</a>, <a href=\"visits.csv\">visits.csv</a>, <a href=\"timeseries.csv\">timeseries.csv</a>.</p>",
        esc(&summary.scenario.file),
        summary.trials.first().map_or(0, |t| t.targets),
        num(summary.scenario.duration_seconds, 0),
        esc(&summary.scenario.clock),
        esc(&summary.created_by),
        esc(&summary.patrolbench_version),
        summary.schema_version
    );
    status_banner(&mut out, summary);
    experiment(&mut out, summary, teams, context);
    if let Some(r) = &summary.reference {
        let order: Vec<String> = r.tour.order.iter().map(|v| v.to_string()).collect();
        let _ = writeln!(
            out,
            "<p>Reference tour for the cyclic bound (nearest neighbour + 2-opt over shortest paths), {:.1} m: {}.</p>",
            r.tour.length_m,
            esc(&order.join(" "))
        );
    }
    for team in teams {
        let _ = writeln!(out, "<h2>{}</h2>", esc(&team_label(team.agents)));
        table3(&mut out, team);
        tukey_tables(&mut out, team);
        for (file, alt) in figure_names(team.agents) {
            let _ = writeln!(
                out,
                "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                esc(&file),
                esc(alt),
                esc(alt)
            );
        }
        if pages.team_maps.contains(&team.agents) {
            let alt = "waiting time per vertex (mean, max) and trajectories, methods side by side";
            let _ = writeln!(
                out,
                "<figure><img src=\"{}\" alt=\"{alt}\"><figcaption>{alt}; each trial's own map and replay are linked in the trials table</figcaption></figure>",
                esc(&super::pages::team_map_name(team.agents))
            );
        }
    }
    out.push_str("<h2>Trials: waiting time, faults, processes, protocol</h2>\n");
    trials_table(&mut out, summary, pages);
    robots_table(&mut out, summary, visits);
    latency_table(&mut out, summary);
    let _ = writeln!(
        out,
        "<p>Total wall-clock time {} s.</p>\n</body></html>",
        num(summary.wall_clock.wall_seconds, 1)
    );
    out
}
