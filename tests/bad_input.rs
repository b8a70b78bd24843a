//! Bad input (issue 8): a table of malformed files (scenario, patrol graph, map YAML, PGM image,
//! URDF, fault rules, run folders) and command-line options, fed to `patrolbench world
//! --validate`, `patrolbench run`, `report` and the world and agent processes. Each case must
//! exit with code 2 and one message that names the problem (the file and its line or field, or
//! the option), and must never panic. Runs that cannot work (a graph not strongly connected, a
//! start inside a wall, implausible bounds) are refused before any process starts.

use std::path::{Path, PathBuf};

use integration_tests::{describe, run_patrolbench, scratch, workspace_root};

/// The real grid map files, copied into the case's folder so one of them can be spoiled.
fn copy_grid(dir: &Path) {
    let root = workspace_root().join("scenario");
    for (from, to) in [
        ("maps/grid/grid.graph", "grid.graph"),
        ("maps/grid/grid.yaml", "grid.yaml"),
        ("maps/grid/grid.pgm", "grid.pgm"),
        ("robots/robot_0.urdf", "robot_0.urdf"),
        ("robots/robot_1.urdf", "robot_1.urdf"),
    ] {
        std::fs::copy(root.join(from), dir.join(to)).unwrap();
    }
}

/// A valid two-robot scenario on the copied grid files; `extra` is appended (a further table or
/// a spoiled key), `edit` rewrites the text before that.
fn scenario_text(edit: impl Fn(String) -> String, extra: &str) -> String {
    let base = r#"name = "bad-input"
duration = "1m"
seed = 3
map = "grid.yaml"
graph = "grid.graph"

[[robots]]
name = "Robot_0"
urdf = "robot_0.urdf"
max_velocity = 0.4
max_acceleration = 1.0
mass = 0.10
sensor = "laser"
start_vertex = 0

[[robots]]
name = "Robot_1"
urdf = "robot_1.urdf"
max_velocity = 0.15
max_acceleration = 1.0
mass = 0.01
sensor = "depth"
start_vertex = 24
"#;
    format!("{}{extra}", edit(base.to_string()))
}

