//! The allocation core (pure: no I/O, no clock, no threads): the patrol graph and its shortest
//! paths, the incremental uncertain arc cost, robot capabilities and the task ontology, and the
//! allocation strategies SAUDE, DTAG, DTAP and DTAS behind one message-driven [`Strategy`]
//! interface, plus an in-process multi-agent simulation for tests and fast experiments.

pub mod capability;
pub mod graph;
pub mod heap;
pub mod ontology;
pub mod paths;
pub mod uncertain;
