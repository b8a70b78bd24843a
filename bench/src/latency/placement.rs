//! Which CPUs a latency measurement runs on (`--cpus`).
//!
//! Why: on a small VM whether two processes that hand a message back and forth share a vCPU
//! is the scheduler's choice, and it decides the figure: here the raw iceoryx2 ping-pong
//! measured 5.6-5.9 us p50 when both ends sat on one vCPU and 65-80 us when they did not (a
//! wake-up on the other, halted vCPU). A ratio of two such figures compares placements, not
//! software. The harness sets its own CPU affinity before each measurement and every process
//! it spawns for that measurement inherits it; the raw baseline and the negotiations it is
//! compared with always get the same CPUs.
//!
//! - `auto` (default): measurements of two processes that take turns (the raw ping-pong, and
//!   a team of 2 with its raw fan-out) on one CPU, the first allowed one; larger teams and
//!   their fan-out on every allowed CPU (they run in parallel);
//! - `all`: no pinning (the scheduler decides, as before this option existed);
//! - a list (`0`, `0,1`, `0-1`): every measurement on exactly those CPUs.

use std::fmt;

/// The `--cpus` choice.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CpuPolicy {
    Auto,
    All,
    Set(Vec<usize>),
}

impl CpuPolicy {
    /// Parse `--cpus`; the message names the option.
    pub fn parse(text: &str) -> Result<CpuPolicy, String> {
        match text.trim() {
            "auto" => return Ok(CpuPolicy::Auto),
            "all" => return Ok(CpuPolicy::All),
            _ => {}
        }
        let allowed = allowed_cpus().map_err(|e| format!("--cpus: cannot read this process's CPUs: {e}"))?;
        let mut cpus = Vec::new();
        for part in text.split(',').map(str::trim) {
            let bad =
                || format!("--cpus: '{part}' is not a CPU number or range (e.g. 0 or 0-1; or auto, all)");
            let (lo, hi) = match part.split_once('-') {
                Some((a, b)) => {
                    (a.trim().parse::<usize>().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?)
                }
                None => {
                    let c = part.parse::<usize>().map_err(|_| bad())?;
                    (c, c)
                }
            };
            if lo > hi {
                return Err(bad());
            }
            for c in lo..=hi {
                if !allowed.contains(&c) {
                    return Err(format!(
                        "--cpus: CPU {c} is not available to this process (allowed: {})",
                        list(&allowed)
                    ));
                }
                if !cpus.contains(&c) {
                    cpus.push(c);
                }
            }
        }
        cpus.sort_unstable();
        Ok(CpuPolicy::Set(cpus))
    }

    /// The CPUs of a measurement whose processes take turns (`alternating`: a pair handing one
    /// message back and forth) or run in parallel; `allowed` is what the harness started with.
    pub fn cpus_for(&self, allowed: &[usize], alternating: bool) -> Vec<usize> {
        match self {
            CpuPolicy::Auto if alternating => allowed.iter().take(1).copied().collect(),
            CpuPolicy::Auto | CpuPolicy::All => allowed.to_vec(),
            CpuPolicy::Set(cpus) => cpus.clone(),
        }
    }
}

impl fmt::Display for CpuPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CpuPolicy::Auto => f.write_str("auto"),
            CpuPolicy::All => f.write_str("all"),
            CpuPolicy::Set(cpus) => f.write_str(&list(cpus)),
        }
    }
}

/// `0,1` style text of a CPU list.
pub fn list(cpus: &[usize]) -> String {
    cpus.iter().map(usize::to_string).collect::<Vec<_>>().join(",")
}

/// The CPUs this process may run on.
pub fn allowed_cpus() -> std::io::Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most size_of::<cpu_set_t>()
    // bytes into it, and CPU_ISSET reads within it for indices below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect())
    }
}

/// Run this process (and the children it spawns from now on) on `cpus`.
pub fn pin_to(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: as in `allowed_cpus`; CPU_SET writes within the set for indices below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_puts_alternating_pairs_on_one_cpu_and_teams_on_all() {
        let allowed = [0, 1];
        assert_eq!(CpuPolicy::Auto.cpus_for(&allowed, true), vec![0]);
        assert_eq!(CpuPolicy::Auto.cpus_for(&allowed, false), vec![0, 1]);
        assert_eq!(CpuPolicy::All.cpus_for(&allowed, true), vec![0, 1]);
        assert_eq!(CpuPolicy::Set(vec![1]).cpus_for(&allowed, false), vec![1]);
    }

    #[test]
    fn cpu_lists_parse_and_bad_ones_name_the_option() {
        assert_eq!(CpuPolicy::parse("auto"), Ok(CpuPolicy::Auto));
        assert_eq!(CpuPolicy::parse("all"), Ok(CpuPolicy::All));
        let first = allowed_cpus().unwrap()[0];
        assert_eq!(CpuPolicy::parse(&first.to_string()), Ok(CpuPolicy::Set(vec![first])));
        for bad in ["x", "1-0", "0-", "99999"] {
            let e = CpuPolicy::parse(bad).unwrap_err();
            assert!(e.starts_with("--cpus: "), "{e}");
        }
    }
}
