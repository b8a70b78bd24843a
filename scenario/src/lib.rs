//! Shared domain vocabulary used by the world, the agents and the harness, with no physics, no
//! transport and no I/O beyond reading input files: the patrol graph format, simulation time,
//! and (added by their owners) the occupancy map, robot descriptions, scenario files and the
//! fault model, and the checks a run must pass before it starts ([`check`], [`starts`]); the one
//! error type of every reader ([`error::ScenarioError`]), the one [`visit::Visit`] and the one
//! population summary of a sample ([`stats`]). It exists so that `agents` and `world` can share
//! these without depending on each other.

#![forbid(unsafe_code)]

pub mod check;
pub mod embedded;
pub mod error;
pub mod faults;
pub mod graph;
pub mod map;
pub mod robot;
pub mod source;
pub mod spec;
pub mod starts;
pub mod stats;
pub mod time;
pub mod visit;

pub use time::{ClockMode, SimDuration, SimTime};
