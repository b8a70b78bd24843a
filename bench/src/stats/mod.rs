//! Statistics for patrol results: descriptive waiting-time statistics, one-way ANOVA, the
//! studentized range distribution and Tukey's HSD pairwise test.

pub mod anova;
pub mod descriptive;
pub mod ptukey;
pub mod tukey;

pub use anova::{Anova, AnovaError, Group, one_way};
pub use descriptive::{Summary, median};
pub use ptukey::{TukeyDistError, ptukey, qtukey};
pub use tukey::{PairComparison, RankedGroup, TukeyError, TukeyHsd, tukey_hsd};
