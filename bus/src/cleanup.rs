//! Cleaning up after processes: remove what dead nodes (crashed or SIGKILLed processes) left in
//! shared memory, and list what a run still has in `/dev/shm` (its segments and its files in
//! the iceoryx2 root, [`crate::services::iceoryx_root`], which lies there).
//!
//! Each run has its own iceoryx2 file prefix (`pb<run_id>_`, see [`crate::services`]), so a
//! run's entries can be found by name. While any process of a run is alive, entries are only
//! removed through iceoryx2's dead-node cleanup (deleting some files by hand, e.g. only the
//! iceoryx2 root's, leaks the segments they describe). Once no node of the run is alive, every
//! entry with the run's prefix is removed by name: nobody can use them any more, and iceoryx2's
//! per-port cleanup lists all of `/dev/shm` for every port of a dead node, which for a killed
//! 128-agent run (about 50,000 files) takes hours.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::node::{DeadNodeView, Node, NodeCleanupFailure, NodeDetails, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, ipc};

use crate::hosts::{MAIN_HOST, local_host, validate_host_name};
use crate::services::{BusError, node_name, node_name_prefix, run_config, run_config_in, run_prefix_in};
use crate::wire::{AgentSet, ParticipantId};

/// What one cleanup pass found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Live nodes of the run (left alone).
    pub alive: usize,
    /// Dead nodes whose resources were removed.
    pub cleaned: usize,
    /// Dead nodes that could not be removed (e.g. permissions).
    pub failed: usize,
    /// Why each failed node failed.
    pub failures: Vec<String>,
    /// Runs whose whole state was removed ([`cleanup_stale_runs`]): no process of theirs is
    /// alive any more.
    pub removed_runs: Vec<RemovedRun>,
}

/// A dead run [`cleanup_stale_runs`] removed from shared memory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RemovedRun {
    pub run_id: u64,
    /// Its host domain ([`crate::hosts`]).
    pub host: String,
    /// Its dead nodes cleaned in this pass.
    pub dead_nodes: usize,
    /// Its entries in `/dev/shm` (the iceoryx2 root included) before and after.
    pub entries_before: usize,
    pub entries_after: usize,
}

/// A run whose entries show no dead node may still be starting (its first node not created
/// yet) or be another tool's: its run-wide state is only removed once it is this old.
const ORPHAN_AGE: std::time::Duration = std::time::Duration::from_secs(120);

/// Remove the stale resources of every dead node of run `run_id`. Live nodes are untouched, so
/// this is safe to call while the run's other processes are alive.
pub fn cleanup_dead_nodes(run_id: u64) -> Result<CleanupReport, BusError> {
    cleanup_dead_nodes_in(run_id, local_host())
}

/// [`cleanup_dead_nodes`] in the domain of host `host` (see [`crate::hosts`]).
pub fn cleanup_dead_nodes_in(run_id: u64, host: &str) -> Result<CleanupReport, BusError> {
    cleanup_dead_nodes_with(run_id, &run_config_in(run_id, host)?)
}

