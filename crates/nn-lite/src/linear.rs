//! A single dense layer as plain data.

use faer::{MatMut, MatRef};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::dense;
use crate::error::{NnError, Result, check_shape};
use crate::init::Init;
use crate::mlp::MAX_PARAMS;

/// A dense layer `y = W x + b` with `W` of shape `out × in` (stored row-major, as PyTorch does)
/// and bias `b` of length `out`. Batched: rows of `X` are samples, `Y = X Wᵀ + 1 bᵀ`.
///
/// ```
/// use faer::mat;
/// use nn_lite::Linear;
/// let layer = Linear::from_parts(2, 1, vec![1.0, -2.0], vec![0.5])?;
/// let x = mat![[3.0, 1.0], [0.0, 1.0]];
/// let mut y = faer::Mat::zeros(2, 1);
/// layer.forward(x.as_ref(), y.as_mut())?;
/// assert_eq!((y[(0, 0)], y[(1, 0)]), (1.5, -1.5));
/// # Ok::<(), nn_lite::NnError>(())
/// ```
///
/// Deserialising checks what [`Linear::from_parts`] checks (widths `≥ 1`, at most
/// [`MAX_PARAMS`] parameters, `weight` of `out·in` and `bias` of `out` values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LinearRepr")]
pub struct Linear {
    in_dim: usize,
    out_dim: usize,
    weight: Vec<f64>,
    bias: Vec<f64>,
}

/// The serialised form of [`Linear`], validated on the way in.
#[derive(Deserialize)]
struct LinearRepr {
    in_dim: usize,
    out_dim: usize,
    weight: Vec<f64>,
    bias: Vec<f64>,
}

impl TryFrom<LinearRepr> for Linear {
    type Error = NnError;
    fn try_from(r: LinearRepr) -> Result<Self> {
        Self::from_parts(r.in_dim, r.out_dim, r.weight, r.bias)
    }
}

/// Gradients of a [`Linear`] with the same shapes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LinearGrad {
    /// `∂L/∂W`, row-major `out × in`.
    pub weight: Vec<f64>,
    /// `∂L/∂b`.
    pub bias: Vec<f64>,
}

impl Linear {
    /// A layer initialised by `init` from `rng`. [`NnError::InvalidConfig`] for a width of 0,
    /// more than [`MAX_PARAMS`] parameters (refused before allocating) or an `init` that fails
    /// [`Init::validate`].
    pub fn new<R: Rng + ?Sized>(in_dim: usize, out_dim: usize, init: Init, rng: &mut R) -> Result<Self> {
        let n_weights = check_dims(in_dim, out_dim)?;
        init.validate()?;
        let mut layer = Self { in_dim, out_dim, weight: vec![0.0; n_weights], bias: vec![0.0; out_dim] };
        init.fill(&mut layer.weight, &mut layer.bias, in_dim, out_dim, rng);
        Ok(layer)
    }

