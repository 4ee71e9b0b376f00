//! The training loop every algorithm shares.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Agent, UpdateStats};
use crate::env::{Env, Step};
use crate::error::{Result, RlError, check_len};
use crate::replay::{ReplayBuffer, Transition};

/// The most entries (interactions × action length) a [`train`] run records.
pub const MAX_INTERACTIONS: usize = 1 << 30;

/// How long and how often: the loop's schedule (SB3's names).
///
/// ```
/// let c = rl_core::TrainConfig { interactions: 500, ..Default::default() };
/// assert!(c.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Environment interactions (steps) in total.
    pub interactions: u64,
    /// Updates start once the buffer holds this many transitions (0 and 1 mean: after the first).
    pub learning_starts: u64,
    /// Update after every `train_freq`-th interaction (≥ 1).
    pub train_freq: u64,
    /// Gradient steps per update round.
    pub gradient_steps: usize,
    /// Evaluate the deterministic policy after every `eval_every` interactions (0: never).
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Step cap of an evaluation episode.
    pub eval_max_steps: usize,
    /// Seed of the episode-reset seeds.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            interactions: 1000,
            learning_starts: 0,
            train_freq: 1,
            gradient_steps: 1,
            eval_every: 10,
            eval_episodes: 1,
            eval_max_steps: 1000,
            seed: 0,
        }
    }
}

impl TrainConfig {
    /// Checks the domains.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value: u64, expected| Err(RlError::InvalidConfig { what, value: value as f64, expected });
        if self.interactions == 0 {
            return bad("interactions", 0, ">= 1");
        }
        if self.train_freq == 0 {
            return bad("train_freq", 0, ">= 1");
        }
        if self.eval_every > 0 && (self.eval_episodes == 0 || self.eval_max_steps == 0) {
            return bad("eval_episodes / eval_max_steps", 0, ">= 1 when evaluating");
        }
        Ok(())
    }
}

/// One evaluation of the deterministic policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation<I> {
    /// Interactions completed when it ran.
    pub interaction: u64,
    /// Mean episodic return.
    pub mean_return: f64,
    /// The first action of the last evaluation episode (environment units).
    pub action: Vec<f64>,
    /// The info of that first step.
    pub info: I,
}

/// Everything a run recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport<I> {
    /// Reward of every interaction.
    pub rewards: Vec<f64>,
    /// Executed actions (environment units), row-major `interactions × action_dim`.
    pub actions: Vec<f64>,
    /// Action length.
    pub action_dim: usize,
    /// Info of every interaction.
    pub infos: Vec<I>,
    /// Periodic evaluations.
    pub evaluations: Vec<Evaluation<I>>,
    /// `(interactions completed, stats)` of every update.
    pub updates: Vec<(u64, UpdateStats)>,
    /// Episodes completed (resets after a done).
    pub episodes: usize,
}

impl<I> TrainReport<I> {
    /// The executed action of interaction `t`; `None` past the last interaction.
    pub fn action(&self, t: usize) -> Option<&[f64]> {
        let start = t.checked_mul(self.action_dim)?;
        self.actions.get(start..start.checked_add(self.action_dim)?)
    }
}

/// What the progress callback sees after each interaction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Interactions completed.
    pub interaction: u64,
    /// Interactions in total.
    pub total: u64,
    /// Reward of the last interaction.
    pub reward: f64,
    /// Mean return of the latest evaluation, if any.
    pub last_evaluation: Option<f64>,
}

