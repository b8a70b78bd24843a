//! `patrolbench run`'s options as parsed (`RunArgs`) and their resolution into a run's
//! configuration.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use clap::Args;
use scenario::faults::FaultConfig;
use scenario::time::{SimDuration, parse_duration};

use crate::plan::{self, Method};
use crate::presets::{self, Experiment};
use crate::run::RunConfig;
use crate::trial::{self, ClockMode, KillSpec, KillTarget};

#[derive(Args, Debug, Clone)]
pub(crate) struct RunArgs {
    /// A preset (see `patrolbench presets`). [default: default]
    #[arg(long, conflicts_with = "scenario")]
    pub(crate) preset: Option<String>,
    /// A scenario file (TOML); its [experiment] table gives the defaults of the options below.
    /// [default: none: the preset runs]
    #[arg(long)]
    pub(crate) scenario: Option<PathBuf>,
    /// Methods, comma-separated: saude,dtap,dtas,dtag. [default: [experiment] methods, else all four]
    #[arg(long)]
    pub(crate) methods: Option<String>,
    /// Team size(s), comma-separated, e.g. 2,4,6.
    /// [default: [experiment] agents, else the scenario's robots, at most 4]
    #[arg(long)]
    pub(crate) agents: Option<String>,
    /// Trials per method and team size. [default: [experiment] trials, else 1]
    #[arg(long)]
    pub(crate) trials: Option<u32>,
    /// Simulated duration of each trial (s, m, h suffixes).
    /// [default: [experiment] duration, else the scenario's]
    #[arg(long)]
    pub(crate) duration: Option<String>,
    /// Run seed (trial seeds derive from it). [default: the scenario's seed]
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// lockstep, realtime or realtime:FACTOR. [default: [experiment] clock, else lockstep]
    #[arg(long)]
    pub(crate) clock: Option<String>,
    /// Loss probability of every coordination message. [default: [experiment] loss, else 0]
    #[arg(long)]
    pub(crate) loss: Option<f64>,
    /// Loss probability of acknowledgements only. [default: [experiment] ack_loss, else 0]
    #[arg(long)]
    pub(crate) ack_loss: Option<f64>,
    /// Latency of coordination messages: `DUR[:JITTER]` (sim time), e.g. 200ms:100ms.
    /// [default: [experiment] latency, else none]
    #[arg(long)]
    pub(crate) latency: Option<String>,
    /// Bursty loss of every coordination message (Gilbert-Elliott): P:MEAN_BURST, e.g. 0.3:5
    /// (long-run loss rate P, bursts of MEAN_BURST messages on average).
    /// [default: [experiment] burst_loss, else none]
    #[arg(long)]
    pub(crate) burst_loss: Option<String>,
    /// Probability that a coordination message is delivered twice.
    /// [default: [experiment] duplicate, else 0]
    #[arg(long)]
    pub(crate) duplicate: Option<f64>,
    /// Probability that a coordination message is held back behind later ones.
    /// [default: [experiment] reorder, else 0]
    #[arg(long)]
    pub(crate) reorder: Option<f64>,
    /// Cut agents off from the rest of the team for a while: AGENTS@FROM-UNTIL, e.g. 0,1@5m-10m
    /// (repeatable). [default: [experiment] partition, else none]
    #[arg(long)]
    pub(crate) partition: Vec<String>,
    /// SIGKILL an agent at a sim time, optionally restarting it: AGENT@TIME[:RESTART_AT]; or
    /// the world: world@TIME (repeatable). [default: [experiment] kill, else none]
    #[arg(long)]
    pub(crate) kill: Vec<String>,
    /// Run agents on other hosts: HOST:AGENTS[;HOST:AGENTS...], e.g. b:2,3. On this machine each
    /// host is its own iceoryx2 domain with its own bridge (patrolbench-bridge), the bridges
    /// connected by Zenoh over loopback TCP; the world and unlisted agents stay on `main`.
    /// [default: [experiment] hosts, else every process on this host]
    #[arg(long)]
    pub(crate) hosts: Option<String>,
    /// Hosts of --hosts that are other machines (comma-separated): the harness prints the
    /// `patrolbench join` command to run on each and waits for them (one trial only).
    /// [default: none: every host is this machine]
    #[arg(long, requires = "hosts")]
    pub(crate) remote: Option<String>,
    /// Zenoh endpoint the main host's bridge listens on, e.g. tcp/0.0.0.0:7447 (give one other
    /// machines can reach with --remote). [default: a free loopback port]
    #[arg(long, requires = "hosts")]
    pub(crate) listen: Option<String>,
    /// Run one experiment per fault level: FAULT=L1,L2,... with FAULT one of ack-loss, loss,
    /// duplicate, reorder, burst-loss (mean burst 5), e.g. ack-loss=0,0.1,0.3,0.5,0.9, or a
    /// numeric method parameter SECTION.KEY (e.g. saude.utility_cost_weight=0.5,1,2). Each
    /// level goes into OUT/FAULT-LEVEL/; OUT gets sweep.json and sweep.svg.
    /// [default: none: one experiment]
    #[arg(long)]
    pub(crate) sweep: Option<String>,
    /// Set a method parameter over the scenario's [methods.*] tables: SECTION.KEY=VALUE, e.g.
    /// saude.capability_weight_m=0 (repeatable; sections saude, dtap, dtas, dtag, interference;
    /// a wrong key lists the valid ones; docs/fidelity.md has them all).
    /// [default: none: the scenario's [methods.*] tables]
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE", value_parser = agents::cli::parse_setting)]
    pub(crate) set: Vec<(String, String)>,
    /// Output folder. [default: runs/run-SECONDS-N, a new folder]
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Trials run at the same time.
    /// [default: 2 on machines with 2 or more cores, else 1]
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// No progress line. [default: off: a progress line on stderr]
    #[arg(long)]
    pub(crate) quiet: bool,
    /// How the agents' broadcasts travel in a lockstep run with every agent on this host:
    /// relayed (the world copies each control tick's broadcasts onto one board in shared memory
    /// that every agent reads) or direct (each agent reads a queue per team mate). The results
    /// are the same byte for byte; relayed costs a large team less CPU and memory
    /// (docs/performance.md). A realtime clock or --hosts is always direct.
    #[arg(long, default_value = "relayed", value_parser = ["relayed", "direct"])]
    pub(crate) broadcasts: String,
    /// Record each trial into trials/<trial>/run.mcap (Foxglove and Lichtblick open it): off,
    /// light (everything but range scans) or full (with every robot's scans at 2 Hz).
    #[arg(long, default_value = "light", value_parser = recorder::RecordMode::parse)]
    pub(crate) record: recorder::RecordMode,
    /// Serve the run live over the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1) at
    /// ADDR: PORT, IP:PORT or localhost:PORT (no host names; a non-loopback IP is served with a
    /// warning). No TLS, no authentication: anyone who reaches the address can watch. The same
    /// channels as the recording, trials one at a time; a lockstep clock becomes realtime:4
    /// (an explicit --clock wins). Open it in Foxglove (Open connection -> Foxglove WebSocket ->
    /// ws://ADDR) or Lichtblick. [default: off; ADDR: 127.0.0.1:8765]
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765",
          conflicts_with = "sweep", value_parser = recorder::serve::parse_addr)]
    pub(crate) live: Option<SocketAddr>,
}

