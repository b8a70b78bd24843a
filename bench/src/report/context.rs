//! What a run folder says about the experiment beyond its results, for the report: the
//! scenario it ran (map, team, walls), its faults (`faults.toml`) and injected kills, as text
//! for `index.html` and as events to mark on every time axis. Read from the folder's own copy
//! of the scenario (`summary.json`'s `scenario.file`); a folder without one still reports, with
//! what `summary.json` holds.

use crate::results::Summary;
use scenario::faults::{DurationSpec, FaultConfig};
use std::path::Path;

/// A moment of a trial worth marking on a time axis.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeEvent {
    /// Sim time, s.
    pub time_s: f64,
    pub kind: EventKind,
    /// e.g. "wall north-room-door", "kill agent-1", "partition 0,1".
    pub label: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    Wall,
    Kill,
    /// A partition starts (its end is a second event).
    Partition,
}

/// The experiment as the report states it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunContext {
    /// "Cumberland floor plan: 1060 x 640 cells of 0.05 m (53.0 x 32.0 m), 40 targets".
    pub map: Option<String>,
    /// Robot i of a team: "robot_0 (laser, 0.5 m/s)".
    pub robots: Vec<String>,
    /// One line per fault rule and kill; empty: none.
    pub faults: Vec<String>,
    /// Every event, by time.
    pub events: Vec<TimeEvent>,
}

fn seconds(d: &DurationSpec) -> Option<f64> {
    match d {
        DurationSpec::Seconds(s) => Some(*s),
        DurationSpec::Text(t) => scenario::time::parse_duration(t).ok().map(|d| d.as_secs_f64()),
    }
}

/// Reads the run folder's scenario copy and `faults.toml`, and the kills of `summary.json`.
pub fn run_context(run_dir: &Path, summary: &Summary) -> RunContext {
    let mut c = RunContext::default();
    if let Ok(s) = scenario::spec::load(&run_dir.join(&summary.scenario.file)) {
        let m = &s.map;
        c.map = Some(format!(
            "{}: {} x {} cells of {} m ({:.1} x {:.1} m), {} targets",
            m.yaml_file.file_name().map_or_else(String::new, |f| f.to_string_lossy().into_owned()),
            m.width,
            m.height,
            m.resolution,
            m.width as f64 * m.resolution,
            m.height as f64 * m.resolution,
            s.graph.vertices.len()
        ));
        c.robots = s
            .robots
            .iter()
            .map(|r| {
                let sensor = format!("{:?}", r.sensor).to_lowercase();
                format!("{} ({sensor}, {} m/s)", r.name, r.capabilities.max_velocity)
            })
            .collect();
        for w in &s.walls {
            for t in &w.toggle_at {
                c.events.push(TimeEvent {
                    time_s: t.as_secs_f64(),
                    kind: EventKind::Wall,
                    label: format!("wall {}", w.name),
                });
            }
        }
    }
    faults_of(run_dir, &mut c);
    kills_of(summary, &mut c);
    c.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s).then(a.label.cmp(&b.label)));
    c
}

/// The rules of `faults.toml` (the run's effective fault model) as lines and partition events.
fn faults_of(run_dir: &Path, c: &mut RunContext) {
    #[derive(serde::Deserialize)]
    struct FaultsFile {
        faults: FaultConfig,
    }
    let Ok(text) = std::fs::read_to_string(run_dir.join("faults.toml")) else { return };
    let Ok(file) = toml::from_str::<FaultsFile>(&text) else {
        c.faults.push("faults.toml: unreadable (see the file)".into());
        return;
    };
    for rule in &file.faults.rules {
        c.faults.push(fault_line(rule));
        for p in &rule.partitions {
            let agents = p.agents.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(",");
            for (at, what) in [(&p.from, "partition"), (&p.until, "partition ends")] {
                if let Some(t) = seconds(at) {
                    c.events.push(TimeEvent {
                        time_s: t,
                        kind: EventKind::Partition,
                        label: format!("{what} {agents}"),
                    });
                }
            }
        }
    }
}

/// Injected deaths with a time, once each (every trial of a run has the same kills).
fn kills_of(summary: &Summary, c: &mut RunContext) {
    for t in &summary.trials {
        for d in t.processes.deaths.iter().filter(|d| d.injected) {
            let Some(time_s) = d.sim_seconds else { continue };
            let label = format!("kill {}", d.name);
            if !c.events.iter().any(|e| e.label == label && e.time_s == time_s) {
                c.events.push(TimeEvent { time_s, kind: EventKind::Kill, label: label.clone() });
                c.faults.push(format!("{label} at {time_s:.0} s (SIGKILL)"));
            }
        }
    }
}

/// One rule in a line: whom it concerns and what it does, zero effects left out, e.g.
/// "kinds ack: loss {"bernoulli":{"p":0.5}}" or "partitions: agents 0 cut off 100-130 s".
fn fault_line(rule: &scenario::faults::FaultRule) -> String {
    let list = |v: &[u32]| v.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(",");
    let mut who = Vec::new();
    if let Some(k) = &rule.kinds {
        who.push(format!("kinds {}", k.join(",")));
    }
    if let Some(s) = &rule.senders {
        who.push(format!("senders {}", list(s)));
    }
    if let Some(r) = &rule.receivers {
        who.push(format!("receivers {}", list(r)));
    }
    let mut what = Vec::new();
    if let Some(l) = &rule.loss {
        what.push(format!("loss {}", serde_json::to_string(l).unwrap_or_default()));
    }
    if let Some(l) = &rule.latency {
        what.push(format!("latency {}", serde_json::to_string(l).unwrap_or_default()));
    }
    if rule.duplicate > 0.0 {
        what.push(format!("duplicate {}", rule.duplicate));
    }
    if rule.reorder > 0.0 {
        what.push(format!("reorder {}", rule.reorder));
    }
    for p in &rule.partitions {
        let at = |d: &DurationSpec| seconds(d).map_or("?".to_string(), |s| format!("{s}"));
        what.push(format!(
            "partition: agents {} cut off {}-{} s",
            list(&p.agents),
            at(&p.from),
            at(&p.until)
        ));
    }
    let who = if who.is_empty() { "every message".to_string() } else { who.join(", ") };
    format!("{who}: {}", what.join(", "))
}
