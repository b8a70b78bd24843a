//! The agent process library: one OS process per robot. Navigation along the patrol graph, the
//! bridge between the bus wire types and the allocation core's messages, and the process loop.

pub mod nav;
