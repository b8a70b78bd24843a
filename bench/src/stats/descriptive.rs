//! Descriptive statistics of waiting-time samples, computed the way the patrol monitor does
//! (population standard deviation, median of the sorted samples).

use serde::{Deserialize, Serialize};

/// Mean, population standard deviation, extremes and median of a sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Descriptive {
    pub count: usize,
    pub mean: f64,
    /// Population standard deviation (divide by n), as the patrolling simulator's monitor reports.
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub median: f64,
}

impl Descriptive {
    /// Statistics of `samples`; `None` for an empty sample. Non-finite values are ignored.
    pub fn of(samples: &[f64]) -> Option<Descriptive> {
        let mut sorted: Vec<f64> = samples.iter().copied().filter(|x| x.is_finite()).collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        let mean = sorted.iter().sum::<f64>() / n as f64;
        let var = sorted.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let median = if n % 2 == 1 { sorted[n / 2] } else { 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]) };
        Some(Descriptive { count: n, mean, std: var.sqrt(), min: sorted[0], max: sorted[n - 1], median })
    }
}

/// Arithmetic mean; `None` for an empty slice.
pub fn mean(samples: &[f64]) -> Option<f64> {
    if samples.is_empty() { None } else { Some(samples.iter().sum::<f64>() / samples.len() as f64) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn population_std_and_median() {
        let d = Descriptive::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(d.count, 8);
        assert!((d.mean - 5.0).abs() < 1e-12);
        assert!((d.std - 2.0).abs() < 1e-12);
        assert_eq!(d.median, 4.5);
        assert_eq!((d.min, d.max), (2.0, 9.0));
        assert!(Descriptive::of(&[]).is_none());
    }
}
