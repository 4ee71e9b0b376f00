//! `tanh` in straight-line arithmetic, so that a loop over a slice compiles to vector
//! instructions (libm's `tanh` is a call per element, a quarter of a tanh-critic update's time).

/// `ln 2` split for Cody–Waite range reduction: `LN2_HI` has its low 21 bits zero, so `k·LN2_HI`
/// is exact for `|k| < 2²⁰`.
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
/// `1.5·2⁵²`: adding it to an integer-valued `k` leaves `k` in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Beyond this `|x|`, `tanh x` rounds to ±1.
const SATURATE: f64 = 20.0;

/// `1/n!` for `n = 2, …, 13`: `expm1 r = r + r²(1/2! + r/3! + … + r¹¹/13!)`, whose truncation
/// error on `|r| ≤ ln 2/2` is below `r¹⁴/14! ≈ 4·10⁻¹⁸`, far under half an ulp of the result.
const INV_FACT: [f64; 12] = [
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// `tanh x`, about 2 ulp from the correctly rounded value at worst (measured, not proved) and
/// within 3 ulp of libm's `tanh` (tested); `tanh(±∞) = ±1`, `tanh(−0) = −0`, NaN in, NaN out.
///
/// Measured against a 120-bit reference on 300 000 points (uniform on `[−25, 25]` and on
/// `[−1.2, 1.2]`, and random mantissas of either sign over the decades `2⁻⁵⁰ … 2⁹`): 1.99 ulp at
/// worst, 67.5 % correctly rounded, 99.8 % within 1.5 ulp (libm's `tanh` on the same points:
/// 2.10 ulp at worst, 78.6 % correctly rounded, 99.7 % within 1.5 ulp). The test in this module holds it within 3 ulp of libm over 4
/// million points on `[−25, 25]`, a million on `[−10⁻⁶, 10⁻⁶]` and every decade down to the
/// subnormals. `cargo run --release -p nn-lite --example tanh_values | python3
/// docs/scripts/tanh_accuracy.py` repeats the measurement (needs Python's `mpmath`).
///
/// With `E = e^{−2|x|}` and `m = E − 1`: `tanh |x| = −m/(1 + E)`, and the sign is copied back.
/// `m` and `1 + E` are each formed from `2^k` and `expm1 r` (`−2|x| = k ln 2 + r`) by one fused
/// multiply-add, so each is rounded once: `m` keeps its relative accuracy near `x = 0`, where
/// `tanh x ≈ x`, and `1 + E` near 1, where `tanh x ≈ 1 − 2E`. Branch-free, and in a loop over a
/// slice it becomes vector instructions. IEEE 754 defines the fused multiply-add as exactly
/// rounded, so the bits do not depend on the CPU wherever `f64::mul_add` is: the instruction on
/// x86-64 CPUs with FMA (all since 2013), the C library's `fma` elsewhere (glibc's is exact;
/// some other C runtimes' have been reported not to be). Without the instruction every
/// multiply-add is a library call, and this function is several times slower than libm's.
///
/// ```
/// // Distance in doubles between two values of one sign.
/// let ulps = |a: f64, b: f64| (a.abs().to_bits() as i64 - b.abs().to_bits() as i64).abs();
/// for x in [-3.0f64, -0.5, 1e-9, 0.25, 2.0, 30.0] {
///     assert!(ulps(nn_lite::tanh(x), x.tanh()) <= 3, "{x}");
/// }
/// assert_eq!(nn_lite::tanh(f64::INFINITY), 1.0);
/// assert!(nn_lite::tanh(-0.0).is_sign_negative() && nn_lite::tanh(f64::NAN).is_nan());
/// ```
pub fn tanh(x: f64) -> f64 {
    let mut a = [0.0];
    tanh_slice(&[x], &mut a);
    a[0]
}

/// Elements per block of [`tanh_slice`]: four AVX2 registers, so that four independent
/// polynomial chains interleave instead of each iteration waiting on its own (on a 2-vCPU Xeon,
/// blocks of 8 were 15–20 % slower and 32 no faster).
const BLOCK: usize = 16;

/// `a[i] = tanh(z[i])` for `i < min(len)`, compiled for the machine's vector unit:
/// [`tanh`]'s operations in blocks of [`BLOCK`] elements, every stage over the whole block before
/// the next, so the same bits as [`tanh`].
pub(crate) fn tanh_slice(z: &[f64], a: &mut [f64]) {
    let n = z.len().min(a.len());
    crate::dense::arch().dispatch(TanhSlice { z: &z[..n], a: &mut a[..n] });
}

/// [`tanh_slice`] as a pulp operation: `with_simd` and everything it calls are inlined into the
/// function pulp compiles for the vector unit (a closure is not always, and then `floor` is a
/// libm call per element).
struct TanhSlice<'a> {
    z: &'a [f64],
    a: &'a mut [f64],
}

impl pulp::WithSimd for TanhSlice<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        tanh_blocks(self.z, self.a);
    }
}

/// [`tanh_slice`]'s loop without its dispatch, for callers already inside one (the activations).
#[inline(always)]
pub(crate) fn tanh_blocks(z: &[f64], a: &mut [f64]) {
    let (mut zs, mut as_) = (z.chunks_exact(BLOCK), a.chunks_exact_mut(BLOCK));
    for (zb, ab) in (&mut zs).zip(&mut as_) {
        let x: [f64; BLOCK] = core::array::from_fn(|l| zb[l]);
        ab.copy_from_slice(&tanh_lanes(&x));
    }
    for (a, &z) in as_.into_remainder().iter_mut().zip(zs.remainder()) {
        *a = tanh_lanes(&[z])[0];
    }
}

