//! The agent process library: one OS process per robot. The per-tick logic without I/O
//! ([`core`], deciding with its [`brain`]) with its log lines ([`notes`]) and self-watch ([`watchdog`]), navigation along the
//! patrol graph ([`nav`], [`gridpath`], [`route`], [`router`]), the lossless mapping between the
//! bus's wire types and the allocation core's messages ([`wire_map`]), the process shell over
//! the bus ([`process`]), its measurements ([`metrics`]) and its command line ([`cli`]).

pub mod brain;
pub mod cli;
pub mod core;
pub mod gridpath;
pub mod metrics;
pub mod nav;
pub mod notes;
pub mod process;
pub mod route;
pub mod router;
pub mod watchdog;
pub mod wire_map;
