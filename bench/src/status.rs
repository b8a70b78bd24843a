//! How a trial ended: `ok`, `failed` or `no-results` ([`TrialStatus`]), and why
//! ([`TrialFailure`]), decided from what the harness saw of its processes ([`Death`],
//! [`classify`]).
//!
//! A failed trial is never a result: its statistics are left out of the run's files, tables,
//! figures and tests (see `crate::results` and `crate::report`). The rules, first match wins:
//! 1. a process died or exited non-zero and no fault injected it (an agent that gives up, e.g. a
//!    robot stuck past its limit, a crash, a process that would not stop, the harness's
//!    wall-clock limit): failed, naming the first such process;
//! 2. every agent was gone before the end and the harness stopped the world: failed;
//! 3. the world was killed on purpose (`--kill world@T`): no-results;
//! 4. the world ended without a readable `world.json`, or before the trial's duration: failed;
//! 5. otherwise ok.

use std::path::Path;

use scenario::time::SimDuration;

pub use crate::results::model::{TrialFailure, TrialStatus};
use crate::supervise::Exit;

/// One process death or abnormal exit, as recorded in the trial's results.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Death {
    pub process: String,
    /// e.g. "agent-1 (pid 30017) exited with status 2".
    pub description: String,
    /// How it ended, without name and pid: "exited with status 2".
    #[serde(default)]
    pub exit: String,
    /// True when the harness killed it on purpose (`--kill`).
    pub injected: bool,
    /// True when the harness stopped it because the trial could not go on (every agent gone).
    #[serde(default)]
    pub stopped_by_harness: bool,
    pub wall_seconds: f64,
    /// The last non-empty line of its error log.
    #[serde(default)]
    pub last_error_line: Option<String>,
    /// Its error log, in the trial folder.
    #[serde(default)]
    pub log: Option<String>,
}

/// What the world left, as far as the status cares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WorldEnd {
    /// It exited 0 and its `world.json` says it simulated this many seconds.
    Finished { sim_seconds: f64 },
    /// It exited 0 without a readable `world.json`.
    NoSummary,
    /// It died or was stopped (its death is among the deaths).
    Died,
}

/// Everything [`classify`] looks at.
#[derive(Clone, Debug)]
pub struct Ending<'a> {
    /// Every abnormal exit, in the order the harness saw them.
    pub deaths: &'a [Death],
    /// The world was killed on purpose (`--kill world@T`).
    pub world_killed: bool,
    /// The harness stopped the world because every agent was gone: the last agent's death (or
    /// exit), if that happened.
    pub agents_gone: Option<&'a Death>,
    pub world: WorldEnd,
    pub duration: SimDuration,
}

/// The status of a trial and, unless it is ok, why.
pub fn classify(e: &Ending) -> (TrialStatus, Option<TrialFailure>) {
    if let Some(d) = first_failure(e.deaths) {
        return (TrialStatus::Failed, Some(failure_of(d)));
    }
    if let Some(last) = e.agents_gone {
        let f = TrialFailure {
            reason: format!(
                "every agent had exited before the end of the trial (the last: {} {}); the world was stopped",
                last.process, last.exit
            ),
            ..failure_of(last)
        };
        return (TrialStatus::Failed, Some(f));
    }
    if e.world_killed {
        let how = e.deaths.iter().find(|d| d.process == "world" && d.injected).map(|d| d.exit.clone());
        let exit = how.unwrap_or_else(|| "was killed".into());
        let f = TrialFailure {
            process: "world".into(),
            reason: format!("the world {exit} on purpose (--kill world@TIME): the trial has no results"),
            exit,
            last_error_line: None,
            log: None,
        };
        return (TrialStatus::NoResults, Some(f));
    }
    let world = |exit: &str, reason: String| TrialFailure {
        process: "world".into(),
        exit: exit.into(),
        reason,
        last_error_line: None,
        log: Some("world.err.log".into()),
    };
    match e.world {
        WorldEnd::NoSummary => (
            TrialStatus::Failed,
            Some(world(
                "exited with status 0",
                "the world exited without writing a readable world.json".into(),
            )),
        ),
        // Half a millisecond of slack: the world's clock ends on the duration itself.
        WorldEnd::Finished { sim_seconds } if sim_seconds + 5e-4 < e.duration.as_secs_f64() => (
            TrialStatus::Failed,
            Some(world(
                "exited with status 0",
                format!(
                    "the world stopped at {sim_seconds:.1} s of the trial's {:.1} s",
                    e.duration.as_secs_f64()
                ),
            )),
        ),
        // A world that died was a death (rule 1) or was killed or stopped on purpose.
        WorldEnd::Finished { .. } | WorldEnd::Died => (TrialStatus::Ok, None),
    }
}

/// The first death that makes a trial fail: not a clean exit (a bridge that ends with its host's
/// agents is recorded, for the partition it reports), neither injected nor the harness's own stop.
pub fn first_failure(deaths: &[Death]) -> Option<&Death> {
    let clean = Exit::Ok.describe();
    deaths.iter().find(|d| !d.injected && !d.stopped_by_harness && d.exit != clean)
}

/// A death as the reason of a failed trial.
pub fn failure_of(d: &Death) -> TrialFailure {
    TrialFailure {
        process: d.process.clone(),
        exit: d.exit.clone(),
        reason: format!("{} {}", d.process, d.exit),
        last_error_line: d.last_error_line.clone(),
        log: d.log.clone(),
    }
}

/// The longest error line kept (a runaway line is cut, on a character boundary).
const MAX_LINE: usize = 400;

