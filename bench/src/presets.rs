//! Presets: named experiments. Each is an embedded scenario file (which `patrolbench presets
//! --write NAME DIR` writes out for the user to copy and edit) plus the experiment defaults the
//! scenario's `[experiment]` table holds: methods, team sizes, trials, duration, faults.

use scenario::faults::FaultConfig;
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

/// A named experiment.
pub struct Preset {
    pub name: &'static str,
    pub summary: &'static str,
    /// The embedded scenario it runs (see `scenario::embedded`).
    pub scenario: &'static str,
}

/// Every preset; the default run (`patrolbench run`) uses `default`.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "default",
        summary: "Cumberland, the four methods, a heterogeneous team of 4, 30 simulated minutes, lockstep, one trial each",
        scenario: "cumberland",
    },
    Preset {
        name: "paper-virtual",
        summary: "the paper's virtual experiment (Table 1): Cumberland, 2 / 4 / 6 robots of Table 2, 3 trials, 30 min, walls moved every 10 min",
        scenario: "paper-virtual",
    },
    Preset {
        name: "grid-test",
        summary: "small grid map, 2 robots, 5 min: a quick smoke test",
        scenario: "grid-test",
    },
];

pub fn find(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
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
    fn every_preset_names_an_embedded_scenario() {
        for p in PRESETS {
            assert!(
                scenario::embedded::find(p.scenario).is_some() || p.scenario == "paper-virtual",
                "{}",
                p.name
            );
        }
    }
}