/// A command-line problem: one message naming the option, exit code 2.
#[derive(Debug, PartialEq)]
pub(crate) struct UsageError(pub(crate) String);

fn usage(msg: impl Into<String>) -> UsageError {
    UsageError(msg.into())
}

/// What resolution needs from outside the arguments, gathered before it so that [`resolve`]
/// itself does no I/O and a test can give it any environment.
pub(crate) struct RunEnv<'a> {
    /// The program run in the world and agent roles (this executable).
    pub(crate) program: Result<PathBuf, String>,
    /// CPUs available to this process (the default of `--jobs`).
    pub(crate) cores: usize,
    /// The command line, recorded in summary.json.
    pub(crate) created_by: String,
    /// Finds (and checks) the bridge program; called only when the run has `--hosts`.
    pub(crate) bridge_program: &'a dyn Fn() -> Result<PathBuf, String>,
}

impl RunEnv<'static> {
    /// This process's environment.
    pub(crate) fn current() -> Self {
        RunEnv {
            program: std::env::current_exe()
                .map_err(|e| format!("cannot find the patrolbench executable: {e}")),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            created_by: std::iter::once("patrolbench".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" "),
            bridge_program: &crate::bridge::bridge_program,
        }
    }
}

/// The scenario a run names, read before resolution: a user's file from disk, or an embedded
/// preset parsed from memory as it will be written into the run folder.
pub(crate) struct ScenarioInput {
    /// Where the world and agents will load the scenario from.
    pub(crate) file: PathBuf,
    /// The file messages about the scenario name: the user's `--scenario`, else `file`.
    pub(crate) named: PathBuf,
    /// The scenario file's text, for its `[experiment]` table.
    pub(crate) text: String,
    pub(crate) scenario: scenario::spec::Scenario,
    /// The preset to write into the run folder (at `file`) before the run starts.
    pub(crate) preset: Option<&'static presets::Preset>,
    /// A `--scenario` run's files as read, to write into the run folder (path there, bytes).
    pub(crate) copies: Vec<(PathBuf, Vec<u8>)>,
    /// Why the copy cannot re-run on its own, if so (an absolute path in the scenario).
    pub(crate) copy_warnings: Vec<String>,
}

