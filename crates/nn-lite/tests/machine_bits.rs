//! A network's bits do not depend on the machine, as long as it has fused multiply-adds in its
//! vector unit: a forward and a backward pass at the shapes the agents use, hashed, equal the
//! values recorded on an Intel Xeon with AVX-512. The same values came out under QEMU's
//! emulation of a Haswell (AVX2 and FMA, no AVX-512), where faer's products take their AVX2
//! kernels and pulp its AVX2 level, and under QEMU's emulation of a 64-bit Arm CPU (NEON).
//! Without FMA (QEMU's Haswell with AVX, AVX2 and FMA removed) every hash differs, because faer's
//! products then round each multiplication and each addition.
//!
//! This is what makes a published result reproducible on another machine: training is chaotic,
//! and one different last bit in a layer's output becomes a different policy after a few hundred
//! updates. On an x86-64 machine without AVX2 and FMA, or another architecture than x86-64 and
//! aarch64, the test says so and checks nothing.

use faer::MatRef;
use nn_lite::{Activation, MlpConfig, Workspace};

/// Folds the bits of `x` into `acc` (order-sensitive: any changed or moved value changes it).
fn fold(acc: u64, x: f64) -> u64 {
    (acc ^ x.to_bits()).wrapping_mul(0x0000_0100_0000_01b3).rotate_left(7)
}

/// The hash of `net(x)` and of `∂(Σ d ⊙ net(x))/∂θ` for a network of `sizes` (seed 7) with
/// `batch` deterministic input rows.
fn pass(sizes: &[usize], batch: usize, hidden: Activation) -> u64 {
    let net = MlpConfig::new(sizes).hidden(hidden).build(7).unwrap();
    let (inputs, outputs) = (sizes[0], *sizes.last().unwrap());
    let x: Vec<f64> = (0..batch * inputs).map(|i| (i as f64 * 0.37).sin()).collect();
    let d: Vec<f64> = (0..batch * outputs).map(|i| (i as f64 * 0.11).cos()).collect();
    let mut ws = Workspace::default();
    let y = net.forward(MatRef::from_row_major_slice(&x, batch, inputs), &mut ws).unwrap();
    let mut acc = 0;
    for c in 0..y.ncols() {
        for r in 0..y.nrows() {
            acc = fold(acc, y[(r, c)]);
        }
    }
    let mut g = net.zero_grad();
    net.backward_params(&mut ws, MatRef::from_row_major_slice(&d, batch, outputs), &mut g).unwrap();
    g.as_slice().iter().fold(acc, |acc, &v| fold(acc, v))
}

/// `(widths, batch, hidden activation, hash)`: the Case I critic and actor (one row: acting), the
/// family's critic and actor, a wide critic and a large batch.
const RECORDED: [(&[usize], usize, Activation, u64); 8] = [
    (&[33, 64, 64, 1], 40, Activation::Tanh, 0xd44b_5666_644e_9c76),
    (&[33, 64, 64, 1], 40, Activation::Relu, 0xb874_44ea_d93a_464d),
    (&[30, 64, 64, 3], 40, Activation::Relu, 0x1b82_cf5c_9c5e_aa2e),
    (&[30, 64, 64, 3], 1, Activation::Relu, 0xa4be_efda_5a34_ec11),
    (&[40, 128, 128, 1], 128, Activation::Tanh, 0x6e18_7558_7b24_d4cd),
    (&[37, 128, 128, 6], 128, Activation::Relu, 0x1da3_f54f_dab2_b5c7),
    (&[33, 256, 256, 1], 40, Activation::Relu, 0x5054_8482_a7e6_42e0),
    (&[33, 64, 64, 1], 256, Activation::Relu, 0xe7ef_404b_8608_3bfb),
];

#[test]
fn layers_give_the_recorded_bits_on_x86_64_with_avx2_and_fma_and_on_aarch64() {
    #[cfg(target_arch = "x86_64")]
    let checked = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    // NEON, with its fused multiply-add, is part of every 64-bit Arm target Rust supports.
    #[cfg(target_arch = "aarch64")]
    let checked = true;
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    let checked = false;
    if !checked {
        eprintln!("not checked: the recorded bits are those of x86-64 with AVX2 and FMA, and of aarch64");
        return;
    }
    let got: Vec<u64> = RECORDED.iter().map(|&(sizes, batch, hidden, _)| pass(sizes, batch, hidden)).collect();
    let want: Vec<u64> = RECORDED.iter().map(|r| r.3).collect();
    assert_eq!(got, want, "the layers' bits differ from an AVX-512 Xeon's");
}