/// One interaction (steps 1–3 of [`train`]): the agent acts, exploring, on `observation`; the
/// action (written to `unit`, agent units) is mapped into the environment's box and clamped
/// (written to `action`); the environment steps; the transition is stored in `buffer` and shown
/// to [`Agent::observe`]. Returns the step; resetting on `done` is the caller's.
///
/// ```
/// use rl_core::{interact, Env, QuadraticBandit, RandomAgent, ReplayBuffer, UniformReplay};
/// let mut env = QuadraticBandit::new(vec![0.0], vec![2.0], vec![1.0], 5)?;
/// let (mut agent, mut buf) = (RandomAgent::new(1, 1, 0)?, UniformReplay::new(10, 1, 1)?);
/// let obs = env.reset(0)?;
/// let (mut u, mut a) = ([0.0], [0.0]);
/// let step = interact(&mut env, &mut agent, &mut buf, &obs, &mut u, &mut a)?;
/// assert_eq!((buf.len(), a[0]), (1, u[0] + 1.0));
/// assert!(step.reward <= 0.0);
/// # Ok::<(), rl_core::RlError>(())
/// ```
pub fn interact<E: Env + ?Sized, A: Agent + ?Sized>(
    env: &mut E,
    agent: &mut A,
    buffer: &mut dyn ReplayBuffer,
    observation: &[f64],
    unit: &mut [f64],
    action: &mut [f64],
) -> Result<Step<E::Info>> {
    agent.act(observation, ActMode::Explore, unit)?;
    let space = env.action_space();
    space.from_unit(unit, action)?;
    space.clamp(action)?;
    let step = env.step(action)?;
    check_len("Env::step observation", env.observation_dim(), step.observation.len())?;
    let transition = Transition {
        observation,
        action: unit,
        reward: step.reward,
        next_observation: &step.observation,
        terminated: step.terminated,
    };
    buffer.push(transition)?;
    agent.observe(&transition)?;
    Ok(step)
}

