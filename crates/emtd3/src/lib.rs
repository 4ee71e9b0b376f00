//! # emtd3
//!
//! Entropy-maximising TD3 for automatic PID tuning — the algorithm of M. A. Chowdhury and
//! Q. Lu, *A Novel Entropy-Maximizing TD3-based Reinforcement Learning for Automatic PID
//! Tuning* — with the TD3 and SAC baselines, the PID-tuning environment and a one-call
//! [`tune`] that works on any [`pid_plant::Plant`].
//!
//! * [`Emtd3`] — twin critics `Q_θ1, Q_θ2` and targets shared by a tanh-squashed Gaussian actor
//!   `π_φ1` (entropy-regularised, reparameterised; the warm-up) and a deterministic actor
//!   `μ_φ2` with target `μ_φ2'` (TD3: clipped target noise, delayed updates). Its update is the
//!   paper's Table I, each line marked in the code; `docs/ALGORITHM.md` has the table, the
//!   symbols and where each line lives. [`Algorithm::Td3`] and [`Algorithm::Sac`] are the same
//!   code without the entropy phase and without the hand-off.
//! * [`Emtd3Config`] — SB3-named hyperparameters; presets for Table II as printed and for the
//!   settings tuned on the paper's loop.
//! * [`PidTuningEnv`] — an [`rl_core::Env`] over any [`pid_plant::ClosedLoop`]: one step is one
//!   closed-loop run; state = every 20th sample of `y`, `u`, `y_sp`; reward from the ISE
//!   (`docs/ENVIRONMENT.md`).
//! * [`tune`] — gains, ISE, learning curve and explored gains in one call; every error comes back
//!   as its own [`Emtd3Error`] variant.
//!
//! ```
//! use emtd3::{tune, TuneConfig};
//! use pid_plant::paper;
//! let cfg = TuneConfig { interactions: 150, ..TuneConfig::table_ii_case_i() };
//! let result = tune(&paper::closed_loop()?, &paper::case_i_box(), &cfg, 7)?;
//! println!("{:.3} (ISE {:.1})", result.gains, result.ise);
//! assert!(result.ise.is_finite());
//! # Ok::<(), emtd3::Emtd3Error>(())
//! ```

/// The crate's README, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

mod agent;
mod config;
mod env;
mod error;
pub mod policy;
pub mod pretrained;
mod tune;

pub use agent::{Counters, Emtd3, Emtd3State, LearnedTemperature, NetworkState, Phase};
pub use config::{
    Algorithm, DeterministicPolicy, Emtd3Config, HandOff, LOG_STD_RANGE, MAX_BATCH_SIZE, MAX_LEARNING_RATE,
    PreActivationPenalty, Temperature,
};
pub use env::{PidEnvConfig, PidInfo, PidTuningEnv, RewardScale, RewardShape};
pub use error::{Emtd3Error, Result};
pub use tune::{TuneConfig, TuneResult, tune, tune_with_progress};
