//! The processes of a latency run: run ids, spawning the hidden `latency-agent` role, reaping,
//! and checking that a run left no shared memory behind.

use std::ffi::OsString;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::config::{LatencyError, err};

/// A run id no other run on this machine uses (pid, time and a counter).
pub(crate) fn fresh_run_id(k: u64) -> u64 {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    ((std::process::id() as u64) << 24) | ((nanos as u64 & 0xffff) << 8) | (k & 0xff)
}

/// Spawn this binary in the hidden `latency-agent` role, on `host` (its iceoryx2 domain).
pub(crate) fn spawn_role(
    program: &Path,
    args: &[OsString],
    log: &Path,
    host: &str,
) -> Result<Child, LatencyError> {
    let stderr = std::fs::File::create(log).map_err(|e| err(format!("{}: {e}", log.display())))?;
    let mut command = Command::new(program);
    crate::supervise::die_with_parent(&mut command);
    command
        .env(bus::hosts::HOST_ENV, host)
        .arg("latency-agent")
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .map_err(|e| err(format!("cannot start {}: {e}", program.display())))
}

/// Wait for children to exit (SIGKILL after `grace`); false if any failed.
pub(crate) fn reap(children: &mut [Child], grace: Duration) -> bool {
    let deadline = Instant::now() + grace;
    let mut ok = true;
    for c in children.iter_mut() {
        loop {
            match c.try_wait() {
                Ok(Some(status)) => {
                    ok &= status.success();
                    break;
                }
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                _ => {
                    let _ = c.kill();
                    let _ = c.wait();
                    ok = false;
                    break;
                }
            }
        }
    }
    ok
}

pub(crate) fn finish_run(run_id: u64) -> Result<(), LatencyError> {
    let left = bus::cleanup::remove_run(run_id).map_err(|e| err(e.to_string()))?;
    if left.is_empty() {
        Ok(())
    } else {
        Err(err(format!("run {run_id} left shared memory behind: {left:?}")))
    }
}
