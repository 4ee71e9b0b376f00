//! The EMTD3 agent (and, with the same code, TD3 and SAC).

use faer::MatRef;
use nn_lite::{Activation, Adam, AdamConfig, Gradients, Mlp, MlpConfig, MlpState, Workspace};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rl_core::{ActMode, Agent, Batch, Checkpoint, ReplayBuffer, RlError, Transition, UpdateStats};
use serde::{Deserialize, Serialize};

use crate::config::{Algorithm, DeterministicPolicy, Emtd3Config, HandOff, Temperature};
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

/// Buffers of one update, sized once (nothing here is part of the agent's state).
#[derive(Debug, Clone, Default)]
struct Scratch {
    batch: Batch,
    sa: Vec<f64>,
    eps: Vec<f64>,
    actions: Vec<f64>,
    logp: Vec<f64>,
    y: Vec<f64>,
    q1: Vec<f64>,
    q2: Vec<f64>,
    d_q1: Vec<f64>,
    d_q2: Vec<f64>,
    d_a: Vec<f64>,
    d_actor: Vec<f64>,
    pi_out: Vec<f64>,
    eps_row: Vec<f64>,
    g_q1: Option<Gradients>,
    g_q2: Option<Gradients>,
    g_pi: Option<Gradients>,
    g_mu: Option<Gradients>,
    ws_q1: Workspace,
    ws_q2: Workspace,
    ws_pi: Workspace,
    ws_mu: Workspace,
    ws_row: Workspace,
}

