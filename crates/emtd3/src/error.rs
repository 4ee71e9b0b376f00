//! The one error type of this crate.

use nn_lite::NnError;
use pid_plant::PlantError;
use pid_tune::TuneError;
use rl_core::RlError;

/// What can go wrong configuring, training or checkpointing an agent, or tuning a loop.
///
/// Every variant reaches the caller of [`crate::tune`] as itself: an agent's or the
/// environment's error that travelled through [`rl_core::train`] (boxed in
/// [`RlError::Agent`]/[`RlError::Env`]) is unboxed again on the way out, so a divergence is
/// [`Emtd3Error::Diverged`] and a plant's error is [`Emtd3Error::Plant`], never a nested box.
///
/// ```
/// use emtd3::{Emtd3Config, Emtd3Error};
/// let cfg = Emtd3Config { batch_size: 0, ..Emtd3Config::table_ii_case_i() };
/// assert!(matches!(cfg.validate(), Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Emtd3Error {
    /// A hyperparameter outside its domain.
    #[error("invalid configuration: {what} = {} ({expected})", short(.value))]
    InvalidConfig {
        /// The setting.
        what: &'static str,
        /// The value found.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// Training produced a non-finite loss, gradient or parameter.
    #[error("training diverged at update {update}: {what}")]
    Diverged {
        /// Updates completed before this one.
        update: u64,
        /// Which quantity, and where.
        what: String,
    },
    /// A checkpoint that does not fit this agent.
    #[error("bad checkpoint: {0}")]
    BadCheckpoint(String),
    /// A pretrained policy file that is not one this build can use.
    #[error("bad pretrained policy: {0}")]
    BadPolicy(String),
    /// From the plant and loop (also when it came through a tuner: a [`TuneError::Plant`] arrives
    /// here unwrapped).
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// From a tuner, an experiment or an identification (`pid-tune`), other than a plant's own
    /// error.
    #[error(transparent)]
    Tune(TuneError),
    /// From the networks.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// From the RL core (spaces, buffers, the loop).
    #[error(transparent)]
    Rl(RlError),
}

impl From<TuneError> for Emtd3Error {
    /// A plant's error that travelled through a tuner is matched as [`Emtd3Error::Plant`].
    fn from(e: TuneError) -> Self {
        match e {
            TuneError::Plant(plant) => Emtd3Error::Plant(plant),
            other => Emtd3Error::Tune(other),
        }
    }
}

impl From<RlError> for Emtd3Error {
    /// Unboxes this crate's own errors (and the plant's and the networks') that
    /// [`rl_core::train`] carried, so a caller matches them as [`Emtd3Error::Plant`] or
    /// [`Emtd3Error::Nn`] whichever layer they came through.
    fn from(e: RlError) -> Self {
        type Boxed = Box<dyn std::error::Error + Send + Sync>;
        let unbox = |inner: Boxed, rewrap: fn(Boxed) -> RlError| match inner.downcast::<Emtd3Error>() {
            Ok(own) => *own,
            Err(other) => match other.downcast::<PlantError>() {
                Ok(plant) => Emtd3Error::Plant(*plant),
                Err(other) => match other.downcast::<TuneError>() {
                    Ok(tune) => Emtd3Error::from(*tune),
                    Err(other) => match other.downcast::<NnError>() {
                        Ok(nn) => Emtd3Error::Nn(*nn),
                        Err(other) => Emtd3Error::Rl(rewrap(other)),
                    },
                },
            },
        };
        match e {
            RlError::Agent(inner) => unbox(inner, RlError::Agent),
            RlError::Env(inner) => unbox(inner, RlError::Env),
            other => Emtd3Error::Rl(other),
        }
    }
}

/// Shorthand for `Result<T, Emtd3Error>`.
pub type Result<T> = core::result::Result<T, Emtd3Error>;

impl From<Emtd3Error> for RlError {
    fn from(e: Emtd3Error) -> Self {
        match e {
            Emtd3Error::Rl(inner) => inner,
            other => RlError::Agent(Box::new(other)),
        }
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
