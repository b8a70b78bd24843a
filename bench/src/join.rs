//! `patrolbench join`: the other machine's half of a run started with `run --hosts ... --remote`.
//! It starts this host's bridge (connecting to the main host's), waits until the hosts see each
//! other, then starts this host's agents and supervises them until they finish (they exit on the
//! world's final tick, or when the world is gone), and stops the bridge.
//!
//! Every process it starts runs in the host's own iceoryx2 domain (`PATROLBENCH_HOST`), so a
//! `join` on the same machine as the main host (a test, or a demo) cannot see its shared memory.

use std::path::PathBuf;
use std::process::{ExitCode, Stdio};
use std::time::{Duration, Instant};

use bus::hosts::{HOST_ENV, HostPlan, MAIN_HOST};
use clap::Args;
use scenario::time::{ClockMode, SimDuration};

use crate::plan::{Method, TrialSpec};
use crate::supervise::{self, Supervisor};
use crate::trial::{self, TrialSetup};

/// The command line of `patrolbench join` (the main host's `run --remote` prints it, filled in).
#[derive(Args, Debug, Clone)]
pub struct JoinArgs {
    /// The main host's bridge endpoint, e.g. tcp/192.168.1.10:7447 (repeatable).
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// The run id printed by the main host.
    #[arg(long)]
    pub run_id: u64,
    /// This host's name in --hosts.
    #[arg(long)]
    pub host: String,
    /// The run's host plan, as given to `run --hosts`.
    #[arg(long)]
    pub hosts: String,
    /// Team size.
    #[arg(long)]
    pub agents: usize,
    /// Allocation method: saude, dtap, dtas or dtag.
    #[arg(long)]
    pub method: String,
    /// The trial's seed (printed by the main host).
    #[arg(long)]
    pub seed: u64,
    /// lockstep or `realtime[:FACTOR]`, as the main host.
    #[arg(long, default_value = "lockstep")]
    pub clock: String,
    /// This machine's copy of the run's scenario file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// This machine's copy of the run's faults.toml, if the run has faults.
    #[arg(long)]
    pub faults: Option<PathBuf>,
    /// Folder for this host's agent files and logs (created; must be new or empty).
    #[arg(long)]
    pub out: PathBuf,
    /// The run's `--set` method parameters (the harness prints them in the join command).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE", value_parser = agents::cli::parse_setting)]
    pub set: Vec<(String, String)>,
}

/// Check the options; every message names its option. Reads the files they name, writes
/// nothing ([`command`] creates `--out` after it).
fn setup(a: &JoinArgs) -> Result<(HostPlan, TrialSetup, TrialSpec), String> {
    let plan = HostPlan::parse(&a.hosts, a.agents).map_err(|e| format!("--hosts {e}"))?;
    if a.host == MAIN_HOST || !plan.has_host(&a.host) {
        return Err(format!(
            "--host {}: name one of the other hosts of --hosts ({})",
            a.host,
            plan.hosts().filter(|h| *h != MAIN_HOST).collect::<Vec<_>>().join(", ")
        ));
    }
    let method = crate::plan::parse_methods(&a.method).map_err(|e| format!("--method: {e}"))?;
    let [method]: [Method; 1] =
        method.try_into().map_err(|_| "--method: give exactly one method".to_string())?;
    let clock = ClockMode::parse(&a.clock).map_err(|e| format!("--clock: {e}"))?;
    scenario::spec::load(&a.scenario).map_err(|e| e.to_string())?;
    if let Some(f) = &a.faults
        && !f.is_file()
    {
        return Err(format!("--faults {}: no such file", f.display()));
    }
    for e in &a.connect {
        if !e.starts_with("tcp/") {
            return Err(format!("--connect {e}: expected tcp/HOST:PORT"));
        }
    }
    if a.out.exists() && std::fs::read_dir(&a.out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(format!(
            "--out {}: the folder exists and is not empty (choose a new one)",
            a.out.display()
        ));
    }
    let program =
        std::env::current_exe().map_err(|e| format!("cannot find the patrolbench executable: {e}"))?;
    let setup = TrialSetup {
        program,
        world_role: vec!["world".into()],
        agent_role: vec!["agent".into()],
        scenario_file: a.scenario.clone(),
        // the world (on the main host) decides when the run ends
        duration: SimDuration::from_secs(0),
        clock,
        faults_file: a.faults.clone(),
        kills: Vec::new(),
        wall_timeout: Duration::MAX,
        spin: false,
        // another host's agents: their broadcasts cross the bridge, not the world's relay
        relay: false,
        hosts: None,
        method_overrides: a.set.clone(),
        // the main host's harness records the trial
        record: None,
    };
    let spec = TrialSpec { method, agents: a.agents, trial: 1, seed: a.seed, dir: a.out.clone() };
    Ok((plan, setup, spec))
}

