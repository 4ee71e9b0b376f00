//! # emtd3
//!
//! Entropy-maximising TD3 for automatic PID tuning — the algorithm of M. A. Chowdhury and
//! Q. Lu, *A Novel Entropy-Maximizing TD3-based Reinforcement Learning for Automatic PID
//! Tuning* — with the TD3 and SAC baselines, the PID-tuning environment and a one-call
//! [`tune`].
//!
//! * [`Emtd3`] — twin critics `Q_θ1, Q_θ2` and targets shared by a tanh-squashed Gaussian actor
//!   `π_φ1` (entropy-regularised, reparameterised; the warm-up) and a deterministic actor
//!   `μ_φ2` with target `μ_φ2'` (TD3: clipped target noise, delayed updates). Its update is the
//!   paper's Table I, each line marked in the code. [`Algorithm::Td3`] and [`Algorithm::Sac`]
//!   are the same code without the entropy phase and without the hand-off.
//! * [`Emtd3Config`] — SB3-named hyperparameters; [`Emtd3Config::case_i`]/[`Emtd3Config::case_ii`]
//!   are Table II (its docs map every name to the paper's symbol and say how the ambiguous
//!   entries were read).
//! * [`PidTuningEnv`] — an [`rl_core::Env`] over any [`pid_plant::ClosedLoop`]: one step is one
//!   closed-loop run; state = every 20th sample of `y`, `u`, `y_sp`; reward = −ISE, scaled.
//! * [`tune`] — gains, ISE, learning curve and explored gains in one call.
//!
//! Table I in one screen (`t` = time-step, `W` = warm-up period):
//!
//! | line | what | where |
//! |---|---|---|
//! | 5 | `a ~ π_φ1(·|s)` if `t < W` | `Emtd3::explore` |
//! | 7 | `a = clip(μ_φ2(s) + ε)` if `t ≥ W` | `Emtd3::explore` |
//! | 8–11 | execute, observe `r`, store, reset on done | [`rl_core::train`] |
//! | 13 | sample `B` from `D` | `Emtd3::update_inner` |
//! | 16 | `y = r + γ(min Q'(s',a') − β log π(a'|s'))` | `Emtd3::update_inner` |
//! | 18 | `y = r + γ min Q'(s', clip(μ'(s') + clip(ε)))` | `Emtd3::update_inner` |
//! | 19 | critic step on `(Q_θi − y)²` | `Emtd3::update_inner` |
//! | 21–22 | actor `π_φ1` step on `β log π − min Q` | `Emtd3::stochastic_actor_step` |
//! | 23–24 | Polyak `θ'` every warm-up step | `Emtd3::update_inner` |
//! | 26–30 | every `d` steps: `μ_φ2` on `−Q_θ1`, Polyak `θ'`, `φ2'` | `Emtd3::deterministic_actor_step` |
//!
//! ```
//! use emtd3::{tune, TuneConfig};
//! use pid_plant::paper;
//! let cfg = TuneConfig { interactions: 150, ..TuneConfig::case_i() };
//! let result = tune(&paper::closed_loop()?, &paper::case_i_box(), &cfg, 7)?;
//! println!("Kp = {:.3}, τI = {:.3}, τD = {:.3}, ISE = {:.1}", result.gains[0], result.gains[1], result.gains[2], result.ise);
//! assert!(result.ise.is_finite());
//! # Ok::<(), emtd3::Emtd3Error>(())
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

mod agent;
mod config;
mod env;
mod error;
pub mod policy;
mod tune;

pub use agent::{Emtd3, Emtd3State, Phase};
pub use config::{Algorithm, DeterministicPolicy, Emtd3Config, HandOff, Temperature};
pub use env::{PidEnvConfig, PidInfo, PidTuningEnv, RewardScale, RewardShape};
pub use error::{Emtd3Error, Result};
pub use tune::{TuneConfig, TuneResult, tune, tune_with_progress};
