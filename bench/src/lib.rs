//! The patrolbench harness library: the experiment plan ([`plan`]), presets ([`presets`]), the
//! trial runner that starts and supervises the world and agent processes ([`trial`],
//! [`supervise`]), whole runs ([`run`]), results files ([`results`]), statistics ([`stats`]),
//! the reference bound ([`bound`]), reports ([`report`]), the other machine's half of a
//! multi-host run ([`join`]), the bridge program's lookup ([`bridge`]), trial recordings ([`recording`]), the scaling sweep
//! ([`scale`]) and the command line ([`cli`]).

pub mod bound;
pub mod bridge;
pub mod cli;
pub mod exit_code;
pub mod health;
pub mod join;
pub mod latency;
pub mod plan;
pub mod presets;
pub mod recording;
pub mod report;
pub mod results;
pub mod run;
mod run_args;
pub mod scale;
pub mod stats;
pub mod status;
pub mod supervise;
pub mod sweep;
pub mod trial;
