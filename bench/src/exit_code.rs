//! Exit codes of `patrolbench run` (and `run --sweep`, `scale`): every trial ended ok or has no
//! results by design (0), bad input (2), a trial failed (3), Ctrl-C or SIGTERM (130, before 3),
//! and the harness itself could not go on, e.g. could not write the run folder (1).

pub const OK: u8 = 0;
pub const HARNESS_ERROR: u8 = 1;
pub const BAD_INPUT: u8 = 2;
pub const TRIAL_FAILED: u8 = 3;
pub const INTERRUPTED: u8 = 130;
