//! The one error type of this crate.

/// What can go wrong building, running, optimising or loading a network.
///
/// ```
/// use nn_lite::{MlpConfig, NnError};
/// let err = MlpConfig::new(&[3]).build(0).unwrap_err();
/// assert!(matches!(err, NnError::InvalidConfig { .. }));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NnError {
    /// A matrix or slice had the wrong shape.
    #[error("shape mismatch in {context}: expected {expected_rows}×{expected_cols}, got {rows}×{cols}")]
    Shape {
        /// Where.
        context: &'static str,
        /// Expected rows.
        expected_rows: usize,
        /// Expected columns.
        expected_cols: usize,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
    },
    /// A configuration value outside its domain.
    #[error("invalid configuration: {what} = {} ({expected})", short(.value))]
    InvalidConfig {
        /// Which setting.
        what: &'static str,
        /// The value found.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// Saved parameters that do not fit the network or format.
    #[error("cannot load state: {reason}")]
    BadState {
        /// Why not.
        reason: String,
    },
    /// A non-finite value where only finite ones are allowed (a diverged update).
    #[error("non-finite value in {context} at index {index}: {}", short(.value))]
    NonFinite {
        /// Where.
        context: &'static str,
        /// First offending index.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// Shorthand for `Result<T, NnError>`.
pub type Result<T> = core::result::Result<T, NnError>;

#[track_caller]
pub(crate) fn check_shape(context: &'static str, rows: usize, cols: usize, er: usize, ec: usize) -> Result<()> {
    if rows == er && cols == ec {
        Ok(())
    } else {
        Err(NnError::Shape { context, expected_rows: er, expected_cols: ec, rows, cols })
    }
}

/// A number as an error message prints it: whole numbers below 10¹⁶ as integers; from 10¹⁶ up
/// and below 10⁻⁶, six significant digits with an exponent (`1e300`, `1.84467e19`, not three
/// hundred or seventeen digits); every other value in Rust's shortest round-trip form.
pub(crate) fn short(v: &f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e16 {
        format!("{v}")
    } else if v.is_finite() && (v.abs() >= 1e16 || (*v != 0.0 && v.abs() < 1e-6)) {
        // Six significant digits at most: at such sizes the size is the message.
        let s = format!("{v:.5e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{exponent}", mantissa.trim_end_matches('0').trim_end_matches('.'))
    } else {
        format!("{v:?}")
    }
}
