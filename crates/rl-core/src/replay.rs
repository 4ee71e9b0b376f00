//! Experience replay.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RlError, check_finite, check_len};

/// One transition `(s, a, r, s', terminated)`, borrowed. Actions are in the agent's `[-1, 1]` units.
///
/// ```
/// let t = rl_core::Transition { observation: &[0.0], action: &[0.5], reward: 1.0, next_observation: &[1.0], terminated: false };
/// assert_eq!(t.action, &[0.5]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// `s`.
    pub observation: &'a [f64],
    /// `a`.
    pub action: &'a [f64],
    /// `r`.
    pub reward: f64,
    /// `s'`.
    pub next_observation: &'a [f64],
    /// `s'` is terminal (no bootstrapping). A truncation is *not* terminal.
    pub terminated: bool,
}

/// A sampled minibatch in row-major storage (row `k` is transition `k`), owned by the caller and
/// refilled in place by [`ReplayBuffer::sample`].
///
/// ```
/// let b = rl_core::Batch::new(40, 30, 3);
/// assert_eq!(b.observations.len(), 40 * 30);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Batch {
    /// Batch size.
    pub size: usize,
    /// `B × observation_dim`.
    pub observations: Vec<f64>,
    /// `B × action_dim`.
    pub actions: Vec<f64>,
    /// `B`.
    pub rewards: Vec<f64>,
    /// `B × observation_dim`.
    pub next_observations: Vec<f64>,
    /// `1.0` where `s'` is terminal, else `0.0` (so `1 − done` masks the bootstrap).
    pub dones: Vec<f64>,
}

impl Batch {
    /// Zeroed storage for `size` transitions.
    pub fn new(size: usize, observation_dim: usize, action_dim: usize) -> Self {
        let mut b = Self::default();
        b.resize(size, observation_dim, action_dim);
        b
    }
    /// Resizes (allocates only when growing beyond the current capacity).
    pub fn resize(&mut self, size: usize, observation_dim: usize, action_dim: usize) {
        self.size = size;
        self.observations.resize(size * observation_dim, 0.0);
        self.actions.resize(size * action_dim, 0.0);
        self.rewards.resize(size, 0.0);
        self.next_observations.resize(size * observation_dim, 0.0);
        self.dones.resize(size, 0.0);
    }
}

/// A store of transitions that can be sampled.
///
/// Object-safe, so agents take `&dyn ReplayBuffer` and any buffer (uniform, prioritised, on
/// disk) plugs in.
pub trait ReplayBuffer {
    /// Length of an observation.
    fn observation_dim(&self) -> usize;
    /// Length of an action.
    fn action_dim(&self) -> usize;
    /// Transitions stored.
    fn len(&self) -> usize;
    /// `len() == 0`.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Maximum number stored.
    fn capacity(&self) -> usize;
    /// Stores a transition (the oldest is overwritten when full).
    fn push(&mut self, t: Transition<'_>) -> Result<()>;
    /// Fills `batch` with `batch_size` transitions drawn from `rng`. Errors on an empty buffer or
    /// `batch_size = 0`. Allocation-free when `batch` already has the size.
    fn sample(&self, batch_size: usize, rng: &mut dyn Rng, batch: &mut Batch) -> Result<()>;
    /// As [`ReplayBuffer::sample`] (the same draws from `rng`, so the same transitions), for a
    /// learner that never reads `s'` — a one-step target (`γ = 0`): `batch.next_observations`
    /// may be left as it was. The default samples everything.
    ///
    /// ```
    /// use rl_core::{Batch, ReplayBuffer, Transition, UniformReplay};
    /// use rand::SeedableRng;
    /// let mut buf = UniformReplay::new(10, 1, 1)?;
    /// buf.push(Transition { observation: &[1.0], action: &[0.5], reward: -3.0, next_observation: &[2.0], terminated: false })?;
    /// let (mut all, mut some) = (Batch::default(), Batch::default());
    /// buf.sample(2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &mut all)?;
    /// buf.sample_without_next(2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &mut some)?;
    /// assert_eq!((&all.observations, &all.rewards), (&some.observations, &some.rewards));
    /// assert_eq!(all.next_observations, [2.0, 2.0]);
    /// assert_eq!(some.next_observations, [0.0, 0.0]); // as `Batch::resize` left it
    /// # Ok::<(), rl_core::RlError>(())
    /// ```
    fn sample_without_next(&self, batch_size: usize, rng: &mut dyn Rng, batch: &mut Batch) -> Result<()> {
        self.sample(batch_size, rng, batch)
    }
}

/// A ring buffer over contiguous storage; uniform sampling **with replacement** (so a batch may
/// be larger than the buffer early in training, as in Table I, where updates start at once).
///
/// ```
/// use rl_core::{Batch, ReplayBuffer, Transition, UniformReplay};
/// use rand::SeedableRng;
/// let mut buf = UniformReplay::new(100, 2, 1)?;
/// buf.push(Transition { observation: &[1.0, 2.0], action: &[0.5], reward: -3.0, next_observation: &[2.0, 3.0], terminated: false })?;
/// let mut batch = Batch::default();
/// buf.sample(4, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0), &mut batch)?;
/// assert_eq!(batch.rewards, vec![-3.0; 4]);
/// # Ok::<(), rl_core::RlError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "UniformReplayRepr", into = "UniformReplayRepr")]
pub struct UniformReplay {
    capacity: usize,
    observation_dim: usize,
    action_dim: usize,
    len: usize,
    /// Next slot to write.
    head: usize,
    observations: Vec<f64>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    next_observations: Vec<f64>,
    dones: Vec<f64>,
}

/// The most numbers a [`UniformReplay`] may hold (`capacity × (2 observation_dim + action_dim + 2)`):
/// 2²⁸ `f64`, 2 GiB. Larger buffers are refused before anything is allocated.
pub const MAX_REPLAY_VALUES: usize = 1 << 28;

/// The serialised form of a [`UniformReplay`], checked on the way in.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct UniformReplayRepr {
    capacity: usize,
    observation_dim: usize,
    action_dim: usize,
    len: usize,
    head: usize,
    observations: Vec<f64>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    next_observations: Vec<f64>,
    dones: Vec<f64>,
}

