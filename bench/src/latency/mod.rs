//! `patrolbench latency`: negotiation round trip and shortest-path update latency across real
//! processes, beside the raw iceoryx2 transport measured in the same run. Both sides of the
//! benchmark live here: the harness and, in [`agent`], the latency agents it starts.
//!
//! For each team size N it spawns N latency-agent processes (this binary's hidden
//! `latency-agent` role, [`agent`]) and drives a fixed number of SAUDE negotiations as a
//! clock-only world ([`drive`]), in blocks: each block runs the raw ping-pong and the raw N-way
//! fan-out ([`bus::raw`]) with peers spawned as the same role's `--role pong|leaf`, then its
//! share of the negotiations, and the blocks are pooled. Harness and agents derive the same
//! round plan ([`plan`]); every process's records ([`records`]) carry CLOCK_MONOTONIC stamps
//! and are merged per round ([`merge`]) into histograms ([`hist`]); [`measure`](mod@measure)
//! runs it all with the processes of [`procs`]; [`rows`] are what a run reports, [`output`]
//! writes them as the table, `latency.json` and `.hgrm` files, [`figure`] as the SVG;
//! [`placement`] pins each measurement to its CPUs (`--cpus`); [`config`] holds the options.
//! The agent side uses only [`plan`] and [`records`] of the harness side's modules. This file
//! only runs the command: no submodule uses it.

pub mod agent;
pub mod config;
pub mod drive;
pub mod figure;
pub mod hist;
pub mod measure;
pub mod merge;
pub mod output;
pub mod placement;
pub mod plan;
pub mod procs;
pub mod records;
pub mod rows;

pub use config::{Announcers, LatencyArgs, LatencyConfig, LatencyError, create_out, resolve};
pub use measure::{LatencyMeasurement, measure};

/// `patrolbench latency` after parsing: measure, print, write. Exit code 1 on failure.
pub fn command(cfg: &LatencyConfig) -> std::process::ExitCode {
    let result = measure(cfg).and_then(|m| {
        let rows = rows::rows(&m);
        print!("{}", output::table(&rows, &m));
        output::write_all(cfg, &m, &rows)?;
        Ok(())
    });
    match result {
        Ok(()) => {
            println!("results: {}", cfg.out.display());
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("patrolbench latency: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