/// Run `patrolbench join`; exit 0 when every agent of this host finished cleanly.
pub fn command(a: &JoinArgs) -> ExitCode {
    let prepared = setup(a).and_then(|s| {
        std::fs::create_dir_all(&a.out).map(|()| s).map_err(|e| format!("--out {}: {e}", a.out.display()))
    });
    let (plan, setup, spec) = match prepared {
        Ok(s) => s,
        Err(e) => {
            eprintln!("patrolbench join: {e}");
            return ExitCode::from(2);
        }
    };
    match join(a, &plan, &setup, &spec) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("patrolbench join: {e}");
            ExitCode::FAILURE
        }
    }
}

fn join(a: &JoinArgs, plan: &HostPlan, setup: &TrialSetup, spec: &TrialSpec) -> Result<bool, String> {
    supervise::install_stop_handler();
    let bridge_program = crate::bridge::bridge_program()?;
    let _ = bus::cleanup::cleanup_dead_nodes_in(a.run_id, &a.host);
    let mut sup = Supervisor::new();
    let mut c = std::process::Command::new(&bridge_program);
    c.env(HOST_ENV, &a.host)
        .args(["--run-id", &a.run_id.to_string(), "--host", &a.host, "--agents", &a.agents.to_string()])
        .args(["--hosts", &plan.to_spec()])
        .arg("--out")
        .arg(&a.out);
    for e in &a.connect {
        c.args(["--connect", e]);
    }
    let log = |name: &str| trial::log_file(&a.out, name).map_err(|e| e.to_string());
    c.stdin(Stdio::null()).stdout(log("bridge")?).stderr(log("bridge.err")?);
    let bridge = format!("bridge-{}", a.host);
    sup.spawn(&bridge, &mut c).map_err(|e| format!("start {}: {e}", bridge_program.display()))?;
    eprintln!("patrolbench join: host {}: connecting to {} ...", a.host, a.connect.join(", "));
    let ready = a.out.join(format!("bridge-{}.ready", a.host));
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut ok = true;
    while !ready.is_file() {
        if let Some(event) = sup.next_exit(Duration::from_millis(50)) {
            return Err(format!(
                "{} {} before the hosts were connected (see {}/bridge.err.log)",
                event.name,
                event.exit.describe(),
                a.out.display()
            ));
        }
        if Instant::now() >= deadline || supervise::stop_requested() {
            sup.shutdown(Duration::from_secs(2));
            let _ = bus::cleanup::remove_run_in(a.run_id, &a.host);
            return Err(format!("the main host at {} did not answer within 120 s", a.connect.join(", ")));
        }
    }
    let _ = std::fs::remove_file(&ready);
    let mask = plan.agent_mask(&a.host);
    for agent in (0..a.agents).filter(|&i| mask.contains(i as u32)) {
        let mut c = trial::agent_command(setup, spec, a.run_id, agent, false, Some(plan));
        let name = format!("agent-{agent}");
        c.stdin(Stdio::null()).stdout(log(&name)?).stderr(log(&format!("{name}.err"))?);
        sup.spawn(&name, &mut c).map_err(|e| e.to_string())?;
    }
    eprintln!(
        "patrolbench join: host {}: connected; agents {:?} running",
        a.host,
        plan.participants_on(&a.host)
    );
    while sup.running().any(|r| r.name != bridge) && !supervise::stop_requested() {
        if let Some(event) = sup.next_exit(Duration::from_millis(200))
            && !event.exit.is_ok()
        {
            eprintln!("patrolbench join: {} (pid {}) {}", event.name, event.pid, event.exit.describe());
            ok = false;
        }
    }
    sup.signal(&bridge, libc::SIGTERM, false);
    let until = Instant::now() + Duration::from_secs(5);
    while sup.is_running(&bridge) && Instant::now() < until {
        if let Some(event) = sup.next_exit(Duration::from_millis(100))
            && !event.exit.is_ok()
        {
            eprintln!("patrolbench join: {} {}", event.name, event.exit.describe());
        }
    }
    for event in sup.shutdown(Duration::from_secs(2)) {
        eprintln!("patrolbench join: {} had to be stopped: {}", event.name, event.exit.describe());
        ok = false;
    }
    let _ = bus::cleanup::cleanup_dead_nodes_in(a.run_id, &a.host);
    let left = bus::cleanup::remove_run_in(a.run_id, &a.host).map_err(|e| e.to_string())?;
    if !left.is_empty() {
        eprintln!("patrolbench join: shared memory left behind: {left:?}");
        ok = false;
    }
    eprintln!("patrolbench join: host {}: done; agent files in {}", a.host, a.out.display());
    Ok(ok)
}
