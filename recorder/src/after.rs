//! What is added to a recording when its trial is over: the world's visits (`visits.csv`), each
//! agent's goal log and fault counters (`agent-<k>.json`, and `agent-<k>-restarted.json` of a
//! restarted one), vertex idleness computed from the visits, and the harness's kills and deaths.
//!
//! Why after the trial and not from the bus: the world's monitor decides visits inside the
//! world and writes them once; goals change a few times a minute but are sent in every velocity
//! command, whose queue (256 per subscriber) a non-gating reader could overrun. Their files are
//! complete by construction. These topics are written in time order, each after the live ones;
//! MCAP readers (Foxglove, Lichtblick, the `mcap` crate) order messages by log time through the
//! chunk indexes.

use std::path::Path;

use foxglove::messages::log::Level;
use scenario::SimTime;

use crate::convert;
use crate::{RecordSetup, Writer};

/// Vertex idleness is written every this many seconds of sim time.
pub const IDLENESS_PERIOD_S: f64 = 1.0;

/// What the harness knows of a trial's end.
#[derive(Clone, Debug, Default)]
pub struct TrialEnd {
    /// Sim time the trial reached (s).
    pub sim_seconds: f64,
    /// Scheduled kills: process, sim time (s), restart time (s).
    pub kills: Vec<(String, f64, Option<f64>)>,
    /// Deaths the harness recorded: process and its description.
    pub deaths: Vec<(String, String)>,
}

/// One row of `visits.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Visit {
    pub time_s: f64,
    pub robot: u32,
    pub target: u32,
    pub interval_s: Option<f64>,
    pub kind: String,
}

/// The rows of a `visits.csv` (header first; columns as docs/results-format.md lists them).
/// Malformed rows are skipped: the world wrote the file, and a recording is best effort past the
/// bus.
pub fn parse_visits(text: &str) -> Vec<Visit> {
    let mut lines = text.lines();
    let Some(header) = lines.next() else { return Vec::new() };
    let cols: Vec<&str> = header.split(',').collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let (Some(t), Some(r), Some(g), Some(i), Some(k)) =
        (col("time_s"), col("robot"), col("target"), col("interval_s"), col("kind"))
    else {
        return Vec::new();
    };
    lines
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            Some(Visit {
                time_s: f.get(t)?.parse().ok()?,
                robot: f.get(r)?.parse().ok()?,
                target: f.get(g)?.parse().ok()?,
                interval_s: f.get(i).and_then(|s| s.parse().ok()),
                kind: f.get(k)?.to_string(),
            })
        })
        .collect()
}

/// The idleness scale of a trial: its longest waiting time (at least one period).
fn idleness_scale(visits: &[Visit]) -> f64 {
    visits.iter().filter_map(|v| v.interval_s).fold(IDLENESS_PERIOD_S, f64::max)
}

/// Add the after-the-trial topics to `w`.
pub(crate) fn add(w: &mut Writer, setup: &RecordSetup, end: &TrialEnd) {
    let dir = &setup.dir;
    let visits =
        std::fs::read_to_string(dir.join("visits.csv")).map(|t| parse_visits(&t)).unwrap_or_default();
    for v in &visits {
        let t = SimTime::from_secs_f64(v.time_s);
        let waited = v.interval_s.map_or("first visit".to_string(), |i| format!("waited {i:.1} s"));
        let text = format!("robot {} visits target {} ({}, {waited})", v.robot, v.target, v.kind);
        w.visits
            .log(&convert::log(t, Level::Info, &format!("robot-{}", v.robot), text), convert::log_time(t));
    }
    add_idleness(w, setup, &visits, end.sim_seconds);
    let mut goals = Vec::new();
    let mut faults = serde_json::Map::new();
    for k in 0..setup.team {
        for name in [format!("agent-{k}.json"), format!("agent-{k}-restarted.json")] {
            add_agent_report(&dir.join(name), k, &mut goals, &mut faults);
        }
    }
    goals.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for (at, k, goal) in goals {
        let t = SimTime::from_secs_f64(at);
        let text = match goal {
            Some(g) => format!("agent {k} drives to vertex {g}"),
            None => format!("agent {k} holds no goal"),
        };
        w.goals.log(&convert::log(t, Level::Info, &format!("agent-{k}"), text), convert::log_time(t));
    }
    add_events(w, end, &faults);
}

