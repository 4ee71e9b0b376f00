//! Hyperparameters, with the paper's Table II as presets.

use rl_core::Schedule;
use serde::{Deserialize, Serialize};

use crate::error::{Emtd3Error, Result};

/// Which algorithm the one agent runs, with the settings that belong to it alone.
///
/// ```
/// use emtd3::{Algorithm, HandOff};
/// assert_eq!(Algorithm::Td3.name(), "td3");
/// let emtd3 = Algorithm::Emtd3 { warmup: 70, handoff: HandOff::Fresh };
/// assert_eq!((emtd3.warmup(), Algorithm::Td3.warmup(), Algorithm::Sac.warmup()), (70, 0, u64::MAX));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Algorithm {
    /// The paper: the entropy-regularised stochastic actor `π_φ1` for the first `warmup`
    /// interactions (Table I's warm-up period `W`), then TD3's deterministic actor `μ_φ2`.
    Emtd3 {
        /// The warm-up period `W`, in interactions.
        warmup: u64,
        /// What `μ_φ2` knows when it takes over.
        handoff: HandOff,
    },
    /// The paper's baseline: TD3 from the first interaction, Gaussian exploration noise, no entropy phase.
    Td3,
    /// Soft actor-critic: the entropy phase for the whole run.
    Sac,
}

impl Algorithm {
    /// `"emtd3"`, `"td3"` or `"sac"`.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Emtd3 { .. } => "emtd3",
            Algorithm::Td3 => "td3",
            Algorithm::Sac => "sac",
        }
    }

    /// The interactions acted by the stochastic actor: `W` for EMTD3, 0 for TD3, unbounded for SAC.
    pub fn warmup(self) -> u64 {
        match self {
            Algorithm::Emtd3 { warmup, .. } => warmup,
            Algorithm::Td3 => 0,
            Algorithm::Sac => u64::MAX,
        }
    }

    /// The hand-off in force (`Fresh` for TD3 and SAC, which have none).
    pub fn handoff(self) -> HandOff {
        match self {
            Algorithm::Emtd3 { handoff, .. } => handoff,
            _ => HandOff::Fresh,
        }
    }
}

/// The largest learning rate (actor, critic, temperature) a configuration accepts.
pub const MAX_LEARNING_RATE: f64 = 1.0;

/// The largest minibatch `|B|` a configuration accepts (2¹⁶): an update holds a few `|B| ×`
/// width matrices, so a larger batch could exhaust memory (or overflow a size) before training.
pub const MAX_BATCH_SIZE: usize = 1 << 16;

/// The deterministic actor's pre-activation penalty `λ/|B| Σ_i max(|z_i| − z₀, 0)²`, where
/// `μ_φ2(s) = tanh z(s)` (rlkit's `policy_pre_activation_weight`, with a dead zone).
///
/// It keeps a saturated actor from sticking at a box edge where `tanh' ≈ 0` hides the critic's
/// gradient; the dead zone leaves actions with `|a| ≤ tanh z₀` unbiased. Not in the paper.
///
/// ```
/// use emtd3::{Emtd3Config, Emtd3Error, PreActivationPenalty};
/// let c = Emtd3Config::tuned_for_paper_loop();
/// assert_eq!(c.pre_activation_penalty, Some(PreActivationPenalty { weight: 3.0, threshold: 1.0 }));
/// let bad = Emtd3Config { pre_activation_penalty: Some(PreActivationPenalty { weight: -1.0, threshold: 0.0 }), ..c };
/// assert!(matches!(bad.validate(), Err(Emtd3Error::InvalidConfig { .. })));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreActivationPenalty {
    /// `λ ≥ 0`.
    pub weight: f64,
    /// `z₀ ≥ 0` (0: a plain L2 on `z`).
    pub threshold: f64,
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
/// `docs/ALGORITHM.md` maps every field to the paper's symbol and Table II's entries (and says
/// how the ambiguous ones were read); the presets are [`Emtd3Config::table_ii_case_i`],
/// [`Emtd3Config::table_ii_case_ii`] (Table II as printed) and
/// [`Emtd3Config::tuned_for_paper_loop`] (what reaches the paper's targets here).
///
/// ```
/// use emtd3::{Algorithm, Emtd3Config};
/// let c = Emtd3Config::table_ii_case_i();
/// assert_eq!((c.algorithm.warmup(), c.batch_size, c.tau), (70, 40, 0.006));
/// assert!((c.exploration_noise.value(0) - 0.05f64.sqrt()).abs() < 1e-15);
/// assert!(c.validate().is_ok());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Emtd3Config {
    /// Which algorithm, with its own settings (EMTD3's warm-up and hand-off).
    pub algorithm: Algorithm,
    /// Adam learning rate of both actors (`α`), over time-steps (a constant in the paper).
    pub actor_lr: Schedule,
    /// Adam learning rate of both critics.
    pub critic_lr: f64,
    /// Minibatch size `|B|`, `1 ..= MAX_BATCH_SIZE`.
    pub batch_size: usize,
    /// Replay capacity.
    pub buffer_size: usize,
    /// Discount `γ`.
    pub gamma: f64,
    /// Polyak coefficient `τ ∈ (0, 1]` (Table II's `ρ`).
    pub tau: f64,
    /// Delayed policy update period `d` (TD3 phase).
    pub policy_delay: u64,
    /// Std of the target-policy smoothing noise.
    pub target_policy_noise: f64,
    /// Clip of the target-policy smoothing noise.
    pub target_noise_clip: f64,
    /// Entropy temperature `β` (stochastic phase).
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
    /// The deterministic actor's pre-activation penalty (`None` in the paper).
    pub pre_activation_penalty: Option<PreActivationPenalty>,
    /// Which network answers [`rl_core::ActMode::Deterministic`] after the warm-up.
    pub deterministic_policy: DeterministicPolicy,
}

