//! The one error type of this crate.

/// Everything that can go wrong when building or running a plant, a controller or a loop.
///
/// Every variant carries the offending value, so a message is enough to find the mistake.
///
/// ```
/// use pid_plant::{PlantError, TransferFunction};
/// let err = TransferFunction::new(&[1.0], &[0.0, 1.0]).unwrap_err();
/// assert!(matches!(err, PlantError::ZeroLeadingDenominator));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A coefficient list was empty.
    #[error("the {which} has no coefficients")]
    EmptyCoefficients {
        /// `"numerator"` or `"denominator"`.
        which: &'static str,
    },
    /// A coefficient (or a recorded sample) was NaN or infinite.
    #[error("{which} coefficient {index} is not finite: {}", short(.value))]
    NonFiniteCoefficient {
        /// `"numerator"` or `"denominator"`, or the record (`"step response"`, `"step data t"`, …).
        which: &'static str,
        /// Position in the list (descending powers of `s`).
        index: usize,
        /// The value found.
        value: f64,
    },
    /// Every numerator coefficient is zero: `G(s) ≡ 0`, a plant no controller can move.
    #[error("the numerator is zero: G(s) = 0 cannot be controlled")]
    ZeroNumerator,
    /// The highest-power denominator coefficient is zero.
    #[error("the leading denominator coefficient is zero (strip leading zeros or fix the model)")]
    ZeroLeadingDenominator,
    /// The numerator has a higher degree than the denominator.
    #[error("improper transfer function: numerator degree {num_degree} > denominator degree {den_degree}")]
    ImproperTransferFunction {
        /// Degree of the numerator.
        num_degree: usize,
        /// Degree of the denominator.
        den_degree: usize,
    },
    /// The dead time was negative or not finite.
    #[error("dead time must be finite and >= 0, got {}", short(.value))]
    InvalidDeadTime {
        /// The value found.
        value: f64,
    },
    /// The dead time is not a whole number of samples and rounding was not asked for.
    #[error(
        "dead time {dead_time} s is {samples} samples of {dt} s, not a whole number (ask for DelayRounding::Nearest)"
    )]
    FractionalDeadTime {
        /// Dead time in seconds.
        dead_time: f64,
        /// Sampling interval in seconds.
        dt: f64,
        /// `dead_time / dt`.
        samples: f64,
    },
    /// The sampling interval was not a number of seconds within [`crate::SAMPLING_RANGE`].
    #[error(
        "sampling interval must be a number of seconds from 1e-12 to 1e12 (a picosecond to 30 000 years), got {}",
        short(.value)
    )]
    InvalidSamplingInterval {
        /// The value found.
        value: f64,
    },
    /// Saturation limits that are not finite or not ordered.
    #[error("saturation needs finite u_min < u_max, got [{}, {}]", short(.min), short(.max))]
    InvalidSaturation {
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// A controller gain that is negative or not finite.
    #[error("gain {name} must be finite and >= 0, got {}", short(.value))]
    InvalidGain {
        /// Which gain (`"kp"`, `"ti"`, `"td"`, `"ki"`, `"kd"`).
        name: &'static str,
        /// The value found.
        value: f64,
    },
    /// The integral time of the ideal form was NaN or `<= 0` (it divides).
    #[error("integral time ti must be > 0 in the ideal form (infinity: no integral action), got {}", short(.value))]
    InvalidIntegralTime {
        /// The value found.
        value: f64,
    },
    /// A simulation horizon of zero samples.
    #[error("the horizon K must be at least one sample")]
    ZeroHorizon,
    /// A gain box with a negative or non-finite bound, a lower bound above the upper bound, or
    /// an upper bound past [`crate::MAX_GAIN`].
    #[error("gain box dimension {dim} needs 0 <= lo <= hi <= 1e12 (MAX_GAIN), got [{}, {}]", short(.lo), short(.hi))]
    InvalidGainBox {
        /// Dimension index (0 = kp, 1 = ti, 2 = td).
        dim: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Any other numeric parameter outside its domain.
    #[error("parameter {name} = {} is invalid: expected {expected}", short(.value))]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value found.
        value: f64,
        /// What was expected, in words.
        expected: &'static str,
    },
    /// The plant's output responds to the input of the same sample (direct feedthrough and no
    /// dead time), so a loop that measures before it acts would be algebraic.
    #[error(
        "algebraic loop: the sampled plant responds to the input of the same sample (direct feedthrough: a biproper \
         model under either discretisation, or any model under Tustin's) and has no whole-sample dead time, so a loop \
         that measures before it acts cannot close; use a strictly proper model under ZOH, or add a dead time of at \
         least one sample"
    )]
    AlgebraicLoop,
    /// The closed loop blew up: the output became non-finite or exceeded the divergence bound.
    #[error("the closed loop diverged at sample {sample}: y = {}", short(.value))]
    Diverged {
        /// First sample at which the bound was exceeded.
        sample: usize,
        /// The output value found there.
        value: f64,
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
    /// A linear analysis (margins, frequency response) of a plant that offers no linear model
    /// ([`crate::Plant::linear`] is `None`: a nonlinear simulator or a real process).
    #[error("the plant has no linear model (Plant::linear is None): margins need one, e.g. an identified model")]
    NotLinear,
    /// A linear solve met a singular matrix (e.g. Tustin with a pole at `s = 2/Δt`).
    #[error("singular matrix in {context}")]
    Singular {
        /// Where it happened.
        context: &'static str,
    },
}

/// Shorthand for `Result<T, PlantError>`.
pub type Result<T> = core::result::Result<T, PlantError>;

/// The sampling intervals a loop may have, seconds: a picosecond to about 30 000 years. Beyond
/// either end no digital controller samples, and a plant's matrices at `Δt` (`e^{AΔt}`, a
/// dead time of `θ/Δt` samples) stop meaning anything in `f64`.
pub const SAMPLING_RANGE: (f64, f64) = (1e-12, 1e12);

pub(crate) fn check_dt(dt: f64) -> Result<f64> {
    if (SAMPLING_RANGE.0..=SAMPLING_RANGE.1).contains(&dt) {
        Ok(dt)
    } else {
        Err(PlantError::InvalidSamplingInterval { value: dt })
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
