//! Agents.

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::env::Env;
use crate::error::{Result, check_len};
use crate::replay::{ReplayBuffer, Transition};
use crate::space::BoxSpace;

/// How an agent acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActMode {
    /// With the agent's exploration (sampling, noise); may advance the agent's RNG.
    Explore,
    /// The deterministic policy (a mean, or `μ(s)`); must not change the agent's state.
    Deterministic,
}

/// What one update did. Fields an algorithm does not have are `None`.
///
/// ```
/// let s = rl_core::UpdateStats { critic_loss: Some(0.5), ..Default::default() };
/// assert!(s.actor_loss.is_none());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Mean critic loss (both critics averaged).
    pub critic_loss: Option<f64>,
    /// Actor loss, when the actor was updated.
    pub actor_loss: Option<f64>,
    /// Entropy temperature in force.
    pub temperature: Option<f64>,
    /// Exploration-noise standard deviation in force.
    pub exploration_noise: Option<f64>,
    /// Mean Q over the batch.
    pub q_mean: Option<f64>,
}

/// A learning agent acting in `[-1, 1]^d` (the training loop maps to the environment's box).
///
/// The core is small: act, observe the transition just stored, update from a buffer.
/// Object-safe, so a runner can hold `Box<dyn Agent>`. Conveniences are in [`AgentExt`].
///
/// **Time convention.** An agent counts interactions through [`Agent::observe`]: while acting for
/// interaction `t` (0-based) it has observed `t` transitions; the updates that follow interaction
/// `t` run after its `observe`, with `t + 1` observed. An algorithm with a warm-up of `W`
/// interactions therefore acts and updates in its warm-up phase for `t = 0 … W − 1`.
pub trait Agent {
    /// Observation length.
    fn observation_dim(&self) -> usize;
    /// Action length.
    fn action_dim(&self) -> usize;
    /// Writes an action in `[-1, 1]^d` for `observation` into `action`.
    fn act(&mut self, observation: &[f64], mode: ActMode, action: &mut [f64]) -> Result<()>;
    /// Called once per interaction, after the transition was stored in the buffer.
    fn observe(&mut self, transition: &Transition<'_>) -> Result<()>;
    /// One gradient update from `buffer`.
    fn update(&mut self, buffer: &dyn ReplayBuffer) -> Result<UpdateStats>;
}

/// Saving and resuming an agent's whole state (networks, optimisers, RNG, counters).
///
/// Restoring a checkpoint and continuing must give bit-identical results to never stopping.
pub trait Checkpoint {
    /// The serialisable state.
    type State: Serialize + DeserializeOwned;
    /// A snapshot.
    fn checkpoint(&self) -> Self::State;
    /// Replaces the agent's state with `state` (errors if it does not fit).
    fn restore(&mut self, state: Self::State) -> Result<()>;
}

/// Conveniences for every [`Agent`].
///
/// ```
/// use rl_core::{ActMode, AgentExt, BoxSpace, RandomAgent};
/// let mut agent = RandomAgent::new(2, 3, 0)?;
/// let space = BoxSpace::new(vec![0.0; 3], vec![10.0; 3])?;
/// let a = agent.act_in(&space, &[0.0, 0.0], ActMode::Deterministic)?;
/// assert_eq!(a, vec![5.0; 3]); // the random agent's deterministic action is the box centre
/// # Ok::<(), rl_core::RlError>(())
/// ```
pub trait AgentExt: Agent {
    /// The action in `[-1, 1]^d`, allocated.
    fn act_vec(&mut self, observation: &[f64], mode: ActMode) -> Result<Vec<f64>> {
        let mut a = vec![0.0; self.action_dim()];
        self.act(observation, mode, &mut a)?;
        Ok(a)
    }

    /// The action mapped into `space` (clamped to it).
    fn act_in(&mut self, space: &BoxSpace, observation: &[f64], mode: ActMode) -> Result<Vec<f64>> {
        check_len("AgentExt::act_in space", self.action_dim(), space.dim())?;
        let u = self.act_vec(observation, mode)?;
        let mut x = vec![0.0; u.len()];
        space.from_unit(&u, &mut x)?;
        space.clamp(&mut x)?;
        Ok(x)
    }

    /// Mean return of `episodes` deterministic episodes of `env` (each capped at `max_steps`),
    /// episode `k` reset with seed `seed + k`.
    fn evaluate<E: Env>(&mut self, env: &mut E, episodes: usize, max_steps: usize, seed: u64) -> Result<f64>
    where
        Self: Sized,
    {
        let mut total = 0.0;
        for k in 0..episodes {
            let mut obs = env.reset(seed.wrapping_add(k as u64))?;
            for _ in 0..max_steps {
                let a = self.act_in(env.action_space(), &obs, ActMode::Deterministic)?;
                let step = env.step(&a)?;
                total += step.reward;
                if step.done() {
                    break;
                }
                obs = step.observation;
            }
        }
        Ok(total / episodes.max(1) as f64)
    }
}

impl<A: Agent + ?Sized> AgentExt for A {}