/// Goal changes `(time s, agent, goal)` and summed fault counters of one agent report.
fn add_agent_report(
    path: &Path,
    k: usize,
    goals: &mut Vec<(f64, usize, Option<u32>)>,
    faults: &mut serde_json::Map<String, serde_json::Value>,
) {
    let Ok(text) = std::fs::read_to_string(path) else { return };
    let Ok(report) = serde_json::from_str::<serde_json::Value>(&text) else { return };
    for g in report["goals"].as_array().into_iter().flatten() {
        if let Some(at) = g["at_s"].as_f64() {
            goals.push((at, k, g["goal"].as_u64().map(|v| v as u32)));
        }
    }
    for (key, value) in report["faults"].as_object().into_iter().flatten() {
        if let Some(n) = value.as_u64() {
            let sum = faults.get(key).and_then(|v| v.as_u64()).unwrap_or(0) + n;
            faults.insert(key.clone(), sum.into());
        }
    }
}

/// Vertex idleness every [`IDLENESS_PERIOD_S`] from 0 to the end, from the visits.
fn add_idleness(w: &mut Writer, setup: &RecordSetup, visits: &[Visit], end_s: f64) {
    let graph = &setup.scenario.graph;
    let scale = idleness_scale(visits);
    let mut last = vec![0.0; graph.vertices.len()];
    let mut next = 0;
    let steps = (end_s / IDLENESS_PERIOD_S).floor().max(0.0) as u64;
    for step in 0..=steps {
        let now = step as f64 * IDLENESS_PERIOD_S;
        while let Some(v) = visits.get(next).filter(|v| v.time_s <= now) {
            if let Some(slot) = last.get_mut(v.target as usize) {
                *slot = v.time_s;
            }
            next += 1;
        }
        let t = SimTime::from_secs_f64(now);
        w.idleness.log(&convert::idleness_scene(graph, t, &last, scale), convert::log_time(t));
    }
}

/// Kills at their sim times; deaths and the summed fault counters at the end.
fn add_events(w: &mut Writer, end: &TrialEnd, faults: &serde_json::Map<String, serde_json::Value>) {
    let mut timed: Vec<(f64, Level, String, String)> = Vec::new();
    for (process, at, restart) in &end.kills {
        timed.push((*at, Level::Warning, "harness".into(), format!("fault: {process} is killed (SIGKILL)")));
        if let Some(r) = restart {
            timed.push((*r, Level::Info, "harness".into(), format!("{process} is restarted")));
        }
    }
    let at_end = end.sim_seconds;
    for (process, description) in &end.deaths {
        timed.push((at_end, Level::Error, process.clone(), format!("death: {description}")));
    }
    // "sent" counts every message, faulted or not: only the faults themselves are events.
    let counts: Vec<String> = faults
        .iter()
        .filter(|(k, v)| k.as_str() != "sent" && v.as_u64().is_some_and(|n| n > 0))
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    if !counts.is_empty() {
        let text = format!("injected faults over the trial: {}", counts.join(", "));
        timed.push((at_end, Level::Info, "agents".into(), text));
    }
    timed.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (at, level, name, text) in timed {
        let t = SimTime::from_secs_f64(at);
        w.events.log(&convert::log(t, level, &name, text), convert::log_time(t));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "method,agents,trial,seed,time_s,robot,target,interval_s,interferences,kind\n\
        saude,2,1,7,0,0,3,,0,start\n\
        saude,2,1,7,12.5,1,4,,0,goal\n\
        saude,2,1,7,40.25,0,3,40.25,1,goal\n";

    #[test]
    fn visits_are_read_by_column_name() {
        let v = parse_visits(CSV);
        assert_eq!(v.len(), 3);
        assert_eq!(
            v[2],
            Visit { time_s: 40.25, robot: 0, target: 3, interval_s: Some(40.25), kind: "goal".into() }
        );
        assert_eq!(v[0].interval_s, None);
        assert_eq!(idleness_scale(&v), 40.25);
        assert!(parse_visits("nonsense\n1,2").is_empty());
    }
}
