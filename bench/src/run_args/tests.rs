//! `run`'s option resolution without processes or files: presets parse from memory, the
//! environment is made up, and every bad value must come back as one message naming its option.

use std::cell::Cell;

use clap::Parser;
use scenario::faults::LossModel;

use super::*;

#[derive(Parser)]
struct Cmd {
    #[command(flatten)]
    args: RunArgs,
}

fn args(list: &[&str]) -> RunArgs {
    Cmd::try_parse_from(std::iter::once("run").chain(list.iter().copied())).expect("clap accepts these").args
}

fn fake_bridge() -> Result<PathBuf, String> {
    Ok(PathBuf::from("/fake/patrolbench-bridge"))
}

fn env(bridge: &dyn Fn() -> Result<PathBuf, String>) -> RunEnv<'_> {
    RunEnv {
        program: Ok(PathBuf::from("/fake/patrolbench")),
        cores: 2,
        created_by: "patrolbench run --test".into(),
        bridge_program: bridge,
    }
}

const OUT: &str = "/nonexistent/benchcli-test/out";

/// Resolve `list` against the preset (or `--scenario`-less default) it names.
fn try_resolve(list: &[&str]) -> Result<ResolvedRun, UsageError> {
    let a = args(list);
    let input = read_scenario(&a, Path::new(OUT))?;
    resolve(&a, input, PathBuf::from(OUT), &env(&fake_bridge))
}

fn ok(list: &[&str]) -> RunConfig {
    match try_resolve(list) {
        Ok(r) => r.config,
        Err(UsageError(e)) => panic!("{list:?}: {e}"),
    }
}

fn error(list: &[&str]) -> String {
    match try_resolve(list) {
        Ok(_) => panic!("{list:?} resolved, expected an error"),
        Err(UsageError(e)) => e,
    }
}

/// The grid-test scenario with the scenario file's text replaced by `experiment` (its
/// `[experiment]` table), as if a user's file said so.
fn with_experiment(list: &[&str], experiment: &str) -> Result<ResolvedRun, UsageError> {
    let a = args(list);
    let grid = read_scenario(&args(&["--preset", "grid-test"]), Path::new(OUT)).expect("grid-test");
    let input = ScenarioInput {
        file: PathBuf::from("my/scenario.toml"),
        named: PathBuf::from("my/scenario.toml"),
        text: format!("[experiment]\n{experiment}\n"),
        preset: None,
        ..grid
    };
    resolve(&a, input, PathBuf::from(OUT), &env(&fake_bridge))
}

#[test]
fn the_default_run_is_the_default_preset_written_into_the_run_folder() {
    let run = try_resolve(&[]).unwrap_or_else(|e| panic!("{}", e.0));
    let c = &run.config;
    assert_eq!(run.preset.map(|p| p.name), Some("default"));
    assert_eq!(c.scenario_file, Path::new(OUT).join("scenario/scenarios/cumberland.toml"));
    assert_eq!(c.scenario.file, c.scenario_file, "paths inside the scenario point into the run folder");
    assert!(c.scenario.graph_file.starts_with(OUT), "{}", c.scenario.graph_file.display());
    assert_eq!(c.methods, Method::ALL.to_vec());
    assert_eq!(c.team_sizes, vec![4]);
    assert_eq!(c.trials, 1);
    assert_eq!(c.duration, SimDuration::from_secs(30 * 60));
    assert_eq!(c.clock, ClockMode::Lockstep);
    assert_eq!(c.seed, c.scenario.seed);
    assert!(c.kills.is_empty() && c.hosts.is_none() && c.method_overrides.is_empty());
    assert_eq!(c.jobs, 2);
    assert!(c.progress);
    assert_eq!(c.out, Path::new(OUT));
    assert_eq!(c.program, Path::new("/fake/patrolbench"));
    assert_eq!(c.created_by, "patrolbench run --test");
}