impl TryFrom<UniformReplayRepr> for UniformReplay {
    type Error = RlError;
    fn try_from(r: UniformReplayRepr) -> Result<Self> {
        let empty = UniformReplay::sized(r.capacity, r.observation_dim, r.action_dim)?;
        let bad = |what, value: usize, expected| RlError::InvalidConfig { what, value: value as f64, expected };
        if r.len > r.capacity {
            return Err(bad("replay len", r.len, "<= capacity"));
        }
        if r.head >= r.capacity {
            return Err(bad("replay head", r.head, "< capacity"));
        }
        // The ring wraps only once full: until then the filled slots are 0..len (which `sample`
        // draws from) and the next one to write is `len`.
        if r.len < r.capacity && r.head != r.len {
            return Err(bad("replay head", r.head, "== len while the buffer is not full"));
        }
        let (n, od, ad) = (r.capacity, r.observation_dim, r.action_dim);
        check_len("UniformReplay observations", n * od, r.observations.len())?;
        check_len("UniformReplay actions", n * ad, r.actions.len())?;
        check_len("UniformReplay rewards", n, r.rewards.len())?;
        check_len("UniformReplay next observations", n * od, r.next_observations.len())?;
        check_len("UniformReplay dones", n, r.dones.len())?;
        for (context, v) in [
            ("UniformReplay observations", &r.observations),
            ("UniformReplay actions", &r.actions),
            ("UniformReplay rewards", &r.rewards),
            ("UniformReplay next observations", &r.next_observations),
        ] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(RlError::NonFinite { context, index, value: v[index] });
            }
        }
        if let Some(index) = r.dones.iter().position(|&d| d != 0.0 && d != 1.0) {
            return Err(RlError::NonFinite { context: "UniformReplay dones (0 or 1)", index, value: r.dones[index] });
        }
        Ok(Self {
            len: r.len,
            head: r.head,
            observations: r.observations,
            actions: r.actions,
            rewards: r.rewards,
            next_observations: r.next_observations,
            dones: r.dones,
            ..empty
        })
    }
}

impl From<UniformReplay> for UniformReplayRepr {
    fn from(b: UniformReplay) -> Self {
        UniformReplayRepr {
            capacity: b.capacity,
            observation_dim: b.observation_dim,
            action_dim: b.action_dim,
            len: b.len,
            head: b.head,
            observations: b.observations,
            actions: b.actions,
            rewards: b.rewards,
            next_observations: b.next_observations,
            dones: b.dones,
        }
    }
}

impl UniformReplay {
    /// A buffer of `capacity ≥ 1` transitions; all storage is allocated here, once. A buffer of
    /// more than [`MAX_REPLAY_VALUES`] numbers is refused before allocating.
    pub fn new(capacity: usize, observation_dim: usize, action_dim: usize) -> Result<Self> {
        let s = Self::sized(capacity, observation_dim, action_dim)?;
        Ok(Self {
            observations: vec![0.0; capacity * observation_dim],
            actions: vec![0.0; capacity * action_dim],
            rewards: vec![0.0; capacity],
            next_observations: vec![0.0; capacity * observation_dim],
            dones: vec![0.0; capacity],
            ..s
        })
    }

