//! Simulation time: integer microseconds since the start of a run.
//!
//! Every protocol timeout, latency and waiting time in patrolbench is in simulation time. An
//! integer keeps lockstep runs bit-reproducible (no float accumulation across ticks).

use std::fmt;
use std::ops::{Add, AddAssign, Sub};

/// A point in simulation time, in microseconds since the run started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SimTime(pub u64);

/// A span of simulation time, in microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct SimDuration(pub u64);

impl SimTime {
    pub const ZERO: SimTime = SimTime(0);

    pub fn from_secs_f64(s: f64) -> Self {
        SimTime((s * 1e6).round().max(0.0) as u64)
    }
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-6
    }
    pub fn micros(self) -> u64 {
        self.0
    }
    /// Time elapsed since `earlier`, zero if `earlier` is later.
    pub fn saturating_since(self, earlier: SimTime) -> SimDuration {
        SimDuration(self.0.saturating_sub(earlier.0))
    }
}

impl SimDuration {
    pub const ZERO: SimDuration = SimDuration(0);

    pub const fn from_millis(ms: u64) -> Self {
        SimDuration(ms * 1_000)
    }
    pub const fn from_secs(s: u64) -> Self {
        SimDuration(s * 1_000_000)
    }
    pub fn from_secs_f64(s: f64) -> Self {
        SimDuration((s * 1e6).round().max(0.0) as u64)
    }
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-6
    }
    pub fn micros(self) -> u64 {
        self.0
    }
}

impl Add<SimDuration> for SimTime {
    type Output = SimTime;
    fn add(self, d: SimDuration) -> SimTime {
        SimTime(self.0 + d.0)
    }
}

impl AddAssign<SimDuration> for SimTime {
    fn add_assign(&mut self, d: SimDuration) {
        self.0 += d.0;
    }
}

impl Sub<SimTime> for SimTime {
    type Output = SimDuration;
    fn sub(self, earlier: SimTime) -> SimDuration {
        SimDuration(self.0 - earlier.0)
    }
}

impl Add for SimDuration {
    type Output = SimDuration;
    fn add(self, d: SimDuration) -> SimDuration {
        SimDuration(self.0 + d.0)
    }
}

impl fmt::Display for SimTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.3}s", self.as_secs_f64())
    }
}

impl fmt::Display for SimDuration {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.3}s", self.as_secs_f64())
    }
}

/// How simulation time relates to the wall clock; shared by the world, the agents and the
/// harness so all three parse and print it the same way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ClockMode {
    /// The world advances only when every live agent finished the tick (reproducible).
    Lockstep,
    /// Sim seconds per wall second (1 = real time).
    Realtime(f64),
}

impl ClockMode {
    /// `lockstep`, `realtime` or `realtime:FACTOR` (FACTOR > 0).
    pub fn parse(s: &str) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        match s.split_once(':') {
            None if s == "lockstep" => Ok(ClockMode::Lockstep),
            None if s == "realtime" => Ok(ClockMode::Realtime(1.0)),
            Some(("realtime", f)) => match f.parse::<f64>() {
                Ok(v) if v.is_finite() && v > 0.0 => Ok(ClockMode::Realtime(v)),
                _ => Err(format!("'{s}': the realtime factor must be a positive number")),
            },
            _ => Err(format!("'{s}' is not a clock mode (use lockstep, realtime or realtime:FACTOR)")),
        }
    }
}

impl fmt::Display for ClockMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClockMode::Lockstep => write!(f, "lockstep"),
            ClockMode::Realtime(x) => write!(f, "realtime:{x}"),
        }
    }
}

/// Parse a duration with an `s`, `m` or `h` suffix (or `ms`), e.g. `30m`, `1.5s`, `250ms`.
/// A bare number is seconds. Negative, non-finite and empty values are rejected.
pub fn parse_duration(text: &str) -> Result<SimDuration, String> {
    let t = text.trim();
    let (number, scale) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60.0)
    } else if let Some(n) = t.strip_suffix('h') {
        (n, 3600.0)
    } else {
        (t, 1.0)
    };
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a duration (use e.g. 30m, 90s, 1.5h, 250ms)"))?;
    if !value.is_finite() || value < 0.0 {
        return Err(format!("'{text}': a duration must be a non-negative number"));
    }
    let micros = value * scale * 1e6;
    if micros >= u64::MAX as f64 {
        return Err(format!("'{text}' is too long: sim time counts at most about 584 000 years"));
    }
    Ok(SimDuration::from_secs_f64(value * scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_with_suffixes() {
        assert_eq!(parse_duration("30m").unwrap(), SimDuration::from_secs(1800));
        assert_eq!(parse_duration("1.5s").unwrap(), SimDuration(1_500_000));
        assert_eq!(parse_duration("250ms").unwrap(), SimDuration::from_millis(250));
        assert_eq!(parse_duration("2h").unwrap(), SimDuration::from_secs(7200));
        assert_eq!(parse_duration("12").unwrap(), SimDuration::from_secs(12));
        for bad in ["", "-1s", "abc", "1x", "nanm", "infs", "99999999999999999h"] {
            assert!(parse_duration(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn clock_modes_parse_and_print_back() {
        for (text, mode) in [
            ("lockstep", ClockMode::Lockstep),
            ("realtime", ClockMode::Realtime(1.0)),
            ("realtime:2.5", ClockMode::Realtime(2.5)),
        ] {
            assert_eq!(ClockMode::parse(text), Ok(mode));
            assert_eq!(ClockMode::parse(&mode.to_string()), Ok(mode));
        }
        for bad in ["fast", "realtime:0", "realtime:-1", "realtime:x", "lockstep:2", ""] {
            assert!(ClockMode::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn time_arithmetic() {
        let t = SimTime::from_secs_f64(1.0) + SimDuration::from_millis(500);
        assert_eq!(t.micros(), 1_500_000);
        assert_eq!(t - SimTime::ZERO, SimDuration(1_500_000));
        assert_eq!(SimTime::ZERO.saturating_since(t), SimDuration::ZERO);
    }
}
