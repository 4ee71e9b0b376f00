//! The EMTD3 agent (and, with the same code, TD3 and SAC), laid out as the paper's Table I.
//!
//! The parts are types: [`TwinCritics`] (`Q_θ1, Q_θ2` and their targets), the stochastic actor
//! `π_φ1` and the deterministic actor `μ_φ2` with its target. The update (`Emtd3::update_inner`,
//! behind [`Agent::update`]) reads top to bottom with Table I's line numbers; the workspace's
//! `docs/ALGORITHM.md` maps each line and symbol.

use faer::MatRef;
use nn_lite::{Activation, Adam, AdamConfig, Gradients, Mlp, MlpConfig, MlpState, Workspace};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rl_core::{ActMode, Agent, Batch, Checkpoint, ReplayBuffer, RlError, Schedule, Transition, UpdateStats};
use serde::{Deserialize, Serialize};

use crate::config::{DeterministicPolicy, Emtd3Config, HandOff, Temperature};
use crate::error::{Emtd3Error, Result};
use crate::policy::{squashed_backward, squashed_sample};

/// Which actor is in charge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// The entropy-regularised stochastic actor `π_φ1` (time-step < warm-up period).
    Stochastic,
    /// The deterministic TD3 actor `μ_φ2` (time-step ≥ warm-up period).
    Deterministic,
}

/// Layer widths `[input, hidden…, output]`.
fn sizes(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut s = vec![input];
    s.extend_from_slice(hidden);
    s.push(output);
    s
}

fn diverged(update: u64, what: impl Into<String>) -> Emtd3Error {
    Emtd3Error::Diverged { update, what: what.into() }
}

/// One gradient step of `net` on a loss already computed: a non-finite loss, or a non-finite
/// gradient that Adam refuses, stops training with [`Emtd3Error::Diverged`] naming `what`.
fn descend(update: u64, what: &str, loss: f64, net: &mut Mlp, opt: &mut Adam, grads: &Gradients) -> Result<()> {
    if !loss.is_finite() {
        return Err(diverged(update, format!("{what}: loss = {loss}")));
    }
    opt.step_mlp(net, grads).map_err(|e| diverged(update, format!("{what}: {e}")))
}

/// [`RlError::Length`] unless `got == expected`.
fn check_width(context: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got { Ok(()) } else { Err(RlError::Length { context, expected, got }.into()) }
}

/// A sampled batch has `b` rows of the agent's widths (`s'` only if `next`, as only then is it
/// read): once per update, before any row is, as a [`ReplayBuffer`] of its own may fill
/// [`Batch`]'s public fields short. [`RlError::Length`] otherwise.
fn check_batch(batch: &Batch, b: usize, od: usize, ad: usize, next: bool) -> Result<()> {
    check_width("Emtd3::update batch observations", b * od, batch.observations.len())?;
    check_width("Emtd3::update batch actions", b * ad, batch.actions.len())?;
    check_width("Emtd3::update batch rewards", b, batch.rewards.len())?;
    check_width("Emtd3::update batch dones", b, batch.dones.len())?;
    if next {
        check_width("Emtd3::update batch next observations", b * od, batch.next_observations.len())?;
    }
    Ok(())
}

/// Writes the rows `[s_b | a_b]` of a critic's input.
fn stack(obs: &[f64], actions: &[f64], od: usize, ad: usize, out: &mut Vec<f64>) {
    let b = obs.len() / od.max(1);
    out.clear();
    for r in 0..b {
        out.extend_from_slice(&obs[r * od..(r + 1) * od]);
        out.extend_from_slice(&actions[r * ad..(r + 1) * ad]);
    }
}

/// One critic `Q_θi`: its network, target `Q_θi'`, optimiser, and the buffers of its passes.
#[derive(Debug, Clone)]
struct Critic {
    net: Mlp,
    target: Mlp,
    opt: Adam,
    ws: Workspace,
    grad: Gradients,
    /// `Q` of the last forward pass, one per batch row.
    q: Vec<f64>,
    /// `∂L/∂Q` per batch row.
    d_q: Vec<f64>,
}

impl Critic {
    /// Line 1 (`θi` initialised) and line 2 (`θi' ← θi`).
    fn new(net: Mlp, lr: f64) -> Result<Self> {
        Ok(Self {
            opt: Adam::for_mlp(AdamConfig::new(lr), &net)?,
            target: net.clone(),
            grad: net.zero_grad(),
            net,
            ws: Workspace::default(),
            q: Vec::new(),
            d_q: Vec::new(),
        })
    }

    /// `Q_θi'(s', a')` of the stacked rows `sa` into `self.q`.
    fn target_values(&mut self, sa: MatRef<'_, f64>) -> Result<()> {
        let q = self.target.forward(sa, &mut self.ws)?;
        self.q.clear();
        self.q.extend((0..sa.nrows()).map(|r| q[(r, 0)]));
        Ok(())
    }

    /// `Q_θi(s, a)` of the stacked rows into `self.q`, keeping the pass for [`Critic::action_grad`].
    fn values(&mut self, sa: MatRef<'_, f64>) -> Result<()> {
        let q = self.net.forward(sa, &mut self.ws)?;
        self.q.clear();
        self.q.extend((0..sa.nrows()).map(|r| q[(r, 0)]));
        Ok(())
    }

    /// `∂(Σ_b d_q[b] Q(row b))/∂a` of the last [`Critic::values`] pass: the columns `od..` of
    /// `[s | a]` (the state's are not computed).
    fn action_grad(&mut self, od: usize) -> Result<MatRef<'_, f64>> {
        let (b, width) = (self.d_q.len(), self.net.input_dim());
        let d_q = MatRef::from_row_major_slice(&self.d_q, b, 1);
        Ok(self.net.backward_input_columns(&mut self.ws, d_q, od..width)?)
    }

    /// The loss `1/|B| Σ (Q_θi(s, a) − y)²` and its gradient (into `self.grad`); `(loss, mean Q)`.
    fn loss_grad(&mut self, sa: MatRef<'_, f64>, y: &[f64]) -> Result<(f64, f64)> {
        let b = y.len();
        let q = self.net.forward(sa, &mut self.ws)?;
        let (mut loss, mut mean) = (0.0, 0.0);
        self.d_q.resize(b, 0.0);
        for r in 0..b {
            let err = q[(r, 0)] - y[r];
            loss += err * err / b as f64;
            mean += q[(r, 0)] / b as f64;
            self.d_q[r] = 2.0 * err / b as f64;
        }
        self.grad.zero();
        self.net.backward_params(&mut self.ws, MatRef::from_row_major_slice(&self.d_q, b, 1), &mut self.grad)?;
        Ok((loss, mean))
    }

    /// `θi' ← (1 − τ) θi' + τ θi`.
    fn polyak(&mut self, tau: f64) -> Result<()> {
        Ok(self.target.polyak_from(&self.net, tau)?)
    }
}

