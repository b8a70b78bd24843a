//! A trial's recording (`run --record light|full`): the harness starts the trial's recorder
//! (crate `recorder`) after the run's services exist and before the world starts, and closes
//! it when every process of the trial is gone, with the kills and deaths it saw.

use std::path::Path;
use std::sync::Arc;

/// What the recorder of each trial needs besides the trial's own ids.
#[derive(Clone, Debug)]
pub struct Record {
    pub mode: recorder::RecordMode,
    pub scenario: Arc<scenario::spec::Scenario>,
    pub scan_hz: f64,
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
    };
    recorder::start(setup)
        .inspect_err(|e| eprintln!("patrolbench: warning: {}: no recording: {e}", dir.display()))
        .ok()
        .flatten()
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
