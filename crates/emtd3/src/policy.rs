//! The tanh-squashed Gaussian policy of the entropy phase, with its hand-written backward pass.
//!
//! For one state, the stochastic actor's network outputs `(μ, ℓ)` per action dimension, with
//! `ℓ = log σ` clamped to `[ℓ_min, ℓ_max]`. With `ε ~ N(0, I)` (the reparameterisation trick):
//!
//! ```text
//! u = μ + σ ε,        a = tanh u
//! log π(a|s) = Σ_i [ −½ ε_i² − ℓ_i − ½ log 2π − log(1 − tanh² u_i) ]
//! log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u))        (exact and stable for large |u|)
//! ```
//!
//! Backward, for a loss `L` with `∂L/∂a` and `∂L/∂log π` given (ε held fixed):
//!
//! ```text
//! ∂L/∂u_i = ∂L/∂a_i · (1 − a_i²) + ∂L/∂log π · 2 a_i
//! ∂L/∂μ_i = ∂L/∂u_i
//! ∂L/∂ℓ_i = ∂L/∂u_i · σ_i ε_i − ∂L/∂log π        (0 where ℓ is clamped)
//! ```
//!
//! The functions are the crate's own (the agent calls them with lengths and bounds it has
//! checked), not a public API:
//!
//! ```compile_fail
//! emtd3::policy::squashed_sample(&[0.0], &[0.0], (-20.0, 2.0), &mut [0.0]);
//! ```

/// `log(1 + e^x)` without overflow.
#[inline]
pub(crate) fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

/// One squashed sample: writes `a` and returns `log π(a|s)`.
///
/// `out = [μ_1 … μ_d, ℓ_1 … ℓ_d]`, `eps` and `a` of length `d`, and finite `bounds.0 < bounds.1`
/// (a validated `log_std_bounds`): the caller guarantees both (shorter slices panic).
#[inline]
pub(crate) fn squashed_sample(out: &[f64], eps: &[f64], bounds: (f64, f64), a: &mut [f64]) -> f64 {
    let d = a.len();
    let mut logp = 0.0;
    for i in 0..d {
        let l = out[d + i].clamp(bounds.0, bounds.1);
        let u = out[i] + l.exp() * eps[i];
        a[i] = u.tanh();
        let log_1m_tanh2 = 2.0 * (core::f64::consts::LN_2 - u - softplus(-2.0 * u));
        logp += -0.5 * eps[i] * eps[i] - l - HALF_LOG_2PI - log_1m_tanh2;
    }
    logp
}

/// The backward pass of [`squashed_sample`]: writes `∂L/∂out` given `∂L/∂a` and `∂L/∂log π`.
/// Lengths and `bounds` as there (`d_a` of length `d`, `d_out` of `2d`), guaranteed by the caller.
#[inline]
pub(crate) fn squashed_backward(
    out: &[f64],
    eps: &[f64],
    bounds: (f64, f64),
    a: &[f64],
    d_a: &[f64],
    d_logp: f64,
    d_out: &mut [f64],
) {
    let d = a.len();
    for i in 0..d {
        let raw = out[d + i];
        let l = raw.clamp(bounds.0, bounds.1);
        let du = d_a[i] * (1.0 - a[i] * a[i]) + d_logp * 2.0 * a[i];
        d_out[i] = du;
        d_out[d + i] = if raw > bounds.0 && raw < bounds.1 { du * l.exp() * eps[i] - d_logp } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_prob_matches_the_change_of_variables_density() {
        // 1-D: p_a(a) = N(u; μ, σ) / (1 − tanh² u), computed naively where that is accurate.
        let (mu, l, e) = (0.3, -0.4, 0.7);
        let mut a = [0.0];
        let logp = squashed_sample(&[mu, l], &[e], (-20.0, 2.0), &mut a);
        let s = f64::exp(l);
        let u = mu + s * e;
        let normal = (-(u - mu).powi(2) / (2.0 * s * s)).exp() / (s * (2.0 * core::f64::consts::PI).sqrt());
        let naive = (normal / (1.0 - u.tanh().powi(2))).ln();
        assert!((logp - naive).abs() < 1e-12, "{logp} vs {naive}");
        // The stable form stays finite where the naive one overflows.
        let big = squashed_sample(&[30.0, 0.0], &[0.0], (-20.0, 2.0), &mut a);
        assert!(big.is_finite() && a[0] == 1.0);
    }

    #[test]
    fn backward_matches_finite_differences() {
        let out = [0.2, -1.1, 0.4, -0.3, 0.1, -2.0];
        let eps = [0.5, -1.2, 0.8];
        let (wa, wl) = ([0.7, -0.2, 1.3], 0.45);
        let bounds = (-20.0, 2.0);
        // L = Σ w_a · a + w_l · log π
        let loss = |o: &[f64]| {
            let mut a = [0.0; 3];
            let lp = squashed_sample(o, &eps, bounds, &mut a);
            a.iter().zip(&wa).map(|(x, w)| x * w).sum::<f64>() + wl * lp
        };
        let mut a = [0.0; 3];
        squashed_sample(&out, &eps, bounds, &mut a);
        let mut g = [0.0; 6];
        squashed_backward(&out, &eps, bounds, &a, &wa, wl, &mut g);
        let r = nn_lite::gradcheck(loss, &out, &g, 1e-6, 1e-6).unwrap();
        assert!(r.max_rel_error < 1e-7, "{r:?}");
    }

    #[test]
    fn clamped_log_std_has_zero_gradient() {
        let out = [0.0, 5.0];
        let mut a = [0.0];
        squashed_sample(&out, &[0.3], (-20.0, 2.0), &mut a);
        let mut g = [0.0; 2];
        squashed_backward(&out, &[0.3], (-20.0, 2.0), &a, &[1.0], 1.0, &mut g);
        assert_eq!(g[1], 0.0);
    }
}
