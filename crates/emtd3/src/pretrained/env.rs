//! The family environment: one episode is one plant of a [`Family`], tuned in a few runs.

use pid_plant::{ClosedLoop, Gains, Plant, Trajectory};
use pid_tune::family::{BumpScales, Family, LoopRule, Member};
use pid_tune::identify::StepResponse;
use pid_tune::{NelderMeadOptions, nelder_mead};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rl_core::{BoxSpace, Env, RlError, Step};
use serde::{Deserialize, Serialize};

use super::features::Features;
use crate::error::{Emtd3Error, Result};

/// How hard [`normalised_optimum`] searches: a grid of `grid` points along `(ln Kp·K̂, ln τI/T̂₆₃,
/// τD/T̂₆₃)` over the features' box, then a Nelder–Mead polish of about `polish` runs (its own
/// count: at least its first simplex, and it may finish the step it is in).
///
/// ```
/// let e = emtd3::pretrained::Effort::REFERENCE;
/// assert_eq!((e.grid, e.polish), ([8, 8, 5], 100));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Effort {
    /// Grid points per axis (each ≥ 2).
    pub grid: [usize; 3],
    /// Nelder–Mead runs after the grid.
    pub polish: usize,
}

/// The most grid points an [`Effort`] may ask for (about 5 s of the family's loops on one core).
pub const MAX_EFFORT_POINTS: usize = 10_000_000;

impl Effort {
    /// Checks the grid (each axis `2 ..= 4096`, at most [`MAX_EFFORT_POINTS`] in all) and the
    /// polish (at most 10⁶ runs).
    pub fn validate(&self) -> Result<()> {
        if let Some(&n) = self.grid.iter().find(|&&n| !(2..=4096).contains(&n)) {
            return Err(Emtd3Error::InvalidConfig {
                what: "effort grid",
                value: n as f64,
                expected: "2 ..= 4096 points per axis",
            });
        }
        let points: usize = self.grid.iter().product();
        if points > MAX_EFFORT_POINTS {
            return Err(Emtd3Error::InvalidConfig {
                what: "effort grid",
                value: points as f64,
                expected: "at most MAX_EFFORT_POINTS in all",
            });
        }
        if self.polish > 1_000_000 {
            return Err(Emtd3Error::InvalidConfig {
                what: "effort polish",
                value: self.polish as f64,
                expected: "at most 10^6 runs",
            });
        }
        Ok(())
    }

    /// The training reward's reference: 320 grid runs and 100 polishing runs (≈ 0.3 ms a plant).
    pub const REFERENCE: Effort = Effort { grid: [8, 8, 5], polish: 100 };
    /// The evaluation's optimum: 9 216 grid runs and 2 000 polishing runs.
    pub const OPTIMUM: Effort = Effort { grid: [32, 24, 12], polish: 2000 };
}

/// The best point [`normalised_optimum`] found (see its example).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NormalisedOptimum {
    /// In action units (`ln Kp·K̂, ln τI/T̂₆₃, τD/T̂₆₃`).
    pub action: [f64; 3],
    /// The gains.
    pub gains: Gains,
    /// Their ISE.
    pub ise: f64,
    /// Closed-loop runs used.
    pub runs: usize,
}

