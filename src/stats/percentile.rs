//! Percentiles with linear interpolation between order statistics: numpy's default
//! (`numpy.percentile(a, q)`, method `"linear"`).

use serde::Serialize;

/// The `q`-th percentile (`0 ≤ q ≤ 100`) of `values`, interpolated linearly between
/// the two nearest order statistics at rank `q/100 · (n − 1)`, like numpy's default.
/// `None` for an empty slice or a `q` outside `[0, 100]`. Values are ordered by
/// [`f64::total_cmp`] (so a NaN cannot make the order undefined).
pub fn percentile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() || !(0.0..=100.0).contains(&q) {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let rank = q / 100.0 * (sorted.len() - 1) as f64;
    let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
    let frac = rank - lo as f64;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * frac)
}

/// Median, 5th and 95th percentiles, minimum and maximum of a sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Distribution {
    /// Sample size.
    pub n: usize,
    /// Median (50th percentile).
    pub median: f64,
    /// 5th percentile.
    pub p5: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Distribution {
    /// The distribution of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Distribution> {
        Some(Distribution {
            n: values.len(),
            median: percentile(values, 50.0)?,
            p5: percentile(values, 5.0)?,
            p95: percentile(values, 95.0)?,
            min: percentile(values, 0.0)?,
            max: percentile(values, 100.0)?,
        })
    }
}
