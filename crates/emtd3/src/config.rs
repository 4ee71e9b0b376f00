//! Hyperparameters, with the paper's Table II as presets.

use rl_core::Schedule;
use serde::{Deserialize, Serialize};

use crate::error::{Emtd3Error, Result};

/// Which algorithm the one agent runs.
///
/// ```
/// use emtd3::Algorithm;
/// assert_eq!(Algorithm::Td3.name(), "td3");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algorithm {
    /// The paper: the entropy-regularised stochastic actor for `warmup_steps` interactions, then TD3.
    Emtd3,
    /// The paper's baseline: TD3 from the first interaction, Gaussian exploration noise, no entropy phase.
    Td3,
    /// Soft actor-critic: the entropy phase for the whole run.
    Sac,
}

impl Algorithm {
    /// `"emtd3"`, `"td3"` or `"sac"`.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Emtd3 => "emtd3",
            Algorithm::Td3 => "td3",
            Algorithm::Sac => "sac",
        }
    }
}

/// The entropy temperature `β`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Temperature {
    /// A schedule over interactions (Table II: `InverseLinear { start: 2, increment }`).
    Scheduled(Schedule),
    /// SAC's automatic tuning of `log β` toward a target entropy (default `−dim A`).
    Auto {
        /// Initial `β`.
        initial: f64,
        /// Target entropy; `None` for `−dim A`.
        target_entropy: Option<f64>,
        /// Learning rate of `log β`.
        lr: f64,
    },
}

/// What the deterministic actor `μ_φ2` knows at the hand-off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum HandOff {
    /// Table I: `μ_φ2` is trained only after the warm-up, from its initialisation.
    Fresh,
    /// `μ_φ2` (and its target) also follow the critics during the warm-up, with the delayed
    /// TD3 actor step, without acting; at the hand-off it already points where the critics do.
    TrainDuringWarmup,
    /// At the hand-off `μ_φ2` (and `μ_φ2'`) inherit the stochastic actor's mean: the hidden layers
    /// and the mean rows of the output layer are copied, so `μ_φ2(s) = tanh(mean π_φ1(s))`
    /// exactly — the deterministic phase starts where the warm-up's policy already was.
    InheritMean,
}

/// Which network answers for the deterministic policy after the warm-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeterministicPolicy {
    /// The online actor `μ_φ2` (TD3).
    Online,
    /// Its Polyak average `μ_φ2'` (the target actor): iterate averaging, which removes the
    /// last steps' jitter from the answer; exploration still follows `μ_φ2`.
    Averaged,
}