/// A resolved `run`: its configuration, the preset files to write and the scenario check's
/// warnings to show.
pub(crate) struct ResolvedRun {
    pub(crate) config: RunConfig,
    pub(crate) preset: Option<&'static presets::Preset>,
    /// A `--scenario` run's files, written under the run folder's `scenario/`.
    pub(crate) copies: Vec<(PathBuf, Vec<u8>)>,
    pub(crate) warnings: Vec<String>,
}

/// Resolve `run`'s options, show the warnings and create the run folder: the whole of `run`'s
/// start-up before any process starts. A mistyped option leaves nothing behind.
pub(crate) fn resolve_run(a: &RunArgs) -> Result<RunConfig, UsageError> {
    let out = a.out.clone().unwrap_or_else(default_out);
    check_out_is_new(&out)?;
    let input = read_scenario(a, &out)?;
    let mut run = resolve(a, input, out, &RunEnv::current())?;
    for w in &run.warnings {
        eprintln!("patrolbench run: warning: {w}");
    }
    // Listening before the folder exists: a port in use leaves nothing behind.
    if let Some(live) = &mut run.config.live {
        crate::recording::start_live(live).map_err(|e| usage(format!("--live {e}")))?;
    }
    create_run_folder(&run)?;
    Ok(run.config)
}

/// `--out` must be a new or empty folder.
pub(crate) fn check_out_is_new(out: &Path) -> Result<(), UsageError> {
    if out.exists() && std::fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(usage(format!(
            "--out {}: the folder exists and is not empty (choose a new one)",
            out.display()
        )));
    }
    Ok(())
}

/// Read the scenario `--scenario` names, or parse `--preset`'s (default: `default`) from the
/// embedded files as if it were already written under `out/scenario`. Either way the run loads
/// its scenario from `out/scenario`, so the run folder holds the exact files it ran.
pub(crate) fn read_scenario(a: &RunArgs, out: &Path) -> Result<ScenarioInput, UsageError> {
    if let Some(file) = &a.scenario {
        return read_user_scenario(file, out);
    }
    let name = a.preset.as_deref().unwrap_or("default");
    let p = presets::find(name).ok_or_else(|| usage(presets::unknown_preset("--preset", name)))?;
    let (embedded, text) =
        presets::preset_text(p).map_err(|e| usage(format!("--out {}: {e}", out.display())))?;
    let root = out.join("scenario");
    let file = root.join(embedded.toml);
    let source =
        PresetSource { root: scenario::source::normalise(&root), toml: &file, text: &text, embedded };
    let scenario = scenario::spec::parse(&source, &text, &file).map_err(|e| usage(e.to_string()))?;
    Ok(ScenarioInput {
        named: file.clone(),
        file,
        text,
        scenario,
        preset: Some(p),
        copies: Vec::new(),
        copy_warnings: Vec::new(),
    })
}

