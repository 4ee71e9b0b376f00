//! Central finite differences against an analytic gradient.

use crate::error::{NnError, Result, check_shape};

/// The worst disagreement found by [`gradcheck`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GradCheck {
    /// `max_k |a_k − n_k| / max(|a_k|, |n_k|, floor)`.
    pub max_rel_error: f64,
    /// Where it occurred.
    pub worst_index: usize,
    /// Analytic value there.
    pub analytic: f64,
    /// Numeric value there.
    pub numeric: f64,
}

/// Compares `analytic` with the central differences `(f(x + h eₖ) − f(x − h eₖ)) / 2h` for every
/// coordinate of `x`. The relative error's denominator is floored at `floor` so that entries
/// whose true gradient is ~0 are judged by their absolute error.
///
/// ```
/// let f = |x: &[f64]| x[0] * x[0] * x[1] + x[1].sin();
/// let x = [1.5f64, 0.3];
/// let analytic = [2.0 * x[0] * x[1], x[0] * x[0] + x[1].cos()];
/// let r = nn_lite::gradcheck(f, &x, &analytic, 1e-5, 1e-4)?;
/// assert!(r.max_rel_error < 1e-8);
/// # Ok::<(), nn_lite::NnError>(())
/// ```
pub fn gradcheck(
    mut f: impl FnMut(&[f64]) -> f64,
    x: &[f64],
    analytic: &[f64],
    h: f64,
    floor: f64,
) -> Result<GradCheck> {
    check_shape("gradcheck", analytic.len(), 1, x.len(), 1)?;
    if !(h.is_finite() && h > 0.0) {
        return Err(NnError::InvalidConfig { what: "gradcheck h", value: h, expected: "finite and > 0" });
    }
    if !(floor.is_finite() && floor > 0.0) {
        // A zero floor divides 0 by 0 where both gradients vanish.
        return Err(NnError::InvalidConfig { what: "gradcheck floor", value: floor, expected: "finite and > 0" });
    }
    let mut probe = x.to_vec();
    let mut worst = GradCheck { max_rel_error: 0.0, worst_index: 0, analytic: 0.0, numeric: 0.0 };
    for k in 0..x.len() {
        probe[k] = x[k] + h;
        let up = f(&probe);
        probe[k] = x[k] - h;
        let down = f(&probe);
        probe[k] = x[k];
        let numeric = (up - down) / (2.0 * h);
        let err = (analytic[k] - numeric).abs() / analytic[k].abs().max(numeric.abs()).max(floor);
        if err > worst.max_rel_error || err.is_nan() {
            worst = GradCheck { max_rel_error: err, worst_index: k, analytic: analytic[k], numeric };
        }
    }
    Ok(worst)
}
