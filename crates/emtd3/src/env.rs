//! The PID-tuning environment of paper §III-B.

use pid_plant::{ClosedLoop, DiscretePlant, GainBox, Gains, Plant, Trajectory};
use rl_core::{BoxSpace, Env, RlError, Step};
use serde::{Deserialize, Serialize};

use crate::error::{Emtd3Error, Result};

/// How the ISE is scaled into a reward for the networks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RewardScale {
    /// `r = −ISE / ISE₀`, where `ISE₀` is the ISE of the same loop with no control (`u ≡ 0`):
    /// the do-nothing controller scores −1 and the paper's optimum about −0.07. Dimensionless,
    /// plant-independent, and known before any tuning.
    ZeroControl,
    /// `r = −ISE · scale`.
    Fixed(f64),
}

/// How the scaled ISE `x = ISE · scale` becomes a reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RewardShape {
    /// `r = −x`: the paper's eq. (15), scaled.
    Linear,
    /// `r = −ln x`: the same argmin; a 1 % change of ISE is a change of 0.01 in reward
    /// wherever it happens, so near-optimal gains stay distinguishable to a critic that also
    /// has to fit gains a hundred times worse.
    Log,
}

/// Settings of [`PidTuningEnv`] (`docs/ENVIRONMENT.md` describes the environment in full).
///
/// The τI floor is the gain box's ([`GainBox::ti_floor`]), so the environment and the optimum
/// search turn every point into the same controller.
///
/// ```
/// let c = emtd3::PidEnvConfig::default();
/// assert_eq!((c.stride, c.runs_per_episode), (20, 10));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidEnvConfig {
    /// The state keeps every `stride`-th sample of `y`, `u`, `y_sp` (the paper's `i`; 20 gives
    /// `n_s = 30` for `K = 200`).
    pub stride: usize,
    /// Closed-loop runs per RL episode; the episode's end is a truncation (bootstrapping goes on).
    /// Not in the paper; 10 by default.
    pub runs_per_episode: usize,
    /// ISE → reward scale.
    pub reward_scale: RewardScale,
    /// Scaled ISE → reward.
    pub reward_shape: RewardShape,
    /// The scaled ISE is capped here before shaping; a diverged run counts as the cap, so every
    /// reward is finite (with [`RewardScale::ZeroControl`]: 10 × the do-nothing ISE).
    pub max_scaled_ise: f64,
    /// Observations are clipped to `±obs_clip` after scaling.
    pub obs_clip: f64,
}

impl PidEnvConfig {
    /// The environment of [`crate::Emtd3Config::tuned_for_paper_loop`]: the log-ISE reward
    /// ([`RewardShape::Log`]) and one run per episode, so that every state the actor learns in
    /// is the state its final answer is read from.
    pub fn tuned_for_paper_loop() -> Self {
        Self { reward_shape: RewardShape::Log, runs_per_episode: 1, ..Self::default() }
    }
}

impl Default for PidEnvConfig {
    fn default() -> Self {
        Self {
            stride: 20,
            runs_per_episode: 10,
            reward_scale: RewardScale::ZeroControl,
            reward_shape: RewardShape::Linear,
            max_scaled_ise: 10.0,
            obs_clip: 10.0,
        }
    }
}

/// What a step reports beside the reward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidInfo {
    /// The unscaled ISE of the run (`+∞` if it diverged).
    pub ise: f64,
    /// The gains actually used (projected onto the box, τI floored).
    pub gains: Gains,
    /// The run diverged.
    pub diverged: bool,
}

