//! The paper's virtual experiment (Table 1/Table 3) in the in-process simulation: 2, 4 and 6
//! Table 2 robots on Cumberland, each method, pooled over trials, walls "moved" every 10 minutes
//! by the simulation's dynamics stand-in.

use std::fmt::Write;

use scenario::time::SimDuration;

use crate::graph::CsrGraph;
use crate::method::Method;
use crate::monitor::Summary;
use crate::sim::{self, Dynamics, SimConfig, SimError};

/// One cell group of Table 3: a method with a team size.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub robots: usize,
    pub method: Method,
    /// Waiting times pooled over the trials (`None`: no target was visited twice).
    pub waiting: Option<Summary>,
    /// Targets some trial never visited (union, sorted).
    pub never_visited: Vec<u32>,
    pub visits: usize,
}

/// Run the virtual experiment for `teams` (each 2, 4 or 6) and `methods`.
pub fn paper_virtual(
    graph: &CsrGraph,
    teams: &[usize],
    methods: &[Method],
    trials: u64,
    duration: SimDuration,
    seed: u64,
) -> Result<Vec<Cell>, SimError> {
    let mut cells = Vec::new();
    for &n in teams {
        let team = sim::paper_virtual_team(graph, n).ok_or(SimError::UnsupportedTeam(n))?;
        for &method in methods {
            let mut intervals = Vec::new();
            let mut never = Vec::new();
            let mut visits = 0;
            for trial in 0..trials {
                let mut cfg = SimConfig::new(method, team.clone(), seed.wrapping_add(trial));
                cfg.duration = duration;
                cfg.dynamics = Some(Dynamics { period: SimDuration::from_secs(600), edges: 4, factor: 3.0 });
                let r = sim::run(graph, &cfg)?;
                intervals.extend_from_slice(r.monitor.intervals());
                never.extend(r.monitor.never_visited());
                visits += r.monitor.visits().len();
            }
            never.sort_unstable();
            never.dedup();
            cells.push(Cell {
                robots: n,
                method,
                waiting: Summary::of(&intervals),
                never_visited: never,
                visits,
            });
        }
    }
    Ok(cells)
}

/// Format cells as the paper's Table 3 (rows Mean / std dev / Max per team, a column per method).
pub fn format_table3(cells: &[Cell]) -> String {
    let mut methods: Vec<Method> = Vec::new();
    let mut teams: Vec<usize> = Vec::new();
    for c in cells {
        if !methods.contains(&c.method) {
            methods.push(c.method);
        }
        if !teams.contains(&c.robots) {
            teams.push(c.robots);
        }
    }
    let mut s = String::new();
    let _ = write!(s, "{:<12}", "");
    for m in &methods {
        let _ = write!(s, "{:>10}", m.name().to_uppercase());
    }
    s.push('\n');
    for n in teams {
        let _ = writeln!(s, "{n} virtual robots");
        let row = |s: &mut String, label: &str, f: &dyn Fn(&Cell) -> String| {
            let _ = write!(s, "{label:<12}");
            for m in &methods {
                let v = cells.iter().find(|c| c.robots == n && c.method == *m).map_or("-".to_string(), f);
                let _ = write!(s, "{v:>10}");
            }
            s.push('\n');
        };
        row(&mut s, "Mean", &|c| c.waiting.map_or("-".into(), |w| format!("{:.1}", w.mean)));
        row(&mut s, "std dev", &|c| c.waiting.map_or("-".into(), |w| format!("{:.1}", w.std)));
        row(&mut s, "Max", &|c| c.waiting.map_or("-".into(), |w| format!("{:.1}", w.max)));
        row(&mut s, "unvisited", &|c| c.never_visited.len().to_string());
    }
    s
}