/// EMTD3's hyperparameters, named as in Stable-Baselines3.
///
/// | ours | paper (Table II) | Case I | Case II | notes |
/// |---|---|---|---|---|
/// | `actor_lr` | learning rate α for actors | 0.02 | 0.02 | both actors, Adam |
/// | `critic_lr` | learning rate β for critics | 0.0005 | 0.008 | both critics, Adam |
/// | `warmup_steps` | warm-up period | 70 | 100 | interactions with the stochastic actor |
/// | `batch_size` | batch size `B` | 40 | 40 | |
/// | — | episode length `T` | 200 | 200 | read as the closed-loop length `K` (DESIGN §2); see [`crate::PidEnvConfig`] |
/// | — | state dimension `n_s` | 30 | 30 | [`crate::PidTuningEnv`]'s observation |
/// | `gamma` | discount `γ` | 0.99 | 0.99 | |
/// | `tau` | Polyak coefficient `ρ` | 0.006 | 0.006 | `θ' ← (1 − τ)θ' + τθ`: the table's 0.006 can only be the *new* weight |
/// | `temperature` | initial temperature `β` | 2 | 2 | |
/// | `temperature` | "1/β incremental factor" | 0.005 | 0.0001 | read as `1/β_t = 1/β₀ + 0.005 t` ([`Schedule::InverseLinear`]) |
/// | `exploration_noise` | initial noise variance `σ²` | 0.05 | 0.08 | std `√σ²` in `[-1, 1]` action units |
/// | `exploration_noise` | noise decay factor | 0.005 | 0.0045 | `σ_t = σ₀ (1 − 0.005)^{t − W}` after the warm-up |
/// | `policy_delay` | update period `d` | — | — | 2 (TD3's default) |
/// | `target_policy_noise`, `target_noise_clip` | `σ`, `c` of §II-C | — | — | 0.2, 0.5 (TD3's defaults) |
/// | `hidden` | — | — | — | `[64, 64]` ReLU for the actors and critics |
///
/// ```
/// use emtd3::Emtd3Config;
/// let c = Emtd3Config::case_i();
/// assert_eq!((c.warmup_steps, c.batch_size, c.tau), (70, 40, 0.006));
/// assert!((c.exploration_noise.value(0) - 0.05f64.sqrt()).abs() < 1e-15);
/// assert!(c.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Emtd3Config {
    /// Which algorithm.
    pub algorithm: Algorithm,
    /// Adam learning rate of both actors (`α`).
    pub actor_lr: f64,
    /// Adam learning rate of both critics.
    pub critic_lr: f64,
    /// Interactions acted by the stochastic actor (EMTD3 only; TD3 uses 0, SAC the whole run).
    pub warmup_steps: u64,
    /// Minibatch size `|B|`.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// Discount `γ`.
    pub gamma: f64,
    /// Polyak coefficient `τ ∈ (0, 1]`.
    pub tau: f64,
    /// Delayed policy update period `d` (TD3 phase).
    pub policy_delay: u64,
    /// Std of the target-policy smoothing noise.
    pub target_policy_noise: f64,
    /// Clip of the target-policy smoothing noise.
    pub target_noise_clip: f64,
    /// Entropy temperature `β`.
    pub temperature: Temperature,
    /// Std of the Gaussian exploration noise, over interactions after the warm-up.
    pub exploration_noise: Schedule,
    /// Hidden widths of all networks.
    pub hidden: Vec<usize>,
    /// Hidden activation of the critics (ReLU by default).
    pub critic_activation: nn_lite::Activation,
    /// Hidden activation of both actors (ReLU by default).
    pub actor_activation: nn_lite::Activation,
    /// `log σ` bounds of the stochastic actor (SB3: `[−20, 2]`).
    pub log_std_bounds: (f64, f64),
    /// What `μ_φ2` knows at the hand-off.
    pub handoff: HandOff,
    /// `λ` of the deterministic actor's pre-activation penalty `λ/|B| Σ ‖z‖²`, `μ_φ2 = tanh z`
    /// (rlkit's `policy_pre_activation_weight`). 0 in the paper; it keeps a saturated actor
    /// from sticking at a box edge where `tanh' ≈ 0` hides the critic's gradient.
    pub pre_activation_penalty: f64,
    /// `z₀` of the penalty `λ Σ max(|z| − z₀, 0)²`: 0 is a plain L2 on `z`; a positive value
    /// leaves `|z| ≤ z₀` (actions with `|a| ≤ tanh z₀`) unpenalised.
    pub pre_activation_threshold: f64,
    /// A schedule of both actors' learning rate over time-steps (`None`: constant `actor_lr`),
    /// e.g. a linear decay so that the deterministic actor settles instead of jittering.
    pub actor_lr_schedule: Option<Schedule>,
    /// Which network answers [`rl_core::ActMode::Deterministic`] after the warm-up.
    pub deterministic_policy: DeterministicPolicy,
}

impl Emtd3Config {
    /// Table II, Case I.
    pub fn case_i() -> Self {
        Self {
            algorithm: Algorithm::Emtd3,
            actor_lr: 0.02,
            critic_lr: 0.0005,
            warmup_steps: 70,
            batch_size: 40,
            buffer_size: 100_000,
            gamma: 0.99,
            tau: 0.006,
            policy_delay: 2,
            target_policy_noise: 0.2,
            target_noise_clip: 0.5,
            temperature: Temperature::Scheduled(Schedule::InverseLinear { start: 2.0, increment: 0.005 }),
            exploration_noise: Schedule::Exponential { start: 0.05f64.sqrt(), decay: 0.005, floor: 0.0 },
            hidden: vec![64, 64],
            critic_activation: nn_lite::Activation::Relu,
            actor_activation: nn_lite::Activation::Relu,
            log_std_bounds: (-20.0, 2.0),
            handoff: HandOff::Fresh,
            pre_activation_penalty: 0.0,
            pre_activation_threshold: 0.0,
            actor_lr_schedule: None,
            deterministic_policy: DeterministicPolicy::Online,
        }
    }

    /// Table II, Case II.
    pub fn case_ii() -> Self {
        Self {
            critic_lr: 0.008,
            warmup_steps: 100,
            temperature: Temperature::Scheduled(Schedule::InverseLinear { start: 2.0, increment: 0.0001 }),
            exploration_noise: Schedule::Exponential { start: 0.08f64.sqrt(), decay: 0.0045, floor: 0.0 },
            ..Self::case_i()
        }
    }

