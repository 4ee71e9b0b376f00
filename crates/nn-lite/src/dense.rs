//! The dense-layer kernels shared by [`crate::Linear`] and [`crate::Mlp`].
//!
//! Shapes (rows are samples): `X` is `B × in`, `W` is `out × in`, `Z`, `Δ` are `B × out`.
//!
//! * forward: `Z = X Wᵀ + 1 bᵀ`
//! * backward: `∂W += Δᵀ X`, `∂b += Σ_rows Δ`, `∂X = Δ W`
//!
//! Every product is one [`product`]: faer's `matmul` into a preallocated output with `Par::Seq`
//! (at RL's shapes, tens of rows and ≤ 256 columns, threading costs more than it saves), except
//! where faer would compute dot products, which [`dot`] computes in a fixed order.
//!
//! After faer's products, [`clear_upper_state`] runs: faer 0.24's x86 GEMM kernels return with
//! the upper halves of the vector registers dirty, and every legacy-SSE instruction after that
//! (all of this workspace's own floating-point code, compiled for baseline x86-64) then carries
//! a false dependency, several times slower (measured in `docs/PERFORMANCE.md`).

use faer::linalg::matmul::matmul;
use faer::{Accum, ContiguousFwd, MatMut, MatRef, Par};

/// `Z = X Wᵀ + 1 bᵀ`.
#[inline]
pub(crate) fn forward(w: MatRef<'_, f64>, b: &[f64], x: MatRef<'_, f64>, mut z: MatMut<'_, f64>) {
    for r in 0..z.nrows() {
        match z.rb_mut().row_mut(r).try_as_row_major_mut() {
            Some(row) => row.as_slice_mut().copy_from_slice(b),
            None => (0..b.len()).for_each(|c| z[(r, c)] = b[c]),
        }
    }
    product(z, Accum::Add, x, w.transpose());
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
        product(dw, Accum::Add, delta.transpose(), x);
        match delta.try_as_row_major() {
            Some(delta) => arch().dispatch(BiasGrad { delta, db }),
            None => {
                for r in 0..delta.nrows() {
                    for (c, g) in db.iter_mut().enumerate() {
                        *g += delta[(r, c)];
                    }
                }
            }
        }
    }
    if let Some(dx) = dx {
        product(dx, Accum::Replace, delta, w);
    }
}

/// `∂b += Σ_rows Δ`, row after row (the same order as a plain loop), inside pulp's dispatch so
/// each row's additions run in the machine's vector unit.
struct BiasGrad<'a, 'g> {
    delta: Rows<'a>,
    db: &'g mut [f64],
}

impl pulp::WithSimd for BiasGrad<'_, '_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for r in 0..self.delta.nrows() {
            self.db.iter_mut().zip(self.delta.row(r).as_slice()).for_each(|(g, &d)| *g += d);
        }
    }
}

/// `dst = lhs · rhs` (`Accum::Replace`) or `dst += lhs · rhs` (`Accum::Add`), as faer 0.24's
/// `matmul` computes it, except for the products faer computes as dot products: a `dst` of one
/// column whose `lhs` has contiguous rows and `rhs` a contiguous column, or of one row whose
/// `rhs` has contiguous columns and `lhs` a contiguous row — acting on one observation, a
/// critic's `64 → 1` output layer, the input gradient of a layer with one input — and which
/// faer does not take as column-major matrix–vector products first (those sum element-wise, the
/// same at any width). Those run here, in [`dot`]'s fixed order: faer's dot products sum in an
/// order that follows the vector width pulp selects, so on the pulp features cargo unifies from
/// anywhere in the build.
fn product(mut dst: MatMut<'_, f64>, accum: Accum, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) {
    match dot_operands(dst.rb(), lhs, rhs) {
        Some((rows, cols, one_column)) => {
            arch().dispatch(Dots { rows, cols, dst, add: accum == Accum::Add, one_column });
        }
        None => {
            matmul(dst.rb_mut(), accum, lhs, rhs, 1.0, Par::Seq);
            clear_upper_state();
        }
    }
}

/// A view whose rows are contiguous.
type Rows<'a> = MatRef<'a, f64, usize, usize, isize, ContiguousFwd>;

