//! Paper-style reports of a run: [`build_report`] reads a run folder's `summary.json`,
//! `visits.csv` and `timeseries.csv` and writes `figures/*.svg` and `index.html` ([`build`] does
//! the same with a summary already in hand), and from each trial's recording its map figure and
//! replay page ([`pages`]); [`table3_text`] is the Table-3-shaped table for the
//! terminal. Errors are [`ResultsError`]s: each names the file it concerns.

pub mod analysis;
pub mod context;
pub mod figures;
pub mod html;
pub mod map;
pub mod pages;
pub mod replay;
pub mod table;

pub use analysis::{TeamResult, analyse};
pub use table::table3_text;

use crate::results::{self, ResultsError, RunData, Summary, csv};
use std::path::{Path, PathBuf};

/// A figure drawer.
type Draw = fn(&TeamResult) -> Result<String, figures::FigureError>;

/// What [`build_report`] wrote.
#[derive(Debug, Clone)]
pub struct Report {
    pub summary: Summary,
    pub index: PathBuf,
    pub figures: Vec<PathBuf>,
    pub teams: Vec<TeamResult>,
}

fn write(path: &Path, text: &str) -> Result<(), ResultsError> {
    std::fs::write(path, text).map_err(|e| ResultsError::io(path, &e))
}

/// Rebuilds `figures/*.svg` and `index.html` in `run_dir` from its raw files.
pub fn build_report(run_dir: &Path) -> Result<Report, ResultsError> {
    let run = results::read_run(run_dir)?;
    write_report(run)
}

/// Writes `figures/*.svg` and `index.html` for `summary` (as just returned by
/// [`results::write_run`]), reading the run-level CSVs of `run_dir`.
pub fn build(run_dir: &Path, summary: &Summary) -> Result<Report, ResultsError> {
    if !run_dir.is_dir() {
        return Err(ResultsError::MissingFolder(run_dir.to_path_buf()));
    }
    write_report(RunData {
        dir: run_dir.to_path_buf(),
        summary: summary.clone(),
        visits: csv::read_run_visits(&run_dir.join("visits.csv"))?,
        windows: csv::read_run_timeseries(&run_dir.join("timeseries.csv"))?,
    })
}

fn write_report(run: RunData) -> Result<Report, ResultsError> {
    let context = context::run_context(&run.dir, &run.summary);
    let mut teams = analyse(&run);
    for team in &mut teams {
        team.events.clone_from(&context.events);
    }
    let fig_dir = run.dir.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| ResultsError::io(&fig_dir, &e))?;
    let mut written = Vec::new();
    for team in &teams {
        let draw: [Draw; 4] = [figures::bar_chart, figures::histogram, figures::scatter, figures::cd_diagram];
        for ((file, _), draw) in html::figure_names(team.agents).iter().zip(draw) {
            let path = run.dir.join(file);
            let svg =
                draw(team).map_err(|e| ResultsError::Io { path: path.clone(), message: e.to_string() })?;
            write(&path, &svg)?;
            written.push(path);
        }
    }
    let scenario = scenario::spec::load(&run.dir.join(&run.summary.scenario.file)).ok();
    let pages = pages::write_pages(&run, scenario.as_ref(), &teams)?;
    written.extend(pages.files.iter().cloned());
    let index = run.dir.join("index.html");
    write(&index, &html::index_html(&run.summary, &teams, &context, &robot_visits(&run), &pages))?;
    Ok(Report { summary: run.summary, index, figures: written, teams })
}

/// Visits per (trial folder, agent), the start positions left out.
pub type RobotVisits = std::collections::BTreeMap<(String, u32), u64>;

fn robot_visits(run: &RunData) -> RobotVisits {
    let mut out = RobotVisits::new();
    for (k, v) in run.visits.iter().filter(|(_, v)| v.kind != scenario::visit::VisitKind::Start) {
        let dir = results::trial_dir(&k.method, k.agents, k.trial);
        *out.entry((dir, v.robot)).or_default() += 1;
    }
    out
}
