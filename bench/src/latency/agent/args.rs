//! The latency-agent role's command line (the harness writes it: [`super::super::drive`]).

use std::path::PathBuf;

use clap::Parser;

use super::super::plan::{Announcers, SCENARIO};

/// The role's command line.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "latency-agent",
    about = "A latency-bench agent or raw transport peer (started by `patrolbench latency`)"
)]
pub struct LatencyAgentArgs {
    /// agent (a SAUDE latency agent), pong (raw ping-pong peer) or leaf (raw fan-out leaf).
    #[arg(long, default_value = "agent")]
    pub role: String,
    #[arg(long)]
    pub run_id: u64,
    #[arg(long, default_value_t = 0)]
    pub agent: u32,
    /// Team size (agent role) or fan-out width (leaf role).
    #[arg(long, default_value_t = 2)]
    pub agents: u32,
    /// Rounds in the plan (warm-up included).
    #[arg(long, default_value_t = 100)]
    pub rounds: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Embedded scenario whose patrol graph is used.
    #[arg(long, default_value = SCENARIO)]
    pub scenario: String,
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    #[arg(long)]
    pub spin: bool,
    #[arg(long)]
    pub all_reply: bool,
    #[arg(long, value_enum, default_value_t = Announcers::One)]
    pub announcers: Announcers,
    #[arg(long)]
    pub loss: Option<f64>,
    #[arg(long)]
    pub ack_loss: Option<f64>,
    #[arg(long)]
    pub latency: Option<String>,
    /// Decide after this long without every answer (wall clock, ms).
    #[arg(long, default_value_t = 50)]
    pub fallback_ms: u64,
}
