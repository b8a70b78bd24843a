//! `patrolbench-bridge`: the command line of one host's bridge.

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

use bus::hosts::{HostPlan, MAIN_HOST, local_host};
use clap::Parser;

use crate::run::{BridgeOptions, run};

/// Forward one host's patrolbench bus to the run's other hosts over Zenoh.
///
/// Run one per host (`patrolbench-bridge --wire-fingerprint` prints the wire layout's
/// fingerprint, which every bridge of a run and the harness must share). The host's iceoryx2 domain is the machine's own (or, for simulated hosts on
/// one machine, the one named by PATROLBENCH_HOST, which must match --host).
#[derive(Parser, Debug)]
#[command(name = "patrolbench-bridge", version)]
struct Args {
    /// The run id shared by every process of the run, on every host.
    #[arg(long)]
    run_id: u64,
    /// This bridge's host: `main` (the world's) or one named in --hosts.
    #[arg(long)]
    host: String,
    /// Team size.
    #[arg(long)]
    agents: usize,
    /// Agents away from the main host: HOST:AGENTS[;HOST:AGENTS...], e.g. b:2,3.
    #[arg(long)]
    hosts: String,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint of another host's bridge (repeatable), e.g. tcp/192.168.1.10:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// Folder for bridge-<host>.json and bridge-<host>.ready.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Run with `args` (program name first); returns the exit code.
pub fn main_with_args(args: impl IntoIterator<Item = OsString>) -> i32 {
    let args: Vec<OsString> = args.into_iter().collect();
    // The harness asks this before it starts a bridge: both must share one wire layout.
    if args.get(1).is_some_and(|a| a == "--wire-fingerprint") {
        println!("{:016x}", bus::wire::layout_fingerprint());
        return 0;
    }
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    match options(args).and_then(|o| run(&o).map(|r| (o, r))) {
        Ok((o, r)) => {
            eprintln!(
                "bridge {}: stopped ({}); sent {:?}, received {:?}",
                o.host, r.exit, r.sent, r.received
            );
            0
        }
        Err(e) => {
            eprintln!("patrolbench-bridge: {e}");
            1
        }
    }
}

fn options(args: Args) -> Result<BridgeOptions, String> {
    if !(1..=bus::wire::MAX_TEAM).contains(&args.agents) {
        return Err(format!("--agents {}: must be 1..={}", args.agents, bus::wire::MAX_TEAM));
    }
    let plan = HostPlan::parse(&args.hosts, args.agents).map_err(|e| format!("--hosts {e}"))?;
    if !plan.has_host(&args.host) {
        return Err(format!(
            "--host {}: not one of the hosts ({})",
            args.host,
            plan.hosts().collect::<Vec<_>>().join(", ")
        ));
    }
    let domain = local_host();
    if domain != MAIN_HOST && domain != args.host {
        return Err(format!(
            "--host {} but {}={domain}: a bridge must run in its own host's domain",
            args.host,
            bus::hosts::HOST_ENV
        ));
    }
    if args.listen.is_empty() && args.connect.is_empty() {
        return Err("give --listen, --connect or both: a bridge with neither reaches nobody".into());
    }
    for e in args.listen.iter().chain(&args.connect) {
        if !e.starts_with("tcp/") {
            return Err(format!("endpoint '{e}': only tcp/HOST:PORT endpoints are built in"));
        }
    }
    if let Some(dir) = &args.out
        && !dir.is_dir()
    {
        return Err(format!("--out {}: not a folder", dir.display()));
    }
    Ok(BridgeOptions {
        run_id: args.run_id,
        host: args.host,
        plan,
        listen: args.listen,
        connect: args.connect,
        out: args.out,
        idle_exit: Duration::from_secs(3),
    })
}
