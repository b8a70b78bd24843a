//! One-way analysis of variance (fixed effects): F statistic, degrees of freedom and p value
//! from statrs' Fisher-Snedecor distribution.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, FisherSnedecor};

/// One group of observations (e.g. one method's 3-minute waiting-time samples).
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    pub name: String,
    pub values: Vec<f64>,
}

/// The ANOVA table of a one-way layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Anova {
    pub groups: usize,
    pub observations: usize,
    pub ss_between: f64,
    pub ss_within: f64,
    pub df_between: f64,
    pub df_within: f64,
    pub ms_between: f64,
    /// Mean squared error (pooled within-group variance), the Tukey test's variance estimate.
    pub ms_within: f64,
    pub f: f64,
    /// P(F' >= f) under the null hypothesis of equal means.
    pub p: f64,
}

/// Why an ANOVA cannot be computed.
#[derive(Clone, Debug, PartialEq)]
pub enum AnovaError {
    /// Fewer than two groups with data.
    TooFewGroups(usize),
    /// A group has no observations.
    EmptyGroup(String),
    /// No within-group degrees of freedom (every group has a single observation).
    NoErrorDf,
}

impl std::fmt::Display for AnovaError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AnovaError::TooFewGroups(n) => write!(f, "ANOVA needs at least 2 groups, got {n}"),
            AnovaError::EmptyGroup(g) => write!(f, "ANOVA group {g:?} has no observations"),
            AnovaError::NoErrorDf => {
                write!(f, "ANOVA needs more observations than groups (no error degrees of freedom)")
            }
        }
    }
}

impl std::error::Error for AnovaError {}

/// One-way ANOVA over `groups`. A zero within-group variance with different means gives
/// F = infinity and p = 0; all values equal gives F = NaN and p = 1 (no evidence of a difference).
pub fn one_way(groups: &[Group]) -> Result<Anova, AnovaError> {
    if groups.len() < 2 {
        return Err(AnovaError::TooFewGroups(groups.len()));
    }
    if let Some(g) = groups.iter().find(|g| g.values.is_empty()) {
        return Err(AnovaError::EmptyGroup(g.name.clone()));
    }
    let n: usize = groups.iter().map(|g| g.values.len()).sum();
    let k = groups.len();
    if n <= k {
        return Err(AnovaError::NoErrorDf);
    }
    let grand = groups.iter().flat_map(|g| g.values.iter()).sum::<f64>() / n as f64;
    let mut ss_between = 0.0;
    let mut ss_within = 0.0;
    for g in groups {
        let m = g.values.iter().sum::<f64>() / g.values.len() as f64;
        ss_between += g.values.len() as f64 * (m - grand) * (m - grand);
        ss_within += g.values.iter().map(|x| (x - m) * (x - m)).sum::<f64>();
    }
    let df_between = (k - 1) as f64;
    let df_within = (n - k) as f64;
    let ms_between = ss_between / df_between;
    let ms_within = ss_within / df_within;
    let f = ms_between / ms_within;
    let p = if f.is_nan() {
        1.0
    } else if f.is_infinite() {
        0.0
    } else {
        FisherSnedecor::new(df_between, df_within).map_or(f64::NAN, |d| d.sf(f))
    };
    Ok(Anova {
        groups: k,
        observations: n,
        ss_between,
        ss_within,
        df_between,
        df_within,
        ms_between,
        ms_within,
        f,
        p,
    })
}