/// The ISE-minimal gains of `lp` inside the features' action box, searched in the box's own
/// (logarithmic) coordinates: a grid run in SIMD batches ([`ClosedLoop::ise_batch`]), then a
/// bounded Nelder–Mead from its best point with the grid's spacing as the simplex. An `effort`
/// that fails [`Effort::validate`] (more than [`MAX_EFFORT_POINTS`] grid points, say) is
/// [`Emtd3Error::InvalidConfig`], refused before anything is allocated.
///
/// ```
/// use emtd3::pretrained::{normalised_optimum, Effort, Features};
/// use pid_tune::family::{BumpScales, LoopRule, Member};
/// let m = Member::new(2.0, 10.0, 3.0, 2.0, 5.0)?;
/// let test = m.bump_test()?;
/// let scales = BumpScales::of(&test)?;
/// let mut lp = LoopRule::default().closed_loop(&m, &test)?;
/// let coarse = normalised_optimum(&mut lp, &scales, &Features::default(), Effort::REFERENCE)?;
/// let fine = normalised_optimum(&mut lp, &scales, &Features::default(), Effort::OPTIMUM)?;
/// assert!(fine.ise <= coarse.ise && coarse.ise < 1.05 * fine.ise);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
pub fn normalised_optimum<P: Plant>(
    lp: &mut ClosedLoop<P>,
    scales: &BumpScales,
    features: &Features,
    effort: Effort,
) -> Result<NormalisedOptimum> {
    // Before allocating the grid: at most MAX_EFFORT_POINTS points, a bounded polish.
    effort.validate()?;
    let space = features.action_space()?;
    let (lo, hi) = (space.low().to_vec(), space.high().to_vec());
    let at = |i: usize, k: usize| lo[i] + (hi[i] - lo[i]) * k as f64 / (effort.grid[i] - 1) as f64;
    let [n0, n1, n2] = effort.grid;
    let mut points = Vec::with_capacity(n0 * n1 * n2);
    let mut gains = Vec::with_capacity(n0 * n1 * n2);
    for a in 0..n0 {
        for b in 0..n1 {
            for c in 0..n2 {
                let p = [at(0, a), at(1, b), at(2, c)];
                gains.push(features.gains(scales, p)?);
                points.push(p);
            }
        }
    }
    let mut ise = vec![0.0; gains.len()];
    lp.ise_batch(&gains, f64::INFINITY, &mut ise)?;
    let (best, &best_ise) = ise.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1)).expect("a non-empty grid");
    if !best_ise.is_finite() {
        return Err(pid_tune::TuneError::NoStableGains { points: gains.len() }.into());
    }
    let mut result = NormalisedOptimum { action: points[best], gains: gains[best], ise: best_ise, runs: gains.len() };
    if effort.polish > 0 {
        let mut traj = Trajectory::with_capacity(lp.horizon());
        let step: Vec<f64> = (0..3).map(|i| (hi[i] - lo[i]) / (effort.grid[i] - 1) as f64).collect();
        let nm = NelderMeadOptions { max_evaluations: effort.polish, f_tol: 1e-10, x_tol: 1e-7 };
        let r = nelder_mead(
            |x| features.gains(scales, [x[0], x[1], x[2]]).map_or(f64::INFINITY, |g| lp.ise_or_inf(g, &mut traj)),
            &points[best],
            &step,
            &lo,
            &hi,
            nm,
        )?;
        result.runs += r.evaluations;
        if r.f < result.ise {
            let action = [r.x[0], r.x[1], r.x[2]];
            result = NormalisedOptimum { action, gains: features.gains(scales, action)?, ise: r.f, runs: result.runs };
        }
    }
    Ok(result)
}

/// Settings of [`FamilyEnv`].
///
/// ```
/// let c = emtd3::pretrained::FamilyEnvConfig::default();
/// assert_eq!((c.runs_per_episode, c.max_ratio), (1, 100.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FamilyEnvConfig {
    /// The plants.
    pub family: Family,
    /// Each plant's loop, from its bump test.
    pub loop_rule: LoopRule,
    /// Observation and action.
    pub features: Features,
    /// Closed-loop runs per episode (one plant per episode).
    pub runs_per_episode: usize,
    /// The search for each plant's reference ISE.
    pub reference: Effort,
    /// `ISE/reference` is capped here (a diverged run counts as the cap), so every reward is
    /// at least `−ln max_ratio`.
    pub max_ratio: f64,
}

impl Default for FamilyEnvConfig {
    /// [`Family::sopdt`], the default [`LoopRule`] and [`Features`], one run per episode,
    /// [`Effort::REFERENCE`], ratios capped at 100.
    fn default() -> Self {
        Self {
            family: Family::sopdt(),
            loop_rule: LoopRule::default(),
            features: Features::default(),
            runs_per_episode: 1,
            reference: Effort::REFERENCE,
            max_ratio: 100.0,
        }
    }
}

impl FamilyEnvConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<()> {
        self.family.validate()?;
        self.features.validate()?;
        self.loop_rule.validate()?;
        self.reference.validate()?;
        if self.runs_per_episode == 0 || self.runs_per_episode > 1000 {
            return Err(Emtd3Error::InvalidConfig {
                what: "runs_per_episode",
                value: self.runs_per_episode as f64,
                expected: "1 ..= 1000",
            });
        }
        if self.runs_per_episode > 1 && self.features.run_points == 0 {
            return Err(Emtd3Error::InvalidConfig {
                what: "features run_points",
                value: 0.0,
                expected: ">= 1 when an episode has several runs (the policy must see the last one)",
            });
        }
        if !(self.max_ratio.is_finite() && self.max_ratio > 1.0) {
            return Err(Emtd3Error::InvalidConfig {
                what: "max_ratio",
                value: self.max_ratio,
                expected: "finite and > 1",
            });
        }
        Ok(())
    }
}

