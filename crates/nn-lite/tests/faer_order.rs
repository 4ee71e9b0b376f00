//! nn-lite's one-row and one-column products give the bits faer 0.24's own gave with pulp's AVX2
//! level, recorded (`RECORDED`) from `faer::linalg::matmul::matmul` in a build without pulp's
//! `x86-v4` feature, on a machine with AVX2 and FMA. nn-lite computes these products itself
//! (fused multiply-adds, exactly rounded everywhere), so the bits are the same on any machine.

use faer::{Mat, MatRef};
use nn_lite::{Linear, LinearGrad};

/// `dot(a, b)` for the pseudo-random pairs of lengths 2, 3, …, 70 below: faer's `Z += X Wᵀ`
/// with `Z` a zero 1×1, which equals its `∂X = Δ W` with `W` one column.
const RECORDED: [u64; 69] = [
    0xbfcd5a83c42fa197,
    0xbfab790694ed706c,
    0xbfc7ed5df9cbc145,
    0xbfbc5195039c277e,
    0x3faa1e1a9daf2842,
    0xbfd23e33631bcb20,
    0xbfcb8e26b2c3d63e,
    0xbfd26db5e1701d24,
    0xbf981136dbf8f428,
    0xbfd4466cc22c3cbd,
    0x3fc3863811115e35,
    0xbfdf7f41989f4963,
    0x3fb7c6e0cd5c822c,
    0xbfb28f06c58cc419,
    0xbfd851f0546eb465,
    0x3fbb058753ef9f20,
    0xbfc9032be86e4630,
    0x3fc6505d09649a80,
    0x3fcb3aaedc92def6,
    0xbfe3ac425bd9f50e,
    0xbfdecb49f02033b6,
    0x3fc285cc4449668b,
    0xbfc475de15f3545d,
    0x3fcd4462448929e6,
    0xbfd780147d7601aa,
    0x3fce0bd3773c39ff,
    0xbf67282d57454f40,
    0xbfda74419bd9db48,
    0xbfd26c3b0ff48568,
    0x3fde2754a92674d6,
    0x3fe6192e953f264c,
    0xbfdf135591f53154,
    0xbfd14b60ee350d0a,
    0x3fa3a6143da71fe8,
    0xbfa7d1ac8a6e1837,
    0xbfdd7c0e663636f2,
    0xbf957a1051223570,
    0xbfdcb55ccc5a9f44,
    0xbfd915b30a2ae099,
    0xbf6e10dae9759900,
    0x3fe677d7e4cf4fc1,
    0xbfab60511751a030,
    0xbfc2313a1911cd0b,
    0x3fe3159dea1b3041,
    0xbfd4e4a398eaf3dc,
    0x3fe0bfcab1120259,
    0x3fd13e77cc49f3b8,
    0xbfd7e7266f5efce0,
    0x3fcb85dcb58bcfe6,
    0xbfc61370775c54f1,
    0x3fd0d7df534b3490,
    0xbfcda69c7eb4fc7d,
    0x3fde0d02267f031a,
    0xbfe628f7a752b83b,
    0xbfeb3baffab51cda,
    0xbff208c6d001d3de,
    0x3fe5d166c7e0b894,
    0x3fdf26d6a67e0490,
    0xbfdf51518378b68d,
    0xbfe3f40848e11812,
    0xbfe1e7ed13bfb42e,
    0x3fb98a73935bfa16,
    0x3fd895bbb65a5cd5,
    0xbfa346e61619f564,
    0x3fe1cb27fdcc22ca,
    0x3ff5b90a61ccfb40,
    0xbfc3de6b81f757fa,
    0x3fa4608c326130c0,
    0x3fe1a60d4636b9e8,
];

/// The pairs `(a, b)` of lengths 2..=70 the values were recorded from.
fn pairs() -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut s = 12345u64;
    let mut rnd = |n: usize| -> Vec<f64> {
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            })
            .collect()
    };
    (2..=70).map(|n| (rnd(n), rnd(n))).collect()
}

#[test]
fn one_row_and_one_column_products_give_faers_avx2_bits() {
    for ((a, b), want) in pairs().iter().zip(RECORDED) {
        let n = a.len();
        // A layer with one output acting on one observation: y = 0 + b · a.
        let layer = Linear::from_parts(n, 1, b.clone(), vec![0.0]).unwrap();
        let mut y = Mat::<f64>::zeros(1, 1);
        layer.forward(MatRef::from_row_major_slice(a, 1, n), y.as_mut()).unwrap();
        assert_eq!(y[(0, 0)].to_bits(), want, "forward, n = {n}");
        // A layer with one input: ∂X = Δ W, with Δ = a and W = b (n × 1).
        let layer = Linear::from_parts(1, n, b.clone(), vec![0.0; n]).unwrap();
        let mut grad = LinearGrad { weight: vec![0.0; n], bias: vec![0.0; n] };
        let mut dx = Mat::<f64>::zeros(1, 1);
        layer
            .backward(
                MatRef::from_row_major_slice(&[0.5], 1, 1),
                MatRef::from_row_major_slice(a, 1, n),
                &mut grad,
                dx.as_mut(),
            )
            .unwrap();
        assert_eq!(dx[(0, 0)].to_bits(), want, "backward, n = {n}");
    }
}