#[test]
fn a_preset_parsed_from_memory_equals_the_one_written_to_disk() {
    let dir = std::env::temp_dir().join(format!("benchcli-preset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for p in presets::PRESETS {
        let a = args(&["--preset", p.name]);
        let input = read_scenario(&a, &dir).unwrap_or_else(|e| panic!("{}: {}", p.name, e.0));
        let written = presets::write_preset(p, &dir.join("scenario")).expect("write");
        assert_eq!(written, input.file, "{}", p.name);
        assert_eq!(std::fs::read_to_string(&written).expect("read"), input.text, "{}", p.name);
        let from_disk = scenario::spec::load(&written).expect("load");
        assert_eq!(format!("{from_disk:?}"), format!("{:?}", input.scenario), "{}", p.name);
        std::fs::remove_dir_all(&dir).expect("clean up");
    }
}

#[test]
fn options_override_the_presets_experiment() {
    let c = ok(&[
        "--preset",
        "grid-test",
        "--methods",
        "dtag,saude",
        "--agents",
        "1,2",
        "--trials",
        "3",
        "--duration",
        "90s",
        "--seed",
        "42",
        "--clock",
        "realtime:2",
        "--jobs",
        "1",
        "--quiet",
        "--set",
        "saude.utility_cost_weight=0.5",
    ]);
    assert_eq!(c.methods, vec![Method::Dtag, Method::Saude]);
    assert_eq!(c.team_sizes, vec![1, 2]);
    assert_eq!(c.trials, 3);
    assert_eq!(c.duration, SimDuration::from_secs(90));
    assert_eq!(c.seed, 42);
    assert_eq!(c.clock, ClockMode::Realtime(2.0));
    assert_eq!(c.jobs, 1);
    assert!(!c.progress);
    assert_eq!(c.method_overrides, vec![("saude.utility_cost_weight".to_string(), "0.5".to_string())]);
    assert_ne!(format!("{:?}", c.params), format!("{:?}", ok(&["--preset", "grid-test"]).params));
}

#[test]
fn the_experiment_table_gives_the_defaults() {
    let exp = r#"methods = ["dtap"]
agents = [2]
trials = 2
duration = "2m"
clock = "realtime"
loss = 0.25
kill = ["1@1m:90s"]"#;
    let c = with_experiment(&[], exp).unwrap_or_else(|e| panic!("{}", e.0)).config;
    assert_eq!(c.methods, vec![Method::Dtap]);
    assert_eq!(c.team_sizes, vec![2]);
    assert_eq!(c.trials, 2);
    assert_eq!(c.duration, SimDuration::from_secs(120));
    assert_eq!(c.clock, ClockMode::Realtime(1.0));
    assert_eq!(c.kills.len(), 1);
    assert_eq!(c.kills[0].restart_at, Some(SimDuration::from_secs(90)));
    assert!(c.faults.rules.iter().any(|r| r.loss == Some(LossModel::Bernoulli { p: 0.25 })));
    // ... and options still win over it.
    let c = with_experiment(&["--methods", "saude", "--trials", "1", "--kill", "0@30s"], exp)
        .unwrap_or_else(|e| panic!("{}", e.0))
        .config;
    assert_eq!((c.methods, c.trials), (vec![Method::Saude], 1));
    assert_eq!(c.kills[0].target, KillTarget::Agent(0));
}

#[test]
fn without_an_experiment_table_the_scenario_decides() {
    let c = with_experiment(&[], "").unwrap_or_else(|e| panic!("{}", e.0)).config;
    assert_eq!(c.methods, Method::ALL.to_vec());
    assert_eq!(c.team_sizes, vec![c.scenario.robots.len().min(4)]);
    assert_eq!(c.duration, c.scenario.duration);
    assert_eq!(c.trials, 1);
}

#[test]
fn fault_options_become_rules() {
    let c = ok(&[
        "--preset",
        "grid-test",
        "--loss",
        "0.1",
        "--ack-loss",
        "0.2",
        "--latency",
        "200ms:100ms",
        "--burst-loss",
        "0.3:5",
        "--duplicate",
        "0.05",
        "--reorder",
        "0.07",
        "--partition",
        "0@1m-2m",
    ]);
    let rules = &c.faults.rules;
    assert!(rules.iter().any(|r| r.loss == Some(LossModel::Bernoulli { p: 0.1 })));
    assert!(rules.iter().any(|r| r.loss == Some(LossModel::Bernoulli { p: 0.2 })
        && r.kinds.as_deref() == Some(&["ack".to_string()][..])));
    assert!(rules.iter().any(|r| r.latency.is_some()));
    assert!(rules.iter().any(|r| matches!(r.loss, Some(LossModel::GilbertElliott { .. }))));
    assert!(rules.iter().any(|r| r.duplicate == 0.05));
    assert!(rules.iter().any(|r| r.reorder == 0.07));
    assert!(rules.iter().any(|r| r.partitions.len() == 1));
}

#[test]
fn kills_and_hosts_resolve() {
    let c = ok(&[
        "--preset",
        "grid-test",
        "--hosts",
        "b:1",
        "--kill",
        "0@1m:2m",
        "--kill",
        "bridge-b@2m",
        "--kill",
        "world@4m",
        "--listen",
        "tcp/0.0.0.0:7447",
    ]);
    let hosts = c.hosts.expect("hosts");
    assert_eq!(hosts.spec, "b:1");
    assert_eq!(hosts.bridge_program, Path::new("/fake/patrolbench-bridge"));
    assert_eq!(hosts.listen.as_deref(), Some("tcp/0.0.0.0:7447"));
    assert!(hosts.remote.is_empty());
    let targets: Vec<_> = c.kills.iter().map(|k| k.target.clone()).collect();
    assert_eq!(targets, vec![KillTarget::Agent(0), KillTarget::Bridge("b".into()), KillTarget::World]);
    let c = ok(&["--preset", "grid-test", "--methods", "saude", "--hosts", "b:1", "--remote", "b"]);
    assert_eq!(c.hosts.expect("hosts").remote, vec!["b".to_string()]);
}

#[test]
fn the_bridge_program_is_looked_up_only_for_hosts() {
    let calls = Cell::new(0);
    let counting = || {
        calls.set(calls.get() + 1);
        Err("no bridge program here".to_string())
    };
    let run = |list: &[&str]| {
        let a = args(list);
        let input = read_scenario(&a, Path::new(OUT)).expect("preset");
        resolve(&a, input, PathBuf::from(OUT), &env(&counting))
    };
    assert!(run(&["--preset", "grid-test"]).is_ok());
    assert_eq!(calls.get(), 0);
    let e = run(&["--preset", "grid-test", "--hosts", "b:1"]).err().expect("refused");
    assert_eq!(e.0, "no bridge program here");
    assert_eq!(calls.get(), 1);
}

#[test]
fn jobs_default_to_the_cores_up_to_two() {
    let a = args(&["--preset", "grid-test"]);
    let jobs = |cores| {
        let input = read_scenario(&a, Path::new(OUT)).expect("preset");
        let env = RunEnv { cores, ..env(&fake_bridge) };
        resolve(&a, input, PathBuf::from(OUT), &env).map(|r| r.config.jobs).map_err(|e| e.0)
    };
    assert_eq!(jobs(1), Ok(1));
    assert_eq!(jobs(2), Ok(2));
    assert_eq!(jobs(64), Ok(2));
}

#[test]
fn a_missing_executable_is_named() {
    let a = args(&["--preset", "grid-test"]);
    let input = read_scenario(&a, Path::new(OUT)).expect("preset");
    let env =
        RunEnv { program: Err("cannot find the patrolbench executable: gone".into()), ..env(&fake_bridge) };
    let e = resolve(&a, input, PathBuf::from(OUT), &env).err().expect("refused");
    assert_eq!(e.0, "cannot find the patrolbench executable: gone");
}

#[test]
fn a_scenario_file_that_cannot_be_read_is_named() {
    let e = error(&["--scenario", "/nonexistent/benchcli/x.toml"]);
    assert!(e.starts_with("--scenario /nonexistent/benchcli/x.toml:"), "{e}");
}

/// Every bad value of every option: the message names the option (or the file and field).
#[test]
fn every_bad_value_is_named_by_its_option() {
    let g = |extra: &[&'static str]| [&["--preset", "grid-test"][..], extra].concat();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--preset", "nope"], "--preset nope: unknown preset"),
        (g(&["--methods", "saude,bogus"]), "--methods:"),
        (g(&["--methods", "saude,saude"]), "--methods: method 'saude' is listed twice"),
        (g(&["--agents", "0"]), "--agents: team size 0 is outside"),
        (g(&["--agents", "two"]), "--agents: 'two' is not a team size"),
        (g(&["--agents", "100000"]), "--agents:"),
        (g(&["--trials", "0"]), "--trials 0: must be between 1 and 1000"),
        (g(&["--trials", "1001"]), "--trials 1001: must be between 1 and 1000"),
        (g(&["--duration", "soon"]), "--duration:"),
        (g(&["--duration", "500ms"]), "--duration: a trial must last at least 1 s"),
        (g(&["--clock", "fast"]), "--clock: 'fast' is not a clock mode"),
        (g(&["--clock", "realtime:0"]), "--clock: 'realtime:0': the realtime factor"),
        (g(&["--loss", "1.5"]), "--loss"),
        (g(&["--ack-loss=-0.1"]), "--ack-loss"),
        (g(&["--latency", "soon"]), "--latency"),
        (g(&["--burst-loss", "0.3"]), "--burst-loss"),
        (g(&["--duplicate", "2"]), "--duplicate"),
        (g(&["--reorder=-1"]), "--reorder"),
        (g(&["--partition", "0@1m"]), "--partition"),
        (g(&["--partition", "5@1m-2m"]), "--partition (or a [faults] partition): agent 5 does not exist"),
        (g(&["--kill", "x@1m"]), "--kill 'x@1m':"),
        (g(&["--kill", "2@1m"]), "--kill 2@1m: agent 2 does not exist in a team of 2"),
        (g(&["--kill", "0@6m"]), "--kill 0@6m: the kill time is after the end of the trial"),
        (g(&["--kill", "bridge-b@1m"]), "--kill bridge-b@...: no host 'b' in --hosts"),
        (g(&["--hosts", "b:7"]), "--hosts"),
        (g(&["--hosts", "b:1", "--kill", "bridge-c@1m"]), "--kill bridge-c@...: no host 'c' in --hosts"),
        (g(&["--hosts", "b:1", "--remote", "c"]), "--remote c: not one of the other hosts of --hosts b:1"),
        (g(&["--hosts", "b:1", "--remote", "main"]), "--remote main: not one of the other hosts"),
        (g(&["--hosts", "b:1", "--remote", "b"]), "--remote: a run with another machine has one trial"),
        (g(&["--hosts", "b:1", "--listen", "0.0.0.0:7447"]), "--listen 0.0.0.0:7447: expected tcp/HOST:PORT"),
        (
            g(&["--methods", "saude", "--hosts", "b:1", "--remote", "b", "--kill", "1@1m"]),
            "--kill agent-1: agent 1 runs on the remote host b",
        ),
        (g(&["--jobs", "0"]), "--jobs 0: must be between 1 and 16"),
        (g(&["--jobs", "17"]), "--jobs 17: must be between 1 and 16"),
        (g(&["--set", "saude.no_such_key=1"]), "saude.no_such_key"),
    ];
    let mut wrong = Vec::new();
    for (list, expected) in &cases {
        match try_resolve(list) {
            Ok(_) => wrong.push(format!("{list:?}: resolved, expected '{expected}'")),
            Err(UsageError(e)) if !e.contains(expected) => {
                wrong.push(format!("{list:?}: '{e}' does not contain '{expected}'"))
            }
            Err(_) => {}
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn bad_experiment_fields_name_the_file_and_field() {
    let e = |exp: &str| with_experiment(&[], exp).err().map(|e| e.0).unwrap_or_default();
    assert!(e(r#"methods = ["bogus"]"#).starts_with("my/scenario.toml: [experiment] methods:"));
    assert!(e("agents = [0]").starts_with("my/scenario.toml: [experiment] agents:"));
    assert!(e(r#"duration = "soon""#).starts_with("my/scenario.toml: [experiment] duration:"));
    assert!(e("trials = 0").starts_with("--trials 0"));
    assert!(e("frobnicate = 1").starts_with("my/scenario.toml: [experiment]"), "{}", e("frobnicate = 1"));
    // A value the scenario check refuses names where it came from.
    assert!(e("agents = [100000]").contains("[experiment] agents"), "{}", e("agents = [100000]"));
}

#[test]
fn the_first_error_wins_in_a_fixed_order() {
    // methods before agents before trials ...: the message is about --methods.
    let e = error(&["--preset", "grid-test", "--methods", "x", "--agents", "0", "--trials", "0"]);
    assert!(e.starts_with("--methods:"), "{e}");
}

#[test]
fn an_out_folder_that_is_not_empty_is_refused_and_kept() {
    let dir = std::env::temp_dir().join(format!("benchcli-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    assert_eq!(check_out_is_new(&dir), Ok(()), "an empty folder is fine");
    std::fs::write(dir.join("x"), "x").expect("write");
    let e = check_out_is_new(&dir).expect_err("refused").0;
    assert!(e.starts_with(&format!("--out {}: the folder exists and is not empty", dir.display())), "{e}");
    assert!(dir.join("x").is_file());
    std::fs::remove_dir_all(&dir).expect("clean up");
    assert_eq!(check_out_is_new(&dir), Ok(()), "a new folder is fine");
}

#[test]
fn the_run_folder_gets_the_preset_files_after_resolution() {
    let dir = std::env::temp_dir().join(format!("benchcli-create-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let a = args(&["--preset", "grid-test"]);
    let input = read_scenario(&a, &dir).expect("preset");
    let run = resolve(&a, input, dir.clone(), &env(&fake_bridge)).unwrap_or_else(|e| panic!("{}", e.0));
    assert!(!dir.exists(), "resolution writes nothing");
    create_run_folder(&run).unwrap_or_else(|e| panic!("{}", e.0));
    assert!(run.config.scenario_file.is_file());
    let loaded = scenario::spec::load(&run.config.scenario_file).expect("the written scenario loads");
    assert_eq!(format!("{loaded:?}"), format!("{:?}", run.config.scenario));
    std::fs::remove_dir_all(&dir).expect("clean up");
}

#[test]
fn a_run_folder_that_cannot_be_created_is_named() {
    let file = std::env::temp_dir().join(format!("benchcli-file-{}", std::process::id()));
    std::fs::write(&file, "x").expect("write");
    let out = file.join("out");
    let a = args(&["--preset", "grid-test"]);
    let input = read_scenario(&a, &out).expect("preset");
    let run = resolve(&a, input, out.clone(), &env(&fake_bridge)).unwrap_or_else(|e| panic!("{}", e.0));
    let e = create_run_folder(&run).expect_err("refused").0;
    assert!(e.starts_with(&format!("--out {}:", out.display())), "{e}");
    std::fs::remove_file(&file).expect("clean up");
}

/// `--scenario FILE`: the run folder gets FILE and every file it names, byte for byte, laid
/// out as they were, and the run loads its scenario from there (so it re-runs from the folder).
#[test]
fn a_scenario_file_run_copies_it_and_every_file_it_names_into_the_run_folder() {
    let base = std::env::temp_dir().join(format!("term-scenario-copy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let user = base.join("mine");
    let toml = crate::presets::write_preset(crate::presets::find("grid-test").unwrap(), &user).unwrap();
    let out = base.join("out");
    let a = args(&["--scenario", toml.to_str().unwrap()]);
    let input = read_scenario(&a, &out).unwrap_or_else(|e| panic!("{}", e.0));
    let run = resolve(&a, input, out.clone(), &env(&fake_bridge)).unwrap_or_else(|e| panic!("{}", e.0));
    assert!(!out.exists(), "resolution writes nothing");
    create_run_folder(&run).unwrap_or_else(|e| panic!("{}", e.0));
    let c = &run.config;
    assert_eq!(c.scenario_file, out.join("scenario/scenarios/grid-test.toml"));
    assert!(c.scenario.graph_file.starts_with(&out), "{}", c.scenario.graph_file.display());
    for rel in
        ["scenarios/grid-test.toml", "maps/grid/grid.yaml", "maps/grid/grid.pgm", "maps/grid/grid.graph"]
    {
        let (theirs, ours) =
            (std::fs::read(user.join(rel)).unwrap(), std::fs::read(out.join("scenario").join(rel)));
        assert_eq!(ours.unwrap_or_else(|e| panic!("{rel}: {e}")), theirs, "{rel} copied exactly");
    }
    assert!(out.join("scenario/robots").read_dir().unwrap().count() >= 1, "robot files copied");
    assert!(!out.join("scenario/maps/SOURCES.md").exists(), "only the files the scenario names");
    std::fs::remove_dir_all(&user).unwrap();
    let again = scenario::spec::load(&c.scenario_file).expect("the copy loads with the original gone");
    assert_eq!(format!("{again:?}"), format!("{:?}", c.scenario));
    std::fs::remove_dir_all(&base).unwrap();
}

#[test]
fn a_scenario_naming_a_file_by_an_absolute_path_warns_that_the_copy_reads_it_again() {
    let found: Vec<String> =
        absolute_paths("map = \"/srv/maps/x.yaml\"  # mine\ngraph = \"../g.graph\"\nname = \"/a\"\n")
            .collect();
    assert_eq!(found, vec!["/srv/maps/x.yaml".to_string()]);
}

#[test]
fn run_help_shows_every_default() {
    use clap::CommandFactory;
    let cmd = Cmd::command();
    let mut missing = Vec::new();
    for arg in cmd.get_arguments() {
        let id = arg.get_id().as_str();
        let help = arg.get_long_help().or(arg.get_help()).map(|h| h.to_string()).unwrap_or_default();
        if id != "help" && !help.contains("[default: ") && arg.get_default_values().is_empty() {
            missing.push(id.to_string());
        }
    }
    assert!(missing.is_empty(), "run options without a default in --help: {missing:?}");
}

#[test]
fn live_throttles_a_lockstep_clock_unless_the_command_line_chose_it() {
    let live = |list: &[&str]| {
        let run = try_resolve(list).unwrap_or_else(|e| panic!("{list:?}: {}", e.0));
        let l = run.config.live.clone().expect("a live run");
        (run.config.clock, l.throttled, l.addr.to_string(), run.config.jobs, run.warnings)
    };
    let factor = crate::recording::LIVE_FACTOR;
    let (clock, throttled, addr, jobs, warnings) = live(&["--live"]);
    assert_eq!(
        (clock, throttled, addr.as_str(), jobs),
        (ClockMode::Realtime(factor), true, "127.0.0.1:8765", 1)
    );
    assert!(warnings.is_empty(), "{warnings:?}");
    let (clock, throttled, addr, ..) = live(&["--live", "9001", "--clock", "realtime:2"]);
    assert_eq!((clock, throttled, addr.as_str()), (ClockMode::Realtime(2.0), false, "127.0.0.1:9001"));
    let (clock, throttled, .., warnings) = live(&["--live", "--clock", "lockstep"]);
    assert_eq!((clock, throttled), (ClockMode::Lockstep, false), "an explicit lockstep is kept");
    assert!(warnings.iter().any(|w| w.contains("--clock lockstep with --live")), "{warnings:?}");
    // A lockstep clock from the scenario's [experiment] table is throttled like the default.
    let c = with_experiment(&["--live"], "clock = \"lockstep\"").unwrap_or_else(|e| panic!("{}", e.0)).config;
    assert_eq!((c.clock, c.live.map(|l| l.throttled)), (ClockMode::Realtime(factor), Some(true)));
    assert!(ok(&[]).live.is_none(), "no --live, no server");
}

#[test]
fn live_refuses_what_it_cannot_serve() {
    assert!(error(&["--live", "--record", "off"]).contains("--live serves what the trials record"));
    assert!(error(&["--live", "--jobs", "2"]).contains("--jobs 2: with --live trials run one at a time"));
    let clap = |list: &[&str]| {
        Cmd::try_parse_from(std::iter::once("run").chain(list.iter().copied())).err().map(|e| e.to_string())
    };
    let e = clap(&["--live", "robot.lan:8765"]).expect("a host name is refused");
    assert!(e.contains("--live") && e.contains("not a host name"), "{e}");
    let e = clap(&["--live", "--sweep", "loss=0,0.1"]).expect("--live with --sweep is refused");
    assert!(e.contains("--sweep"), "{e}");
}
