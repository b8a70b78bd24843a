//! The checks a run must pass before its first process starts, in one pure function
//! ([`check`]) that `world --validate`, the world process and the `patrolbench` harness call:
//!
//! - plausible bounds: trial duration at most [`MAX_DURATION`], team sizes from 1 to the
//!   supported maximum (the caller's: the bus's), every robot's max velocity at most
//!   [`MAX_VELOCITY`] and max acceleration at most [`MAX_ACCELERATION`];
//! - the patrol graph is strongly connected along its listed arcs (else one unreachable pair
//!   is named);
//! - every start of every team size is free of walls at t = 0, walls closed at t = 0 included
//!   ([`crate::starts::plan`]).
//!
//! Loading a scenario ([`crate::spec`]) checks each file and field on its own; these are the
//! checks of the whole run. Every error names the file and field (and line), or the option.
//! Warnings (coincident vertices, robots moved off a shared start) do not stop the run.

use std::fmt;
use std::path::Path;

use crate::graph::PatrolGraph;
use crate::spec::{Scenario, ScenarioError, locate_field};
use crate::starts::{self, TeamStarts};
use crate::time::SimDuration;

/// Highest plausible max velocity of a robot (m/s): well above any indoor patrol robot; a
/// larger value is a unit mistake, and the physics step would tunnel through walls.
pub const MAX_VELOCITY: f64 = 10.0;
/// Highest plausible max acceleration of a robot (m/s²).
pub const MAX_ACCELERATION: f64 = 20.0;
/// Longest trial (sim time): a week. A longer one is a typo, and its run would not end.
pub const MAX_DURATION: SimDuration = SimDuration::from_secs(7 * 24 * 3600);

/// What a run asks of its scenario, and where each value came from (for messages): a label
/// starting with `--` is a command-line option; anything else a field of the scenario file
/// (`duration`, `experiment.duration`, `experiment.agents`...).
#[derive(Clone, Copy, Debug)]
pub struct RunPlan<'a> {
    pub teams: &'a [usize],
    pub teams_from: &'a str,
    /// Largest team the caller supports.
    pub max_team: usize,
    pub duration: SimDuration,
    pub duration_from: &'a str,
}

/// A run that passed: its starts (one per team size, in `teams` order) and its warnings
/// (each once).
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    pub starts: Vec<TeamStarts>,
    pub warnings: Vec<String>,
}

/// Why a run cannot start.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CheckError {
    /// A file's content: the scenario, or a file it names (graph, map...).
    File(ScenarioError),
    /// A command-line option's value.
    Option { option: String, message: String },
}

impl fmt::Display for CheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckError::File(e) => e.fmt(f),
            CheckError::Option { option, message } => write!(f, "{option}: {message}"),
        }
    }
}

impl std::error::Error for CheckError {}

/// Check everything a run of `s` under `plan` needs before it starts.
pub fn check(s: &Scenario, plan: &RunPlan) -> Result<Checked, CheckError> {
    check_duration(s, plan)?;
    check_teams(s, plan)?;
    check_robots(s)?;
    let mut warnings =
        check_graph(&s.graph, &s.graph_file).map_err(|e| CheckError::File(named_by_graph(s, e)))?;
    let mut all = Vec::with_capacity(plan.teams.len());
    for &team in plan.teams {
        let t = starts::plan(s, team).map_err(CheckError::File)?;
        for w in &t.warnings {
            let w = format!("team of {team}: {w}");
            if !warnings.contains(&w) {
                warnings.push(w);
            }
        }
        all.push(t);
    }
    Ok(Checked { starts: all, warnings })
}

/// The graph on its own: an error if it is not strongly connected, else its warnings.
pub fn check_graph(g: &PatrolGraph, file: &Path) -> Result<Vec<String>, ScenarioError> {
    if let Some((from, to)) = g.unreachable_pair() {
        let cut_off = if from == 0 { to } else { from };
        return Err(ScenarioError::at(
            file,
            g.vertices[cut_off as usize].line,
            format!(
                "the patrol graph is not strongly connected: vertex {to} cannot be reached from vertex {from} along the listed arcs"
            ),
        ));
    }
    Ok(g
        .coincident_pairs()
        .into_iter()
        .map(|(a, b)| {
            let p = g.vertices[a as usize].position_m;
            format!(
                "{}: vertices {a} and {b} are at the same position ({:.3}, {:.3}) m (accepted, as the patrolling simulator does: each is its own target)",
                file.display(),
                p[0],
                p[1]
            )
        })
        .collect())
}

fn named_by_graph(s: &Scenario, mut e: ScenarioError) -> ScenarioError {
    e.message = format!("{} (named by {} field 'graph')", e.message, s.file.display());
    e
}

/// An error about `from` (an option, or a field of the scenario file).
fn bad_value(s: &Scenario, from: &str, message: String) -> CheckError {
    if from.starts_with("--") {
        CheckError::Option { option: from.to_string(), message }
    } else {
        CheckError::File(ScenarioError {
            file: s.file.clone(),
            line: locate_field(&s.text, from),
            field: Some(from.to_string()),
            message,
        })
    }
}

fn check_duration(s: &Scenario, plan: &RunPlan) -> Result<(), CheckError> {
    if plan.duration > MAX_DURATION {
        return Err(bad_value(
            s,
            plan.duration_from,
            format!(
                "{:.0} s ({:.1} days) is longer than the longest plausible trial, 7 days ({} s)",
                plan.duration.as_secs_f64(),
                plan.duration.as_secs_f64() / 86_400.0,
                MAX_DURATION.as_secs_f64()
            ),
        ));
    }
    if plan.duration == SimDuration::ZERO {
        return Err(bad_value(s, plan.duration_from, "a trial must last longer than 0 s".into()));
    }
    Ok(())
}

fn check_teams(s: &Scenario, plan: &RunPlan) -> Result<(), CheckError> {
    if plan.teams.is_empty() {
        return Err(bad_value(s, plan.teams_from, "no team size given".into()));
    }
    for &team in plan.teams {
        if team == 0 || team > plan.max_team {
            return Err(bad_value(
                s,
                plan.teams_from,
                format!(
                    "a team of {team}: teams have 1 to {} robots (the most the bus carries)",
                    plan.max_team
                ),
            ));
        }
    }
    Ok(())
}

fn check_robots(s: &Scenario) -> Result<(), CheckError> {
    for (i, r) in s.robots.iter().enumerate() {
        let c = &r.capabilities;
        if c.max_velocity > MAX_VELOCITY {
            return Err(bad_value(
                s,
                &format!("robots[{i}].max_velocity"),
                format!("{} m/s is above the plausible bound of {MAX_VELOCITY} m/s", c.max_velocity),
            ));
        }
        if c.max_acceleration > MAX_ACCELERATION {
            return Err(bad_value(
                s,
                &format!("robots[{i}].max_acceleration"),
                format!(
                    "{} m/s² is above the plausible bound of {MAX_ACCELERATION} m/s²",
                    c.max_acceleration
                ),
            ));
        }
    }
    Ok(())
}