/// The operands of [`Dots`] when faer would compute `dst = lhs · rhs` as dot products; `None`
/// when it would not. faer's order of tests (`matmul_imp`): one column, then one row; in each,
/// the column-major matrix–vector product (left to faer) before the dot products.
fn dot_operands<'a>(
    dst: MatRef<'_, f64>,
    lhs: MatRef<'a, f64>,
    rhs: MatRef<'a, f64>,
) -> Option<(Rows<'a>, Rows<'a>, bool)> {
    let strides =
        [dst.row_stride(), dst.col_stride(), lhs.row_stride(), lhs.col_stride(), rhs.row_stride(), rhs.col_stride()];
    // faer reverses negative strides first, and returns early without an inner dimension.
    if lhs.ncols() == 0 || strides.iter().any(|&s| s < 0) {
        return None;
    }
    if dst.ncols() == 1 {
        if dst.row_stride() == 1 && lhs.row_stride() == 1 {
            return None;
        }
        if let (Some(l), Some(r)) = (lhs.try_as_row_major(), rhs.try_as_col_major()) {
            return Some((l, r.transpose(), true));
        }
    }
    if dst.nrows() == 1 {
        if dst.col_stride() == 1 && rhs.col_stride() == 1 {
            return None;
        }
        if let (Some(l), Some(r)) = (lhs.try_as_row_major(), rhs.try_as_col_major()) {
            return Some((r.transpose(), l, false));
        }
    }
    None
}

/// The dot products of [`product`]: entry `i` of a one-column `dst` is `dot(rows_i, cols_0)`,
/// entry `j` of a one-row `dst` is `dot(rows_j, cols_0)`; added to `dst` or written. Compiled
/// inside pulp's dispatch (a struct, not a closure: a closure's body can stay a function of its
/// own, compiled without the machine's FMA, where every `mul_add` is a library call).
struct Dots<'a, 'd> {
    rows: Rows<'a>,
    cols: Rows<'a>,
    dst: MatMut<'d, f64>,
    add: bool,
    one_column: bool,
}

impl pulp::WithSimd for Dots<'_, '_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Dots { rows, cols, mut dst, add, one_column } = self;
        let other = cols.row(0).as_slice();
        for i in 0..rows.nrows() {
            let v = dot(rows.row(i).as_slice(), other);
            let at = if one_column { (i, 0) } else { (0, i) };
            dst[at] = if add { dst[at] + v } else { v };
        }
    }
}

/// `Σ_k a_k b_k` in a fixed order at any vector width: faer 0.24's order with pulp's AVX2 level
/// (the level at which the workspace's published results were made, so they keep their bits).
///
/// The terms go four at a time into sixteen partial sums, `s[j][l]`, by fused multiply-adds: the
/// terms `16 i + 4 j + l` into `s[j][l]`; the one to three groups of four left after the last
/// group of sixteen into `s[0]`, `s[1]`, `s[2]`; the last partial group (padded with zeros) into
/// the next. Then `t_l = (s[0][l] + s[1][l]) + (s[2][l] + s[3][l])` and the result is
/// `(t_0 + t_2) + (t_1 + t_3)`. Every operation is element-wise on the sixteen sums, so it
/// compiles to 4-lane, 8-lane or scalar code with the same bits; only its speed needs the
/// machine's fused multiply-add (pulp's dispatch: without one, `mul_add` is a library call).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [[0.0f64; 4]; 4];
    let (groups, rest) = (n / 16 * 16, n / 4 * 4);
    for (a16, b16) in a[..groups].chunks_exact(16).zip(b[..groups].chunks_exact(16)) {
        for (j, sj) in s.iter_mut().enumerate() {
            for (l, slj) in sj.iter_mut().enumerate() {
                *slj = a16[4 * j + l].mul_add(b16[4 * j + l], *slj);
            }
        }
    }
    let mut next = 0;
    for (a4, b4) in a[groups..rest].chunks_exact(4).zip(b[groups..rest].chunks_exact(4)) {
        for (l, snl) in s[next].iter_mut().enumerate() {
            *snl = a4[l].mul_add(b4[l], *snl);
        }
        next += 1;
    }
    if rest < n {
        for (l, snl) in s[next].iter_mut().enumerate() {
            let (al, bl) = if rest + l < n { (a[rest + l], b[rest + l]) } else { (0.0, 0.0) };
            *snl = al.mul_add(bl, *snl);
        }
    }
    let t: [f64; 4] = core::array::from_fn(|l| (s[0][l] + s[1][l]) + (s[2][l] + s[3][l]));
    (t[0] + t[2]) + (t[1] + t[3])
}

