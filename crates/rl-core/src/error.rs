//! The one error type of this crate.

/// What can go wrong in spaces, buffers, schedules, environments, agents and the training loop.
///
/// ```
/// use rl_core::{BoxSpace, RlError};
/// assert!(matches!(BoxSpace::new(vec![1.0], vec![0.0]), Err(RlError::InvalidBounds { dim: 0, .. })));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RlError {
    /// A box bound that is not finite or not ordered.
    #[error("box dimension {dim} needs finite low <= high, got [{low}, {high}]")]
    InvalidBounds {
        /// Dimension.
        dim: usize,
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// A vector of the wrong length.
    #[error("{context}: expected length {expected}, got {got}")]
    Length {
        /// Where.
        context: &'static str,
        /// Expected length.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// A NaN or infinite value where a finite one is required (an action, an observation, a reward).
    #[error("{context}: non-finite value {} at index {index}", short(.value))]
    NonFinite {
        /// Where.
        context: &'static str,
        /// Index.
        index: usize,
        /// Value.
        value: f64,
    },
    /// Sampling from an empty buffer.
    #[error("cannot sample from an empty replay buffer")]
    EmptyBuffer,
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
    /// An error raised by an environment implementation.
    #[error("environment error: {0}")]
    Env(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// An error raised by an agent implementation (e.g. a diverged update).
    #[error("agent error: {0}")]
    Agent(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// Shorthand for `Result<T, RlError>`.
pub type Result<T> = core::result::Result<T, RlError>;

pub(crate) fn check_len(context: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got { Ok(()) } else { Err(RlError::Length { context, expected, got }) }
}

pub(crate) fn check_finite(context: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(RlError::NonFinite { context, index, value: values[index] }),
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
