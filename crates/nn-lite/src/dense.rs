//! The dense-layer kernels shared by [`crate::Linear`] and [`crate::Mlp`].
//!
//! Shapes (rows are samples): `X` is `B × in`, `W` is `out × in`, `Z`, `Δ` are `B × out`.
//!
//! * forward: `Z = X Wᵀ + 1 bᵀ`
//! * backward: `∂W += Δᵀ X`, `∂b += Σ_rows Δ`, `∂X = Δ W`
//!
//! Every product is one `faer::linalg::matmul::matmul` into a preallocated output with
//! `Par::Seq`: at RL's shapes (tens of rows, ≤ 256 columns) threading costs more than it saves.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// `Z = X Wᵀ + 1 bᵀ`.
#[inline]
pub(crate) fn forward(w: MatRef<'_, f64>, b: &[f64], x: MatRef<'_, f64>, mut z: MatMut<'_, f64>) {
    for r in 0..z.nrows() {
        for (c, &bc) in b.iter().enumerate() {
            z[(r, c)] = bc;
        }
    }
    matmul(z.rb_mut(), Accum::Add, x, w.transpose(), 1.0, Par::Seq);
}

/// Accumulates `∂W += Δᵀ X`, `∂b += Σ Δ` (when given) and writes `∂X = Δ W` (when given).
#[inline]
pub(crate) fn backward(
    w: MatRef<'_, f64>,
    x: MatRef<'_, f64>,
    delta: MatRef<'_, f64>,
    grads: Option<(MatMut<'_, f64>, &mut [f64])>,
    dx: Option<MatMut<'_, f64>>,
) {
    if let Some((dw, db)) = grads {
        matmul(dw, Accum::Add, delta.transpose(), x, 1.0, Par::Seq);
        for r in 0..delta.nrows() {
            for (c, g) in db.iter_mut().enumerate() {
                *g += delta[(r, c)];
            }
        }
    }
    if let Some(dx) = dx {
        matmul(dx, Accum::Replace, delta, w, 1.0, Par::Seq);
    }
}

use faer::reborrow::ReborrowMut as _;