/// `--scenario FILE`: read it and every file it names from disk (recording each), then parse
/// it again from those bytes as copies under `out/scenario/`, laid out as they are relative
/// to the folder that holds them all, so `run --scenario OUT/scenario/...toml` re-runs it.
fn read_user_scenario(file: &Path, out: &Path) -> Result<ScenarioInput, UsageError> {
    let text =
        std::fs::read_to_string(file).map_err(|e| usage(format!("--scenario {}: {e}", file.display())))?;
    let recorder = Recorder::default();
    scenario::spec::parse(&recorder, &text, file).map_err(|e| usage(e.to_string()))?;
    let absolute = |p: &Path| scenario::source::normalise(&std::path::absolute(p).unwrap_or(p.to_path_buf()));
    let toml = absolute(file);
    let mut read: Vec<(PathBuf, Vec<u8>)> = vec![(toml.clone(), text.clone().into_bytes())];
    for (p, bytes) in recorder.read.into_inner() {
        let p = absolute(&p);
        if !read.iter().any(|(q, _)| *q == p) {
            read.push((p, bytes));
        }
    }
    let root = common_folder(read.iter().map(|(p, _)| p.as_path()));
    let copy_root = out.join("scenario");
    let into_copy = |p: &Path| copy_root.join(p.strip_prefix(&root).unwrap_or(p));
    let copies: Vec<(PathBuf, Vec<u8>)> = read.iter().map(|(p, b)| (into_copy(p), b.clone())).collect();
    let copy_toml = into_copy(&toml);
    let source = CopySource { files: &copies };
    let scenario = scenario::spec::parse(&source, &text, &copy_toml).map_err(|e| usage(e.to_string()))?;
    // A file named by an absolute path is read from there even by the copy: say so.
    let copy_warnings = absolute_paths(&text)
        .map(|p| {
            format!(
                "--scenario {}: names {p} by an absolute path; the run folder holds a copy, but re-running from it reads {p} again",
                file.display()
            )
        })
        .collect();
    Ok(ScenarioInput {
        file: copy_toml,
        named: file.to_path_buf(),
        text,
        scenario,
        preset: None,
        copies,
        copy_warnings,
    })
}

/// Quoted absolute paths in a scenario's text (the fields that name files).
fn absolute_paths(text: &str) -> impl Iterator<Item = String> + '_ {
    text.lines().filter_map(|line| {
        let line = line.split('#').next().unwrap_or("");
        let (_, value) = line.split_once('=')?;
        let v = value.trim().trim_matches(|c| c == '"' || c == '\'');
        (v.starts_with('/') && Path::new(v).extension().is_some()).then(|| v.to_string())
    })
}

/// The deepest folder that holds every path.
fn common_folder<'a>(paths: impl Iterator<Item = &'a Path>) -> PathBuf {
    let mut common: Option<PathBuf> = None;
    for p in paths {
        let folder = p.parent().unwrap_or(Path::new("/"));
        common = Some(match common {
            None => folder.to_path_buf(),
            Some(c) => c.ancestors().find(|a| folder.starts_with(a)).unwrap_or(Path::new("/")).to_path_buf(),
        });
    }
    common.unwrap_or_default()
}

/// The file system, remembering every file read and its bytes.
#[derive(Default)]
struct Recorder {
    read: std::cell::RefCell<Vec<(PathBuf, Vec<u8>)>>,
}

impl scenario::source::FileSource for Recorder {
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        let bytes = std::fs::read(path)?;
        self.read.borrow_mut().push((path.to_path_buf(), bytes.clone()));
        Ok(bytes)
    }
}

/// The copies a `--scenario` run will write, read from memory; anything else (a file named by
/// an absolute path) from disk.
struct CopySource<'a> {
    files: &'a [(PathBuf, Vec<u8>)],
}

impl scenario::source::FileSource for CopySource<'_> {
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        let path = scenario::source::normalise(path);
        match self.files.iter().find(|(p, _)| scenario::source::normalise(p) == path) {
            Some((_, b)) => Ok(b.clone()),
            None => std::fs::read(&path),
        }
    }
}

