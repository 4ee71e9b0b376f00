//! The one call a control engineer makes.

use pid_plant::{ClosedLoop, GainBox, Gains, Plant};
use rl_core::{Env, Progress, TrainConfig, UniformReplay, train};
use serde::{Deserialize, Serialize};

use crate::agent::Emtd3;
use crate::config::{Algorithm, Emtd3Config};
use crate::env::{PidEnvConfig, PidTuningEnv};
use crate::error::{Emtd3Error, Result};

/// Everything [`tune`] needs besides the loop, the box and the seed.
///
/// ```
/// let c = emtd3::TuneConfig::table_ii_case_i();
/// assert_eq!((c.interactions, c.eval_every), (1000, 10));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneConfig {
    /// The agent's hyperparameters (and which algorithm).
    pub agent: Emtd3Config,
    /// The environment's settings.
    pub env: PidEnvConfig,
    /// Closed-loop runs (interactions) to learn from.
    pub interactions: u64,
    /// Evaluate the deterministic policy after every `eval_every` interactions (0: never).
    pub eval_every: u64,
}

impl TuneConfig {
    /// Table II as printed, Case I ([`Emtd3Config::table_ii_case_i`]), 1000 interactions.
    pub fn table_ii_case_i() -> Self {
        Self { agent: Emtd3Config::table_ii_case_i(), env: PidEnvConfig::default(), interactions: 1000, eval_every: 10 }
    }
    /// Table II as printed, Case II, 1000 interactions.
    pub fn table_ii_case_ii() -> Self {
        Self { agent: Emtd3Config::table_ii_case_ii(), ..Self::table_ii_case_i() }
    }
    /// The settings tuned on the paper's loop ([`Emtd3Config::tuned_for_paper_loop`],
    /// [`PidEnvConfig::tuned_for_paper_loop`]), 1000 interactions.
    pub fn tuned_for_paper_loop() -> Self {
        Self {
            agent: Emtd3Config::tuned_for_paper_loop(),
            env: PidEnvConfig::tuned_for_paper_loop(),
            interactions: 1000,
            eval_every: 10,
        }
    }

    /// The same settings with another algorithm.
    pub fn with_algorithm(mut self, algorithm: Algorithm) -> Self {
        self.agent.algorithm = algorithm;
        self
    }
}

/// What [`tune`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneResult {
    /// The algorithm that ran.
    pub algorithm: Algorithm,
    /// The seed.
    pub seed: u64,
    /// The learned policy's deterministic gains at the end (in the box, τI floored).
    pub gains: Gains,
    /// Their ISE.
    pub ise: f64,
    /// `(interactions, ISE of the deterministic policy)` at every evaluation.
    pub learning_curve: Vec<(u64, f64)>,
    /// Executed (explored) gains of every interaction, in order.
    pub explored: Vec<Gains>,
    /// Their ISE (`+∞` where a run diverged).
    pub explored_ise: Vec<f64>,
}

impl TuneResult {
    /// The best executed gains and their ISE.
    pub fn best_explored(&self) -> Option<(Gains, f64)> {
        self.explored.iter().zip(&self.explored_ise).min_by(|a, b| a.1.total_cmp(b.1)).map(|(g, &i)| (*g, i))
    }
}

/// Tunes the PID of `plant_loop` (any [`Plant`]) within `gain_box` with the configured algorithm.
///
/// The loop is cloned into a training and an evaluation environment; every closed-loop run is a
/// simulation of that clone. Errors come back as the [`Emtd3Error`] variant that caused them
/// (a divergence is [`Emtd3Error::Diverged`], an invalid loop [`Emtd3Error::Plant`]).
///
/// ```
/// use emtd3::{tune, TuneConfig};
/// use pid_plant::paper;
/// let cfg = TuneConfig { interactions: 120, ..TuneConfig::table_ii_case_i() };
/// let r = tune(&paper::closed_loop()?, &paper::case_i_box(), &cfg, 0)?;
/// assert_eq!(r.explored.len(), 120);
/// assert!(r.gains.kp() <= 15.0 && r.gains.ti() >= 0.01);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
pub fn tune<P: Plant + Clone>(
    plant_loop: &ClosedLoop<P>,
    gain_box: &GainBox,
    config: &TuneConfig,
    seed: u64,
) -> Result<TuneResult> {
    tune_with_progress(plant_loop, gain_box, config, seed, |_| {})
}

/// [`tune`] with a progress callback after every interaction.
pub fn tune_with_progress<P: Plant + Clone>(
    plant_loop: &ClosedLoop<P>,
    gain_box: &GainBox,
    config: &TuneConfig,
    seed: u64,
    progress: impl FnMut(&Progress),
) -> Result<TuneResult> {
    if config.interactions == 0 {
        return Err(Emtd3Error::InvalidConfig { what: "interactions", value: 0.0, expected: ">= 1" });
    }
    config.agent.validate_for(config.interactions)?;
    // The agent updates from its first interaction on, drawing with replacement: a minibatch
    // larger than the whole run draws the same few transitions over and over.
    if config.agent.batch_size as u64 > config.interactions {
        return Err(Emtd3Error::InvalidConfig {
            what: "batch_size",
            value: config.agent.batch_size as f64,
            expected: "at most the run's interactions (a larger minibatch repeats the same transitions)",
        });
    }
    let mut env = PidTuningEnv::new(plant_loop.clone(), *gain_box, config.env)?;
    let mut eval_env =
        PidTuningEnv::new(plant_loop.clone(), *gain_box, PidEnvConfig { runs_per_episode: 1, ..config.env })?;
    let (od, ad) = (env.observation_dim(), env.action_space().dim());
    let mut agent = Emtd3::new(config.agent.clone(), od, ad, seed)?;
    let mut buffer = UniformReplay::new(config.agent.buffer_size, od, ad)?;
    let train_cfg = TrainConfig {
        interactions: config.interactions,
        learning_starts: 0,
        train_freq: 1,
        gradient_steps: 1,
        eval_every: config.eval_every,
        eval_episodes: 1,
        eval_max_steps: 1,
        seed: seed ^ 0xD1B5_4A32_D192_ED03,
    };
    let report = train(&mut env, Some(&mut eval_env), &mut agent, &mut buffer, &train_cfg, progress)?;
    // The final deterministic action, from the same (reset) state the evaluations use.
    let obs = eval_env.reset(0)?;
    let mut unit = vec![0.0; ad];
    agent.deterministic_action(&obs, &mut unit)?;
    let mut gains = vec![0.0; ad];
    env.action_space().from_unit(&unit, &mut gains)?;
    env.action_space().clamp(&mut gains)?;
    let info = eval_env.evaluate([gains[0], gains[1], gains[2]])?;
    Ok(TuneResult {
        algorithm: config.agent.algorithm,
        seed,
        gains: info.gains,
        ise: info.ise,
        learning_curve: report.evaluations.iter().map(|e| (e.interaction, e.info.ise)).collect(),
        explored: report.infos.iter().map(|i| i.gains).collect(),
        explored_ise: report.infos.iter().map(|i| i.ise).collect(),
    })
}