/// One environment step = one whole closed-loop run with the action's gains (paper §III-B).
///
/// * action `a = [Kp, τI, τD]` inside the gain box;
/// * state: every `stride`-th sample of `y`, `u` and `y_sp` from the last run, `y` and `y_sp`
///   divided by `max(|y_sp|)`, `u` by `max(|u_min|, |u_max|)`, clipped to `±obs_clip`; after a
///   reset, the state of the loop with no control (`u ≡ 0`);
/// * reward `r = −x` or `−ln x` ([`RewardShape`]) of the scaled ISE `x = ISE · scale`
///   ([`RewardScale`]) capped at `max_scaled_ise` (a diverged run counts as the cap); the
///   unscaled ISE is in [`PidInfo`];
/// * an episode is `runs_per_episode` runs and ends in truncation, never termination.
///
/// ```
/// use emtd3::{PidEnvConfig, PidTuningEnv};
/// use pid_plant::paper;
/// use rl_core::Env;
/// let mut env = PidTuningEnv::new(paper::closed_loop()?, paper::case_i_box(), PidEnvConfig::default())?;
/// assert_eq!(env.observation_dim(), 30);
/// env.reset(0)?;
/// let step = env.step(&[2.8, 12.7, 5.3])?;
/// assert!((step.info.ise - 797.49).abs() < 0.01);
/// assert!(step.reward < 0.0 && step.reward > -0.1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct PidTuningEnv<P = DiscretePlant> {
    lp: ClosedLoop<P>,
    gain_box: GainBox,
    space: BoxSpace,
    config: PidEnvConfig,
    traj: Trajectory,
    scale: f64,
    y_scale: f64,
    u_scale: f64,
    samples: usize,
    reset_obs: Vec<f64>,
    runs: usize,
}

impl<P: Plant> PidTuningEnv<P> {
    /// An environment over `lp` (any [`Plant`]) with actions in `gain_box`.
    pub fn new(mut lp: ClosedLoop<P>, gain_box: GainBox, config: PidEnvConfig) -> Result<Self> {
        let bad = |what, value: f64, expected| Err(Emtd3Error::InvalidConfig { what, value, expected });
        if config.stride == 0 {
            return bad("stride", 0.0, ">= 1");
        }
        if config.runs_per_episode == 0 {
            return bad("runs_per_episode", 0.0, ">= 1");
        }
        if !(config.max_scaled_ise.is_finite() && config.max_scaled_ise > 0.0) {
            return bad("max_scaled_ise", config.max_scaled_ise, "finite and > 0");
        }
        if !(config.obs_clip.is_finite() && config.obs_clip > 0.0) {
            return bad("obs_clip", config.obs_clip, "finite and > 0");
        }
        let space = BoxSpace::new(gain_box.low().to_vec(), gain_box.high().to_vec())?;
        let mut traj = Trajectory::with_capacity(lp.horizon());
        let setpoint: Vec<f64> = (0..lp.horizon()).map(|n| lp.setpoint().value_at(n)).collect();
        // The loop without control: Kp = 0 makes u ≡ 0 (clamped into the actuator's range). An
        // open-loop unstable plant pushed by a disturbance runs away without control; it is then
        // measured against the setpoint's own energy Σ y_sp², the ISE of y ≡ 0.
        let ise0 = match lp.simulate(Gains::new(0.0, 1.0, 0.0)?, &mut traj) {
            Ok(ise) => ise,
            Err(pid_plant::PlantError::Diverged { .. }) => setpoint.iter().map(|r| r * r).sum(),
            Err(e) => return Err(e.into()),
        };
        let scale = match config.reward_scale {
            RewardScale::ZeroControl if ise0 > 0.0 && ise0.is_finite() => 1.0 / ise0,
            RewardScale::ZeroControl if ise0 == 0.0 => {
                return bad(
                    "the loop's ISE without control",
                    0.0,
                    "a loop with something to control: at a setpoint of 0 with no disturbance there is none; give a \
                     setpoint step or a load disturbance",
                );
            }
            RewardScale::ZeroControl => {
                return bad("reward_scale (zero-control ISE)", ise0, "a positive, finite ISE without control");
            }
            RewardScale::Fixed(s) if s.is_finite() && s > 0.0 => s,
            RewardScale::Fixed(s) => return bad("reward_scale", s, "finite and > 0"),
        };
        let y_scale = setpoint.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
        let a = lp.actuator();
        let u_scale = a.min().abs().max(a.max().abs());
        if config.stride > lp.horizon() {
            return bad(
                "stride",
                config.stride as f64,
                "at most the loop's horizon (samples): a longer stride keeps one sample of each run in the state",
            );
        }
        let samples = lp.horizon().div_ceil(config.stride);
        let mut env = Self {
            lp,
            gain_box,
            space,
            config,
            traj,
            scale,
            y_scale,
            u_scale,
            samples,
            reset_obs: Vec::new(),
            runs: 0,
        };
        env.reset_obs = env.observation();
        Ok(env)
    }