/// The range [`Emtd3Config::log_std_bounds`] must lie in: `exp` of either end is far inside
/// `f64`, and beyond it a std explores nothing more (below) or only saturates the `tanh` (above).
pub const LOG_STD_RANGE: (f64, f64) = (-50.0, 10.0);

impl Emtd3Config {
    /// Table II as printed, Case I.
    pub fn table_ii_case_i() -> Self {
        Self {
            algorithm: Algorithm::Emtd3 { warmup: 70, handoff: HandOff::Fresh },
            actor_lr: Schedule::Constant(0.02),
            critic_lr: 0.0005,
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
            pre_activation_penalty: None,
            deterministic_policy: DeterministicPolicy::Online,
        }
    }

    /// Table II as printed, Case II.
    pub fn table_ii_case_ii() -> Self {
        Self {
            algorithm: Algorithm::Emtd3 { warmup: 100, handoff: HandOff::Fresh },
            critic_lr: 0.008,
            temperature: Temperature::Scheduled(Schedule::InverseLinear { start: 2.0, increment: 0.0001 }),
            exploration_noise: Schedule::Exponential { start: 0.08f64.sqrt(), decay: 0.0045, floor: 0.0 },
            ..Self::table_ii_case_i()
        }
    }

    /// The settings this workspace tuned **on the paper's loop** (both cases): Table II's values
    /// do not reach the reproduction targets (their deterministic actor saturates at a box
    /// corner). Changes from [`Emtd3Config::table_ii_case_i`]: actor lr 0.01, critic lr 0.01,
    /// `γ = 0`, the pre-activation penalty `λ = 3, z₀ = 1`, tanh critics. `docs/ALGORITHM.md` has
    /// the reason and the sweep behind each. Use it with [`crate::PidEnvConfig::tuned_for_paper_loop`]
    /// (log-ISE reward, one run per episode); on other loops it is a starting point, not a promise.
    pub fn tuned_for_paper_loop() -> Self {
        Self {
            actor_lr: Schedule::Constant(0.01),
            critic_lr: 0.01,
            gamma: 0.0,
            pre_activation_penalty: Some(PreActivationPenalty { weight: 3.0, threshold: 1.0 }),
            critic_activation: nn_lite::Activation::Tanh,
            ..Self::table_ii_case_i()
        }
    }

    /// The same hyperparameters running another algorithm.
    pub fn with_algorithm(mut self, algorithm: Algorithm) -> Self {
        self.algorithm = algorithm;
        self
    }

