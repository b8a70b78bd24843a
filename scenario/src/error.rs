//! The one error type of this crate's readers and checks: where the problem is (a file, the
//! 1-based line, the field) and what it is, shown as `file:line: field 'name': message`.

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem in an input, naming where it was found. Every part of the place is optional: the
/// line is 0 when the problem concerns the file as a whole, `field` is `None` when no single
/// field is at fault, and `file` is empty for a value that came from no file (a command-line
/// option, or a fault table checked before anyone said which file holds it).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScenarioError {
    pub file: PathBuf,
    pub line: usize,
    pub field: Option<String>,
    pub message: String,
}

impl ScenarioError {
    /// A problem in `file` at `line` (0: the whole file), in no particular field.
    pub fn at(file: &Path, line: usize, message: impl Into<String>) -> Self {
        ScenarioError { file: file.to_path_buf(), line, field: None, message: message.into() }
    }

    /// A problem in `file` at `line` (0: unknown) with `field`.
    pub fn in_field(file: &Path, line: usize, field: &str, message: impl Into<String>) -> Self {
        ScenarioError {
            file: file.to_path_buf(),
            line,
            field: Some(field.to_string()),
            message: message.into(),
        }
    }

    /// A value that came from no file: `field` names it (`faults.rules[2].loss.p`, `--loss`).
    pub fn value(field: &str, message: impl Into<String>) -> Self {
        ScenarioError {
            file: PathBuf::new(),
            line: 0,
            field: Some(field.to_string()),
            message: message.into(),
        }
    }
}

impl fmt::Display for ScenarioError {
    /// `file[:line][: field 'name']: message`; without a file the field leads bare
    /// (`--loss: ...`), since it then names an option or a path the reader already knows.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let from_file = !self.file.as_os_str().is_empty();
        if from_file {
            write!(f, "{}", self.file.display())?;
            if self.line > 0 {
                write!(f, ":{}", self.line)?;
            }
        }
        match (&self.field, from_file) {
            (Some(field), true) => write!(f, ": field '{field}'")?,
            (Some(field), false) => write!(f, "{field}")?,
            (None, _) => {}
        }
        if from_file || self.field.is_some() {
            write!(f, ": ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ScenarioError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_shape_for_every_place() {
        let file = Path::new("s.toml");
        assert_eq!(ScenarioError::at(file, 0, "bad").to_string(), "s.toml: bad");
        assert_eq!(ScenarioError::at(file, 3, "bad").to_string(), "s.toml:3: bad");
        assert_eq!(
            ScenarioError::in_field(file, 3, "seed", "bad").to_string(),
            "s.toml:3: field 'seed': bad"
        );
        assert_eq!(ScenarioError::in_field(file, 0, "seed", "bad").to_string(), "s.toml: field 'seed': bad");
        assert_eq!(ScenarioError::value("--loss", "bad").to_string(), "--loss: bad");
    }
}
