//! A pretrained tuner: one policy, trained offline over a family of plants, that tunes an unseen
//! plant from one bump test in a few closed-loop runs.
//!
//! * [`Features`] — what the policy sees (the bump test on a time grid of `T̂₆₃`s, divided by
//!   `K̂`; the loop's headroom; optionally its last run) and what its actions mean
//!   (`ln Kp·K̂`, `ln τI/T̂₆₃`, `τD/T̂₆₃`).
//! * [`FamilyEnv`] — an [`rl_core::Env`] whose episode is one plant of a
//!   [`pid_tune::family::Family`]; the reward is `−ln(ISE/I_ref)` against the plant's reference
//!   ISE ([`normalised_optimum`]).
//! * [`FamilyTrainer`] — the agent ([`crate::Emtd3`]; TD3 and SAC too) over many environments
//!   stepped in parallel, bit-identical per seed at any thread count on one machine (faer picks
//!   its kernels by CPU feature, so another CPU may differ in the last bits), with checkpoints.
//! * [`PretrainedPolicy`] — the trained deterministic actor as a validated, versioned file;
//!   [`PretrainedPolicy::embedded`] ships with the crate.
//! * [`tune`] — bump test → proposal → refinement on any [`pid_plant::Plant`], every run returned.
//!
//! `docs/PRETRAINED.md` (in the repository) has how the embedded policy was trained and how it
//! does on plants it never saw.
//!
//! ```
//! use emtd3::pretrained::{tune, PretrainedOptions, PretrainedPolicy};
//! use pid_plant::{ClosedLoop, DelayRounding, DiscretePlant, Discretisation, PidOptions, Profile, Saturation, TransferFunction};
//! // A plant of your own, on your own loop: 3 e^{−4s}/(20s + 1), Δt = 0.5 s, u ∈ [0, 2].
//! let g = TransferFunction::fopdt(3.0, 20.0, 4.0)?;
//! let plant = DiscretePlant::new(&g, 0.5, Discretisation::Zoh, DelayRounding::Exact)?;
//! let mut lp = ClosedLoop::new(plant, Saturation::new(0.0, 2.0)?, PidOptions::default(), Profile::constant(1.0)?, 400)?;
//! let r = tune(&mut lp, &PretrainedPolicy::embedded()?, &PretrainedOptions::new(0.5, 10))?;
//! println!("{:.3} after {} runs (ISE {:.2})", r.best.gains, r.experiments.len(), r.best.ise);
//! # Ok::<(), emtd3::Emtd3Error>(())
//! ```

mod env;
mod features;
mod policy;
mod train;
mod tune;

pub use env::{
    Effort, FamilyEnv, FamilyEnvConfig, FamilyInfo, MAX_EFFORT_POINTS, NormalisedOptimum, normalised_optimum,
};
pub use features::{Features, MAX_POINTS};
pub use policy::{ENVELOPE_MEMBERS, MAX_WEIGHT, PretrainedPolicy, TrainingRecord};
pub use train::{FamilyProgress, FamilyTrainer, FamilyTrainerState, FamilyTrainingConfig, episode_seed};
pub use tune::{OutsideFamily, PretrainedOptions, PretrainedTune, REST_SAMPLES, tune};