/// The dead-node cleanup of run `run_id` with the nodes listed under `config`'s root.
fn cleanup_dead_nodes_with(run_id: u64, config: &Config) -> Result<CleanupReport, BusError> {
    let mut report = CleanupReport::default();
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(id) => {
                report.failed += 1;
                report.failures.push(format!("node {id:?}: inaccessible"));
            }
            NodeState::Undefined(id) => {
                report.failed += 1;
                report.failures.push(format!("node {id:?}: undefined state"));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::new(format!("list nodes of run {run_id}"), e))?;
    for view in dead {
        // iceoryx2 lets one thread per process clean at a time: retry briefly if another thread
        // (or process) is cleaning the same node right now.
        let mut attempts = 0;
        let result = loop {
            let r = if view.details().is_some() {
                view.clone().try_remove_stale_resources()
            } else {
                // iceoryx2 quirk (0.10.0): a live process that meets a dead peer removes part of
                // its resources on its own, including the node details; the dead node then still
                // lists as Dead, but iceoryx2 would clean it with the *global* config (wrong file
                // prefix), report "already cleaned up" and leave it there for good. Clean it with
                // the run's config instead.
                let details = NodeDetails::__internal_new(&None, config);
                DeadNodeView::<ipc::Service>::__internal_try_remove_stale_resources(*view.id(), details)
            };
            match r {
                Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) if attempts < 50 => {
                    attempts += 1;
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                r => break r,
            }
        };
        match result {
            // Another process (iceoryx2 cleans up on its own too) may have been faster.
            Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => report.cleaned += 1,
            Err(e) => {
                report.failed += 1;
                report.failures.push(format!("dead node: {e:?}"));
            }
        }
    }
    Ok(report)
}

/// How many nodes of run `run_id` are alive and how many are dead (not cleaned up yet).
pub fn node_counts(run_id: u64) -> Result<(usize, usize), BusError> {
    node_counts_with(run_id, &run_config(run_id)?)
}

/// [`node_counts`] of the nodes listed under `config`'s root.
fn node_counts_with(run_id: u64, config: &Config) -> Result<(usize, usize), BusError> {
    let (mut alive, mut dead) = (0, 0);
    Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::new(format!("list nodes of run {run_id}"), e))?;
    Ok((alive, dead))
}

/// Runs (with the host domain) that have entries in `/dev/shm` or the iceoryx2 root (any state).
pub fn runs_with_leftovers() -> BTreeSet<(u64, String)> {
    all_entries()
        .iter()
        .filter_map(|p| p.file_name().and_then(|n| n.to_str()).and_then(run_of_entry))
        .collect()
}

/// The run id and host in an entry name `pb<run_id>_...` (main host) or `pb<run_id>h<host>_...`,
/// if it is one of ours.
fn run_of_entry(name: &str) -> Option<(u64, String)> {
    let (id, _) = name.strip_prefix("pb")?.split_once('_')?;
    let (digits, host) = match id.split_once('h') {
        Some((d, h)) => {
            validate_host_name(h).ok()?;
            (d, h)
        }
        None => (id, MAIN_HOST),
    };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((digits.parse().ok()?, host.to_string()))
}

/// Clean the dead nodes of every run found on this machine, and remove what is left of runs
/// with no live node (start-up hygiene for the harness, e.g. after it was SIGKILLed; runs still
/// alive are left alone), and old empty node folders. Which runs it removed is in
/// [`CleanupReport::removed_runs`].
///
/// A run's state goes only when none of its nodes is alive and it had a dead node (its
/// processes died: what a SIGKILLed harness and its children leave), or when nothing of it is
/// younger than `ORPHAN_AGE`: a run of another harness that is just starting has entries
/// before its first node is alive, and no dead one.
pub fn cleanup_stale_runs() -> Result<CleanupReport, BusError> {
    let mut total = CleanupReport::default();
    for (run, host) in runs_with_leftovers() {
        let entries_before = run_leftovers_in(run, &host).len();
        let old_enough = newest_entry_age(run, &host).is_some_and(|age| age >= ORPHAN_AGE);
        // A run of a build from before the iceoryx2 root moved keeps its nodes in iceoryx2's
        // default root: count those too before removing anything run-wide.
        let config = run_config_in(run, &host)?;
        let mut legacy = config.clone();
        legacy.global.set_root_path(Config::global_config().global.root_path());
        let (alive, dead) = node_counts_with(run, &config)?;
        let (old_alive, old_dead) = node_counts_with(run, &legacy)?;
        let (alive, dead) = (alive + old_alive, dead + old_dead);
        total.alive += alive;
        if alive > 0 {
            // A live run (another harness's): clean only what its dead processes left.
            remove_half_created(run, &host, ORPHAN_AGE);
            let r = cleanup_dead_nodes_with(run, &config)?;
            total.cleaned += r.cleaned;
            total.failed += r.failed;
            total.failures.extend(r.failures);
        } else if dead > 0 || old_enough {
            remove_run_wide_state(run, &host)?;
            remove_by_name(run, &host);
            total.cleaned += dead;
            total.removed_runs.push(RemovedRun {
                run_id: run,
                host: host.clone(),
                dead_nodes: dead,
                entries_before,
                entries_after: run_leftovers_in(run, &host).len(),
            });
        }
    }
    remove_empty_node_folders(ORPHAN_AGE);
    Ok(total)
}