/// A preset's files where [`presets::write_preset`] will put them: its scenario file with the
/// `[experiment]` table appended, the rest the embedded bytes.
struct PresetSource<'a> {
    root: PathBuf,
    toml: &'a Path,
    text: &'a str,
    embedded: &'static scenario::embedded::EmbeddedScenario,
}

impl scenario::source::FileSource for PresetSource<'_> {
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        let path = scenario::source::normalise(path);
        if path == scenario::source::normalise(self.toml) {
            return Ok(self.text.as_bytes().to_vec());
        }
        match path.strip_prefix(&self.root) {
            Ok(inside) => self.embedded.read(inside),
            Err(_) => Err(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("{} is not among the preset's files", path.display()),
            )),
        }
    }
}

/// Create the run folder and write the preset's scenario files into it. On an error, remove
/// the folder if this call created it.
pub(crate) fn create_run_folder(run: &ResolvedRun) -> Result<(), UsageError> {
    let out = &run.config.out;
    let existed = out.exists();
    let written = std::fs::create_dir_all(out).map_err(|e| usage(format!("--out {}: {e}", out.display())));
    let written = written.and_then(|()| match run.preset {
        None => write_copies(&run.copies).map_err(|e| usage(format!("--out {}: {e}", out.display()))),
        Some(p) => presets::write_preset(p, &out.join("scenario"))
            .map(|path| debug_assert_eq!(path, run.config.scenario_file))
            .map_err(|e| usage(format!("--out {}: {e}", out.display()))),
    });
    if written.is_err() && !existed {
        let _ = std::fs::remove_dir_all(out);
    }
    written
}

fn write_copies(copies: &[(PathBuf, Vec<u8>)]) -> std::io::Result<()> {
    for (path, bytes) in copies {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(path, bytes)?;
    }
    Ok(())
}

/// Resolve `run`'s options against the scenario and its `[experiment]` table (options win):
/// pure, every bad value named by its option or the file and field it came from.
pub(crate) fn resolve(
    a: &RunArgs,
    input: ScenarioInput,
    out: PathBuf,
    env: &RunEnv,
) -> Result<ResolvedRun, UsageError> {
    let ScenarioInput { file: scenario_file, named, text, scenario, preset, copies, copy_warnings } = input;
    let file = named.display().to_string();
    let exp: Experiment = presets::experiment_of(&text, &file).map_err(usage)?;
    let methods = methods(a, &exp, &file)?;
    let team_sizes = team_sizes(a, &exp, &scenario, &file)?;
    let trials = a.trials.or(exp.trials).unwrap_or(1);
    if trials == 0 || trials > 1000 {
        return Err(usage(format!("--trials {trials}: must be between 1 and 1000")));
    }
    let duration = duration(a, &exp, &scenario, &file)?;
    let clock_text = a.clock.clone().or(exp.clock.clone()).unwrap_or_else(|| "lockstep".into());
    let clock = ClockMode::parse(&clock_text).map_err(|e| usage(format!("--clock: {e}")))?;
    let (clock, live, live_warning) = live_view(a, clock)?;
    let faults = faults(a, &exp, &scenario)?;
    let kills = kills(a, &exp, &team_sizes, duration)?;
    let hosts = hosts(a, &exp, &team_sizes, methods.len() * team_sizes.len() > 1 || trials > 1, &kills, env)?;
    check_bridge_kills(&kills, hosts.as_ref(), &team_sizes)?;
    check_partitions(&faults, &team_sizes)?;
    let jobs = match live {
        Some(_) => 1,
        None => a.jobs.unwrap_or(if env.cores >= 2 { 2 } else { 1 }),
    };
    if jobs == 0 || jobs > 16 {
        return Err(usage(format!("--jobs {jobs}: must be between 1 and 16")));
    }
    let mut warnings = check_scenario(a, &exp, &scenario, &team_sizes, duration)?;
    warnings.extend(copy_warnings);
    warnings.extend(live_warning);
    let program = env.program.clone().map_err(usage)?;
    let seed = a.seed.unwrap_or(scenario.seed);
    let params = allocation::method_params::MethodParams::from_scenario(&scenario, &a.set)
        .map_err(|e| usage(e.to_string()))?;
    let config = RunConfig {
        scenario_file,
        scenario,
        methods,
        team_sizes,
        trials,
        seed,
        duration,
        clock,
        faults,
        kills,
        hosts,
        out,
        jobs,
        progress: !a.quiet,
        created_by: env.created_by.clone(),
        program,
        method_overrides: a.set.clone(),
        params,
        record: a.record,
        live,
        relay_broadcasts: a.broadcasts == "relayed",
    };
    Ok(ResolvedRun { config, preset, copies, warnings })
}