    /// The checked sizes, with no storage yet.
    fn sized(capacity: usize, observation_dim: usize, action_dim: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(RlError::InvalidConfig { what: "replay capacity", value: 0.0, expected: ">= 1" });
        }
        let values = observation_dim
            .checked_mul(2)
            .and_then(|v| v.checked_add(action_dim))
            .and_then(|v| v.checked_add(2))
            .and_then(|v| v.checked_mul(capacity))
            .filter(|&v| v <= MAX_REPLAY_VALUES);
        if values.is_none() {
            return Err(RlError::InvalidConfig {
                what: "replay capacity",
                value: capacity as f64,
                expected: "at most MAX_REPLAY_VALUES numbers of storage in all",
            });
        }
        Ok(Self {
            capacity,
            observation_dim,
            action_dim,
            len: 0,
            head: 0,
            observations: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_observations: Vec::new(),
            dones: Vec::new(),
        })
    }

    /// The stored reward of slot `i` in insertion order (`0` = oldest still stored).
    pub fn reward_at(&self, i: usize) -> Option<f64> {
        (i < self.len).then(|| self.rewards[(self.head + self.capacity - self.len + i) % self.capacity])
    }
}

impl ReplayBuffer for UniformReplay {
    fn observation_dim(&self) -> usize {
        self.observation_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn len(&self) -> usize {
        self.len
    }
    fn capacity(&self) -> usize {
        self.capacity
    }

    fn push(&mut self, t: Transition<'_>) -> Result<()> {
        check_len("UniformReplay::push observation", self.observation_dim, t.observation.len())?;
        check_len("UniformReplay::push action", self.action_dim, t.action.len())?;
        check_len("UniformReplay::push next observation", self.observation_dim, t.next_observation.len())?;
        check_finite("UniformReplay::push observation", t.observation)?;
        check_finite("UniformReplay::push action", t.action)?;
        check_finite("UniformReplay::push reward", &[t.reward])?;
        check_finite("UniformReplay::push next observation", t.next_observation)?;
        let (i, o, a) = (self.head, self.observation_dim, self.action_dim);
        self.observations[i * o..(i + 1) * o].copy_from_slice(t.observation);
        self.actions[i * a..(i + 1) * a].copy_from_slice(t.action);
        self.rewards[i] = t.reward;
        self.next_observations[i * o..(i + 1) * o].copy_from_slice(t.next_observation);
        self.dones[i] = f64::from(u8::from(t.terminated));
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    fn sample(&self, batch_size: usize, rng: &mut dyn Rng, batch: &mut Batch) -> Result<()> {
        self.sample_fields::<true>(batch_size, rng, batch)
    }

    fn sample_without_next(&self, batch_size: usize, rng: &mut dyn Rng, batch: &mut Batch) -> Result<()> {
        self.sample_fields::<false>(batch_size, rng, batch)
    }
}

impl UniformReplay {
    /// [`ReplayBuffer::sample`], copying the next observations only if `NEXT`.
    fn sample_fields<const NEXT: bool>(&self, batch_size: usize, rng: &mut dyn Rng, batch: &mut Batch) -> Result<()> {
        if self.len == 0 {
            return Err(RlError::EmptyBuffer);
        }
        if batch_size == 0 {
            return Err(RlError::InvalidConfig { what: "batch_size", value: 0.0, expected: ">= 1" });
        }
        batch.resize(batch_size, self.observation_dim, self.action_dim);
        let (o, a) = (self.observation_dim, self.action_dim);
        for k in 0..batch_size {
            // Slots 0..len are all filled (the ring only wraps once full).
            let i = rng.random_range(0..self.len);
            batch.observations[k * o..(k + 1) * o].copy_from_slice(&self.observations[i * o..(i + 1) * o]);
            batch.actions[k * a..(k + 1) * a].copy_from_slice(&self.actions[i * a..(i + 1) * a]);
            batch.rewards[k] = self.rewards[i];
            if NEXT {
                batch.next_observations[k * o..(k + 1) * o]
                    .copy_from_slice(&self.next_observations[i * o..(i + 1) * o]);
            }
            batch.dones[k] = self.dones[i];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repr(capacity: usize, len: usize, head: usize) -> UniformReplayRepr {
        UniformReplayRepr {
            capacity,
            observation_dim: 1,
            action_dim: 1,
            len,
            head,
            observations: vec![0.0; capacity],
            actions: vec![0.0; capacity],
            rewards: vec![0.0; capacity],
            next_observations: vec![0.0; capacity],
            dones: vec![0.0; capacity],
        }
    }

    #[test]
    fn a_ring_whose_head_is_not_its_length_before_it_is_full_is_refused() {
        let r = UniformReplay::try_from(repr(10, 3, 7));
        assert!(matches!(r, Err(RlError::InvalidConfig { what: "replay head", .. })), "{r:?}");
        let r = UniformReplay::try_from(repr(10, 0, 1));
        assert!(matches!(r, Err(RlError::InvalidConfig { what: "replay head", .. })), "{r:?}");
        // What push leaves: head == len until full, then any head.
        assert!(UniformReplay::try_from(repr(10, 3, 3)).is_ok());
        assert!(UniformReplay::try_from(repr(10, 10, 7)).is_ok());
        assert!(UniformReplay::try_from(repr(10, 0, 0)).is_ok());
    }
}