    /// The loop being tuned.
    pub fn closed_loop(&self) -> &ClosedLoop<P> {
        &self.lp
    }
    /// The gain box.
    pub fn gain_box(&self) -> &GainBox {
        &self.gain_box
    }
    /// The settings.
    pub fn config(&self) -> &PidEnvConfig {
        &self.config
    }
    /// `1/ISE₀` or the fixed scale: reward = −ISE × this.
    pub fn reward_scale(&self) -> f64 {
        self.scale
    }
    /// The trajectory of the last run.
    pub fn trajectory(&self) -> &Trajectory {
        &self.traj
    }

    /// Runs the loop with the box's controller for `point` ([`GainBox::gains`]: projected onto the
    /// box, τI floored) without touching the episode; the ISE and the gains used. A NaN or
    /// infinite coordinate is [`pid_plant::PlantError::InvalidGain`].
    pub fn evaluate(&mut self, point: [f64; 3]) -> Result<PidInfo> {
        let gains = self.gain_box.gains(point)?;
        Ok(match self.lp.simulate(gains, &mut self.traj) {
            Ok(ise) => PidInfo { ise, gains, diverged: false },
            Err(pid_plant::PlantError::Diverged { .. }) => PidInfo { ise: f64::INFINITY, gains, diverged: true },
            Err(e) => return Err(e.into()),
        })
    }

    /// The reward of a run with this (unscaled) ISE; `+∞` (diverged) counts as the cap.
    pub fn reward(&self, ise: f64) -> f64 {
        // Positive floor: the log of a perfect (ISE = 0) run stays finite.
        let x = (ise * self.scale).clamp(1e-12, self.config.max_scaled_ise);
        match self.config.reward_shape {
            RewardShape::Linear => -x,
            RewardShape::Log => -x.ln(),
        }
    }

    fn observation(&self) -> Vec<f64> {
        let mut obs = Vec::with_capacity(3 * self.samples);
        let clip = self.config.obs_clip;
        let pick = |v: &[f64], scale: f64, out: &mut Vec<f64>| {
            for k in 0..self.samples {
                // A diverged run is shorter: hold its last value.
                let x = v.get(k * self.config.stride).or(v.last()).copied().unwrap_or(0.0) / scale;
                out.push(if x.is_nan() { clip } else { x.clamp(-clip, clip) });
            }
        };
        pick(&self.traj.y, self.y_scale, &mut obs);
        pick(&self.traj.u, self.u_scale, &mut obs);
        pick(&self.traj.y_sp, self.y_scale, &mut obs);
        obs
    }
}

impl<P: Plant> Env for PidTuningEnv<P> {
    type Info = PidInfo;

    fn observation_dim(&self) -> usize {
        3 * self.samples
    }

    fn action_space(&self) -> &BoxSpace {
        &self.space
    }

    fn reset(&mut self, _seed: u64) -> rl_core::Result<Vec<f64>> {
        self.runs = 0;
        Ok(self.reset_obs.clone())
    }

    fn step(&mut self, action: &[f64]) -> rl_core::Result<Step<PidInfo>> {
        if action.len() != 3 {
            return Err(RlError::Length { context: "PidTuningEnv::step action", expected: 3, got: action.len() });
        }
        if let Some(index) = action.iter().position(|v| !v.is_finite()) {
            return Err(RlError::NonFinite { context: "PidTuningEnv::step action", index, value: action[index] });
        }
        // Actions outside the box are an agent's business; the plant sees the box's gains.
        let info = self.evaluate([action[0], action[1], action[2]]).map_err(RlError::from)?;
        let reward = self.reward(info.ise);
        self.runs += 1;
        Ok(Step {
            observation: self.observation(),
            reward,
            terminated: false,
            truncated: self.runs >= self.config.runs_per_episode,
            info,
        })
    }
}
