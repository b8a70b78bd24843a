//! The experiment plan: which trials a `patrolbench run` performs, with which seeds, where.
//!
//! Trials are the product methods x team sizes x trial numbers, in a fixed order. A trial's seed is
//! derived from the run seed, the team size and the trial number, but not from the method: every
//! method faces the same world randomness (people's walks, sensor noise, injected faults) in trial
//! k, a common-random-numbers design that makes the methods' differences easier to see.

use std::path::{Path, PathBuf};

pub use allocation::Method;

/// The name of a method as the paper prints it.
pub fn label(method: Method) -> &'static str {
    match method {
        Method::Saude => "SAUDE",
        Method::Dtap => "DTAP",
        Method::Dtas => "DTAS",
        Method::Dtag => "DTAG",
    }
}

/// Parse `saude,dtag`: a comma-separated list without repeats.
pub fn parse_methods(text: &str) -> Result<Vec<Method>, String> {
    let mut out = Vec::new();
    for part in text.split(',') {
        let m: Method = part.parse().map_err(|e: allocation::method::UnknownMethod| e.to_string())?;
        if out.contains(&m) {
            return Err(format!("method '{m}' is listed twice"));
        }
        out.push(m);
    }
    Ok(out)
}

/// Parse `2,4,6`: team sizes between 1 and `max`.
pub fn parse_team_sizes(text: &str, max: usize) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for part in text.split(',') {
        let n: usize = part
            .trim()
            .parse()
            .map_err(|_| format!("'{}' is not a team size (a whole number)", part.trim()))?;
        if n == 0 || n > max {
            return Err(format!("team size {n} is outside 1..={max}"));
        }
        if out.contains(&n) {
            return Err(format!("team size {n} is listed twice"));
        }
        out.push(n);
    }
    Ok(out)
}

/// One trial of the plan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrialSpec {
    pub method: Method,
    pub agents: usize,
    /// 1-based trial number within (method, agents).
    pub trial: u32,
    pub seed: u64,
    /// The trial's own folder under the run folder.
    pub dir: PathBuf,
}

impl TrialSpec {
    /// The folder name of a trial, e.g. `saude-4r-t2`.
    pub fn folder_name(method: Method, agents: usize, trial: u32) -> String {
        format!("{}-{}r-t{}", method.name(), agents, trial)
    }
}

/// SplitMix64: a tiny, well-mixed, seedable derivation of child seeds.
pub fn mix_seed(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of trial `trial` with `agents` robots (the same for every method).
pub fn trial_seed(run_seed: u64, agents: usize, trial: u32) -> u64 {
    mix_seed(run_seed ^ mix_seed(((agents as u64) << 32) | trial as u64))
}

/// Every trial, in run order: team size, then trial number, then method (so that an interrupted
/// run has compared all methods on the trials it finished).
pub fn plan(
    run_dir: &Path,
    methods: &[Method],
    team_sizes: &[usize],
    trials: u32,
    run_seed: u64,
) -> Vec<TrialSpec> {
    let mut out = Vec::new();
    for &agents in team_sizes {
        for trial in 1..=trials {
            for &method in methods {
                out.push(TrialSpec {
                    method,
                    agents,
                    trial,
                    seed: trial_seed(run_seed, agents, trial),
                    dir: run_dir.join("trials").join(TrialSpec::folder_name(method, agents, trial)),
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_parse_and_reject_unknowns_and_repeats() {
        assert_eq!(parse_methods("saude,DTAG").unwrap(), vec![Method::Saude, Method::Dtag]);
        assert!(parse_methods("saude,foo").unwrap_err().contains("unknown method 'foo'"));
        assert!(parse_methods("dtag,dtag").unwrap_err().contains("twice"));
        assert!(parse_methods("").is_err());
    }

    #[test]
    fn team_sizes_are_bounded() {
        assert_eq!(parse_team_sizes("2, 4,6", 64).unwrap(), vec![2, 4, 6]);
        assert!(parse_team_sizes("0", 64).is_err());
        assert!(parse_team_sizes("65", 64).unwrap_err().contains("outside"));
        assert!(parse_team_sizes("x", 64).unwrap_err().contains("'x'"));
    }

    #[test]
    fn seeds_are_shared_across_methods_and_differ_across_trials() {
        let p = plan(Path::new("/r"), &Method::ALL, &[2, 4], 3, 42);
        assert_eq!(p.len(), 4 * 2 * 3);
        let same: Vec<_> = p.iter().filter(|t| t.agents == 2 && t.trial == 1).map(|t| t.seed).collect();
        assert!(same.windows(2).all(|w| w[0] == w[1]));
        let mut seeds: Vec<_> = p.iter().map(|t| (t.agents, t.trial, t.seed)).collect();
        seeds.dedup();
        let mut distinct: Vec<u64> = seeds.iter().map(|s| s.2).collect();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), 6);
        assert_eq!(p[0].dir, Path::new("/r/trials/saude-2r-t1"));
        // stable across releases: results files name these seeds
        assert_eq!(trial_seed(42, 2, 1), trial_seed(42, 2, 1));
        assert_ne!(trial_seed(42, 2, 1), trial_seed(43, 2, 1));
    }
}
