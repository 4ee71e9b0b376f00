//! Order statistics over seeds.

/// The `q`-quantile (`0 ≤ q ≤ 1`) with linear interpolation between order statistics (numpy's
/// default); `None` for an empty slice. NaNs sort last.
///
/// ```
/// use emtd3_lab::stats::quantile;
/// assert_eq!(quantile(&[3.0, 1.0, 2.0], 0.5), Some(2.0));
/// assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.9), Some(3.7));
/// assert_eq!(quantile(&[], 0.5), None);
/// ```
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(v[lo] + (v[hi] - v[lo]) * (pos - lo as f64))
}

/// Median, 90th percentile and maximum.
///
/// ```
/// let s = emtd3_lab::stats::Summary::of(&[1.0, 2.0, 3.0]).unwrap();
/// assert_eq!((s.median, s.max), (2.0, 3.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Maximum.
    pub max: f64,
}

impl Summary {
    /// `None` for an empty slice.
    pub fn of(values: &[f64]) -> Option<Self> {
        Some(Self { median: quantile(values, 0.5)?, p90: quantile(values, 0.9)?, max: quantile(values, 1.0)? })
    }
}
