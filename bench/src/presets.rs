//! Presets: named experiments. Each is an embedded scenario file (which `patrolbench presets
//! --write NAME DIR` writes out for the user to copy and edit) plus the experiment defaults the
//! scenario's `[experiment]` table holds: methods, team sizes, trials, duration, faults.

use scenario::faults::{FaultConfig, FaultRule, LossModel, Partition};
use scenario::time::parse_duration;
use serde::Deserialize;

/// The `[experiment]` table of a scenario file: what `patrolbench run --scenario FILE` does by
/// default (command-line options override each field).
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// e.g. `["saude", "dtap", "dtas", "dtag"]`
    pub methods: Option<Vec<String>>,
    /// Team sizes, e.g. `[2, 4, 6]`.
    pub agents: Option<Vec<usize>>,
    pub trials: Option<u32>,
    /// Overrides the scenario's own duration, e.g. `"30m"`.
    pub duration: Option<String>,
    /// `lockstep`, `realtime` or `realtime:FACTOR`.
    pub clock: Option<String>,
    /// `AGENT@TIME[:RESTART_AT]` crash faults.
    pub kill: Option<Vec<String>>,
    /// As `--loss`, `--ack-loss`, `--latency`.
    pub loss: Option<f64>,
    pub ack_loss: Option<f64>,
    pub latency: Option<String>,
    /// As `--burst-loss P:MEAN_BURST`, `--duplicate P`, `--reorder P`, `--partition SPEC`.
    pub burst_loss: Option<String>,
    pub duplicate: Option<f64>,
    pub reorder: Option<f64>,
    pub partition: Option<Vec<String>>,
    /// As `--hosts HOST:AGENTS[;...]`: agents on other (bridged) hosts.
    pub hosts: Option<String>,
}

/// Read the `[experiment]` table of a scenario TOML (absent: all defaults).
pub fn experiment_of(toml_text: &str, file: &str) -> Result<Experiment, String> {
    #[derive(Deserialize)]
    struct Outer {
        #[serde(default)]
        experiment: Option<Experiment>,
    }
    // Only the `experiment` table is read here; the rest is the scenario loader's business.
    let table: toml::Table = toml_text.parse().map_err(|e: toml::de::Error| format!("{file}: {e}"))?;
    let Some(value) = table.get("experiment") else { return Ok(Experiment::default()) };
    let outer: Outer = toml::Table::from_iter([("experiment".to_string(), value.clone())])
        .try_into()
        .map_err(|e: toml::de::Error| format!("{file}: [experiment]: {}", e.message()))?;
    Ok(outer.experiment.unwrap_or_default())
}

/// A named experiment: an embedded scenario plus the `[experiment]` table appended to it when it
/// is written out (into a run folder, or by `presets --write` for the user to edit).
pub struct Preset {
    pub name: &'static str,
    pub summary: &'static str,
    /// The embedded scenario it runs (see `scenario::embedded`).
    pub scenario: &'static str,
    /// The `[experiment]` table, as TOML.
    pub experiment: &'static str,
}

macro_rules! experiment {
    ($($line:expr),* $(,)?) => { concat!("\n[experiment]   # read by patrolbench run; command-line options override it\n", $($line, "\n"),*) };
}

