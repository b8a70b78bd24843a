//! Descriptive statistics of waiting-time samples: the workspace's one population summary
//! ([`scenario::stats`]: population standard deviation, median of the sorted finite values,
//! `None` for a sample without finite values), re-exported for the harness's statistics.

pub use scenario::stats::{Summary, median};