/// Remove every entry of run `run_id` in `host`'s domain by name (its node files included: they
/// carry the run's prefix too), and the node folders they were in. Only once no node of the run
/// is alive.
fn remove_by_name(run_id: u64, host: &str) {
    let mut node_folders = BTreeSet::new();
    for path in run_leftovers_in(run_id, host) {
        let _ = match std::fs::symlink_metadata(&path) {
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(&path),
            _ => std::fs::remove_file(&path),
        };
        node_folders.extend(path.parent().filter(|d| is_node_folder(d)).map(Path::to_path_buf));
    }
    // A node folder is named by its node's id, not the run's prefix: only the run's own files
    // tell it apart. `remove_dir` keeps a folder that still holds anything.
    for folder in node_folders {
        let _ = std::fs::remove_dir(folder);
    }
}

/// Whether `dir` is a node's folder in an iceoryx2 root (`<root>/nodes/<node id>`).
fn is_node_folder(dir: &Path) -> bool {
    dir.parent().and_then(Path::file_name).is_some_and(|n| n == "nodes")
}

/// Remove the empty node folders in the iceoryx2 root that are older than `min_age`: what a
/// node killed while its folder was being emptied, or a build that left its folders, leaves
/// behind. A folder is empty only for moments while its node is created, so an old empty one has
/// no owner. Returns how many it removed.
fn remove_empty_node_folders(min_age: std::time::Duration) -> usize {
    let nodes = Path::new(&crate::services::iceoryx_root()).join("nodes");
    let Ok(entries) = std::fs::read_dir(&nodes) else { return 0 };
    let now = std::time::SystemTime::now();
    let old = |p: &Path| {
        std::fs::symlink_metadata(p)
            .and_then(|m| m.modified())
            .is_ok_and(|t| now.duration_since(t).unwrap_or_default() >= min_age)
    };
    entries.flatten().map(|e| e.path()).filter(|p| old(p)).filter(|p| std::fs::remove_dir(p).is_ok()).count()
}

/// Remove the entries of a run that a process left half-created (it died between creating a
/// shared-memory file and initialising it) and that are older than `ORPHAN_AGE`. iceoryx2 marks
/// a file in creation by leaving it unreadable to its owner, and its stale-resource cleanup waits
/// without end for such a file to become ready: the cleanup of the run would hang forever.
/// Creation takes microseconds, so a file unreadable for minutes has no creator left. Returns
/// how many it removed.
fn remove_half_created(run_id: u64, host: &str, min_age: std::time::Duration) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let now = std::time::SystemTime::now();
    let stale_and_unready = |p: &PathBuf| {
        std::fs::symlink_metadata(p).is_ok_and(|m| {
            let unready = m.is_file() && m.permissions().mode() & 0o400 == 0;
            let age = m.modified().ok().and_then(|t| now.duration_since(t).ok()).unwrap_or_default();
            unready && age >= min_age
        })
    };
    run_leftovers_in(run_id, host)
        .iter()
        .filter(|p| stale_and_unready(p))
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count()
}

