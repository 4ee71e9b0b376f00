//! Element-wise activations and their derivatives.

use serde::{Deserialize, Serialize};

/// An element-wise activation `a = σ(z)`.
///
/// | variant | `σ(z)` | `σ'(z)` (as computed) |
/// |---|---|---|
/// | `Identity` | `z` | `1` |
/// | `Relu` | `max(z, 0)` | `1` if `z > 0` else `0` |
/// | `Tanh` | `tanh z` ([`crate::tanh`], about 2 ulp from the correctly rounded value) | `1 − a²` |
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
            Activation::Tanh => crate::tanh(z),
            Activation::Sigmoid => 1.0 / (1.0 + (-z).exp()),
        }
    }

    /// `a = σ(z)` element-wise (the variant is matched once, outside the loop; `tanh` is
    /// [`crate::tanh`], compiled for the machine's vector unit). Slices of different lengths
    /// are [`NnError::Shape`](crate::NnError::Shape).
    ///
    /// ```
    /// use nn_lite::Activation;
    /// let mut a = [0.0; 3];
    /// Activation::Relu.apply_slice(&[-1.0, 0.5, 2.0], &mut a)?;
    /// assert_eq!(a, [0.0, 0.5, 2.0]);
    /// assert!(Activation::Tanh.apply_slice(&[1.0; 4], &mut a).is_err());
    /// # Ok::<(), nn_lite::NnError>(())
    /// ```
    pub fn apply_slice(self, z: &[f64], a: &mut [f64]) -> crate::Result<()> {
        crate::error::check_shape("Activation::apply_slice output", a.len(), 1, z.len(), 1)?;
        self.apply_into(z, a);
        Ok(())
    }

    /// [`Activation::apply_slice`] on slices of one length (the layers' own call).
    pub(crate) fn apply_into(self, z: &[f64], a: &mut [f64]) {
        crate::dense::arch().dispatch(Apply { kind: self, z, a });
    }

    /// `d ← d ⊙ σ'(z)` element-wise, given `z` and `a = σ(z)`; slices of different lengths are
    /// [`NnError::Shape`](crate::NnError::Shape).
    pub fn backward_slice(self, z: &[f64], a: &[f64], d: &mut [f64]) -> crate::Result<()> {
        crate::error::check_shape("Activation::backward_slice z", z.len(), 1, d.len(), 1)?;
        crate::error::check_shape("Activation::backward_slice a", a.len(), 1, d.len(), 1)?;
        self.backward_into(z, a, d);
        Ok(())
    }

    /// [`Activation::backward_slice`] on slices of one length (the layers' own call).
    pub(crate) fn backward_into(self, z: &[f64], a: &[f64], d: &mut [f64]) {
        if self != Activation::Identity {
            crate::dense::arch().dispatch(Grad { kind: self, z, a, d });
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

/// [`Activation::apply_slice`] compiled inside pulp's dispatch for the machine's vector unit
/// (element-wise, so the same bits at any width; a struct, so it is inlined there).
struct Apply<'a> {
    kind: Activation,
    z: &'a [f64],
    a: &'a mut [f64],
}

impl pulp::WithSimd for Apply<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Apply { kind, z, a } = self;
        match kind {
            Activation::Identity => a.iter_mut().zip(z).for_each(|(a, &z)| *a = z),
            Activation::Relu => a.iter_mut().zip(z).for_each(|(a, &z)| *a = if z > 0.0 { z } else { 0.0 }),
            // In blocks of 16, whose polynomial chains interleave (already inside the dispatch,
            // so not through `tanh_slice`'s own).
            Activation::Tanh => crate::fastmath::tanh_blocks(z, a),
            Activation::Sigmoid => a.iter_mut().zip(z).for_each(|(a, &z)| *a = 1.0 / (1.0 + (-z).exp())),
        }
    }
}

/// [`Activation::backward_slice`] inside pulp's dispatch, as [`Apply`].
struct Grad<'a> {
    kind: Activation,
    z: &'a [f64],
    a: &'a [f64],
    d: &'a mut [f64],
}

impl pulp::WithSimd for Grad<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Grad { kind, z, a, d } = self;
        match kind {
            Activation::Identity => {}
            Activation::Relu => d.iter_mut().zip(z).for_each(|(d, &z)| *d = if z > 0.0 { *d } else { 0.0 }),
            Activation::Tanh => d.iter_mut().zip(a).for_each(|(d, &a)| *d *= 1.0 - a * a),
            Activation::Sigmoid => d.iter_mut().zip(a).for_each(|(d, &a)| *d *= a * (1.0 - a)),
        }
    }
}