/// EMTD3: twin critics `Q_θ1, Q_θ2` with Polyak targets `Q_θ1', Q_θ2'` shared by a
/// tanh-squashed Gaussian actor `π_φ1` (the warm-up) and a deterministic actor `μ_φ2` with
/// target `μ_φ2'` (afterwards). [`Algorithm::Td3`] skips the warm-up; [`Algorithm::Sac`] never
/// leaves it. Actions are in `[-1, 1]^d`.
///
/// The update is Table I of the paper; each of its lines is marked in [`Agent::update`]'s code.
///
/// ```
/// use emtd3::{Emtd3, Emtd3Config, Phase};
/// use rl_core::{ActMode, Agent};
/// let mut agent = Emtd3::new(Emtd3Config::case_i(), 30, 3, 0)?;
/// assert_eq!(agent.phase(), Phase::Stochastic);
/// let mut a = [0.0; 3];
/// agent.act(&[0.0; 30], ActMode::Explore, &mut a)?;
/// assert!(a.iter().all(|v| v.abs() <= 1.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct Emtd3 {
    cfg: Emtd3Config,
    obs_dim: usize,
    act_dim: usize,
    q1: Mlp,
    q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    q1_opt: Adam,
    q2_opt: Adam,
    pi: Mlp,
    pi_opt: Adam,
    mu: Mlp,
    mu_target: Mlp,
    mu_opt: Adam,
    log_beta: f64,
    beta_opt: Option<Adam>,
    rng: ChaCha8Rng,
    observed: u64,
    updates: u64,
    inherited: bool,
    stochastic_actor_updates: u64,
    deterministic_actor_updates: u64,
    s: Scratch,
}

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
fn descend(update: u64, what: &str, loss: f64, net: &mut Mlp, opt: &mut Adam, grads: Option<&Gradients>) -> Result<()> {
    if !loss.is_finite() {
        return Err(diverged(update, format!("{what}: loss = {loss}")));
    }
    if let Some(g) = grads {
        opt.step_mlp(net, g).map_err(|e| diverged(update, format!("{what}: {e}")))?;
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

impl Emtd3 {
    /// A new agent for `obs_dim`-long observations and `act_dim` actions, seeded.
    pub fn new(cfg: Emtd3Config, obs_dim: usize, act_dim: usize, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if obs_dim == 0 || act_dim == 0 {
            return Err(Emtd3Error::InvalidConfig {
                what: "obs_dim / act_dim",
                value: obs_dim.min(act_dim) as f64,
                expected: ">= 1",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let critic = MlpConfig::new(&sizes(obs_dim + act_dim, &cfg.hidden, 1)).hidden(cfg.critic_activation);
        // Line 1: θ1, θ2, φ1, φ2 initialised (PyTorch's default init, seeded).
        let q1 = critic.build(rng.next_u64())?;
        let q2 = critic.build(rng.next_u64())?;
        let pi = MlpConfig::new(&sizes(obs_dim, &cfg.hidden, 2 * act_dim))
            .hidden(cfg.actor_activation)
            .build(rng.next_u64())?;
        let mu = MlpConfig::new(&sizes(obs_dim, &cfg.hidden, act_dim))
            .hidden(cfg.actor_activation)
            .output(Activation::Identity)
            .build(rng.next_u64())?;
        let critic_adam = AdamConfig::new(cfg.critic_lr);
        let actor_adam = AdamConfig::new(cfg.actor_lr);
        let (log_beta, beta_opt) = match cfg.temperature {
            Temperature::Scheduled(s) => (s.value(0).max(f64::MIN_POSITIVE).ln(), None),
            Temperature::Auto { initial, lr, .. } => (initial.ln(), Some(Adam::new(AdamConfig::new(lr), 1)?)),
        };
        Ok(Self {
            q1_opt: Adam::for_mlp(critic_adam, &q1)?,
            q2_opt: Adam::for_mlp(critic_adam, &q2)?,
            pi_opt: Adam::for_mlp(actor_adam, &pi)?,
            mu_opt: Adam::for_mlp(actor_adam, &mu)?,
            // Line 2: θ1' ← θ1, θ2' ← θ2, φ2' ← φ2. (Table I also lists φ1', which no line uses.)
            q1_target: q1.clone(),
            q2_target: q2.clone(),
            mu_target: mu.clone(),
            q1,
            q2,
            pi,
            mu,
            log_beta,
            beta_opt,
            rng,
            observed: 0,
            updates: 0,
            inherited: false,
            stochastic_actor_updates: 0,
            deterministic_actor_updates: 0,
            obs_dim,
            act_dim,
            cfg,
            s: Scratch::default(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &Emtd3Config {
        &self.cfg
    }
    /// Interactions observed so far (Table I's time-step of the next action).
    pub fn interactions(&self) -> u64 {
        self.observed
    }
    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }
    /// Updates of `π_φ1` done.
    pub fn stochastic_actor_updates(&self) -> u64 {
        self.stochastic_actor_updates
    }
    /// Updates of `μ_φ2` done (every `policy_delay` time-steps after the warm-up).
    pub fn deterministic_actor_updates(&self) -> u64 {
        self.deterministic_actor_updates
    }

    fn phase_at(&self, timestep: u64) -> Phase {
        if timestep < self.cfg.effective_warmup() { Phase::Stochastic } else { Phase::Deterministic }
    }

    /// The phase of the next action (time-step = interactions observed).
    pub fn phase(&self) -> Phase {
        self.phase_at(self.observed)
    }

    /// The temperature `β` at a time-step.
    pub fn temperature(&self, timestep: u64) -> f64 {
        match self.cfg.temperature {
            Temperature::Scheduled(s) => s.value(timestep),
            Temperature::Auto { .. } => self.log_beta.exp(),
        }
    }

    /// The exploration-noise std at a time-step of the deterministic phase.
    pub fn exploration_noise(&self, timestep: u64) -> f64 {
        let warm = match self.cfg.algorithm {
            Algorithm::Emtd3 => self.cfg.warmup_steps,
            _ => 0,
        };
        self.cfg.exploration_noise.value(timestep.saturating_sub(warm))
    }

    /// [`HandOff::InheritMean`]: copies the stochastic actor's mean into `μ_φ2` and `μ_φ2'` once,
    /// at the first use of the deterministic phase.
    fn ensure_handoff(&mut self) -> Result<()> {
        if self.cfg.handoff != HandOff::InheritMean || self.inherited || self.cfg.effective_warmup() == 0 {
            return Ok(());
        }
        // Same hidden layers; the output layer keeps the first `act_dim` rows (the means).
        let (h, ad) = (self.cfg.hidden.last().copied().unwrap_or(self.obs_dim), self.act_dim);
        let prefix = self.mu.num_params() - (ad * h + ad);
        let (src, dst) = (self.pi.params(), self.mu.params_mut());
        dst[..prefix].copy_from_slice(&src[..prefix]);
        dst[prefix..prefix + ad * h].copy_from_slice(&src[prefix..prefix + ad * h]);
        dst[prefix + ad * h..].copy_from_slice(&src[prefix + 2 * ad * h..prefix + 2 * ad * h + ad]);
        self.mu_target.copy_from(&self.mu)?;
        self.inherited = true;
        Ok(())
    }

    /// The deterministic policy at `observation`: `tanh μ_φ1(s)` (the stochastic actor's mean)
    /// during the warm-up, `μ_φ2(s)` afterwards.
    pub fn deterministic_action(&mut self, observation: &[f64], action: &mut [f64]) -> Result<()> {
        let d = self.act_dim;
        match self.begin_act(observation, action)? {
            Phase::Stochastic => {
                let out = self.pi.forward_row(observation, &mut self.s.ws_row)?;
                for i in 0..d {
                    action[i] = out[i].tanh();
                }
            }
            Phase::Deterministic => {
                let net = match self.cfg.deterministic_policy {
                    DeterministicPolicy::Online => &self.mu,
                    DeterministicPolicy::Averaged => &self.mu_target,
                };
                let z = net.forward_row(observation, &mut self.s.ws_row)?;
                for i in 0..d {
                    action[i] = z[i].tanh();
                }
            }
        }
        Ok(())
    }

    /// Checks an act call's inputs, performs a pending hand-off, and returns the acting phase.
    fn begin_act(&mut self, observation: &[f64], action: &[f64]) -> Result<Phase> {
        self.check_io(observation, action)?;
        let phase = self.phase();
        if phase == Phase::Deterministic {
            self.ensure_handoff()?;
        }
        Ok(phase)
    }

    fn check_io(&self, observation: &[f64], action: &[f64]) -> Result<()> {
        if observation.len() != self.obs_dim || action.len() != self.act_dim {
            return Err(RlError::Length {
                context: "Emtd3::act observation/action",
                expected: self.obs_dim + self.act_dim,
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
        let d = self.act_dim;
        match self.begin_act(observation, action)? {
            // Line 5: a ~ π_φ1(·|s)
            Phase::Stochastic => {
                let s = &mut self.s;
                s.eps_row.resize(d, 0.0);
                for e in s.eps_row.iter_mut() {
                    *e = self.rng.sample(StandardNormal);
                }
                let out = self.pi.forward_row(observation, &mut s.ws_row)?;
                squashed_sample(out, &s.eps_row, self.cfg.log_std_bounds, action);
            }
            // Line 7: a = clip(μ_φ2(s) + ε, a_low, a_high), ε ~ N(0, σ_t²) with σ_t decaying
            Phase::Deterministic => {
                let sigma = self.exploration_noise(self.observed);
                let z = self.mu.forward_row(observation, &mut self.s.ws_row)?;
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

    /// One update: Table I, lines 12–30.
    fn update_inner(&mut self, buffer: &dyn ReplayBuffer) -> Result<UpdateStats> {
        let (od, ad, b) = (self.obs_dim, self.act_dim, self.cfg.batch_size);
        let timestep = self.observed.saturating_sub(1); // the interaction just completed
        let phase = self.phase_at(timestep);
        if phase == Phase::Deterministic {
            self.ensure_handoff()?;
        }
        let beta = self.temperature(timestep);
        let gamma = self.cfg.gamma;
        let update = self.updates;
        let s = &mut self.s;

        // Line 13: randomly select a batch B = {(s, a, r, s')} from D.
        buffer.sample(b, &mut self.rng, &mut s.batch)?;
        s.eps.resize(b * ad, 0.0);
        s.actions.resize(b * ad, 0.0);
        s.logp.resize(b, 0.0);
        s.y.resize(b, 0.0);
        s.d_q1.resize(b, 0.0);
        s.d_q2.resize(b, 0.0);
        s.d_a.resize(b * ad, 0.0);
        s.d_actor.resize(b * 2 * ad, 0.0);

        // Lines 14–18: the target for the Q-value.
        let next_obs = MatRef::from_row_major_slice(&s.batch.next_observations, b, od);
        match phase {
            Phase::Stochastic => {
                // Line 16: a' ~ π_φ1(·|s'); its log π_φ1(a'|s') enters the target.
                self.pi.forward(next_obs, &mut s.ws_pi)?;
                let out = s.ws_pi.output();
                for e in s.eps.iter_mut() {
                    *e = self.rng.sample(StandardNormal);
                }
                for r in 0..b {
                    let row = &out[r * 2 * ad..(r + 1) * 2 * ad];
                    s.logp[r] = squashed_sample(
                        row,
                        &s.eps[r * ad..(r + 1) * ad],
                        self.cfg.log_std_bounds,
                        &mut s.actions[r * ad..(r + 1) * ad],
                    );
                }
            }
            Phase::Deterministic => {
                // Line 18: a' = clip(μ_φ2'(s') + clip(ε, −c, c), a_low, a_high) (TD3's target smoothing).
                let out = self.mu_target.forward(next_obs, &mut s.ws_mu)?;
                let (sigma, c) = (self.cfg.target_policy_noise, self.cfg.target_noise_clip);
                for r in 0..b {
                    for i in 0..ad {
                        let e: f64 = self.rng.sample(StandardNormal);
                        s.actions[r * ad + i] = (out[(r, i)].tanh() + (sigma * e).clamp(-c, c)).clamp(-1.0, 1.0);
                    }
                    s.logp[r] = 0.0;
                }
            }
        }
        stack(&s.batch.next_observations, &s.actions, od, ad, &mut s.sa);
        let sa_next = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        s.q1.resize(b, 0.0);
        s.q2.resize(b, 0.0);
        {
            let t1 = self.q1_target.forward(sa_next, &mut s.ws_q1)?;
            for r in 0..b {
                s.q1[r] = t1[(r, 0)];
            }
        }
        let t2 = self.q2_target.forward(sa_next, &mut s.ws_q2)?;
        let entropy_weight = if phase == Phase::Stochastic { beta } else { 0.0 };
        for r in 0..b {
            // y = r + γ (min_i Q_θi'(s', a') − β log π_φ1(a'|s')), not bootstrapped past a terminal s'.
            let min_q = s.q1[r].min(t2[(r, 0)]);
            s.y[r] = s.batch.rewards[r] + gamma * (1.0 - s.batch.dones[r]) * (min_q - entropy_weight * s.logp[r]);
        }

        // Line 19: one gradient step on 1/|B| Σ (Q_θi(s, a) − y)² for each critic.
        stack(&s.batch.observations, &s.batch.actions, od, ad, &mut s.sa);
        let (loss1, mean1) = self.critic_grad(0)?;
        let (loss2, mean2) = self.critic_grad(1)?;
        descend(update, "critic 1 (line 19)", loss1, &mut self.q1, &mut self.q1_opt, self.s.g_q1.as_ref())?;
        descend(update, "critic 2 (line 19)", loss2, &mut self.q2, &mut self.q2_opt, self.s.g_q2.as_ref())?;
        let (critic_loss, q_mean) = ((loss1 + loss2) / 2.0, (mean1 + mean2) / 2.0);

        if let Some(sch) = self.cfg.actor_lr_schedule {
            let lr = sch.value(timestep).max(0.0);
            self.pi_opt.set_lr(lr)?;
            self.mu_opt.set_lr(lr)?;
        }
        let mut actor_loss = None;
        match phase {
            Phase::Stochastic => {
                // Lines 20–22: one gradient step of π_φ1 on 1/|B| Σ (β log π_φ1(ã|s) − min_i Q_θi(s, ã)),
                // ã = tanh(μ + σ ε) drawn with the reparameterisation trick (see `policy`).
                actor_loss = Some(self.stochastic_actor_step(beta, update)?);
                // Lines 23–24: θ_i' ← (1 − τ) θ_i' + τ θ_i at every step of the warm-up.
                self.q1_target.polyak_from(&self.q1, self.cfg.tau)?;
                self.q2_target.polyak_from(&self.q2, self.cfg.tau)?;
                if self.cfg.handoff == HandOff::TrainDuringWarmup && timestep.is_multiple_of(self.cfg.policy_delay) {
                    self.deterministic_actor_step(update)?;
                    self.mu_target.polyak_from(&self.mu, self.cfg.tau)?;
                }
            }
            Phase::Deterministic if timestep.is_multiple_of(self.cfg.policy_delay) => {
                // Lines 26–27: every d-th time-step, μ_φ2 by one gradient step on −1/|B| Σ Q_θ1(s, μ_φ2(s)).
                actor_loss = Some(self.deterministic_actor_step(update)?);
                // Lines 28–30: θ_i' ← (1 − τ) θ_i' + τ θ_i and φ2' ← (1 − τ) φ2' + τ φ2.
                self.q1_target.polyak_from(&self.q1, self.cfg.tau)?;
                self.q2_target.polyak_from(&self.q2, self.cfg.tau)?;
                self.mu_target.polyak_from(&self.mu, self.cfg.tau)?;
            }
            Phase::Deterministic => {}
        }
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss: Some(critic_loss),
            actor_loss,
            temperature: (phase == Phase::Stochastic).then_some(beta),
            exploration_noise: (phase == Phase::Deterministic).then(|| self.exploration_noise(timestep)),
            q_mean: Some(q_mean),
        })
    }

    /// Critic `i`'s loss `1/|B| Σ (Q_θi(s, a) − y)²` on the stacked batch `[s | a]` and the targets
    /// in the scratch, with its gradient written into the scratch. Returns `(loss, mean Q)`.
    fn critic_grad(&mut self, i: usize) -> Result<(f64, f64)> {
        let (od, ad, b) = (self.obs_dim, self.act_dim, self.cfg.batch_size);
        let s = &mut self.s;
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        let (net, ws, d, g) = if i == 0 {
            (&self.q1, &mut s.ws_q1, &mut s.d_q1, &mut s.g_q1)
        } else {
            (&self.q2, &mut s.ws_q2, &mut s.d_q2, &mut s.g_q2)
        };
        let q = net.forward(sa, ws)?;
        let (mut loss, mut mean) = (0.0, 0.0);
        for r in 0..b {
            let err = q[(r, 0)] - s.y[r];
            loss += err * err / b as f64;
            mean += q[(r, 0)] / b as f64;
            d[r] = 2.0 * err / b as f64;
        }
        let g = g.get_or_insert_with(|| net.zero_grad());
        g.zero();
        net.backward_params(ws, MatRef::from_row_major_slice(d, b, 1), g)?;
        Ok((loss, mean))
    }

    /// Lines 21–22 (and SAC's temperature step). Returns the actor loss.
    fn stochastic_actor_step(&mut self, beta: f64, update: u64) -> Result<f64> {
        for e in self.s.eps.iter_mut() {
            *e = self.rng.sample(StandardNormal);
        }
        let loss = self.stochastic_actor_grad(beta)?;
        descend(update, "stochastic actor (line 22)", loss, &mut self.pi, &mut self.pi_opt, self.s.g_pi.as_ref())?;
        self.stochastic_actor_updates += 1;
        let (ad, b) = (self.act_dim as f64, self.cfg.batch_size as f64);
        if let (Some(opt), Temperature::Auto { target_entropy, .. }) = (self.beta_opt.as_mut(), self.cfg.temperature) {
            // SAC's J(β) = E[−log β (log π + H̄)]: ∂/∂log β = −mean(log π + H̄).
            let target = target_entropy.unwrap_or(-ad);
            let grad = -self.s.logp.iter().map(|lp| lp + target).sum::<f64>() / b;
            let mut p = [self.log_beta];
            opt.step(&mut p, &[grad]).map_err(|e| diverged(update, format!("temperature step: {e}")))?;
            self.log_beta = p[0];
        }
        Ok(loss)
    }

    /// `J(π_φ1) = 1/|B| Σ (β log π_φ1(ã|s) − min_i Q_θi(s, ã))` with `ã = tanh(μ + σ ε)` for the
    /// noise `ε` already in the scratch; writes `∂J/∂φ1` into the scratch and returns `J`.
    fn stochastic_actor_grad(&mut self, beta: f64) -> Result<f64> {
        let (od, ad, b) = (self.obs_dim, self.act_dim, self.cfg.batch_size);
        let bounds = self.cfg.log_std_bounds;
        let s = &mut self.s;
        let obs = MatRef::from_row_major_slice(&s.batch.observations, b, od);
        self.pi.forward(obs, &mut s.ws_pi)?;
        s.pi_out.clear();
        s.pi_out.extend_from_slice(s.ws_pi.output());
        for r in 0..b {
            let row = &s.pi_out[r * 2 * ad..(r + 1) * 2 * ad];
            s.logp[r] =
                squashed_sample(row, &s.eps[r * ad..(r + 1) * ad], bounds, &mut s.actions[r * ad..(r + 1) * ad]);
        }
        stack(&s.batch.observations, &s.actions, od, ad, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        // min_i Q_θi(s, ã): the gradient flows through the smaller critic, row by row.
        let q1 = self.q1.forward(sa, &mut s.ws_q1)?;
        for r in 0..b {
            s.q1[r] = q1[(r, 0)];
        }
        let q2 = self.q2.forward(sa, &mut s.ws_q2)?;
        for r in 0..b {
            s.q2[r] = q2[(r, 0)];
        }
        let mut loss = 0.0;
        for r in 0..b {
            let first = s.q1[r] <= s.q2[r];
            loss += (beta * s.logp[r] - s.q1[r].min(s.q2[r])) / b as f64;
            s.d_q1[r] = if first { 1.0 } else { 0.0 };
            s.d_q2[r] = if first { 0.0 } else { 1.0 };
        }
        let dq1 = self.q1.backward(&mut s.ws_q1, MatRef::from_row_major_slice(&s.d_q1, b, 1), None)?;
        for r in 0..b {
            for i in 0..ad {
                s.d_a[r * ad + i] = dq1[(r, od + i)];
            }
        }
        let dq2 = self.q2.backward(&mut s.ws_q2, MatRef::from_row_major_slice(&s.d_q2, b, 1), None)?;
        for r in 0..b {
            for i in 0..ad {
                // ∂J/∂ã = −(1/|B|) ∂ min_i Q_θi / ∂ã
                s.d_a[r * ad + i] = -(s.d_a[r * ad + i] + dq2[(r, od + i)]) / b as f64;
            }
        }
        for r in 0..b {
            let row = &s.pi_out[r * 2 * ad..(r + 1) * 2 * ad];
            let (eps, a, d_a) =
                (&s.eps[r * ad..(r + 1) * ad], &s.actions[r * ad..(r + 1) * ad], &s.d_a[r * ad..(r + 1) * ad]);
            squashed_backward(row, eps, bounds, a, d_a, beta / b as f64, &mut s.d_actor[r * 2 * ad..(r + 1) * 2 * ad]);
        }
        let g = s.g_pi.get_or_insert_with(|| self.pi.zero_grad());
        g.zero();
        self.pi.backward_params(&mut s.ws_pi, MatRef::from_row_major_slice(&s.d_actor, b, 2 * ad), g)?;
        Ok(loss)
    }

    /// Line 27: one step of μ_φ2 on −1/|B| Σ Q_θ1(s, μ_φ2(s)). Returns the actor loss.
    fn deterministic_actor_step(&mut self, update: u64) -> Result<f64> {
        let loss = self.deterministic_actor_grad()?;
        descend(update, "deterministic actor (line 27)", loss, &mut self.mu, &mut self.mu_opt, self.s.g_mu.as_ref())?;
        self.deterministic_actor_updates += 1;
        Ok(loss)
    }

    /// `J(μ_φ2) = −1/|B| Σ Q_θ1(s, μ_φ2(s)) + λ/|B| Σ_i max(|z_i(s)| − z₀, 0)²` (`μ_φ2 = tanh z`;
    /// `λ` = `pre_activation_penalty`, 0 in the paper's presets; `z₀` =
    /// `pre_activation_threshold`) on the batch; writes `∂J/∂φ2` into the scratch.
    fn deterministic_actor_grad(&mut self) -> Result<f64> {
        let (od, ad, b) = (self.obs_dim, self.act_dim, self.cfg.batch_size);
        let s = &mut self.s;
        let obs = MatRef::from_row_major_slice(&s.batch.observations, b, od);
        // μ_φ2(s) = tanh z(s): the squash is applied here so that the pre-activation penalty
        // λ/|B| Σ ‖z‖² has an exact gradient even where tanh saturates.
        let z = self.mu.forward(obs, &mut s.ws_mu)?;
        s.pi_out.clear();
        for r in 0..b {
            for i in 0..ad {
                s.pi_out.push(z[(r, i)]);
                s.actions[r * ad + i] = z[(r, i)].tanh();
            }
        }
        stack(&s.batch.observations, &s.actions, od, ad, &mut s.sa);
        let sa = MatRef::from_row_major_slice(&s.sa, b, od + ad);
        let q = self.q1.forward(sa, &mut s.ws_q1)?;
        let (lambda, z0) = (self.cfg.pre_activation_penalty, self.cfg.pre_activation_threshold);
        // The hinge h(z) = max(|z| − z₀, 0) sign z: zero inside |z| ≤ z₀, so no bias there.
        let hinge = |z: f64| (z.abs() - z0).max(0.0).copysign(z);
        let penalty = lambda * s.pi_out.iter().map(|&z| hinge(z) * hinge(z)).sum::<f64>() / b as f64;
        let loss = -(0..b).map(|r| q[(r, 0)]).sum::<f64>() / b as f64 + penalty;
        s.d_q1.fill(-1.0 / b as f64);
        let dq = self.q1.backward(&mut s.ws_q1, MatRef::from_row_major_slice(&s.d_q1, b, 1), None)?;
        for r in 0..b {
            for i in 0..ad {
                // ∂J/∂z = (1 − a²) ∂J/∂a + 2λ h(z)/|B|
                let (k, a) = (r * ad + i, s.actions[r * ad + i]);
                s.d_a[k] = (1.0 - a * a) * dq[(r, od + i)] + 2.0 * lambda * hinge(s.pi_out[k]) / b as f64;
            }
        }
        let g = s.g_mu.get_or_insert_with(|| self.mu.zero_grad());
        g.zero();
        self.mu.backward_params(&mut s.ws_mu, MatRef::from_row_major_slice(&s.d_a, b, ad), g)?;
        Ok(loss)
    }
}

impl Agent for Emtd3 {
    fn observation_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.act_dim
    }
    fn act(&mut self, observation: &[f64], mode: ActMode, action: &mut [f64]) -> rl_core::Result<()> {
        match mode {
            ActMode::Explore => self.explore(observation, action),
            ActMode::Deterministic => self.deterministic_action(observation, action),
        }
        .map_err(RlError::from)
    }
    fn observe(&mut self, _: &Transition<'_>) -> rl_core::Result<()> {
        self.observed += 1;
        Ok(())
    }
    fn update(&mut self, buffer: &dyn ReplayBuffer) -> rl_core::Result<UpdateStats> {
        self.update_inner(buffer).map_err(RlError::from)
    }
}

/// Everything needed to resume an [`Emtd3`] bit-identically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Emtd3State {
    /// Format version.
    pub version: u32,
    /// Hyperparameters.
    pub config: Emtd3Config,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// `[θ1, θ2, θ1', θ2', φ1, φ2, φ2']`.
    pub networks: Vec<MlpState>,
    /// Adam states of `[θ1, θ2, φ1, φ2]`.
    pub optimisers: Vec<Adam>,
    /// `log β` and its optimiser (automatic temperature).
    pub log_beta: f64,
    /// The temperature's optimiser.
    pub beta_opt: Option<Adam>,
    /// The random stream.
    pub rng: ChaCha8Rng,
    /// `[observed, updates, stochastic actor updates, deterministic actor updates]`.
    pub counters: [u64; 4],
    /// [`HandOff::InheritMean`] has happened.
    #[serde(default)]
    pub inherited: bool,
}

impl Checkpoint for Emtd3 {
    type State = Emtd3State;

    fn checkpoint(&self) -> Emtd3State {
        Emtd3State {
            version: 1,
            config: self.cfg.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            networks: [&self.q1, &self.q2, &self.q1_target, &self.q2_target, &self.pi, &self.mu, &self.mu_target]
                .iter()
                .map(|n| n.state())
                .collect(),
            optimisers: vec![self.q1_opt.clone(), self.q2_opt.clone(), self.pi_opt.clone(), self.mu_opt.clone()],
            log_beta: self.log_beta,
            beta_opt: self.beta_opt.clone(),
            rng: self.rng.clone(),
            counters: [self.observed, self.updates, self.stochastic_actor_updates, self.deterministic_actor_updates],
            inherited: self.inherited,
        }
    }

    fn restore(&mut self, state: Emtd3State) -> rl_core::Result<()> {
        let bad = |m: String| RlError::from(Emtd3Error::BadCheckpoint(m));
        if state.version != 1 {
            return Err(bad(format!("version {} (expected 1)", state.version)));
        }
        if state.networks.len() != 7 || state.optimisers.len() != 4 {
            return Err(bad(format!(
                "{} networks and {} optimisers (expected 7 and 4)",
                state.networks.len(),
                state.optimisers.len()
            )));
        }
        let mut fresh = Emtd3::new(state.config.clone(), state.obs_dim, state.act_dim, 0).map_err(RlError::from)?;
        let mut nets = Vec::with_capacity(7);
        for (k, (st, like)) in state
            .networks
            .into_iter()
            .zip([&fresh.q1, &fresh.q2, &fresh.q1_target, &fresh.q2_target, &fresh.pi, &fresh.mu, &fresh.mu_target])
            .enumerate()
        {
            let net = Mlp::from_state(st).map_err(|e| bad(format!("network {k}: {e}")))?;
            if net.sizes() != like.sizes() || net.activations() != like.activations() {
                return Err(bad(format!("network {k} has sizes {:?}, expected {:?}", net.sizes(), like.sizes())));
            }
            nets.push(net);
        }
        let mut nets = nets.into_iter();
        let mut next = || nets.next().ok_or_else(|| bad("missing network".into()));
        (fresh.q1, fresh.q2, fresh.q1_target, fresh.q2_target, fresh.pi, fresh.mu, fresh.mu_target) =
            (next()?, next()?, next()?, next()?, next()?, next()?, next()?);
        let mut opts = state.optimisers.into_iter();
        (fresh.q1_opt, fresh.q2_opt, fresh.pi_opt, fresh.mu_opt) = (
            opts.next().unwrap_or(fresh.q1_opt),
            opts.next().unwrap_or(fresh.q2_opt),
            opts.next().unwrap_or(fresh.pi_opt),
            opts.next().unwrap_or(fresh.mu_opt),
        );
        fresh.log_beta = state.log_beta;
        fresh.beta_opt = state.beta_opt;
        fresh.rng = state.rng;
        [fresh.observed, fresh.updates, fresh.stochastic_actor_updates, fresh.deterministic_actor_updates] =
            state.counters;
        fresh.inherited = state.inherited;
        *self = fresh;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rl_core::UniformReplay;

    /// An agent with a filled buffer and a sampled batch in its scratch.
    fn setup(algorithm: Algorithm) -> Emtd3 {
        let cfg = Emtd3Config { hidden: vec![8, 7], batch_size: 5, ..Emtd3Config::case_i().with_algorithm(algorithm) };
        let (od, ad) = (4, 2);
        let mut agent = Emtd3::new(cfg, od, ad, 3).unwrap();
        let mut buf = UniformReplay::new(50, od, ad).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..20 {
            let o: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f64> = (0..ad).map(|_| rng.random_range(-0.9..0.9)).collect();
            let n: Vec<f64> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
            buf.push(Transition {
                observation: &o,
                action: &a,
                reward: rng.random_range(-1.0..0.0),
                next_observation: &n,
                terminated: false,
            })
            .unwrap();
        }
        let b = agent.cfg.batch_size;
        buf.sample(b, &mut rng, &mut agent.s.batch).unwrap();
        let s = &mut agent.s;
        s.eps = (0..b * ad).map(|_| rng.sample(StandardNormal)).collect();
        s.actions.resize(b * ad, 0.0);
        s.logp.resize(b, 0.0);
        s.y = (0..b).map(|_| rng.random_range(-2.0..0.0)).collect();
        for v in [&mut s.q1, &mut s.q2, &mut s.d_q1, &mut s.d_q2] {
            v.resize(b, 0.0);
        }
        s.d_a.resize(b * ad, 0.0);
        s.d_actor.resize(b * 2 * ad, 0.0);
        agent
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

    #[test]
    fn critic_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Emtd3);
        let s = &mut agent.s;
        stack(&s.batch.observations, &s.batch.actions, 4, 2, &mut s.sa);
        agent.critic_grad(0).unwrap();
        let g = agent.s.g_q1.clone().unwrap();
        check(
            &agent,
            agent.q1.params(),
            g.as_slice(),
            |a, p| a.q1.params_mut().copy_from_slice(p),
            |a| a.critic_grad(0).unwrap().0,
        );
    }

    #[test]
    fn stochastic_actor_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Sac);
        agent.stochastic_actor_grad(1.3).unwrap();
        let g = agent.s.g_pi.clone().unwrap();
        check(
            &agent,
            agent.pi.params(),
            g.as_slice(),
            |a, p| a.pi.params_mut().copy_from_slice(p),
            |a| a.stochastic_actor_grad(1.3).unwrap(),
        );
    }

    #[test]
    fn deterministic_actor_loss_gradient_matches_finite_differences() {
        let mut agent = setup(Algorithm::Td3);
        // With the pre-activation hinge active on some entries.
        (agent.cfg.pre_activation_penalty, agent.cfg.pre_activation_threshold) = (0.7, 0.05);
        agent.deterministic_actor_grad().unwrap();
        let g = agent.s.g_mu.clone().unwrap();
        check(
            &agent,
            agent.mu.params(),
            g.as_slice(),
            |a, p| a.mu.params_mut().copy_from_slice(p),
            |a| a.deterministic_actor_grad().unwrap(),
        );
    }
}
