//! A trained policy as a file: validated when read, embedded in the crate.

use nn_lite::{Activation, Mlp, MlpState, Workspace};
use rl_core::BoxSpace;
use serde::{Deserialize, Serialize};

use super::env::FamilyEnvConfig;
use crate::error::{Emtd3Error, Result};

/// How a policy was trained (for the record; nothing reads it back).
///
/// ```
/// let p = emtd3::pretrained::PretrainedPolicy::embedded()?;
/// assert_eq!((p.training().algorithm.as_str(), p.training().interactions), ("emtd3", 200_000));
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// `"emtd3"`, `"td3"` or `"sac"`.
    pub algorithm: String,
    /// The training seed.
    pub seed: u64,
    /// Interactions trained on.
    pub interactions: u64,
    /// Environments stepped in parallel.
    pub envs: usize,
}

/// A deterministic policy `a = box(tanh μ(s))` trained over a family, with everything needed to
/// use it: the observation's layout and the action's box ([`Features`](super::Features)), the family and loop
/// rule it was trained on, and how.
///
/// Read from JSON with [`PretrainedPolicy::from_json`], which checks the version, the network
/// (finite, `observation_dim → … → 3`, identity output) against the features, before anything
/// runs; [`PretrainedPolicy::embedded`] is the one this crate ships.
///
/// ```
/// use emtd3::pretrained::PretrainedPolicy;
/// let p = PretrainedPolicy::embedded()?;
/// assert_eq!(p.version(), PretrainedPolicy::VERSION);
/// let obs = vec![0.5; p.env().features.observation_dim()];
/// let a = p.act(&obs)?;                      // (ln Kp·K, ln τI/T63, τD/T63)
/// assert!(p.env().features.action_space()?.contains(&a));
/// assert!(PretrainedPolicy::from_json("{}").is_err());
/// # Ok::<(), emtd3::Emtd3Error>(())
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "PolicyRepr", into = "PolicyRepr")]
pub struct PretrainedPolicy {
    version: u32,
    env: FamilyEnvConfig,
    training: TrainingRecord,
    network: MlpState,
    net: Mlp,
    space: BoxSpace,
    /// [`PretrainedPolicy::envelope`] over [`ENVELOPE_MEMBERS`], computed on first use.
    envelope: std::sync::OnceLock<Vec<[f64; 2]>>,
}

/// The largest magnitude a weight of a policy file may have.
pub const MAX_WEIGHT: f64 = 1e4;

/// Family members behind [`PretrainedPolicy::training_envelope`].
pub const ENVELOPE_MEMBERS: usize = 2000;

