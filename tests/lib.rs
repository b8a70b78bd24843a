//! Helpers shared by the workspace integration tests: finding the `patrolbench` binary, running
//! it in a fresh output folder, and reading what a run wrote.
//!
//! The tests drive real processes (the harness, the world, one process per agent) exactly as a
//! user does; nothing here reaches into the libraries.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The workspace root (this package lives in `<root>/tests`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The `patrolbench` executable of the current build profile, built on first use if the test
/// runner did not build it already (e.g. `cargo test -p integration-tests` alone on a clean
/// target dir).
pub fn patrolbench() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| built_binary("patrolbench", "patrolbench")).clone()
}

/// The `patrolbench-bridge` executable (package `bridge`), found beside `patrolbench` by the
/// harness's `--hosts`; built on first use like [`patrolbench`].
pub fn bridge() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| built_binary("bridge", "patrolbench-bridge")).clone()
}

fn built_binary(package: &str, name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/<profile>");
    let bin = profile_dir.join(name);
    if bin.is_file() {
        // `cargo test`/`cargo nextest run` of the workspace builds every binary of a package
        // with integration tests (patrolbench and bridge have some) before running any test.
        return bin;
    }
    let profile = profile_dir.file_name().and_then(|n| n.to_str()).unwrap_or("debug").to_string();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build.current_dir(workspace_root()).args(["build", "-q", "-p", package, "--bin", name]);
    if profile == "release" {
        build.arg("--release");
    }
    let status = build.status().expect("run cargo build");
    assert!(status.success(), "building {name} failed");
    assert!(bin.is_file(), "{} missing after build", bin.display());
    bin
}

/// A fresh, empty scratch folder for one test (under the target dir, removed at the start).
pub fn scratch(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().expect("deps dir").join("scratch").join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Run `patrolbench ARGS`, returning its output.
pub fn run_patrolbench(args: &[&str]) -> Output {
    Command::new(patrolbench()).args(args).output().expect("start patrolbench")
}

/// A test scenario of `tests/scenarios/`, as a command-line argument.
pub fn test_scenario(name: &str) -> String {
    workspace_root().join("tests/scenarios").join(name).display().to_string()
}

/// One `patrolbench run` of the end-to-end tests: the scenario (a file, a preset or the
/// default), the options set here, in this order, and always `--quiet --out OUT` last. Every test
/// that runs an experiment builds it with this, so a new option reaches them all alike.
#[derive(Clone, Debug, Default)]
pub struct Run {
    args: Vec<OsString>,
    env: Vec<(String, String)>,
}

impl Run {
    /// The default scenario (no `--scenario`, no `--preset`).
    pub fn default_scenario() -> Run {
        Run::default()
    }

    /// `--scenario FILE`.
    pub fn scenario(file: impl AsRef<Path>) -> Run {
        Run::default().arg("--scenario").arg(file.as_ref())
    }

    /// `--scenario tests/scenarios/NAME`.
    pub fn test_scenario(name: &str) -> Run {
        Run::scenario(test_scenario(name))
    }

    /// `--preset NAME`.
    pub fn preset(name: &str) -> Run {
        Run::default().arg("--preset").arg(name)
    }

    pub fn methods(self, methods: &str) -> Run {
        self.arg("--methods").arg(methods)
    }

    pub fn agents(self, agents: impl ToString) -> Run {
        self.arg("--agents").arg(agents.to_string())
    }

    pub fn duration(self, duration: &str) -> Run {
        self.arg("--duration").arg(duration)
    }

    pub fn seed(self, seed: u64) -> Run {
        self.arg("--seed").arg(seed.to_string())
    }

    /// Further options, as given.
    pub fn args<S: AsRef<std::ffi::OsStr>>(mut self, args: impl IntoIterator<Item = S>) -> Run {
        self.args.extend(args.into_iter().map(|a| a.as_ref().to_os_string()));
        self
    }

    /// An environment variable for the harness (and the processes it starts).
    pub fn env(mut self, key: &str, value: &str) -> Run {
        self.env.push((key.to_string(), value.to_string()));
        self
    }

    fn arg(mut self, a: impl AsRef<std::ffi::OsStr>) -> Run {
        self.args.push(a.as_ref().to_os_string());
        self
    }

    /// The command writing into run folder `out`, to spawn or run.
    pub fn command(&self, out: &Path) -> Command {
        let mut c = Command::new(patrolbench());
        c.arg("run").args(&self.args).args(["--quiet", "--out"]).arg(out);
        c.envs(self.env.iter().map(|(k, v)| (k, v)));
        c
    }

    /// Run it into `out` and wait for it.
    pub fn output(&self, out: &Path) -> Output {
        self.command(out).output().expect("start patrolbench")
    }
}

/// Format a failed command's output for an assertion message.
pub fn describe(output: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// Read and parse a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Entries of /dev/shm (the bus's iceoryx2 root lies in it) and of iceoryx2's default root
/// /tmp/iceoryx2 whose name contains the hex run id (a run's leftovers in shared memory).
pub fn shared_memory_entries_containing(needle: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![PathBuf::from(root)];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries.flatten() {
                let p = e.path();
                if p.to_string_lossy().contains(needle) {
                    out.push(p.clone());
                }
                if p.is_dir() {
                    stack.push(p);
                }
            }
        }
    }
    out
}