    /// Checks every value's domain ([`Emtd3Error::InvalidConfig`] naming the field): learning
    /// rates in `(0, MAX_LEARNING_RATE]` (a schedule's at its start and its end), `batch_size`
    /// in `1 ..= MAX_BATCH_SIZE`, a temperature and an exploration noise `≥ 0` at the start and
    /// the end of their schedules, and the rest as each field says.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value: f64, expected| Err(Emtd3Error::InvalidConfig { what, value, expected });
        let pos = |v: f64| v.is_finite() && v > 0.0;
        // Adam moves each parameter by about lr per step: above 1 a network trains to noise.
        let lr_ok = |v: f64| pos(v) && v <= MAX_LEARNING_RATE;
        if !lr_ok(self.actor_lr.value(0)) {
            return bad("actor_lr", self.actor_lr.value(0), "in (0, 1] at the start");
        }
        self.actor_lr.validate()?;
        if !lr_ok(self.actor_lr.value(u64::MAX)) {
            return bad("actor_lr", self.actor_lr.value(u64::MAX), "in (0, 1] at the end of its schedule");
        }
        if !lr_ok(self.critic_lr) {
            return bad("critic_lr", self.critic_lr, "in (0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", 0.0, ">= 1");
        }
        if self.batch_size > MAX_BATCH_SIZE {
            return bad("batch_size", self.batch_size as f64, "at most MAX_BATCH_SIZE (65536)");
        }
        if self.buffer_size < self.batch_size {
            return bad(
                "buffer_size",
                self.buffer_size as f64,
                "at least batch_size: a minibatch smaller than the buffer can hold is drawn over and over from the same \
                 transitions",
            );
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
                // Every schedule is monotone: its start and its end bound it.
                if s.value(u64::MAX) < 0.0 {
                    return bad("temperature", s.value(u64::MAX), ">= 0 at the end of its schedule");
                }
            }
            Temperature::Auto { initial, target_entropy, lr } => {
                if !pos(initial) {
                    return bad("temperature initial", initial, "finite and > 0");
                }
                if !lr_ok(lr) {
                    return bad("temperature lr", lr, "in (0, 1]");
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
        if self.exploration_noise.value(u64::MAX) < 0.0 {
            return bad("exploration_noise", self.exploration_noise.value(u64::MAX), ">= 0 at the end of its schedule");
        }
        if self.hidden.is_empty() {
            return bad(
                "hidden layers",
                0.0,
                "at least one: a critic linear in the state and the action has no maximum inside the box, so the \
                 actor runs to its edges",
            );
        }
        if let Some(&w) = self.hidden.iter().find(|&&w| w == 0) {
            return bad("hidden width", w as f64, ">= 1");
        }
        if let Some(p) = self.pre_activation_penalty {
            if !(p.weight.is_finite() && p.weight >= 0.0) {
                return bad("pre_activation_penalty weight", p.weight, "finite and >= 0");
            }
            if !(p.threshold.is_finite() && p.threshold >= 0.0) {
                return bad("pre_activation_penalty threshold", p.threshold, "finite and >= 0");
            }
        }
        let (lo, hi) = self.log_std_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad("log_std_bounds", lo, "finite lo < hi");
        }
        if lo < LOG_STD_RANGE.0 {
            return bad("log_std_bounds low", lo, "at least −50: a std below e^−50 is no exploration at all");
        }
        if hi > LOG_STD_RANGE.1 {
            return bad(
                "log_std_bounds high",
                hi,
                "at most 10: a std above e^10 in pre-tanh units only pins every action to the box's edges",
            );
        }
        if let Algorithm::Emtd3 { warmup: 0, .. } = self.algorithm {
            return bad("warmup", 0.0, ">= 1 (EMTD3 without a warm-up is TD3: use Algorithm::Td3)");
        }
        Ok(())
    }

    /// Additionally checks the run's length: EMTD3's warm-up must end within it.
    pub fn validate_for(&self, interactions: u64) -> Result<()> {
        self.validate()?;
        if let Algorithm::Emtd3 { warmup, .. } = self.algorithm
            && warmup >= interactions
        {
            return Err(Emtd3Error::InvalidConfig {
                what: "warmup",
                value: warmup as f64,
                expected: "shorter than the run (otherwise it is SAC: use Algorithm::Sac)",
            });
        }
        Ok(())
    }
}
