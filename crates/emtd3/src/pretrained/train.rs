//! Training one policy over a family: many environments stepped in parallel, one agent.

use nn_lite::{Activation, Mlp, MlpConfig, MlpState};
use rayon::prelude::*;
use rl_core::{ActMode, Agent, Checkpoint, Env, ReplayBuffer, Transition, UniformReplay};
use serde::{Deserialize, Serialize};

use super::env::{FamilyEnv, FamilyEnvConfig, FamilyInfo};
use super::policy::{PretrainedPolicy, TrainingRecord};
use crate::agent::{Emtd3, Emtd3State};
use crate::config::{Algorithm, DeterministicPolicy, Emtd3Config, HandOff, PreActivationPenalty, Temperature};
use crate::error::{Emtd3Error, Result};

/// Everything [`FamilyTrainer`] needs besides the seed.
///
/// ```
/// let c = emtd3::pretrained::FamilyTrainingConfig::one_run(100_000);
/// assert_eq!((c.envs, c.env.runs_per_episode), (8, 1));
/// assert!(c.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyTrainingConfig {
    /// The environment (the family, the loop rule, the features, runs per episode).
    pub env: FamilyEnvConfig,
    /// The agent.
    pub agent: Emtd3Config,
    /// Interactions (closed-loop runs) in all; a multiple of `envs · runs_per_episode`.
    pub interactions: u64,
    /// Environments stepped in parallel; each round steps all of them once, then the agent
    /// makes one gradient update per interaction of the round.
    pub envs: usize,
}

impl FamilyTrainingConfig {
    /// One run per episode (`γ = 0`: the proposal from the bump test alone): EMTD3 with a
    /// warm-up of a tenth of the interactions (at least one), learned temperature, hidden layers 128 × 128,
    /// batches of 128, a replay buffer of `interactions` (at least 128, at most 200 000),
    /// learning rates 10⁻³, the Polyak-averaged actor answering. A run of fewer than 128
    /// interactions never fills a batch, so it never updates (a smoke test, not a training).
    pub fn one_run(interactions: u64) -> Self {
        let agent = Emtd3Config {
            algorithm: Algorithm::Emtd3 { warmup: (interactions / 10).max(1), handoff: HandOff::InheritMean },
            actor_lr: rl_core::Schedule::Constant(1e-3),
            critic_lr: 1e-3,
            batch_size: 128,
            // Never below the batch (a buffer that cannot hold one never trains); a buffer as
            // large as the run never wraps, so its capacity beyond that changes no draw.
            buffer_size: (interactions.min(200_000) as usize).max(128),
            gamma: 0.0,
            tau: 0.005,
            policy_delay: 2,
            target_policy_noise: 0.1,
            target_noise_clip: 0.3,
            temperature: Temperature::Auto { initial: 0.1, target_entropy: None, lr: 3e-4 },
            exploration_noise: rl_core::Schedule::Linear { start: 0.2, end: 0.02, steps: interactions },
            hidden: vec![128, 128],
            critic_activation: nn_lite::Activation::Relu,
            actor_activation: nn_lite::Activation::Relu,
            log_std_bounds: (-20.0, 2.0),
            pre_activation_penalty: Some(PreActivationPenalty { weight: 1.0, threshold: 2.0 }),
            deterministic_policy: DeterministicPolicy::Averaged,
        };
        Self { env: FamilyEnvConfig::default(), agent, interactions, envs: 8 }
    }

    /// Episodes of `runs` closed-loop runs (`runs ≥ 2`): the policy also sees its last run
    /// (a run block of 16 windows) and learns to refine, `γ = 0.9`; otherwise as
    /// [`FamilyTrainingConfig::one_run`].
    pub fn several_runs(interactions: u64, runs: usize) -> Self {
        let mut c = Self::one_run(interactions);
        c.env.runs_per_episode = runs;
        c.env.features = c.env.features.with_run_points(16);
        c.agent.gamma = 0.9;
        c
    }

