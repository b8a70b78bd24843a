//! Hosts of a run: which participants live on which host, and which iceoryx2 domain this
//! process belongs to.
//!
//! iceoryx2 is shared memory, one machine only. A team that spans several hosts runs one bus per
//! host and a bridge per host (crate `bridge`) that forwards the bus over Zenoh. The world and
//! the harness always live on the *main* host; a [`HostPlan`] places agents on the others.
//!
//! On one machine a "host" is a separate iceoryx2 domain: its own file prefix
//! (`pb<run>_` for the main host, `pb<run>h<host>_` for host `<host>`), so the domains cannot
//! see each other's shared memory. A process picks its domain from the environment variable
//! [`HOST_ENV`] (unset = the main host), which the harness sets for every process it places on
//! another host; world and agent code never looks at it.

use crate::wire::{AgentSet, ParticipantId};

/// The host of the world, the harness and every agent not placed elsewhere.
pub const MAIN_HOST: &str = "main";
/// The environment variable naming the host (iceoryx2 domain) of this process.
pub const HOST_ENV: &str = "PATROLBENCH_HOST";
/// Longest host name (it becomes part of every shared-memory file name of the host).
pub const MAX_HOST_NAME: usize = 16;

/// Check a host name: 1 to 16 lowercase ASCII letters and digits, starting with a letter.
pub fn validate_host_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= MAX_HOST_NAME
        && name.as_bytes()[0].is_ascii_lowercase()
        && name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
    if ok {
        Ok(())
    } else {
        Err(format!(
            "host name '{name}': use 1 to {MAX_HOST_NAME} lowercase letters and digits, starting with a letter"
        ))
    }
}

/// The host this process belongs to: [`HOST_ENV`], or [`MAIN_HOST`] when unset. Read once.
pub fn local_host() -> &'static str {
    static HOST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    HOST.get_or_init(|| match std::env::var(HOST_ENV) {
        Ok(h) if !h.is_empty() && validate_host_name(&h).is_ok() => h,
        Ok(h) if !h.is_empty() => {
            // A bad name would put the process into a domain nobody else uses: refuse loudly.
            eprintln!("{HOST_ENV}={h}: {}", validate_host_name(&h).unwrap_err());
            std::process::exit(2);
        }
        _ => MAIN_HOST.to_string(),
    })
}

/// Where every agent of a team runs. The main host holds the world, the harness and every agent
/// not named by another host.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostPlan {
    agents: usize,
    /// Hosts other than the main one, with the agents they hold.
    others: Vec<(String, AgentSet)>,
}

impl HostPlan {
    /// Every agent on the main host.
    pub fn single(agents: usize) -> Self {
        HostPlan { agents, others: Vec::new() }
    }

    /// Parse `HOST:AGENTS[;HOST:AGENTS...]`, agents as a comma list with ranges, e.g.
    /// `b:2,3` or `b:2-3;c:4`, for a team of `agents`.
    pub fn parse(spec: &str, agents: usize) -> Result<Self, String> {
        let mut plan = HostPlan::single(agents);
        let mut taken = AgentSet::EMPTY;
        for part in spec.split(';').map(str::trim).filter(|p| !p.is_empty()) {
            let (host, list) =
                part.split_once(':').ok_or_else(|| format!("'{part}': expected HOST:AGENTS, e.g. b:2,3"))?;
            let host = host.trim();
            validate_host_name(host)?;
            if host == MAIN_HOST {
                return Err(format!(
                    "'{part}': '{MAIN_HOST}' is the world's host; agents not listed stay there"
                ));
            }
            if plan.others.iter().any(|(h, _)| h == host) {
                return Err(format!("'{part}': host '{host}' is named twice"));
            }
            let mut mask = AgentSet::EMPTY;
            for item in list.split(',').map(str::trim) {
                let (lo, hi) = match item.split_once('-') {
                    Some((a, b)) => (a.trim(), b.trim()),
                    None => (item, item),
                };
                let parse = |s: &str| {
                    s.parse::<usize>()
                        .map_err(|_| format!("'{part}': '{item}' is not an agent number or range"))
                };
                let (lo, hi) = (parse(lo)?, parse(hi)?);
                if lo > hi || hi >= agents {
                    return Err(format!(
                        "'{part}': agent {} does not exist in a team of {agents} (agents 0..{})",
                        hi.max(lo),
                        agents.saturating_sub(1)
                    ));
                }
                for a in lo..=hi {
                    if !taken.insert(a as ParticipantId) {
                        return Err(format!("'{part}': agent {a} is placed on two hosts"));
                    }
                    mask.insert(a as ParticipantId);
                }
            }
            plan.others.push((host.to_string(), mask));
        }
        if plan.others.is_empty() {
            return Err(format!("'{spec}': no host given; expected HOST:AGENTS, e.g. b:2,3"));
        }
        if taken.len() == agents {
            return Err(format!(
                "'{spec}': every agent is placed away from the main host; keep at least one there"
            ));
        }
        Ok(plan)
    }

