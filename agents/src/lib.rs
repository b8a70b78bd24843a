//! The agent process library: one OS process per robot. The per-tick logic without I/O
//! ([`core`]), navigation along the patrol graph ([`nav`], [`gridpath`], [`router`]), the
//! lossless mapping between the bus's wire types and the allocation core's messages
//! ([`wire_map`]), the process shell over the bus ([`process`]), its measurements ([`metrics`])
//! and its command line ([`cli`]).

pub mod cli;
pub mod core;
pub mod gridpath;
pub mod latency;
pub mod metrics;
pub mod nav;
pub mod process;
pub mod router;
pub mod wire_map;
