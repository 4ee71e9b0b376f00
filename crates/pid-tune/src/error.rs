//! The one error type of this crate.

use pid_plant::PlantError;

/// Everything that can go wrong identifying a plant, running an experiment or searching for gains.
///
/// A plant's, a loop's or a controller's own error travels as [`TuneError::Plant`] (it is
/// `#[error(transparent)]`: the message is the plant's). Every other variant carries the
/// offending value, so a message is enough to find the mistake.
///
/// ```
/// use pid_plant::{PlantError, TransferFunction};
/// use pid_tune::{TuneError, tuning::Rule};
/// let no_delay = TransferFunction::fopdt(1.0, 10.0, 0.0)?;
/// // Ziegler–Nichols' open-loop rule divides by the dead time.
/// assert!(matches!(Rule::ZieglerNichols.gains(&no_delay), Err(TuneError::InvalidParameter { name: "theta", .. })));
/// // A plant's own error, matched through this crate's.
/// let err: TuneError = TransferFunction::new(&[1.0], &[0.0, 1.0]).unwrap_err().into();
/// assert!(matches!(err, TuneError::Plant(PlantError::ZeroLeadingDenominator)));
/// # Ok::<(), TuneError>(())
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TuneError {
    /// From the plant, the loop or the controller (`pid-plant`).
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A parameter of a rule, an experiment or a search outside its domain.
    #[error("parameter {name} = {} is invalid: expected {expected}", short(.value))]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value found.
        value: f64,
        /// What was expected, in words.
        expected: &'static str,
    },
    /// A size that would exhaust memory or time (checked before anything is allocated).
    #[error("{what} = {} is too large: at most {max}", short(.value))]
    TooLarge {
        /// What was too large.
        what: &'static str,
        /// The size asked for.
        value: f64,
        /// The documented limit.
        max: usize,
    },
    /// A bump test from which no model is identified: its best fit explains less than half of
    /// the response's variance (a flat record, a step too small for the noise, or noise alone).
    #[error(
        "the bump test identified no model: the best fit ({model}) explains R² = {} of the response's variance, \
         below {min} (a flat record, or noise as large as the response): record a larger bump or a longer test",
        short(.r_squared)
    )]
    NotIdentified {
        /// The best fit's model class.
        model: &'static str,
        /// Its coefficient of determination.
        r_squared: f64,
        /// The least accepted ([`crate::identify::MIN_R_SQUARED`]).
        min: f64,
    },
    /// A recorded sample (of a bump test) that is NaN or infinite.
    #[error("{which} sample {index} is not finite: {}", short(.value))]
    NonFiniteSample {
        /// The record (`"step response"`, `"step data t"`, …).
        which: &'static str,
        /// Its row.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// Every point of a searched grid diverged (or none was a valid controller).
    #[error("no gains on the {points}-point grid give a closed loop that stays bounded")]
    NoStableGains {
        /// Grid points tried.
        points: usize,
    },
    /// A model reduction (half rule) that this crate does not support for the given plant.
    #[error("cannot reduce the model: {reason}")]
    NotReducible {
        /// Why not.
        reason: &'static str,
    },
    /// The plant's phase never reaches −180°, so it has no ultimate gain and period (and a relay
    /// cannot make it oscillate), or a rule from the ultimate point does not apply.
    #[error("no phase crossover: {reason}")]
    NoPhaseCrossover {
        /// Why not.
        reason: &'static str,
    },
    /// A relay test ended without a steady oscillation to measure.
    #[error("the relay test found no limit cycle after {samples} samples and {switches} switches: {reason}")]
    NoLimitCycle {
        /// Samples run.
        samples: usize,
        /// Relay switches seen.
        switches: usize,
        /// What went wrong and what to change.
        reason: &'static str,
    },
    /// No point of the searched grid gives a stable loop that meets the robustness spec.
    #[error(
        "no gains on the {points}-point grid meet the spec ({spec}); {}: loosen the spec or widen the box",
        least_violation_words(*.least_violation)
    )]
    SpecInfeasible {
        /// The spec, in words.
        spec: String,
        /// Grid points tried.
        points: usize,
        /// The smallest relative violation among the points whose margins were computed (`+∞`
        /// if every one was unstable).
        least_violation: f64,
    },
}

/// Shorthand for `Result<T, TuneError>`.
pub type Result<T> = core::result::Result<T, TuneError>;

/// A sampling interval a loop would accept, or the plant crate's own error for it.
pub(crate) fn check_dt(dt: f64) -> Result<f64> {
    let (lo, hi) = pid_plant::SAMPLING_RANGE;
    if (lo..=hi).contains(&dt) { Ok(dt) } else { Err(PlantError::InvalidSamplingInterval { value: dt }.into()) }
}

/// The least violation of [`TuneError::SpecInfeasible`] in words.
fn least_violation_words(v: f64) -> String {
    if v.is_finite() {
        format!("the least violation was {:.1} %", 100.0 * v)
    } else {
        "every point checked closes an unstable loop".into()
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