use faer::reborrow::{Reborrow as _, ReborrowMut as _};

/// The best instruction set of this CPU, detected once.
pub(crate) fn arch() -> pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    *ARCH.get_or_init(pulp::Arch::new)
}

/// Returns the vector unit to a clean upper state (`vzeroupper`) without `unsafe`: pulp's safe
/// runtime dispatch runs a small loop that LLVM vectorises with the widest registers inside a
/// function compiled for AVX2 (or AVX-512), and LLVM ends such a function with `vzeroupper`.
/// About 10 ns; a plain loop on CPUs without AVX.
#[inline]
pub(crate) fn clear_upper_state() {
    arch().dispatch(|| {
        // Memory the optimiser cannot see through, so the vector loop is really emitted.
        let mut buf = [0.0f64; 16];
        let b = core::hint::black_box(&mut buf);
        b.iter_mut().for_each(|x| *x += 1.0);
        core::hint::black_box(b);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, RngExt, SeedableRng};

    /// [`dot`]'s documented order, one term at a time: term `k` is lane `k mod 4` of group
    /// `g = ⌊k/4⌋`, which goes into partial sum `g mod 4` while `g` is in a complete group of
    /// sixteen terms and into `g − 4⌊G/4⌋` after them (`G` groups in all, the last one padded).
    fn dot_term_by_term(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len();
        let groups = n.div_ceil(4);
        let in_sixteens = n / 16 * 4;
        let mut s = [[0.0f64; 4]; 4];
        for g in 0..groups {
            let j = if g < in_sixteens { g % 4 } else { g - in_sixteens };
            for l in 0..4 {
                let k = 4 * g + l;
                let (x, y) = if k < n { (a[k], b[k]) } else { (0.0, 0.0) };
                s[j][l] = x.mul_add(y, s[j][l]);
            }
        }
        let t: Vec<f64> = (0..4).map(|l| (s[0][l] + s[1][l]) + (s[2][l] + s[3][l])).collect();
        (t[0] + t[2]) + (t[1] + t[3])
    }

    fn vectors(n: usize, rng: &mut impl Rng) -> (Vec<f64>, Vec<f64>) {
        let mut v = || (0..n).map(|_| rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-3..3))).collect();
        (v(), v())
    }

    #[test]
    fn dot_sums_in_its_documented_order_at_every_length() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n in 0..=150 {
            for _ in 0..20 {
                let (a, b) = vectors(n, &mut rng);
                assert_eq!(dot(&a, &b).to_bits(), dot_term_by_term(&a, &b).to_bits(), "n = {n}");
            }
        }
    }

    #[test]
    fn dot_gives_the_same_bits_in_the_dispatched_vector_code_and_outside_it() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for n in [2, 3, 7, 16, 33, 64, 65, 128, 131] {
            let (a, b) = vectors(n, &mut rng);
            struct Dot<'a>(&'a [f64], &'a [f64]);
            impl pulp::WithSimd for Dot<'_> {
                type Output = f64;
                #[inline(always)]
                fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
                    dot(self.0, self.1)
                }
            }
            let vector = arch().dispatch(Dot(&a, &b));
            assert_eq!(vector.to_bits(), dot(&a, &b).to_bits(), "n = {n}");
        }
    }

    #[test]
    fn dot_is_a_dot_product_within_its_rounding_error() {
        // |fl(Σ aₖbₖ) − Σ aₖbₖ| ≤ γ_m Σ |aₖbₖ| with m = ⌈n/16⌉ + 4 roundings on any path.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for n in [1, 5, 40, 64, 200] {
            let (a, b) = vectors(n, &mut rng);
            let exact: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            let magnitude: f64 = a.iter().zip(&b).map(|(x, y)| (x * y).abs()).sum();
            let m = (n.div_ceil(16) + 4) as f64;
            // The reference sum has its own error of at most (n + 1) ε Σ|aₖbₖ|.
            let tolerance = (m + n as f64 + 1.0) * f64::EPSILON * magnitude;
            assert!((dot(&a, &b) - exact).abs() <= tolerance, "n = {n}");
        }
    }
}
