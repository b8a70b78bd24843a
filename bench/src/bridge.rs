//! Where the bridge program (`patrolbench-bridge`) is, for runs with `--hosts`, `join` and
//! `latency --bridged`, and the check that it was built from the same sources as this harness.

use std::path::{Path, PathBuf};

/// The bridge program for `--hosts`: `PATROLBENCH_BRIDGE`, or `patrolbench-bridge` beside this
/// executable (cargo builds both into the same folder). The error is one line for the user.
pub fn bridge_program() -> Result<PathBuf, String> {
    let program = find_bridge_program()?;
    same_wire_layout(&program)?;
    Ok(program)
}

/// A bridge program from another build would misread or refuse this build's samples: ask it
/// for its wire layout's fingerprint first.
fn same_wire_layout(program: &Path) -> Result<(), String> {
    let ours = format!("{:016x}", bus::wire::layout_fingerprint());
    let out = std::process::Command::new(program)
        .arg("--wire-fingerprint")
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("{}: cannot run the bridge program: {e}", program.display()))?;
    let theirs = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if !out.status.success() || theirs != ours {
        return Err(format!(
            "{}: built from other sources than this patrolbench (wire layout {}, this one {ours}): \
             build both together, e.g. `cargo build --release -p patrolbench -p bridge`",
            program.display(),
            if theirs.is_empty() { "unknown" } else { &theirs }
        ));
    }
    Ok(())
}

fn find_bridge_program() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("PATROLBENCH_BRIDGE") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!("PATROLBENCH_BRIDGE={}: no such file", p.display()))
        };
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the patrolbench executable: {e}"))?;
    let beside = exe.with_file_name("patrolbench-bridge");
    if beside.is_file() {
        Ok(beside)
    } else {
        Err(format!(
            "--hosts needs the bridge program, not found at {}: build it with `cargo build --release -p bridge` \
             (or set PATROLBENCH_BRIDGE)",
            beside.display()
        ))
    }
}
