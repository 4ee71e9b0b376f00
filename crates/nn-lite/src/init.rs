//! Weight initialisation.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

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
    /// Uniform in `±s` for weights and biases (e.g. `3e-3` for a final layer, as in DDPG).
    Uniform(f64),
}

impl Init {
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

    /// Fills `w` (`out·in` values) and `b` (`out` values).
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
