//! Raw iceoryx2 round-trip baseline between two processes.
//!
//! `cargo run --release -p bus --example pingpong -- --iterations N [--spin]` spawns itself as
//! the echo peer and prints p50/p90/p99/p99.9/max of the round trip in microseconds.
//! `--fanout N` measures instead the time until N leaf processes all replied to one sample.

use std::process::{Child, Command, ExitCode};

use bus::raw::{Percentiles, RawOptions, run_fanout_leaf, run_fanout_root, run_ping, run_pong};
use clap::Parser;

#[derive(Parser, Debug)]
#[command(about = "Raw iceoryx2 ping-pong (or fan-out) round trip between processes")]
struct Args {
    /// Measured round trips.
    #[arg(long, default_value_t = 10_000)]
    iterations: u64,
    /// Round trips before measuring.
    #[arg(long, default_value_t = 100)]
    warmup: u64,
    /// Busy-poll instead of blocking on events (burns a core on each side).
    #[arg(long)]
    spin: bool,
    /// Fan out to this many leaf processes instead of one echo peer.
    #[arg(long)]
    fanout: Option<usize>,
    /// Internal: run as the peer (`pong` or `leaf`) of run `--run`.
    #[arg(long, hide = true)]
    peer: Option<String>,
    #[arg(long, hide = true)]
    run: Option<u64>,
}

fn spawn_peer(role: &str, run: u64, args: &Args) -> std::io::Result<Child> {
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["--peer", role, "--run", &run.to_string()]);
    if let Some(n) = args.fanout {
        cmd.args(["--fanout", &n.to_string()]);
    }
    if args.spin {
        cmd.arg("--spin");
    }
    cmd.spawn()
}

fn main() -> ExitCode {
    let args = Args::parse();
    let run = args.run.unwrap_or_else(|| u64::from(std::process::id()) << 8);
    let options =
        RawOptions { run_id: run, iterations: args.iterations, warmup: args.warmup, spin: args.spin };
    let leaves = args.fanout.unwrap_or(1);
    if let Some(role) = &args.peer {
        let r = match role.as_str() {
            "pong" => run_pong(&options),
            "leaf" => run_fanout_leaf(&options, leaves),
            _ => {
                eprintln!("pingpong: unknown peer role '{role}'");
                return ExitCode::from(2);
            }
        };
        return match r {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("pingpong peer: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let role = if args.fanout.is_some() { "leaf" } else { "pong" };
    let mut children = Vec::new();
    for _ in 0..leaves {
        match spawn_peer(role, run, &args) {
            Ok(c) => children.push(c),
            Err(e) => {
                eprintln!("pingpong: cannot spawn the peer: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let result = match args.fanout {
        Some(n) => run_fanout_root(&options, n),
        None => run_ping(&options),
    };
    for mut c in children {
        let _ = c.wait();
    }
    if let Err(e) = bus::cleanup::remove_run(run) {
        eprintln!("pingpong: cleanup: {e}");
    }
    match result {
        Ok(h) => {
            let mode = if args.spin { "spin" } else { "event-driven" };
            match args.fanout {
                Some(n) => println!("raw iceoryx2 fan-out to {n} processes, all replies ({mode})"),
                None => println!("raw iceoryx2 ping-pong round trip ({mode})"),
            }
            println!("{}", Percentiles::from_nanos(&h).table());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pingpong: {e}");
            ExitCode::FAILURE
        }
    }
}