impl PartialEq for PretrainedPolicy {
    /// The same file: version, environment, record and network (the cached envelope follows).
    fn eq(&self, other: &Self) -> bool {
        (self.version, &self.env, &self.training, &self.network)
            == (other.version, &other.env, &other.training, &other.network)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyRepr {
    version: u32,
    env: FamilyEnvConfig,
    training: TrainingRecord,
    network: MlpState,
}

impl TryFrom<PolicyRepr> for PretrainedPolicy {
    type Error = Emtd3Error;
    fn try_from(r: PolicyRepr) -> Result<Self> {
        if r.version != PretrainedPolicy::VERSION {
            return Err(bad(format!("version {} (this build reads {})", r.version, PretrainedPolicy::VERSION)));
        }
        Self::new(r.env, r.network, r.training)
    }
}

impl From<PretrainedPolicy> for PolicyRepr {
    fn from(p: PretrainedPolicy) -> Self {
        PolicyRepr { version: p.version, env: p.env, training: p.training, network: p.network }
    }
}

fn bad(m: String) -> Emtd3Error {
    Emtd3Error::BadPolicy(m)
}

/// The policy this crate ships (`policies/sopdt-v1.json`).
const EMBEDDED: &str = include_str!("../../policies/sopdt-v1.json");

impl PretrainedPolicy {
    /// The current format.
    pub const VERSION: u32 = 1;

    /// A policy from its parts, validated.
    pub fn new(env: FamilyEnvConfig, network: MlpState, training: TrainingRecord) -> Result<Self> {
        env.validate().map_err(|e| bad(format!("environment: {e}")))?;
        let net = Mlp::from_state(network.clone()).map_err(|e| bad(format!("network: {e}")))?;
        net.check_finite().map_err(|e| bad(format!("network: {e}")))?;
        // A trained actor's weights are of order one (the shipped one's largest is 8.1): one
        // beyond MAX_WEIGHT saturates every unit it feeds for any input the features give.
        if let Some((i, w)) = network.params.iter().enumerate().find(|(_, w)| w.abs() > MAX_WEIGHT) {
            return Err(bad(format!(
                "network: weight {i} is {w:e}, beyond {MAX_WEIGHT:e} (no trained policy has such weights: a corrupted file?)"
            )));
        }
        let od = env.features.observation_dim();
        if net.input_dim() != od || net.output_dim() != 3 {
            return Err(bad(format!(
                "the network maps {} → {}, the features need {od} → 3",
                net.input_dim(),
                net.output_dim()
            )));
        }
        if net.activations().1 != Activation::Identity {
            return Err(bad("the network's output layer must be linear (tanh is applied after it)".into()));
        }
        let space = env.features.action_space()?;
        Ok(Self { version: Self::VERSION, env, training, network, net, space, envelope: Default::default() })
    }

    /// The format version ([`PretrainedPolicy::VERSION`]).
    pub fn version(&self) -> u32 {
        self.version
    }

    /// The training environment: family, loop rule, features, runs per episode.
    pub fn env(&self) -> &FamilyEnvConfig {
        &self.env
    }

    /// How it was trained.
    pub fn training(&self) -> &TrainingRecord {
        &self.training
    }

    /// The deterministic actor `μ` (pre-tanh outputs), as stored.
    pub fn network(&self) -> &MlpState {
        &self.network
    }

    /// Reads and validates a policy file's text.
    pub fn from_json(text: &str) -> Result<Self> {
        // The representation first, then its validation: a validation error arrives as itself,
        // not inside serde's message (which would print "bad pretrained policy:" twice).
        let repr: PolicyRepr = serde_json::from_str(text).map_err(|e| bad(format!("{e}")))?;
        Self::try_from(repr)
    }

    /// The policy embedded in this crate.
    pub fn embedded() -> Result<Self> {
        Self::from_json(EMBEDDED)
    }

    /// The range of each bump-test feature (and the headroom) over `members` plants drawn from the
    /// training family with a fixed seed: what "a bump test like those the policy was trained
    /// on" means ([`super::tune`] reports the features of a test that fall outside it).
    ///
    /// ```
    /// let p = emtd3::pretrained::PretrainedPolicy::embedded()?;
    /// let e = p.envelope(200)?;
    /// assert_eq!(e.len(), p.env().features.bump_points + 1);
    /// assert!(e.iter().all(|[lo, hi]| lo <= hi));
    /// # Ok::<(), emtd3::Emtd3Error>(())
    /// ```
    pub fn envelope(&self, members: usize) -> Result<Vec<[f64; 2]>> {
        use pid_tune::family::BumpScales;
        if members == 0 || members > 1_000_000 {
            return Err(Emtd3Error::InvalidConfig {
                what: "envelope members",
                value: members as f64,
                expected: "1 ..= 10^6",
            });
        }
        use rand::SeedableRng;
        let f = self.env.features;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xE4E1_0BE5);
        let mut range = vec![[f64::INFINITY, f64::NEG_INFINITY]; f.bump_points + 1];
        let mut block = vec![0.0; f.bump_points + 1];
        for _ in 0..members {
            let m = self.env.family.sample(&mut rng)?;
            let test = m.bump_test()?;
            f.bump_block(&test, &BumpScales::of(&test)?, m.headroom, &mut block)?;
            for (r, v) in range.iter_mut().zip(&block) {
                *r = [r[0].min(*v), r[1].max(*v)];
            }
        }
        // The headroom's range is the family's, not the sample's.
        let h = self.env.family.headroom;
        range[f.bump_points] = [h[0].log10() - 1.0, h[1].log10() - 1.0];
        Ok(range)
    }

    /// [`PretrainedPolicy::envelope`] over [`ENVELOPE_MEMBERS`] members, computed once per policy.
    pub fn training_envelope(&self) -> Result<&[[f64; 2]]> {
        if let Some(e) = self.envelope.get() {
            return Ok(e);
        }
        let e = self.envelope(ENVELOPE_MEMBERS)?;
        Ok(self.envelope.get_or_init(|| e))
    }

    /// The action for `observation` (length `env.features.observation_dim()`), in the action
    /// box's units.
    pub fn act(&self, observation: &[f64]) -> Result<[f64; 3]> {
        if let Some(i) = observation.iter().position(|v| !v.is_finite()) {
            return Err(rl_core::RlError::NonFinite {
                context: "pretrained observation",
                index: i,
                value: observation[i],
            }
            .into());
        }
        let mut ws = Workspace::default();
        let out = self.net.forward_row(observation, &mut ws)?;
        let unit = [out[0].tanh(), out[1].tanh(), out[2].tanh()];
        let mut a = [0.0; 3];
        self.space.from_unit(&unit, &mut a)?;
        self.space.clamp(&mut a)?;
        Ok(a)
    }
}