/// Every preset; `patrolbench run` without options runs `default`.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "default",
        summary: "Cumberland, the four methods, a heterogeneous team of 4 (Table 2), 30 simulated minutes, lockstep, one trial each",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "paper-virtual",
        summary: "the paper's virtual experiment (Table 1): Cumberland, 2 / 4 / 6 robots of Table 2, 3 trials per test, 30 min, walls moved every 10 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [2, 4, 6]",
            "trials = 3",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "grid-test",
        summary: "small grid map, 2 robots, the four methods, 5 min: a quick smoke test",
        scenario: "grid-test",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [2]",
            "trials = 1",
            r#"duration = "5m""#
        ),
    },
    Preset {
        name: "stress-24",
        summary: "scaling: 24 SAUDE agent processes on Cumberland (the Table 2 team repeated), 30 min, lockstep",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [24]",
            "trials = 1",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "stress-48",
        summary: "scaling: 48 SAUDE agent processes on Cumberland (the Table 2 team repeated), 30 min, lockstep",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [48]",
            "trials = 1",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "ack-loss-50",
        summary: "fault injection: SAUDE, 4 robots, half of all acknowledgements lost, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            "ack_loss = 0.5"
        ),
    },
    Preset {
        name: "crash",
        summary: "fault injection: 4 robots, agent 1 SIGKILLed at minute 10, the four methods, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"kill = ["1@10m"]"#
        ),
    },
    Preset {
        name: "paper-real",
        summary: "the paper's real-robot experiment (Table 1): authored 10-target conference room (after Fig. 12), the 3 real robots of Table 2 (depth cameras), 3 trials, 30 min, walls moved every 10 min, a walking person",
        scenario: "paper-real",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [3]",
            "trials = 3",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "paper-mixed",
        summary: "the paper's real-with-virtual experiment (Table 1): the paper-real room, 3 real robots (depth cameras) + 1 virtual robot (laser) of Table 2, 3 trials, 30 min",
        scenario: "paper-mixed",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 3",
            r#"duration = "30m""#
        ),
    },
    Preset {
        name: "ack-loss-10",
        summary: "fault injection: SAUDE, 4 robots, 10% of acknowledgements lost, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"ack_loss = 0.1"#
        ),
    },
    Preset {
        name: "ack-loss-30",
        summary: "fault injection: SAUDE, 4 robots, 30% of acknowledgements lost, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"ack_loss = 0.3"#
        ),
    },
    Preset {
        name: "ack-loss-90",
        summary: "fault injection: SAUDE, 4 robots, 90% of acknowledgements lost, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"ack_loss = 0.9"#
        ),
    },
    Preset {
        name: "loss-30",
        summary: "fault injection: the four methods, 4 robots, 30% of all coordination messages lost (independently), 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"loss = 0.3"#
        ),
    },
    Preset {
        name: "burst-loss-30",
        summary: "fault injection: the four methods, 4 robots, 30% of coordination messages lost in bursts of 5 on average (Gilbert-Elliott), 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"burst_loss = "0.3:5""#
        ),
    },
    Preset {
        name: "latency-2s",
        summary: "fault injection: the four methods, 4 robots, coordination messages 2 s late with +-1.5 s jitter, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"latency = "2s:1500ms""#
        ),
    },
    Preset {
        name: "dup-reorder",
        summary: "fault injection: the four methods, 4 robots, 10% of coordination messages duplicated and 10% reordered, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"duplicate = 0.1"#,
            r#"reorder = 0.1"#
        ),
    },
    Preset {
        name: "partition",
        summary: "fault injection: the four methods, 4 robots, robots 0 and 1 cut off from 2 and 3 from minute 5 to 10, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"partition = ["0,1@5m-10m"]"#
        ),
    },
    Preset {
        name: "crash-restart",
        summary: "fault injection: the four methods, 4 robots, agent 1 SIGKILLed at minute 10 and restarted at minute 15, 30 min",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude", "dtap", "dtas", "dtag"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"kill = ["1@10m:15m"]"#
        ),
    },
    Preset {
        name: "world-crash",
        summary: "fault injection: SAUDE, 4 robots, the world process SIGKILLed at minute 5 (agents must exit by themselves; no results)",
        scenario: "cumberland",
        experiment: experiment!(
            r#"methods = ["saude"]"#,
            "agents = [4]",
            "trials = 1",
            r#"duration = "30m""#,
            r#"kill = ["world@5m"]"#
        ),
    },
];

/// A preset's embedded scenario and the text of its scenario file: the embedded file with the
/// preset's `[experiment]` table appended.
pub fn preset_text(p: &Preset) -> Result<(&'static scenario::embedded::EmbeddedScenario, String), String> {
    let embedded = scenario::embedded::find(p.scenario)
        .ok_or_else(|| format!("preset {}: no embedded scenario {}", p.name, p.scenario))?;
    let toml = embedded.files.iter().find(|f| f.path == embedded.toml).map(|f| f.bytes).unwrap_or_default();
    let mut text = String::from_utf8(toml.to_vec())
        .map_err(|_| format!("preset {}: {} is not UTF-8 text", p.name, embedded.toml))?;
    text.push_str(&format!("\n# preset '{}': {}\n", p.name, p.summary));
    text.push_str(p.experiment);
    Ok((embedded, text))
}