/// Runs `agent` in `env` for `config.interactions` interactions.
///
/// Interaction `t = 0, 1, …`:
/// 1. the agent acts in `[-1, 1]^d` (exploring) on the current observation `s`; the action is
///    mapped into the environment's box and clamped to it;
/// 2. the environment steps, giving `r`, `s'`, `terminated`, `truncated`;
/// 3. `(s, a, r, s', terminated)` is stored and shown to [`Agent::observe`] — `a` in agent units;
/// 4. if the buffer holds `≥ learning_starts` transitions and `(t + 1) % train_freq == 0`,
///    `gradient_steps` updates run;
/// 5. on `terminated || truncated` the environment is reset (truncation still bootstrapped in 3);
/// 6. if `(t + 1) % eval_every == 0`, the deterministic policy is evaluated in `eval_env` —
///    which never perturbs training, since deterministic acting leaves the agent unchanged;
/// 7. `progress` is called.
///
/// ```
/// use rl_core::{train, QuadraticBandit, RandomAgent, TrainConfig, UniformReplay};
/// let mut env = QuadraticBandit::new(vec![0.0; 2], vec![1.0; 2], vec![0.2, 0.8], 10)?;
/// let mut agent = RandomAgent::new(2, 2, 0)?;
/// let mut buf = UniformReplay::new(100, 2, 2)?;
/// let cfg = TrainConfig { interactions: 50, eval_every: 0, ..Default::default() };
/// let report = train(&mut env, None, &mut agent, &mut buf, &cfg, |_| {})?;
/// assert_eq!((report.rewards.len(), report.episodes), (50, 5));
/// # Ok::<(), rl_core::RlError>(())
/// ```
pub fn train<E: Env, A: Agent + ?Sized>(
    env: &mut E,
    mut eval_env: Option<&mut E>,
    agent: &mut A,
    buffer: &mut dyn ReplayBuffer,
    config: &TrainConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<TrainReport<E::Info>> {
    config.validate()?;
    let (observation_dim, act_dim) = (env.observation_dim(), env.action_space().dim());
    check_len("train: agent observation_dim", observation_dim, agent.observation_dim())?;
    check_len("train: agent action_dim", act_dim, agent.action_dim())?;
    check_len("train: buffer observation_dim", observation_dim, buffer.observation_dim())?;
    check_len("train: buffer action_dim", act_dim, buffer.action_dim())?;
    let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
    let mut eval_seeds = ChaCha8Rng::seed_from_u64(config.seed ^ 0x9E37_79B9_7F4A_7C15);
    let n = config.interactions;
    // The report keeps every interaction: refuse a run whose record cannot be allocated.
    let cap = usize::try_from(n)
        .ok()
        .filter(|&c| c.checked_mul(act_dim.max(1)).is_some_and(|x| x <= MAX_INTERACTIONS))
        .ok_or(RlError::InvalidConfig {
            what: "interactions",
            value: n as f64,
            expected: "at most MAX_INTERACTIONS x action entries (the report records every one)",
        })?;
    // Reserved up to a million interactions; a longer run's record grows as it goes (a
    // reservation of MAX_INTERACTIONS entries up front is gigabytes before the first step).
    let reserve = cap.min(1 << 20);
    let mut report = TrainReport {
        rewards: Vec::with_capacity(reserve),
        actions: Vec::with_capacity(reserve * act_dim),
        action_dim: act_dim,
        infos: Vec::with_capacity(reserve),
        evaluations: Vec::new(),
        updates: Vec::new(),
        episodes: 0,
    };
    let (mut unit, mut action) = (vec![0.0; act_dim], vec![0.0; act_dim]);
    let mut obs = env.reset(seeds.next_u64())?;
    check_len("Env::reset observation", observation_dim, obs.len())?;
    let mut last_eval = None;
    for t in 0..n {
        let step = interact(env, agent, buffer, &obs, &mut unit, &mut action)?;
        report.rewards.push(step.reward);
        report.actions.extend_from_slice(&action);
        report.infos.push(step.info.clone());
        if buffer.len() as u64 >= config.learning_starts && (t + 1) % config.train_freq == 0 {
            for _ in 0..config.gradient_steps {
                let stats = agent.update(buffer)?;
                report.updates.push((t + 1, stats));
            }
        }
        obs = if step.done() {
            report.episodes += 1;
            let o = env.reset(seeds.next_u64())?;
            check_len("Env::reset observation", observation_dim, o.len())?;
            o
        } else {
            step.observation
        };
        if config.eval_every > 0
            && (t + 1) % config.eval_every == 0
            && let Some(ev) = eval_env.as_deref_mut()
        {
            let e = evaluate(ev, agent, config, eval_seeds.next_u64(), t + 1)?;
            last_eval = Some(e.mean_return);
            report.evaluations.push(e);
        }
        progress(&Progress {
            interaction: t + 1,
            total: n,
            reward: *report.rewards.last().unwrap_or(&0.0),
            last_evaluation: last_eval,
        });
    }
    Ok(report)
}

fn evaluate<E: Env, A: Agent + ?Sized>(
    env: &mut E,
    agent: &mut A,
    config: &TrainConfig,
    seed: u64,
    interaction: u64,
) -> Result<Evaluation<E::Info>> {
    let act_dim = env.action_space().dim();
    let (mut unit, mut action) = (vec![0.0; act_dim], vec![0.0; act_dim]);
    let mut total = 0.0;
    let mut first = None;
    for k in 0..config.eval_episodes {
        let mut obs = env.reset(seed.wrapping_add(k as u64))?;
        for s in 0..config.eval_max_steps {
            agent.act(&obs, ActMode::Deterministic, &mut unit)?;
            env.action_space().from_unit(&unit, &mut action)?;
            env.action_space().clamp(&mut action)?;
            let step = env.step(&action)?;
            total += step.reward;
            if s == 0 {
                first = Some((action.clone(), step.info.clone()));
            }
            if step.done() {
                break;
            }
            obs = step.observation;
        }
    }
    let (action, info) = first.ok_or(RlError::InvalidConfig { what: "eval_episodes", value: 0.0, expected: ">= 1" })?;
    Ok(Evaluation { interaction, mean_return: total / config.eval_episodes as f64, action, info })
}