/// `--live`: the clock it runs at, its part of the run (the server is started later, by
/// [`resolve_run`]) and a warning. A lockstep clock from the scenario or the default becomes
/// [`crate::recording::LIVE_FACTOR`] times real time; an explicit `--clock` wins, and
/// `--clock lockstep` is kept with a warning (it is a deliberate choice: the stream then goes as
/// fast as the machine runs). The viewer sees one trial at a time, so trials run one at a time.
#[allow(clippy::type_complexity)]
fn live_view(
    a: &RunArgs,
    clock: ClockMode,
) -> Result<(ClockMode, Option<crate::recording::Live>, Option<String>), UsageError> {
    let Some(addr) = a.live else { return Ok((clock, None, None)) };
    if a.record == recorder::RecordMode::Off {
        return Err(usage("--live serves what the trials record: it cannot run with --record off"));
    }
    if let Some(n) = a.jobs.filter(|&n| n > 1) {
        return Err(usage(format!("--jobs {n}: with --live trials run one at a time (one view)")));
    }
    let (clock, throttled, warning) = match (clock, a.clock.is_some()) {
        (ClockMode::Lockstep, false) => (ClockMode::Realtime(crate::recording::LIVE_FACTOR), true, None),
        (ClockMode::Lockstep, true) => (
            clock,
            false,
            Some(
                "--clock lockstep with --live: the run goes as fast as the machine allows \
                 (hundreds of times real time); for a watchable run give --clock realtime:FACTOR"
                    .to_string(),
            ),
        ),
        (realtime, _) => (realtime, false, None),
    };
    Ok((clock, Some(crate::recording::Live { addr, throttled, server: None }), warning))
}

/// `--methods`, else `[experiment] methods`, else all four.
fn methods(a: &RunArgs, exp: &Experiment, file: &str) -> Result<Vec<Method>, UsageError> {
    match (&a.methods, &exp.methods) {
        (Some(m), _) => plan::parse_methods(m).map_err(|e| usage(format!("--methods: {e}"))),
        (None, Some(list)) => plan::parse_methods(&list.join(","))
            .map_err(|e| usage(format!("{file}: [experiment] methods: {e}"))),
        (None, None) => Ok(Method::ALL.to_vec()),
    }
}

/// `--agents`, else `[experiment] agents`, else the scenario's robots (at most 4). Teams larger
/// than the scenario's robot list repeat it (see `Scenario::robot_for`).
fn team_sizes(
    a: &RunArgs,
    exp: &Experiment,
    scenario: &scenario::spec::Scenario,
    file: &str,
) -> Result<Vec<usize>, UsageError> {
    let max_team = bus::wire::MAX_TEAM;
    match (&a.agents, &exp.agents) {
        (Some(t), _) => plan::parse_team_sizes(t, max_team).map_err(|e| {
            usage(format!("--agents: {e} (the scenario defines {} robots)", scenario.robots.len()))
        }),
        (None, Some(list)) => {
            let text = list.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(",");
            plan::parse_team_sizes(&text, max_team)
                .map_err(|e| usage(format!("{file}: [experiment] agents: {e}")))
        }
        (None, None) => Ok(vec![scenario.robots.len().min(4)]),
    }
}