/// Write a preset's scenario files into `dir` with its `[experiment]` table appended to the
/// scenario file ([`preset_text`]); returns the scenario file's path. Overwrites.
pub fn write_preset(p: &Preset, dir: &std::path::Path) -> std::io::Result<std::path::PathBuf> {
    let (embedded, text) =
        preset_text(p).map_err(|e| std::io::Error::new(std::io::ErrorKind::NotFound, e))?;
    let path = embedded.write_to(dir)?;
    std::fs::write(&path, text)?;
    Ok(path)
}

/// The files [`write_preset`] would write into `dir` that already exist.
pub fn existing_files(p: &Preset, dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    scenario::embedded::find(p.scenario)
        .map(|e| e.files.iter().map(|f| dir.join(f.path)).filter(|f| f.exists()).collect())
        .unwrap_or_default()
}

pub fn find(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

/// "OPTION NAME: unknown preset (did you mean 'X'?; see `patrolbench presets`)": the nearest
/// preset names by edit distance, offered when at most a third of the name is wrong.
pub fn unknown_preset(option: &str, name: &str) -> String {
    let best = PRESETS.iter().map(|p| (edit_distance(name, p.name), p.name)).min();
    match best {
        Some((d, near)) if d <= (name.chars().count() / 3).max(2) => {
            format!("{option} {name}: unknown preset (did you mean '{near}'? see `patrolbench presets`)")
        }
        _ => format!("{option} {name}: unknown preset (see `patrolbench presets`)"),
    }
}

/// Levenshtein distance over characters (insert, delete, substitute: cost 1).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != *cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

/// `--burst-loss P:MEAN_BURST`: bursty loss of every coordination message, as a Gilbert-Elliott
/// chain whose bad state loses everything and good state nothing, with a long-run loss rate of
/// `P` and bursts of `MEAN_BURST` messages on average (per link): `p_bad_to_good = 1 / MEAN_BURST`
/// and `p_good_to_bad = P * p_bad_to_good / (1 - P)` (the chain's stationary bad share is `P`).
pub fn burst_loss_rule(text: &str) -> Result<FaultRule, String> {
    let err = |why: &str| format!("--burst-loss {text}: {why} (expected P:MEAN_BURST, e.g. 0.3:5)");
    let (p, burst) = text.split_once(':').ok_or_else(|| err("missing ':'"))?;
    let p: f64 = p.trim().parse().map_err(|_| err("P is not a number"))?;
    let burst: f64 = burst.trim().parse().map_err(|_| err("MEAN_BURST is not a number"))?;
    if !(0.0..1.0).contains(&p) {
        return Err(err("P must be in [0, 1)"));
    }
    if !(burst.is_finite() && burst >= 1.0) {
        return Err(err("MEAN_BURST must be a number of messages >= 1"));
    }
    let p_bad_to_good = 1.0 / burst;
    let p_good_to_bad = (p * p_bad_to_good / (1.0 - p)).min(1.0);
    Ok(FaultRule {
        kinds: Some(vec!["coordination".into()]),
        loss: Some(LossModel::GilbertElliott { p_good_to_bad, p_bad_to_good, loss_good: 0.0, loss_bad: 1.0 }),
        ..FaultRule::default()
    })
}

/// `--duplicate P` / `--reorder P`: every coordination message is delivered twice / held back
/// (by the fault model's default reorder delay) with probability `P`.
pub fn probability_rule(option: &str, p: f64) -> Result<FaultRule, String> {
    if !(0.0..=1.0).contains(&p) {
        return Err(format!("--{option} {p}: a probability must be in [0, 1]"));
    }
    let mut rule = FaultRule { kinds: Some(vec!["coordination".into()]), ..FaultRule::default() };
    if option == "duplicate" {
        rule.duplicate = p;
    } else {
        rule.reorder = p;
    }
    Ok(rule)
}

/// `--partition AGENTS@FROM-UNTIL`, e.g. `0,1@5m-10m`: those agents hear nobody else and nobody
/// hears them (every message kind) from FROM until UNTIL (sim time).
pub fn partition_rule(text: &str) -> Result<FaultRule, String> {
    let err =
        |why: String| format!("--partition {text}: {why} (expected AGENTS@FROM-UNTIL, e.g. 0,1@5m-10m)");
    let (agents, window) = text.split_once('@').ok_or_else(|| err("missing '@'".into()))?;
    let agents = agents
        .split(',')
        .map(|a| a.trim().parse::<u32>().map_err(|_| err(format!("'{a}' is not an agent number"))))
        .collect::<Result<Vec<_>, _>>()?;
    let (from, until) =
        window.split_once('-').ok_or_else(|| err("missing '-' between FROM and UNTIL".into()))?;
    let from = parse_duration(from).map_err(|e| err(format!("FROM: {e}")))?;
    let until = parse_duration(until).map_err(|e| err(format!("UNTIL: {e}")))?;
    if until <= from {
        return Err(err("UNTIL must come after FROM".into()));
    }
    Ok(FaultRule {
        partitions: vec![Partition { agents, from: from.into(), until: until.into() }],
        ..FaultRule::default()
    })
}

/// The effective fault model of a run: the scenario's `[faults]` table, plus the command-line
/// fault options appended as further rules.
pub fn merge_faults(scenario: Option<&FaultConfig>, options: FaultConfig) -> FaultConfig {
    let mut rules = scenario.map(|f| f.rules.clone()).unwrap_or_default();
    rules.extend(options.rules);
    FaultConfig { rules }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiment_table_is_read_and_checked() {
        let e = experiment_of(
            "name = 'x'\n[experiment]\nmethods = ['saude']\nagents = [2, 4]\ntrials = 3\n",
            "s.toml",
        )
        .unwrap();
        assert_eq!(e.methods.unwrap(), vec!["saude"]);
        assert_eq!(e.agents.unwrap(), vec![2, 4]);
        assert_eq!(e.trials, Some(3));
        assert_eq!(experiment_of("name = 'x'\n", "s.toml").unwrap(), Experiment::default());
        let err = experiment_of("[experiment]\ntrails = 3\n", "s.toml").unwrap_err();
        assert!(err.contains("s.toml") && err.contains("trails"), "{err}");
    }

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("crash", "crash"), 0);
        assert_eq!(edit_distance("crsh", "crash"), 1);
        assert_eq!(edit_distance("grid-tset", "grid-test"), 2);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn a_misspelt_preset_gets_the_nearest_name() {
        let e = unknown_preset("--preset", "paper-virtul");
        assert!(e.contains("did you mean 'paper-virtual'?"), "{e}");
        let e = unknown_preset("--preset", "grid-tset");
        assert!(e.contains("did you mean 'grid-test'?"), "{e}");
        let e = unknown_preset("--preset", "zzzzzzzzzz");
        assert!(!e.contains("did you mean") && e.contains("--preset zzzzzzzzzz: unknown preset"), "{e}");
    }

    #[test]
    fn existing_files_are_found_before_writing() {
        let dir = std::env::temp_dir().join(format!("term-presets-exist-{}", std::process::id()));
        let p = find("grid-test").unwrap();
        assert!(existing_files(p, &dir).is_empty());
        write_preset(p, &dir).unwrap();
        let found = existing_files(p, &dir);
        assert!(found.contains(&dir.join("scenarios/grid-test.toml")), "{found:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_preset_writes_a_valid_scenario_with_its_experiment() {
        let dir = std::env::temp_dir().join(format!("pb-presets-{}", std::process::id()));
        for p in PRESETS {
            let path = write_preset(p, &dir.join(p.name)).unwrap();
            scenario::spec::load(&path).unwrap_or_else(|e| panic!("{}: {e}", p.name));
            let text = std::fs::read_to_string(&path).unwrap();
            let e = experiment_of(&text, p.name).unwrap();
            assert!(e.agents.is_some() && e.methods.is_some() && e.trials.is_some(), "{}", p.name);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