/// What a [`FamilyEnv`] step reports.
///
/// ```
/// use emtd3::pretrained::{FamilyEnv, FamilyEnvConfig};
/// use rl_core::Env;
/// let mut env = FamilyEnv::new(FamilyEnvConfig::default())?;
/// env.reset(0)?;
/// let info = env.step(&[0.5, 0.0, 0.2])?.info;
/// assert_eq!(info.ratio, (info.ise / info.reference).min(100.0));
/// assert_eq!(info.best_ratio, info.ratio);                       // the episode's only run
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FamilyInfo {
    /// The episode's plant.
    pub member: Member,
    /// The gains run.
    pub gains: Gains,
    /// Their ISE (`+∞` if the run diverged).
    pub ise: f64,
    /// The plant's reference ISE.
    pub reference: f64,
    /// `ISE/reference`, capped at `max_ratio`.
    pub ratio: f64,
    /// The best ratio of the episode so far.
    pub best_ratio: f64,
}

#[derive(Debug, Clone)]
struct Episode {
    member: Member,
    scales: BumpScales,
    lp: ClosedLoop,
    reference: f64,
    obs: Vec<f64>,
    run: usize,
    /// The best action so far and its ISE.
    best: ([f64; 3], f64),
    best_ratio: f64,
}

/// One episode = one plant drawn from the family, tuned in `runs_per_episode` closed-loop runs.
///
/// * `reset(seed)` draws the plant from `ChaCha8Rng::seed_from_u64(seed)`, records its bump test,
///   sizes its loop by the [`LoopRule`] and computes its reference ISE `I_ref`
///   ([`normalised_optimum`] with the config's effort);
/// * observation: [`Features`] (the bump test, the headroom and — with several runs per
///   episode — the last run);
/// * action: `(ln Kp·K̂, ln τI/T̂₆₃, τD/T̂₆₃)` ([`Features::action_space`]), clamped into the
///   box; a NaN or infinite entry is [`RlError::NonFinite`], as in [`crate::PidTuningEnv`];
/// * reward of run `k` with `ρ_k = min(ISE_k/I_ref, max_ratio)` and `b_k = min(b_{k−1}, ρ_k)`:
///   `r₁ = −ln ρ₁`, `r_k = ln(b_{k−1}/b_k)` — so an episode's return is `−ln b_N`, the log ratio
///   of the best run, which is what a tuner's answer is; the episode ends (terminated) after
///   its last run.
///
/// ```
/// use emtd3::pretrained::{FamilyEnv, FamilyEnvConfig};
/// use rl_core::Env;
/// let mut env = FamilyEnv::new(FamilyEnvConfig::default())?;
/// let obs = env.reset(3)?;
/// assert_eq!(obs.len(), env.observation_dim());
/// let step = env.step(&[1.0, 0.0, 0.2])?;
/// assert!(step.terminated && step.reward <= 0.01 && step.info.ratio >= 0.99);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct FamilyEnv {
    cfg: FamilyEnvConfig,
    space: BoxSpace,
    episode: Option<Episode>,
    traj: Trajectory,
}

impl FamilyEnv {
    /// An environment (validates the config).
    pub fn new(cfg: FamilyEnvConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Self { space: cfg.features.action_space()?, cfg, episode: None, traj: Trajectory::default() })
    }

    /// The settings.
    pub fn config(&self) -> &FamilyEnvConfig {
        &self.cfg
    }

    /// The current plant, its scales and reference ISE (after a reset).
    pub fn current(&self) -> Option<(Member, BumpScales, f64)> {
        self.episode.as_ref().map(|e| (e.member, e.scales, e.reference))
    }

    /// The observation of a bump test on a loop, before any run: what a policy sees first.
    pub fn first_observation<P: Plant>(
        features: &Features,
        test: &StepResponse,
        scales: &BumpScales,
        lp: &ClosedLoop<P>,
    ) -> Result<Vec<f64>> {
        let mut obs = vec![0.0; features.observation_dim()];
        features.bump_block(test, scales, headroom(lp, scales)?, &mut obs[..features.bump_points + 1])?;
        Ok(obs)
    }
}

