//! Reading and validating the CSV files of a run: the world's per-trial `visits.csv` and
//! `timeseries.csv`, and the run-level files the harness writes from them (the same columns
//! behind `method,agents,trial,seed`). Plain comma-separated values without quoting: every field
//! is a number or a bare identifier. Every error names the file and the 1-based line.

use super::error::ResultsError;
use scenario::time::{SimDuration, SimTime};
pub use scenario::visit::Visit;
use scenario::visit::VisitKind;
use std::path::Path;
use std::str::FromStr;

/// Header of a trial's `visits.csv` (`kind`: `start`, `goal` or `passed`, see the world's monitor).
pub const TRIAL_VISITS_HEADER: &str = "time_s,robot,target,interval_s,interferences,kind";
/// Header of a trial's `timeseries.csv`.
pub const TRIAL_TIMESERIES_HEADER: &str = "time_s,window_intervals,window_min_s,window_mean_s,window_std_s,window_max_s,idleness_mean_s,idleness_max_s,total_visits,interferences";
/// Columns the run-level files put in front of the per-trial columns.
pub const RUN_PREFIX_HEADER: &str = "method,agents,trial,seed";

/// One 180-second window of the time series.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    pub time_s: f64,
    pub window_intervals: u64,
    /// None when the window holds no interval.
    pub window_min_s: Option<f64>,
    pub window_mean_s: Option<f64>,
    pub window_std_s: Option<f64>,
    pub window_max_s: Option<f64>,
    pub idleness_mean_s: Option<f64>,
    pub idleness_max_s: Option<f64>,
    pub total_visits: u64,
    pub interferences: u64,
}

/// Which trial a run-level row belongs to.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct TrialKey {
    pub method: String,
    pub agents: u32,
    pub trial: u32,
    pub seed: u64,
}

/// A parsed line with its original text (kept so merged files copy rows byte for byte).
#[derive(Clone, Debug, PartialEq)]
pub struct Row<T> {
    pub line: String,
    pub value: T,
}

/// The fields of one line, with what is needed to report an error at `file:line`.
struct Fields<'a> {
    path: &'a Path,
    line_no: usize,
    names: Vec<&'a str>,
    fields: Vec<&'a str>,
    next: usize,
}

impl<'a> Fields<'a> {
    fn err(&self, msg: String) -> ResultsError {
        ResultsError::Csv { path: self.path.to_path_buf(), line: self.line_no, message: msg }
    }

    fn raw(&mut self) -> (&'a str, &'a str) {
        let i = self.next;
        self.next += 1;
        (self.names[i], self.fields[i].trim())
    }

    fn parse<T: FromStr>(&mut self) -> Result<T, ResultsError> {
        let (name, text) = self.raw();
        text.parse::<T>().map_err(|_| self.err(format!("column {name}: cannot read {text:?} as a number")))
    }

    /// A float that may be empty (or `nan`) to mean "no value".
    fn opt_f64(&mut self) -> Result<Option<f64>, ResultsError> {
        let (name, text) = self.raw();
        if text.is_empty() || text.eq_ignore_ascii_case("nan") {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(self.err(format!("column {name}: cannot read {text:?} as a number"))),
        }
    }

    fn finite(&mut self) -> Result<f64, ResultsError> {
        let (name, text) = self.raw();
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.err(format!("column {name}: cannot read {text:?} as a number"))),
        }
    }

    /// Non-negative decimal seconds, as whole microseconds (the simulation's clock unit).
    fn micros(&mut self) -> Result<u64, ResultsError> {
        let (name, text) = self.raw();
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => Ok((v * 1e6).round() as u64),
            Ok(v) if v < 0.0 => {
                Err(self.err(format!("column {name}: a time cannot be negative, found {text:?}")))
            }
            _ => Err(self.err(format!("column {name}: cannot read {text:?} as a number"))),
        }
    }

    /// [`Fields::micros`] that may be empty to mean "no value".
    fn opt_micros(&mut self) -> Result<Option<u64>, ResultsError> {
        if self.fields[self.next].trim().is_empty() {
            self.next += 1;
            return Ok(None);
        }
        self.micros().map(Some)
    }

    fn kind(&mut self) -> Result<VisitKind, ResultsError> {
        let (name, text) = self.raw();
        VisitKind::from_name(text)
            .ok_or_else(|| self.err(format!("column {name}: expected start, goal or passed, found {text:?}")))
    }

    fn text(&mut self) -> Result<String, ResultsError> {
        let (name, text) = self.raw();
        if text.is_empty() {
            return Err(self.err(format!("column {name} is empty")));
        }
        Ok(text.to_string())
    }
}