/// [`tanh`] in `L` lanes, stage by stage; see [`tanh`] for the method.
///
/// `e^y − 1` and `1 + e^y` for `y = −2|x| ∈ [−2·SATURATE, 0]` (or NaN): `y = k ln 2 + r`,
/// `|r| ≤ ln 2/2`, then `e^y − 1 = 2^k expm1 r + (2^k − 1)` and `1 + e^y = 2^k expm1 r + (2^k + 1)`,
/// each a fused multiply-add of exact terms, rounded once. (`2^k ± 1` is exact for `k ≥ −52`.
/// For `k ≤ −53`, `|x| > 18.1`, `2^k + 1` rounds to 1 first, and `1 + e^y` is off by less than
/// `e^y < 1.5·2⁻⁵³`: the result stays within the same 2 ulp.)
#[inline(always)]
fn tanh_lanes<const L: usize>(x: &[f64; L]) -> [f64; L] {
    let (mut a, mut k, mut r) = ([0.0; L], [0.0; L], [0.0; L]);
    for l in 0..L {
        let abs = x[l].abs();
        // NaN > SATURATE is false: a NaN passes through.
        a[l] = if abs > SATURATE { SATURATE } else { abs };
        let y = -2.0 * a[l];
        k[l] = y.mul_add(core::f64::consts::LOG2_E, 0.5).floor();
        r[l] = k[l].mul_add(-LN2_LO, k[l].mul_add(-LN2_HI, y));
    }
    let mut q = [INV_FACT[11]; L];
    for &c in INV_FACT[..11].iter().rev() {
        for l in 0..L {
            q[l] = q[l].mul_add(r[l], c);
        }
    }
    let mut out = [0.0; L];
    for l in 0..L {
        let em = (r[l] * r[l]).mul_add(q[l], r[l]);
        // 2^k from its bits: k + ROUND holds k (two's complement) in the low bits; add the
        // exponent bias and shift it into the exponent field (k ∈ [−58, 0] here, so the field is
        // in range).
        let two_k = f64::from_bits(((k[l] + ROUND).to_bits().wrapping_add(1023)) << 52);
        let m = two_k.mul_add(em, two_k - 1.0);
        let d = two_k.mul_add(em, two_k + 1.0);
        out[l] = (-m / d).copysign(x[l]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place: the number of doubles between `a` and `reference`
    /// (of one sign, as here: `tanh` keeps the sign).
    fn ulps(a: f64, reference: f64) -> f64 {
        assert_eq!(a.is_sign_negative(), reference.is_sign_negative(), "{a} vs {reference}");
        (a.abs().to_bits() as i64 - reference.abs().to_bits() as i64).unsigned_abs() as f64
    }

    #[test]
    fn within_three_ulp_of_libm_over_the_range_and_near_zero() {
        let mut worst: f64 = 0.0;
        let n = 4_000_000;
        for i in 0..=n {
            let x = -25.0 + 50.0 * i as f64 / n as f64;
            worst = worst.max(ulps(tanh(x), x.tanh()));
        }
        for i in 0..=1_000_000 {
            let x = -1e-6 + 2e-6 * i as f64 / 1e6;
            worst = worst.max(ulps(tanh(x), x.tanh()));
        }
        // Decades down into the subnormals (parsed, not computed: 10⁻³²⁰ has no finite inverse).
        for e in -323..2 {
            for m in [1.0, 1.5, 3.3, 7.9] {
                let x: f64 = format!("{m}e{e}").parse().unwrap_or(0.0);
                worst = worst.max(ulps(tanh(x), x.tanh())).max(ulps(tanh(-x), (-x).tanh()));
            }
        }
        assert!(worst <= 3.0, "worst {worst} ulp");
    }

    #[test]
    fn the_slice_version_gives_the_scalar_bits_at_every_length() {
        let values: Vec<f64> = (0..997)
            .map(|i| match i % 7 {
                0 => f64::NAN,
                1 => (i as f64 - 500.0) * 1e-9,
                2 => f64::INFINITY * if i % 2 == 0 { 1.0 } else { -1.0 },
                _ => (i as f64 - 498.5) / 19.0,
            })
            .collect();
        for len in [0, 1, 15, 16, 17, 40, 997] {
            let mut out = vec![0.0; len];
            tanh_slice(&values[..len], &mut out);
            for (z, a) in values[..len].iter().zip(&out) {
                assert_eq!(a.to_bits(), tanh(*z).to_bits(), "{z} at length {len}");
            }
        }
        // Slices of different lengths: the first `min` elements, the rest of the output untouched.
        let mut out = vec![7.0; 40];
        tanh_slice(&values[..20], &mut out);
        assert!(out[..20].iter().zip(&values).all(|(a, z)| a.to_bits() == tanh(*z).to_bits()));
        assert!(out[20..].iter().all(|&a| a == 7.0));
    }

    /// The lanes called outside pulp's dispatch (compiled for the baseline target, where
    /// `mul_add` is a call to the C library's `fma`) give the dispatched vector code's bits. On
    /// this machine glibc's `fma` uses the FMA instruction too, so this checks the two code paths
    /// against each other, not a CPU without FMA; that one's bits rest on `fma` being exact.
    #[test]
    fn the_scalar_path_gives_the_vector_paths_bits() {
        for i in 0..20_000 {
            let x = (i as f64 - 10_000.0) / 700.0 + 1e-7 * i as f64;
            let mut a = [0.0];
            tanh_slice(&[x], &mut a);
            assert_eq!(a[0].to_bits(), tanh_lanes(&[x])[0].to_bits(), "{x}");
        }
    }

    #[test]
    fn special_values() {
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert_eq!(tanh(1e300), 1.0);
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(f64::from_bits(1)), f64::from_bits(1)); // the smallest subnormal
    }
}