/// How long ago the most recently changed entry of a run was changed (None: no entry).
fn newest_entry_age(run_id: u64, host: &str) -> Option<std::time::Duration> {
    let now = std::time::SystemTime::now();
    run_leftovers_in(run_id, host)
        .iter()
        .filter_map(|p| std::fs::symlink_metadata(p).and_then(|m| m.modified()).ok())
        .map(|t| now.duration_since(t).unwrap_or_default())
        .min()
}

/// Every entry of run `run_id` still present in `/dev/shm`, the iceoryx2 root included. Empty
/// after a run whose processes all exited or were cleaned up.
pub fn run_leftovers(run_id: u64) -> Vec<PathBuf> {
    run_leftovers_in(run_id, local_host())
}

/// [`run_leftovers`] of host `host`'s domain.
pub fn run_leftovers_in(run_id: u64, host: &str) -> Vec<PathBuf> {
    let prefix = run_prefix_in(run_id, host);
    all_entries()
        .into_iter()
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with(&prefix)))
        .collect()
}

/// [`run_leftovers`] as strings (for reports).
pub fn leftovers(run_id: u64) -> Result<Vec<String>, BusError> {
    leftovers_in(run_id, local_host())
}

/// [`leftovers`] of host `host`'s domain.
pub fn leftovers_in(run_id: u64, host: &str) -> Result<Vec<String>, BusError> {
    Ok(run_leftovers_in(run_id, host).into_iter().map(|p| p.display().to_string()).collect())
}

/// Whether participant `who` of run `run_id` has a live node (e.g. an agent checking that the
/// world is still there after a long silence).
pub fn participant_alive(run_id: u64, who: ParticipantId) -> bool {
    let Ok(config) = run_config(run_id) else { return false };
    let wanted = node_name(run_id, who);
    let mut alive = false;
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = &state
            && view.details().as_ref().is_some_and(|d| d.name().as_str() == wanted)
        {
            alive = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    alive
}

/// The agents among `0..team` of run `run_id` that have a live node, from ONE listing of the
/// run's nodes (a listing reads a folder of one file per node and service: about 22,000 at 128
/// agents, so it is not done once per agent).
pub fn alive_agents(run_id: u64, team: usize) -> AgentSet {
    let mut alive = AgentSet::EMPTY;
    let Ok(config) = run_config(run_id) else { return alive };
    let prefix = node_name_prefix(run_id);
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = &state
            && let Some(details) = view.details().as_ref()
            && let Some(who) =
                details.name().as_str().strip_prefix(&prefix).and_then(|n| n.parse::<u32>().ok())
            && (who as usize) < team
        {
            alive.insert(who);
        }
        CallbackProgression::Continue
    });
    alive
}

/// Remove what run `run_id` left: when no node of the run is alive, every entry of it by name
/// (its iceoryx2 management segment included: a persistent node counter iceoryx2 keeps per file
/// prefix); otherwise only its dead nodes' resources. Returns what is still left of the run:
/// nothing, once every process of the run has exited or died. Call it only after the run's
/// processes have finished (the harness does, after its children exited).
pub fn remove_run(run_id: u64) -> Result<Vec<PathBuf>, BusError> {
    remove_run_in(run_id, local_host())
}

/// [`remove_run`] in host `host`'s domain.
pub fn remove_run_in(run_id: u64, host: &str) -> Result<Vec<PathBuf>, BusError> {
    let config = run_config_in(run_id, host)?;
    let (alive, _) = node_counts_with(run_id, &config)?;
    if alive == 0 {
        remove_run_wide_state(run_id, host)?;
        remove_by_name(run_id, host);
    } else {
        cleanup_dead_nodes_with(run_id, &config)?;
    }
    Ok(run_leftovers_in(run_id, host))
}

/// What a run keeps beside its nodes' resources, once no node of it is alive: iceoryx2's
/// management segment of the domain and the run's presence table.
fn remove_run_wide_state(run_id: u64, host: &str) -> Result<(), BusError> {
    let config = run_config_in(run_id, host)?;
    // SAFETY: iceoryx2 requires that no process uses this domain (the run's prefix): the node
    // list just showed none alive, and a run's processes are not restarted after it ended.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map(|_| ())
        .map_err(|e| BusError::new(format!("remove management segment of run {run_id}"), e))?;
    crate::presence::remove(run_id, host)
}

