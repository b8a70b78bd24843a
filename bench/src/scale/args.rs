//! `patrolbench scale`'s options and their pure resolution: the sweep is a lockstep `run` of
//! one method, one trial per team size, resolved by `run`'s own rules (so the team bound is
//! `bus::wire::MAX_TEAM` and every scenario check applies), with what `scale` cannot measure
//! refused by name.

use std::path::{Path, PathBuf};

use clap::{Args, Parser};

use crate::plan;
use crate::presets::Preset;
use crate::run::RunConfig;
use crate::run_args::{self, RunArgs, RunEnv, ScenarioInput, UsageError};

#[derive(Args, Debug, Clone)]
pub(crate) struct ScaleArgs {
    /// Team sizes, comma-separated; each a full lockstep run and the world alone with scripted
    /// robots (at most bus::wire::MAX_TEAM agents).
    #[arg(long, default_value = "6,24,48")]
    pub(crate) agents: String,
    /// Simulated duration of each run (s, m, h suffixes).
    #[arg(long, default_value = "5m")]
    pub(crate) duration: String,
    /// A preset (see `patrolbench presets`); default: the embedded default.
    #[arg(long, conflicts_with = "scenario")]
    pub(crate) preset: Option<String>,
    /// A scenario file (TOML).
    #[arg(long)]
    pub(crate) scenario: Option<PathBuf>,
    /// The method every agent of the full runs uses: saude, dtap, dtas or dtag.
    #[arg(long, default_value = "saude")]
    pub(crate) method: String,
    /// Run seed (each team size's seed derives from it as in `run`; the world alone uses it too).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Output folder (default: a new folder under runs/).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Measure each team size this many times, each time the world alone then the full run;
    /// each row shows the measurement with the median ratio (this machine's speed drifts).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=20))]
    pub(crate) repeat: u16,
    /// How the agents' broadcasts travel in the full runs: relayed or direct (as `run
    /// --broadcasts`).
    #[arg(long, default_value = "relayed", value_parser = ["relayed", "direct"])]
    pub(crate) broadcasts: String,
    /// No progress lines on stderr.
    #[arg(long)]
    pub(crate) quiet: bool,
}

/// A resolved sweep: the run configuration of every team size at once (each measurement
/// narrows it to one), the preset to write, the scenario check's warnings.
pub(crate) struct ScaleConfig {
    pub(crate) run: RunConfig,
    /// Measurements per team size.
    pub(crate) repeat: usize,
    /// No progress lines.
    pub(crate) quiet: bool,
    pub(crate) preset: Option<&'static Preset>,
    /// A `--scenario` sweep's files, copied into the output folder as `run` does.
    pub(crate) copies: Vec<(PathBuf, Vec<u8>)>,
    pub(crate) warnings: Vec<String>,
}

/// `run`'s options for the sweep: one method, one trial, one trial at a time (a second trial
/// beside it would load the machine the measurement is about), lockstep.
fn run_args(a: &ScaleArgs, method: &str) -> Result<RunArgs, UsageError> {
    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        run: RunArgs,
    }
    let mut list: Vec<String> =
        ["run", "--methods", method, "--agents", a.agents.as_str(), "--duration", a.duration.as_str()]
            .iter()
            .map(|s| s.to_string())
            .collect();
    list.extend(["--trials", "1", "--jobs", "1", "--clock", "lockstep"].iter().map(|s| s.to_string()));
    list.extend(["--broadcasts".into(), a.broadcasts.clone()]);
    if let Some(p) = &a.preset {
        list.extend(["--preset".into(), p.clone()]);
    }
    if let Some(s) = &a.scenario {
        list.extend(["--scenario".into(), s.display().to_string()]);
    }
    if let Some(s) = a.seed {
        list.extend(["--seed".into(), s.to_string()]);
    }
    if a.quiet {
        list.push("--quiet".into());
    }
    // The values are passed through as text; clap only places them.
    Cmd::try_parse_from(&list).map(|c| c.run).map_err(|e| UsageError(e.to_string()))
}

/// Resolve the sweep (pure: `input` and `env` are read by the caller).
pub(crate) fn resolve(
    a: &ScaleArgs,
    input: ScenarioInput,
    out: PathBuf,
    env: &RunEnv,
) -> Result<ScaleConfig, UsageError> {
    let methods = plan::parse_methods(&a.method).map_err(|e| UsageError(format!("--method: {e}")))?;
    if methods.len() != 1 {
        return Err(UsageError(format!("--method {}: scale runs one method", a.method)));
    }
    let file = input.file.display().to_string();
    let r = run_args::resolve(&run_args(a, methods[0].name())?, input, out, env)?;
    let run = r.config;
    // The world alone cannot repeat a crash or another host: the two would not compare.
    if let Some(k) = run.kills.first() {
        return Err(UsageError(format!(
            "{file}: [experiment] kill ({}): scale measures undisturbed runs; use a scenario without kills",
            k.process()
        )));
    }
    if let Some(h) = &run.hosts {
        return Err(UsageError(format!(
            "{file}: [experiment] hosts ({}): scale measures one host; use a scenario without hosts",
            h.spec
        )));
    }
    if !run.faults.rules.is_empty() {
        return Err(UsageError(format!(
            "{file}: fault rules ([faults], or [experiment] loss, latency, ...): scale measures undisturbed runs; use a scenario without them"
        )));
    }
    Ok(ScaleConfig {
        run,
        repeat: usize::from(a.repeat),
        quiet: a.quiet,
        preset: r.preset,
        copies: r.copies,
        warnings: r.warnings,
    })
}

