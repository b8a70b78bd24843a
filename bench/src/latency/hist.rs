//! The latency histograms: nanoseconds, one set of bounds for all, so blocks and processes pool.

use hdrhistogram::Histogram;

/// Histograms in nanoseconds: 1 ns .. 60 s, 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("static histogram bounds are valid")
}

/// Quantile `q` of a nanosecond histogram, in microseconds (0 when empty).
pub(crate) fn quantile_us(h: &Histogram<u64>, q: f64) -> f64 {
    if h.is_empty() { 0.0 } else { h.value_at_quantile(q) as f64 / 1000.0 }
}

/// p50 of `ours` over p50 of `raw`; None when either is empty.
pub(crate) fn ratio_p50(ours: &Histogram<u64>, raw: &Histogram<u64>) -> Option<f64> {
    (!ours.is_empty() && !raw.is_empty()).then(|| quantile_us(ours, 0.5) / quantile_us(raw, 0.5))
}

pub(crate) fn add(pooled: &mut Histogram<u64>, block: &Histogram<u64>) {
    // Same bounds on both sides: adding cannot fail; saturate instead of panicking if it did.
    if pooled.add(block).is_err() {
        for v in block.iter_recorded() {
            pooled.saturating_record_n(v.value_iterated_to(), v.count_at_value());
        }
    }
}
