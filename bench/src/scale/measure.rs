//! The figures of one measurement, read from what its processes left: the world's `world.json`
//! (sim time, targets) and `world-timing.json` (its tick loop's timing) and, for a full run,
//! the harness's `harness.json` (`process_usage`: peak RSS and user+sys CPU of every child, from `wait4`).
//! A measurement that did not end ok has no figures at all (`figures: null`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::status::TrialStatus;

/// One measurement: how it ended and, only when it ended ok, its figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measured<T> {
    pub status: TrialStatus,
    /// Why it failed, one line (None when ok).
    pub failure: Option<String>,
    /// Its folder, relative to the sweep's.
    pub dir: String,
    pub figures: Option<T>,
}

impl<T> Measured<T> {
    pub fn ok(&self) -> Option<&T> {
        self.figures.as_ref().filter(|_| self.status == TrialStatus::Ok)
    }
}

/// Milliseconds per control tick (the lockstep unit: one round of every agent), the world's
/// tick-loop thread: CPU in all, and wall time per phase (see `world::timing`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerControlTick {
    pub cpu: f64,
    pub physics: f64,
    pub sensors: f64,
    pub publishing: f64,
    pub waiting: f64,
    /// The scripted driver (the world alone only).
    pub driver: f64,
}

/// What the world of either measurement says of itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldFigures {
    pub sim_seconds: f64,
    /// Wall seconds of the world's tick loop (start-up and wind-down excluded).
    pub loop_wall_seconds: f64,
    /// Simulated seconds per wall second of the tick loop.
    pub realtime_factor: f64,
    /// The world process's user+sys CPU, start to exit.
    pub world_cpu_seconds: f64,
    pub world_peak_rss_mib: f64,
    pub world_per_control_tick_ms: PerControlTick,
    pub targets: u64,
    pub targets_never_visited: Vec<u64>,
    pub all_targets_visited: bool,
}

/// Max and mean over the agents.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaxMean {
    pub max: f64,
    pub mean: f64,
}

/// A full run's figures: its world's, the whole trial's wall time and the agents' usage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FullFigures {
    #[serde(flatten)]
    pub world: WorldFigures,
    /// The trial's wall seconds as the harness saw them, start-up of every process included.
    pub trial_wall_seconds: f64,
    pub realtime_factor_with_startup: f64,
    pub agent_peak_rss_mib: MaxMean,
    /// User+sys CPU seconds of each agent process.
    pub agent_cpu_seconds: MaxMean,
}

/// One child's usage from `harness.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct ProcessUsage {
    pub name: String,
    pub max_rss_kib: u64,
    pub cpu_seconds: f64,
}

fn read_json(path: &Path) -> Result<serde_json::Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// `harness.json`'s `process_usage`.
pub fn process_usage(harness_json: &Path) -> Result<Vec<ProcessUsage>, String> {
    let v = read_json(harness_json)?;
    serde_json::from_value(v["process_usage"].clone())
        .map_err(|e| format!("{}: process_usage: {e}", harness_json.display()))
}

const MIB: f64 = 1024.0;

/// The world's figures from its `world.json` and its process's usage.
pub fn world_figures(world_json: &Path, cpu_seconds: f64, max_rss_kib: u64) -> Result<WorldFigures, String> {
    let mut v = read_json(world_json)?;
    v["timing"] = read_json(&world_json.with_file_name("world-timing.json"))?;
    let field = |path: &[&str]| -> Result<f64, String> {
        path.iter()
            .fold(&v, |v, k| &v[*k])
            .as_f64()
            .ok_or_else(|| format!("{}: no number at {}", world_json.display(), path.join(".")))
    };
    let sim_seconds = field(&["sim_seconds"])?;
    let loop_wall = field(&["timing", "loop_wall_seconds"])?;
    let control = field(&["timing", "control_ticks"])?.max(1.0);
    let ms = |phase: &str| field(&["timing", "phase_wall_seconds", phase]).map(|s| s * 1e3 / control);
    let per_tick = PerControlTick {
        cpu: field(&["timing", "loop_cpu_seconds"])? * 1e3 / control,
        physics: ms("physics")?,
        sensors: ms("sensors")?,
        publishing: ms("publishing")?,
        waiting: ms("waiting")?,
        driver: ms("driver")?,
    };
    let never: Vec<u64> = v["targets_never_visited"]
        .as_array()
        .ok_or_else(|| format!("{}: no targets_never_visited", world_json.display()))?
        .iter()
        .filter_map(|t| t.as_u64())
        .collect();
    Ok(WorldFigures {
        sim_seconds,
        loop_wall_seconds: loop_wall,
        realtime_factor: sim_seconds / loop_wall.max(1e-9),
        world_cpu_seconds: cpu_seconds,
        world_peak_rss_mib: max_rss_kib as f64 / MIB,
        world_per_control_tick_ms: per_tick,
        targets: field(&["targets"])? as u64,
        all_targets_visited: never.is_empty(),
        targets_never_visited: never,
    })
}