    /// A layer from explicit values (`weight` row-major `out × in`). [`NnError::InvalidConfig`]
    /// for a width of 0 or more than [`MAX_PARAMS`] parameters, [`NnError::Shape`] for a
    /// `weight` or `bias` of the wrong length.
    pub fn from_parts(in_dim: usize, out_dim: usize, weight: Vec<f64>, bias: Vec<f64>) -> Result<Self> {
        let n_weights = check_dims(in_dim, out_dim)?;
        check_shape("Linear weight", weight.len(), 1, n_weights, 1)?;
        check_shape("Linear bias", bias.len(), 1, out_dim, 1)?;
        Ok(Self { in_dim, out_dim, weight, bias })
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.in_dim
    }
    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.out_dim
    }
    /// `W` as a faer view (`out × in`).
    pub fn weight(&self) -> MatRef<'_, f64> {
        MatRef::from_row_major_slice(&self.weight, self.out_dim, self.in_dim)
    }
    /// `b`.
    pub fn bias(&self) -> &[f64] {
        &self.bias
    }
    /// Mutable `W` values, row-major.
    pub fn weight_mut(&mut self) -> &mut [f64] {
        &mut self.weight
    }
    /// Mutable `b`.
    pub fn bias_mut(&mut self) -> &mut [f64] {
        &mut self.bias
    }
    /// Zero gradients of this layer's shape.
    pub fn zero_grad(&self) -> LinearGrad {
        LinearGrad { weight: vec![0.0; self.weight.len()], bias: vec![0.0; self.out_dim] }
    }

    /// `Y = X Wᵀ + 1 bᵀ` into `y` (`B × out`).
    #[track_caller]
    pub fn forward(&self, x: MatRef<'_, f64>, y: MatMut<'_, f64>) -> Result<()> {
        check_shape("Linear::forward input", x.nrows(), x.ncols(), x.nrows(), self.in_dim)?;
        check_shape("Linear::forward output", y.nrows(), y.ncols(), x.nrows(), self.out_dim)?;
        dense::forward(self.weight(), &self.bias, x, y);
        Ok(())
    }

    /// Given the input `x` of the forward pass and `∂L/∂Y`, accumulates `∂L/∂W`, `∂L/∂b` into
    /// `grad` and writes `∂L/∂X = (∂L/∂Y) W` into `dx` (`B × in`). [`NnError::Shape`] when a
    /// matrix, `grad.weight` or `grad.bias` does not fit the layer.
    #[track_caller]
    pub fn backward(
        &self,
        x: MatRef<'_, f64>,
        dy: MatRef<'_, f64>,
        grad: &mut LinearGrad,
        dx: MatMut<'_, f64>,
    ) -> Result<()> {
        let b = x.nrows();
        check_shape("Linear::backward input", b, x.ncols(), b, self.in_dim)?;
        check_shape("Linear::backward d_output", dy.nrows(), dy.ncols(), b, self.out_dim)?;
        check_shape("Linear::backward d_input", dx.nrows(), dx.ncols(), b, self.in_dim)?;
        check_shape("Linear::backward grad weight", grad.weight.len(), 1, self.weight.len(), 1)?;
        check_shape("Linear::backward grad bias", grad.bias.len(), 1, self.out_dim, 1)?;
        let dw = MatMut::from_row_major_slice_mut(&mut grad.weight, self.out_dim, self.in_dim);
        dense::backward(self.weight(), x, dy, Some((dw, &mut grad.bias)), Some(dx));
        Ok(())
    }
}

/// Widths `≥ 1` and at most [`MAX_PARAMS`] parameters; the number of weights `in·out`.
fn check_dims(in_dim: usize, out_dim: usize) -> Result<usize> {
    if in_dim == 0 || out_dim == 0 {
        return Err(NnError::InvalidConfig {
            what: "layer width",
            value: in_dim.min(out_dim) as f64,
            expected: "widths >= 1",
        });
    }
    match in_dim.checked_mul(out_dim) {
        Some(w) if w.checked_add(out_dim).is_some_and(|p| p <= MAX_PARAMS) => Ok(w),
        _ => Err(NnError::InvalidConfig {
            what: "parameter count",
            value: in_dim as f64 * out_dim as f64 + out_dim as f64,
            expected: "at most MAX_PARAMS parameters",
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repr(in_dim: usize, out_dim: usize, weight: Vec<f64>, bias: Vec<f64>) -> LinearRepr {
        LinearRepr { in_dim, out_dim, weight, bias }
    }

    #[test]
    fn linear_repr_with_wrong_lengths_or_zero_width_is_refused() {
        let short = Linear::try_from(repr(2, 1, vec![], vec![]));
        assert!(matches!(short, Err(NnError::Shape { context: "Linear weight", .. })));
        let no_bias = Linear::try_from(repr(2, 1, vec![1.0, 2.0], vec![]));
        assert!(matches!(no_bias, Err(NnError::Shape { context: "Linear bias", .. })));
        let zero = Linear::try_from(repr(0, 1, vec![], vec![0.0]));
        assert!(matches!(zero, Err(NnError::InvalidConfig { what: "layer width", .. })));
        let overflow = Linear::try_from(repr(usize::MAX, 2, vec![], vec![0.0, 0.0]));
        assert!(matches!(overflow, Err(NnError::InvalidConfig { what: "parameter count", .. })));
        assert!(Linear::try_from(repr(2, 1, vec![1.0, 2.0], vec![0.5])).is_ok());
    }
}
