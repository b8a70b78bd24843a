//! The patrolbench harness library.

pub mod stats;
pub mod supervise;
pub mod bound;
pub mod plan;
pub mod results;
pub mod report;