fn all_entries() -> Vec<PathBuf> {
    crate::services::quiet_logs();
    let mut out = Vec::new();
    // The iceoryx2 root is a directory of /dev/shm (its node and service files three levels
    // down); iceoryx2's default root is listed too, so that files a build using that root left
    // behind are still reported.
    let legacy = Config::global_config().global.root_path().to_string();
    for dir in ["/dev/shm".to_string(), legacy] {
        walk(Path::new(&dir), 4, &mut out);
    }
    out.sort();
    out.dedup();
    out
}

fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        if depth > 0 && entry.file_type().is_ok_and(|t| t.is_dir()) {
            walk(&path, depth - 1, out);
        }
        out.push(path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_half_created_file_is_removed_and_a_ready_one_kept() {
        use std::os::unix::fs::PermissionsExt;
        let run = (std::process::id() as u64) << 24 | 0xbad;
        let prefix = run_prefix_in(run, MAIN_HOST);
        let unready = PathBuf::from(format!("/dev/shm/{prefix}test_half.connection"));
        let ready = PathBuf::from(format!("/dev/shm/{prefix}test_ready.connection"));
        std::fs::write(&unready, b"").unwrap();
        std::fs::write(&ready, b"").unwrap();
        std::fs::set_permissions(&unready, std::fs::Permissions::from_mode(0o200)).unwrap();
        let young = remove_half_created(run, MAIN_HOST, std::time::Duration::from_secs(3600));
        assert_eq!(young, 0, "a file younger than the age limit may still be in creation");
        assert_eq!(remove_half_created(run, MAIN_HOST, std::time::Duration::ZERO), 1);
        assert!(!unready.exists() && ready.exists());
        std::fs::remove_file(&ready).unwrap();
    }

    #[test]
    fn only_old_empty_node_folders_are_removed() {
        let nodes = Path::new(&crate::services::iceoryx_root()).join("nodes");
        let folder = |tag: &str| nodes.join(format!("{}{tag}", std::process::id()));
        let (old_empty, young_empty, old_full) = (folder("01"), folder("02"), folder("03"));
        for f in [&old_empty, &young_empty, &old_full] {
            std::fs::create_dir_all(f).unwrap();
        }
        std::fs::write(old_full.join("node"), b"").unwrap();
        let an_hour_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        for f in [&old_empty, &old_full] {
            std::fs::File::open(f).unwrap().set_modified(an_hour_ago).unwrap();
        }
        remove_empty_node_folders(ORPHAN_AGE);
        assert!(!old_empty.exists(), "an old empty folder has no owner");
        assert!(young_empty.exists(), "a young empty folder may be a node being created");
        assert!(old_full.exists(), "a folder with files is its node's");
        std::fs::remove_dir(young_empty).unwrap();
        std::fs::remove_dir_all(old_full).unwrap();
    }

    #[test]
    fn entry_names_map_to_their_run() {
        assert_eq!(run_of_entry("pb42_9204dd_node.0_10_0.global_mgmt"), Some((42, MAIN_HOST.into())));
        assert_eq!(
            run_of_entry(&format!("{}abc.service", run_prefix_in(7, MAIN_HOST))),
            Some((7, MAIN_HOST.into()))
        );
        assert_eq!(run_of_entry(&format!("{}abc.service", run_prefix_in(7, "b2"))), Some((7, "b2".into())));
        for other in ["iox2_123_x", "pb_1", "pbx1_2", "pb+1_2", "pb12", "xpb1_2", "pb1h_x", "pb1hB_x"] {
            assert_eq!(run_of_entry(other), None, "{other}");
        }
    }
}
