//! The agent process library: one OS process per robot. Navigation along the patrol graph
//! ([`nav`]), the lossless mapping between the bus's wire types and the allocation core's
//! messages ([`wire_map`]), the process loop ([`process`]), its measurements ([`metrics`]) and
//! its command line ([`cli`]).

pub mod cli;
pub mod gridpath;
pub mod latency;
pub mod metrics;
pub mod nav;
pub mod process;
pub mod wire_map;