/// The twin critics `Q_θ1, Q_θ2` and their targets, shared by both actors.
#[derive(Debug, Clone)]
struct TwinCritics {
    q: [Critic; 2],
}

impl TwinCritics {
    /// Lines 16/18: `y = r + γ (1 − done) (min_i Q_θi'(s', a') − β log π(a'|s'))`, with `β log π = 0`
    /// in the deterministic phase; `sa_next` holds the rows `[s' | a']`.
    fn targets(
        &mut self,
        sa_next: MatRef<'_, f64>,
        batch: &Batch,
        logp: &[f64],
        gamma: f64,
        beta: f64,
        y: &mut [f64],
    ) -> Result<()> {
        for c in &mut self.q {
            c.target_values(sa_next)?;
        }
        let [q1, q2] = &self.q;
        for r in 0..y.len() {
            let min_q = q1.q[r].min(q2.q[r]);
            y[r] = batch.rewards[r] + gamma * (1.0 - batch.dones[r]) * (min_q - beta * logp[r]);
        }
        Ok(())
    }

    /// Line 19: one gradient step of each critic on `1/|B| Σ (Q_θi(s, a) − y)²`. Returns the mean
    /// loss and mean `Q` of the two.
    fn fit(&mut self, sa: MatRef<'_, f64>, y: &[f64], update: u64) -> Result<(f64, f64)> {
        let mut stats = [(0.0, 0.0); 2];
        for (i, c) in self.q.iter_mut().enumerate() {
            stats[i] = c.loss_grad(sa, y)?;
            let what = ["critic 1 (line 19)", "critic 2 (line 19)"][i];
            descend(update, what, stats[i].0, &mut c.net, &mut c.opt, &c.grad)?;
        }
        let [(l1, m1), (l2, m2)] = stats;
        Ok(((l1 + l2) / 2.0, (m1 + m2) / 2.0))
    }

    /// Lines 23–24 / 28: `θi' ← (1 − τ) θi' + τ θi` for both.
    fn polyak(&mut self, tau: f64) -> Result<()> {
        self.q.iter_mut().try_for_each(|c| c.polyak(tau))
    }
}

/// The stochastic actor `π_φ1`: a tanh-squashed Gaussian (see [`crate::policy`]).
#[derive(Debug, Clone)]
struct StochasticActor {
    net: Mlp,
    opt: Adam,
    ws: Workspace,
    /// The single-row workspace of acting.
    ws_row: Workspace,
    grad: Gradients,
    /// `[μ | log σ]` per batch row, kept for the backward pass.
    out: Vec<f64>,
    /// `∂J/∂[μ | log σ]`.
    d_out: Vec<f64>,
}

/// The deterministic actor `μ_φ2 = tanh z_φ2(s)` and its target `μ_φ2'`.
#[derive(Debug, Clone)]
struct DeterministicActor {
    net: Mlp,
    target: Mlp,
    opt: Adam,
    ws: Workspace,
    ws_row: Workspace,
    grad: Gradients,
    /// The pre-activations `z` per batch row.
    z: Vec<f64>,
}

/// The temperature `β` when it is learned (SAC's automatic tuning of `log β`).
///
/// ```
/// use emtd3::{Algorithm, Emtd3, Emtd3Config, Temperature};
/// use rl_core::Checkpoint;
/// let cfg = Emtd3Config {
///     temperature: Temperature::Auto { initial: 0.5, target_entropy: None, lr: 0.01 },
///     ..Emtd3Config::table_ii_case_i().with_algorithm(Algorithm::Sac)
/// };
/// let t = Emtd3::new(cfg, 4, 2, 0)?.checkpoint().learned_temperature.unwrap();
/// assert_eq!((t.log_beta, t.optimiser.len()), (0.5f64.ln(), 1));
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnedTemperature {
    /// `log β`.
    pub log_beta: f64,
    /// Its optimiser.
    pub optimiser: Adam,
}

/// The agent's counters, in Table I's time. A checkpoint's are at most [`Counters::MAX`] each.
///
/// ```
/// use emtd3::{Counters, Emtd3, Emtd3Config};
/// let agent = Emtd3::new(Emtd3Config::table_ii_case_i(), 30, 3, 0)?;
/// assert_eq!(agent.counters(), Counters::default()); // nothing observed, nothing updated
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Interactions observed (the time-step `t` of the next action).
    pub interactions: u64,
    /// Updates done.
    pub updates: u64,
    /// Gradient steps of `π_φ1`.
    pub stochastic_actor_updates: u64,
    /// Gradient steps of `μ_φ2`.
    pub deterministic_actor_updates: u64,
}

impl Counters {
    /// The most any counter of a restored checkpoint may be (2⁵³: the time-step is a schedule's
    /// `f64` argument, exact up to there; far beyond any run, so counting on never overflows).
    pub const MAX: u64 = 1 << 53;
}

/// Buffers of one update, sized once (nothing here is part of the agent's state).
#[derive(Debug, Clone, Default)]
struct Scratch {
    batch: Batch,
    /// Stacked critic input rows `[s | a]`.
    sa: Vec<f64>,
    /// Reparameterisation noise `ε`, `|B| × dim A`.
    eps: Vec<f64>,
    /// Actions of the current pass (`a'` for the targets, `ã` for the actor losses).
    actions: Vec<f64>,
    /// `log π(a|s)` per row.
    logp: Vec<f64>,
    /// The critic targets `y`.
    y: Vec<f64>,
    /// `∂J/∂a` (or `∂J/∂z`) per row and action.
    d_a: Vec<f64>,
    /// The single-row noise of acting.
    eps_row: Vec<f64>,
}

impl Scratch {
    fn size(&mut self, b: usize, ad: usize) {
        self.eps.resize(b * ad, 0.0);
        self.actions.resize(b * ad, 0.0);
        self.logp.resize(b, 0.0);
        self.y.resize(b, 0.0);
        self.d_a.resize(b * ad, 0.0);
    }
}

/// EMTD3: twin critics `Q_θ1, Q_θ2` with Polyak targets `Q_θ1', Q_θ2'` shared by a
/// tanh-squashed Gaussian actor `π_φ1` (the warm-up) and a deterministic actor `μ_φ2` with
/// target `μ_φ2'` (afterwards). [`crate::Algorithm::Td3`] skips the warm-up;
/// [`crate::Algorithm::Sac`] never leaves it. Actions are in `[-1, 1]^d`.
///
/// The update is Table I of the paper; each of its lines is marked in [`Agent::update`]'s code.
///
/// ```
/// use emtd3::{Emtd3, Emtd3Config, Phase};
/// use rl_core::{ActMode, Agent};
/// let mut agent = Emtd3::new(Emtd3Config::table_ii_case_i(), 30, 3, 0)?;
/// assert_eq!(agent.phase(), Phase::Stochastic);
/// let mut a = [0.0; 3];
/// agent.act(&[0.0; 30], ActMode::Explore, &mut a)?;
/// assert!(a.iter().all(|v| v.abs() <= 1.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Emtd3 {
    cfg: Emtd3Config,
    observation_dim: usize,
    action_dim: usize,
    critics: TwinCritics,
    pi: StochasticActor,
    mu: DeterministicActor,
    learned_temperature: Option<LearnedTemperature>,
    rng: ChaCha8Rng,
    counters: Counters,
    /// [`HandOff::InheritMean`] has happened.
    handed_off: bool,
    s: Scratch,
}