/// What a case runs: a file to write (name, contents) and the command around it.
enum Input {
    /// Spoil one file of the grid set and validate it with `world --validate`.
    Validate { file: &'static str, contents: Vec<u8> },
    /// Write `scenario.toml` (and the grid files) and `run` it with these extra options.
    Run { scenario: String, options: Vec<&'static str> },
    /// Write `files`, then run `patrolbench ARGS` with `{dir}` replaced by the case's folder.
    Raw { files: Vec<(&'static str, String)>, args: Vec<&'static str> },
}

struct Case {
    name: &'static str,
    input: Input,
    /// Every one of these must appear in the output (stderr, or stdout).
    expect: Vec<&'static str>,
}

fn graph_text() -> String {
    std::fs::read_to_string(workspace_root().join("scenario/maps/grid/grid.graph")).unwrap()
}

fn replace_line(text: &str, line: usize, with: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == line { with.to_string() } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n")
}

fn valid() -> String {
    scenario_text(|s| s, "")
}

/// The grid graph with vertex 24's arcs, and every arc to it, taken out: 24 cannot be reached.
fn graph_with_island() -> String {
    let text = graph_text();
    let tokens: Vec<&str> = text.split_whitespace().collect();
    let mut out: Vec<String> = tokens[..6].iter().map(|t| t.to_string()).collect();
    let mut i = 6;
    while i < tokens.len() {
        let k: usize = tokens[i + 3].parse().unwrap();
        let arcs: Vec<&[&str]> =
            tokens[i + 4..i + 4 + 3 * k].chunks(3).filter(|a| a[0] != "24" && tokens[i] != "24").collect();
        out.extend(tokens[i..i + 3].iter().map(|t| t.to_string()));
        out.push(arcs.len().to_string());
        out.extend(arcs.iter().flat_map(|a| a.iter().map(|t| t.to_string())));
        i += 4 + 3 * k;
    }
    out.join("\n") + "\n"
}

/// A wall closed at t = 0 over vertex 0, where Robot_0 starts (1.425, 24.375 m).
const WALL_ON_START: &str = "\n[[walls]]\nname = \"door\"\nsize = [1.0, 1.0]\nclosed = [1.425, 24.375]\nopen = [13.0, 13.0]\ninitially_closed = true\n";

fn cases() -> Vec<Case> {
    let v = |file, contents: &str| Input::Validate { file, contents: contents.as_bytes().to_vec() };
    let run = |options: Vec<&'static str>| Input::Run { scenario: valid(), options };
    let run_with = |scenario: String| Input::Run { scenario, options: vec![] };
    let graph = graph_text();
    vec![
        // patrol graphs
        Case { name: "graph: empty", input: v("grid.graph", ""), expect: vec!["grid.graph"] },
        Case {
            name: "graph: vertex count not a number",
            input: v("grid.graph", &replace_line(&graph, 1, "twenty-five")),
            expect: vec!["grid.graph:1:", "vertex count"],
        },
        Case {
            name: "graph: truncated",
            input: v("grid.graph", &graph.lines().take(12).collect::<Vec<_>>().join("\n")),
            expect: vec!["grid.graph"],
        },
        Case {
            name: "graph: arc to a vertex that does not exist",
            input: v("grid.graph", &replace_line(&graph, 12, "99")),
            expect: vec!["grid.graph:12:", "99"],
        },
        Case {
            name: "graph: negative resolution",
            input: v("grid.graph", &replace_line(&graph, 4, "-0.075")),
            expect: vec!["grid.graph:4:", "resolution"],
        },
        // map YAML and image
        Case {
            name: "map: missing resolution",
            input: v(
                "grid.yaml",
                "image: grid.pgm\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.19\n",
            ),
            expect: vec!["grid.yaml", "resolution"],
        },
        Case {
            name: "map: image file missing",
            input: v(
                "grid.yaml",
                "image: nowhere.pgm\nresolution: 0.075\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.19\n",
            ),
            expect: vec!["nowhere.pgm"],
        },
        Case {
            name: "map: thresholds the wrong way round",
            input: v(
                "grid.yaml",
                "image: grid.pgm\nresolution: 0.075\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.1\nfree_thresh: 0.9\n",
            ),
            expect: vec!["grid.yaml", "thresh"],
        },
        Case { name: "image: not a PGM", input: v("grid.pgm", "P7\n3 3\n255\n"), expect: vec!["grid.pgm"] },
        Case {
            name: "image: pixel data cut short",
            input: Input::Validate { file: "grid.pgm", contents: b"P5\n10 10\n255\n\x00\x00\x00".to_vec() },
            expect: vec!["grid.pgm"],
        },
        // robot descriptions
        Case {
            name: "urdf: not XML",
            input: v("robot_0.urdf", "this is not a robot"),
            expect: vec!["robot_0.urdf"],
        },
        Case {
            name: "urdf: negative mass",
            input: v(
                "robot_0.urdf",
                r#"<?xml version="1.0"?><robot name="r"><link name="base_link"><inertial><mass value="-1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial><collision><geometry><cylinder length="0.1" radius="0.2"/></geometry></collision></link></robot>"#,
            ),
            expect: vec!["robot_0.urdf", "mass"],
        },
        // scenario files
        Case {
            name: "scenario: TOML syntax error",
            input: v("scenario.toml", &scenario_text(|s| s.replace("seed = 3", "seed = = 3"), "")),
            expect: vec!["scenario.toml:3:"],
        },
        Case {
            name: "scenario: unknown field",
            input: v("scenario.toml", &scenario_text(|s| s.replace("duration =", "durration ="), "")),
            expect: vec!["scenario.toml", "durration"],
        },
        Case {
            name: "scenario: negative max_velocity",
            input: v(
                "scenario.toml",
                &scenario_text(|s| s.replace("max_velocity = 0.4", "max_velocity = -0.4"), ""),
            ),
            expect: vec!["scenario.toml", "max_velocity"],
        },
        Case {
            name: "scenario: start vertex outside the graph",
            input: v(
                "scenario.toml",
                &scenario_text(|s| s.replace("start_vertex = 24", "start_vertex = 999"), ""),
            ),
            expect: vec!["scenario.toml", "999"],
        },
        Case {
            name: "scenario: duration without a unit we know",
            input: v("scenario.toml", &scenario_text(|s| s.replace("\"1m\"", "\"5 parsecs\""), "")),
            expect: vec!["scenario.toml", "duration"],
        },
        Case {
            name: "scenario: missing graph file",
            input: v("scenario.toml", &scenario_text(|s| s.replace("grid.graph", "missing.graph"), "")),
            expect: vec!["missing.graph"],
        },
        Case {
            name: "scenario: fault rule with a loss probability above 1",
            input: v(
                "scenario.toml",
                &scenario_text(
                    |s| s,
                    "\n[faults]\n[[faults.rules]]\nkinds = [\"ack\"]\nloss = { model = \"bernoulli\", p = 1.5 }\n",
                ),
            ),
            expect: vec!["faults.rules[0].loss", "1.5"],
        },
        Case {
            name: "scenario: fault rule for an unknown message kind",
            input: v(
                "scenario.toml",
                &scenario_text(
                    |s| s,
                    "\n[faults]\n[[faults.rules]]\nkinds = [\"telepathy\"]\nduplicate = 0.1\n",
                ),
            ),
            expect: vec!["faults.rules[0]", "telepathy"],
        },
        Case {
            name: "validate: unknown file kind",
            input: v("notes.txt", "hello"),
            expect: vec!["notes.txt", "extension"],
        },
        // patrolbench run: options
        Case {
            name: "run: --ack-loss above 1",
            input: run(vec!["--ack-loss", "1.5"]),
            expect: vec!["--ack-loss"],
        },
        Case { name: "run: --loss negative", input: run(vec!["--loss=-0.1"]), expect: vec!["--loss"] },
        Case {
            name: "run: --latency unit",
            input: run(vec!["--latency", "10xs"]),
            expect: vec!["--latency"],
        },
        Case {
            name: "run: --kill unknown agent",
            input: run(vec!["--kill", "9@30s"]),
            expect: vec!["--kill", "agent 9"],
        },
        Case {
            name: "run: --kill restart before kill",
            input: run(vec!["--kill", "1@30s:10s"]),
            expect: vec!["--kill", "restart"],
        },
        Case {
            name: "run: --kill after the end",
            input: run(vec!["--kill", "1@5m"]),
            expect: vec!["--kill", "after the end"],
        },
        Case {
            name: "run: --hosts agent out of the team",
            input: run(vec!["--agents", "2", "--hosts", "b:5"]),
            expect: vec!["--hosts", "agent 5", "team of 2"],
        },
        Case {
            name: "run: --hosts every agent away",
            input: run(vec!["--agents", "2", "--hosts", "b:0,1"]),
            expect: vec!["--hosts", "at least one"],
        },
        Case {
            name: "run: --hosts bad host name",
            input: run(vec!["--agents", "2", "--hosts", "B-1:1"]),
            expect: vec!["--hosts", "host name"],
        },
        Case {
            name: "run: --kill an unknown host's bridge",
            input: run(vec!["--agents", "2", "--hosts", "b:1", "--kill", "bridge-c@10s"]),
            expect: vec!["--kill", "no host 'c'"],
        },
        Case {
            name: "run: --methods unknown",
            input: run(vec!["--methods", "saude,greedy"]),
            expect: vec!["--methods", "greedy"],
        },
        Case { name: "run: --agents zero", input: run(vec!["--agents", "0"]), expect: vec!["--agents"] },
        Case {
            name: "run: --duration zero",
            input: run(vec!["--duration", "0s"]),
            expect: vec!["--duration"],
        },
        Case {
            name: "run: --clock unknown",
            input: run(vec!["--clock", "fast"]),
            expect: vec!["--clock", "fast"],
        },
        Case { name: "run: --trials zero", input: run(vec!["--trials", "0"]), expect: vec!["--trials"] },
        Case {
            name: "run: --burst-loss without burst",
            input: run(vec!["--burst-loss", "0.3"]),
            expect: vec!["--burst-loss"],
        },
        Case {
            name: "run: --duplicate above 1",
            input: run(vec!["--duplicate", "2"]),
            expect: vec!["--duplicate"],
        },
        Case {
            name: "run: --partition without window",
            input: run(vec!["--partition", "0,1@5m"]),
            expect: vec!["--partition"],
        },
        Case {
            name: "run: --partition of an unknown agent",
            input: run(vec!["--partition", "0,7@5s-10s"]),
            expect: vec!["--partition", "7"],
        },
        Case {
            name: "run: --sweep of an unknown fault",
            input: run(vec!["--sweep", "gremlins=0,1"]),
            expect: vec!["--sweep", "gremlins"],
        },
        Case {
            name: "run: --sweep level out of range",
            input: run(vec!["--sweep", "ack-loss=0,3"]),
            expect: vec!["--sweep", "3"],
        },
        Case { name: "run: --seed not a number", input: run(vec!["--seed", "abc"]), expect: vec!["--seed"] },
        Case {
            name: "run: --remote host not in --hosts",
            input: run(vec!["--agents", "2", "--hosts", "b:1", "--remote", "c"]),
            expect: vec!["--remote c", "not one of the other hosts"],
        },
        Case {
            name: "run: --listen not tcp",
            input: run(vec!["--agents", "2", "--hosts", "b:1", "--listen", "udp/0.0.0.0:7447"]),
            expect: vec!["--listen", "tcp/"],
        },
        Case {
            name: "join: --host is the main host",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "join",
                    "--connect",
                    "tcp/127.0.0.1:1",
                    "--run-id",
                    "1",
                    "--host",
                    "main",
                    "--hosts",
                    "b:1",
                    "--agents",
                    "2",
                    "--method",
                    "saude",
                    "--seed",
                    "1",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--host main", "other hosts"],
        },
        Case {
            name: "join: two methods",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "join",
                    "--connect",
                    "tcp/127.0.0.1:1",
                    "--run-id",
                    "1",
                    "--host",
                    "b",
                    "--hosts",
                    "b:1",
                    "--agents",
                    "2",
                    "--method",
                    "saude,dtag",
                    "--seed",
                    "1",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--method", "exactly one"],
        },
        // the world and agent processes' own options and files
        Case {
            name: "agent: fault rules file with a wrong type",
            input: Input::Raw {
                files: vec![(
                    "faults.toml",
                    "[faults]\n[[faults.rules]]\nduplicate = 0.1\nsenders = \"all\"\n".into(),
                )],
                args: vec![
                    "agent",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--run-id",
                    "1",
                    "--agent",
                    "0",
                    "--agents",
                    "2",
                    "--method",
                    "saude",
                    "--faults",
                    "{dir}/faults.toml",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["faults.toml", "line 4", "senders"],
        },
        Case {
            name: "agent: task description that is not OWL",
            input: Input::Raw {
                files: vec![("task.owl", "<rdf:RDF><owl:Class".into())],
                args: vec![
                    "agent",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--run-id",
                    "1",
                    "--agent",
                    "0",
                    "--agents",
                    "2",
                    "--method",
                    "saude",
                    "--task",
                    "{dir}/task.owl",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["task.owl"],
        },
        Case {
            name: "agent: unknown method",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "agent",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--run-id",
                    "1",
                    "--agent",
                    "0",
                    "--agents",
                    "2",
                    "--method",
                    "greedy",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--method", "greedy"],
        },
        Case {
            name: "world: duration without a unit",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "world",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--run-id",
                    "1",
                    "--duration",
                    "5parsec",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--duration", "5parsec"],
        },
        // checks of the whole run, before anything starts (scenario::check)
        Case {
            name: "run: --duration longer than sim time can hold",
            input: run(vec!["--duration", "99999999999999999h"]),
            expect: vec!["--duration", "99999999999999999h", "too long"],
        },
        Case {
            name: "run: --duration longer than a week",
            input: run(vec!["--duration", "200h"]),
            expect: vec!["--duration", "8.3 days", "7 days (604800 s)"],
        },
        Case {
            name: "run: --agents beyond the bus",
            input: run(vec!["--agents", "129"]),
            expect: vec!["--agents", "129"],
        },
        Case {
            name: "run: a robot faster than plausible",
            input: run_with(scenario_text(|s| s.replace("max_velocity = 0.4", "max_velocity = 12"), "")),
            expect: vec!["scenario.toml:10: field 'robots[0].max_velocity'", "12 m/s", "10 m/s"],
        },
        Case {
            name: "validate: an acceleration above the bound",
            input: v(
                "scenario.toml",
                &scenario_text(|s| s.replacen("max_acceleration = 1.0", "max_acceleration = 25", 1), ""),
            ),
            expect: vec!["scenario.toml:11: field 'robots[0].max_acceleration'", "20 m/s²"],
        },
        Case {
            name: "run: a start inside a wall closed at t = 0",
            input: run_with(scenario_text(|s| s, WALL_ON_START)),
            expect: vec![
                "scenario.toml:14: field 'robots[0].start_vertex'",
                "moving wall 'door'",
                "t = 0 (closed)",
            ],
        },
        Case {
            name: "validate: a start inside a wall closed at t = 0",
            input: v("scenario.toml", &scenario_text(|s| s, WALL_ON_START)),
            expect: vec!["robots[0].start_vertex", "moving wall 'door'"],
        },
        Case {
            name: "run: --set with an unknown parameter lists the valid keys",
            input: run(vec!["--set", "saude.windw=2s"]),
            expect: vec!["--set", "saude.windw", "unknown parameter 'windw'", "valid: alpha_ppm"],
        },
        Case {
            name: "run: --set with a bad value says what is expected",
            input: run(vec!["--set", "dtag.theta_nav=steep"]),
            expect: vec!["dtag.theta_nav", "'steep' is not a finite number"],
        },
        Case {
            name: "run: --set without a value",
            input: run(vec!["--set", "saude.window"]),
            expect: vec!["--set", "expected SECTION.KEY=VALUE"],
        },
        Case {
            name: "run: a [methods] table with an unknown section names its line",
            input: run_with(scenario_text(|s| s, "\n[methods.saud]\nwindow = \"2s\"\n")),
            expect: vec![
                "scenario.toml:",
                "methods.saud.window",
                "use SECTION.KEY with SECTION one of saude",
            ],
        },
        Case {
            name: "run: a patrol graph that is not strongly connected",
            input: Input::Raw {
                files: vec![
                    ("island.graph", graph_with_island()),
                    ("island.toml", scenario_text(|s| s.replace("grid.graph", "island.graph"), "")),
                ],
                args: vec!["run", "--scenario", "{dir}/island.toml", "--quiet", "--out", "{dir}/out"],
            },
            expect: vec![
                "island.graph:",
                "not strongly connected",
                "vertex 24 cannot be reached from vertex 0",
            ],
        },
        Case {
            name: "validate: a patrol graph that is not strongly connected",
            input: v("grid.graph", &graph_with_island()),
            expect: vec!["grid.graph:", "not strongly connected"],
        },
        Case {
            name: "world: --duration 200h",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "world",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--duration",
                    "200h",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--duration", "7 days"],
        },
        Case {
            name: "world: --agents beyond the bus",
            input: Input::Raw {
                files: vec![],
                args: vec![
                    "world",
                    "--scenario",
                    "{dir}/scenario.toml",
                    "--agents",
                    "129",
                    "--out",
                    "{dir}/out",
                ],
            },
            expect: vec!["--agents", "team of 129", "1 to 128"],
        },
        // report
        Case {
            name: "report: no such folder",
            input: Input::Raw { files: vec![], args: vec!["report", "{dir}/no-run-here"] },
            expect: vec!["no-run-here", "no such folder"],
        },
        Case {
            name: "report: malformed summary.json",
            input: Input::Raw {
                files: vec![("summary.json", "{\"trials\": [".into())],
                args: vec!["report", "{dir}"],
            },
            expect: vec!["summary.json"],
        },
        Case {
            name: "run: [experiment] table with a typo",
            input: run_with(scenario_text(|s| s, "\n[experiment]\ntrails = 3\n")),
            expect: vec!["scenario.toml", "trails"],
        },
        Case {
            name: "run: scenario with a broken graph",
            input: run_with(scenario_text(|s| s.replace("grid.graph", "missing.graph"), "")),
            expect: vec!["missing.graph"],
        },
    ]
}

fn run_case(case: &Case, dir: &Path) -> std::process::Output {
    copy_grid(dir);
    match &case.input {
        Input::Validate { file, contents } => {
            let path: PathBuf = dir.join(file);
            std::fs::write(&path, contents).unwrap();
            run_patrolbench(&["world", "--validate", path.to_str().unwrap()])
        }
        Input::Raw { files, args } => {
            std::fs::write(dir.join("scenario.toml"), valid()).unwrap();
            for (name, text) in files {
                std::fs::write(dir.join(name), text).unwrap();
            }
            let d = dir.display().to_string();
            let args: Vec<String> = args.iter().map(|a| a.replace("{dir}", &d)).collect();
            let refs: Vec<&str> = args.iter().map(String::as_str).collect();
            run_patrolbench(&refs)
        }
        Input::Run { scenario, options } => {
            let path = dir.join("scenario.toml");
            std::fs::write(&path, scenario).unwrap();
            let out = dir.join("out");
            let mut args =
                vec!["run", "--scenario", path.to_str().unwrap(), "--quiet", "--out", out.to_str().unwrap()];
            args.extend(options.iter().copied());
            run_patrolbench(&args)
        }
    }
}

#[test]
fn every_malformed_input_gets_a_clear_message_and_no_panic() {
    let base = scratch("bad-input");
    let cases = cases();
    assert!(cases.len() >= 20);
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let dir = base.join(format!("case-{i:02}"));
        std::fs::create_dir_all(&dir).unwrap();
        let o = run_case(case, &dir);
        let stderr = String::from_utf8_lossy(&o.stderr);
        let all = format!("{stderr}{}", String::from_utf8_lossy(&o.stdout));
        let missing: Vec<_> = case.expect.iter().filter(|e| !all.contains(**e)).collect();
        if o.status.code() != Some(2) || stderr.contains("panicked") || !missing.is_empty() {
            failures.push(format!("{}: missing {missing:?}; {}", case.name, describe(&o)));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
}

#[test]
fn the_valid_base_scenario_of_the_table_validates() {
    let dir = scratch("bad-input-base");
    copy_grid(&dir);
    std::fs::write(dir.join("scenario.toml"), valid()).unwrap();
    let o = run_patrolbench(&["world", "--validate", dir.join("scenario.toml").to_str().unwrap()]);
    assert!(o.status.success(), "{}", describe(&o));
}