    /// Checks every field (and the agent's and the environment's, and that the agent's
    /// `batch_size` is at most its `buffer_size`); the error names it.
    pub fn validate(&self) -> Result<()> {
        let runs = self.env.runs_per_episode;
        if runs == 0 || runs > 1000 {
            return Err(Emtd3Error::InvalidConfig {
                what: "runs_per_episode",
                value: runs as f64,
                expected: "1 ..= 1000",
            });
        }
        if self.envs == 0 || self.envs > 1024 {
            return Err(Emtd3Error::InvalidConfig { what: "envs", value: self.envs as f64, expected: "1 ..= 1024" });
        }
        let round = (self.envs * self.env.runs_per_episode) as u64;
        if self.interactions == 0 || !self.interactions.is_multiple_of(round) {
            return Err(Emtd3Error::InvalidConfig {
                what: "interactions",
                value: self.interactions as f64,
                expected: "a positive multiple of envs * runs_per_episode",
            });
        }
        if self.agent.batch_size > self.agent.buffer_size {
            // The buffer never holds a batch: the trainer would never update.
            return Err(Emtd3Error::InvalidConfig {
                what: "batch_size",
                value: self.agent.batch_size as f64,
                expected: "at most the agent's buffer_size (the trainer updates once the buffer holds a batch)",
            });
        }
        self.env.validate()?;
        self.agent.validate_for(self.interactions)
    }
}

/// What the progress callback sees after every round.
///
/// ```
/// use emtd3::pretrained::{FamilyTrainer, FamilyTrainingConfig};
/// let mut t = FamilyTrainer::new(FamilyTrainingConfig { envs: 2, ..FamilyTrainingConfig::one_run(8) }, 0)?;
/// let mut last = None;
/// t.run(8, |p| last = Some(*p))?;
/// let p = last.unwrap();
/// assert_eq!((p.interactions, p.total, p.episodes), (8, 8, 8));
/// assert!(p.recent_median_ratio >= 0.9);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FamilyProgress {
    /// Interactions so far.
    pub interactions: u64,
    /// Interactions in all.
    pub total: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Median (the upper one of an even count) over the last 1000 finished episodes of the best
    /// run's `ISE/reference`; NaN before the first episode ends.
    pub recent_median_ratio: f64,
}

/// Everything needed to resume a [`FamilyTrainer`] bit-identically ([`FamilyTrainer::checkpoint`],
/// [`FamilyTrainer::resume`]; any serde format that stores `f64` exactly).
///
/// ```
/// use emtd3::pretrained::{FamilyTrainer, FamilyTrainerState, FamilyTrainingConfig};
/// let t = FamilyTrainer::new(FamilyTrainingConfig { envs: 2, ..FamilyTrainingConfig::one_run(8) }, 0)?;
/// let state: FamilyTrainerState = t.checkpoint()?;
/// assert_eq!((state.version, state.interactions, state.episodes.len()), (FamilyTrainerState::VERSION, 0, 2));
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyTrainerState {
    /// Format version ([`FamilyTrainerState::VERSION`]).
    pub version: u32,
    /// The configuration.
    pub config: FamilyTrainingConfig,
    /// The seed.
    pub seed: u64,
    /// The agent.
    pub agent: Emtd3State,
    /// The replay buffer.
    pub buffer: UniformReplay,
    /// Episodes started by each environment.
    pub episodes: Vec<u64>,
    /// Interactions so far.
    pub interactions: u64,
    /// Episodes finished.
    pub finished: u64,
    /// The last finished episodes' best ratios (at most 1000).
    pub recent: Vec<f64>,
}

impl FamilyTrainerState {
    /// The current format.
    pub const VERSION: u32 = 1;
}

/// Finished episodes whose best ratio [`FamilyProgress`] summarises.
const RECENT: usize = 1000;

/// The seed of environment `env`'s `episode`-th plant: a splitmix64 hash, so every environment
/// draws its own stream of plants whatever the thread count.
///
/// ```
/// use emtd3::pretrained::episode_seed;
/// assert_eq!(episode_seed(1, 0, 0), episode_seed(1, 0, 0));
/// assert_ne!(episode_seed(1, 0, 1), episode_seed(1, 1, 0));
/// ```
pub fn episode_seed(seed: u64, env: usize, episode: u64) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    mix(seed ^ mix(((env as u64) << 40) ^ episode))
}