impl Emtd3 {
    /// A new agent for `observation_dim`-long observations and `action_dim` actions, seeded.
    pub fn new(cfg: Emtd3Config, observation_dim: usize, action_dim: usize, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if observation_dim == 0 || action_dim == 0 {
            return Err(Emtd3Error::InvalidConfig {
                what: "observation_dim / action_dim",
                value: observation_dim.min(action_dim) as f64,
                expected: ">= 1",
            });
        }
        // The critics' input is both: its width must not overflow (the networks' own parameter
        // cap then refuses any width too large to allocate).
        if observation_dim.checked_add(action_dim).is_none() || action_dim.checked_mul(2).is_none() {
            return Err(Emtd3Error::InvalidConfig {
                what: "observation_dim + action_dim",
                value: observation_dim as f64 + action_dim as f64,
                expected: "a width that fits in usize",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (od, ad) = (observation_dim, action_dim);
        let critic = MlpConfig::new(&sizes(od + ad, &cfg.hidden, 1)).hidden(cfg.critic_activation);
        // Line 1: θ1, θ2, φ1, φ2 initialised (PyTorch's default init, seeded).
        let q1 = critic.build(rng.next_u64())?;
        let q2 = critic.build(rng.next_u64())?;
        let pi = MlpConfig::new(&sizes(od, &cfg.hidden, 2 * ad)).hidden(cfg.actor_activation).build(rng.next_u64())?;
        let mu = MlpConfig::new(&sizes(od, &cfg.hidden, ad))
            .hidden(cfg.actor_activation)
            .output(Activation::Identity)
            .build(rng.next_u64())?;
        let actor_adam = AdamConfig::new(cfg.actor_lr.value(0));
        let learned_temperature = match cfg.temperature {
            Temperature::Scheduled(_) => None,
            Temperature::Auto { initial, lr, .. } => {
                Some(LearnedTemperature { log_beta: initial.ln(), optimiser: Adam::new(AdamConfig::new(lr), 1)? })
            }
        };
        Ok(Self {
            // Line 2: θ1' ← θ1, θ2' ← θ2, φ2' ← φ2. (Table I also lists φ1', which no line uses.)
            critics: TwinCritics { q: [Critic::new(q1, cfg.critic_lr)?, Critic::new(q2, cfg.critic_lr)?] },
            pi: StochasticActor {
                opt: Adam::for_mlp(actor_adam, &pi)?,
                grad: pi.zero_grad(),
                net: pi,
                ws: Workspace::default(),
                ws_row: Workspace::default(),
                out: Vec::new(),
                d_out: Vec::new(),
            },
            mu: DeterministicActor {
                opt: Adam::for_mlp(actor_adam, &mu)?,
                grad: mu.zero_grad(),
                target: mu.clone(),
                net: mu,
                ws: Workspace::default(),
                ws_row: Workspace::default(),
                z: Vec::new(),
            },
            learned_temperature,
            rng,
            counters: Counters::default(),
            handed_off: false,
            observation_dim,
            action_dim,
            cfg,
            s: Scratch::default(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &Emtd3Config {
        &self.cfg
    }
    /// Interactions observed, updates and actor steps so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    fn phase_at(&self, timestep: u64) -> Phase {
        if timestep < self.cfg.algorithm.warmup() { Phase::Stochastic } else { Phase::Deterministic }
    }

    /// The phase of the next action (time-step = interactions observed).
    pub fn phase(&self) -> Phase {
        self.phase_at(self.counters.interactions)
    }

    /// The temperature `β` at a time-step.
    pub fn temperature(&self, timestep: u64) -> f64 {
        match (self.cfg.temperature, &self.learned_temperature) {
            (_, Some(t)) => t.log_beta.exp(),
            (Temperature::Scheduled(s), None) => s.value(timestep),
            (Temperature::Auto { initial, .. }, None) => initial,
        }
    }

    /// The exploration-noise std `σ_t` at a time-step of the deterministic phase.
    pub fn exploration_noise(&self, timestep: u64) -> f64 {
        let warm = match self.cfg.algorithm.warmup() {
            u64::MAX => 0,
            w => w,
        };
        self.cfg.exploration_noise.value(timestep.saturating_sub(warm))
    }

    /// `true` while an [`HandOff::InheritMean`] hand-off is due but not yet done.
    fn handoff_pending(&self) -> bool {
        self.cfg.algorithm.handoff() == HandOff::InheritMean
            && !self.handed_off
            && self.cfg.algorithm.warmup() > 0
            && self.phase() == Phase::Deterministic
    }

    /// [`HandOff::InheritMean`]: `μ_φ2` and `μ_φ2'` take `π_φ1`'s hidden layers and the mean rows of
    /// its output layer, so `μ_φ2(s) = tanh(mean π_φ1(s))` exactly. Done once, at the first
    /// exploring act or update of the deterministic phase — after every update of the warm-up,
    /// however many gradient steps follow each interaction.
    fn complete_handoff(&mut self) -> Result<()> {
        if !self.handoff_pending() {
            return Ok(());
        }
        let (pi, mu) = (&self.pi.net, &mut self.mu.net);
        let last = pi.num_layers() - 1;
        let bad = || Emtd3Error::BadCheckpoint("the actors' layers do not match for the hand-off".into());
        for l in 0..=last {
            let ((w_src, b_src), (w_dst, b_dst)) =
                (pi.layer_params(l).ok_or_else(bad)?, mu.layer_params_mut(l).ok_or_else(bad)?);
            // The output layer's first `dim A` rows are the means (rows are output units); the
            // hidden layers have the same shape in both actors.
            w_dst.copy_from_slice(&w_src[..w_dst.len()]);
            b_dst.copy_from_slice(&b_src[..b_dst.len()]);
        }
        self.mu.target.copy_from(&self.mu.net)?;
        self.handed_off = true;
        Ok(())
    }

    /// The deterministic policy at `observation`: `tanh mean π_φ1(s)` during the warm-up (and
    /// while an inherit-mean hand-off is pending: it is the same function), `μ_φ2(s)` or its
    /// average `μ_φ2'(s)` afterwards. Changes nothing but scratch buffers.
    pub fn deterministic_action(&mut self, observation: &[f64], action: &mut [f64]) -> Result<()> {
        self.check_io(observation, action)?;
        let out = if self.phase() == Phase::Stochastic || self.handoff_pending() {
            self.pi.net.forward_row(observation, &mut self.pi.ws_row)?
        } else {
            let net = match self.cfg.deterministic_policy {
                DeterministicPolicy::Online => &self.mu.net,
                DeterministicPolicy::Averaged => &self.mu.target,
            };
            net.forward_row(observation, &mut self.mu.ws_row)?
        };
        for (a, z) in action.iter_mut().zip(out) {
            *a = z.tanh();
        }
        Ok(())
    }

    fn check_io(&self, observation: &[f64], action: &[f64]) -> Result<()> {
        if observation.len() != self.observation_dim || action.len() != self.action_dim {
            return Err(RlError::Length {
                context: "Emtd3::act observation/action",
                expected: self.observation_dim + self.action_dim,
                got: observation.len() + action.len(),
            }
            .into());
        }
        if let Some(index) = observation.iter().position(|v| !v.is_finite()) {
            return Err(
                RlError::NonFinite { context: "Emtd3::act observation", index, value: observation[index] }.into()
            );
        }
        Ok(())
    }

    fn explore(&mut self, observation: &[f64], action: &mut [f64]) -> Result<()> {
        self.check_io(observation, action)?;
        self.complete_handoff()?;
        match self.phase() {
            // Line 5: a ~ π_φ1(·|s)
            Phase::Stochastic => {
                let s = &mut self.s;
                s.eps_row.resize(self.action_dim, 0.0);
                for e in s.eps_row.iter_mut() {
                    *e = self.rng.sample(StandardNormal);
                }
                let out = self.pi.net.forward_row(observation, &mut self.pi.ws_row)?;
                squashed_sample(out, &s.eps_row, self.cfg.log_std_bounds, action);
            }
            // Line 7: a = clip(μ_φ2(s) + ε, a_low, a_high), ε ~ N(0, σ_t²) with σ_t decaying
            Phase::Deterministic => {
                let sigma = self.exploration_noise(self.counters.interactions);
                let z = self.mu.net.forward_row(observation, &mut self.mu.ws_row)?;
                for (a, z) in action.iter_mut().zip(z) {
                    *a = z.tanh();
                }
                for a in action.iter_mut() {
                    let e: f64 = self.rng.sample(StandardNormal);
                    *a = (*a + sigma * e).clamp(-1.0, 1.0);
                }
            }
        }
        Ok(())
    }

    /// One update: Table I, lines 12–30, for the interaction just completed.
    fn update_inner(&mut self, buffer: &dyn ReplayBuffer) -> Result<UpdateStats> {
        let (od, ad, b) = (self.observation_dim, self.action_dim, self.cfg.batch_size);
        let t = self.counters.interactions.saturating_sub(1); // the time-step just completed
        let phase = self.phase_at(t);
        if phase == Phase::Deterministic {
            self.complete_handoff()?;
        }
        let beta = self.temperature(t);
        let (gamma, tau, update) = (self.cfg.gamma, self.cfg.tau, self.counters.updates);

        // Line 13: randomly select a batch B = {(s, a, r, s')} from D (without s' at γ = 0,
        // where nothing reads it: the same draws).
        check_width("Emtd3::update buffer observation_dim", od, buffer.observation_dim())?;
        check_width("Emtd3::update buffer action_dim", ad, buffer.action_dim())?;
        if gamma == 0.0 {
            buffer.sample_without_next(b, &mut self.rng, &mut self.s.batch)?;
        } else {
            buffer.sample(b, &mut self.rng, &mut self.s.batch)?;
        }
        check_batch(&self.s.batch, b, od, ad, gamma != 0.0)?;
        self.s.size(b, ad);

        // Lines 14–18: the target y for the Q-values. With γ = 0 it is the reward itself, and
        // neither a' nor the target networks are needed (nor drawn: the random stream differs
        // from γ > 0's).
        if gamma == 0.0 {
            self.s.y.clear();
            self.s.y.extend_from_slice(&self.s.batch.rewards);
        } else {
            match phase {
                // Line 16: a' ~ π_φ1(·|s'), and its log π_φ1(a'|s') enters the target.
                Phase::Stochastic => self.sample_next_actions_stochastic()?,
                // Line 18: a' = clip(μ_φ2'(s') + clip(ε, −c, c), a_low, a_high) (TD3's target smoothing).
                Phase::Deterministic => self.sample_next_actions_deterministic()?,
            }
            let s = &mut self.s;
            stack(&s.batch.next_observations, &s.actions, od, ad, &mut s.sa);
            let sa_next = MatRef::from_row_major_slice(&s.sa, b, od + ad);
            let entropy_weight = if phase == Phase::Stochastic { beta } else { 0.0 };
            self.critics.targets(sa_next, &s.batch, &s.logp, gamma, entropy_weight, &mut s.y)?;
        }
        let s = &mut self.s;

        // Line 19: one gradient step on 1/|B| Σ (Q_θi(s, a) − y)² for each critic.
        stack(&s.batch.observations, &s.batch.actions, od, ad, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        let (critic_loss, q_mean) = self.critics.fit(sa, &s.y, update)?;

        if !matches!(self.cfg.actor_lr, Schedule::Constant(_)) {
            let lr = self.cfg.actor_lr.value(t).max(0.0);
            self.pi.opt.set_lr(lr)?;
            self.mu.opt.set_lr(lr)?;
        }
        let mut actor_loss = None;
        match phase {
            Phase::Stochastic => {
                // Lines 20–22: one gradient step of π_φ1 on 1/|B| Σ (β log π_φ1(ã|s) − min_i Q_θi(s, ã)),
                // ã = tanh(μ + σ ε) drawn with the reparameterisation trick (see `policy`).
                actor_loss = Some(self.stochastic_actor_step(beta, update)?);
                // Lines 23–24: θ_i' ← (1 − τ) θ_i' + τ θ_i at every step of the warm-up.
                self.polyak_critics(tau)?;
                if self.cfg.algorithm.handoff() == HandOff::TrainDuringWarmup && t.is_multiple_of(self.cfg.policy_delay)
                {
                    self.deterministic_actor_step(update)?;
                    self.polyak_deterministic_actor(tau)?;
                }
            }
            Phase::Deterministic if t.is_multiple_of(self.cfg.policy_delay) => {
                // Lines 26–27: every d-th time-step, μ_φ2 by one gradient step on −1/|B| Σ Q_θ1(s, μ_φ2(s)).
                actor_loss = Some(self.deterministic_actor_step(update)?);
                // Lines 28–30: θ_i' ← (1 − τ) θ_i' + τ θ_i and φ2' ← (1 − τ) φ2' + τ φ2.
                self.polyak_critics(tau)?;
                self.polyak_deterministic_actor(tau)?;
            }
            Phase::Deterministic => {}
        }
        self.counters.updates += 1;
        Ok(UpdateStats {
            critic_loss: Some(critic_loss),
            actor_loss,
            temperature: (phase == Phase::Stochastic).then_some(beta),
            exploration_noise: (phase == Phase::Deterministic).then(|| self.exploration_noise(t)),
            q_mean: Some(q_mean),
        })
    }

    /// Lines 24 and 28: `θi' ← (1 − τ) θi' + τ θi`, where anything reads the critics' targets:
    /// only the target `y` of lines 14–18 does, and with `γ = 0` it is the reward alone, so there
    /// the targets are not averaged (they stay at line 2's copy; the trained networks and every
    /// action are the same, bit for bit).
    fn polyak_critics(&mut self, tau: f64) -> Result<()> {
        if self.cfg.gamma == 0.0 { Ok(()) } else { self.critics.polyak(tau) }
    }

    /// Line 29: `φ2' ← (1 − τ) φ2' + τ φ2`, where anything reads `μ_φ2'`: line 18's target actions
    /// (`γ > 0`) or the answer of [`DeterministicPolicy::Averaged`]. Otherwise skipped, as the
    /// critics' targets are in [`Emtd3::polyak_critics`].
    fn polyak_deterministic_actor(&mut self, tau: f64) -> Result<()> {
        if self.cfg.gamma == 0.0 && self.cfg.deterministic_policy == DeterministicPolicy::Online {
            Ok(())
        } else {
            Ok(self.mu.target.polyak_from(&self.mu.net, tau)?)
        }
    }

    /// Line 16's `a' ~ π_φ1(·|s')` and `log π_φ1(a'|s')` for the batch's next states.
    fn sample_next_actions_stochastic(&mut self) -> Result<()> {
        let (od, ad, b) = (self.observation_dim, self.action_dim, self.cfg.batch_size);
        let s = &mut self.s;
        let next_obs = MatRef::from_row_major_slice(&s.batch.next_observations, b, od);
        self.pi.net.forward(next_obs, &mut self.pi.ws)?;
        let out = self.pi.ws.output();
        for e in s.eps.iter_mut() {
            *e = self.rng.sample(StandardNormal);
        }
        for r in 0..b {
            let (row, eps) = (&out[r * 2 * ad..(r + 1) * 2 * ad], &s.eps[r * ad..(r + 1) * ad]);
            s.logp[r] = squashed_sample(row, eps, self.cfg.log_std_bounds, &mut s.actions[r * ad..(r + 1) * ad]);
        }
        Ok(())
    }

    /// Line 18's smoothed target actions `clip(μ_φ2'(s') + clip(ε, −c, c))` (and `log π = 0`).
    fn sample_next_actions_deterministic(&mut self) -> Result<()> {
        let (od, ad, b) = (self.observation_dim, self.action_dim, self.cfg.batch_size);
        let s = &mut self.s;
        let next_obs = MatRef::from_row_major_slice(&s.batch.next_observations, b, od);
        let out = self.mu.target.forward(next_obs, &mut self.mu.ws)?;
        let (sigma, c) = (self.cfg.target_policy_noise, self.cfg.target_noise_clip);
        for r in 0..b {
            for i in 0..ad {
                let e: f64 = self.rng.sample(StandardNormal);
                s.actions[r * ad + i] = (out[(r, i)].tanh() + (sigma * e).clamp(-c, c)).clamp(-1.0, 1.0);
            }
            s.logp[r] = 0.0;
        }
        Ok(())
    }

    /// Lines 21–22 (and SAC's temperature step). Returns the actor loss.
    fn stochastic_actor_step(&mut self, beta: f64, update: u64) -> Result<f64> {
        for e in self.s.eps.iter_mut() {
            *e = self.rng.sample(StandardNormal);
        }
        let loss = self.stochastic_actor_grad(beta)?;
        descend(update, "stochastic actor (line 22)", loss, &mut self.pi.net, &mut self.pi.opt, &self.pi.grad)?;
        self.counters.stochastic_actor_updates += 1;
        let (ad, b) = (self.action_dim as f64, self.cfg.batch_size as f64);
        if let (Some(t), Temperature::Auto { target_entropy, .. }) =
            (self.learned_temperature.as_mut(), self.cfg.temperature)
        {
            // SAC's J(β) = E[−log β (log π + H̄)]: ∂/∂log β = −mean(log π + H̄).
            let target = target_entropy.unwrap_or(-ad);
            let grad = -self.s.logp.iter().map(|lp| lp + target).sum::<f64>() / b;
            let mut p = [t.log_beta];
            t.optimiser.step(&mut p, &[grad]).map_err(|e| diverged(update, format!("temperature step: {e}")))?;
            t.log_beta = p[0];
        }
        Ok(loss)
    }

    /// `J(π_φ1) = 1/|B| Σ (β log π_φ1(ã|s) − min_i Q_θi(s, ã))` with `ã = tanh(μ + σ ε)` for the
    /// noise `ε` already in the scratch; writes `∂J/∂φ1` into `π_φ1`'s gradient and returns `J`.
    fn stochastic_actor_grad(&mut self, beta: f64) -> Result<f64> {
        let (od, ad, b) = (self.observation_dim, self.action_dim, self.cfg.batch_size);
        let bounds = self.cfg.log_std_bounds;
        let (s, pi) = (&mut self.s, &mut self.pi);
        let obs = MatRef::from_row_major_slice(&s.batch.observations, b, od);
        pi.net.forward(obs, &mut pi.ws)?;
        pi.out.clear();
        pi.out.extend_from_slice(pi.ws.output());
        for r in 0..b {
            let (row, eps) = (&pi.out[r * 2 * ad..(r + 1) * 2 * ad], &s.eps[r * ad..(r + 1) * ad]);
            s.logp[r] = squashed_sample(row, eps, bounds, &mut s.actions[r * ad..(r + 1) * ad]);
        }
        stack(&s.batch.observations, &s.actions, od, ad, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        // min_i Q_θi(s, ã): the gradient flows through the smaller critic, row by row.
        let [c1, c2] = &mut self.critics.q;
        c1.values(sa)?;
        c2.values(sa)?;
        let mut loss = 0.0;
        c1.d_q.resize(b, 0.0);
        c2.d_q.resize(b, 0.0);
        for r in 0..b {
            let first = c1.q[r] <= c2.q[r];
            loss += (beta * s.logp[r] - c1.q[r].min(c2.q[r])) / b as f64;
            c1.d_q[r] = if first { 1.0 } else { 0.0 };
            c2.d_q[r] = if first { 0.0 } else { 1.0 };
        }
        let dq1 = c1.action_grad(od)?;
        for r in 0..b {
            for i in 0..ad {
                s.d_a[r * ad + i] = dq1[(r, i)];
            }
        }
        let dq2 = c2.action_grad(od)?;
        for r in 0..b {
            for i in 0..ad {
                // ∂J/∂ã = −(1/|B|) ∂ min_i Q_θi / ∂ã
                s.d_a[r * ad + i] = -(s.d_a[r * ad + i] + dq2[(r, i)]) / b as f64;
            }
        }
        pi.d_out.resize(b * 2 * ad, 0.0);
        for r in 0..b {
            let row = &pi.out[r * 2 * ad..(r + 1) * 2 * ad];
            let (eps, a, d_a) =
                (&s.eps[r * ad..(r + 1) * ad], &s.actions[r * ad..(r + 1) * ad], &s.d_a[r * ad..(r + 1) * ad]);
            squashed_backward(row, eps, bounds, a, d_a, beta / b as f64, &mut pi.d_out[r * 2 * ad..(r + 1) * 2 * ad]);
        }
        pi.grad.zero();
        pi.net.backward_params(&mut pi.ws, MatRef::from_row_major_slice(&pi.d_out, b, 2 * ad), &mut pi.grad)?;
        Ok(loss)
    }

    /// Line 27: one step of μ_φ2 on −1/|B| Σ Q_θ1(s, μ_φ2(s)) (+ the pre-activation penalty).
    /// Returns the actor loss.
    fn deterministic_actor_step(&mut self, update: u64) -> Result<f64> {
        let loss = self.deterministic_actor_grad()?;
        descend(update, "deterministic actor (line 27)", loss, &mut self.mu.net, &mut self.mu.opt, &self.mu.grad)?;
        self.counters.deterministic_actor_updates += 1;
        Ok(loss)
    }

    /// `J(μ_φ2) = −1/|B| Σ Q_θ1(s, μ_φ2(s)) + λ/|B| Σ_i max(|z_i(s)| − z₀, 0)²` (`μ_φ2 = tanh z`;
    /// `λ, z₀` of [`crate::PreActivationPenalty`], 0 without one) on the batch; writes `∂J/∂φ2`
    /// into `μ_φ2`'s gradient.
    fn deterministic_actor_grad(&mut self) -> Result<f64> {
        let (od, ad, b) = (self.observation_dim, self.action_dim, self.cfg.batch_size);
        let (s, mu) = (&mut self.s, &mut self.mu);
        let obs = MatRef::from_row_major_slice(&s.batch.observations, b, od);
        // μ_φ2(s) = tanh z(s): the squash is applied here so that the pre-activation penalty
        // has an exact gradient even where tanh saturates.
        let z = mu.net.forward(obs, &mut mu.ws)?;
        mu.z.clear();
        for r in 0..b {
            for i in 0..ad {
                mu.z.push(z[(r, i)]);
                s.actions[r * ad + i] = z[(r, i)].tanh();
            }
        }
        stack(&s.batch.observations, &s.actions, od, ad, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        let c1 = &mut self.critics.q[0];
        c1.values(sa)?;
        let (lambda, z0) = self.cfg.pre_activation_penalty.map_or((0.0, 0.0), |p| (p.weight, p.threshold));
        // The hinge h(z) = max(|z| − z₀, 0) sign z: zero inside |z| ≤ z₀, so no bias there.
        let hinge = |z: f64| (z.abs() - z0).max(0.0).copysign(z);
        let penalty = lambda * mu.z.iter().map(|&z| hinge(z) * hinge(z)).sum::<f64>() / b as f64;
        let loss = -c1.q.iter().sum::<f64>() / b as f64 + penalty;
        c1.d_q.clear();
        c1.d_q.resize(b, -1.0 / b as f64);
        let dq = c1.action_grad(od)?;
        for r in 0..b {
            for i in 0..ad {
                // ∂J/∂z = (1 − a²) ∂J/∂a + 2λ h(z)/|B|
                let (k, a) = (r * ad + i, s.actions[r * ad + i]);
                s.d_a[k] = (1.0 - a * a) * dq[(r, i)] + 2.0 * lambda * hinge(mu.z[k]) / b as f64;
            }
        }
        mu.grad.zero();
        mu.net.backward_params(&mut mu.ws, MatRef::from_row_major_slice(&s.d_a, b, ad), &mut mu.grad)?;
        Ok(loss)
    }
}

impl Agent for Emtd3 {
    fn observation_dim(&self) -> usize {
        self.observation_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn act(&mut self, observation: &[f64], mode: ActMode, action: &mut [f64]) -> rl_core::Result<()> {
        match mode {
            ActMode::Explore => self.explore(observation, action),
            ActMode::Deterministic => self.deterministic_action(observation, action),
        }
        .map_err(RlError::from)
    }
    fn observe(&mut self, _: &Transition<'_>) -> rl_core::Result<()> {
        self.counters.interactions += 1;
        Ok(())
    }
    fn update(&mut self, buffer: &dyn ReplayBuffer) -> rl_core::Result<UpdateStats> {
        self.update_inner(buffer).map_err(RlError::from)
    }
}

/// A network with its optimiser, as checkpointed.
///
/// ```
/// use emtd3::{Emtd3, Emtd3Config};
/// use rl_core::Checkpoint;
/// let state = Emtd3::new(Emtd3Config::table_ii_case_i(), 30, 3, 0)?.checkpoint();
/// // The critics and μ_φ2 have Polyak targets; π_φ1 has none.
/// assert!(state.critic_1.target.is_some() && state.stochastic_actor.target.is_none());
/// assert_eq!(state.critic_1.network.sizes, vec![33, 64, 64, 1]);
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkState {
    /// The online network.
    pub network: MlpState,
    /// Its Polyak target, for the networks that have one (`Q_θi'`, `μ_φ2'`). Where nothing reads a
    /// target it is not averaged and stays the copy made at initialisation (and at an
    /// inherit-mean hand-off): the critics' with `γ = 0`, `μ_φ2'` with `γ = 0` and
    /// [`crate::DeterministicPolicy::Online`] (the tuned preset's settings).
    pub target: Option<MlpState>,
    /// Its Adam state.
    pub optimiser: Adam,
}

/// Everything needed to resume an [`Emtd3`] bit-identically, by name.
///
/// ```
/// use emtd3::{Emtd3, Emtd3Config, Emtd3State};
/// use rl_core::{Agent, Checkpoint};
/// let cfg = Emtd3Config::table_ii_case_i();
/// let agent = Emtd3::new(cfg.clone(), 30, 3, 0)?;
/// let text = serde_json::to_string(&agent.checkpoint()).unwrap();      // a file on disk
/// let state: Emtd3State = serde_json::from_str(&text).unwrap();
/// assert_eq!((state.version, state.counters.interactions), (Emtd3State::VERSION, 0));
/// let mut resumed = Emtd3::new(cfg, 30, 3, 99)?;                        // same config, any seed
/// resumed.restore(state)?;
/// assert_eq!(serde_json::to_string(&resumed.checkpoint()).unwrap(), text);
/// // Another configuration is refused.
/// let mut td3 = Emtd3::new(Emtd3Config::table_ii_case_i().with_algorithm(emtd3::Algorithm::Td3), 30, 3, 0)?;
/// assert!(td3.restore(agent.checkpoint()).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Emtd3State {
    /// Format version ([`Emtd3State::VERSION`]).
    pub version: u32,
    /// Hyperparameters; a checkpoint restores only into an agent built with the same ones. To
    /// resume with another `γ` or deterministic policy, first copy each [`NetworkState::network`]
    /// into its `target`: the targets a configuration does not read are not averaged, and stay
    /// at their initial copy.
    pub config: Emtd3Config,
    /// Observation length.
    pub observation_dim: usize,
    /// Action length.
    pub action_dim: usize,
    /// `Q_θ1` and `Q_θ1'`.
    pub critic_1: NetworkState,
    /// `Q_θ2` and `Q_θ2'`.
    pub critic_2: NetworkState,
    /// `π_φ1`.
    pub stochastic_actor: NetworkState,
    /// `μ_φ2` and `μ_φ2'`.
    pub deterministic_actor: NetworkState,
    /// `log β` and its optimiser, when the temperature is learned.
    pub learned_temperature: Option<LearnedTemperature>,
    /// The random stream.
    pub rng: ChaCha8Rng,
    /// Interactions, updates and actor steps.
    pub counters: Counters,
    /// [`HandOff::InheritMean`] has happened.
    pub handed_off: bool,
}

impl Emtd3State {
    /// The current checkpoint format.
    pub const VERSION: u32 = 2;
}

fn bad_checkpoint(m: impl Into<String>) -> Emtd3Error {
    Emtd3Error::BadCheckpoint(m.into())
}

/// Rebuilds `like`'s network from a checkpoint, checking shape and activations.
fn restore_net(what: &str, state: MlpState, like: &Mlp) -> Result<Mlp> {
    let net = Mlp::from_state(state).map_err(|e| bad_checkpoint(format!("{what}: {e}")))?;
    if net.sizes() != like.sizes() || net.activations() != like.activations() {
        return Err(bad_checkpoint(format!(
            "{what} has sizes {:?} and activations {:?}, expected {:?} and {:?}",
            net.sizes(),
            net.activations(),
            like.sizes(),
            like.activations()
        )));
    }
    Ok(net)
}

/// Checks an optimiser state against the network it steps.
fn restore_opt(what: &str, opt: Adam, net: &Mlp) -> Result<Adam> {
    if opt.len() != net.num_params() {
        return Err(bad_checkpoint(format!(
            "{what} optimiser has moments for {} parameters, the network has {}",
            opt.len(),
            net.num_params()
        )));
    }
    Ok(opt)
}

/// `(online, target, optimiser)` of one checkpointed network.
fn restore_parts(what: &str, st: NetworkState, like: &Mlp, with_target: bool) -> Result<(Mlp, Option<Mlp>, Adam)> {
    let net = restore_net(what, st.network, like)?;
    let target = match (st.target, with_target) {
        (Some(t), true) => Some(restore_net(&format!("{what} target"), t, like)?),
        (None, false) => None,
        (Some(_), false) => return Err(bad_checkpoint(format!("{what} has a target network it should not have"))),
        (None, true) => return Err(bad_checkpoint(format!("{what} is missing its target network"))),
    };
    let opt = restore_opt(what, st.optimiser, &net)?;
    Ok((net, target, opt))
}

impl Emtd3 {
    fn restore_checked(&mut self, state: Emtd3State) -> Result<()> {
        if state.version != Emtd3State::VERSION {
            return Err(bad_checkpoint(format!("version {} (expected {})", state.version, Emtd3State::VERSION)));
        }
        if state.config != self.cfg {
            return Err(bad_checkpoint(
                "its configuration differs from this agent's (build the agent with the checkpoint's config)",
            ));
        }
        if (state.observation_dim, state.action_dim) != (self.observation_dim, self.action_dim) {
            return Err(bad_checkpoint(format!(
                "observation/action dims {}/{}, this agent has {}/{}",
                state.observation_dim, state.action_dim, self.observation_dim, self.action_dim
            )));
        }
        let inherit = self.cfg.algorithm.handoff() == HandOff::InheritMean && self.cfg.algorithm.warmup() > 0;
        let c = state.counters;
        let consistent = if state.handed_off {
            inherit && c.interactions >= self.cfg.algorithm.warmup()
        } else {
            // Before the hand-off μ_φ2 has never been trained (it would be overwritten).
            !inherit || c.deterministic_actor_updates == 0
        };
        if !consistent {
            return Err(bad_checkpoint("its hand-off flag contradicts its counters and configuration"));
        }
        let counts = [c.interactions, c.updates, c.stochastic_actor_updates, c.deterministic_actor_updates];
        if let Some(&n) = counts.iter().find(|&&n| n > Counters::MAX) {
            return Err(bad_checkpoint(format!("a counter of {n} (at most Counters::MAX = {})", Counters::MAX)));
        }
        if state.learned_temperature.is_some() != self.learned_temperature.is_some() {
            return Err(bad_checkpoint("the learned temperature does not match the configuration"));
        }
        let mut fresh = self.clone();
        for (i, st) in [state.critic_1, state.critic_2].into_iter().enumerate() {
            let c = &mut fresh.critics.q[i];
            let (net, target, opt) = restore_parts(["critic 1", "critic 2"][i], st, &c.net, true)?;
            (c.net, c.opt) = (net, opt);
            c.target = target.unwrap_or_else(|| c.net.clone());
        }
        let (net, _, opt) = restore_parts("stochastic actor", state.stochastic_actor, &fresh.pi.net, false)?;
        (fresh.pi.net, fresh.pi.opt) = (net, opt);
        let (net, target, opt) = restore_parts("deterministic actor", state.deterministic_actor, &fresh.mu.net, true)?;
        fresh.mu.target = target.unwrap_or_else(|| net.clone());
        (fresh.mu.net, fresh.mu.opt) = (net, opt);
        if let Some(t) = &state.learned_temperature
            && (t.optimiser.len() != 1 || !t.log_beta.is_finite())
        {
            return Err(bad_checkpoint("the learned temperature's state is malformed"));
        }
        fresh.learned_temperature = state.learned_temperature;
        fresh.rng = state.rng;
        fresh.counters = state.counters;
        fresh.handed_off = state.handed_off;
        *self = fresh;
        Ok(())
    }
}

impl Checkpoint for Emtd3 {
    type State = Emtd3State;

    fn checkpoint(&self) -> Emtd3State {
        let [c1, c2] = &self.critics.q;
        let critic = |c: &Critic| NetworkState {
            network: c.net.state(),
            target: Some(c.target.state()),
            optimiser: c.opt.clone(),
        };
        Emtd3State {
            version: Emtd3State::VERSION,
            config: self.cfg.clone(),
            observation_dim: self.observation_dim,
            action_dim: self.action_dim,
            critic_1: critic(c1),
            critic_2: critic(c2),
            stochastic_actor: NetworkState {
                network: self.pi.net.state(),
                target: None,
                optimiser: self.pi.opt.clone(),
            },
            deterministic_actor: NetworkState {
                network: self.mu.net.state(),
                target: Some(self.mu.target.state()),
                optimiser: self.mu.opt.clone(),
            },
            learned_temperature: self.learned_temperature.clone(),
            rng: self.rng.clone(),
            counters: self.counters,
            handed_off: self.handed_off,
        }
    }

    /// Restores a checkpoint of an agent with the same configuration and dimensions; anything
    /// else is [`Emtd3Error::BadCheckpoint`] (through [`RlError::Agent`]) and leaves `self` as it was.
    fn restore(&mut self, state: Emtd3State) -> rl_core::Result<()> {
        self.restore_checked(state).map_err(RlError::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Algorithm;
    use crate::config::PreActivationPenalty;
    use rl_core::UniformReplay;

    /// A buffer of 20 random transitions.
    fn filled_buffer(od: usize, ad: usize, rng: &mut ChaCha8Rng) -> UniformReplay {
        let mut buf = UniformReplay::new(50, od, ad).unwrap();
        for _ in 0..20 {
            let o: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f64> = (0..ad).map(|_| rng.random_range(-0.9..0.9)).collect();
            let n: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
            let reward = rng.random_range(-1.0..0.0);
            buf.push(Transition { observation: &o, action: &a, reward, next_observation: &n, terminated: false })
                .unwrap();
        }
        buf
    }

    /// An agent with a filled buffer and a sampled batch in its scratch.
    fn setup(algorithm: Algorithm) -> Emtd3 {
        let cfg = Emtd3Config {
            hidden: vec![8, 7],
            batch_size: 5,
            ..Emtd3Config::table_ii_case_i().with_algorithm(algorithm)
        };
        let (od, ad) = (4, 2);
        let mut agent = Emtd3::new(cfg, od, ad, 3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let buf = filled_buffer(od, ad, &mut rng);
        let b = agent.cfg.batch_size;
        buf.sample(b, &mut rng, &mut agent.s.batch).unwrap();
        agent.s.size(b, ad);
        agent.s.eps = (0..b * ad).map(|_| rng.sample(StandardNormal)).collect();
        agent.s.y = (0..b).map(|_| rng.random_range(-2.0..0.0)).collect();
        agent
    }

    #[test]
    fn at_gamma_zero_the_target_is_the_old_formula_without_the_target_networks() {
        for algorithm in [Algorithm::Td3, Algorithm::Sac] {
            let cfg = Emtd3Config {
                hidden: vec![8, 7],
                batch_size: 5,
                gamma: 0.0,
                ..Emtd3Config::table_ii_case_i().with_algorithm(algorithm)
            };
            let (od, ad, b) = (4, 2, 5);
            let mut agent = Emtd3::new(cfg, od, ad, 3).unwrap();
            let buf = filled_buffer(od, ad, &mut ChaCha8Rng::seed_from_u64(9));
            let mut old = agent.clone();
            agent.update_inner(&buf).unwrap();
            // The full formula, y = r + γ(1 − done)(min Q' − β log π), on the same batch.
            buf.sample(b, &mut old.rng, &mut old.s.batch).unwrap();
            old.s.size(b, ad);
            let phase = old.phase_at(0);
            let beta = if phase == Phase::Stochastic { old.temperature(0) } else { 0.0 };
            match phase {
                Phase::Stochastic => old.sample_next_actions_stochastic().unwrap(),
                Phase::Deterministic => old.sample_next_actions_deterministic().unwrap(),
            }
            let s = &mut old.s;
            stack(&s.batch.next_observations, &s.actions, od, ad, &mut s.sa);
            let sa_next = MatRef::from_row_major_slice(&s.sa, b, od + ad);
            old.critics.targets(sa_next, &s.batch, &s.logp, 0.0, beta, &mut s.y).unwrap();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(agent.s.batch.rewards, old.s.batch.rewards, "{algorithm:?}: the same batch");
            assert_eq!(bits(&agent.s.y), bits(&old.s.y), "{algorithm:?}");
            assert_eq!(bits(&agent.s.y), bits(&agent.s.batch.rewards));
        }
    }

    fn check(
        agent: &Emtd3,
        params: &[f64],
        grad: &[f64],
        set: impl Fn(&mut Emtd3, &[f64]),
        loss: impl Fn(&mut Emtd3) -> f64,
    ) {
        let f = |p: &[f64]| {
            let mut a = agent.clone();
            set(&mut a, p);
            loss(&mut a)
        };
        let r = nn_lite::gradcheck(f, params, grad, 1e-6, 1e-4).unwrap();
        assert!(r.max_rel_error < 1e-6, "{r:?}");
    }

    /// The critic loss of critic 1 on the batch's `[s | a]` and the scratch targets.
    fn critic_loss(a: &mut Emtd3) -> f64 {
        let s = &mut a.s;
        stack(&s.batch.observations, &s.batch.actions, 4, 2, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, 5, 6);
        a.critics.q[0].loss_grad(sa, &s.y).unwrap().0
    }

    #[test]
    fn critic_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Td3);
        critic_loss(&mut agent);
        let g = agent.critics.q[0].grad.clone();
        check(
            &agent,
            agent.critics.q[0].net.params(),
            g.as_slice(),
            |a, p| a.critics.q[0].net.params_mut().copy_from_slice(p),
            critic_loss,
        );
    }

    #[test]
    fn stochastic_actor_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Sac);
        agent.stochastic_actor_grad(1.3).unwrap();
        let g = agent.pi.grad.clone();
        check(
            &agent,
            agent.pi.net.params(),
            g.as_slice(),
            |a, p| a.pi.net.params_mut().copy_from_slice(p),
            |a| a.stochastic_actor_grad(1.3).unwrap(),
        );
    }

    #[test]
    fn deterministic_actor_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Td3);
        // With the pre-activation hinge active on some entries.
        agent.cfg.pre_activation_penalty = Some(PreActivationPenalty { weight: 0.7, threshold: 0.05 });
        agent.deterministic_actor_grad().unwrap();
        let g = agent.mu.grad.clone();
        check(
            &agent,
            agent.mu.net.params(),
            g.as_slice(),
            |a, p| a.mu.net.params_mut().copy_from_slice(p),
            |a| a.deterministic_actor_grad().unwrap(),
        );
    }
}
