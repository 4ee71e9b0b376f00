//! The one error type of this crate.

use nn_lite::NnError;
use pid_plant::PlantError;
use rl_core::RlError;

/// What can go wrong configuring, training or checkpointing an agent, or tuning a loop.
///
/// ```
/// use emtd3::{Emtd3Config, Emtd3Error};
/// let cfg = Emtd3Config { batch_size: 0, ..Emtd3Config::case_i() };
/// assert!(matches!(cfg.validate(), Err(Emtd3Error::InvalidConfig { what: "batch_size", .. })));
/// ```
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Emtd3Error {
    /// A hyperparameter outside its domain.
    #[error("invalid configuration: {what} = {value} ({expected})")]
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
    /// From the plant and loop.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// From the networks.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// From the RL core (spaces, buffers, the loop).
    #[error(transparent)]
    Rl(#[from] RlError),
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