/// Trains one agent on a [`FamilyEnv`] per parallel slot.
///
/// A **round**: the agent acts (exploring) for every environment in order; the environments
/// step on rayon's pool — each on its own plant, resetting to its next plant when an episode
/// ends (the costly part: the bump test and the reference ISE); the transitions are stored in
/// environment order; then the agent makes one update per transition. Everything the threads do
/// is independent of the others, so a seed gives the same bits at any thread count.
///
/// ```
/// use emtd3::pretrained::{FamilyTrainer, FamilyTrainingConfig};
/// let mut cfg = FamilyTrainingConfig { envs: 4, ..FamilyTrainingConfig::one_run(96) };
/// (cfg.agent.batch_size, cfg.agent.hidden) = (8, vec![16, 16]);      // updates from the start
/// let mut t = FamilyTrainer::new(cfg, 1)?;
/// t.run(48, |_| {})?;
/// let state = t.checkpoint()?;
/// t.run(48, |_| {})?;
/// let mut resumed = FamilyTrainer::resume(state)?;
/// resumed.run(48, |_| {})?;
/// assert_eq!((t.interactions(), resumed.interactions()), (96, 96));
/// assert_eq!(resumed.policy()?.network(), t.policy()?.network()); // bit-identical
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug)]
pub struct FamilyTrainer {
    cfg: FamilyTrainingConfig,
    seed: u64,
    agent: Emtd3,
    buffer: UniformReplay,
    envs: Vec<FamilyEnv>,
    obs: Vec<Vec<f64>>,
    episodes: Vec<u64>,
    interactions: u64,
    recent: Vec<f64>,
    finished: u64,
    /// An error happened mid-round: the agent's stream and the environments have moved on
    /// without their transitions, so going on would not be reproducible.
    broken: bool,
}

impl FamilyTrainer {
    /// A trainer at interaction 0 (every environment reset to its first plant).
    pub fn new(cfg: FamilyTrainingConfig, seed: u64) -> Result<Self> {
        cfg.validate()?;
        let od = cfg.env.features.observation_dim();
        let agent = Emtd3::new(cfg.agent.clone(), od, 3, seed)?;
        let buffer = UniformReplay::new(cfg.agent.buffer_size, od, 3)?;
        Self::assemble(cfg, seed, agent, buffer, vec![0; 0], (0, 0), Vec::new())
    }

    fn assemble(
        cfg: FamilyTrainingConfig,
        seed: u64,
        agent: Emtd3,
        buffer: UniformReplay,
        episodes: Vec<u64>,
        (interactions, finished): (u64, u64),
        recent: Vec<f64>,
    ) -> Result<Self> {
        let n = cfg.envs;
        let episodes = if episodes.is_empty() { vec![0; n] } else { episodes };
        let mut envs = vec![FamilyEnv::new(cfg.env)?; n];
        let obs = envs
            .par_iter_mut()
            .enumerate()
            .map(|(e, env)| env.reset(episode_seed(seed, e, episodes[e])))
            .collect::<rl_core::Result<Vec<_>>>()?;
        let episodes = episodes.iter().map(|k| k + 1).collect();
        Ok(Self { cfg, seed, agent, buffer, envs, obs, episodes, interactions, recent, finished, broken: false })
    }

