//! Element-wise activations and their derivatives.

use serde::{Deserialize, Serialize};

/// An element-wise activation `a = σ(z)`.
///
/// | variant | `σ(z)` | `σ'(z)` (as computed) |
/// |---|---|---|
/// | `Identity` | `z` | `1` |
/// | `Relu` | `max(z, 0)` | `1` if `z > 0` else `0` |
/// | `Tanh` | `tanh z` | `1 − a²` |
/// | `Sigmoid` | `1/(1 + e^{−z})` | `a (1 − a)` |
///
/// ```
/// use nn_lite::Activation;
/// assert_eq!(Activation::Relu.apply(-2.0), 0.0);
/// assert_eq!(Activation::Tanh.derivative(0.0, 0.0), 1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Activation {
    /// No non-linearity.
    #[default]
    Identity,
    /// Rectified linear unit.
    Relu,
    /// Hyperbolic tangent.
    Tanh,
    /// Logistic sigmoid.
    Sigmoid,
}

impl Activation {
    /// `σ(z)`.
    #[inline]
    pub fn apply(self, z: f64) -> f64 {
        match self {
            Activation::Identity => z,
            Activation::Relu => z.max(0.0),
            Activation::Tanh => z.tanh(),
            Activation::Sigmoid => 1.0 / (1.0 + (-z).exp()),
        }
    }

    /// `σ'(z)` given the pre-activation `z` and the output `a = σ(z)`.
    #[inline]
    pub fn derivative(self, z: f64, a: f64) -> f64 {
        match self {
            Activation::Identity => 1.0,
            Activation::Relu => f64::from(u8::from(z > 0.0)),
            Activation::Tanh => 1.0 - a * a,
            Activation::Sigmoid => a * (1.0 - a),
        }
    }
}