/// Reads `path`, checks its header is `header` and parses each non-empty data line with `row`.
fn read_rows<T>(
    path: &Path,
    header: &str,
    mut row: impl FnMut(&mut Fields) -> Result<T, ResultsError>,
) -> Result<Vec<Row<T>>, ResultsError> {
    let text = std::fs::read_to_string(path).map_err(|e| ResultsError::io(path, &e))?;
    parse_rows(&text, path, header, &mut row)
}

fn parse_rows<T>(
    text: &str,
    path: &Path,
    header: &str,
    row: &mut impl FnMut(&mut Fields) -> Result<T, ResultsError>,
) -> Result<Vec<Row<T>>, ResultsError> {
    let mut lines = text.lines();
    let first = lines.next().unwrap_or("").trim_end_matches('\r');
    if first.trim() != header {
        return Err(ResultsError::Csv {
            path: path.to_path_buf(),
            line: 1,
            message: format!("expected the header {header:?}, found {first:?}"),
        });
    }
    let names: Vec<&str> = header.split(',').collect();
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let mut f = Fields { path, line_no: i + 2, names: names.clone(), fields, next: 0 };
        if f.fields.len() != names.len() {
            return Err(f.err(format!("expected {} fields, found {}", names.len(), f.fields.len())));
        }
        let value = row(&mut f)?;
        out.push(Row { line: line.to_string(), value });
    }
    Ok(out)
}

fn visit(f: &mut Fields) -> Result<Visit, ResultsError> {
    Ok(Visit {
        time: SimTime(f.micros()?),
        robot: f.parse()?,
        target: f.parse()?,
        interval: f.opt_micros()?.map(SimDuration),
        interferences: f.parse()?,
        kind: f.kind()?,
    })
}

/// Whole microseconds as seconds: the very value parsing the CSV's decimal text gives (both are
/// the double nearest micros / 10^6), so statistics of a read-back visit match the file's.
pub fn seconds(micros: u64) -> f64 {
    micros as f64 / 1e6
}

fn window(f: &mut Fields) -> Result<Window, ResultsError> {
    Ok(Window {
        time_s: f.finite()?,
        window_intervals: f.parse()?,
        window_min_s: f.opt_f64()?,
        window_mean_s: f.opt_f64()?,
        window_std_s: f.opt_f64()?,
        window_max_s: f.opt_f64()?,
        idleness_mean_s: f.opt_f64()?,
        idleness_max_s: f.opt_f64()?,
        total_visits: f.parse()?,
        interferences: f.parse()?,
    })
}

fn key(f: &mut Fields) -> Result<TrialKey, ResultsError> {
    Ok(TrialKey { method: f.text()?, agents: f.parse()?, trial: f.parse()?, seed: f.parse()? })
}

/// A trial's `visits.csv` as the world writes it.
pub fn read_trial_visits(path: &Path) -> Result<Vec<Row<Visit>>, ResultsError> {
    read_rows(path, TRIAL_VISITS_HEADER, visit)
}

/// A trial's `timeseries.csv` as the world writes it.
pub fn read_trial_timeseries(path: &Path) -> Result<Vec<Row<Window>>, ResultsError> {
    read_rows(path, TRIAL_TIMESERIES_HEADER, window)
}

/// The run-level `visits.csv`.
pub fn read_run_visits(path: &Path) -> Result<Vec<(TrialKey, Visit)>, ResultsError> {
    let header = format!("{RUN_PREFIX_HEADER},{TRIAL_VISITS_HEADER}");
    let rows = read_rows(path, &header, |f| Ok((key(f)?, visit(f)?)))?;
    Ok(rows.into_iter().map(|r| r.value).collect())
}

/// The run-level `timeseries.csv`.
pub fn read_run_timeseries(path: &Path) -> Result<Vec<(TrialKey, Window)>, ResultsError> {
    let header = format!("{RUN_PREFIX_HEADER},{TRIAL_TIMESERIES_HEADER}");
    let rows = read_rows(path, &header, |f| Ok((key(f)?, window(f)?)))?;
    Ok(rows.into_iter().map(|r| r.value).collect())
}

/// The `method,agents,trial,seed,` prefix of a run-level row.
pub fn run_row_prefix(method: &str, agents: u32, trial: u32, seed: u64) -> String {
    format!("{method},{agents},{trial},{seed},")
}