/// Resolve against this process's environment and create the output folder (with the preset's
/// files): `scale`'s whole start-up before any process starts.
pub(crate) fn resolve_scale(a: &ScaleArgs) -> Result<ScaleConfig, UsageError> {
    let out = a.out.clone().unwrap_or_else(run_args::default_out);
    let probe = run_args(a, "saude")?;
    run_args::check_out_is_new(&out)?;
    let input = run_args::read_scenario(&probe, &out)?;
    let cfg = resolve(a, input, out, &RunEnv::current())?;
    for w in &cfg.warnings {
        eprintln!("patrolbench scale: warning: {w}");
    }
    run_args::create_run_folder(&run_args::ResolvedRun {
        config: cfg.run.clone(),
        preset: cfg.preset,
        copies: cfg.copies.clone(),
        warnings: Vec::new(),
    })?;
    Ok(cfg)
}

/// Where a team size's full run and its world-alone run write.
/// The full run's folder of a team size (and measurement `repeat`, counted from 1, of a
/// repeated sweep).
pub(crate) fn run_dir(base: &Path, agents: usize, repeat: Option<usize>) -> PathBuf {
    base.join(format!("full-{agents}r{}", repeat.map_or_else(String::new, |k| format!("-{k}"))))
}

/// The world alone's folder, named as [`run_dir`].
pub(crate) fn world_dir(base: &Path, agents: usize, repeat: Option<usize>) -> PathBuf {
    base.join(format!("world-{agents}r{}", repeat.map_or_else(String::new, |k| format!("-{k}"))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        args: ScaleArgs,
    }

    const OUT: &str = "/nonexistent/scale-test/out";

    fn fake_bridge() -> Result<PathBuf, String> {
        Err("no bridge in this test".into())
    }

    fn try_resolve(list: &[&str]) -> Result<ScaleConfig, UsageError> {
        let a = Cmd::try_parse_from(std::iter::once("scale").chain(list.iter().copied()))
            .expect("clap accepts these")
            .args;
        let env = RunEnv {
            program: Ok(PathBuf::from("/fake/patrolbench")),
            cores: 2,
            created_by: "patrolbench scale --test".into(),
            bridge_program: &fake_bridge,
        };
        let input = run_args::read_scenario(&run_args(&a, "saude")?, Path::new(OUT))?;
        resolve(&a, input, PathBuf::from(OUT), &env)
    }

    fn error(list: &[&str]) -> String {
        match try_resolve(list) {
            Ok(_) => panic!("{list:?} resolved, expected an error"),
            Err(UsageError(e)) => e,
        }
    }

    #[test]
    fn the_default_sweep_is_saude_lockstep_one_trial_at_a_time() {
        let c = try_resolve(&[]).unwrap_or_else(|e| panic!("{}", e.0)).run;
        assert_eq!(c.team_sizes, vec![6, 24, 48]);
        assert_eq!(c.methods, vec![plan::Method::Saude]);
        assert_eq!((c.trials, c.jobs), (1, 1));
        assert_eq!(c.clock, crate::trial::ClockMode::Lockstep);
        assert_eq!(c.duration, scenario::time::SimDuration::from_secs(300));
        assert!(c.kills.is_empty() && c.hosts.is_none());
        let c = try_resolve(&["--agents", "6,12", "--duration", "30s", "--method", "dtap", "--seed", "7"])
            .unwrap_or_else(|e| panic!("{}", e.0))
            .run;
        assert_eq!((c.team_sizes, c.methods, c.seed), (vec![6, 12], vec![plan::Method::Dtap], 7));
    }

    #[test]
    fn the_team_bound_is_the_wire_format_s() {
        let max = bus::wire::MAX_TEAM;
        let c = try_resolve(&["--agents", &max.to_string()]).unwrap_or_else(|e| panic!("{}", e.0)).run;
        assert_eq!(c.team_sizes, vec![max]);
        let e = error(&["--agents", &format!("6,{}", max + 1)]);
        assert!(e.starts_with("--agents:") && e.contains(&format!("1..={max}")), "{e}");
    }

    #[test]
    fn every_bad_value_is_named_by_its_option() {
        for (list, option) in [
            (&["--agents", "0"][..], "--agents"),
            (&["--agents", "6,x"], "--agents"),
            (&["--agents", "6,6"], "--agents"),
            (&["--duration", "0s"], "--duration"),
            (&["--duration", "five"], "--duration"),
            (&["--method", "sade"], "--method"),
            (&["--method", "saude,dtap"], "--method"),
            (&["--preset", "nonesuch"], "--preset"),
        ] {
            let e = error(list);
            assert!(e.starts_with(option), "{list:?}: {e}");
        }
    }

    #[test]
    fn a_scenario_with_kills_or_faults_is_refused_by_its_field() {
        let e = error(&["--preset", "crash", "--duration", "30m"]);
        assert!(e.contains("[experiment] kill") && e.contains("undisturbed"), "{e}");
        let e = error(&["--preset", "loss-30"]);
        assert!(e.contains("[faults]") && e.contains("undisturbed"), "{e}");
    }
}
