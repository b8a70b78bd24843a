//! The allocation core (pure: no I/O, no clock, no threads): the patrol graph and its shortest
//! paths, the incremental uncertain arc cost, robot capabilities and the task ontology, and the
//! allocation strategies SAUDE, DTAG, DTAP and DTAS behind one message-driven [`Strategy`]
//! interface, plus an in-process multi-agent simulation for tests and fast experiments.

#![forbid(unsafe_code)]

mod baseline;
pub mod capability;
pub mod dtag;
pub mod experiment;
pub mod graph;
pub mod heap;
pub mod idleness;
pub mod interference;
pub mod message;
pub mod method;
pub mod method_params;
pub mod monitor;
pub mod ontology;
pub mod params;
pub mod paths;
pub mod saude;
pub mod sim;
pub mod ssi;
pub mod strategy;
pub mod uncertain;

pub use message::{
    AgentId, ArcObservation, Body, GoalUpdate, Message, Outbox, Position, ProtocolEvent, Recipient,
};
pub use method::{AgentSetup, Method, build};
pub use strategy::Strategy;