    /// Resumes from a checkpoint.
    pub fn resume(state: FamilyTrainerState) -> Result<Self> {
        if state.version != FamilyTrainerState::VERSION {
            return Err(Emtd3Error::BadCheckpoint(format!(
                "trainer checkpoint version {} (this build reads {})",
                state.version,
                FamilyTrainerState::VERSION
            )));
        }
        state.config.validate()?;
        let bad = |m: &str| Err(Emtd3Error::BadCheckpoint(m.into()));
        if state.episodes.len() != state.config.envs || state.episodes.contains(&0) {
            return bad("one episode count (>= 1: the episode begun) per environment expected");
        }
        let round = (state.config.envs * state.config.env.runs_per_episode) as u64;
        if state.interactions > state.config.interactions || !state.interactions.is_multiple_of(round) {
            return bad("interactions past the total, or not between episodes");
        }
        // Each environment finishes at most one episode per round, so both counts are bounded by
        // the run's length (and counting on cannot overflow).
        let rounds = state.interactions / state.config.envs as u64;
        if state.episodes.iter().any(|&k| k - 1 > rounds) || state.finished > state.interactions {
            return bad("more episodes begun or finished than the interactions so far allow");
        }
        if state.recent.len() > RECENT || state.recent.iter().any(|r| !(r.is_finite() && *r >= 0.0)) {
            return bad("at most 1000 finite recent ratios expected");
        }
        // The agent, the trainer and the buffer count the same interactions.
        if state.agent.counters.interactions != state.interactions {
            return bad("the agent's interaction count differs from the trainer's");
        }
        let held = (state.interactions).min(state.buffer.capacity() as u64);
        if state.buffer.len() as u64 != held {
            return bad("the replay buffer holds a different number of transitions than the interactions so far leave");
        }
        let od = state.config.env.features.observation_dim();
        if state.buffer.observation_dim() != od || state.buffer.action_dim() != 3 {
            return bad("the replay buffer's widths do not match the features");
        }
        let mut agent = Emtd3::new(state.config.agent.clone(), od, 3, 0)?;
        agent.restore(state.agent)?;
        // The environments restart the episode each was about to begin.
        let episodes = state.episodes.iter().map(|k| k.saturating_sub(1)).collect();
        let counts = (state.interactions, state.finished);
        Self::assemble(state.config, state.seed, agent, state.buffer, episodes, counts, state.recent)
    }

    /// A snapshot; only between episodes (after a whole number of `runs_per_episode` rounds,
    /// which is every round for one-run episodes).
    pub fn checkpoint(&self) -> Result<FamilyTrainerState> {
        let round = (self.cfg.envs * self.cfg.env.runs_per_episode) as u64;
        if !self.interactions.is_multiple_of(round) {
            return Err(Emtd3Error::BadCheckpoint("a checkpoint is taken between episodes only".into()));
        }
        self.usable()?;
        Ok(FamilyTrainerState {
            version: FamilyTrainerState::VERSION,
            config: self.cfg.clone(),
            seed: self.seed,
            agent: self.agent.checkpoint(),
            buffer: self.buffer.clone(),
            episodes: self.episodes.clone(),
            interactions: self.interactions,
            finished: self.finished,
            recent: self.recent.clone(),
        })
    }

    /// Interactions so far.
    pub fn interactions(&self) -> u64 {
        self.interactions
    }

    /// The configuration.
    pub fn config(&self) -> &FamilyTrainingConfig {
        &self.cfg
    }

    fn usable(&self) -> Result<()> {
        if self.broken {
            return Err(Emtd3Error::BadCheckpoint(
                "an error interrupted a round: resume from the last checkpoint instead".into(),
            ));
        }
        Ok(())
    }

    /// Runs `interactions` more (rounded up to whole rounds, at most to the configured total),
    /// calling `progress` after each round. After an error the trainer refuses to go on (its
    /// random streams have moved past transitions it did not store): resume from a checkpoint.
    pub fn run(&mut self, interactions: u64, progress: impl FnMut(&FamilyProgress)) -> Result<()> {
        self.usable()?;
        let result = self.rounds(interactions, progress);
        self.broken = result.is_err();
        result
    }

