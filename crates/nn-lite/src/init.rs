//! Weight initialisation.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{NnError, Result};

/// How a dense layer's weights `W` (`out × in`) and bias `b` are drawn.
///
/// | variant | `W` | `b` |
/// |---|---|---|
/// | `PyTorch` (default) | `U(−1/√in, 1/√in)` | `U(−1/√in, 1/√in)` |
/// | `KaimingUniform` | `U(−√(6/in), √(6/in))` (ReLU gain) | 0 |
/// | `XavierUniform` | `U(−√(6/(in+out)), √(6/(in+out)))` | 0 |
/// | `Uniform(s)` | `U(−s, s)` | `U(−s, s)` |
///
/// ```
/// use nn_lite::Init;
/// assert_eq!(Init::default(), Init::PyTorch);
/// assert!((Init::XavierUniform.weight_bound(3, 5) - 0.75f64.sqrt()).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Init {
    /// PyTorch's `nn.Linear` default.
    #[default]
    PyTorch,
    /// He/Kaiming uniform for ReLU.
    KaimingUniform,
    /// Glorot/Xavier uniform.
    XavierUniform,
    /// Uniform in `±s` for weights and biases (e.g. `3e-3` for a final layer, as in DDPG);
    /// `s` must be finite and in `[0, MAX_UNIFORM_BOUND]`.
    Uniform(f64),
}

impl Init {
    /// The largest `s` of [`Init::Uniform`] (10⁶). Far above any useful initial weight, and far
    /// below the `f64::MAX / 2` at which the width `2s` of the drawn range would overflow.
    pub const MAX_UNIFORM_BOUND: f64 = 1e6;

    /// Checks `Uniform(s)`: rejects an `s` that is NaN, infinite, negative or above
    /// [`Init::MAX_UNIFORM_BOUND`] with [`NnError::InvalidConfig`]. The other variants are
    /// always valid.
    ///
    /// ```
    /// use nn_lite::{Init, NnError};
    /// assert!(Init::Uniform(3e-3).validate().is_ok());
    /// assert!(matches!(Init::Uniform(1e308).validate(), Err(NnError::InvalidConfig { .. })));
    /// ```
    pub fn validate(self) -> Result<()> {
        if let Init::Uniform(s) = self
            && !(s.is_finite() && (0.0..=Self::MAX_UNIFORM_BOUND).contains(&s))
        {
            return Err(NnError::InvalidConfig {
                what: "uniform init bound",
                value: s,
                expected: "finite, >= 0 and <= Init::MAX_UNIFORM_BOUND",
            });
        }
        Ok(())
    }

    /// The half-width of the weights' uniform distribution.
    pub fn weight_bound(self, fan_in: usize, fan_out: usize) -> f64 {
        let fi = fan_in.max(1) as f64;
        match self {
            Init::PyTorch => 1.0 / fi.sqrt(),
            Init::KaimingUniform => (6.0 / fi).sqrt(),
            Init::XavierUniform => (6.0 / (fi + fan_out as f64)).sqrt(),
            Init::Uniform(s) => s,
        }
    }

    /// The half-width of the bias's distribution (0: zeros).
    pub fn bias_bound(self, fan_in: usize) -> f64 {
        match self {
            Init::PyTorch => 1.0 / (fan_in.max(1) as f64).sqrt(),
            Init::KaimingUniform | Init::XavierUniform => 0.0,
            Init::Uniform(s) => s,
        }
    }

    /// Fills `w` (`out·in` values) and `b` (`out` values). `self` must have passed
    /// [`Init::validate`] (a range of infinite width panics in `rand`).
    pub(crate) fn fill<R: Rng + ?Sized>(
        self,
        w: &mut [f64],
        b: &mut [f64],
        fan_in: usize,
        fan_out: usize,
        rng: &mut R,
    ) {
        let (wb, bb) = (self.weight_bound(fan_in, fan_out), self.bias_bound(fan_in));
        for v in w {
            *v = if wb > 0.0 { rng.random_range(-wb..wb) } else { 0.0 };
        }
        for v in b {
            *v = if bb > 0.0 { rng.random_range(-bb..bb) } else { 0.0 };
        }
    }
}
