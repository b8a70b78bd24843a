//! Where scenario files are read from: the file system, or the scenarios embedded in the binary.
//!
//! Loaders take a [`FileSource`] so the embedded default scenario loads straight from memory, with
//! the same relative-path rules as files on disk.

use std::io;
use std::path::{Component, Path, PathBuf};

/// Reads whole files by path.
pub trait FileSource {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>>;
}

/// The file system.
pub struct FsSource;

impl FileSource for FsSource {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        std::fs::read(path)
    }
}

/// Resolve `relative` against the folder of `from_file` (absolute paths are kept), normalising
/// `.` and `..` lexically so embedded paths compare equal.
pub fn resolve(from_file: &Path, relative: &str) -> PathBuf {
    let rel = Path::new(relative);
    let joined = if rel.is_absolute() {
        rel.to_path_buf()
    } else {
        from_file.parent().unwrap_or(Path::new("")).join(rel)
    };
    normalise(&joined)
}

/// Lexical normalisation: drop `.`, fold `dir/..`.
pub fn normalise(path: &Path) -> PathBuf {
    let mut out: Vec<Component<'_>> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir) => {}
                _ => out.push(c),
            },
            _ => out.push(c),
        }
    }
    out.iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolves_relative_paths() {
        assert_eq!(resolve(Path::new("scenarios/a.toml"), "../maps/x.yaml"), PathBuf::from("maps/x.yaml"));
        assert_eq!(resolve(Path::new("/r/s/a.toml"), "./b/c.pgm"), PathBuf::from("/r/s/b/c.pgm"));
        assert_eq!(resolve(Path::new("a.toml"), "/abs/m.yaml"), PathBuf::from("/abs/m.yaml"));
    }
}
