//! A trial's recording (`run --record light|full`): the harness starts the trial's recorder
//! (crate `recorder`) after the run's services exist and before the world starts, and closes
//! it when every process of the trial is gone, with the kills and deaths it saw.
//!
//! With `run --live` the run's Foxglove WebSocket server ([`recorder::serve`]) serves every
//! channel the recording writes, while it writes it; [`Live`] is that part of a run.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

/// What the recorder of each trial needs besides the trial's own ids.
#[derive(Clone, Debug)]
pub struct Record {
    pub mode: recorder::RecordMode,
    pub scenario: Arc<scenario::spec::Scenario>,
    pub scan_hz: f64,
    /// `--live`: the run's server.
    pub live: Option<Arc<recorder::serve::LiveServer>>,
}

/// `run --live`: where it serves and whether it slowed a lockstep run down.
#[derive(Clone, Debug)]
pub struct Live {
    /// As asked (port 0: any free port).
    pub addr: SocketAddr,
    /// The clock was lockstep and `--live` made it [`LIVE_FACTOR`] times real time.
    pub throttled: bool,
    /// Started by `start_live`, just before the run folder is made.
    pub server: Option<Arc<recorder::serve::LiveServer>>,
}

/// Real-time factor of a live run whose clock would have been lockstep: a robot of the paper's
/// (0.2-1 m/s) then crosses the screen at 1-4 m/s, still easy to follow, and a 30-minute trial
/// takes 7.5 minutes.
pub const LIVE_FACTOR: f64 = 4.0;

/// Start `--live`'s server and say how to connect (stderr). A port in use is the caller's bad
/// input (its message names the address).
pub(crate) fn start_live(live: &mut Live) -> Result<(), String> {
    let server = recorder::serve::start(live.addr).map_err(|e| e.to_string())?;
    let url = server.url();
    eprintln!(
        "patrolbench: live view on {url} (Foxglove WebSocket, {}; no TLS, no authentication)\n  \
         Foxglove: Open connection -> Foxglove WebSocket -> {url}; Lichtblick the same",
        recorder::serve::SUBPROTOCOL
    );
    if !server.addr().ip().is_loopback() {
        eprintln!(
            "patrolbench: warning: --live {}: not a loopback address: anyone who can reach it can watch",
            server.addr()
        );
    }
    live.server = Some(Arc::new(server));
    Ok(())
}

/// Start recording the trial `run_id` (team `team`) into `dir`. A recorder that cannot start is
/// reported on stderr and the trial runs unrecorded: its results do not depend on it.
pub(crate) fn start(record: &Record, run_id: u64, team: usize, dir: &Path) -> Option<recorder::Recording> {
    let setup = recorder::RecordSetup {
        run_id,
        team,
        mode: record.mode,
        scenario: record.scenario.clone(),
        dir: dir.to_path_buf(),
        scan_hz: record.scan_hz,
        live: record.live.clone().map(|s| (s, trial_name(dir))),
    };
    recorder::start(setup)
        .inspect_err(|e| eprintln!("patrolbench: warning: {}: no recording: {e}", dir.display()))
        .ok()
        .flatten()
}

/// A trial's name for viewers: its folder's (`saude-4r-t1`).
fn trial_name(dir: &Path) -> String {
    dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Close the recording with what the harness saw (`end`); a recording that failed or missed
/// samples is reported on stderr, the trial's own result stands.
pub(crate) fn finish(recording: recorder::Recording, end: &recorder::TrialEnd, dir: &Path) {
    let dir = dir.display();
    match recording.finish(end) {
        Ok(r) if r.missed.total() > 0 => {
            eprintln!("patrolbench: warning: {dir}/{}: the recorder missed samples: {:?}", r.file, r.missed)
        }
        Ok(_) => {}
        Err(e) => eprintln!("patrolbench: warning: {dir}: {e}"),
    }
}