/// A full run's figures from its trial folder; `team` agents are expected in `process_usage`.
pub fn full_figures(trial_dir: &Path, team: usize, trial_wall_seconds: f64) -> Result<FullFigures, String> {
    let usage = process_usage(&trial_dir.join("harness.json"))?;
    let world = usage
        .iter()
        .find(|u| u.name == "world")
        .ok_or_else(|| format!("{}: no world in process_usage", trial_dir.display()))?;
    let world = world_figures(&trial_dir.join("world.json"), world.cpu_seconds, world.max_rss_kib)?;
    let agents: Vec<&ProcessUsage> = usage.iter().filter(|u| u.name.starts_with("agent-")).collect();
    if agents.len() != team {
        return Err(format!("{}: process_usage has {} agents of {team}", trial_dir.display(), agents.len()));
    }
    let max_mean = |f: &dyn Fn(&ProcessUsage) -> f64| MaxMean {
        max: agents.iter().map(|u| f(u)).fold(0.0, f64::max),
        mean: agents.iter().map(|u| f(u)).sum::<f64>() / team as f64,
    };
    Ok(FullFigures {
        realtime_factor_with_startup: world.sim_seconds / trial_wall_seconds.max(1e-9),
        world,
        trial_wall_seconds,
        agent_peak_rss_mib: max_mean(&|u| u.max_rss_kib as f64 / MIB),
        agent_cpu_seconds: max_mean(&|u| u.cpu_seconds),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world_json(never: &str) -> String {
        format!(r#"{{"sim_seconds": 30.0, "targets": 3, "targets_never_visited": {never}}}"#)
    }

    const TIMING: &str = r#"{"loop_wall_seconds": 2.0, "loop_cpu_seconds": 1.5, "physics_ticks": 1500,
        "control_ticks": 300, "phase_wall_seconds": {"physics": 0.3, "sensors": 0.6,
        "publishing": 0.15, "waiting": 0.9, "driver": 0.0}}"#;

    #[test]
    fn figures_come_from_the_world_and_harness_files() {
        let dir = std::env::temp_dir().join(format!("scale-measure-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("world.json"), world_json("[]")).unwrap();
        std::fs::write(dir.join("world-timing.json"), TIMING).unwrap();
        std::fs::write(
            dir.join("harness.json"),
            r#"{"process_usage": [{"name": "world", "pid": 1, "max_rss_kib": 10240, "cpu_seconds": 1.8},
               {"name": "agent-0", "pid": 2, "max_rss_kib": 2048, "cpu_seconds": 0.2},
               {"name": "agent-1", "pid": 3, "max_rss_kib": 4096, "cpu_seconds": 0.4}]}"#,
        )
        .unwrap();
        let f = full_figures(&dir, 2, 3.0).unwrap();
        assert_eq!(f.world.realtime_factor, 15.0);
        assert_eq!(f.realtime_factor_with_startup, 10.0);
        assert_eq!(f.world.world_peak_rss_mib, 10.0);
        assert_eq!(f.agent_peak_rss_mib, MaxMean { max: 4.0, mean: 3.0 });
        assert!((f.agent_cpu_seconds.mean - 0.3).abs() < 1e-12 && f.agent_cpu_seconds.max == 0.4);
        let t = &f.world.world_per_control_tick_ms;
        assert!((t.cpu - 5.0).abs() < 1e-9 && (t.waiting - 3.0).abs() < 1e-9, "{t:?}");
        assert!(f.world.all_targets_visited);
        assert!(full_figures(&dir, 3, 3.0).unwrap_err().contains("2 agents of 3"));
        std::fs::write(dir.join("world.json"), world_json("[2]")).unwrap();
        let w = world_figures(&dir.join("world.json"), 1.0, 1024).unwrap();
        assert_eq!((w.all_targets_visited, w.targets_never_visited), (false, vec![2]));
        std::fs::write(dir.join("world-timing.json"), r#"{"physics_ticks": 1}"#).unwrap();
        let e = world_figures(&dir.join("world.json"), 1.0, 1024).unwrap_err();
        assert!(e.contains("timing.loop_wall_seconds"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