    /// This workspace's tuned settings for the paper's loop (both cases): Table II's values did
    /// not reach the reproduction targets (their deterministic actor saturates at a box corner;
    /// `docs/REPRODUCTION.md` has the numbers). Changes from [`Emtd3Config::case_i`]:
    ///
    /// | setting | Table II | tuned | why |
    /// |---|---|---|---|
    /// | `actor_lr` | 0.02 | 0.01 | with the penalty below, fast but not saturating |
    /// | `critic_lr` | 0.0005 | 0.01 | the critic must resolve 1 % differences of ISE within the run |
    /// | `gamma` | 0.99 | 0 | one interaction's reward does not depend on the state it leaves: bootstrapping only adds noise |
    /// | `pre_activation_penalty`, `threshold` | — | 3, 1 | keeps `μ_φ2` off the box edges, unbiased for `|a| ≤ tanh 1` |
    /// | `critic_activation` | — (ReLU here) | tanh | at `critic_lr = 0.01`, 90 % of a ReLU critic's gradient entries are exactly 0 (dead units) |
    ///
    /// Use it with [`crate::PidEnvConfig::tuned`] (log-ISE reward, one run per episode).
    pub fn tuned() -> Self {
        Self {
            actor_lr: 0.01,
            critic_lr: 0.01,
            gamma: 0.0,
            pre_activation_penalty: 3.0,
            pre_activation_threshold: 1.0,
            critic_activation: nn_lite::Activation::Tanh,
            ..Self::case_i()
        }
    }

    /// The same hyperparameters running another algorithm.
    pub fn with_algorithm(mut self, algorithm: Algorithm) -> Self {
        self.algorithm = algorithm;
        self
    }

    /// The warm-up in force: `warmup_steps` for EMTD3, 0 for TD3, unbounded for SAC.
    pub fn effective_warmup(&self) -> u64 {
        match self.algorithm {
            Algorithm::Emtd3 => self.warmup_steps,
            Algorithm::Td3 => 0,
            Algorithm::Sac => u64::MAX,
        }
    }

    /// Checks every value's domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value: f64, expected| Err(Emtd3Error::InvalidConfig { what, value, expected });
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.actor_lr) {
            return bad("actor_lr", self.actor_lr, "finite and > 0");
        }
        if !pos(self.critic_lr) {
            return bad("critic_lr", self.critic_lr, "finite and > 0");
        }
        if self.batch_size == 0 {
            return bad("batch_size", 0.0, ">= 1");
        }
        if self.buffer_size == 0 {
            return bad("buffer_size", 0.0, ">= 1");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", self.gamma, "in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", self.tau, "in (0, 1]");
        }
        if self.policy_delay == 0 {
            return bad("policy_delay", 0.0, ">= 1");
        }
        if !(self.target_policy_noise.is_finite() && self.target_policy_noise >= 0.0) {
            return bad("target_policy_noise", self.target_policy_noise, "finite and >= 0");
        }
        if !(self.target_noise_clip.is_finite() && self.target_noise_clip >= 0.0) {
            return bad("target_noise_clip", self.target_noise_clip, "finite and >= 0");
        }
        match self.temperature {
            Temperature::Scheduled(s) => {
                s.validate()?;
                if s.value(0) < 0.0 {
                    return bad("temperature", s.value(0), ">= 0");
                }
            }
            Temperature::Auto { initial, target_entropy, lr } => {
                if !pos(initial) {
                    return bad("temperature initial", initial, "finite and > 0");
                }
                if !pos(lr) {
                    return bad("temperature lr", lr, "finite and > 0");
                }
                if let Some(h) = target_entropy
                    && !h.is_finite()
                {
                    return bad("target_entropy", h, "finite");
                }
            }
        }
        self.exploration_noise.validate()?;
        if self.exploration_noise.value(0) < 0.0 {
            return bad("exploration_noise", self.exploration_noise.value(0), ">= 0");
        }
        if let Some(&w) = self.hidden.iter().find(|&&w| w == 0) {
            return bad("hidden width", w as f64, ">= 1");
        }
        if !(self.pre_activation_penalty.is_finite() && self.pre_activation_penalty >= 0.0) {
            return bad("pre_activation_penalty", self.pre_activation_penalty, "finite and >= 0");
        }
        if !(self.pre_activation_threshold.is_finite() && self.pre_activation_threshold >= 0.0) {
            return bad("pre_activation_threshold", self.pre_activation_threshold, "finite and >= 0");
        }
        if let Some(sch) = self.actor_lr_schedule {
            sch.validate()?;
        }
        let (lo, hi) = self.log_std_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad("log_std_bounds", lo, "finite lo < hi");
        }
        Ok(())
    }

    /// Additionally checks the run's length: EMTD3's warm-up must end within it.
    pub fn validate_for(&self, interactions: usize) -> Result<()> {
        self.validate()?;
        if self.algorithm == Algorithm::Emtd3 && self.warmup_steps >= interactions as u64 {
            return Err(Emtd3Error::InvalidConfig {
                what: "warmup_steps",
                value: self.warmup_steps as f64,
                expected: "shorter than the run (otherwise it is SAC: use Algorithm::Sac)",
            });
        }
        Ok(())
    }
}