/// `--duration`, else `[experiment] duration`, else the scenario's; at least 1 s.
fn duration(
    a: &RunArgs,
    exp: &Experiment,
    scenario: &scenario::spec::Scenario,
    file: &str,
) -> Result<SimDuration, UsageError> {
    let duration = match (&a.duration, &exp.duration) {
        (Some(d), _) => parse_duration(d).map_err(|e| usage(format!("--duration: {e}")))?,
        (None, Some(d)) => {
            parse_duration(d).map_err(|e| usage(format!("{file}: [experiment] duration: {e}")))?
        }
        (None, None) => scenario.duration,
    };
    if duration < SimDuration::from_secs(1) {
        return Err(usage("--duration: a trial must last at least 1 s of sim time"));
    }
    Ok(duration)
}

/// The fault options (each over its `[experiment]` field) merged over the scenario's
/// `[faults]`, validated.
fn faults(
    a: &RunArgs,
    exp: &Experiment,
    scenario: &scenario::spec::Scenario,
) -> Result<FaultConfig, UsageError> {
    let options = FaultConfig::from_options(
        a.loss.or(exp.loss),
        a.ack_loss.or(exp.ack_loss),
        a.latency.as_deref().or(exp.latency.as_deref()),
    )
    .map_err(|e| usage(e.to_string()))?;
    let options = with_more_fault_options(a, exp, options).map_err(usage)?;
    let faults = presets::merge_faults(scenario.faults.as_ref(), options);
    faults.validate().map_err(|e| usage(e.to_string()))?;
    Ok(faults)
}

/// The fault options beyond `--loss`, `--ack-loss` and `--latency` (or their `[experiment]`
/// fields), appended as further rules.
fn with_more_fault_options(
    a: &RunArgs,
    exp: &Experiment,
    mut faults: FaultConfig,
) -> Result<FaultConfig, String> {
    if let Some(text) = a.burst_loss.as_deref().or(exp.burst_loss.as_deref()) {
        faults.rules.push(presets::burst_loss_rule(text)?);
    }
    if let Some(p) = a.duplicate.or(exp.duplicate) {
        faults.rules.push(presets::probability_rule("duplicate", p)?);
    }
    if let Some(p) = a.reorder.or(exp.reorder) {
        faults.rules.push(presets::probability_rule("reorder", p)?);
    }
    let partitions =
        if a.partition.is_empty() { exp.partition.clone().unwrap_or_default() } else { a.partition.clone() };
    for text in &partitions {
        faults.rules.push(presets::partition_rule(text)?);
    }
    Ok(faults)
}

/// `--kill` (else `[experiment] kill`): each agent in the smallest team, each before the end.
fn kills(
    a: &RunArgs,
    exp: &Experiment,
    team_sizes: &[usize],
    duration: SimDuration,
) -> Result<Vec<KillSpec>, UsageError> {
    let kill_texts: Vec<String> =
        if a.kill.is_empty() { exp.kill.clone().unwrap_or_default() } else { a.kill.clone() };
    let smallest = team_sizes.iter().copied().min().unwrap_or(0);
    let mut kills = Vec::new();
    for k in &kill_texts {
        let spec = KillSpec::parse(k).map_err(|e| usage(format!("--kill {e}")))?;
        if let KillTarget::Agent(agent) = spec.target
            && agent >= smallest
        {
            return Err(usage(format!("--kill {k}: agent {agent} does not exist in a team of {smallest}")));
        }
        if spec.at >= duration {
            return Err(usage(format!("--kill {k}: the kill time is after the end of the trial")));
        }
        kills.push(spec);
    }
    Ok(kills)
}

