//! The one error type of reading and writing a run's results files.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::bound::BoundError;

/// A results file could not be read or written; every variant names the file.
#[derive(Debug, Clone, PartialEq)]
pub enum ResultsError {
    /// The run folder (or a trial folder) does not exist or is not a folder.
    MissingFolder(PathBuf),
    Io {
        path: PathBuf,
        message: String,
    },
    /// A CSV file is malformed at `line` (1-based).
    Csv {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A JSON file is malformed (serde_json's message carries line and column).
    Json {
        path: PathBuf,
        message: String,
    },
    /// The reference bound could not be computed from the scenario's graph.
    Bound(BoundError),
    /// The records handed over are inconsistent (e.g. the same trial twice).
    Records(String),
}

impl ResultsError {
    pub(crate) fn io(path: &Path, e: &std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::NotFound {
            ResultsError::Io { path: path.to_path_buf(), message: "file not found".into() }
        } else {
            ResultsError::Io { path: path.to_path_buf(), message: e.to_string() }
        }
    }
}

impl fmt::Display for ResultsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ResultsError::MissingFolder(p) => write!(f, "{}: no such folder", p.display()),
            ResultsError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            ResultsError::Csv { path, line, message } => {
                write!(f, "{}:{line}: {message}", path.display())
            }
            ResultsError::Json { path, message } => write!(f, "{}: {message}", path.display()),
            ResultsError::Bound(e) => write!(f, "reference bound: {e}"),
            ResultsError::Records(m) => write!(f, "trial records: {m}"),
        }
    }
}

impl std::error::Error for ResultsError {}