    fn rounds(&mut self, interactions: u64, mut progress: impl FnMut(&FamilyProgress)) -> Result<()> {
        let end = self.interactions.saturating_add(interactions).min(self.cfg.interactions);
        let space = self.envs[0].action_space().clone();
        let n = self.cfg.envs;
        let mut units = vec![[0.0; 3]; n];
        let mut actions = vec![[0.0; 3]; n];
        while self.interactions < end {
            // 1. The agent acts for every environment, in order (its random stream advances in
            //    that order, whatever the threads do next).
            for e in 0..n {
                self.agent.act(&self.obs[e], ActMode::Explore, &mut units[e])?;
                space.from_unit(&units[e], &mut actions[e])?;
                space.clamp(&mut actions[e])?;
            }
            // 2. The environments step in parallel; an environment whose episode ended resets to
            //    its next plant.
            let (seed, episodes) = (self.seed, &self.episodes);
            let stepped = self
                .envs
                .par_iter_mut()
                .zip(&actions)
                .enumerate()
                .map(|(e, (env, a))| -> rl_core::Result<(rl_core::Step<FamilyInfo>, Option<Vec<f64>>)> {
                    let step = env.step(a)?;
                    let next = if step.done() { Some(env.reset(episode_seed(seed, e, episodes[e]))?) } else { None };
                    Ok((step, next))
                })
                .collect::<rl_core::Result<Vec<_>>>()?;
            // 3. The transitions, stored in environment order.
            for (e, (step, next)) in stepped.into_iter().enumerate() {
                let transition = Transition {
                    observation: &self.obs[e],
                    action: &units[e],
                    reward: step.reward,
                    next_observation: &step.observation,
                    terminated: step.terminated,
                };
                self.buffer.push(transition)?;
                self.agent.observe(&transition)?;
                self.interactions += 1;
                match next {
                    Some(obs) => {
                        self.obs[e] = obs;
                        self.episodes[e] += 1;
                        self.finished += 1;
                        if self.recent.len() >= RECENT {
                            self.recent.remove(0);
                        }
                        self.recent.push(step.info.best_ratio);
                    }
                    None => self.obs[e] = step.observation,
                }
            }
            // 4. One update per interaction of the round.
            if self.buffer.len() >= self.cfg.agent.batch_size {
                for _ in 0..n {
                    self.agent.update(&self.buffer)?;
                }
            }
            let mut sorted = self.recent.clone();
            sorted.sort_by(f64::total_cmp);
            progress(&FamilyProgress {
                interactions: self.interactions,
                total: self.cfg.interactions,
                episodes: self.finished,
                recent_median_ratio: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
            });
        }
        Ok(())
    }

    /// The deterministic policy as it stands, ready to ship: `μ_φ2` (its Polyak average with
    /// [`DeterministicPolicy::Averaged`]) after the warm-up, the mean of `π_φ1` before it and for
    /// SAC (which has no deterministic actor).
    pub fn policy(&self) -> Result<PretrainedPolicy> {
        let state = self.agent.checkpoint();
        let warmup = self.cfg.agent.algorithm.warmup();
        let stochastic = warmup > 0 && self.interactions <= warmup;
        let network = if stochastic {
            mean_of(&state.stochastic_actor.network)?
        } else {
            let actor = state.deterministic_actor;
            match (self.cfg.agent.deterministic_policy, actor.target) {
                (DeterministicPolicy::Averaged, Some(t)) => t,
                _ => actor.network,
            }
        };
        PretrainedPolicy::new(
            self.cfg.env,
            network,
            TrainingRecord {
                algorithm: self.cfg.agent.algorithm.name().to_string(),
                seed: self.seed,
                interactions: self.interactions,
                envs: self.cfg.envs,
            },
        )
    }
}

/// The network of `π_φ1`'s means: its hidden layers and the first `dim A` rows of its output layer.
fn mean_of(pi: &MlpState) -> Result<MlpState> {
    let pi = Mlp::from_state(pi.clone())?;
    let mut sizes = pi.sizes().to_vec();
    let last = sizes.len() - 1;
    sizes[last] /= 2;
    let (hidden, _) = pi.activations();
    let mut mu = MlpConfig::new(&sizes).hidden(hidden).output(Activation::Identity).build(0)?;
    for l in 0..pi.num_layers() {
        let bad = || Emtd3Error::BadCheckpoint("the stochastic actor's layers".into());
        let ((w, b), (w_mu, b_mu)) = (pi.layer_params(l).ok_or_else(bad)?, mu.layer_params_mut(l).ok_or_else(bad)?);
        w_mu.copy_from_slice(&w[..w_mu.len()]);
        b_mu.copy_from_slice(&b[..b_mu.len()]);
    }
    Ok(mu.state())
}
