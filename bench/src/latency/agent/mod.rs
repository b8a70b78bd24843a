//! The latency-agent role (`patrolbench latency-agent ...`, started by the harness side in
//! [`super::drive`]): an agent process with no world and no physics that takes part in a fixed
//! series of SAUDE negotiations driven by the harness, timing every step with CLOCK_MONOTONIC
//! so records from different processes share one clock. The same role also runs the raw
//! transport peers (`--role pong|leaf`) of [`bus::raw`].
//!
//! One round (harness = the clock-only world, participant `HARNESS`):
//! 1. prepare tick `2r`: every agent builds a fresh SAUDE strategy with [`allocation::build`],
//!    places it at its start vertex of the round plan ([`super::plan::round_plan`]), warms its
//!    shortest-path tree, arms the lane of its first message (`bus::Publisher::arm`), and
//!    answers "tick done";
//! 2. go tick `2r+1`: the round's announcer (agent 0, or agent r mod N:
//!    [`super::plan::Announcers`]) calls `start` (SAUDE selects the round's task, the only
//!    never-visited target, and announces it with its own offer); the others answer through the
//!    real `on_message`; every message crosses the bus through [`agents::wire_map`] and
//!    `send_with_faults` (offers and acks on the receiver's direct lane); receivers are woken
//!    once per batch, with a hint naming the lanes to poll;
//! 3. the announcer decides as soon as every other agent answered (an offer, or a heartbeat
//!    saying "no offer"), by running its SAUDE clock to the window's deadline, and sends the
//!    ack and the "not you"s; the winner, on the ack, drives the path (arc observations with
//!    seeded noise) and broadcasts the task complete whose arc updates every receiver applies
//!    (the path-update latency);
//! 4. each agent says "done" with tick `2r+1`.
//!
//! Choices (see docs/latency.md): sim time is CLOCK_MONOTONIC in microseconds for every process
//! (injected latency is real time); the announcer skips its idle collection window once every
//! answer is in (the window is a sim-time protocol parameter, the bench measures message
//! handling and transport), with a wall-clock fallback when answers were lost; the bench tags
//! the wire `round`/`attempt` field with its round number so late messages of an earlier round
//! are recognised; follow-on negotiations SAUDE would start after a round (its next task) are
//! not sent (counted as `suppressed`): every round measures one negotiation alone; an agent
//! sleeps in a coarse wait (`bus::Waiter::wait_coarse`: no timer armed per sleep, its timeouts
//! may come up to 50 ms late) unless a delayed message is held, when it waits precisely.
//!
//! Files: `args` is the role's command line; `run` opens the ports and runs the loop (sleep,
//! coordination, harness ticks); `round` is one round's state and its steps (prepare,
//! announce, handle, decide, complete); `context` is what those steps act through (ports, ids,
//! counters, reused buffers).

mod args;
mod context;
mod round;
mod run;

use std::ffi::OsString;
use std::process::ExitCode;

use bus::raw::{RawOptions, run_fanout_leaf, run_pong};
use clap::Parser;

pub use args::LatencyAgentArgs;
pub use run::run;

/// Parse `args` (program name first) and run the role; errors go to stderr with exit code 2.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match LatencyAgentArgs::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    let raw = RawOptions { run_id: args.run_id, iterations: 0, warmup: 0, spin: args.spin };
    let result = match args.role.as_str() {
        "pong" => run_pong(&raw).map_err(|e| e.to_string()),
        "leaf" => run_fanout_leaf(&raw, args.agents as usize).map_err(|e| e.to_string()),
        "agent" => run(&args).map(|_| ()),
        other => Err(format!("--role {other}: expected agent, pong or leaf")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("latency-agent {}: error: {e}", args.agent);
            ExitCode::from(2)
        }
    }
}
