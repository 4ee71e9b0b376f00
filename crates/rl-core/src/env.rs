//! Environments.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::space::BoxSpace;

/// The outcome of one environment step, with Gymnasium's `terminated`/`truncated` split.
///
/// * `terminated`: the MDP reached a terminal state — no bootstrapping from `observation`.
/// * `truncated`: the episode was cut (a time limit) — the next state still has value, so
///   learning **does** bootstrap; the loop resets the environment either way.
///
/// ```
/// let s = rl_core::Step { observation: vec![0.0], reward: -1.0, terminated: false, truncated: true, info: () };
/// assert!(s.done() && !s.terminated);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step<I> {
    /// The next observation `s'`.
    pub observation: Vec<f64>,
    /// The reward `r`.
    pub reward: f64,
    /// `s'` is terminal.
    pub terminated: bool,
    /// The episode was cut short of a terminal state.
    pub truncated: bool,
    /// What reporting needs (e.g. the unscaled ISE).
    pub info: I,
}

impl<I> Step<I> {
    /// `terminated || truncated`: time to reset.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An environment with a box action space (Gymnasium's `Env`).
///
/// Actions are given in the environment's own units (inside [`Env::action_space`]); agents work
/// in `[-1, 1]^d` and the training loop maps between them. A wrong-length or non-finite action
/// is an error ([`crate::RlError::Length`] / [`crate::RlError::NonFinite`]).
///
/// ```
/// use rl_core::{Env, QuadraticBandit};
/// let mut env = QuadraticBandit::new(vec![0.0, 0.0], vec![10.0, 10.0], vec![3.0, 7.0], 5)?;
/// let obs = env.reset(0)?;
/// assert_eq!(obs.len(), env.observation_dim());
/// let step = env.step(&[3.0, 7.0])?;
/// assert_eq!(step.reward, 0.0);
/// assert!(env.step(&[f64::NAN, 1.0]).is_err());
/// # Ok::<(), rl_core::RlError>(())
/// ```
pub trait Env {
    /// Per-step information for reporting.
    type Info: Clone + core::fmt::Debug;
    /// Length of an observation.
    fn observation_dim(&self) -> usize;
    /// The action box.
    fn action_space(&self) -> &BoxSpace;
    /// Starts an episode; `seed` drives any randomness of the initial state.
    fn reset(&mut self, seed: u64) -> Result<Vec<f64>>;
    /// Applies `action` (environment units).
    fn step(&mut self, action: &[f64]) -> Result<Step<Self::Info>>;
}
