//! The round plan of a latency run: who announces each negotiation, which task, where every
//! agent stands. The harness ([`super::drive`]) and every latency agent ([`super::agent`])
//! derive it alike from the run's options, so no plan crosses a process boundary.

use allocation::graph::CsrGraph;
use allocation::paths::ShortestPaths;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The embedded scenario whose patrol graph the latency team negotiates on.
pub const SCENARIO: &str = "cumberland";

/// What one round is: who announces, which task, where everyone stands.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoundPlan {
    pub announcer: u32,
    pub task: u32,
    pub starts: Vec<u32>,
}

/// Who announces the bench's negotiations.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Announcers {
    /// Agent 0 announces every round: the shape of the raw fan-out it is compared with (one
    /// publisher, the others reply), so the ratio measures the stack, not cache warmth.
    #[default]
    One,
    /// Round r's announcer is agent r mod N: each agent's broadcast publisher, and each lane
    /// to a given announcer, is used once every N rounds and is cold in shared memory when it
    /// is (the raw fan-out's root is never cold; see docs/latency.md).
    Rotate,
}

impl Announcers {
    /// Round `r`'s announcer in a team of `team`.
    pub fn of_round(self, r: u32, team: u32) -> u32 {
        match self {
            Announcers::One => 0,
            Announcers::Rotate => r % team,
        }
    }
}

/// The round plan every process derives alike from `(seed, rounds, team, announcers)`;
/// starts are seeded random vertices; the task is never where the announcer stands, and in the
/// default mode some other agent is strictly closer to it than the announcer (so the round has
/// a winner to acknowledge) whenever one of 64 draws allows it.
pub fn round_plan(
    graph: &CsrGraph,
    team: u32,
    rounds: u32,
    seed: u64,
    announcers: Announcers,
) -> Vec<RoundPlan> {
    let n = graph.vertex_count() as u32;
    let (reversed, _) = graph.reversed();
    let mut to_task = ShortestPaths::new(graph.vertex_count());
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x006c_6174_656e_6379);
    (0..rounds)
        .map(|r| {
            let announcer = announcers.of_round(r, team);
            let mut plan = RoundPlan { announcer, task: 0, starts: Vec::new() };
            for _ in 0..64 {
                plan.starts = (0..team).map(|_| rng.random_range(0..n)).collect();
                let mine = plan.starts[announcer as usize];
                plan.task = (mine + rng.random_range(1..n.max(2))) % n;
                to_task.compute(&reversed, plan.task);
                let d_a = to_task.dist(mine);
                let others = plan.starts.iter().enumerate().filter(|&(j, _)| j as u32 != announcer);
                if others.map(|(_, &s)| to_task.dist(s)).any(|d| d < d_a) {
                    break;
                }
            }
            plan
        })
        .collect()
}
