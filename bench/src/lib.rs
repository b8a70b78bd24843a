//! The patrolbench harness library.