/// `u_max/u_ss` with `u_ss = y_sp/K̂` (the setpoint's final value): how far past the setpoint's
/// input the actuator reaches, from rest at `u = 0`.
pub(crate) fn headroom<P: Plant>(lp: &ClosedLoop<P>, scales: &BumpScales) -> Result<f64> {
    let u_ss = lp.setpoint().final_value() / scales.gain;
    let h = lp.actuator().max() / u_ss;
    if h.is_finite() && h > 1.0 && u_ss > 0.0 {
        Ok(h)
    } else {
        Err(pid_plant::PlantError::InvalidParameter {
            name: "headroom",
            value: h,
            expected: "a setpoint above rest whose input y_sp/K the actuator's top exceeds (u_max > y_sp/K > 0)",
        }
        .into())
    }
}

impl Env for FamilyEnv {
    type Info = FamilyInfo;

    fn observation_dim(&self) -> usize {
        self.cfg.features.observation_dim()
    }

    fn action_space(&self) -> &BoxSpace {
        &self.space
    }

    fn reset(&mut self, seed: u64) -> rl_core::Result<Vec<f64>> {
        let episode = (|| -> Result<Episode> {
            let member = self.cfg.family.sample(&mut ChaCha8Rng::seed_from_u64(seed))?;
            let test = member.bump_test()?;
            let scales = BumpScales::of(&test)?;
            let mut lp = self.cfg.loop_rule.closed_loop(&member, &test)?;
            let reference = normalised_optimum(&mut lp, &scales, &self.cfg.features, self.cfg.reference)?.ise;
            let obs = Self::first_observation(&self.cfg.features, &test, &scales, &lp)?;
            Ok(Episode {
                member,
                scales,
                lp,
                reference,
                obs,
                run: 0,
                best: ([0.0; 3], f64::INFINITY),
                best_ratio: f64::INFINITY,
            })
        })()
        .map_err(|e| RlError::Env(Box::new(e)))?;
        let obs = episode.obs.clone();
        self.episode = Some(episode);
        Ok(obs)
    }

    fn step(&mut self, action: &[f64]) -> rl_core::Result<Step<FamilyInfo>> {
        if action.len() != 3 {
            return Err(RlError::Length { context: "FamilyEnv::step action", expected: 3, got: action.len() });
        }
        // Before the clamp, which would move a NaN to the box's low corner.
        if let Some(index) = action.iter().position(|v| !v.is_finite()) {
            return Err(RlError::NonFinite { context: "FamilyEnv::step action", index, value: action[index] });
        }
        let ep = self.episode.as_mut().ok_or(RlError::InvalidConfig {
            what: "FamilyEnv::step before reset",
            value: 0.0,
            expected: "reset first",
        })?;
        if ep.run >= self.cfg.runs_per_episode {
            return Err(RlError::InvalidConfig {
                what: "FamilyEnv::step after the episode's last run",
                value: ep.run as f64,
                expected: "reset first",
            });
        }
        // Into the box first, so the run block records the action that ran.
        let mut a = [action[0], action[1], action[2]];
        self.space.clamp(&mut a)?;
        let f = &self.cfg.features;
        let gains = f.gains(&ep.scales, a).map_err(|e| RlError::Env(Box::new(e)))?;
        let ise = ep.lp.ise_or_inf(gains, &mut self.traj);
        let ratio = (ise / ep.reference).min(self.cfg.max_ratio);
        let ratio = if ratio.is_nan() { self.cfg.max_ratio } else { ratio };
        let previous = ep.best_ratio;
        let reward = if ep.run == 0 { -ratio.ln() } else { (previous / previous.min(ratio)).ln() };
        if ratio < ep.best_ratio {
            ep.best_ratio = ratio;
        }
        // The best run as the policy sees it at run time: the least measured ISE (uncapped).
        if ise < ep.best.1 || ep.run == 0 {
            ep.best = (a, ise);
        }
        ep.run += 1;
        let terminated = ep.run >= self.cfg.runs_per_episode;
        if f.run_points > 0 {
            let start = f.bump_points + 1;
            f.run_block(&ep.lp, &self.traj, &ep.scales, (a, ise), ep.best, &mut ep.obs[start..])
                .map_err(|e| RlError::Env(Box::new(e)))?;
        }
        let info =
            FamilyInfo { member: ep.member, gains, ise, reference: ep.reference, ratio, best_ratio: ep.best_ratio };
        Ok(Step { observation: ep.obs.clone(), reward, terminated, truncated: false, info })
    }
}