/// The trial folders of run folder `run`, in name order.
pub fn trials(run: &Path) -> Vec<PathBuf> {
    let mut t: Vec<_> = std::fs::read_dir(run.join("trials")).unwrap().map(|e| e.unwrap().path()).collect();
    t.sort();
    t
}

/// Every `agent-<id>.json` report of trial folder `trial`, in name order.
pub fn agent_reports(trial: &Path) -> Vec<serde_json::Value> {
    let mut files: Vec<_> = std::fs::read_dir(trial)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("agent-") && n.ends_with(".json")
        })
        .collect();
    files.sort();
    files.iter().map(|f| read_json(f)).collect()
}

/// summary.json without what depends on the wall clock or the output folder (the fields
/// `Summary::deterministic_json` drops), and without each trial's `extra` fields.
pub fn deterministic_summary(mut summary: serde_json::Value, extra: &[&str]) -> serde_json::Value {
    let top = summary.as_object_mut().expect("summary.json is an object");
    top.remove("wall_clock");
    top.remove("created_by");
    for t in top.get_mut("trials").and_then(|t| t.as_array_mut()).expect("trials") {
        let t = t.as_object_mut().expect("a trial is an object");
        for k in ["wall_seconds", "wall_clock"].iter().chain(extra) {
            t.remove(*k);
        }
    }
    summary
}

/// The run id the harness recorded for a trial (its harness.json), asserting that the harness
/// found no shared memory of it left.
pub fn run_id_of(trial_dir: &Path) -> u64 {
    let h = read_json(&trial_dir.join("harness.json"));
    assert_eq!(h["shared_memory_leftovers"].as_array().map(Vec::len), Some(0), "{h}");
    h["run_id"].as_u64().expect("harness.json run_id")
}

/// Asserts a trial left no shared memory behind: [`run_id_of`], and no entry of the run's bus
/// domains (`pb<id>_` on the main host, `pb<id>hb_` on a bridged host b) is left.
pub fn assert_no_shared_memory_left(trial_dir: &Path) {
    let id = run_id_of(trial_dir);
    for prefix in [format!("pb{id}_"), format!("pb{id}hb_")] {
        let left = shared_memory_entries_containing(&prefix);
        assert!(left.is_empty(), "shared memory of the run left behind: {left:?}");
    }
}

/// Debian's Chromium (`./scripts/test` installs it when missing).
pub fn chromium() -> String {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .find(|p| Path::new(p).is_file())
        .map(|p| p.to_string())
        .expect("chromium is not installed: run ./scripts/test, which installs Debian's chromium")
}

/// Headless Chromium on one page (`url`), with its own `profile` and the flags this machine's
/// closed network needs (no background networking, sync or component updates); `extra` go
/// before the page.
pub fn headless_chromium(profile: &Path, url: &str, extra: &[String]) -> Output {
    Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("start chromium")
}
