//! The one population summary of a sample (waiting times, idleness), used by the world's
//! monitor, the in-process simulation and the harness alike, so that every report treats an
//! empty sample and a non-finite value the same way.

/// Count, mean, population standard deviation (divide by n, as the patrolling simulator's
/// monitor reports), minimum and maximum of a sample's finite values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    pub count: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl Summary {
    /// The summary of `samples`, summed in their order (so a result does not depend on how a
    /// caller happened to sort them). Non-finite values (NaN, ±inf) are left out: they are never
    /// a measurement, and one of them would otherwise turn every figure into NaN or inf.
    /// `None` when no finite value is left (an empty sample has no mean). Allocates nothing.
    pub fn of(samples: &[f64]) -> Option<Summary> {
        let finite = || samples.iter().copied().filter(|x| x.is_finite());
        let count = finite().count();
        if count == 0 {
            return None;
        }
        let n = count as f64;
        let mean = finite().sum::<f64>() / n;
        let var = finite().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        let min = finite().fold(f64::INFINITY, f64::min);
        let max = finite().fold(f64::NEG_INFINITY, f64::max);
        Some(Summary { count, mean, std: var.sqrt(), min, max })
    }
}

/// The median of `samples`' finite values (the mean of the middle two for an even count), with
/// [`Summary::of`]'s treatment of empty and non-finite input. Sorts a copy.
pub fn median(samples: &[f64]) -> Option<f64> {
    let mut sorted: Vec<f64> = samples.iter().copied().filter(|x| x.is_finite()).collect();
    if sorted.is_empty() {
        return None;
    }
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    Some(if n % 2 == 1 { sorted[n / 2] } else { (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn population_std_extremes_and_median() {
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let s = Summary::of(&xs).unwrap();
        assert_eq!((s.count, s.mean, s.std, s.min, s.max), (8, 5.0, 2.0, 2.0, 9.0));
        assert_eq!(median(&xs), Some(4.5));
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
    }

    #[test]
    fn empty_and_non_finite_input() {
        assert_eq!(Summary::of(&[]), None);
        assert_eq!(median(&[]), None);
        assert_eq!(Summary::of(&[f64::NAN, f64::INFINITY]), None);
        assert_eq!(median(&[f64::NAN]), None);
        let s = Summary::of(&[1.0, f64::NAN, 3.0, f64::NEG_INFINITY]).unwrap();
        assert_eq!((s.count, s.mean, s.std, s.min, s.max), (2, 2.0, 1.0, 1.0, 3.0));
        assert_eq!(median(&[1.0, f64::INFINITY, 3.0]), Some(2.0));
    }
}
