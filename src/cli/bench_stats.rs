//! What the benchmarks share: the statistic they report.

/// The median of the benchmarks' repetitions (the upper one of an even
/// count; NaN when there are none).
pub(super) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}