/// `--hosts` (else `[experiment] hosts`) with `--remote` and `--listen`: a plan valid for every
/// team size, remote hosts among its hosts, one trial with a remote host, no kill of a remote
/// agent, and the bridge program (looked up only then).
fn hosts(
    a: &RunArgs,
    exp: &Experiment,
    team_sizes: &[usize],
    several_trials: bool,
    kills: &[KillSpec],
    env: &RunEnv,
) -> Result<Option<trial::Hosts>, UsageError> {
    let Some(spec) = a.hosts.as_deref().or(exp.hosts.as_deref()) else { return Ok(None) };
    for &n in team_sizes {
        bus::hosts::HostPlan::parse(spec, n).map_err(|e| usage(format!("--hosts {e} (team of {n})")))?;
    }
    let remote: Vec<String> = a
        .remote
        .as_deref()
        .map(|r| r.split(',').map(|h| h.trim().to_string()).filter(|h| !h.is_empty()).collect())
        .unwrap_or_default();
    let plan = bus::hosts::HostPlan::parse(spec, team_sizes[0]).map_err(usage)?;
    for h in &remote {
        if h == bus::hosts::MAIN_HOST || !plan.has_host(h) {
            return Err(usage(format!("--remote {h}: not one of the other hosts of --hosts {spec}")));
        }
    }
    if !remote.is_empty() && several_trials {
        return Err(usage(
            "--remote: a run with another machine has one trial (one method, one team size, --trials 1)",
        ));
    }
    if let Some(e) = &a.listen
        && !e.starts_with("tcp/")
    {
        return Err(usage(format!("--listen {e}: expected tcp/HOST:PORT, e.g. tcp/0.0.0.0:7447")));
    }
    for k in kills {
        if let KillTarget::Agent(agent) = k.target
            && remote.iter().any(|r| r == plan.host_of(agent as u32))
        {
            return Err(usage(format!(
                "--kill {}: agent {agent} runs on the remote host {}; the harness cannot kill it",
                k.process(),
                plan.host_of(agent as u32)
            )));
        }
    }
    Ok(Some(trial::Hosts {
        spec: spec.to_string(),
        bridge_program: (env.bridge_program)().map_err(usage)?,
        remote,
        listen: a.listen.clone(),
    }))
}

/// `--kill bridge-HOST@...` names a host of `--hosts` in every team size.
fn check_bridge_kills(
    kills: &[KillSpec],
    hosts: Option<&trial::Hosts>,
    team_sizes: &[usize],
) -> Result<(), UsageError> {
    for k in kills {
        if let KillTarget::Bridge(h) = &k.target {
            let known = hosts.is_some_and(|hs| {
                team_sizes
                    .iter()
                    .all(|&n| bus::hosts::HostPlan::parse(&hs.spec, n).is_ok_and(|p| p.has_host(h)))
            });
            if !known {
                return Err(usage(format!("--kill bridge-{h}@...: no host '{h}' in --hosts")));
            }
        }
    }
    Ok(())
}

/// Every partitioned agent exists in the smallest team.
fn check_partitions(faults: &FaultConfig, team_sizes: &[usize]) -> Result<(), UsageError> {
    let smallest = team_sizes.iter().copied().min().unwrap_or(0);
    for rule in &faults.rules {
        for part in &rule.partitions {
            if let Some(a) = part.agents.iter().find(|&&a| a as usize >= smallest) {
                return Err(usage(format!(
                    "--partition (or a [faults] partition): agent {a} does not exist in a team of {smallest}"
                )));
            }
        }
    }
    Ok(())
}

/// Everything the run needs of its scenario, before any process starts (`scenario::check`),
/// each problem named by where its value came from; the warnings it has.
fn check_scenario(
    a: &RunArgs,
    exp: &Experiment,
    scenario: &scenario::spec::Scenario,
    team_sizes: &[usize],
    duration: SimDuration,
) -> Result<Vec<String>, UsageError> {
    let plan = scenario::check::RunPlan {
        teams: team_sizes,
        teams_from: if a.agents.is_some() {
            "--agents"
        } else if exp.agents.is_some() {
            "experiment.agents"
        } else {
            "robots"
        },
        max_team: bus::wire::MAX_TEAM,
        duration,
        duration_from: if a.duration.is_some() {
            "--duration"
        } else if exp.duration.is_some() {
            "experiment.duration"
        } else {
            "duration"
        },
    };
    let checked = scenario::check::check(scenario, &plan).map_err(|e| usage(e.to_string()))?;
    Ok(checked.warnings)
}

/// A fresh folder under `runs/`, named by local time and a counter.
pub(crate) fn default_out() -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let base = PathBuf::from("runs");
    for i in 0.. {
        let p = base.join(format!("run-{secs}-{i}"));
        if !p.exists() {
            return p;
        }
    }
    unreachable!("an unbounded counter always finds a free folder name")
}

#[cfg(test)]
mod tests;