    /// The team size.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// True when every agent runs on the main host (no bridge needed).
    pub fn is_single(&self) -> bool {
        self.others.is_empty()
    }

    /// Every host, the main one first.
    pub fn hosts(&self) -> impl Iterator<Item = &str> {
        std::iter::once(MAIN_HOST).chain(self.others.iter().map(|(h, _)| h.as_str()))
    }

    /// Whether `host` is one of the plan's hosts.
    pub fn has_host(&self, host: &str) -> bool {
        self.hosts().any(|h| h == host)
    }

    /// The host of participant `who` (world, harness and unplaced agents: the main host).
    pub fn host_of(&self, who: ParticipantId) -> &str {
        self.others.iter().find(|(_, m)| m.contains(who)).map_or(MAIN_HOST, |(h, _)| h.as_str())
    }

    /// The agents on `host`.
    pub fn agent_mask(&self, host: &str) -> AgentSet {
        if host == MAIN_HOST {
            self.others.iter().fold(AgentSet::first(self.agents), |m, (_, o)| m.without(*o))
        } else {
            self.others.iter().find(|(h, _)| h == host).map_or(AgentSet::EMPTY, |(_, m)| *m)
        }
    }

    /// The participants (agents, and on the main host the world and harness) living on `host`.
    pub fn participants_on(&self, host: &str) -> Vec<ParticipantId> {
        let mask = self.agent_mask(host);
        let mut out: Vec<ParticipantId> = mask.iter().collect();
        if host == MAIN_HOST {
            out.extend([crate::wire::WORLD, crate::wire::HARNESS]);
        }
        out
    }

    /// The plan as `parse` reads it back (`b:2,3;c:4`); empty for a single host.
    pub fn to_spec(&self) -> String {
        self.others
            .iter()
            .map(|(h, m)| {
                let list: Vec<String> = m.iter().map(|a| a.to_string()).collect();
                format!("{h}:{}", list.join(","))
            })
            .collect::<Vec<_>>()
            .join(";")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{AgentSet, HARNESS, WORLD};

    #[test]
    fn a_plan_places_agents_and_keeps_the_world_on_the_main_host() {
        let plan = HostPlan::parse("b:2,3", 4).unwrap();
        assert_eq!(plan.hosts().collect::<Vec<_>>(), ["main", "b"]);
        assert_eq!(plan.host_of(0), "main");
        assert_eq!(plan.host_of(3), "b");
        assert_eq!(plan.host_of(WORLD), "main");
        assert_eq!(plan.agent_mask("main"), AgentSet::first(2));
        assert_eq!(plan.agent_mask("b"), [2, 3].into_iter().collect());
        assert_eq!(plan.participants_on("main"), vec![0, 1, WORLD, HARNESS]);
        assert_eq!(plan.participants_on("b"), vec![2, 3]);
        assert_eq!(HostPlan::parse(&plan.to_spec(), 4).unwrap(), plan);
        let ranges = HostPlan::parse("b:1-2; c:4", 6).unwrap();
        assert_eq!(ranges.to_spec(), "b:1,2;c:4");
        // Agents past the first word of the set.
        let wide = HostPlan::parse("b:64-66;c:127", 128).unwrap();
        assert_eq!((wide.host_of(65), wide.host_of(127), wide.host_of(63)), ("b", "c", "main"));
        assert_eq!(wide.agent_mask("main").len(), 124);
        assert_eq!(wide.to_spec(), "b:64,65,66;c:127");
    }

    #[test]
    fn bad_plans_say_what_is_wrong() {
        for (spec, needle) in [
            ("b", "expected HOST:AGENTS"),
            ("b:4", "does not exist in a team of 4"),
            ("b:1;c:1", "placed on two hosts"),
            ("main:1", "world's host"),
            ("B:1", "lowercase"),
            ("b:x", "not an agent number"),
            ("b:0-3", "keep at least one"),
            ("b:1;b:2", "named twice"),
            ("", "no host given"),
        ] {
            let e = HostPlan::parse(spec, 4).unwrap_err();
            assert!(e.contains(needle), "{spec}: {e}");
        }
    }
}