/// The last non-empty line of a log file, trimmed (None if it is missing or empty).
pub fn last_error_line(path: &Path) -> Option<String> {
    let bytes = std::fs::read(path).ok()?;
    let text = String::from_utf8_lossy(&bytes);
    let line = text.lines().rev().map(str::trim).find(|l| !l.is_empty())?;
    let mut end = line.len().min(MAX_LINE);
    while !line.is_char_boundary(end) {
        end -= 1;
    }
    Some(line[..end].to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn death(process: &str, exit: &str, injected: bool) -> Death {
        Death {
            process: process.into(),
            description: format!("{process} (pid 1) {exit}"),
            exit: exit.into(),
            injected,
            stopped_by_harness: false,
            wall_seconds: 1.0,
            last_error_line: Some(format!("{process}: it went wrong")),
            log: Some(format!("{process}.err.log")),
        }
    }

    fn ending(deaths: &[Death]) -> Ending<'_> {
        Ending {
            deaths,
            world_killed: false,
            agents_gone: None,
            world: WorldEnd::Finished { sim_seconds: 600.0 },
            duration: SimDuration::from_secs(600),
        }
    }

    #[test]
    fn a_clean_trial_is_ok() {
        assert_eq!(classify(&ending(&[])), (TrialStatus::Ok, None));
        let injected = [death("agent-1", "was killed by signal 9 (SIGKILL)", true)];
        assert_eq!(classify(&ending(&injected)).0, TrialStatus::Ok);
    }

    #[test]
    fn the_first_process_that_failed_on_its_own_is_the_reason() {
        let deaths = [
            death("agent-0", "was killed by signal 9 (SIGKILL)", true),
            death("agent-2", "exited with status 2", false),
            death("agent-3", "exited with status 2", false),
        ];
        let (status, f) = classify(&ending(&deaths));
        let f = f.unwrap();
        assert_eq!(status, TrialStatus::Failed);
        assert_eq!((f.process.as_str(), f.exit.as_str()), ("agent-2", "exited with status 2"));
        assert_eq!(f.reason, "agent-2 exited with status 2");
        assert_eq!(f.last_error_line.as_deref(), Some("agent-2: it went wrong"));
        assert_eq!(f.log.as_deref(), Some("agent-2.err.log"));
    }

    #[test]
    fn a_bridge_that_ends_cleanly_with_its_host_is_no_failure() {
        let deaths = [death("bridge-b", "exited with status 0", false)];
        assert_eq!(classify(&ending(&deaths)).0, TrialStatus::Ok);
        let deaths = [death("bridge-b", "exited with status 1", false)];
        assert_eq!(classify(&ending(&deaths)).0, TrialStatus::Failed);
    }

    #[test]
    fn a_failure_outranks_an_injected_world_death() {
        let deaths = [
            death("world", "was killed by signal 9 (SIGKILL)", true),
            death("agent-1", "exited with status 101", false),
        ];
        let e = Ending { world_killed: true, world: WorldEnd::Died, ..ending(&deaths) };
        assert_eq!(classify(&e).0, TrialStatus::Failed);
        let only_world = &deaths[..1];
        let e = Ending { world_killed: true, world: WorldEnd::Died, ..ending(only_world) };
        let (status, f) = classify(&e);
        assert_eq!(status, TrialStatus::NoResults);
        assert!(f.unwrap().reason.contains("no results"));
    }

    #[test]
    fn every_agent_gone_early_fails_the_trial() {
        let mut stopped = death("world", "exited with status 1", false);
        stopped.stopped_by_harness = true;
        let last = Death { exit: "exited with status 0".into(), ..death("agent-1", "", false) };
        let deaths = [stopped];
        let e = Ending { agents_gone: Some(&last), world: WorldEnd::Died, ..ending(&deaths) };
        let (status, f) = classify(&e);
        assert_eq!(status, TrialStatus::Failed);
        let f = f.unwrap();
        assert_eq!(f.process, "agent-1");
        assert!(f.reason.contains("every agent had exited before the end"), "{}", f.reason);
    }

    #[test]
    fn a_world_that_stops_early_or_writes_nothing_fails_the_trial() {
        let e = Ending { world: WorldEnd::Finished { sim_seconds: 30.0 }, ..ending(&[]) };
        let (status, f) = classify(&e);
        assert_eq!(status, TrialStatus::Failed);
        assert!(f.unwrap().reason.contains("stopped at 30.0 s of the trial's 600.0 s"));
        let e = Ending { world: WorldEnd::NoSummary, ..ending(&[]) };
        assert_eq!(classify(&e).0, TrialStatus::Failed);
        let e = Ending { world: WorldEnd::Finished { sim_seconds: 599.9999 }, ..ending(&[]) };
        assert_eq!(classify(&e).0, TrialStatus::Ok);
    }

    #[test]
    fn the_last_error_line_is_the_last_non_empty_one() {
        let dir = std::env::temp_dir().join(format!("pb-status-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("agent-1.err.log");
        std::fs::write(&log, "starting\nagent 1: robot 1 stuck for 60 s at vertex 4\n\n  \n").unwrap();
        assert_eq!(last_error_line(&log).as_deref(), Some("agent 1: robot 1 stuck for 60 s at vertex 4"));
        std::fs::write(&log, "é".repeat(MAX_LINE)).unwrap();
        assert_eq!(last_error_line(&log).unwrap().len(), MAX_LINE);
        std::fs::write(&log, "\n\n").unwrap();
        assert_eq!(last_error_line(&log), None);
        assert_eq!(last_error_line(&dir.join("missing.log")), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
