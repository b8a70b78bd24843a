//! The scenarios shipped inside the binaries (so patrolbench runs on a machine without the
//! source tree or shared/), and a way to write one out so a run folder is self-contained.
//!
//! Embedded files keep their paths relative to the `scenario` crate (`scenarios/x.toml`,
//! `maps/...`, `robots/...`); a scenario's relative paths resolve among them exactly as on disk.

use std::io;
use std::path::{Path, PathBuf};

use crate::source::{FileSource, normalise};
use crate::spec::{self, Scenario, ScenarioError};

/// One embedded file.
pub struct EmbeddedFile {
    /// Path relative to the scenario crate root.
    pub path: &'static str,
    pub bytes: &'static [u8],
}

/// One embedded scenario and the files it needs.
pub struct EmbeddedScenario {
    pub name: &'static str,
    pub summary: &'static str,
    /// The scenario TOML's path (one of `files`).
    pub toml: &'static str,
    pub files: &'static [EmbeddedFile],
}

macro_rules! file {
    ($p:literal) => {
        EmbeddedFile { path: $p, bytes: include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/", $p)) }
    };
}

const CUMBERLAND_FILES: &[EmbeddedFile] = &[
    file!("scenarios/cumberland.toml"),
    file!("maps/SOURCES.md"),
    file!("maps/cumberland/cumberland.yaml"),
    file!("maps/cumberland/cumberland.pgm"),
    file!("maps/cumberland/cumberland.graph"),
    file!("robots/robot_0.urdf"),
    file!("robots/robot_1.urdf"),
    file!("robots/robot_2.urdf"),
    file!("robots/robot_3.urdf"),
    file!("robots/robot_4.urdf"),
    file!("robots/robot_5.urdf"),
];

const GRID_FILES: &[EmbeddedFile] = &[
    file!("scenarios/grid-test.toml"),
    file!("maps/SOURCES.md"),
    file!("maps/grid/grid.yaml"),
    file!("maps/grid/grid.pgm"),
    file!("maps/grid/grid.graph"),
    file!("robots/robot_0.urdf"),
    file!("robots/robot_1.urdf"),
];

const PAPER_REAL_FILES: &[EmbeddedFile] = &[
    file!("scenarios/paper-real.toml"),
    file!("maps/SOURCES.md"),
    file!("maps/mit-room/mit-room.yaml"),
    file!("maps/mit-room/mit-room.pgm"),
    file!("maps/mit-room/mit-room.graph"),
    file!("maps/mit-room/make_mit_room.py"),
    file!("robots/turtlebot_0.urdf"),
    file!("robots/turtlebot_1.urdf"),
    file!("robots/turtlebot_2.urdf"),
];

const PAPER_MIXED_FILES: &[EmbeddedFile] = &[
    file!("scenarios/paper-mixed.toml"),
    file!("maps/SOURCES.md"),
    file!("maps/mit-room/mit-room.yaml"),
    file!("maps/mit-room/mit-room.pgm"),
    file!("maps/mit-room/mit-room.graph"),
    file!("maps/mit-room/make_mit_room.py"),
    file!("robots/turtlebot_0.urdf"),
    file!("robots/turtlebot_1.urdf"),
    file!("robots/turtlebot_2.urdf"),
    file!("robots/robot_0.urdf"),
];

/// Every embedded scenario; the first is the default.
pub const SCENARIOS: &[EmbeddedScenario] = &[
    EmbeddedScenario {
        name: "cumberland",
        summary: "Cumberland floor plan (40 targets), the paper's six virtual robots, walls moved at 10 and 20 min, 30 min",
        toml: "scenarios/cumberland.toml",
        files: CUMBERLAND_FILES,
    },
    EmbeddedScenario {
        name: "grid-test",
        summary: "small grid map (25 targets), two robots, one moving wall, 5 min: for fast tests",
        toml: "scenarios/grid-test.toml",
        files: GRID_FILES,
    },
    EmbeddedScenario {
        name: "paper-real",
        summary: "authored 10-target conference room (after the paper's Fig. 12), the three real robots of Table 2 with depth cameras, portable walls at 10 and 20 min, a walking person, 30 min",
        toml: "scenarios/paper-real.toml",
        files: PAPER_REAL_FILES,
    },
    EmbeddedScenario {
        name: "paper-mixed",
        summary: "the paper-real room and walls with the three real robots (depth cameras) plus one virtual robot (laser) of Table 2, 30 min",
        toml: "scenarios/paper-mixed.toml",
        files: PAPER_MIXED_FILES,
    },
];

/// The default scenario of `patrolbench run`.
pub const DEFAULT: &str = "cumberland";

/// Look an embedded scenario up by name.
pub fn find(name: &str) -> Option<&'static EmbeddedScenario> {
    SCENARIOS.iter().find(|s| s.name == name)
}

impl FileSource for EmbeddedScenario {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        let wanted = normalise(path);
        self.files.iter().find(|f| Path::new(f.path) == wanted).map(|f| f.bytes.to_vec()).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::NotFound,
                format!("{} is not among the embedded files", path.display()),
            )
        })
    }
}

impl EmbeddedScenario {
    /// Load and validate this scenario straight from the embedded bytes.
    pub fn load(&self) -> Result<Scenario, ScenarioError> {
        spec::load_from(self, Path::new(self.toml))
    }

    /// Write the scenario and every file it needs under `dir` (keeping the relative layout), and
    /// return the path of the written TOML, which then loads from disk like any scenario.
    pub fn write_to(&self, dir: &Path) -> io::Result<PathBuf> {
        for f in self.files {
            let target = dir.join(f.path);
            if let Some(parent) = target.parent() {
                std::fs::create_dir_all(parent)?;
            }
            std::fs::write(&target, f.bytes)?;
        }
        Ok(dir.join(self.toml))
    }
}

/// Write the named embedded scenario into `dir`; `None` if there is no such scenario.
pub fn write_scenario(name: &str, dir: &Path) -> Option<io::Result<PathBuf>> {
    find(name).map(|s| s.write_to(dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_file_is_reachable_and_the_default_exists() {
        assert!(find(DEFAULT).is_some());
        for s in SCENARIOS {
            assert!(s.files.iter().any(|f| f.path == s.toml), "{}", s.name);
            assert!(s.read(Path::new("scenarios/../maps/SOURCES.md")).is_ok());
            assert!(s.read(Path::new("nope.txt")).is_err());
        }
    }
}
