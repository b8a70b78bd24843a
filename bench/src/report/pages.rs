//! What the report writes per trial from its recording: `trials/<trial>/map.svg` and the replay
//! page (`replay.html`, `replay-data.js`), and per team size `figures/map-<N>r.svg` (every
//! method side by side, its first trial's trajectories, waiting times of all its trials).
//! A trial without a recording (`--record off`) gets a map without trajectories and no replay.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::analysis::{TeamResult, display_name};
use super::figures::method_colour;
use super::map::{self, Floor, Panel};
use super::replay;
use crate::results::{ResultsError, RunData, TrialKey};
use plotters::prelude::BLACK;

/// What was written for the index page.
#[derive(Clone, Debug, Default)]
pub struct TrialPages {
    /// Trial folders (`trials/<trial>`) with a `map.svg`.
    pub maps: Vec<String>,
    /// Trial folders with a replay page.
    pub replays: Vec<String>,
    /// Team sizes with a `figures/map-<N>r.svg`.
    pub team_maps: Vec<u32>,
    pub files: Vec<PathBuf>,
}

/// The team map figure's file name (relative to the run folder).
pub fn team_map_name(agents: u32) -> String {
    format!("figures/map-{agents}r.svg")
}

fn write(path: &Path, text: &str) -> Result<(), ResultsError> {
    std::fs::write(path, text).map_err(|e| ResultsError::io(path, &e))
}

fn figure_error(path: &Path, e: super::figures::FigureError) -> ResultsError {
    ResultsError::Io { path: path.to_path_buf(), message: e.to_string() }
}

/// Every trial's map and replay, and every team's map figure. Needs the run folder's scenario
/// copy (`None`: nothing is written).
pub fn write_pages(
    run: &RunData,
    sc: Option<&scenario::spec::Scenario>,
    teams: &[TeamResult],
) -> Result<TrialPages, ResultsError> {
    let mut out = TrialPages::default();
    let Some(sc) = sc else { return Ok(out) };
    let n = sc.graph.vertices.len();
    let mut intervals: BTreeMap<String, Vec<(u32, f64)>> = BTreeMap::new();
    for (k, v) in &run.visits {
        if let Some(i) = v.interval {
            intervals.entry(dir_of(k)).or_default().push((v.target, i.as_secs_f64()));
        }
    }
    let trial_floor = Floor::new(&sc.map, &sc.graph, map::panel_width(2));
    let mut tracks: BTreeMap<String, Vec<Vec<[f64; 2]>>> = BTreeMap::new();
    for t in &run.summary.trials {
        let dir = run.dir.join(&t.dir);
        if !dir.is_dir() {
            continue;
        }
        let rec = match recorder::read::read(&dir.join(recorder::FILE)) {
            Ok(r) => Some(r),
            Err(_) if !dir.join(recorder::FILE).exists() => None,
            Err(e) => {
                eprintln!("patrolbench: warning: {e}: no trajectories or replay for {}", t.dir);
                None
            }
        };
        let track: Vec<Vec<[f64; 2]>> = rec.as_ref().map_or_else(Vec::new, |r| {
            r.poses.iter().map(|p| map::thin_track(p.iter().map(|q| [q[0], q[1]]))).collect()
        });
        let (mean, max) = map::vertex_waiting(n, intervals.get(&t.dir).into_iter().flatten().copied());
        let scale = max.iter().flatten().copied().fold(0.0, f64::max);
        let name = format!("{} {} robots, trial {}", display_name(&t.method), t.agents, t.trial);
        let panels = [
            Panel {
                title: "mean waiting time per vertex".into(),
                colour: BLACK,
                values: mean,
                tracks: &track,
            },
            Panel { title: "max waiting time per vertex".into(), colour: BLACK, values: max, tracks: &track },
        ];
        let path = dir.join("map.svg");
        let svg = map::map_figure(&trial_floor, &name, &panels, 2, scale, t.agents as usize)
            .map_err(|e| figure_error(&path, e))?;
        write(&path, &svg)?;
        out.maps.push(t.dir.clone());
        out.files.push(path);
        if let Some(rec) = &rec {
            write(&dir.join(replay::DATA), &replay::data_js(&name, sc, rec, t.sim_seconds))?;
            write(&dir.join(replay::PAGE), &replay::page_html(&name))?;
            out.replays.push(t.dir.clone());
        }
        tracks.insert(t.dir.clone(), track);
    }
    for team in teams {
        team_map(run, sc, team, &intervals, &tracks, &mut out)?;
    }
    Ok(out)
}

fn dir_of(k: &TrialKey) -> String {
    crate::results::trial_dir(&k.method, k.agents, k.trial)
}

/// One column per method: waiting times of all its trials pooled, its first trial's tracks.
fn team_map(
    run: &RunData,
    sc: &scenario::spec::Scenario,
    team: &TeamResult,
    intervals: &BTreeMap<String, Vec<(u32, f64)>>,
    tracks: &BTreeMap<String, Vec<Vec<[f64; 2]>>>,
    out: &mut TrialPages,
) -> Result<(), ResultsError> {
    let n = sc.graph.vertices.len();
    let columns = team.methods.len().max(1);
    let empty = Vec::new();
    let mut means = Vec::new();
    let mut maxes = Vec::new();
    for m in &team.methods {
        let dirs: Vec<&str> = run
            .summary
            .trials
            .iter()
            .filter(|t| t.agents == team.agents && t.method == m.method)
            .map(|t| t.dir.as_str())
            .collect();
        let all = dirs.iter().flat_map(|d| intervals.get(*d).into_iter().flatten().copied());
        let (mean, max) = map::vertex_waiting(n, all);
        let first = dirs.first().and_then(|d| tracks.get(*d)).unwrap_or(&empty);
        let label = if m.status.is_ok() {
            display_name(&m.method)
        } else {
            format!("{}: {}", display_name(&m.method), m.status.label())
        };
        means.push((format!("{label}: mean"), method_colour(&m.method), mean, first));
        maxes.push((format!("{label}: max"), method_colour(&m.method), max, first));
    }
    let scale = maxes.iter().flat_map(|(_, _, v, _)| v.iter().flatten().copied()).fold(0.0, f64::max);
    let panels: Vec<Panel> = means
        .into_iter()
        .chain(maxes)
        .map(|(title, colour, values, tracks)| Panel { title, colour, values, tracks })
        .collect();
    let floor = Floor::new(&sc.map, &sc.graph, map::panel_width(columns));
    let title = format!("Waiting time per vertex and trajectories (trial 1), {} robots", team.agents);
    let path = run.dir.join(team_map_name(team.agents));
    let svg = map::map_figure(&floor, &title, &panels, columns, scale, team.agents as usize)
        .map_err(|e| figure_error(&path, e))?;
    write(&path, &svg)?;
    out.team_maps.push(team.agents);
    out.files.push(path);
    Ok(())
}
